//! Units computed out of their holder's order: a worker with nothing to take whole computes
//! one unit of a job another worker holds (a shard of an evaluation's or a study cell's
//! episodes, or a study's training run) and stores it in one transaction under the unit's
//! own lease; a holder that would wait on a helper computes a later unit the same way under
//! the job's lease (a shard of the cell it folds is stored while it goes on, and folded from
//! memory when it gets there). The holder uses what they stored when it gets there.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use tokio::sync::OwnedSemaphorePermit;

use super::records::{finished_episodes, shared_prefix};
use super::runs::{store_run, train_run, trained_weights};
use super::{Inner, JobContext, JobError, Registration, RunningJob};
use crate::domain::study::M1Run;
use crate::domain::{EvaluationId, JobSpec};
use crate::engine::evaluation::{EpisodeRecord, BATCH_EPISODES};
use crate::engine::study::CellRunner;
use crate::store::{Job, Lease, StoreError, Unit, UnitPart};

/// How a unit's run ended.
enum UnitRun {
    /// Stopped first; what it finished is stored.
    Stopped,
    /// Computed and stored whole.
    Stored,
    /// Computed whole, and being stored.
    Storing(AheadUnit),
}

/// A shard the holder computed ahead whole, of the part it folds: its episodes, to fold when
/// the holder gets there, and the transaction that stores them, running meanwhile so that the
/// holder computes on instead of waiting on the database.
pub(super) struct AheadUnit {
    unit: Unit,
    /// The episodes of each evaluation of the cell, in the cell's order.
    records: Arc<Vec<Vec<EpisodeRecord>>>,
    stored: tokio::task::JoinHandle<Result<(), JobError>>,
}

impl AheadUnit {
    /// Wait for the unit's store to commit.
    pub(super) async fn stored(self) -> Result<(), JobError> {
        self.stored.await.map_err(|e| JobError::Engine(e.to_string()))?
    }

    /// The unit with `registration` (under which the heartbeat records its work) kept until
    /// its store ends, and no longer: a stored unit has no lease left to extend, and a
    /// heartbeat that still sent one would take it for lost.
    fn registered_until_stored(self, registration: Registration) -> AheadUnit {
        let AheadUnit { unit, records, stored } = self;
        let stored = tokio::spawn(async move {
            let result = stored.await.map_err(|e| JobError::Engine(e.to_string()));
            drop(registration);
            result?
        });
        AheadUnit { unit, records, stored }
    }
}

/// Most shards a holder keeps in memory that it computed ahead (while a helper computes the
/// one before them), to fold without reading them back.
const MAX_AHEAD_IN_MEMORY: usize = 4;

/// The shards a holder computed ahead, oldest first, until it folds them.
#[derive(Default)]
pub(super) struct AheadShards(Vec<AheadUnit>);

impl AheadShards {
    /// Keep `unit` to fold; past the bound, the oldest is left to be read back from the store.
    pub(super) async fn push(&mut self, unit: AheadUnit) -> Result<(), JobError> {
        if self.0.len() >= MAX_AHEAD_IN_MEMORY {
            self.0.remove(0).stored().await?;
        }
        self.0.push(unit);
        Ok(())
    }

    /// Fold into `cell` the shard that starts at `start` (where the cell's episodes end), once
    /// it is stored; its end, or None when no kept shard starts there.
    pub(super) async fn fold_at(&mut self, cell: &mut CellRunner, start: u64) -> Result<Option<u64>, JobError> {
        // A read of the store may have folded a shard kept here (it was committed): it only
        // needs its store to have ended.
        while let Some(k) = self.0.iter().position(|a| a.unit.start < start) {
            self.0.swap_remove(k).stored().await?;
        }
        let Some(k) = self.0.iter().position(|a| a.unit.start == start) else { return Ok(None) };
        let unit = self.0.swap_remove(k);
        let (records, stop) = (unit.records.clone(), unit.unit.stop);
        unit.stored().await?;
        cell.fold(&records);
        if cell.episodes_done() != stop {
            return Err(JobError::Params(format!(
                "a shard computed ahead folds to {} episodes, not {stop}",
                cell.episodes_done()
            )));
        }
        Ok(Some(stop))
    }

    /// Wait for every kept shard's store to end.
    pub(super) async fn settle(&mut self) -> Result<(), JobError> {
        for unit in self.0.drain(..) {
            unit.stored().await?;
        }
        Ok(())
    }
}

/// What a holder's look ahead came to.
pub(super) enum Ahead {
    /// A later unit computed and stored, or none free (after a moment's wait).
    Went,
    /// The job was stopped first.
    Stopped,
    /// A later shard of the part the holder folds, computed whole and being stored.
    Storing(AheadUnit),
}

/// How often a holder with nothing to compute ahead looks again at a unit a helper holds.
const HELPER_WAIT: std::time::Duration = std::time::Duration::from_millis(50);

/// A helper's run of a unit it claimed.
pub(super) async fn run_unit(inner: Arc<Inner>, job: Job, unit: Unit, lease: Lease, _permit: OwnedSemaphorePermit) {
    let registration = inner.register(lease.clone(), *inner.shutdown.borrow());
    let handles = registration.handles.clone();
    tracing::debug!(job = %job.id, unit = %unit.id, part = ?unit.part, start = unit.start, stop = unit.stop, "unit started");
    let counter = handles.progress.clone();
    // Not in the background: a helper's unit is stored before its lease goes.
    let outcome = match compute_unit(&inner, &handles, &job, &unit, &lease, counter, false).await {
        // Stopped (cancel, or this worker stopping): what it finished is stored, and the unit
        // goes back.
        Ok(UnitRun::Stopped) => inner.store.release(&lease).await,
        Ok(_) => Ok(()),
        Err(JobError::Store(e @ StoreError::LeaseLost(_))) => Err(e),
        Err(e) => {
            tracing::error!(job = %job.id, unit = %unit.id, error = %e, "a unit failed; its job's holder computes it");
            inner.store.leave_to_holder(&lease).await
        }
    };
    super::log_end(job.id, Some(unit.id), outcome);
}

/// For a holder whose next unit `busy` a live helper computes: compute the first free unit
/// after it, or wait a moment when there is none. A shard of `folding` (the part the holder
/// folds) comes back with its episodes while its store runs; anything else is stored before
/// this returns. The unit's work is counted on the unit (the heartbeat records it), and so
/// reaches the job's progress with every other unit's.
pub(super) async fn compute_ahead(ctx: &JobContext, busy: &Unit, folding: Option<UnitPart>) -> Result<Ahead, JobError> {
    let Some(ahead) = ctx.store().holder_take_ahead(&ctx.lease, busy).await? else {
        tokio::time::sleep(HELPER_WAIT).await;
        return Ok(Ahead::Went);
    };
    // Entered under the unit's own key, so the heartbeat records the unit's work as it goes.
    let registration = ctx.inner.register(Lease { unit: Some(ahead.id), ..ctx.lease.clone() }, false);
    let counter = registration.handles.progress.clone();
    let background = folding == Some(ahead.part);
    match compute_unit(&ctx.inner, &ctx.handles, &ctx.job, &ahead, &ctx.lease, counter, background).await? {
        UnitRun::Stopped => Ok(Ahead::Stopped),
        UnitRun::Stored => Ok(Ahead::Went),
        UnitRun::Storing(storing) => Ok(Ahead::Storing(storing.registered_until_stored(registration))),
    }
}

/// Compute a unit on the pool and store it whole under `lease` (a helper's on the unit, or
/// the holder's on the job). `counter` counts its work as it goes (episodes of each of its
/// evaluations, or training episodes). Returns false when stopped first.
async fn compute_unit(
    inner: &Arc<Inner>,
    handles: &Arc<RunningJob>,
    job: &Job,
    unit: &Unit,
    lease: &Lease,
    counter: Arc<AtomicU64>,
    background: bool,
) -> Result<UnitRun, JobError> {
    match (&job.spec, unit.part) {
        (JobSpec::Evaluate(params), UnitPart::Episodes) => {
            let (cell, evaluations) = super::evaluation_cell::evaluation_cell(&inner.store, job.id, params).await?;
            let ids: Vec<_> = evaluations.iter().map(|e| e.id).collect();
            store_shard(inner, handles, cell, &ids, unit, lease, counter, background).await
        }
        (JobSpec::Study(study), UnitPart::Training(run)) => {
            let Some(M1Run::Trained { params, .. }) = study.m1_runs.get(run) else {
                return Err(JobError::Params(format!(
                    "unit {} names run {run}, which the study does not train",
                    unit.id
                )));
            };
            let report = move |done| counter.store(done, Ordering::Relaxed);
            let Some(trained) = train_run(inner, handles, params, report).await? else {
                return Ok(UnitRun::Stopped);
            };
            // The job's progress is its holder's to set; it counts this run when it gets there.
            store_run(&inner.store, lease, Some(unit.id), run, params, &trained, 0).await?;
            inner.count_episodes(trained.log.len() as u64);
            Ok(UnitRun::Stored)
        }
        (JobSpec::Study(study), UnitPart::Cell(index)) => {
            let record = inner
                .store
                .study_of_job(job.id)
                .await?
                .ok_or_else(|| JobError::Params("the job has no study row".into()))?;
            let weights = trained_weights(&inner.store, study, job).await?.ok_or_else(|| {
                JobError::Params(format!(
                    "unit {} of cell {index} was claimed before the study's trainings ended",
                    unit.id
                ))
            })?;
            let planned = study.cell(index).and_then(|plan| plan.evaluations(&weights)).map_err(params_error)?;
            let evaluations = inner.store.cell_evaluations(lease, record.id, index, &planned).await?;
            let played: Vec<_> = planned.iter().filter_map(|(_, p)| p.played_policy().cloned()).collect();
            let models = super::evaluation_cell::read_policy_models(&inner.store, &played).await?;
            let cell = study.cell_runner(&planned, &models).map_err(params_error)?;
            let ids: Vec<_> = evaluations.iter().map(|e| e.id).collect();
            store_shard(inner, handles, cell, &ids, unit, lease, counter, background).await
        }
        (spec, part) => Err(JobError::Params(format!(
            "unit {} is a {part:?} unit, which a {} job does not have",
            unit.id,
            spec.kind()
        ))),
    }
}

/// Compute the episodes of a shard for every evaluation of `cell` (`ids` in the same order)
/// and store them, with the unit's done mark, in one transaction. Stopped first, it stores
/// what it finished instead (every finished episode for a cancelled job, which never resumes;
/// the prefix its evaluations share for an interrupted one, which a resumed run continues
/// from). With `background`, a whole shard's store runs on while this returns its episodes.
#[allow(clippy::too_many_arguments)] // the unit's run as compute_unit has it, and where it goes
async fn store_shard(
    inner: &Arc<Inner>,
    handles: &Arc<RunningJob>,
    cell: CellRunner,
    ids: &[EvaluationId],
    unit: &Unit,
    lease: &Lease,
    counter: Arc<AtomicU64>,
    background: bool,
) -> Result<UnitRun, JobError> {
    let (records, whole) = unit_records(inner, handles.clone(), cell, unit, counter).await?;
    if whole {
        let records = Arc::new(records);
        let (kept, inner, ids, lease, unit) = (records.clone(), inner.clone(), ids.to_vec(), lease.clone(), *unit);
        let stored = tokio::spawn(async move {
            let pairs: Vec<(EvaluationId, &[EpisodeRecord])> =
                ids.iter().copied().zip(kept.iter().map(Vec::as_slice)).collect();
            inner.store.complete_unit(&lease, &unit, &pairs).await?;
            inner.count_episodes(kept.iter().map(Vec::len).sum::<usize>() as u64);
            Ok(())
        });
        let storing = AheadUnit { unit, records, stored };
        if background {
            return Ok(UnitRun::Storing(storing));
        }
        storing.stored().await?;
        return Ok(UnitRun::Stored);
    }
    let (records, work) = if handles.cancelled.load(Ordering::SeqCst) {
        let work = records.iter().map(|r| finished_episodes(r)).sum();
        (records, work)
    } else {
        let (kept, prefix) = shared_prefix(records, unit.start);
        (kept, (prefix - unit.start) * ids.len() as u64)
    };
    let pairs: Vec<(EvaluationId, &[EpisodeRecord])> =
        ids.iter().copied().zip(records.iter().map(Vec::as_slice)).collect();
    let stored: usize = records.iter().map(Vec::len).sum();
    if stored > 0 && !handles.lease_lost.load(Ordering::SeqCst) {
        inner.store.store_unit_part(lease, unit, &pairs, work).await?;
    }
    inner.count_episodes(stored as u64);
    Ok(UnitRun::Stopped)
}

/// A shard's episodes that finished, for each evaluation of `cell`, computed on the pool a
/// batch at a time without folding them, and whether that is all of them (false: stopped
/// first). `counter` counts the finished (episode, evaluation) pairs.
async fn unit_records(
    inner: &Arc<Inner>,
    handles: Arc<RunningJob>,
    cell: CellRunner,
    unit: &Unit,
    counter: Arc<AtomicU64>,
) -> Result<(Vec<Vec<EpisodeRecord>>, bool), JobError> {
    let range = unit.start..unit.stop;
    inner
        .blocking(move |inner| {
            let mut records: Vec<Vec<EpisodeRecord>> = vec![Vec::new(); cell.evaluators().len()];
            let mut next = range.start;
            while next < range.end {
                let end = (next + BATCH_EPISODES).min(range.end);
                // One pool task per batch, so that the jobs of this process take turns.
                let batch = inner.on_pool(|| cell.run_batch_finished(next..end, &handles.stop, &counter));
                let whole = cell.is_whole(&batch, &(next..end));
                for (all, part) in records.iter_mut().zip(batch) {
                    all.extend(part);
                }
                if !whole {
                    return (records, false);
                }
                next = end;
            }
            (records, true)
        })
        .await
}

fn params_error(e: impl std::fmt::Display) -> JobError {
    JobError::Params(e.to_string())
}
