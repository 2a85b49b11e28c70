//! Training jobs: min-max Q-learning, checkpointed with its log.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use tokio::sync::mpsc;

use super::memory::Reservation;
use super::pipeline::EngineStream;
use super::{Inner, JobContext, JobEnd, JobError, JobWork, RunningJob};
use crate::domain::params::TrainParams;
use crate::domain::JobId;
use crate::engine::interrupt;
use crate::engine::training::{Diverged, EpisodeCut, EpisodeLog, Trainer, TrainerState, TrainingSummary};
use crate::store::{NewWeights, Store, StoreError};

/// Training episodes stored per transaction (at most; a slow run flushes every half second).
const TRAINING_FLUSH_EPISODES: usize = 500;
const TRAINING_FLUSH_INTERVAL: Duration = Duration::from_millis(500);
/// Least time between two checkpoints of a learner whose state holds more than
/// [`SMALL_STATE_NUMBERS`] numbers: a large network's state with Adam's moments runs to
/// megabytes. A smaller state (the paper's four weights, a [32, 32] network with Adam and a
/// target network: about 5,000) is checkpointed with every flush, and a stopping run
/// checkpoints at once.
const LEARNER_CHECKPOINT_INTERVAL: Duration = Duration::from_secs(5);
const SMALL_STATE_NUMBERS: usize = 20_000;

/// A training job's checkpoint: the trainer's state and the seconds computed up to it (the
/// engine keeps no clock). Checkpoints stored before `seconds` existed read as 0.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Checkpoint {
    #[serde(flatten)]
    state: TrainerState,
    #[serde(default)]
    seconds: f64,
}

/// When a run's state is checkpointed. A run with experience replay never is: its buffer
/// (up to a million transitions) is too large to store every few seconds, so such a run
/// restarts from its seed after a crash or shutdown, which gives the same bits as an
/// uninterrupted run (training is a function of its seed). Every other run resumes from its
/// last checkpoint, at an episode boundary, bit-identically too.
fn checkpoint_due(trainer: &Trainer, since_last: Duration, stopping: bool) -> bool {
    if trainer.spec().replay.is_some() {
        return false;
    }
    let numbers = trainer.state().learner.as_ref().map_or(4, |l| {
        l.online.len() + l.target.as_ref().map_or(0, Vec::len) + l.adam.as_ref().map_or(0, |a| a.m.len() + a.v.len())
    });
    numbers <= SMALL_STATE_NUMBERS || stopping || since_last >= LEARNER_CHECKPOINT_INTERVAL
}

/// What the producer hands the store: a slice of episodes, and the checkpoint after it when
/// one is due.
type Slice = (Vec<EpisodeLog>, Option<Checkpoint>);

/// The trainer to continue from: the job's checkpoint (its log cut back to it), or a fresh
/// run; and the seconds computed before.
async fn resume(ctx: &JobContext, params: &TrainParams) -> Result<(Trainer, f64), JobError> {
    let checkpoint = ctx.job.checkpoint.as_ref().filter(|_| params.replay.is_none());
    let (trainer, seconds_before) = match checkpoint {
        Some(checkpoint) => {
            let Checkpoint { state, seconds } =
                serde_json::from_value(checkpoint.clone()).map_err(|e| JobError::Params(e.to_string()))?;
            ctx.store().truncate_training_log(&ctx.lease, 0, state.episodes_done).await?;
            (Trainer::resume_checked(params.training().clone(), state), seconds)
        }
        None => {
            ctx.store().truncate_training_log(&ctx.lease, 0, 0).await?;
            (Trainer::start(params.training().clone()), 0.0)
        }
    };
    Ok((trainer.map_err(|e| JobError::Params(e.to_string()))?, seconds_before))
}

/// Training is sequential: it runs on the pool a slice at a time (at most
/// TRAINING_FLUSH_EPISODES episodes or TRAINING_FLUSH_INTERVAL), and each slice is sent to be
/// stored, with the trainer state after it when a checkpoint is due (see `checkpoint_due`):
/// the state a resumed run starts from. The stop flag is heard inside an episode, which is
/// then rolled back (the run stands at its last finished episode); a run that diverges stops
/// there too, with its reason.
fn train_slices(
    mut trainer: Trainer,
    mut seconds: f64,
    inner: &Inner,
    handles: &RunningJob,
    sender: &mpsc::Sender<Slice>,
) -> (Trainer, f64, Option<Diverged>) {
    let mut last_checkpoint = Instant::now();
    loop {
        let slice = Instant::now();
        let (logs, diverged) = inner.on_pool(|| {
            interrupt::watched(&handles.stop, || {
                let started = Instant::now();
                let mut logs = Vec::new();
                while !trainer.is_done()
                    && logs.len() < TRAINING_FLUSH_EPISODES
                    && started.elapsed() < TRAINING_FLUSH_INTERVAL
                {
                    match trainer.train_episode() {
                        Ok(log) => logs.push(log),
                        Err(EpisodeCut::Stopped) => break,
                        Err(EpisodeCut::Diverged(diverged)) => return (logs, Some(diverged)),
                    }
                    handles.progress.fetch_max(trainer.state().episodes_done, Ordering::Relaxed);
                }
                (logs, None)
            })
        });
        seconds += slice.elapsed().as_secs_f64();
        if diverged.is_some() {
            // The finite episodes before it are logged; the job fails with the reason.
            if !logs.is_empty() {
                let _ = sender.blocking_send((logs, None));
            }
            return (trainer, seconds, diverged);
        }
        let stopping = trainer.is_done() || handles.stop.load(Ordering::Relaxed);
        let state = checkpoint_due(&trainer, last_checkpoint.elapsed(), stopping)
            .then(|| Checkpoint { state: trainer.state().clone(), seconds });
        if state.is_some() {
            last_checkpoint = Instant::now();
        }
        if (!logs.is_empty() && sender.blocking_send((logs, state)).is_err()) || stopping {
            return (trainer, seconds, None);
        }
    }
}

impl JobWork for TrainParams {
    async fn run(&self, ctx: &JobContext) -> Result<JobEnd, JobError> {
        let replay_bytes = self.replay.map_or(0, |r| r.bytes());
        let Reservation::Held(_memory) = ctx.inner.reserve_replay(replay_bytes, &ctx.handles.stop).await? else {
            return Ok(ctx.end_of_stopped_run());
        };
        let (trainer, seconds_before) = resume(ctx, self).await?;
        let first_episode = trainer.state().episodes_done;
        ctx.handles.progress.fetch_max(first_episode, Ordering::Relaxed);
        let mut stream = EngineStream::start(ctx, 4, move |inner, handles, sender: &mpsc::Sender<Slice>| {
            train_slices(trainer, seconds_before, inner, handles, sender)
        });
        let mut write_error = None;
        while let Some((logs, state)) = stream.next().await {
            let episodes_done = logs.last().map_or(0, |l| l.episode + 1);
            if let Err(e) = ctx.store().save_training_progress(&ctx.lease, &logs, state.as_ref(), episodes_done).await {
                write_error = Some(e);
                break;
            }
            ctx.inner.count_episodes(logs.len() as u64);
        }
        let (trainer, seconds, diverged) = stream.finish(write_error).await?;
        // What this process computed, so that an operator (and the resume tests) can tell a run
        // resumed from its checkpoint from one started again from its seed.
        let (from, to) = (first_episode, trainer.state().episodes_done);
        let start = if from > 0 { "resumed from its checkpoint" } else { "from its seed" };
        tracing::info!(job = %ctx.job.id, from, to, "training ran episodes {from}..{to} in this process ({start})");
        if let Some(diverged) = diverged {
            return Err(JobError::Diverged(diverged));
        }
        let end = if trainer.is_done() { JobEnd::Completed } else { ctx.end_of_stopped_run() };
        if trainer.state().last_delta_w.is_none() || matches!(end, JobEnd::Interrupted) {
            // Stopped before its first episode (nothing learned to keep), or to go on later.
            return Ok(end);
        }
        self.store_weights(ctx, &trainer, seconds, end).await?;
        // Either way the job's end is recorded with its weights.
        Ok(JobEnd::Completed)
    }
}

impl TrainParams {
    /// Done, or cancelled: a cancelled training keeps the weights of its last finished episode
    /// (the checkpoint just stored), marked partial.
    async fn store_weights(
        &self,
        ctx: &JobContext,
        trainer: &Trainer,
        seconds: f64,
        end: JobEnd,
    ) -> Result<(), JobError> {
        let state = trainer.state();
        let summary = training_summary(ctx.store(), ctx.job.id).await?;
        let params = serde_json::to_value(self).map_err(StoreError::from)?;
        let summary = serde_json::to_value(&summary).map_err(StoreError::from)?;
        let weights = NewWeights {
            run: 0,
            w: state.weights,
            q: trainer.model(),
            params: &params,
            // A cancelled run never met its stopping rule, whatever its last |delta w|.
            converged: trainer.is_done() && trainer.converged(),
            partial: !trainer.is_done(),
            episodes: state.episodes_done,
            last_delta_w: state.last_delta_w.expect("an episode was trained"),
            seconds,
            summary: &summary,
        };
        match end {
            JobEnd::Completed => ctx.store().complete_training(&ctx.lease, &weights).await?,
            _ => ctx.store().cancel_training(&ctx.lease, &weights).await?,
        };
        Ok(())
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
