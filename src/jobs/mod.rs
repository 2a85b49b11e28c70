//! The job runner: a queue in the database, a bounded number of jobs running at once, engine
//! work on a rayon pool (never on the async runtime), results streamed to the store in
//! batches, cancellation, graceful shutdown and recovery after a crash.
//!
//! A job stores its work as it goes (episode batches, training checkpoints, finished study
//! trainings and cells), and running a job always starts from what is stored. So a job
//! interrupted by a crash or a shutdown is simply queued again and finishes with the same
//! results as an uninterrupted run. Each kind is one module behind [`JobWork`]; the shared
//! plumbing (pool, bounded channel, store writer, resume) is in `pipeline`.

mod evaluate;
mod pipeline;
mod study;
mod train;

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::sync::{watch, Notify, OwnedSemaphorePermit, Semaphore};

use crate::domain::{JobId, JobInput, JobSpec, JobStatus};
use crate::engine::params::ParamError;
use crate::engine::policy::QWeights;
use crate::store::{CancelOutcome, Job, Store, StoreError};

#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("stored job parameters are invalid: {0}")]
    Params(String),
    #[error("the engine stopped unexpectedly: {0}")]
    Engine(String),
}

/// Why a submission was refused.
#[derive(Debug, thiserror::Error)]
pub enum SubmitError {
    #[error(transparent)]
    Invalid(#[from] ParamError),
    #[error("the queue is full ({0} jobs wait); try again later")]
    QueueFull(u64),
    #[error(transparent)]
    Store(#[from] StoreError),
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
    /// Jobs that may wait in the queue.
    pub max_queued_jobs: u64,
    /// Most episodes one evaluation (or training, as max_episodes) may ask for.
    pub max_episodes: u64,
    /// Nice value of the simulation threads (Linux; 0 leaves them at the server's priority),
    /// so that the API answers promptly while simulations keep every core busy.
    pub worker_nice: i32,
}

/// Flags and counters of a job running in this process.
#[derive(Debug, Default)]
struct RunningJob {
    /// Set by cancellation or shutdown: the engine stops within an episode.
    stop: AtomicBool,
    cancelled: AtomicBool,
    /// Units of work computed so far (ahead of what is stored by at most a batch).
    progress: AtomicU64,
}

/// How a job's run ended, when it did not fail.
enum JobEnd {
    /// The kind stored its results and recorded the job's end (succeeded, or cancelled with
    /// what it kept).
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
    running: Mutex<HashMap<JobId, Arc<RunningJob>>>,
    metrics: Arc<Metrics>,
}

/// What a job kind does when it runs: continue from what the job stored to the end, or until
/// it is stopped.
trait JobWork {
    fn run(&self, ctx: &JobContext) -> impl std::future::Future<Output = Result<JobEnd, JobError>> + Send;
}

/// A running job's view of the runner.
struct JobContext {
    inner: Arc<Inner>,
    job: Job,
    handles: Arc<RunningJob>,
}

impl JobContext {
    fn store(&self) -> &Store {
        &self.inner.store
    }

    /// How a stopped run ends: cancelled, or interrupted by shutdown (and requeued).
    fn end_of_stopped_run(&self) -> JobEnd {
        if self.handles.cancelled.load(Ordering::SeqCst) {
            JobEnd::Cancelled
        } else {
            JobEnd::Interrupted
        }
    }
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
        let nice = config.worker_nice;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(config.workers)
            .thread_name(|i| format!("pegq-worker-{i}"))
            .start_handler(move |_| lower_priority(nice))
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

    /// Resolve a submitted job (defaults, checks, the stored weights it names), queue it and
    /// wake the dispatcher.
    pub async fn submit(&self, input: JobInput) -> Result<Job, SubmitError> {
        let store = &self.inner.store;
        let queued = store.job_counts().await?.into_iter().find(|(s, _)| *s == JobStatus::Queued).map_or(0, |c| c.1);
        if queued >= self.inner.config.max_queued_jobs {
            return Err(SubmitError::QueueFull(queued));
        }
        let cap = self.inner.config.max_episodes;
        let spec = match input {
            JobInput::Train(input) => JobSpec::Train(input.resolve(cap)?),
            JobInput::Evaluate(input) => {
                let weights = match input.weights_id {
                    Some(id) if input.methods().iter().any(|m| m.needs_weights()) => {
                        let record = store
                            .weights(id)
                            .await?
                            .ok_or_else(|| ParamError::new("weights_id", format!("no weights with id {id}")))?;
                        Some(QWeights(record.w))
                    }
                    _ => None,
                };
                JobSpec::Evaluate(input.resolve(weights, cap)?)
            }
            JobInput::Study(input) => {
                let mut stored = Vec::new();
                for &id in input.weights_ids() {
                    let record = store
                        .weights(id)
                        .await?
                        .ok_or_else(|| ParamError::new("weights_ids", format!("no weights with id {id}")))?;
                    stored.push((id, QWeights(record.w), record.train_seed()));
                }
                JobSpec::Study(input.resolve(&stored, cap)?)
            }
        };
        let job = store.insert_job(&spec).await?;
        self.inner.wake.notify_one();
        tracing::info!(job = %job.id, kind = %job.kind(), "job queued");
        Ok(job)
    }

    /// Cancel a job: a queued one at once, a running one within an episode (what it stored
    /// is kept).
    pub async fn cancel(&self, id: JobId) -> Result<CancelOutcome, StoreError> {
        let outcome = self.inner.store.request_cancel(id).await?;
        if outcome == CancelOutcome::Requested {
            if let Some(job) = self.inner.running.lock().expect("running lock").get(&id) {
                job.cancelled.store(true, Ordering::SeqCst);
                job.stop.store(true, Ordering::SeqCst);
            }
        }
        Ok(outcome)
    }

    /// Units of work computed so far by a job running in this process.
    pub fn live_progress(&self, id: JobId) -> Option<u64> {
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

/// Lower the calling thread's priority by `nice` (on Linux a nice value belongs to a thread).
fn lower_priority(nice: i32) {
    #[cfg(target_os = "linux")]
    if nice > 0 {
        // SAFETY: plain system calls on the calling thread, with no memory passed.
        let result = unsafe { libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, nice) };
        if result != 0 {
            tracing::warn!(nice, "cannot lower the priority of a simulation thread");
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = nice;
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
    let id = job.id;
    tracing::info!(job = %id, kind = %job.kind(), "job started");
    let ctx = JobContext { inner: inner.clone(), job, handles };
    let result = match &ctx.job.spec {
        JobSpec::Train(params) => params.run(&ctx).await,
        JobSpec::Evaluate(params) => params.run(&ctx).await,
        JobSpec::Study(params) => params.run(&ctx).await,
    };
    let outcome = match result {
        Ok(JobEnd::Completed) => Ok(()),
        Ok(JobEnd::Cancelled) => inner.store.finish_job(id, JobStatus::Cancelled, None).await,
        Ok(JobEnd::Interrupted) => {
            tracing::info!(job = %id, "job requeued: it resumes from what it stored");
            inner.store.requeue(id).await
        }
        Err(e) => {
            tracing::error!(job = %id, error = %e, "job failed");
            inner.store.finish_job(id, JobStatus::Failed, Some(&e.to_string())).await
        }
    };
    if let Err(e) = outcome {
        tracing::error!(job = %id, error = %e, "cannot record the end of a job");
    }
    inner.running.lock().expect("running lock").remove(&id);
    tracing::info!(job = %id, "job ended");
}
