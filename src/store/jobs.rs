//! The job queue: typed specs, status, progress, cancellation and checkpoints.

use serde_json::Value;
use sqlx::sqlite::SqliteRow;
use sqlx::types::Json;
use sqlx::{QueryBuilder, Row, Sqlite};

use super::{parse, typed_json, Store, StoreError, NOW};
use crate::domain::{EvaluationId, JobId, JobKind, JobSpec, JobStatus, StudyId, WeightsId};

/// A job as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    pub id: JobId,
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

const JOB_COLUMNS: &str = "j.id, j.kind, j.status, j.spec, j.progress_done, j.progress_total, j.error, \
     j.cancel_requested, j.checkpoint, j.created_at, j.started_at, j.finished_at, \
     (SELECT w.id FROM weights w WHERE w.job_id = j.id AND w.run = 0 AND j.kind = 'train') AS weights_id, \
     (SELECT e.id FROM evaluations e WHERE e.job_id = j.id AND j.kind = 'evaluate') AS evaluation_id, \
     (SELECT s.id FROM studies s WHERE s.job_id = j.id) AS study_id";

fn job_from_row(row: &SqliteRow) -> Result<Job, StoreError> {
    let id = JobId(row.try_get("id")?);
    let spec: JobSpec = typed_json(row, "spec", format!("job {id}"))?;
    let kind: JobKind = parse(row.try_get::<&str, _>("kind")?)?;
    if kind != spec.kind() {
        return Err(StoreError::Corrupt(format!("job {id}: kind {kind} but a {} spec", spec.kind())));
    }
    let checkpoint: Option<String> = row.try_get("checkpoint")?;
    Ok(Job {
        id,
        spec,
        status: parse(row.try_get::<&str, _>("status")?)?,
        progress_done: row.try_get::<i64, _>("progress_done")? as u64,
        progress_total: row.try_get::<i64, _>("progress_total")? as u64,
        error: row.try_get("error")?,
        cancel_requested: row.try_get::<i64, _>("cancel_requested")? != 0,
        checkpoint: checkpoint.map(|c| serde_json::from_str(&c)).transpose()?,
        created_at: row.try_get("created_at")?,
        started_at: row.try_get("started_at")?,
        finished_at: row.try_get("finished_at")?,
        weights_id: row.try_get::<Option<i64>, _>("weights_id")?.map(WeightsId),
        evaluation_id: row.try_get::<Option<i64>, _>("evaluation_id")?.map(EvaluationId),
        study_id: row.try_get::<Option<i64>, _>("study_id")?.map(StudyId),
    })
}

/// What a cancellation request found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CancelOutcome {
    /// A queued job, now cancelled.
    CancelledQueued,
    /// A running job, now flagged; the runner stops it.
    Requested,
    /// The job had already finished.
    AlreadyFinished(JobStatus),
    NotFound,
}

/// Filters of `GET /v1/jobs`.
#[derive(Clone, Debug, Default)]
pub struct JobFilter {
    pub status: Option<JobStatus>,
    pub kind: Option<JobKind>,
}

impl Store {
    /// Queue a job, with its evaluation or study row, in one transaction.
    pub async fn insert_job(&self, spec: &JobSpec) -> Result<Job, StoreError> {
        let mut tx = self.pool.begin().await?;
        let id: i64 = sqlx::query_scalar(&format!(
            "INSERT INTO jobs (kind, status, spec, progress_total, created_at) VALUES (?, 'queued', ?, ?, {NOW}) RETURNING id"
        ))
        .bind(spec.kind().as_str())
        .bind(Json(spec))
        .bind(spec.progress_total() as i64)
        .fetch_one(&mut *tx)
        .await?;
        let id = JobId(id);
        match spec {
            JobSpec::Train(_) => {}
            JobSpec::Evaluate(params) => {
                super::evaluations::insert_evaluation(&mut tx, id, params, None).await?;
            }
            JobSpec::Study(params) => {
                sqlx::query(&format!("INSERT INTO studies (job_id, name, created_at) VALUES (?, ?, {NOW})"))
                    .bind(id.0)
                    .bind(&params.name)
                    .execute(&mut *tx)
                    .await?;
            }
        }
        tx.commit().await?;
        self.job(id).await?.ok_or_else(|| StoreError::Corrupt("inserted job vanished".into()))
    }

    pub async fn job(&self, id: JobId) -> Result<Option<Job>, StoreError> {
        let row = sqlx::query(&format!("SELECT {JOB_COLUMNS} FROM jobs j WHERE j.id = ?"))
            .bind(id.0)
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(job_from_row).transpose()
    }

    /// Jobs newest first, after the cursor id.
    pub async fn jobs(&self, filter: &JobFilter, limit: u32, before: Option<JobId>) -> Result<Vec<Job>, StoreError> {
        let mut q = QueryBuilder::<Sqlite>::new(format!("SELECT {JOB_COLUMNS} FROM jobs j WHERE 1 = 1"));
        if let Some(status) = filter.status {
            q.push(" AND j.status = ").push_bind(status.as_str());
        }
        if let Some(kind) = filter.kind {
            q.push(" AND j.kind = ").push_bind(kind.as_str());
        }
        if let Some(before) = before {
            q.push(" AND j.id < ").push_bind(before.0);
        }
        q.push(" ORDER BY j.id DESC LIMIT ").push_bind(i64::from(limit));
        q.build().fetch_all(&self.pool).await?.iter().map(job_from_row).collect()
    }

    /// Take the oldest queued job and mark it running.
    pub async fn claim_next_queued(&self) -> Result<Option<Job>, StoreError> {
        let id: Option<i64> = sqlx::query_scalar(&format!(
            "UPDATE jobs SET status = 'running', started_at = COALESCE(started_at, {NOW}) \
             WHERE id = (SELECT id FROM jobs WHERE status = 'queued' ORDER BY id LIMIT 1) RETURNING id"
        ))
        .fetch_optional(&self.pool)
        .await?;
        match id {
            Some(id) => self.job(JobId(id)).await,
            None => Ok(None),
        }
    }

    /// Put jobs left running (by a crash or a shutdown) back in the queue; they resume from
    /// what they stored. Returns how many.
    pub async fn requeue_running(&self) -> Result<u64, StoreError> {
        Ok(sqlx::query("UPDATE jobs SET status = 'queued' WHERE status = 'running'")
            .execute(&self.pool)
            .await?
            .rows_affected())
    }

    /// Put one running job back in the queue (graceful shutdown).
    pub async fn requeue(&self, id: JobId) -> Result<(), StoreError> {
        sqlx::query("UPDATE jobs SET status = 'queued' WHERE id = ? AND status = 'running'")
            .bind(id.0)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    pub async fn request_cancel(&self, id: JobId) -> Result<CancelOutcome, StoreError> {
        let queued = sqlx::query(&format!(
            "UPDATE jobs SET status = 'cancelled', cancel_requested = 1, finished_at = {NOW} WHERE id = ? AND status = 'queued'"
        ))
        .bind(id.0)
        .execute(&self.pool)
        .await?;
        if queued.rows_affected() == 1 {
            return Ok(CancelOutcome::CancelledQueued);
        }
        let running = sqlx::query("UPDATE jobs SET cancel_requested = 1 WHERE id = ? AND status = 'running'")
            .bind(id.0)
            .execute(&self.pool)
            .await?;
        if running.rows_affected() == 1 {
            return Ok(CancelOutcome::Requested);
        }
        Ok(match self.job(id).await? {
            Some(job) => CancelOutcome::AlreadyFinished(job.status),
            None => CancelOutcome::NotFound,
        })
    }

    /// Mark a running job finished.
    pub async fn finish_job(&self, id: JobId, status: JobStatus, error: Option<&str>) -> Result<(), StoreError> {
        sqlx::query(&format!("UPDATE jobs SET status = ?, error = ?, finished_at = {NOW} WHERE id = ?"))
            .bind(status.as_str())
            .bind(error)
            .bind(id.0)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// Record a running job's progress (never backwards).
    pub async fn set_progress(&self, id: JobId, done: u64) -> Result<(), StoreError> {
        let mut conn = self.pool.acquire().await?;
        super::set_progress(&mut conn, id, done).await
    }

    pub async fn job_counts(&self) -> Result<Vec<(JobStatus, u64)>, StoreError> {
        let rows = sqlx::query("SELECT status, COUNT(*) AS n FROM jobs GROUP BY status").fetch_all(&self.pool).await?;
        rows.iter().map(|r| Ok((parse(r.try_get::<&str, _>("status")?)?, r.try_get::<i64, _>("n")? as u64))).collect()
    }
}

impl Store {
    /// Mark a job succeeded whose results are already stored.
    pub async fn complete_job(&self, id: JobId, done: u64) -> Result<(), StoreError> {
        let mut conn = self.pool.acquire().await?;
        super::mark_succeeded(&mut conn, id, done).await
    }
}
