//! The SQLite result store: jobs, weight vectors, training logs, evaluations and per-episode
//! outcomes. The only code that speaks SQL.
//!
//! Queries are checked at run time (no database is needed to build); the schema lives in
//! `migrations/` and is applied on open.

use std::str::FromStr;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use sqlx::query_builder::Separated;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteRow, SqliteSynchronous};
use sqlx::{QueryBuilder, Row, Sqlite, SqliteConnection, SqlitePool};

use crate::engine::dynamics::Outcome;
use crate::engine::evaluation::EpisodeRecord;
use crate::engine::policy::Method;
use crate::engine::stats::StatsAccumulator;
use crate::engine::training::{EpisodeLog, TrainerState};

pub type Id = i64;

/// The current time as stored: RFC 3339 in UTC with milliseconds.
const NOW: &str = "strftime('%Y-%m-%dT%H:%M:%fZ', 'now')";

/// SQLite's limit on bound parameters per statement is 32766; stay well below it.
const ROWS_PER_INSERT: usize = 1_000;

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("database error: {0}")]
    Database(#[from] sqlx::Error),
    #[error("migration failed: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("stored JSON is invalid: {0}")]
    Json(#[from] serde_json::Error),
    #[error("stored value is invalid: {0}")]
    Corrupt(String),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobKind {
    Train,
    Evaluate,
}

impl JobKind {
    pub fn as_str(self) -> &'static str {
        match self {
            JobKind::Train => "train",
            JobKind::Evaluate => "evaluate",
        }
    }
}

impl FromStr for JobKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "train" => Ok(JobKind::Train),
            "evaluate" => Ok(JobKind::Evaluate),
            _ => Err(format!("unknown job kind '{s}' (expected train or evaluate)")),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum JobStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl JobStatus {
    pub const ALL: [JobStatus; 5] =
        [JobStatus::Queued, JobStatus::Running, JobStatus::Succeeded, JobStatus::Failed, JobStatus::Cancelled];

    pub fn as_str(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Succeeded => "succeeded",
            JobStatus::Failed => "failed",
            JobStatus::Cancelled => "cancelled",
        }
    }

    pub fn is_finished(self) -> bool {
        matches!(self, JobStatus::Succeeded | JobStatus::Failed | JobStatus::Cancelled)
    }
}

impl FromStr for JobStatus {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        JobStatus::ALL.into_iter().find(|k| k.as_str() == s).ok_or_else(|| {
            format!("unknown status '{s}' (expected one of queued, running, succeeded, failed, cancelled)")
        })
    }
}

fn parse<T: FromStr<Err = String>>(s: &str) -> Result<T, StoreError> {
    s.parse().map_err(StoreError::Corrupt)
}

/// A job as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    pub id: Id,
    pub kind: JobKind,
    pub status: JobStatus,
    pub params: Value,
    pub progress_done: u64,
    pub progress_total: u64,
    pub error: Option<String>,
    pub cancel_requested: bool,
    pub checkpoint: Option<Value>,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    pub weights_id: Option<Id>,
    pub evaluation_id: Option<Id>,
}

const JOB_COLUMNS: &str = "j.id, j.kind, j.status, j.params, j.progress_done, j.progress_total, j.error, \
     j.cancel_requested, j.checkpoint, j.created_at, j.started_at, j.finished_at, \
     (SELECT w.id FROM weights w WHERE w.job_id = j.id) AS weights_id, \
     (SELECT e.id FROM evaluations e WHERE e.job_id = j.id) AS evaluation_id";

fn job_from_row(row: &SqliteRow) -> Result<Job, StoreError> {
    let checkpoint: Option<String> = row.try_get("checkpoint")?;
    Ok(Job {
        id: row.try_get("id")?,
        kind: parse(row.try_get::<&str, _>("kind")?)?,
        status: parse(row.try_get::<&str, _>("status")?)?,
        params: serde_json::from_str(row.try_get::<&str, _>("params")?)?,
        progress_done: row.try_get::<i64, _>("progress_done")? as u64,
        progress_total: row.try_get::<i64, _>("progress_total")? as u64,
        error: row.try_get("error")?,
        cancel_requested: row.try_get::<i64, _>("cancel_requested")? != 0,
        checkpoint: checkpoint.map(|c| serde_json::from_str(&c)).transpose()?,
        created_at: row.try_get("created_at")?,
        started_at: row.try_get("started_at")?,
        finished_at: row.try_get("finished_at")?,
        weights_id: row.try_get("weights_id")?,
        evaluation_id: row.try_get("evaluation_id")?,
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

/// A stored weight vector.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WeightsRecord {
    pub id: Id,
    pub job_id: Id,
    pub w: [f64; 4],
    pub params: Value,
    pub converged: bool,
    pub episodes: u64,
    pub last_delta_w: f64,
    pub summary: Value,
    pub created_at: String,
}

fn weights_from_row(row: &SqliteRow) -> Result<WeightsRecord, StoreError> {
    Ok(WeightsRecord {
        id: row.try_get("id")?,
        job_id: row.try_get("job_id")?,
        w: serde_json::from_str(row.try_get::<&str, _>("w")?)?,
        params: serde_json::from_str(row.try_get::<&str, _>("params")?)?,
        converged: row.try_get::<i64, _>("converged")? != 0,
        episodes: row.try_get::<i64, _>("episodes")? as u64,
        last_delta_w: row.try_get("last_delta_w")?,
        summary: serde_json::from_str(row.try_get::<&str, _>("summary")?)?,
        created_at: row.try_get("created_at")?,
    })
}

/// A stored evaluation with its job's status.
#[derive(Clone, Debug, PartialEq)]
pub struct EvaluationRecord {
    pub id: Id,
    pub job_id: Id,
    pub status: JobStatus,
    pub params: Value,
    pub methods: Vec<Method>,
    pub weights_id: Option<Id>,
    pub stats: Option<Value>,
    /// Mean decision time per stage by method (JSON), set with `stats`.
    pub decision_time: Option<Value>,
    pub created_at: String,
}

const EVALUATION_COLUMNS: &str =
    "e.id, e.job_id, j.status, e.params, e.methods, e.weights_id, e.stats, e.decision_time, e.created_at";

fn evaluation_from_row(row: &SqliteRow) -> Result<EvaluationRecord, StoreError> {
    let stats: Option<String> = row.try_get("stats")?;
    let decision_time: Option<String> = row.try_get("decision_time")?;
    Ok(EvaluationRecord {
        id: row.try_get("id")?,
        job_id: row.try_get("job_id")?,
        status: parse(row.try_get::<&str, _>("status")?)?,
        params: serde_json::from_str(row.try_get::<&str, _>("params")?)?,
        methods: serde_json::from_str(row.try_get::<&str, _>("methods")?)?,
        weights_id: row.try_get("weights_id")?,
        stats: stats.map(|s| serde_json::from_str(&s)).transpose()?,
        decision_time: decision_time.map(|s| serde_json::from_str(&s)).transpose()?,
        created_at: row.try_get("created_at")?,
    })
}

fn episode_from_row(row: &SqliteRow) -> Result<EpisodeRecord, StoreError> {
    Ok(EpisodeRecord {
        index: row.try_get::<i64, _>("idx")? as u64,
        method: parse(row.try_get::<&str, _>("method")?)?,
        outcome: parse(row.try_get::<&str, _>("outcome")?)?,
        stages: row.try_get::<i64, _>("stages")? as u32,
        final_time: row.try_get("final_time")?,
        decision_ns: row.try_get::<i64, _>("decision_ns")? as u64,
    })
}

/// Filters of `GET /v1/jobs`.
#[derive(Clone, Debug, Default)]
pub struct JobFilter {
    pub status: Option<JobStatus>,
    pub kind: Option<JobKind>,
}

/// Filters of `GET /v1/evaluations`.
#[derive(Clone, Debug, Default)]
pub struct EvaluationFilter {
    pub method: Option<Method>,
    pub pursuers: Option<u64>,
    pub evader_speed: Option<f64>,
    pub weights_id: Option<Id>,
}

/// Filters of `GET /v1/evaluations/{id}/episodes`.
#[derive(Clone, Debug, Default)]
pub struct EpisodeFilter {
    pub method: Option<Method>,
    pub outcome: Option<Outcome>,
    /// Only episodes after this (index, method) in (index, method) order.
    pub after: Option<(u64, Method)>,
}

/// Per-method totals of an evaluation's stored episodes, aggregated in SQL.
#[derive(Clone, Debug, PartialEq)]
pub struct OutcomeCounts {
    pub method: Method,
    pub totals: StatsAccumulator,
}

/// Insert `rows` in multi-row statements of at most [`ROWS_PER_INSERT`] rows each.
async fn insert_rows<T>(
    conn: &mut SqliteConnection,
    head: &'static str,
    rows: &[T],
    bind: impl Fn(&mut Separated<'_, '_, Sqlite, &'static str>, &T),
) -> Result<(), StoreError> {
    for chunk in rows.chunks(ROWS_PER_INSERT) {
        let mut q = QueryBuilder::<Sqlite>::new(head);
        q.push_values(chunk, |mut b, row| bind(&mut b, row));
        q.build().execute(&mut *conn).await?;
    }
    Ok(())
}

/// Mark a job succeeded with `done` units of work, which is then also its total (a training
/// run may end past its configured episodes).
async fn mark_succeeded(conn: &mut SqliteConnection, job_id: Id, done: u64) -> Result<(), StoreError> {
    sqlx::query(&format!(
        "UPDATE jobs SET status = 'succeeded', progress_done = ?1, progress_total = ?1, finished_at = {NOW} WHERE id = ?2"
    ))
    .bind(done as i64)
    .bind(job_id)
    .execute(conn)
    .await?;
    Ok(())
}

#[derive(Clone, Debug)]
pub struct Store {
    pool: SqlitePool,
}

impl Store {
    /// Open (creating if needed) the database at `url` (`sqlite://PATH`) and migrate it.
    pub async fn open(url: &str) -> Result<Store, StoreError> {
        let options = SqliteConnectOptions::from_str(url)?
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .busy_timeout(Duration::from_secs(10))
            .foreign_keys(true);
        let pool = SqlitePoolOptions::new().max_connections(8).connect_with(options).await?;
        sqlx::migrate!("./migrations").run(&pool).await?;
        Ok(Store { pool })
    }

    pub async fn ping(&self) -> Result<(), StoreError> {
        sqlx::query("SELECT 1").execute(&self.pool).await?;
        Ok(())
    }

    // ---- jobs ----

    /// Insert a training job.
    pub async fn insert_training_job(&self, params: &Value, total: u64) -> Result<Job, StoreError> {
        let id: Id = sqlx::query_scalar(&format!(
            "INSERT INTO jobs (kind, status, params, progress_total, created_at) VALUES ('train', 'queued', ?, ?, {NOW}) RETURNING id"
        ))
        .bind(params.to_string())
        .bind(total as i64)
        .fetch_one(&self.pool)
        .await?;
        self.job(id).await?.ok_or_else(|| StoreError::Corrupt("inserted job vanished".into()))
    }

    /// Insert an evaluation job and its evaluation row in one transaction.
    pub async fn insert_evaluation_job(
        &self,
        params: &Value,
        total: u64,
        methods: &[Method],
        pursuers: u64,
        evader_speed: f64,
        weights_id: Option<Id>,
    ) -> Result<Job, StoreError> {
        let mut tx = self.pool.begin().await?;
        let id: Id = sqlx::query_scalar(&format!(
            "INSERT INTO jobs (kind, status, params, progress_total, created_at) VALUES ('evaluate', 'queued', ?, ?, {NOW}) RETURNING id"
        ))
        .bind(params.to_string())
        .bind(total as i64)
        .fetch_one(&mut *tx)
        .await?;
        sqlx::query(&format!(
            "INSERT INTO evaluations (job_id, params, methods, pursuers, evader_speed, weights_id, created_at) VALUES (?, ?, ?, ?, ?, ?, {NOW})"
        ))
        .bind(id)
        .bind(params.to_string())
        .bind(serde_json::to_string(methods)?)
        .bind(pursuers as i64)
        .bind(evader_speed)
        .bind(weights_id)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        self.job(id).await?.ok_or_else(|| StoreError::Corrupt("inserted job vanished".into()))
    }

    pub async fn job(&self, id: Id) -> Result<Option<Job>, StoreError> {
        let row = sqlx::query(&format!("SELECT {JOB_COLUMNS} FROM jobs j WHERE j.id = ?"))
            .bind(id)
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(job_from_row).transpose()
    }

    /// Jobs newest first, after the cursor id.
    pub async fn jobs(&self, filter: &JobFilter, limit: u32, before: Option<Id>) -> Result<Vec<Job>, StoreError> {
        let mut q = QueryBuilder::<Sqlite>::new(format!("SELECT {JOB_COLUMNS} FROM jobs j WHERE 1 = 1"));
        if let Some(status) = filter.status {
            q.push(" AND j.status = ").push_bind(status.as_str());
        }
        if let Some(kind) = filter.kind {
            q.push(" AND j.kind = ").push_bind(kind.as_str());
        }
        if let Some(before) = before {
            q.push(" AND j.id < ").push_bind(before);
        }
        q.push(" ORDER BY j.id DESC LIMIT ").push_bind(i64::from(limit));
        q.build().fetch_all(&self.pool).await?.iter().map(job_from_row).collect()
    }

    /// Take the oldest queued job and mark it running.
    pub async fn claim_next_queued(&self) -> Result<Option<Job>, StoreError> {
        let id: Option<Id> = sqlx::query_scalar(&format!(
            "UPDATE jobs SET status = 'running', started_at = COALESCE(started_at, {NOW}) \
             WHERE id = (SELECT id FROM jobs WHERE status = 'queued' ORDER BY id LIMIT 1) RETURNING id"
        ))
        .fetch_optional(&self.pool)
        .await?;
        match id {
            Some(id) => self.job(id).await,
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
    pub async fn requeue(&self, id: Id) -> Result<(), StoreError> {
        sqlx::query("UPDATE jobs SET status = 'queued' WHERE id = ? AND status = 'running'")
            .bind(id)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    pub async fn request_cancel(&self, id: Id) -> Result<CancelOutcome, StoreError> {
        let queued = sqlx::query(&format!(
            "UPDATE jobs SET status = 'cancelled', cancel_requested = 1, finished_at = {NOW} WHERE id = ? AND status = 'queued'"
        ))
        .bind(id)
        .execute(&self.pool)
        .await?;
        if queued.rows_affected() == 1 {
            return Ok(CancelOutcome::CancelledQueued);
        }
        let running = sqlx::query("UPDATE jobs SET cancel_requested = 1 WHERE id = ? AND status = 'running'")
            .bind(id)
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
    pub async fn finish_job(&self, id: Id, status: JobStatus, error: Option<&str>) -> Result<(), StoreError> {
        sqlx::query(&format!("UPDATE jobs SET status = ?, error = ?, finished_at = {NOW} WHERE id = ?"))
            .bind(status.as_str())
            .bind(error)
            .bind(id)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    pub async fn job_counts(&self) -> Result<Vec<(JobStatus, u64)>, StoreError> {
        let rows = sqlx::query("SELECT status, COUNT(*) AS n FROM jobs GROUP BY status").fetch_all(&self.pool).await?;
        rows.iter().map(|r| Ok((parse(r.try_get::<&str, _>("status")?)?, r.try_get::<i64, _>("n")? as u64))).collect()
    }

    // ---- training ----

    /// Store a run of training episodes and the trainer state after them, atomically.
    pub async fn save_training_progress(
        &self,
        job_id: Id,
        logs: &[EpisodeLog],
        state: &TrainerState,
    ) -> Result<(), StoreError> {
        let mut tx = self.pool.begin().await?;
        insert_rows(
            &mut tx,
            "INSERT INTO training_log (job_id, episode, outcome, stages, ret, delta_w) ",
            logs,
            |b, log| {
                b.push_bind(job_id)
                    .push_bind(log.episode as i64)
                    .push_bind(log.outcome.as_str())
                    .push_bind(i64::from(log.stages))
                    .push_bind(log.episode_return)
                    .push_bind(log.delta_w);
            },
        )
        .await?;
        // A run past its configured episodes (not yet converged) grows its total with it.
        sqlx::query("UPDATE jobs SET checkpoint = ?1, progress_done = ?2, progress_total = MAX(progress_total, ?2) WHERE id = ?3")
            .bind(serde_json::to_string(state)?)
            .bind(state.episodes_done as i64)
            .bind(job_id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    /// Drop log rows past the checkpoint (none exist unless the database was edited by hand).
    pub async fn truncate_training_log(&self, job_id: Id, episodes_done: u64) -> Result<(), StoreError> {
        sqlx::query("DELETE FROM training_log WHERE job_id = ? AND episode >= ?")
            .bind(job_id)
            .bind(episodes_done as i64)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// Store the finished run's weights and mark the job succeeded, atomically.
    #[allow(clippy::too_many_arguments)]
    pub async fn complete_training(
        &self,
        job_id: Id,
        w: [f64; 4],
        params: &Value,
        converged: bool,
        episodes: u64,
        last_delta_w: f64,
        summary: &Value,
    ) -> Result<Id, StoreError> {
        let mut tx = self.pool.begin().await?;
        let id: Id = sqlx::query_scalar(&format!(
            "INSERT INTO weights (job_id, w, params, converged, episodes, last_delta_w, summary, created_at) \
             VALUES (?, ?, ?, ?, ?, ?, ?, {NOW}) RETURNING id"
        ))
        .bind(job_id)
        .bind(serde_json::to_string(&w)?)
        .bind(params.to_string())
        .bind(converged)
        .bind(episodes as i64)
        .bind(last_delta_w)
        .bind(summary.to_string())
        .fetch_one(&mut *tx)
        .await?;
        mark_succeeded(&mut tx, job_id, episodes).await?;
        tx.commit().await?;
        Ok(id)
    }

    pub async fn weights(&self, id: Id) -> Result<Option<WeightsRecord>, StoreError> {
        let row = sqlx::query("SELECT * FROM weights WHERE id = ?").bind(id).fetch_optional(&self.pool).await?;
        row.as_ref().map(weights_from_row).transpose()
    }

    pub async fn weights_list(&self, limit: u32, before: Option<Id>) -> Result<Vec<WeightsRecord>, StoreError> {
        let rows = sqlx::query("SELECT * FROM weights WHERE id < ? ORDER BY id DESC LIMIT ?")
            .bind(before.unwrap_or(Id::MAX))
            .bind(i64::from(limit))
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(weights_from_row).collect()
    }

    /// Training log of a job, from episode `from`.
    pub async fn training_log(&self, job_id: Id, from: u64, limit: u32) -> Result<Vec<EpisodeLog>, StoreError> {
        let rows = sqlx::query(
            "SELECT episode, outcome, stages, ret, delta_w FROM training_log WHERE job_id = ? AND episode >= ? ORDER BY episode LIMIT ?",
        )
        .bind(job_id)
        .bind(from as i64)
        .bind(i64::from(limit))
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(EpisodeLog {
                    episode: r.try_get::<i64, _>("episode")? as u64,
                    outcome: parse(r.try_get::<&str, _>("outcome")?)?,
                    stages: r.try_get::<i64, _>("stages")? as u32,
                    episode_return: r.try_get("ret")?,
                    delta_w: r.try_get("delta_w")?,
                })
            })
            .collect()
    }

    // ---- evaluations ----

    /// Store one batch of episode outcomes and the progress after it, atomically.
    pub async fn store_episodes(
        &self,
        job_id: Id,
        evaluation_id: Id,
        records: &[EpisodeRecord],
        done: u64,
    ) -> Result<(), StoreError> {
        let mut tx = self.pool.begin().await?;
        let head = "INSERT INTO episodes (evaluation_id, idx, method, outcome, stages, final_time, decision_ns) ";
        insert_rows(&mut tx, head, records, |b, r| {
            b.push_bind(evaluation_id)
                .push_bind(r.index as i64)
                .push_bind(r.method.as_str())
                .push_bind(r.outcome.as_str())
                .push_bind(i64::from(r.stages))
                .push_bind(r.final_time)
                .push_bind(r.decision_ns as i64);
        })
        .await?;
        sqlx::query("UPDATE jobs SET progress_done = ? WHERE id = ?")
            .bind(done as i64)
            .bind(job_id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    /// Episodes of an evaluation in (index, method) order, from `after` (exclusive).
    pub async fn episodes(
        &self,
        evaluation_id: Id,
        filter: &EpisodeFilter,
        limit: u32,
    ) -> Result<Vec<EpisodeRecord>, StoreError> {
        let mut q = QueryBuilder::<Sqlite>::new(
            "SELECT idx, method, outcome, stages, final_time, decision_ns FROM episodes WHERE evaluation_id = ",
        );
        q.push_bind(evaluation_id);
        if let Some(method) = filter.method {
            q.push(" AND method = ").push_bind(method.as_str());
        }
        if let Some(outcome) = filter.outcome {
            q.push(" AND outcome = ").push_bind(outcome.as_str());
        }
        if let Some((idx, method)) = filter.after {
            q.push(" AND (idx, method) > (").push_bind(idx as i64).push(", ").push_bind(method.as_str()).push(")");
        }
        q.push(" ORDER BY idx, method LIMIT ").push_bind(i64::from(limit));
        q.build().fetch_all(&self.pool).await?.iter().map(episode_from_row).collect()
    }

    /// Stored episodes with index in `from..to`, in the order the engine folds them (for
    /// resuming an evaluation a page at a time).
    pub async fn episodes_in_range(
        &self,
        evaluation_id: Id,
        from: u64,
        to: u64,
    ) -> Result<Vec<EpisodeRecord>, StoreError> {
        let rows = sqlx::query(
            "SELECT idx, method, outcome, stages, final_time, decision_ns FROM episodes \
             WHERE evaluation_id = ? AND idx >= ? AND idx < ? ORDER BY idx, method",
        )
        .bind(evaluation_id)
        .bind(from as i64)
        .bind(to as i64)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(episode_from_row).collect()
    }

    /// Per-method counts aggregated in SQL (for evaluations still running).
    pub async fn outcome_counts(&self, evaluation_id: Id) -> Result<Vec<OutcomeCounts>, StoreError> {
        let rows = sqlx::query(
            "SELECT method, COUNT(*) AS n, \
                    SUM(outcome = 'captured') AS captured, SUM(outcome = 'reached') AS reached, \
                    SUM(outcome = 'timeout') AS timeout, SUM(stages) AS stage_sum, \
                    COALESCE(SUM(CASE WHEN outcome = 'reached' THEN final_time END), 0.0) AS success_time_sum, \
                    SUM(decision_ns) AS decision_ns_sum \
             FROM episodes WHERE evaluation_id = ? GROUP BY method ORDER BY method",
        )
        .bind(evaluation_id)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(OutcomeCounts {
                    method: parse(r.try_get::<&str, _>("method")?)?,
                    totals: StatsAccumulator {
                        episodes: r.try_get::<i64, _>("n")? as u64,
                        captured: r.try_get::<i64, _>("captured")? as u64,
                        reached: r.try_get::<i64, _>("reached")? as u64,
                        timeout: r.try_get::<i64, _>("timeout")? as u64,
                        stage_sum: r.try_get::<i64, _>("stage_sum")? as u64,
                        success_time_sum: r.try_get("success_time_sum")?,
                        decision_ns_sum: r.try_get::<i64, _>("decision_ns_sum")? as u64,
                    },
                })
            })
            .collect()
    }

    /// Store the final statistics and decision times and mark the job succeeded, atomically.
    pub async fn complete_evaluation(
        &self,
        job_id: Id,
        evaluation_id: Id,
        stats: &Value,
        decision_time: &Value,
        done: u64,
    ) -> Result<(), StoreError> {
        let mut tx = self.pool.begin().await?;
        sqlx::query("UPDATE evaluations SET stats = ?, decision_time = ? WHERE id = ?")
            .bind(stats.to_string())
            .bind(decision_time.to_string())
            .bind(evaluation_id)
            .execute(&mut *tx)
            .await?;
        mark_succeeded(&mut tx, job_id, done).await?;
        tx.commit().await?;
        Ok(())
    }

    pub async fn evaluation(&self, id: Id) -> Result<Option<EvaluationRecord>, StoreError> {
        let row = sqlx::query(&format!(
            "SELECT {EVALUATION_COLUMNS} FROM evaluations e JOIN jobs j ON j.id = e.job_id WHERE e.id = ?"
        ))
        .bind(id)
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(evaluation_from_row).transpose()
    }

    pub async fn evaluations(
        &self,
        filter: &EvaluationFilter,
        limit: u32,
        before: Option<Id>,
    ) -> Result<Vec<EvaluationRecord>, StoreError> {
        let mut q = QueryBuilder::<Sqlite>::new(format!(
            "SELECT {EVALUATION_COLUMNS} FROM evaluations e JOIN jobs j ON j.id = e.job_id WHERE 1 = 1"
        ));
        if let Some(method) = filter.method {
            q.push(" AND EXISTS (SELECT 1 FROM json_each(e.methods) WHERE value = ")
                .push_bind(method.as_str())
                .push(")");
        }
        if let Some(n) = filter.pursuers {
            q.push(" AND e.pursuers = ").push_bind(n as i64);
        }
        if let Some(v) = filter.evader_speed {
            q.push(" AND e.evader_speed = ").push_bind(v);
        }
        if let Some(w) = filter.weights_id {
            q.push(" AND e.weights_id = ").push_bind(w);
        }
        if let Some(before) = before {
            q.push(" AND e.id < ").push_bind(before);
        }
        q.push(" ORDER BY e.id DESC LIMIT ").push_bind(i64::from(limit));
        q.build().fetch_all(&self.pool).await?.iter().map(evaluation_from_row).collect()
    }

    /// The evaluation of a job.
    pub async fn evaluation_of_job(&self, job_id: Id) -> Result<Option<EvaluationRecord>, StoreError> {
        let row = sqlx::query(&format!(
            "SELECT {EVALUATION_COLUMNS} FROM evaluations e JOIN jobs j ON j.id = e.job_id WHERE e.job_id = ?"
        ))
        .bind(job_id)
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(evaluation_from_row).transpose()
    }
}
