//! Studies: their rows and their finished cells (settings and paired tests). A study's cells
//! are evaluations (see `evaluations.rs`) and its M-1 weights are runs of its job.

use serde_json::Value;

use super::db::{args, DbRow, Dialect};
use super::{Store, StoreError};
use crate::domain::study::StudyParams;
use crate::domain::{JobId, JobSpec, JobStatus, StudyId};

/// A stored study with its job's status and parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct StudyRecord {
    pub id: StudyId,
    pub job_id: JobId,
    pub name: String,
    pub status: JobStatus,
    pub params: StudyParams,
    pub created_at: String,
}

/// A finished cell's setting and paired tests (JSON).
#[derive(Clone, Debug, PartialEq)]
pub struct StudyCellRecord {
    pub cell: usize,
    pub setting: Value,
    pub paired: Value,
}

fn study_columns(d: &Dialect) -> String {
    format!("s.id, s.job_id, s.name, {}, j.status, j.spec", (d.timestamp_text)("s.created_at"))
}

fn study_from_row(row: &DbRow) -> Result<StudyRecord, StoreError> {
    let id = StudyId(row.get("id")?);
    let params = match row.json::<JobSpec>("spec", format!("study {id}"))? {
        JobSpec::Study(params) => params,
        other => return Err(StoreError::Corrupt(format!("study {id} belongs to a {} job", other.kind()))),
    };
    Ok(StudyRecord {
        id,
        job_id: JobId(row.get("job_id")?),
        name: row.get("name")?,
        status: row.parsed("status")?,
        params,
        created_at: row.get("created_at")?,
    })
}

impl Store {
    pub async fn study(&self, id: StudyId) -> Result<Option<StudyRecord>, StoreError> {
        let sql = format!(
            "SELECT {} FROM studies s JOIN jobs j ON j.id = s.job_id WHERE s.id = $1",
            study_columns(self.db.dialect())
        );
        let row = self.db.fetch_optional(&sql, args![id.0]).await?;
        row.as_ref().map(study_from_row).transpose()
    }

    pub async fn study_of_job(&self, job_id: JobId) -> Result<Option<StudyRecord>, StoreError> {
        let sql = format!(
            "SELECT {} FROM studies s JOIN jobs j ON j.id = s.job_id WHERE s.job_id = $1",
            study_columns(self.db.dialect())
        );
        let row = self.db.fetch_optional(&sql, args![job_id.0]).await?;
        row.as_ref().map(study_from_row).transpose()
    }

    /// Studies newest first, after the cursor id.
    pub async fn studies(&self, limit: u32, before: Option<StudyId>) -> Result<Vec<StudyRecord>, StoreError> {
        let sql = format!(
            "SELECT {} FROM studies s JOIN jobs j ON j.id = s.job_id WHERE s.id < $1 ORDER BY s.id DESC LIMIT $2",
            study_columns(self.db.dialect())
        );
        let rows = self.db.fetch_all(&sql, args![before.map_or(i64::MAX, |b| b.0), i64::from(limit)]).await?;
        rows.iter().map(study_from_row).collect()
    }

    /// The finished cells of a study, in cell order.
    pub async fn study_cells(&self, study_id: StudyId) -> Result<Vec<StudyCellRecord>, StoreError> {
        let sql = "SELECT cell, setting, paired FROM study_cells WHERE study_id = $1 ORDER BY cell";
        let rows = self.db.fetch_all(sql, args![study_id.0]).await?;
        rows.iter()
            .map(|r| {
                Ok(StudyCellRecord {
                    cell: r.count("cell")? as usize,
                    setting: r.json("setting", format!("study {study_id}"))?,
                    paired: r.json("paired", format!("study {study_id}"))?,
                })
            })
            .collect()
    }
}
