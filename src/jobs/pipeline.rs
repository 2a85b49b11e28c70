//! The plumbing every job kind shares: engine work on a blocking thread that enters the rayon
//! pool a unit at a time, a bounded channel to an async store writer, and the resumption of
//! a cell of evaluations from what it stored.

use std::sync::atomic::Ordering;
use std::sync::Arc;

use tokio::sync::mpsc;

use super::{Inner, JobContext, JobError, RunningJob};
use crate::domain::EvaluationId;
use crate::engine::evaluation::{EpisodeRecord, BATCH_EPISODES};
use crate::engine::stats::Rate;
use crate::engine::study::CellRunner;
use crate::store::{EvaluationRecord, StoreError};

/// Episodes read per query when a cell resumes.
const RESUME_PAGE_EPISODES: u64 = 8 * BATCH_EPISODES;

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
async fn resume(ctx: &JobContext, cell: &mut CellRunner, ids: &[EvaluationId]) -> Result<u64, JobError> {
    let mut start = 0u64;
    loop {
        let end = start + RESUME_PAGE_EPISODES;
        let mut pages = Vec::with_capacity(ids.len());
        for &id in ids {
            pages.push(ctx.store().episodes_in_range(id, start, end).await?);
        }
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
    let folded = cell.episodes_done();
    if folded != start || start % BATCH_EPISODES != 0 && start != cell.episodes() {
        return Err(JobError::Params(format!(
            "stored episodes are not a prefix of whole batches ({folded} folded for {start} episodes)"
        )));
    }
    Ok(start)
}

/// Run a cell's evaluations from what they stored to their last episode. Every batch of all
/// of them is stored in one transaction with the job's progress, `progress_base` plus the
/// (episode, evaluation) pairs done. Returns the runner with everything folded and whether
/// it reached the end (false: stopped).
pub(super) async fn run_cell(
    ctx: &JobContext,
    mut cell: CellRunner,
    ids: Vec<EvaluationId>,
    progress_base: u64,
) -> Result<(CellRunner, bool), JobError> {
    let start = resume(ctx, &mut cell, &ids).await?;
    let per_episode = ids.len() as u64;
    let methods_per_episode: u64 = cell.evaluators().iter().map(|e| e.methods().len() as u64).sum();
    ctx.handles.progress.store(progress_base + start * per_episode, Ordering::Relaxed);
    let total = cell.episodes();
    let mut stream =
        EngineStream::start(ctx, 2, move |inner, handles, sender: &mpsc::Sender<Vec<Vec<EpisodeRecord>>>| {
            // One pool task per batch (not one per job), so that concurrent jobs take turns on
            // the pool instead of the first one starving the others, and no pool thread ever
            // waits on the channel.
            let mut next = start;
            while next < total {
                let end = (next + BATCH_EPISODES).min(total);
                let Some(batch) =
                    inner.pool.install(|| cell.run_batch_unless(next..end, &handles.stop, &handles.progress))
                else {
                    return (cell, false);
                };
                cell.fold(&batch);
                if sender.blocking_send(batch).is_err() {
                    return (cell, false);
                }
                next = end;
            }
            (cell, true)
        });
    let mut done = start;
    let mut write_error = None;
    while let Some(batch) = stream.next().await {
        let episodes = batch[0].len() as u64 / methods_in(&batch[0]);
        let pairs: Vec<(EvaluationId, &[EpisodeRecord])> =
            ids.iter().copied().zip(batch.iter().map(Vec::as_slice)).collect();
        let progress = progress_base + (done + episodes) * per_episode;
        if let Err(e) = ctx.store().store_episodes(ctx.job.id, &pairs, progress).await {
            write_error = Some(e);
            break;
        }
        done += episodes;
        ctx.inner.metrics.episodes_simulated.fetch_add(episodes * methods_per_episode, Ordering::Relaxed);
    }
    let (cell, reached_end) = stream.finish(write_error).await?;
    Ok((cell, reached_end && done == total))
}

/// Methods per episode in one evaluation's records of a batch (at least 1).
fn methods_in(records: &[EpisodeRecord]) -> u64 {
    let Some(first) = records.first() else { return 1 };
    records.iter().take_while(|r| r.index == first.index).count() as u64
}

/// The share of target-dominated games of a cell (computed on the pool the first time and
/// stored with each of its evaluations; it depends only on the games).
pub(super) async fn target_dominated(
    ctx: &JobContext,
    cell: &CellRunner,
    evaluations: &[EvaluationRecord],
) -> Result<Rate, JobError> {
    if let Some(rate) = evaluations.iter().find_map(|e| e.target_dominated.clone()) {
        return Ok(rate);
    }
    let evaluator = cell.evaluators()[0].clone();
    let inner = ctx.inner.clone();
    let rate = tokio::task::spawn_blocking(move || inner.pool.install(|| evaluator.target_dominated()))
        .await
        .map_err(|e| JobError::Engine(e.to_string()))?;
    for e in evaluations {
        ctx.store().set_target_dominated(e.id, &rate).await?;
    }
    Ok(rate)
}
