//! The job runner: a queue in the database, a bounded number of jobs running at once, engine
//! work on a rayon pool (never on the async runtime), results streamed to the store in
//! batches, cancellation, graceful shutdown and recovery after a crash.
//!
//! A job stores its work as it goes (episode batches, training checkpoints, finished study
//! trainings and cells), and running a job always starts from what is stored. So a job
//! interrupted by a crash or a shutdown is simply queued again and finishes with the same
//! results as an uninterrupted run. Each kind is one module behind [`JobWork`]; the shared
//! plumbing (pool, bounded channel, store writer, resume) is in `pipeline`, units computed out
//! of order in `shard`, and the loops of a process that runs jobs (dispatch, heartbeat, the run
//! of one job) in `worker`.

pub mod config;
mod evaluate;
mod evaluation_cell;
mod memory;
mod pipeline;
mod records;
mod runs;
mod shard;
mod study;
mod train;
mod worker;

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use tokio::sync::{watch, Notify, Semaphore};

pub use config::{JobSlots, LeaseSeconds, Nice, RunnerConfig, SubmissionLimits, Threads, DEFAULT_MAX_REPLAY_MIB, MIB};

use crate::domain::policy::PlayedPolicy;
use crate::domain::{JobId, JobInput, JobSpec, PolicyId, UnitId, WorkerId};
use crate::engine::params::ParamError;
use crate::store::{Admission, CancelOutcome, Job, Lease, Store, StoreError, Submitted, WorkerInfo};

#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("stored job parameters are invalid: {0}")]
    Params(String),
    #[error("the engine stopped unexpectedly: {0}")]
    Engine(String),
    /// A training left the finite range: nothing of it past its last finite episode is kept.
    #[error(transparent)]
    Diverged(#[from] crate::engine::training::Diverged),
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

/// Flags and counters of a job running in this process (its holder's run, or a unit of it).
#[derive(Debug)]
struct RunningJob {
    lease: Lease,
    /// Set by cancellation or shutdown: the engine stops within an episode.
    stop: AtomicBool,
    cancelled: AtomicBool,
    /// Set when the heartbeat found the lease gone (another worker holds the job now).
    lease_lost: AtomicBool,
    /// Work computed so far, in the job's progress measure: the holder's count of the job, or
    /// a unit's of itself. Ahead of what is stored by at most a batch; the heartbeat records it.
    progress: Arc<AtomicU64>,
}

impl RunningJob {
    fn new(lease: Lease, stopped: bool) -> RunningJob {
        RunningJob {
            lease,
            stop: AtomicBool::new(stopped),
            cancelled: AtomicBool::new(false),
            lease_lost: AtomicBool::new(false),
            progress: Arc::new(AtomicU64::new(0)),
        }
    }
}

/// A job held whole (None) or one of its units computed by a helper.
type RunKey = (JobId, Option<UnitId>);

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
    /// This process as a worker (None: `--api-only`).
    worker: Option<WorkerId>,
    pool: rayon::ThreadPool,
    config: RunnerConfig,
    slots: Arc<Semaphore>,
    /// The replay memory trainings may still take, one permit a MiB.
    replay_memory: Arc<Semaphore>,
    wake: Notify,
    shutdown: watch::Sender<bool>,
    /// What runs here: a job (its holder, unit None) or a helper's unit of one.
    running: Mutex<HashMap<RunKey, Arc<RunningJob>>>,
    /// Episodes simulated and stored here (one per method), for `/metrics`.
    episodes_simulated: AtomicU64,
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
    lease: Lease,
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
    /// The store submissions and cancels go to (see [`JobRunner::answering_through`]).
    requests: Store,
}

impl JobRunner {
    /// Episodes this process has simulated and stored (one per method), since it started.
    pub fn episodes_simulated(&self) -> u64 {
        self.inner.episodes_simulated.load(Ordering::Relaxed)
    }

    /// Start taking jobs (unless `runs_jobs` is off): register as a worker, claim queued jobs
    /// and jobs whose lease expired, keep the leases held by a heartbeat, and follow the
    /// store's notifications. Jobs other live workers hold are never touched.
    pub async fn start(store: Store, config: RunnerConfig) -> Result<JobRunner, JobError> {
        let nice = config.worker_nice.get();
        let threads = if config.runs_jobs { config.threads.get() } else { 1 };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("pegq-worker-{i}"))
            .start_handler(move |_| worker::lower_priority(nice))
            .build()
            .map_err(|e| JobError::Engine(format!("cannot start the worker pool: {e}")))?;
        let worker = if config.runs_jobs {
            let info = WorkerInfo {
                name: config
                    .worker_name
                    .clone()
                    .unwrap_or_else(|| format!("{}-{}", worker::host_name(), std::process::id())),
                host: worker::host_name(),
                pid: std::process::id(),
                threads: config.threads.get(),
            };
            let id = store.register_worker(&info).await?;
            tracing::info!(worker = %id, name = %info.name, threads = info.threads, "registered as a worker");
            Some(id)
        } else {
            None
        };
        let (shutdown, _) = watch::channel(false);
        let inner = Arc::new(Inner {
            store,
            worker,
            pool,
            slots: Arc::new(Semaphore::new(config.max_concurrent_jobs.get())),
            replay_memory: Arc::new(Semaphore::new(memory::replay_permits(config.max_replay_bytes) as usize)),
            config,
            wake: Notify::new(),
            shutdown,
            running: Mutex::new(HashMap::new()),
            episodes_simulated: AtomicU64::new(0),
        });
        if let Some(worker) = worker {
            let (on_job, on_cancel) = (Arc::downgrade(&inner), Arc::downgrade(&inner));
            let listening = inner
                .store
                .listen(
                    move || {
                        if let Some(inner) = on_job.upgrade() {
                            inner.wake.notify_one();
                        }
                    },
                    move |id| {
                        if let Some(inner) = on_cancel.upgrade() {
                            inner.stop_cancelled(id);
                        }
                    },
                )
                .await?;
            tracing::debug!(listening, "store notifications");
            tokio::spawn(worker::dispatch(inner.clone(), worker));
            tokio::spawn(worker::heartbeat(inner.clone(), worker));
        }
        let requests = inner.store.clone();
        Ok(JobRunner { inner, requests })
    }

    /// This runner with submissions and cancels going through `store` (the same database
    /// with a shorter wait for a connection: a request is answered promptly).
    pub fn answering_through(mut self, store: Store) -> JobRunner {
        self.requests = store;
        self
    }

    /// Resolve a submitted job (defaults, checks, the stored weights it names), queue it with
    /// what was `submitted` (its name and parameters as sent) and wake the dispatcher.
    pub async fn submit(&self, input: JobInput, submitted: &Submitted) -> Result<Job, SubmitError> {
        let store = &self.requests;
        let limits = self.inner.config.limits;
        let cap = limits.max_episodes;
        let spec = match input {
            JobInput::Train(input) => JobSpec::Train(input.resolve(cap)?),
            JobInput::Evaluate(input) => {
                let weights = match input.weights_id {
                    Some(id) if input.methods().iter().any(|m| m.needs_weights()) => {
                        let record = store
                            .weights(id)
                            .await?
                            .ok_or_else(|| ParamError::new("weights_id", format!("no weights with id {id}")))?;
                        Some(record.model())
                    }
                    _ => None,
                };
                let mut params = input.resolve(weights, cap)?;
                params.play_policies(played_policies(store, input.policies.as_deref()).await?)?;
                JobSpec::Evaluate(params)
            }
            JobInput::Study(input) => {
                let (mut stored, mut speeds) = (Vec::new(), Vec::new());
                for &id in input.weights_ids() {
                    let record = store
                        .weights(id)
                        .await?
                        .ok_or_else(|| ParamError::new("weights_ids", format!("no weights with id {id}")))?;
                    let training = record.training().ok();
                    stored.push((id, record.model(), training.as_ref().map(|t| t.seed)));
                    speeds.push((id, training.map(|t| t.game.evader_speed)));
                }
                let mut params = input.resolve(&stored, cap)?;
                params.note_trained_speeds(&speeds);
                params.play_policies(played_policies(store, input.policies.as_deref()).await?)?;
                JobSpec::Study(params)
            }
        };
        // Checked before the queue is: a request that is wrong gets 422 even when it is full.
        spec.check_bounds(limits.max_job_work)?;
        spec.check_replay(self.inner.config.max_replay_bytes)?;
        let job = match store.submit_job(&spec, submitted, limits.max_queued_jobs).await? {
            Admission::Queued(job) => *job,
            Admission::QueueFull(waiting) => return Err(SubmitError::QueueFull(waiting)),
        };
        self.inner.wake.notify_one();
        tracing::info!(job = %job.id, kind = %job.kind(), "job queued");
        Ok(job)
    }

    /// Cancel a job: a queued one at once, a running one within an episode (what it stored
    /// is kept).
    pub async fn cancel(&self, id: JobId) -> Result<CancelOutcome, StoreError> {
        let outcome = self.requests.request_cancel(id).await?;
        if outcome == CancelOutcome::Requested {
            // Here at once; a worker of another process hears it by notification or heartbeat.
            self.inner.stop_cancelled(id);
        }
        Ok(outcome)
    }

    /// Stop taking jobs, stop the running ones at their next episode, store what they did,
    /// put them back in the queue, and wait for all of that.
    pub async fn shutdown(&self) {
        let _ = self.inner.shutdown.send(true);
        for job in self.inner.running.lock().expect("running lock").values() {
            job.stop.store(true, Ordering::SeqCst);
        }
        let all = u32::try_from(self.inner.config.max_concurrent_jobs.get()).unwrap_or(u32::MAX);
        let _ = self.inner.slots.acquire_many(all).await;
        if let Some(worker) = self.inner.worker {
            if let Err(e) = self.inner.store.stop_worker(worker).await {
                tracing::warn!(error = %e, "cannot record this worker's stop");
            }
        }
    }
}

/// A run entered in [`Inner::running`] for as long as this lives: the heartbeat keeps its
/// lease and records its progress, and a cancel or shutdown reaches its flags.
struct Registration {
    inner: Arc<Inner>,
    key: RunKey,
    handles: Arc<RunningJob>,
}

impl Drop for Registration {
    fn drop(&mut self) {
        // Only this run's entry: a later run of the same job may have registered since.
        let mut running = self.inner.running.lock().expect("running lock");
        if running.get(&self.key).is_some_and(|j| Arc::ptr_eq(j, &self.handles)) {
            running.remove(&self.key);
        }
    }
}

impl Inner {
    /// Count episodes simulated and stored (one per method).
    fn count_episodes(&self, episodes: u64) {
        self.episodes_simulated.fetch_add(episodes, Ordering::Relaxed);
    }

    /// Enter a run under `lease` (stopped from the start when `stopped`).
    fn register(self: &Arc<Self>, lease: Lease, stopped: bool) -> Registration {
        let key = (lease.job, lease.unit);
        let handles = Arc::new(RunningJob::new(lease, stopped));
        self.running.lock().expect("running lock").insert(key, handles.clone());
        Registration { inner: self.clone(), key, handles }
    }

    /// Engine work on a blocking thread (never on the async runtime); it enters the pool
    /// itself, with [`Inner::on_pool`].
    async fn blocking<R: Send + 'static>(
        self: &Arc<Self>,
        work: impl FnOnce(&Inner) -> R + Send + 'static,
    ) -> Result<R, JobError> {
        let inner = self.clone();
        tokio::task::spawn_blocking(move || work(&inner)).await.map_err(|e| JobError::Engine(e.to_string()))
    }

    /// Run `work` as one task of the simulation pool. Long runs enter it a batch at a time,
    /// so that the jobs of this process take turns on it instead of the first one starving
    /// the others.
    fn on_pool<R: Send>(&self, work: impl FnOnce() -> R + Send) -> R {
        self.pool.install(work)
    }

    /// Stop a job running in this process because its cancel was requested.
    fn stop_cancelled(&self, id: JobId) {
        for (key, job) in self.running.lock().expect("running lock").iter() {
            if key.0 == id {
                job.cancelled.store(true, Ordering::SeqCst);
                job.stop.store(true, Ordering::SeqCst);
            }
        }
    }
}

/// Log how recording the end of a job's run (unit None) or of one of its units went.
fn log_end(job: JobId, unit: Option<UnitId>, recorded: Result<(), StoreError>) {
    match (recorded, unit) {
        (Ok(()), _) => {}
        // Another worker holds the job (or unit) now and continues from what this one stored.
        (Err(StoreError::LeaseLost(_)), None) => tracing::warn!(job = %job, "stopped: the job's lease was lost"),
        (Err(StoreError::LeaseLost(_)), Some(unit)) => {
            tracing::warn!(job = %job, unit = %unit, "a unit's lease was lost")
        }
        (Err(e), None) => tracing::error!(job = %job, error = %e, "cannot record the end of a job"),
        (Err(e), Some(unit)) => {
            tracing::error!(job = %job, unit = %unit, error = %e, "cannot record the end of a unit")
        }
    }
}

/// Run jobs until `shutdown` resolves (the `pegq worker` process); then checkpoint the running
/// ones, release their leases to other workers, and return.
pub async fn run_worker(
    store: Store,
    config: RunnerConfig,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), JobError> {
    let runner = JobRunner::start(store, config).await?;
    shutdown.await;
    tracing::info!("stopping: checkpointing running jobs and releasing their leases");
    runner.shutdown().await;
    Ok(())
}

/// The stored policies `ids` names, as a job plays them (`policies`: an unknown id is a 422).
async fn played_policies(store: &Store, ids: Option<&[PolicyId]>) -> Result<Vec<PlayedPolicy>, SubmitError> {
    let mut policies = Vec::new();
    for &id in ids.unwrap_or_default() {
        let record =
            store.policy(id).await?.ok_or_else(|| ParamError::new("policies", format!("no policy with id {id}")))?;
        let game_cost = crate::domain::policy::game_cost(record.summary.decision_us);
        policies.push(PlayedPolicy { id, name: record.name, game_cost, pursuers: record.pursuers });
    }
    Ok(policies)
}
