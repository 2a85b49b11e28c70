//! Training jobs: min-max Q-learning, checkpointed with its log.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use tokio::sync::mpsc;

use super::pipeline::EngineStream;
use super::{JobContext, JobEnd, JobError, JobWork};
use crate::domain::params::TrainParams;
use crate::domain::JobId;
use crate::engine::training::{EpisodeLog, Trainer, TrainerState, TrainingSummary};
use crate::store::{NewWeights, Store, StoreError};

/// Training episodes stored per transaction (at most; a slow run flushes every half second).
const TRAINING_FLUSH_EPISODES: usize = 500;
const TRAINING_FLUSH_INTERVAL: Duration = Duration::from_millis(500);

impl JobWork for TrainParams {
    async fn run(&self, ctx: &JobContext) -> Result<JobEnd, JobError> {
        let spec = self.spec().clone();
        let job_id = ctx.job.id;
        let mut trainer = match &ctx.job.checkpoint {
            Some(checkpoint) => {
                let state: TrainerState =
                    serde_json::from_value(checkpoint.clone()).map_err(|e| JobError::Params(e.to_string()))?;
                ctx.store().truncate_training_log(&ctx.lease, 0, state.episodes_done).await?;
                Trainer::resume(&spec, state)
            }
            None => {
                ctx.store().truncate_training_log(&ctx.lease, 0, 0).await?;
                Trainer::new(&spec)
            }
        }
        .map_err(|e| JobError::Params(e.to_string()))?;
        ctx.handles.progress.store(trainer.state().episodes_done, Ordering::Relaxed);

        // Training is sequential: it runs on the pool a slice at a time (at most
        // TRAINING_FLUSH_EPISODES episodes or TRAINING_FLUSH_INTERVAL), and each slice is
        // stored with the trainer state after it, which is the checkpoint a resumed run
        // starts from.
        let mut stream = EngineStream::start(
            ctx,
            4,
            move |inner, handles, sender: &mpsc::Sender<(Vec<EpisodeLog>, TrainerState)>| {
                loop {
                    let logs = inner.on_pool(|| {
                        let started = Instant::now();
                        let mut logs = Vec::new();
                        while !trainer.is_done()
                            && !handles.stop.load(Ordering::Relaxed)
                            && logs.len() < TRAINING_FLUSH_EPISODES
                            && started.elapsed() < TRAINING_FLUSH_INTERVAL
                        {
                            logs.push(trainer.train_episode());
                            handles.progress.store(trainer.state().episodes_done, Ordering::Relaxed);
                        }
                        logs
                    });
                    if !logs.is_empty() && sender.blocking_send((logs, trainer.state().clone())).is_err() {
                        break;
                    }
                    if trainer.is_done() || handles.stop.load(Ordering::Relaxed) {
                        break;
                    }
                }
                trainer
            },
        );
        let mut write_error = None;
        while let Some((logs, state)) = stream.next().await {
            if let Err(e) = ctx.store().save_training_progress(&ctx.lease, &logs, &state).await {
                write_error = Some(e);
                break;
            }
            ctx.inner.metrics.count_episodes(logs.len() as u64);
        }
        let trainer = stream.finish(write_error).await?;
        let end = if trainer.is_done() { JobEnd::Completed } else { ctx.end_of_stopped_run() };
        let Some(last_delta_w) = trainer.state().last_delta_w else {
            // Stopped before its first episode: nothing learned to keep.
            return Ok(end);
        };
        if matches!(end, JobEnd::Interrupted) {
            return Ok(end);
        }
        // Done, or cancelled: a cancelled training keeps the weights of its last finished
        // episode (the checkpoint just stored), marked partial.
        let state = trainer.state();
        let summary = training_summary(ctx.store(), job_id).await?;
        let params = serde_json::to_value(self).map_err(StoreError::from)?;
        let summary = serde_json::to_value(&summary).map_err(StoreError::from)?;
        let weights = NewWeights {
            run: 0,
            w: state.weights,
            params: &params,
            // A cancelled run never met its stopping rule, whatever its last |delta w|.
            converged: trainer.is_done() && trainer.converged(),
            partial: !trainer.is_done(),
            episodes: state.episodes_done,
            last_delta_w,
            summary: &summary,
        };
        match end {
            JobEnd::Completed => {
                ctx.store().complete_training(&ctx.lease, &weights).await?;
            }
            _ => {
                ctx.store().cancel_training(&ctx.lease, &weights).await?;
            }
        }
        // Either way the job's end is recorded with its weights.
        Ok(JobEnd::Completed)
    }
}

/// The summary of a training job's stored log.
async fn training_summary(store: &Store, job_id: JobId) -> Result<TrainingSummary, StoreError> {
    let mut log = Vec::new();
    loop {
        let page = store.training_log(job_id, 0, log.len() as u64, 50_000).await?;
        if page.is_empty() {
            break;
        }
        log.extend(page);
    }
    Ok(TrainingSummary::of(&log))
}
