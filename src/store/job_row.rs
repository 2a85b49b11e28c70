//! A job row as every reader decodes it: the queue, the claims of leases and units alike.

use serde_json::Value;

use super::db::{DbRow, Dialect};
use super::StoreError;
use crate::domain::{EvaluationId, JobId, JobKind, JobSpec, JobStatus, StudyId, WeightsId};

/// A job as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    pub id: JobId,
    /// The name it was submitted with, if any.
    pub name: Option<String>,
    /// Its parameters as submitted (None for jobs stored before they were kept).
    pub input: Option<Value>,
    pub spec: JobSpec,
    pub status: JobStatus,
    pub progress_done: u64,
    pub progress_total: u64,
    pub error: Option<String>,
    pub cancel_requested: bool,
    pub checkpoint: Option<Value>,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    /// A training job's weights, once it succeeded.
    pub weights_id: Option<WeightsId>,
    /// An evaluation job's evaluation (from submission on).
    pub evaluation_id: Option<EvaluationId>,
    /// A study job's study (from submission on).
    pub study_id: Option<StudyId>,
}

impl Job {
    pub fn kind(&self) -> JobKind {
        self.spec.kind()
    }
}

pub(super) fn job_columns(d: &Dialect) -> String {
    format!(
        "j.id, j.name, j.input, j.kind, j.status, j.spec, j.progress_done, j.progress_total, j.error, j.cancel_requested, j.checkpoint, \
         {}, {}, {}, \
         (SELECT w.id FROM weights w WHERE w.job_id = j.id AND w.run = 0 AND j.kind = 'train') AS weights_id, \
         (SELECT e.id FROM evaluations e WHERE e.job_id = j.id AND j.kind = 'evaluate' AND e.policy_id IS NULL) AS evaluation_id, \
         (SELECT s.id FROM studies s WHERE s.job_id = j.id) AS study_id",
        (d.timestamp_text)("j.created_at"),
        (d.timestamp_text)("j.started_at"),
        (d.timestamp_text)("j.finished_at"),
    )
}

pub(super) fn job_from_row(row: &DbRow) -> Result<Job, StoreError> {
    let id = JobId(row.get("id")?);
    let spec: JobSpec = row.json("spec", format!("job {id}"))?;
    let kind: JobKind = row.parsed("kind")?;
    if kind != spec.kind() {
        return Err(StoreError::Corrupt(format!("job {id}: kind {kind} but a {} spec", spec.kind())));
    }
    Ok(Job {
        id,
        name: row.get("name")?,
        input: row.json_opt("input")?,
        spec,
        status: row.parsed("status")?,
        progress_done: row.count("progress_done")?,
        progress_total: row.count("progress_total")?,
        error: row.get("error")?,
        cancel_requested: row.get("cancel_requested")?,
        checkpoint: row.json_opt("checkpoint")?,
        created_at: row.get("created_at")?,
        started_at: row.get("started_at")?,
        finished_at: row.get("finished_at")?,
        weights_id: row.get::<Option<i64>>("weights_id")?.map(WeightsId),
        evaluation_id: row.get::<Option<i64>>("evaluation_id")?.map(EvaluationId),
        study_id: row.get::<Option<i64>>("study_id")?.map(StudyId),
    })
}
