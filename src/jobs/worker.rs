//! The loops of a process that runs jobs: the dispatcher that claims jobs (or helps with
//! units) when a slot is free, the heartbeat that keeps its leases and hears cancels, and the
//! run of one claimed job from start to its recorded end.

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::OwnedSemaphorePermit;

use super::{shard, Inner, JobContext, JobEnd, JobError, JobWork};
use crate::domain::WorkerId;
use crate::domain::{JobSpec, JobStatus};
use crate::store::{Job, Lease, StoreError};

/// This machine's name, for the workers list.
pub(super) fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "localhost".into())
}

/// Time between heartbeats: a third of the lease, and at most a second (a cancel is heard
/// within it even without notifications).
fn heartbeat_interval(lease_seconds: f64) -> Duration {
    Duration::from_secs_f64((lease_seconds / 3.0).min(1.0))
}

/// Extend the leases of the jobs running here; stop those whose lease was lost or whose
/// cancel was requested.
pub(super) async fn heartbeat(inner: Arc<Inner>, worker: WorkerId) {
    let mut shutdown = inner.shutdown.subscribe();
    let interval = heartbeat_interval(inner.config.lease.get());
    loop {
        let leases: Vec<(Lease, u64)> = inner
            .running
            .lock()
            .expect("running lock")
            .values()
            .map(|j| (j.lease.clone(), j.progress.load(Ordering::Relaxed)))
            .collect();
        match inner.store.heartbeat(worker, &leases, inner.config.lease.get()).await {
            Ok(held) => {
                let running = inner.running.lock().expect("running lock");
                for (lease, _) in &leases {
                    let Some(job) = running.get(&(lease.job, lease.unit)) else { continue };
                    match held.iter().find(|h| h.lease == *lease) {
                        Some(h) if h.cancel_requested => {
                            job.cancelled.store(true, Ordering::SeqCst);
                            job.stop.store(true, Ordering::SeqCst);
                        }
                        Some(_) => {}
                        None => {
                            tracing::warn!(job = %lease.job, "lost the lease of a job (another worker took it over): stopping it here");
                            job.lease_lost.store(true, Ordering::SeqCst);
                            job.stop.store(true, Ordering::SeqCst);
                        }
                    }
                }
            }
            Err(e) => tracing::warn!(error = %e, "heartbeat failed"),
        }
        // Beat until every job has ended, after shutdown too: their last writes need the lease.
        if *shutdown.borrow() && inner.running.lock().expect("running lock").is_empty() {
            return;
        }
        tokio::select! {
            _ = tokio::time::sleep(interval) => {}
            _ = shutdown.changed() => {}
        }
    }
}

/// Lower the calling thread's priority by `nice` (on Linux a nice value belongs to a thread).
pub(super) fn lower_priority(nice: i32) {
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

/// How often a cancelled job's holder looks whether its helpers have stopped.
const HELPERS_POLL: Duration = Duration::from_millis(50);

/// Before a cancelled job ends: wait until no helper computes a unit of it any more, so that
/// what they finished before the cancel is stored (they hear it within a heartbeat, stop within
/// an episode, store and let go). A helper that neither stops nor beats loses its lease, which
/// bounds the wait.
async fn wait_for_helpers(inner: &Inner, lease: &Lease) {
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(inner.config.lease.get() + 1.0);
    while tokio::time::Instant::now() < deadline {
        match inner.store.helpers_busy(lease).await {
            Ok(false) => return,
            Ok(true) => tokio::time::sleep(HELPERS_POLL).await,
            Err(e) => {
                tracing::warn!(job = %lease.job, error = %e, "cannot see whether helpers stopped");
                return;
            }
        }
    }
    tracing::warn!(job = %lease.job, "helpers of a cancelled job did not stop within their lease");
}

/// How often an idle worker looks for work nobody announced (units freed by a stopped helper,
/// leases that expired).
const IDLE_POLL: Duration = Duration::from_millis(500);

pub(super) async fn dispatch(inner: Arc<Inner>, worker: WorkerId) {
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
        match inner.store.claim_job(worker, inner.config.lease.get()).await {
            Ok(Some((job, lease))) => {
                tokio::spawn(run_job(inner.clone(), job, lease, permit));
            }
            // Nothing to take whole: help a running evaluation with one of its units.
            Ok(None) => match inner.store.claim_unit(worker, inner.config.lease.get()).await {
                Ok(Some((job, unit, lease))) => {
                    tokio::spawn(shard::run_unit(inner.clone(), job, unit, lease, permit));
                }
                Ok(None) => {
                    drop(permit);
                    tokio::select! {
                        _ = inner.wake.notified() => {}
                        _ = shutdown.changed() => return,
                        _ = tokio::time::sleep(IDLE_POLL) => {}
                    }
                }
                Err(e) => {
                    drop(permit);
                    tracing::error!(error = %e, "cannot read the units of running jobs");
                    tokio::time::sleep(Duration::from_secs(1)).await;
                }
            },
            Err(e) => {
                drop(permit);
                tracing::error!(error = %e, "cannot read the job queue");
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
        }
    }
}

async fn run_job(inner: Arc<Inner>, job: Job, lease: Lease, _permit: OwnedSemaphorePermit) {
    // The holder's count starts at 0 and is raised to where the run resumes; the heartbeat
    // records it only ever upwards (`Store::heartbeat`), so the job's progress never goes back.
    let registration = inner.register(lease.clone(), false);
    let handles = registration.handles.clone();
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
    let ctx = JobContext { inner: inner.clone(), job, lease: lease.clone(), handles };
    let result = match &ctx.job.spec {
        JobSpec::Train(params) => params.run(&ctx).await,
        JobSpec::Evaluate(params) => params.run(&ctx).await,
        JobSpec::Study(params) => params.run(&ctx).await,
    };
    let done = ctx.handles.progress.load(Ordering::Relaxed);
    let outcome = match result {
        Ok(JobEnd::Completed) => Ok(()),
        Ok(JobEnd::Cancelled) => {
            wait_for_helpers(&inner, &lease).await;
            inner.store.finish_job(&lease, JobStatus::Cancelled, None, done).await
        }
        Ok(JobEnd::Interrupted) if ctx.handles.lease_lost.load(Ordering::SeqCst) => Err(StoreError::LeaseLost(id)),
        Ok(JobEnd::Interrupted) => {
            tracing::info!(job = %id, "job requeued: it resumes from what it stored");
            inner.store.release(&lease).await
        }
        Err(JobError::Store(e @ StoreError::LeaseLost(_))) => Err(e),
        Err(e) => {
            tracing::error!(job = %id, error = %e, "job failed");
            inner.store.finish_job(&lease, JobStatus::Failed, Some(&e.to_string()), done).await
        }
    };
    super::log_end(id, None, outcome);
    drop(registration);
    tracing::info!(job = %id, "job ended");
}
