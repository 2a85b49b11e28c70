//! The plumbing every job kind shares: engine work on a blocking thread that enters the rayon
//! pool a unit at a time, a bounded channel to an async store writer, and the resumption of
//! a cell of evaluations from what it stored.

use std::sync::atomic::Ordering;
use std::sync::Arc;

use tokio::sync::mpsc;

use super::records::{finished_episodes, methods_in, shared_prefix};
use super::shard::{compute_ahead, Ahead, AheadShards};
use super::{Inner, JobContext, JobError, RunningJob};
use crate::domain::EvaluationId;
use crate::engine::evaluation::{EpisodeRecord, BATCH_EPISODES};
use crate::engine::stats::Rate;
use crate::engine::study::CellRunner;
use crate::store::{EvaluationRecord, StoreError, Unit, UnitPart, UnitState, UNIT_EPISODES};

/// Episodes read per query when a cell resumes.
const RESUME_PAGE_EPISODES: u64 = UNIT_EPISODES;

/// Engine work on a blocking thread whose results come through a channel of `depth` items
/// (so the engine runs at most that far ahead of the store writer that reads them).
pub(super) struct EngineStream<T, R> {
    receiver: mpsc::Receiver<T>,
    engine: tokio::task::JoinHandle<R>,
    handles: Arc<RunningJob>,
}

impl<T: Send + 'static, R: Send + 'static> EngineStream<T, R> {
    pub(super) fn start(
        ctx: &JobContext,
        depth: usize,
        produce: impl FnOnce(&Inner, &RunningJob, &mpsc::Sender<T>) -> R + Send + 'static,
    ) -> Self {
        let (sender, receiver) = mpsc::channel::<T>(depth);
        let inner = ctx.inner.clone();
        let handles = ctx.handles.clone();
        let engine = {
            let handles = handles.clone();
            tokio::task::spawn_blocking(move || produce(&inner, &handles, &sender))
        };
        Self { receiver, engine, handles }
    }

    pub(super) async fn next(&mut self) -> Option<T> {
        self.receiver.recv().await
    }

    /// Wait for the engine; a write error (which stops the engine through the job's stop
    /// flag) wins over its result.
    pub(super) async fn finish(self, write_error: Option<StoreError>) -> Result<R, JobError> {
        let Self { receiver, engine, handles } = self;
        if write_error.is_some() {
            handles.stop.store(true, Ordering::SeqCst);
        }
        drop(receiver);
        let result = engine.await.map_err(|e| JobError::Engine(e.to_string()))?;
        match write_error {
            Some(e) => Err(e.into()),
            None => Ok(result),
        }
    }
}

/// Fold what a cell's evaluations stored into `cell`, in the engine's order, so that its
/// statistics and paired counts come out bit-identical to an uninterrupted run. Returns the
/// first episode not stored.
async fn resume(ctx: &JobContext, cell: &mut CellRunner, ids: &[EvaluationId], from: u64) -> Result<u64, JobError> {
    let mut start = from;
    loop {
        let end = (start / RESUME_PAGE_EPISODES + 1) * RESUME_PAGE_EPISODES;
        // One read for all of them: a helper's unit may commit at any moment. A page may run
        // from a unit's stored prefix into a later unit a helper stored whole: only what
        // comes before the first gap folds.
        let pages = ctx.store().cell_episodes_in_range(ids, start, end).await?;
        let pages: Vec<_> = pages.into_iter().map(|page| contiguous_from(page, start)).collect();
        cell.fold(&pages);
        let stored: Vec<u64> = pages.iter().map(|p| p.last().map_or(start, |r| r.index + 1)).collect();
        if stored.iter().any(|&s| s != stored[0]) {
            return Err(JobError::Params(format!(
                "the evaluations of a cell stored different episodes ({stored:?} from {start})"
            )));
        }
        if stored[0] != end {
            start = stored[0];
            break;
        }
        start = end;
    }
    // Any prefix resumes exactly: the statistics fold episodes in index order, whatever the
    // batches were.
    let folded = cell.episodes_done();
    if folded != start {
        return Err(JobError::Params(format!(
            "stored episodes are not a prefix ({folded} folded for {start} episodes)"
        )));
    }
    Ok(start)
}

/// The records of `page` (in episode order, one per method of an episode) before the first
/// episode missing from `start` on.
fn contiguous_from(mut page: Vec<EpisodeRecord>, start: u64) -> Vec<EpisodeRecord> {
    let mut next = start;
    let gap = page.iter().position(|r| {
        if r.index == next {
            next += 1;
            false
        } else {
            // Another method of the episode before, or a gap.
            r.index + 1 != next
        }
    });
    page.truncate(gap.unwrap_or(page.len()));
    page
}

/// Run a cell's evaluations from what they stored to their last episode. Every batch of all
/// of them is stored in one transaction with the job's progress, `progress_base` plus the
/// (episode, evaluation) pairs done. Returns the runner with everything folded and whether
/// it reached the end (false: stopped).
///
/// A cell split into `units` (an evaluation job's episodes, or a study's cell) goes a unit at
/// a time: units that helpers computed are folded from the store, free ones computed here,
/// and while a live helper holds the next one, a later free unit is computed ahead.
pub(super) async fn run_cell(
    ctx: &JobContext,
    mut cell: CellRunner,
    ids: Vec<EvaluationId>,
    progress_base: u64,
    units: Option<UnitPart>,
) -> Result<(CellRunner, bool), JobError> {
    let start = resume(ctx, &mut cell, &ids, 0).await?;
    let Some(part) = units else {
        let total = cell.episodes();
        return run_range(ctx, cell, ids, progress_base, start, total, None).await;
    };
    // Shards computed ahead, being stored, folded from memory when the run gets there.
    let mut ahead = AheadShards::default();
    let ran = run_units(ctx, cell, &ids, progress_base, start, part, &mut ahead).await;
    // Whatever is still being stored is kept before the run ends, however it ends.
    let settled = ahead.settle().await;
    let ran = ran?;
    settled?;
    Ok(ran)
}

/// [`run_cell`]'s run of a cell split into units of `part`, from `start` (everything before
/// is folded), keeping in `ahead` the shards it computes ahead.
async fn run_units(
    ctx: &JobContext,
    mut cell: CellRunner,
    ids: &[EvaluationId],
    progress_base: u64,
    mut start: u64,
    part: UnitPart,
    ahead: &mut AheadShards,
) -> Result<(CellRunner, bool), JobError> {
    let total = cell.episodes();
    let per_episode = ids.len() as u64;
    loop {
        if let Some(stop) = ahead.fold_at(&mut cell, start).await? {
            start = stop;
            ctx.handles.progress.fetch_max(progress_base + start * per_episode, Ordering::Relaxed);
            continue;
        }
        let stopped = ctx.handles.stop.load(Ordering::SeqCst);
        if start >= total || stopped {
            return Ok((cell, !stopped || start >= total));
        }
        match ctx.store().holder_unit(&ctx.lease, part, start).await? {
            UnitState::None => return run_range(ctx, cell, ids.to_vec(), progress_base, start, total, None).await,
            UnitState::Mine(unit) => {
                // A stopped run may have stored a prefix of it: continue from there.
                start = resume(ctx, &mut cell, ids, start).await?;
                let (ran, whole) =
                    run_range(ctx, cell, ids.to_vec(), progress_base, start, unit.stop, Some(unit)).await?;
                cell = ran;
                if !whole {
                    return Ok((cell, false));
                }
                ctx.store().finish_holder_unit(&ctx.lease, &unit, per_episode).await?;
                start = unit.stop;
            }
            UnitState::Done(unit) => {
                start = resume(ctx, &mut cell, ids, start).await?;
                if start < unit.stop {
                    return Err(JobError::Params(format!(
                        "unit {} of episodes {}..{} is marked done but stores only up to {start}",
                        unit.id, unit.start, unit.stop
                    )));
                }
                ctx.handles.progress.fetch_max(progress_base + start * per_episode, Ordering::Relaxed);
            }
            UnitState::Busy(busy) => match compute_ahead(ctx, &busy, Some(part)).await? {
                Ahead::Went => {}
                Ahead::Stopped => return Ok((cell, false)),
                Ahead::Storing(unit) => ahead.push(unit).await?,
            },
        }
    }
}

/// Run episodes `start..to` of a cell (everything before is folded) and store them; with
/// `unit`, the holder's unit they belong to, whose recorded work follows.
async fn run_range(
    ctx: &JobContext,
    mut cell: CellRunner,
    ids: Vec<EvaluationId>,
    progress_base: u64,
    start: u64,
    total: u64,
    unit: Option<Unit>,
) -> Result<(CellRunner, bool), JobError> {
    let per_episode = ids.len() as u64;
    ctx.handles.progress.fetch_max(progress_base + start * per_episode, Ordering::Relaxed);
    let mut stream = EngineStream::start(ctx, 2, move |inner, handles, sender: &mpsc::Sender<CellBatch>| {
        // One pool task per batch (not one per job), so that concurrent jobs take turns on
        // the pool instead of the first one starving the others, and no pool thread ever
        // waits on the channel.
        let mut next = start;
        while next < total {
            let end = (next + BATCH_EPISODES).min(total);
            let batch = inner.on_pool(|| cell.run_batch_finished(next..end, &handles.stop, &handles.progress));
            if !cell.is_whole(&batch, &(next..end)) {
                // Stopped inside the batch: hand on what finished; the run ends here.
                let _ = sender.blocking_send(CellBatch::Stopped { start: next, records: batch });
                return (cell, false);
            }
            cell.fold(&batch);
            if sender.blocking_send(CellBatch::Whole(batch)).is_err() {
                return (cell, false);
            }
            next = end;
        }
        (cell, true)
    });
    let mut done = start;
    let mut write_error = None;
    while let Some(batch) = stream.next().await {
        let whole = matches!(batch, CellBatch::Whole(_));
        let (records, progress) = match batch {
            CellBatch::Whole(records) => {
                let episodes = records[0].len() as u64 / methods_in(&records[0]);
                done += episodes;
                (records, progress_base + done * per_episode)
            }
            // A cancelled job keeps every episode it finished (it never resumes); an
            // interrupted one keeps the prefix its evaluations share, which a resumed run
            // continues from. Its progress stays at what it had computed, so it never goes
            // backwards while the resumed run catches up.
            CellBatch::Stopped { start: first, records } => {
                let live = ctx.handles.progress.load(Ordering::Relaxed);
                if ctx.handles.cancelled.load(Ordering::SeqCst) {
                    (records, live)
                } else {
                    (shared_prefix(records, first).0, live)
                }
            }
        };
        let stored: u64 = records.iter().map(|r| r.len() as u64).sum();
        // The unit's whole batches, and what a stopped batch kept of each evaluation.
        let stopped_part: u64 = if whole { 0 } else { records.iter().map(|r| finished_episodes(r)).sum() };
        let unit_work = unit.map(|u| (u.id, (done - u.start) * per_episode + stopped_part));
        let pairs: Vec<(EvaluationId, &[EpisodeRecord])> =
            ids.iter().copied().zip(records.iter().map(Vec::as_slice)).collect();
        if let Err(e) = ctx.store().store_episodes(&ctx.lease, &pairs, progress, unit_work).await {
            write_error = Some(e);
            break;
        }
        ctx.inner.count_episodes(stored);
    }
    let (cell, reached_end) = stream.finish(write_error).await?;
    Ok((cell, reached_end && done == total))
}

/// What the engine hands the store writer.
enum CellBatch {
    /// Every episode of the batch, for every evaluation (folded into the cell).
    Whole(Vec<Vec<EpisodeRecord>>),
    /// What finished of the batch starting at `start` before the job was stopped.
    Stopped { start: u64, records: Vec<Vec<EpisodeRecord>> },
}

/// The share of target-dominated games of a cell (computed on the pool the first time and
/// stored with each of its evaluations; it depends only on the games). None when the job was
/// stopped first.
pub(super) async fn target_dominated(
    ctx: &JobContext,
    cell: &CellRunner,
    evaluations: &[EvaluationRecord],
) -> Result<Option<Rate>, JobError> {
    if let Some(rate) = evaluations.iter().find_map(|e| e.target_dominated.clone()) {
        return Ok(Some(rate));
    }
    let evaluator = cell.evaluators()[0].clone();
    let handles = ctx.handles.clone();
    let rate =
        ctx.inner.blocking(move |inner| inner.on_pool(|| evaluator.target_dominated_unless(&handles.stop))).await?;
    let Some(rate) = rate else { return Ok(None) };
    for e in evaluations {
        ctx.store().set_target_dominated(&ctx.lease, e.id, &rate).await?;
    }
    Ok(Some(rate))
}

#[cfg(test)]
mod tests {
    use super::contiguous_from;
    use crate::engine::dynamics::Outcome;
    use crate::engine::evaluation::EpisodeRecord;
    use crate::engine::policy::Method;

    fn records(indices: &[u64]) -> Vec<EpisodeRecord> {
        let methods = [Method::M2, Method::M3];
        let record = |(index, method)| EpisodeRecord {
            index,
            method,
            outcome: Outcome::Captured,
            stages: 3,
            final_time: 0.3,
            decision_ns: 10,
        };
        indices.iter().flat_map(|&i| methods.map(|m| (i, m))).map(record).collect()
    }

    #[test]
    fn a_page_folds_up_to_its_first_missing_episode() {
        // A stopped unit's prefix 8..11, then a later unit stored whole from 16.
        let page = contiguous_from(records(&[8, 9, 10, 16, 17]), 8);
        assert_eq!(page.iter().map(|r| r.index).collect::<Vec<_>>(), [8, 8, 9, 9, 10, 10]);
        assert_eq!(contiguous_from(records(&[8, 9]), 8).len(), 4, "no gap: all of it");
        assert!(contiguous_from(records(&[9, 10]), 8).is_empty(), "the first episode missing");
        assert!(contiguous_from(Vec::new(), 0).is_empty());
    }
}
