//! The job runner: a queue in the database, a bounded number of jobs running at once, engine
//! work on a rayon pool (never on the async runtime), results streamed to the store in
//! batches, cancellation, graceful shutdown and recovery after a crash.
//!
//! A job stores its work as it goes (episode batches, training checkpoints), and running a
//! job always starts from what is stored. So a job interrupted by a crash or a shutdown is
//! simply queued again and finishes with the same results as an uninterrupted run.

pub mod params;

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::{mpsc, watch, Notify, OwnedSemaphorePermit, Semaphore};

use crate::engine::evaluation::{fold, report, EpisodeRecord, Evaluator, BATCH_EPISODES};
use crate::engine::training::{EpisodeLog, Trainer, TrainerState, TrainingSummary};
use crate::store::{Id, Job, JobKind, JobStatus, Store, StoreError};
use params::{EvaluateParams, TrainParams};

/// Training episodes stored per transaction (at most; a slow run flushes every half second).
const TRAINING_FLUSH_EPISODES: usize = 500;
const TRAINING_FLUSH_INTERVAL: Duration = Duration::from_millis(500);
/// Episodes read per query when an evaluation resumes.
const RESUME_PAGE_EPISODES: u64 = 8 * BATCH_EPISODES;

#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("stored job parameters are invalid: {0}")]
    Params(String),
    #[error("the engine stopped unexpectedly: {0}")]
    Engine(String),
}

/// Counters exported at /metrics.
#[derive(Debug, Default)]
pub struct Metrics {
    pub episodes_simulated: AtomicU64,
    pub http_requests: Mutex<std::collections::BTreeMap<(String, u16), u64>>,
}

impl Metrics {
    pub fn count_request(&self, method: &str, status: u16) {
        let mut map = self.http_requests.lock().expect("metrics lock");
        *map.entry((method.to_string(), status)).or_default() += 1;
    }
}

#[derive(Clone, Copy, Debug)]
pub struct RunnerConfig {
    /// Threads of the rayon pool that runs the engine.
    pub workers: usize,
    /// Jobs running at once; the rest wait in the queue, in order.
    pub max_concurrent_jobs: usize,
}

/// Flags and counters of a job running in this process.
#[derive(Debug, Default)]
struct RunningJob {
    /// Set by cancellation or shutdown: the engine stops within an episode.
    stop: AtomicBool,
    cancelled: AtomicBool,
    /// Episodes computed so far (ahead of what is stored by at most a batch).
    progress: AtomicU64,
}

/// How a job's run ended, when it did not fail.
enum JobEnd {
    Completed,
    Cancelled,
    Interrupted,
}

struct Inner {
    store: Store,
    pool: rayon::ThreadPool,
    config: RunnerConfig,
    slots: Arc<Semaphore>,
    wake: Notify,
    shutdown: watch::Sender<bool>,
    running: Mutex<HashMap<Id, Arc<RunningJob>>>,
    metrics: Arc<Metrics>,
}

/// Handle to the runner; cheap to clone.
#[derive(Clone)]
pub struct JobRunner {
    inner: Arc<Inner>,
}

impl JobRunner {
    /// Requeue jobs that were running when the last process died, and start dispatching.
    pub async fn start(store: Store, config: RunnerConfig, metrics: Arc<Metrics>) -> Result<JobRunner, JobError> {
        let recovered = store.requeue_running().await?;
        if recovered > 0 {
            tracing::info!(recovered, "requeued jobs that were running when the server last stopped");
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(config.workers)
            .thread_name(|i| format!("pegq-worker-{i}"))
            .build()
            .map_err(|e| JobError::Engine(format!("cannot start the worker pool: {e}")))?;
        let (shutdown, _) = watch::channel(false);
        let inner = Arc::new(Inner {
            store,
            pool,
            config,
            slots: Arc::new(Semaphore::new(config.max_concurrent_jobs)),
            wake: Notify::new(),
            shutdown,
            running: Mutex::new(HashMap::new()),
            metrics,
        });
        tokio::spawn(dispatch(inner.clone()));
        Ok(JobRunner { inner })
    }

    /// A job was queued: look at the queue now rather than at the next poll.
    pub fn notify(&self) {
        self.inner.wake.notify_one();
    }

    /// Stop a job running in this process (its cancellation is already recorded in the store).
    pub fn cancel(&self, id: Id) {
        if let Some(job) = self.inner.running.lock().expect("running lock").get(&id) {
            job.cancelled.store(true, Ordering::SeqCst);
            job.stop.store(true, Ordering::SeqCst);
        }
    }

    /// Episodes computed so far by a job running in this process.
    pub fn live_progress(&self, id: Id) -> Option<u64> {
        self.inner.running.lock().expect("running lock").get(&id).map(|j| j.progress.load(Ordering::Relaxed))
    }

    /// Stop taking jobs, stop the running ones at their next episode, store what they did,
    /// put them back in the queue, and wait for all of that.
    pub async fn shutdown(&self) {
        let _ = self.inner.shutdown.send(true);
        for job in self.inner.running.lock().expect("running lock").values() {
            job.stop.store(true, Ordering::SeqCst);
        }
        let all = u32::try_from(self.inner.config.max_concurrent_jobs).unwrap_or(u32::MAX);
        let _ = self.inner.slots.acquire_many(all).await;
    }
}

async fn dispatch(inner: Arc<Inner>) {
    let mut shutdown = inner.shutdown.subscribe();
    loop {
        if *shutdown.borrow() {
            return;
        }
        let permit = tokio::select! {
            permit = inner.slots.clone().acquire_owned() => match permit { Ok(p) => p, Err(_) => return },
            _ = shutdown.changed() => return,
        };
        if *shutdown.borrow() {
            return;
        }
        match inner.store.claim_next_queued().await {
            Ok(Some(job)) => {
                tokio::spawn(run_job(inner.clone(), job, permit));
            }
            Ok(None) => {
                drop(permit);
                tokio::select! {
                    _ = inner.wake.notified() => {}
                    _ = shutdown.changed() => return,
                    _ = tokio::time::sleep(Duration::from_secs(1)) => {}
                }
            }
            Err(e) => {
                drop(permit);
                tracing::error!(error = %e, "cannot read the job queue");
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
        }
    }
}

async fn run_job(inner: Arc<Inner>, job: Job, _permit: OwnedSemaphorePermit) {
    let handles = Arc::new(RunningJob::default());
    handles.progress.store(job.progress_done, Ordering::Relaxed);
    inner.running.lock().expect("running lock").insert(job.id, handles.clone());
    // A cancellation recorded before this process registered the job.
    match inner.store.job(job.id).await {
        Ok(Some(current)) if current.cancel_requested => {
            handles.cancelled.store(true, Ordering::SeqCst);
            handles.stop.store(true, Ordering::SeqCst);
        }
        _ => {}
    }
    if *inner.shutdown.borrow() {
        handles.stop.store(true, Ordering::SeqCst);
    }
    tracing::info!(job = job.id, kind = job.kind.as_str(), "job started");
    let result = match job.kind {
        JobKind::Train => run_training(&inner, &job, &handles).await,
        JobKind::Evaluate => run_evaluation(&inner, &job, &handles).await,
    };
    let outcome = match result {
        Ok(JobEnd::Completed) => Ok(()),
        Ok(JobEnd::Cancelled) => inner.store.finish_job(job.id, JobStatus::Cancelled, None).await,
        Ok(JobEnd::Interrupted) => inner.store.requeue(job.id).await,
        Err(e) => {
            tracing::error!(job = job.id, error = %e, "job failed");
            inner.store.finish_job(job.id, JobStatus::Failed, Some(&e.to_string())).await
        }
    };
    if let Err(e) = outcome {
        tracing::error!(job = job.id, error = %e, "cannot record the end of a job");
    }
    inner.running.lock().expect("running lock").remove(&job.id);
    tracing::info!(job = job.id, "job ended");
}

fn end_of_interrupted_run(handles: &RunningJob) -> JobEnd {
    if handles.cancelled.load(Ordering::SeqCst) {
        JobEnd::Cancelled
    } else {
        JobEnd::Interrupted
    }
}

async fn run_evaluation(inner: &Arc<Inner>, job: &Job, handles: &Arc<RunningJob>) -> Result<JobEnd, JobError> {
    let params: EvaluateParams =
        serde_json::from_value(job.params.clone()).map_err(|e| JobError::Params(e.to_string()))?;
    let evaluator = Arc::new(Evaluator::new(&params.to_spec()).map_err(|e| JobError::Params(e.to_string()))?);
    let evaluation_id = inner
        .store
        .evaluation_of_job(job.id)
        .await?
        .ok_or_else(|| JobError::Params("the job has no evaluation row".into()))?
        .id;
    let per_episode = evaluator.methods().len() as u64;

    // Fold what is already stored, in the engine's order, so the statistics come out
    // bit-identical to an uninterrupted run.
    let mut accumulators = evaluator.empty_accumulators();
    let mut start = 0u64;
    loop {
        let page = inner.store.episodes_in_range(evaluation_id, start, start + RESUME_PAGE_EPISODES).await?;
        fold(&mut accumulators, &page);
        match page.last() {
            Some(last) if last.index + 1 == start + RESUME_PAGE_EPISODES => start += RESUME_PAGE_EPISODES,
            Some(last) => {
                start = last.index + 1;
                break;
            }
            None => break,
        }
    }
    let stored: u64 = accumulators.values().map(|a| a.episodes).sum();
    if stored != start * per_episode || (start % BATCH_EPISODES != 0 && start != evaluator.episodes()) {
        return Err(JobError::Params(format!(
            "stored episodes are not a prefix of whole batches ({stored} outcomes for {start} episodes)"
        )));
    }
    handles.progress.store(start, Ordering::Relaxed);

    // One pool task per batch (not one per job), so that concurrent jobs take turns on the
    // pool instead of the first one starving the others, and no pool thread ever waits on the
    // channel.
    let (sender, mut receiver) = mpsc::channel::<Vec<EpisodeRecord>>(2);
    let engine = {
        let inner = inner.clone();
        let evaluator = evaluator.clone();
        let handles = handles.clone();
        tokio::task::spawn_blocking(move || {
            let mut next = start;
            while next < evaluator.episodes() {
                let end = (next + BATCH_EPISODES).min(evaluator.episodes());
                let Some(records) =
                    inner.pool.install(|| evaluator.run_batch_unless(next..end, &handles.stop, &handles.progress))
                else {
                    break;
                };
                fold(&mut accumulators, &records);
                if sender.blocking_send(records).is_err() {
                    break;
                }
                next = end;
            }
            accumulators
        })
    };
    let mut done = start;
    let mut write_error = None;
    while let Some(batch) = receiver.recv().await {
        let episodes = batch.len() as u64 / per_episode;
        if let Err(e) = inner.store.store_episodes(job.id, evaluation_id, &batch, done + episodes).await {
            handles.stop.store(true, Ordering::SeqCst);
            write_error = Some(e);
            break;
        }
        done += episodes;
        inner.metrics.episodes_simulated.fetch_add(episodes * per_episode, Ordering::Relaxed);
    }
    drop(receiver);
    let accumulators = engine.await.map_err(|e| JobError::Engine(e.to_string()))?;
    if let Some(e) = write_error {
        return Err(e.into());
    }
    if done < evaluator.episodes() {
        return Ok(end_of_interrupted_run(handles));
    }
    let report = report(&accumulators);
    let stats = serde_json::to_value(&report.methods).map_err(StoreError::from)?;
    let decision_time = serde_json::to_value(&report.decision_time_us).map_err(StoreError::from)?;
    inner.store.complete_evaluation(job.id, evaluation_id, &stats, &decision_time, done).await?;
    Ok(JobEnd::Completed)
}

async fn run_training(inner: &Arc<Inner>, job: &Job, handles: &Arc<RunningJob>) -> Result<JobEnd, JobError> {
    let params: TrainParams =
        serde_json::from_value(job.params.clone()).map_err(|e| JobError::Params(e.to_string()))?;
    let spec = params.to_spec();
    let mut trainer = match &job.checkpoint {
        Some(checkpoint) => {
            let state: TrainerState =
                serde_json::from_value(checkpoint.clone()).map_err(|e| JobError::Params(e.to_string()))?;
            inner.store.truncate_training_log(job.id, state.episodes_done).await?;
            Trainer::resume(&spec, state)
        }
        None => {
            inner.store.truncate_training_log(job.id, 0).await?;
            Trainer::new(&spec)
        }
    }
    .map_err(|e| JobError::Params(e.to_string()))?;
    handles.progress.store(trainer.state().episodes_done, Ordering::Relaxed);

    // Training is sequential: it runs on the pool a slice at a time (at most
    // TRAINING_FLUSH_EPISODES episodes or TRAINING_FLUSH_INTERVAL), and each slice is stored
    // with the trainer state after it, which is the checkpoint a resumed run starts from.
    let (sender, mut receiver) = mpsc::channel::<(Vec<EpisodeLog>, TrainerState)>(4);
    let engine = {
        let inner = inner.clone();
        let handles = handles.clone();
        tokio::task::spawn_blocking(move || {
            loop {
                let logs = inner.pool.install(|| {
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
        })
    };
    let mut write_error = None;
    while let Some((logs, state)) = receiver.recv().await {
        if let Err(e) = inner.store.save_training_progress(job.id, &logs, &state).await {
            handles.stop.store(true, Ordering::SeqCst);
            write_error = Some(e);
            break;
        }
        inner.metrics.episodes_simulated.fetch_add(logs.len() as u64, Ordering::Relaxed);
    }
    drop(receiver);
    let trainer = engine.await.map_err(|e| JobError::Engine(e.to_string()))?;
    if let Some(e) = write_error {
        return Err(e.into());
    }
    if !trainer.is_done() {
        return Ok(end_of_interrupted_run(handles));
    }
    let state = trainer.state();
    let summary = training_summary(&inner.store, job.id).await?;
    let params_json = serde_json::to_value(&params).map_err(StoreError::from)?;
    let summary_json = serde_json::to_value(&summary).map_err(StoreError::from)?;
    inner
        .store
        .complete_training(
            job.id,
            state.weights,
            &params_json,
            trainer.converged(),
            state.episodes_done,
            state.last_delta_w.unwrap_or(f64::INFINITY),
            &summary_json,
        )
        .await?;
    Ok(JobEnd::Completed)
}

/// The summary of a stored training log.
async fn training_summary(store: &Store, job_id: Id) -> Result<TrainingSummary, StoreError> {
    let mut log = Vec::new();
    loop {
        let page = store.training_log(job_id, log.len() as u64, 50_000).await?;
        if page.is_empty() {
            break;
        }
        log.extend(page);
    }
    Ok(TrainingSummary::of(&log))
}
