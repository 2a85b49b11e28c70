//! Workers and leases: how several processes share the queue.
//!
//! A process that runs jobs registers as a worker. It claims a job (the oldest queued one, or a
//! running one whose lease expired) under a fresh lease token and an expiry, and its heartbeat
//! extends the leases it still holds. Every write of a running job checks its lease in the
//! same transaction ([`check_lease`]), so a worker that lost its lease (it stalled past the
//! expiry and another took the job over) changes nothing.

use serde::Serialize;

use super::db::{args, DbRow, Dialect};
use super::writes::{lease_cleared, new_token, Lease, UNITS_WORK};
use super::{Job, Store, StoreError};
use crate::domain::{JobId, WorkerId};

/// Who a worker is, as it registers.
#[derive(Clone, Debug)]
pub struct WorkerInfo {
    pub name: String,
    pub host: String,
    pub pid: u32,
    pub threads: usize,
}

/// A worker as `GET /v1/workers` shows it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WorkerRecord {
    pub id: WorkerId,
    pub name: String,
    pub host: String,
    pub pid: u64,
    pub threads: u64,
    pub started_at: String,
    pub last_heartbeat: String,
    /// Running jobs it holds under an unexpired lease.
    pub jobs_held: u64,
    /// Units it computes under an unexpired lease: of the jobs it holds, and of others' jobs
    /// it helps with.
    pub units_held: u64,
    pub jobs_done: u64,
    pub episodes_stored: u64,
}

/// What a heartbeat found of one held lease.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct HeldLease {
    pub lease: Lease,
    pub cancel_requested: bool,
}

fn worker_columns(d: &Dialect) -> String {
    format!(
        "w.id, w.name, w.host, w.pid, w.threads, {}, {}, w.jobs_done, w.episodes, \
         (SELECT COUNT(*) FROM jobs j WHERE j.worker_id = w.id AND j.status = 'running' AND j.lease_expires_at > {now}) AS jobs_held, \
         (SELECT COUNT(*) FROM units u WHERE u.worker_id = w.id AND u.status = 'running' AND u.lease_expires_at > {now}) AS units_held",
        (d.timestamp_text)("w.started_at"),
        (d.timestamp_text)("w.heartbeat_at"),
        now = d.now,
    )
}

fn worker_from_row(row: &DbRow) -> Result<WorkerRecord, StoreError> {
    Ok(WorkerRecord {
        id: WorkerId(row.get("id")?),
        name: row.get("name")?,
        host: row.get("host")?,
        pid: row.count("pid")?,
        threads: row.count("threads")?,
        started_at: row.get("started_at")?,
        last_heartbeat: row.get("heartbeat_at")?,
        jobs_held: row.count("jobs_held")?,
        units_held: row.count("units_held")?,
        jobs_done: row.count("jobs_done")?,
        episodes_stored: row.count("episodes")?,
    })
}

impl Store {
    pub async fn register_worker(&self, info: &WorkerInfo) -> Result<WorkerId, StoreError> {
        let now = self.db.dialect().now;
        let sql = format!(
            "INSERT INTO workers (name, host, pid, threads, started_at, heartbeat_at) VALUES ($1, $2, $3, $4, {now}, {now}) RETURNING id"
        );
        let mut tx = self.db.begin().await?;
        let row = tx
            .fetch_one(&sql, args![info.name.clone(), info.host.clone(), i64::from(info.pid), info.threads as i64])
            .await?;
        tx.commit().await?;
        Ok(WorkerId(row.get("id")?))
    }

    /// Mark a worker stopped (it releases its leases itself first).
    pub async fn stop_worker(&self, worker: WorkerId) -> Result<(), StoreError> {
        let sql = format!("UPDATE workers SET stopped_at = {} WHERE id = $1", self.db.dialect().now);
        self.db.execute(&sql, args![worker.0]).await?;
        Ok(())
    }

    /// Claim the oldest job that is queued or whose lease expired, for `worker`, under a new
    /// lease of `lease_seconds`. A job whose lease `worker` itself let expire is left to the
    /// others: its run here may still be going, and stops when its heartbeat finds the lease
    /// gone.
    pub async fn claim_job(&self, worker: WorkerId, lease_seconds: f64) -> Result<Option<(Job, Lease)>, StoreError> {
        let d = self.db.dialect();
        let token = new_token();
        let sql = format!(
            "UPDATE jobs SET status = 'running', started_at = COALESCE(started_at, {now}), worker_id = $1, \
                 lease_token = $2, lease_expires_at = {expiry} \
             WHERE id = (SELECT id FROM jobs \
                         WHERE status = 'queued' \
                            OR (status = 'running' AND (lease_expires_at IS NULL OR lease_expires_at < {now}) \
                                AND (worker_id IS NULL OR worker_id <> $1)) \
                         ORDER BY id LIMIT 1{skip}) \
             RETURNING id",
            now = d.now,
            expiry = (d.later)("$3"),
            skip = (d.skip_locked)("jobs"),
        );
        let mut tx = self.db.begin().await?;
        let claimed = tx.fetch_optional(&sql, args![worker.0, token.clone(), lease_seconds]).await?;
        tx.commit().await?;
        let Some(row) = claimed else { return Ok(None) };
        let id = JobId(row.get("id")?);
        let job = self.job(id).await?.ok_or_else(|| StoreError::Corrupt(format!("claimed job {id} vanished")))?;
        Ok(Some((job, Lease { job: id, token, unit: None })))
    }

    /// Extend the leases `worker` holds by `lease_seconds`, record the work each has done so
    /// far (`progress`, in its job's measure: a holder's count of the job, a unit's of itself)
    /// and the worker's heartbeat. Returns the leases it still holds, with their jobs' cancel
    /// flags; a lease missing from the answer was lost (expired and taken over, or the job
    /// ended).
    ///
    /// A holder's beat raises its job's progress to the larger of its own count and the sum
    /// of the job's units, so the work of helpers shows in the job within a beat; progress is
    /// never lowered.
    pub async fn heartbeat(
        &self,
        worker: WorkerId,
        leases: &[(Lease, u64)],
        lease_seconds: f64,
    ) -> Result<Vec<HeldLease>, StoreError> {
        let d = self.db.dialect();
        let mut tx = self.db.begin().await?;
        // Job rows before the worker's row: the order every write transaction of a job takes
        // them in (its lease check, then its worker's counters), so the two never deadlock.
        // The units' sum is a plain read: it locks none of their rows.
        let sql = format!(
            "UPDATE jobs SET lease_expires_at = {later}, \
                 progress_done = {max}(progress_done, $4, {units_work}) \
             WHERE id = $2 AND lease_token = $3 AND status = 'running' \
             RETURNING cancel_requested",
            later = (d.later)("$1"),
            max = d.greatest,
            units_work = UNITS_WORK,
        );
        // A job's units held under its token, and helpers' units, after the job rows.
        let job_units = format!(
            "UPDATE units SET lease_expires_at = {} WHERE job_id = $2 AND lease_token = $3 AND status = 'running'",
            (d.later)("$1")
        );
        let unit_sql = format!(
            "UPDATE units SET lease_expires_at = {}, progress = {}(progress, $4) \
             WHERE id = $2 AND lease_token = $3 AND status = 'running' \
             RETURNING (SELECT cancel_requested FROM jobs WHERE jobs.id = units.job_id) AS cancel_requested",
            (d.later)("$1"),
            d.greatest,
        );
        let mut held = Vec::new();
        for (lease, done) in leases.iter().filter(|l| l.0.unit.is_none()) {
            let row =
                tx.fetch_optional(&sql, args![lease_seconds, lease.job.0, lease.token.clone(), *done as i64]).await?;
            if let Some(row) = row {
                held.push(HeldLease { lease: lease.clone(), cancel_requested: row.get("cancel_requested")? });
                tx.execute(&job_units, args![lease_seconds, lease.job.0, lease.token.clone()]).await?;
            }
        }
        for (lease, done) in leases.iter().filter(|l| l.0.unit.is_some()) {
            let unit = lease.unit.expect("filtered");
            let row =
                tx.fetch_optional(&unit_sql, args![lease_seconds, unit, lease.token.clone(), *done as i64]).await?;
            if let Some(row) = row {
                held.push(HeldLease { lease: lease.clone(), cancel_requested: row.get("cancel_requested")? });
            }
        }
        tx.execute(&format!("UPDATE workers SET heartbeat_at = {} WHERE id = $1", d.now), args![worker.0]).await?;
        tx.commit().await?;
        Ok(held)
    }

    /// Put a running job (or a helper's unit) back in the queue and end its lease (a worker
    /// stopping gracefully). A job's units taken under its token go back with it.
    pub async fn release(&self, lease: &Lease) -> Result<(), StoreError> {
        let mut tx = self.db.begin().await?;
        let units = format!(
            "UPDATE units SET status = 'queued', worker_id = NULL, {} WHERE lease_token = $1 AND status = 'running'",
            lease_cleared()
        );
        if lease.unit.is_none() {
            // Its progress keeps what its units did: the run that resumes it starts from there.
            let sql = format!(
                "UPDATE jobs SET status = 'queued', worker_id = NULL, {}, progress_done = {}(progress_done, {}) \
                 WHERE id = $1 AND lease_token = $2 AND status = 'running'",
                lease_cleared(),
                self.db.dialect().greatest,
                UNITS_WORK,
            );
            tx.execute(&sql, args![lease.job.0, lease.token.clone()]).await?;
        }
        tx.execute(&units, args![lease.token.clone()]).await?;
        tx.commit().await
    }

    /// Workers whose heartbeat is at most `within_seconds` old, newest first.
    pub async fn live_workers(&self, within_seconds: f64) -> Result<Vec<WorkerRecord>, StoreError> {
        let d = self.db.dialect();
        let sql = format!(
            "SELECT {} FROM workers w WHERE w.stopped_at IS NULL AND w.heartbeat_at > {} ORDER BY w.id DESC",
            worker_columns(d),
            (d.later)("$1")
        );
        let rows = self.db.fetch_all(&sql, args![-within_seconds]).await?;
        rows.iter().map(worker_from_row).collect()
    }
    /// The other processes' notices (see [`Db::listen`]): false where the backend carries none.
    pub async fn listen(
        &self,
        on_job: impl Fn() + Send + 'static,
        on_cancel: impl Fn(JobId) + Send + 'static,
    ) -> Result<bool, StoreError> {
        self.db.listen(on_job, on_cancel).await
    }
}
