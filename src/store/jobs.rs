//! The job queue: typed specs, status, progress, cancellation and checkpoints.

use serde_json::Value;

use super::db::{args, Arg, Notice, Sql};
use super::job_row::{job_columns, job_from_row, Job};
use super::writes::{lease_cleared, leased, mark_succeeded, Lease, UNITS_WORK};
use super::{Store, StoreError};
use crate::domain::{JobId, JobKind, JobSpec, JobStatus};

/// Where a job stands, without its parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct JobState {
    pub id: JobId,
    pub status: JobStatus,
    pub progress_done: u64,
    pub progress_total: u64,
}

/// What a submission found.
#[derive(Clone, Debug, PartialEq)]
pub enum Admission {
    Queued(Box<Job>),
    /// The queue already holds this many jobs (at least the limit); nothing was stored.
    QueueFull(u64),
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

/// What a user submitted beside the resolved spec: the job's name and its parameters as sent.
#[derive(Clone, Debug, Default)]
pub struct Submitted {
    pub name: Option<String>,
    pub input: Option<Value>,
}

/// Filters of `GET /v1/jobs`.
#[derive(Clone, Debug, Default)]
pub struct JobFilter {
    pub status: Option<JobStatus>,
    pub kind: Option<JobKind>,
    /// Jobs whose name contains this text (case-insensitive).
    pub name: Option<String>,
}

impl Store {
    /// Queue a job, with its evaluation or study row, in one transaction.
    /// Queue a job, however many wait.
    pub async fn insert_job(&self, spec: &JobSpec) -> Result<Job, StoreError> {
        match self.submit_job(spec, &Submitted::default(), u64::MAX).await? {
            Admission::Queued(job) => Ok(*job),
            Admission::QueueFull(n) => Err(StoreError::Corrupt(format!("{n} jobs wait, more than any queue holds"))),
        }
    }

    /// Queue a job unless `max_queued` jobs already wait: the count and the insert are one
    /// atomic step, so concurrent submissions never overfill the queue.
    pub async fn submit_job(
        &self,
        spec: &JobSpec,
        submitted: &Submitted,
        max_queued: u64,
    ) -> Result<Admission, StoreError> {
        let now = self.db.dialect().now;
        let mut tx = self.db.begin().await?;
        // Submissions take turns (each backend's way), so the bound checked below holds.
        tx.serialize_submissions().await?;
        let sql = format!(
            "INSERT INTO jobs (kind, status, spec, progress_total, created_at, name, input) \
             VALUES ($1, 'queued', $2, $3, {now}, $4, $5) RETURNING id"
        );
        let args = vec![
            spec.kind().as_str().into(),
            Arg::json(spec)?,
            (spec.progress_total() as i64).into(),
            submitted.name.clone().into(),
            Arg::Json(submitted.input.clone()),
        ];
        let row = tx.fetch_one(&sql, args).await?;
        let id = JobId(row.get("id")?);
        let waiting = tx.fetch_one("SELECT COUNT(*) AS n FROM jobs WHERE status = 'queued'", Vec::new()).await?;
        let before = waiting.count("n")?.saturating_sub(1);
        if before >= max_queued {
            // Dropped uncommitted: rolled back.
            return Ok(Admission::QueueFull(before));
        }
        match spec {
            JobSpec::Train(_) => {}
            JobSpec::Evaluate(params) => {
                super::evaluations::insert_evaluation(&mut tx, &self.db, id, params, None, None).await?;
                // One evaluation per policy, on the same games, after the job's own.
                for (k, policy) in params.policies.iter().enumerate() {
                    let of_policy = params.of_policy(k);
                    super::evaluations::insert_evaluation(&mut tx, &self.db, id, &of_policy, None, Some(policy.id))
                        .await?;
                }
                super::units::create_evaluation_units(&mut tx, id, params.episodes, self.unit_episodes).await?;
            }
            JobSpec::Study(params) => {
                let sql = format!("INSERT INTO studies (job_id, name, created_at) VALUES ($1, $2, {now})");
                tx.execute(&sql, args![id.0, params.name.clone()]).await?;
                super::units::create_study_units(&mut tx, id, params, self.unit_episodes).await?;
            }
        }
        // Read back inside the transaction: once it commits, a worker may claim the job at
        // once, and the submitter is answered with the job as queued.
        let sql = format!("SELECT {} FROM jobs j WHERE j.id = $1", job_columns(self.db.dialect()));
        let job = tx.fetch_one(&sql, args![id.0]).await.and_then(|row| job_from_row(&row))?;
        // Idle workers of other processes wake at once (PostgreSQL delivers on commit).
        tx.notify(Notice::JobQueued).await?;
        tx.commit().await?;
        Ok(Admission::Queued(Box::new(job)))
    }

    pub async fn job(&self, id: JobId) -> Result<Option<Job>, StoreError> {
        let sql = format!("SELECT {} FROM jobs j WHERE j.id = $1", job_columns(self.db.dialect()));
        let row = self.db.fetch_optional(&sql, args![id.0]).await?;
        row.as_ref().map(job_from_row).transpose()
    }

    /// Where the newest `limit` jobs stand, newest first: a light read (no parameters) for
    /// those who follow them closely.
    pub async fn job_states(&self, limit: u32) -> Result<Vec<JobState>, StoreError> {
        let sql = "SELECT id, status, progress_done, progress_total FROM jobs ORDER BY id DESC LIMIT $1";
        let rows = self.db.fetch_all(sql, args![i64::from(limit)]).await?;
        rows.iter()
            .map(|row| {
                Ok(JobState {
                    id: JobId(row.get("id")?),
                    status: row.parsed("status")?,
                    progress_done: row.count("progress_done")?,
                    progress_total: row.count("progress_total")?,
                })
            })
            .collect()
    }

    /// Jobs newest first, after the cursor id.
    pub async fn jobs(&self, filter: &JobFilter, limit: u32, before: Option<JobId>) -> Result<Vec<Job>, StoreError> {
        let mut q = Sql::new(format!("SELECT {} FROM jobs j WHERE 1 = 1", job_columns(self.db.dialect())));
        if let Some(status) = filter.status {
            q.push(" AND j.status = ").bind(status.as_str());
        }
        if let Some(kind) = filter.kind {
            q.push(" AND j.kind = ").bind(kind.as_str());
        }
        if let Some(name) = &filter.name {
            // A substring, its LIKE wildcards taken literally.
            let pattern =
                format!("%{}%", name.to_lowercase().replace('\\', "\\\\").replace('%', "\\%").replace('_', "\\_"));
            q.push(" AND LOWER(j.name) LIKE ").bind(pattern).push(" ESCAPE '\\'");
        }
        if let Some(before) = before {
            q.push(" AND j.id < ").bind(before.0);
        }
        q.push(" ORDER BY j.id DESC LIMIT ").bind(i64::from(limit));
        self.db.run(&q).await?.iter().map(job_from_row).collect()
    }

    pub async fn request_cancel(&self, id: JobId) -> Result<CancelOutcome, StoreError> {
        let sql = format!(
            "UPDATE jobs SET status = 'cancelled', cancel_requested = TRUE, finished_at = {} WHERE id = $1 AND status = 'queued'",
            self.db.dialect().now
        );
        if self.db.execute(&sql, args![id.0]).await? == 1 {
            return Ok(CancelOutcome::CancelledQueued);
        }
        let sql = "UPDATE jobs SET cancel_requested = TRUE WHERE id = $1 AND status = 'running'";
        let mut tx = self.db.begin().await?;
        if tx.execute(sql, args![id.0]).await? == 1 {
            // The worker holding it, in whatever process, stops at once.
            tx.notify(Notice::CancelRequested(id)).await?;
            tx.commit().await?;
            return Ok(CancelOutcome::Requested);
        }
        tx.commit().await?;
        Ok(match self.job(id).await? {
            Some(job) => CancelOutcome::AlreadyFinished(job.status),
            None => CancelOutcome::NotFound,
        })
    }

    /// Mark a running job finished (failed or cancelled), ending its lease.
    /// End a running job as `status` (cancelled or failed), with its progress raised to `done`
    /// (the holder's count) or its units' work, whichever is more.
    pub async fn finish_job(
        &self,
        lease: &Lease,
        status: JobStatus,
        error: Option<&str>,
        done: u64,
    ) -> Result<(), StoreError> {
        let mut tx = leased(&self.db, lease).await?;
        let d = self.db.dialect();
        let sql = format!(
            "UPDATE jobs SET status = $1, error = $2, finished_at = {now}, {cleared}, \
                 progress_done = {max}(progress_done, $4, {units_work}) WHERE id = $3",
            now = d.now,
            cleared = lease_cleared(),
            max = d.greatest,
            units_work = UNITS_WORK,
        );
        tx.execute(&sql, args![status.as_str(), error.map(str::to_string), lease.job.0, done as i64]).await?;
        tx.commit().await
    }

    /// Notify other processes on PostgreSQL (delivered when `tx` commits); nothing on SQLite.
    pub async fn job_counts(&self) -> Result<Vec<(JobStatus, u64)>, StoreError> {
        let rows = self.db.fetch_all("SELECT status, COUNT(*) AS n FROM jobs GROUP BY status", Vec::new()).await?;
        rows.iter().map(|r| Ok((r.parsed("status")?, r.count("n")?))).collect()
    }

    /// Mark a job succeeded whose results are already stored.
    pub async fn complete_job(&self, lease: &Lease, done: u64) -> Result<(), StoreError> {
        let mut tx = leased(&self.db, lease).await?;
        mark_succeeded(&mut tx, &self.db, lease, done).await?;
        tx.commit().await
    }
}
