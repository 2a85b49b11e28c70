//! Uploaded ONNX evaders: what the upload checked and measured, and the model's bytes as
//! uploaded (read only by the jobs that play it and by its download).

use serde::{Deserialize, Serialize};

use super::db::{args, Arg, DbRow, Dialect};
use super::evaluations::{evaluation_columns, evaluation_from_row};
use super::EvaluationRecord;
use super::{Store, StoreError};
use crate::domain::policy::PolicyName;
use crate::domain::{JobId, PolicyId};
use crate::engine::policy::onnx::{DeclaredDim, Decode};

/// What the upload found out about a model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicySummary {
    pub input_shape: Vec<DeclaredDim>,
    pub output_shape: Vec<DeclaredDim>,
    /// Numbers in its initializers (weights and biases).
    pub parameters: u64,
    /// Mean wall time of one decision when it was uploaded, in microseconds.
    pub decision_us: f64,
}

/// A stored policy, without its model's bytes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PolicyRecord {
    pub id: PolicyId,
    pub name: PolicyName,
    pub decode: Decode,
    /// The pursuers of the games it plays (its input is 3N + 8 numbers).
    pub pursuers: usize,
    #[serde(flatten)]
    pub summary: PolicySummary,
    pub size_bytes: u64,
    /// Of the model's bytes, in lowercase hex.
    pub sha256: String,
    pub created_at: String,
}

/// A checked model, ready to store.
#[derive(Clone, Debug)]
pub struct NewPolicy<'a> {
    pub name: &'a PolicyName,
    pub decode: Decode,
    pub pursuers: usize,
    pub summary: &'a PolicySummary,
    pub sha256: &'a str,
    pub model: &'a [u8],
}

/// What storing a policy did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PolicyInsert {
    Stored(PolicyId),
    /// Another policy has the name already (names label results, so each names one model).
    NameTaken(PolicyId),
}

fn policy_columns(d: &Dialect) -> String {
    format!("id, name, decode, pursuers, summary, size_bytes, sha256, {}", (d.timestamp_text)("created_at"))
}

fn policy_from_row(row: &DbRow) -> Result<PolicyRecord, StoreError> {
    let id = PolicyId(row.get("id")?);
    let corrupt = |what: &str, why: String| StoreError::Corrupt(format!("policy {id}: {what}: {why}"));
    Ok(PolicyRecord {
        id,
        name: row.get::<String>("name")?.parse().map_err(|e| corrupt("name", e))?,
        decode: row.get::<String>("decode")?.parse().map_err(|e| corrupt("decode", e))?,
        pursuers: row.count("pursuers")? as usize,
        summary: row.json("summary", format!("policy {id}"))?,
        size_bytes: row.count("size_bytes")?,
        sha256: row.get("sha256")?,
        created_at: row.get("created_at")?,
    })
}

impl Store {
    /// Store a checked model under its name, unless another policy has that name.
    pub async fn insert_policy(&self, new: &NewPolicy<'_>) -> Result<PolicyInsert, StoreError> {
        if !new.summary.decision_us.is_finite() {
            return Err(StoreError::NotFinite(format!("the decision time of policy '{}'", new.name)));
        }
        let sql = format!(
            "INSERT INTO policies (name, decode, pursuers, summary, size_bytes, sha256, model, created_at) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, {}) ON CONFLICT (name) DO NOTHING RETURNING id",
            self.db.dialect().now
        );
        let values = vec![
            Arg::from(new.name.to_string()),
            Arg::from(new.decode.as_str()),
            Arg::from(new.pursuers as i64),
            Arg::json(new.summary)?,
            Arg::from(new.model.len() as i64),
            Arg::from(new.sha256.to_string()),
            Arg::from(new.model.to_vec()),
        ];
        if let Some(row) = self.db.fetch_optional(&sql, values).await? {
            return Ok(PolicyInsert::Stored(PolicyId(row.get("id")?)));
        }
        let existing = self.db.fetch_optional("SELECT id FROM policies WHERE name = $1", args![new.name.to_string()]);
        match existing.await? {
            Some(row) => Ok(PolicyInsert::NameTaken(PolicyId(row.get("id")?))),
            None => Err(StoreError::Corrupt(format!("policy '{}' was neither stored nor found", new.name))),
        }
    }

    pub async fn policy(&self, id: PolicyId) -> Result<Option<PolicyRecord>, StoreError> {
        let sql = format!("SELECT {} FROM policies WHERE id = $1", policy_columns(self.db.dialect()));
        let row = self.db.fetch_optional(&sql, args![id.0]).await?;
        row.as_ref().map(policy_from_row).transpose()
    }

    /// Policies newest first, after the cursor id. A row that cannot be read back is its id
    /// and why, so that it spoils only itself.
    pub async fn policies(
        &self,
        limit: u32,
        before: Option<PolicyId>,
    ) -> Result<Vec<Result<PolicyRecord, (PolicyId, StoreError)>>, StoreError> {
        let sql = format!(
            "SELECT {} FROM policies WHERE id < $1 ORDER BY id DESC LIMIT $2",
            policy_columns(self.db.dialect())
        );
        let rows = self.db.fetch_all(&sql, args![before.map_or(i64::MAX, |b| b.0), i64::from(limit)]).await?;
        rows.iter()
            .map(|row| Ok(policy_from_row(row).map_err(|e| (PolicyId(row.get("id").unwrap_or_default()), e))))
            .collect()
    }

    /// The model's bytes as uploaded.
    pub async fn policy_model(&self, id: PolicyId) -> Result<Option<Vec<u8>>, StoreError> {
        let row = self.db.fetch_optional("SELECT model FROM policies WHERE id = $1", args![id.0]).await?;
        row.map(|r| r.get::<Vec<u8>>("model")).transpose()
    }

    /// The evaluations in which an evaluation job's policies play, in the order it names them.
    pub async fn policy_evaluations_of_job(&self, job_id: JobId) -> Result<Vec<EvaluationRecord>, StoreError> {
        let sql = format!(
            "SELECT {} FROM evaluations e JOIN jobs j ON j.id = e.job_id \
             WHERE e.job_id = $1 AND e.study_id IS NULL AND e.policy_id IS NOT NULL ORDER BY e.id",
            evaluation_columns(self.db.dialect())
        );
        let rows = self.db.fetch_all(&sql, args![job_id.0]).await?;
        rows.iter().map(evaluation_from_row).collect()
    }
}
