//! Units: a long evaluation's episodes in aligned shards, so that idle workers can compute
//! ahead of the worker holding the job. A helper claims a queued shard under a lease of its
//! own and stores the whole shard (its episodes and its `done` mark) in one transaction; the
//! holder takes each shard in order as it reaches it: computes it if it is still queued,
//! folds it from the store if a helper finished it, or waits while a live helper has it.

use super::db::{args, DbRow, Tx};
use super::{leased, leases, Job, Lease, Store, StoreError, WorkerId};
use crate::domain::{EvaluationId, JobId};
use crate::engine::evaluation::EpisodeRecord;

/// Episodes per unit. A multiple of the pages a resuming evaluation reads, so that a page
/// never holds both a holder's unfinished shard and a helper's finished one.
pub const UNIT_EPISODES: u64 = 8 * crate::engine::evaluation::BATCH_EPISODES;

/// A shard of an evaluation job's episodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Unit {
    pub id: i64,
    pub job: JobId,
    pub start: u64,
    pub stop: u64,
}

/// Where the shard that starts at an episode stands, for the job's holder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnitState {
    /// The job has no units there (a short evaluation): the holder computes on.
    None,
    /// The holder took it (queued, or its helper's lease expired): compute it.
    Mine(Unit),
    /// A helper stored it: fold it from the store.
    Done(Unit),
    /// A live helper computes it: wait.
    Busy(Unit),
}

fn unit_from_row(row: &DbRow) -> Result<Unit, StoreError> {
    Ok(Unit {
        id: row.get("id")?,
        job: JobId(row.get("job_id")?),
        start: row.count("start")?,
        stop: row.count("stop")?,
    })
}

/// The shards of a new evaluation job of `episodes` episodes (none when one shard would do).
pub(super) async fn create_units(tx: &mut Tx, job: JobId, episodes: u64) -> Result<(), StoreError> {
    if episodes <= UNIT_EPISODES {
        return Ok(());
    }
    let shards: Vec<(u64, u64)> = (0..episodes.div_ceil(UNIT_EPISODES))
        .map(|k| (k * UNIT_EPISODES, ((k + 1) * UNIT_EPISODES).min(episodes)))
        .collect();
    tx.insert_rows("INSERT INTO units (job_id, start, stop)", &shards, |&(start, stop)| {
        args![job.0, start as i64, stop as i64]
    })
    .await
}

/// Fail with [`StoreError::LeaseLost`] unless a helper's `lease` still holds its unit, of a
/// job still running and not being cancelled.
async fn check_unit_lease(tx: &mut Tx, lease: &Lease, unit: i64) -> Result<(), StoreError> {
    let sql = "UPDATE units SET lease_token = lease_token WHERE id = $1 AND lease_token = $2 AND status = 'running' \
               AND EXISTS (SELECT 1 FROM jobs j WHERE j.id = units.job_id AND j.status = 'running' AND NOT j.cancel_requested)";
    if tx.execute(sql, args![unit, lease.token.clone()]).await? == 1 {
        Ok(())
    } else {
        Err(StoreError::LeaseLost(lease.job))
    }
}

impl Store {
    /// For a worker with nothing else to do: the first queued (or abandoned) shard of the
    /// oldest running evaluation that has one, under a new lease of `lease_seconds`.
    pub async fn claim_unit(
        &self,
        worker: WorkerId,
        lease_seconds: f64,
    ) -> Result<Option<(Job, Unit, Lease)>, StoreError> {
        let d = self.db.dialect();
        let token = leases::new_token();
        let sql = format!(
            "UPDATE units SET status = 'running', worker_id = $1, lease_token = $2, lease_expires_at = {expiry} \
             WHERE id = (SELECT u.id FROM units u JOIN jobs j ON j.id = u.job_id \
                         WHERE j.status = 'running' AND NOT j.cancel_requested \
                           AND (u.status = 'queued' OR (u.status = 'running' AND u.lease_expires_at < {now} \
                                                        AND (u.worker_id IS NULL OR u.worker_id <> $1))) \
                         ORDER BY u.job_id, u.start LIMIT 1{skip}) \
             RETURNING id, job_id, start, stop",
            expiry = (d.later)("$3"),
            now = d.now,
            skip = d.skip_locked,
        );
        let mut tx = self.db.begin().await?;
        let claimed = tx.fetch_optional(&sql, args![worker.0, token.clone(), lease_seconds]).await?;
        tx.commit().await?;
        let Some(row) = claimed else { return Ok(None) };
        let unit = unit_from_row(&row)?;
        let job =
            self.job(unit.job).await?.ok_or_else(|| StoreError::Corrupt(format!("unit {} lost its job", unit.id)))?;
        Ok(Some((job, unit, Lease { job: unit.job, token, unit: Some(unit.id) })))
    }

    /// Store a whole shard and mark it done, atomically, if the lease still holds: a helper's
    /// lease on the unit, or the holder's on the job (for a unit it took ahead of its place).
    pub async fn complete_unit(
        &self,
        lease: &Lease,
        unit: i64,
        evaluation: EvaluationId,
        records: &[EpisodeRecord],
    ) -> Result<(), StoreError> {
        let mut tx = if lease.unit.is_some() {
            let mut tx = self.db.begin().await?;
            check_unit_lease(&mut tx, lease, unit).await?;
            tx
        } else {
            leased(&self.db, lease).await?
        };
        super::evaluations::insert_episodes(&mut tx, evaluation, records).await?;
        let sql = "UPDATE workers SET episodes = episodes + $1 WHERE id = (SELECT worker_id FROM units WHERE id = $2)";
        tx.execute(sql, args![records.len() as i64, unit]).await?;
        let sql = format!("UPDATE units SET status = 'done', {} WHERE id = $1", leases::lease_cleared());
        tx.execute(&sql, args![unit]).await?;
        tx.commit().await
    }

    /// The holder's view of the shard starting at `start`, taking it when it is free.
    pub async fn holder_unit(&self, lease: &Lease, start: u64) -> Result<UnitState, StoreError> {
        let d = self.db.dialect();
        let mut tx = leased(&self.db, lease).await?;
        let sql = format!(
            "SELECT id, job_id, start, stop, status, lease_token, \
                    CAST(CASE WHEN lease_expires_at < {} THEN 1 ELSE 0 END AS BIGINT) AS expired \
             FROM units WHERE job_id = $1 AND start = $2",
            d.now
        );
        let Some(row) = tx.fetch_optional(&sql, args![lease.job.0, start as i64]).await? else {
            tx.commit().await?;
            return Ok(UnitState::None);
        };
        let unit = unit_from_row(&row)?;
        let status: String = row.get("status")?;
        let token: Option<String> = row.get("lease_token")?;
        let expired = row.get::<i64>("expired")? == 1;
        let state = match status.as_str() {
            "done" => UnitState::Done(unit),
            "running" if token.as_deref() != Some(&lease.token) && !expired => UnitState::Busy(unit),
            _ => {
                // Held under the job's own token: the heartbeat that keeps the job keeps it.
                let sql =
                    "UPDATE units SET status = 'running', worker_id = (SELECT worker_id FROM jobs WHERE id = $1), \
                               lease_token = $2, lease_expires_at = (SELECT lease_expires_at FROM jobs WHERE id = $1) \
                           WHERE id = $3 AND status <> 'done'";
                tx.execute(sql, args![lease.job.0, lease.token.clone(), unit.id]).await?;
                UnitState::Mine(unit)
            }
        };
        tx.commit().await?;
        Ok(state)
    }

    /// For a holder that would wait on a helper: take the first free unit of its job from
    /// episode `from` on, to compute ahead (under the job's lease).
    pub async fn holder_take_ahead(&self, lease: &Lease, from: u64) -> Result<Option<Unit>, StoreError> {
        let d = self.db.dialect();
        let mut tx = leased(&self.db, lease).await?;
        let sql = format!(
            "UPDATE units SET status = 'running', worker_id = (SELECT worker_id FROM jobs WHERE id = $1), lease_token = $2, \
                 lease_expires_at = (SELECT lease_expires_at FROM jobs WHERE id = $1) \
             WHERE id = (SELECT id FROM units WHERE job_id = $1 AND start >= $3 \
                           AND (status IN ('queued', 'holder') OR (status = 'running' AND lease_expires_at < {now})) \
                         ORDER BY start LIMIT 1{skip}) \
             RETURNING id, job_id, start, stop",
            now = d.now,
            skip = d.skip_locked,
        );
        let row = tx.fetch_optional(&sql, args![lease.job.0, lease.token.clone(), from as i64]).await?;
        tx.commit().await?;
        row.as_ref().map(unit_from_row).transpose()
    }

    /// Leave a unit a helper failed on to the job's holder (helpers do not take it again).
    pub async fn leave_to_holder(&self, lease: &Lease) -> Result<(), StoreError> {
        let unit = lease.unit.ok_or_else(|| StoreError::Corrupt("a job lease is not a unit's".into()))?;
        let sql = format!(
            "UPDATE units SET status = 'holder', worker_id = NULL, {} WHERE id = $1 AND lease_token = $2 AND status = 'running'",
            leases::lease_cleared()
        );
        self.db.execute(&sql, args![unit, lease.token.clone()]).await?;
        Ok(())
    }

    /// The holder finished computing its shard (its episodes are stored batch by batch).
    pub async fn finish_holder_unit(&self, lease: &Lease, unit: &Unit) -> Result<(), StoreError> {
        let mut tx = leased(&self.db, lease).await?;
        let sql =
            format!("UPDATE units SET status = 'done', {} WHERE id = $1 AND lease_token = $2", leases::lease_cleared());
        tx.execute(&sql, args![unit.id, lease.token.clone()]).await?;
        tx.commit().await
    }
}
