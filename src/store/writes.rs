//! What every write of a running job obeys, below the resources that write: its lease is
//! checked first in the same transaction, its progress (the job's and each unit's) only rises,
//! and its episodes and done marks are counted to the worker that holds it. The queue, the
//! units, the trainings and the evaluations all write through these functions, and this file
//! uses none of theirs.

use super::db::{args, Db, Tx};
use super::StoreError;
use crate::domain::{EvaluationId, JobId, UnitId};
use crate::engine::evaluation::EpisodeRecord;

/// A worker's hold on a running job: writes of the job must present it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Lease {
    pub job: JobId,
    pub token: String,
    /// A helper's lease is on one unit (shard) of the job; a holder's on the whole job.
    pub unit: Option<UnitId>,
}

/// A new lease token: 128 random bits.
pub(super) fn new_token() -> String {
    format!("{:032x}", rand::random::<u128>())
}

/// Fail with [`StoreError::LeaseLost`] unless `lease` still holds its job (running, same
/// token), or its unit for a helper's lease. Called first in every write transaction of a
/// running job; the update locks the job's (or the unit's) row, so a takeover waits for this
/// transaction and then sees what it wrote.
pub(super) async fn check_lease(tx: &mut Tx, lease: &Lease) -> Result<(), StoreError> {
    if let Some(unit) = lease.unit {
        return check_unit_lease(tx, lease, unit, false).await;
    }
    let sql = "UPDATE jobs SET lease_token = lease_token WHERE id = $1 AND lease_token = $2 AND status = 'running'";
    if tx.execute(sql, args![lease.job.0, lease.token.clone()]).await? == 1 {
        Ok(())
    } else {
        Err(StoreError::LeaseLost(lease.job))
    }
}

/// Fail with [`StoreError::LeaseLost`] unless a helper's `lease` still holds its unit, of a
/// job still running and (unless `cancelling` is allowed) not being cancelled. A helper stopped
/// by a cancel stores what it finished under `cancelling`: the holder ends the job only after
/// its helpers have stopped (see `Store::helpers_busy`).
pub(super) async fn check_unit_lease(
    tx: &mut Tx,
    lease: &Lease,
    unit: UnitId,
    cancelling: bool,
) -> Result<(), StoreError> {
    let sql = format!(
        "UPDATE units SET lease_token = lease_token WHERE id = $1 AND lease_token = $2 AND status = 'running' \
         AND EXISTS (SELECT 1 FROM jobs j WHERE j.id = units.job_id AND j.status = 'running'{})",
        if cancelling { "" } else { " AND NOT j.cancel_requested" }
    );
    if tx.execute(&sql, args![unit, lease.token.clone()]).await? == 1 {
        Ok(())
    } else {
        Err(StoreError::LeaseLost(lease.job))
    }
}

/// A write transaction of a running job: it fails at once unless `lease` still holds the job.
pub(super) async fn leased(db: &Db, lease: &Lease) -> Result<Tx, StoreError> {
    let mut tx = db.begin().await?;
    check_lease(&mut tx, lease).await?;
    Ok(tx)
}

/// Count a worker's stored episodes (in the transaction that stores them).
pub(super) async fn count_episodes(tx: &mut Tx, lease: &Lease, episodes: u64) -> Result<(), StoreError> {
    let sql = "UPDATE workers SET episodes = episodes + $1 WHERE id = (SELECT worker_id FROM jobs WHERE id = $2)";
    tx.execute(sql, args![episodes as i64, lease.job.0]).await?;
    Ok(())
}

/// Count a finished job for the worker that held it.
pub(super) async fn count_job_done(tx: &mut Tx, lease: &Lease) -> Result<(), StoreError> {
    let sql = "UPDATE workers SET jobs_done = jobs_done + 1 WHERE id = (SELECT worker_id FROM jobs WHERE id = $1)";
    tx.execute(sql, args![lease.job.0]).await?;
    Ok(())
}

/// End a lease (the job finished, or went back to the queue).
pub(super) fn lease_cleared() -> &'static str {
    "lease_token = NULL, lease_expires_at = NULL"
}

/// Mark a job succeeded with `done` units of work, which is then also its total (a training
/// run may end past its configured episodes).
pub(super) async fn mark_succeeded(tx: &mut Tx, db: &Db, lease: &Lease, done: u64) -> Result<(), StoreError> {
    count_job_done(tx, lease).await?;
    let sql = format!(
        "UPDATE jobs SET status = 'succeeded', progress_done = $1, progress_total = $1, finished_at = {}, {} WHERE id = $2",
        db.dialect().now,
        lease_cleared()
    );
    tx.execute(&sql, args![done as i64, lease.job.0]).await?;
    Ok(())
}

/// Set the progress of the job a write is leased under, as its holder sees it (never
/// backwards). A helper (a lease on a unit) leaves the job's row alone: its lease check locks
/// the unit's row, and taking the job's after it would invert the order every holder's write
/// takes them in, and wait on the holder's store, which locks the job's row from its lease
/// check to its commit. The holder's heartbeat folds the units' work into the job's progress.
pub(super) async fn set_leased_progress(tx: &mut Tx, db: &Db, lease: &Lease, done: u64) -> Result<(), StoreError> {
    if lease.unit.is_some() {
        return Ok(());
    }
    let sql = format!("UPDATE jobs SET progress_done = {}(progress_done, $1) WHERE id = $2", db.dialect().greatest);
    tx.execute(&sql, args![done as i64, lease.job.0]).await?;
    Ok(())
}

/// The sum of the work the units of job `jobs.id` have done (in an `UPDATE jobs`).
pub(super) const UNITS_WORK: &str =
    "CAST((SELECT COALESCE(SUM(u.progress), 0) FROM units u WHERE u.job_id = jobs.id) AS BIGINT)";

/// Raise a unit's recorded work to `work` (never lower it).
pub(super) async fn raise_progress(tx: &mut Tx, unit: UnitId, work: u64) -> Result<(), StoreError> {
    let sql = format!("UPDATE units SET progress = {}(progress, $1) WHERE id = $2", tx.dialect().greatest);
    tx.execute(&sql, args![work as i64, unit]).await?;
    Ok(())
}

/// Count `episodes` stored by a unit to the worker whose lease it is under.
pub(super) async fn count_unit_episodes(tx: &mut Tx, unit: UnitId, episodes: usize) -> Result<(), StoreError> {
    let sql = "UPDATE workers SET episodes = episodes + $1 WHERE id = (SELECT worker_id FROM units WHERE id = $2)";
    tx.execute(sql, args![episodes as i64, unit]).await?;
    Ok(())
}

/// Mark a unit done (inside the transaction that stored its results): all its work is done,
/// its episodes for each of `per_episode` evaluations (1 for a training run).
pub(super) async fn mark_done(tx: &mut Tx, unit: UnitId, per_episode: u64) -> Result<(), StoreError> {
    let sql =
        format!("UPDATE units SET status = 'done', progress = (stop - start) * $2, {} WHERE id = $1", lease_cleared());
    tx.execute(&sql, args![unit, per_episode as i64]).await?;
    Ok(())
}

pub(super) async fn insert_episodes(
    tx: &mut Tx,
    evaluation_id: EvaluationId,
    records: &[EpisodeRecord],
) -> Result<(), StoreError> {
    let columns = ["evaluation_id", "idx", "method", "outcome", "stages", "final_time", "decision_ns"];
    tx.insert_rows("episodes", &columns, records, |r| {
        args![
            evaluation_id.0,
            r.index as i64,
            r.method.as_str(),
            r.outcome.as_str(),
            i64::from(r.stages),
            r.final_time,
            r.decision_ns as i64,
        ]
    })
    .await
}
