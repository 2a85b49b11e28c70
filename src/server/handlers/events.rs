//! Server-sent events: a job's live progress and its end (`/v1/jobs/{id}/events`), or every
//! job's (`/v1/events`).
//!
//! One poller per server ([`EventHub`]) reads the newest jobs from the store at most [`TICK`]
//! apart, and only while some stream is open; every stream diffs that shared snapshot against
//! what it has sent. So the store's load does not grow with the number of streams, which are
//! capped (`--max-streams`, 503 beyond) and end when the server shuts down.

use std::collections::HashMap;
use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::{Path, State};
use axum::http::header;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use futures_util::stream::{self, Stream, StreamExt};
use serde_json::{json, Value};
use tokio::sync::{watch, OwnedSemaphorePermit, Semaphore};

use super::jobs::job_summary_json;
use super::ApiResult;
use crate::domain::{JobId, JobStatus};
use crate::server::error::ApiError;
use crate::server::query::path_id;
use crate::server::AppState;
use crate::store::{Job, JobFilter, Store};

/// Least time between two polls of the store: at most a few events per second per job.
const TICK: Duration = Duration::from_millis(250);
/// Jobs the shared poller follows: the newest ones.
const FOLLOWED_JOBS: u32 = 200;

/// A job as the streams see it: where it stands, and its summary as of its last change of
/// status (what a `status` event sends, the job without its parameters, which run to
/// hundreds of kilobytes for a study: so a stream's opening burst stays a few hundred bytes a
/// job; `progress` events need only the numbers).
#[derive(Clone, Debug)]
struct JobView {
    id: JobId,
    status: JobStatus,
    done: u64,
    total: u64,
    json: Arc<Value>,
}

impl JobView {
    fn of(job: &Job) -> JobView {
        JobView {
            id: job.id,
            status: job.status,
            done: job.progress_done,
            total: job.progress_total,
            json: Arc::new(job_summary_json(job)),
        }
    }
}

/// The newest jobs, newest first, as the poller last read them.
type Snapshot = Arc<Vec<JobView>>;

/// The one poller of a server's event streams, and the cap on how many are open.
#[derive(Clone)]
pub struct EventHub {
    snapshot: watch::Receiver<Snapshot>,
    streams: Arc<Semaphore>,
    max_streams: usize,
    shutdown: watch::Receiver<bool>,
}

impl EventHub {
    /// Start the poller over `store`; it stops when `shutdown` turns true.
    pub fn start(store: Store, max_streams: usize, shutdown: watch::Receiver<bool>) -> EventHub {
        let (sender, snapshot) = watch::channel(Snapshot::default());
        let streams = Arc::new(Semaphore::new(max_streams));
        let hub = EventHub { snapshot, streams: streams.clone(), max_streams, shutdown: shutdown.clone() };
        tokio::spawn(poll(store, sender, streams, max_streams, shutdown));
        hub
    }

    /// The poller's snapshots from the next one on (a stream reads the store itself first).
    fn subscribe(&self) -> watch::Receiver<Snapshot> {
        let mut snapshot = self.snapshot.clone();
        snapshot.borrow_and_update();
        snapshot
    }

    /// A place for one more stream, or 503 when `max_streams` are open.
    fn admit(&self) -> Result<OwnedSemaphorePermit, ApiError> {
        self.streams.clone().try_acquire_owned().map_err(|_| {
            ApiError::unavailable(format!(
                "{} event streams are open, the most this server keeps (--max-streams); try again later",
                self.max_streams
            ))
        })
    }

    /// Resolves when the server starts shutting down.
    fn closing(&self) -> impl std::future::Future<Output = ()> + Send + 'static {
        let mut shutdown = self.shutdown.clone();
        async move {
            let _ = shutdown.wait_for(|&stopping| stopping).await;
        }
    }
}

/// Read where the newest jobs stand every tick while a stream is open; a job's whole record
/// (its parameters can be large) only when it is new or its status changed.
async fn poll(
    store: Store,
    sender: watch::Sender<Snapshot>,
    streams: Arc<Semaphore>,
    max_streams: usize,
    mut shutdown: watch::Receiver<bool>,
) {
    let mut known: HashMap<JobId, (JobStatus, Arc<Value>)> = HashMap::new();
    loop {
        if streams.available_permits() < max_streams {
            match snapshot(&store, &mut known).await {
                Ok(views) => {
                    sender.send_replace(Arc::new(views));
                }
                Err(e) => tracing::warn!(error = %e, "event streams: cannot read the jobs"),
            }
        }
        tokio::select! {
            _ = tokio::time::sleep(TICK) => {}
            _ = shutdown.wait_for(|&stopping| stopping) => return,
        }
    }
}

/// The followed jobs now, reusing the records of those whose status did not change.
async fn snapshot(
    store: &Store,
    known: &mut HashMap<JobId, (JobStatus, Arc<Value>)>,
) -> Result<Vec<JobView>, crate::store::StoreError> {
    let states = store.job_states(FOLLOWED_JOBS).await?;
    let mut views = Vec::with_capacity(states.len());
    for state in &states {
        let json = match known.get(&state.id) {
            Some((status, json)) if *status == state.status => json.clone(),
            _ => match store.job(state.id).await? {
                Some(job) => Arc::new(job_summary_json(&job)),
                None => continue,
            },
        };
        known.insert(state.id, (state.status, json.clone()));
        views.push(JobView {
            id: state.id,
            status: state.status,
            done: state.progress_done,
            total: state.progress_total,
            json,
        });
    }
    known.retain(|id, _| states.iter().any(|s| s.id == *id));
    Ok(views)
}

fn progress_event(job: &JobView) -> Event {
    Event::default()
        .event("progress")
        .json_data(json!({"id": job.id, "done": job.done, "total": job.total}))
        .expect("progress serializes")
}

fn status_event(job: &JobView) -> Event {
    Event::default().event("status").json_data(&*job.json).expect("jobs serialize")
}

/// Headers that keep proxies and compression layers from holding events back.
fn streaming(events: impl Stream<Item = Result<Event, Infallible>> + Send + 'static, hub: &EventHub) -> Response {
    let events = events.take_until(hub.closing());
    let mut response = Sse::new(events).keep_alive(KeepAlive::default()).into_response();
    let headers = response.headers_mut();
    headers.insert(header::CACHE_CONTROL, "no-cache".parse().expect("a header value"));
    headers.insert("x-accel-buffering", "no".parse().expect("a header value"));
    response
}

/// What one job's stream has sent so far.
struct Followed {
    store: Store,
    snapshot: watch::Receiver<Snapshot>,
    id: JobId,
    /// The job as first read (sent before anything from the poller).
    first: Option<JobView>,
    last_done: Option<u64>,
    finished: bool,
    _permit: OwnedSemaphorePermit,
}

impl Followed {
    /// The job's next state: the first read, then each snapshot the poller publishes (a job
    /// too old to be among the followed ones is read by itself, once a tick).
    async fn next_view(&mut self) -> Option<JobView> {
        if let Some(view) = self.first.take() {
            return Some(view);
        }
        self.snapshot.changed().await.ok()?;
        let found = self.snapshot.borrow_and_update().iter().find(|j| j.id == self.id).cloned();
        match found {
            Some(view) => Some(view),
            None => self.store.job(self.id).await.ok().flatten().map(|job| JobView::of(&job)),
        }
    }
}

pub async fn job_events(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Response> {
    let id: JobId = path_id(&id)?;
    let permit = state.events.admit()?;
    let Some(job) = state.store.job(id).await? else {
        return Err(ApiError::not_found(format!("no job with id {id}")));
    };
    let start = Followed {
        store: state.store.clone(),
        snapshot: state.events.subscribe(),
        id,
        first: Some(JobView::of(&job)),
        last_done: None,
        finished: false,
        _permit: permit,
    };
    let events = stream::unfold(start, |mut f| async move {
        if f.finished {
            return None;
        }
        loop {
            let view = f.next_view().await?;
            let mut out = Vec::new();
            // Progress only grows: a snapshot read just before the stream's own first read
            // can be older than it.
            if f.last_done.is_none_or(|last| view.done > last) && view.status == JobStatus::Running {
                f.last_done = Some(view.done);
                out.push(Ok::<_, Infallible>(progress_event(&view)));
            }
            if view.status.is_finished() {
                f.finished = true;
                out.push(Ok(status_event(&view)));
            }
            if !out.is_empty() {
                return Some((stream::iter(out), f));
            }
        }
    })
    .flatten();
    Ok(streaming(events, &state.events))
}

/// What the all-jobs stream has sent so far: each job's last status and progress.
struct Everything {
    snapshot: watch::Receiver<Snapshot>,
    first: Option<Snapshot>,
    seen: HashMap<JobId, (JobStatus, u64)>,
    _permit: OwnedSemaphorePermit,
}

pub async fn all_events(State(state): State<AppState>) -> ApiResult<Response> {
    let permit = state.events.admit()?;
    // The first event tells where every job stands now, not a tick ago.
    let jobs = state.store.jobs(&JobFilter::default(), FOLLOWED_JOBS, None).await?;
    let start = Everything {
        snapshot: state.events.subscribe(),
        first: Some(Arc::new(jobs.iter().map(JobView::of).collect())),
        seen: HashMap::new(),
        _permit: permit,
    };
    let events = stream::unfold(start, |mut e| async move {
        loop {
            let (jobs, first) = match e.first.take() {
                Some(jobs) => (jobs, true),
                None => {
                    e.snapshot.changed().await.ok()?;
                    (e.snapshot.borrow_and_update().clone(), false)
                }
            };
            let mut out = Vec::new();
            for job in jobs.iter().rev() {
                let before = e.seen.insert(job.id, (job.status, job.done));
                // The first read reports where every job stands; later ones what changed.
                if before.map(|b| b.0) != Some(job.status) {
                    out.push(Ok::<_, Infallible>(status_event(job)));
                } else if job.status == JobStatus::Running && before.is_some_and(|b| job.done > b.1) {
                    out.push(Ok(progress_event(job)));
                }
            }
            if !out.is_empty() || first {
                return Some((stream::iter(out), e));
            }
        }
    })
    .flatten();
    Ok(streaming(events, &state.events))
}
