//! Helping a running evaluation: a worker with nothing to take whole computes one unit (a
//! shard of episodes) of an evaluation another worker holds, and stores it in one
//! transaction under the unit's own lease. The holder folds it in order when it gets there.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

use tokio::sync::OwnedSemaphorePermit;

use super::{Inner, JobError, RunningJob};
use crate::domain::JobSpec;
use crate::engine::evaluation::{EpisodeRecord, BATCH_EPISODES};
use crate::engine::study::CellRunner;
use crate::store::{Job, Lease, StoreError, Unit};

pub(super) async fn run_unit(inner: Arc<Inner>, job: Job, unit: Unit, lease: Lease, _permit: OwnedSemaphorePermit) {
    let handles = Arc::new(RunningJob {
        lease: lease.clone(),
        stop: AtomicBool::new(*inner.shutdown.borrow()),
        cancelled: AtomicBool::new(false),
        progress: AtomicU64::new(0),
    });
    let key = (job.id, Some(unit.id));
    inner.running.lock().expect("running lock").insert(key, handles.clone());
    tracing::debug!(job = %job.id, unit = unit.id, start = unit.start, stop = unit.stop, "unit started");
    let outcome = match compute(&inner, &job, &unit, &lease, &handles).await {
        Ok(true) => Ok(()),
        // Stopped (cancel, or this worker stopping): the unit goes back, unstored.
        Ok(false) => inner.store.release(&lease).await,
        Err(JobError::Store(e @ StoreError::LeaseLost(_))) => Err(e),
        Err(e) => {
            tracing::error!(job = %job.id, unit = unit.id, error = %e, "a unit failed; its job's holder computes it");
            inner.store.leave_to_holder(&lease).await
        }
    };
    match outcome {
        Ok(()) => {}
        Err(StoreError::LeaseLost(_)) => tracing::warn!(job = %job.id, unit = unit.id, "a unit's lease was lost"),
        Err(e) => tracing::error!(job = %job.id, unit = unit.id, error = %e, "cannot record the end of a unit"),
    }
    inner.running.lock().expect("running lock").remove(&key);
}

/// Compute the unit's episodes on the pool, a batch at a time, and store them whole.
/// Returns false when stopped first.
async fn compute(
    inner: &Arc<Inner>,
    job: &Job,
    unit: &Unit,
    lease: &Lease,
    handles: &Arc<RunningJob>,
) -> Result<bool, JobError> {
    let JobSpec::Evaluate(params) = &job.spec else {
        return Err(JobError::Params(format!("job {} has units but is not an evaluation", job.id)));
    };
    let evaluation = inner
        .store
        .evaluation_of_job(job.id)
        .await?
        .ok_or_else(|| JobError::Params("the job has no evaluation row".into()))?;
    let cell = CellRunner::new(&[params.to_spec()]).map_err(|e| JobError::Params(e.to_string()))?;
    let (_, records) = unit_records(inner, handles.clone(), cell, unit, Arc::new(AtomicU64::new(0))).await?;
    let Some(records) = records else { return Ok(false) };
    inner.store.complete_unit(lease, unit.id, evaluation.id, &records).await?;
    inner.metrics.episodes_simulated.fetch_add(records.len() as u64, Ordering::Relaxed);
    Ok(true)
}

/// A unit's episodes (of a cell of one evaluation), computed on the pool a batch at a time
/// without folding them; None when stopped first. `counter` counts the finished episodes.
pub(super) async fn unit_records(
    inner: &Arc<Inner>,
    handles: Arc<RunningJob>,
    cell: CellRunner,
    unit: &Unit,
    counter: Arc<AtomicU64>,
) -> Result<(CellRunner, Option<Vec<EpisodeRecord>>), JobError> {
    let (pool_inner, range) = (inner.clone(), unit.start..unit.stop);
    tokio::task::spawn_blocking(move || {
        let mut records: Vec<EpisodeRecord> = Vec::new();
        let mut next = range.start;
        while next < range.end {
            let end = (next + BATCH_EPISODES).min(range.end);
            // One pool task per batch, so that the jobs of this process take turns.
            let batch = pool_inner.pool.install(|| cell.run_batch_finished(next..end, &handles.stop, &counter));
            if !cell.is_whole(&batch, &(next..end)) {
                return (cell, None);
            }
            records.extend(batch.into_iter().flatten());
            next = end;
        }
        (cell, Some(records))
    })
    .await
    .map_err(|e| JobError::Engine(e.to_string()))
}
