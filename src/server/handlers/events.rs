//! Server-sent events: a job's live progress and its end (`/v1/jobs/{id}/events`), or every
//! job's (`/v1/events`). The stream polls the store and the runner's live counters at most
//! [`TICK`] apart and sends only what changed.

use std::collections::HashMap;
use std::convert::Infallible;
use std::time::Duration;

use axum::extract::{Path, State};
use axum::http::header;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use futures_util::stream::{self, StreamExt};
use serde_json::{json, Value};

use super::jobs::job_json;
use super::ApiResult;
use crate::domain::{JobId, JobStatus};
use crate::server::error::ApiError;
use crate::server::query::path_id;
use crate::server::AppState;
use crate::store::JobFilter;

/// Least time between two polls of a stream: at most a few events per second per job.
const TICK: Duration = Duration::from_millis(250);
/// Jobs `/v1/events` follows: the newest ones.
const FOLLOWED_JOBS: u32 = 200;

fn progress_event(job: &Value) -> Event {
    Event::default()
        .event("progress")
        .json_data(json!({"id": job["id"], "done": job["progress"]["done"], "total": job["progress"]["total"]}))
        .expect("progress serializes")
}

fn status_event(job: &Value) -> Event {
    Event::default().event("status").json_data(job).expect("jobs serialize")
}

/// Headers that keep proxies and compression layers from holding events back.
fn streaming(sse: impl IntoResponse) -> Response {
    let mut response = sse.into_response();
    let headers = response.headers_mut();
    headers.insert(header::CACHE_CONTROL, "no-cache".parse().expect("a header value"));
    headers.insert("x-accel-buffering", "no".parse().expect("a header value"));
    response
}

/// What one job's stream has sent so far.
struct Followed {
    state: AppState,
    id: JobId,
    last_done: Option<u64>,
    finished: bool,
    first: bool,
}

pub async fn job_events(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Response> {
    let id: JobId = path_id(&id)?;
    if state.store.job(id).await?.is_none() {
        return Err(ApiError::not_found(format!("no job with id {id}")));
    }
    let start = Followed { state, id, last_done: None, finished: false, first: true };
    let events = stream::unfold(start, |mut f| async move {
        if f.finished {
            return None;
        }
        let mut out = Vec::new();
        loop {
            if !f.first {
                tokio::time::sleep(TICK).await;
            }
            f.first = false;
            let Ok(Some(job)) = f.state.store.job(f.id).await else {
                return None;
            };
            let value = job_json(&job, f.state.runner.live_progress(job.id));
            let done = value["progress"]["done"].as_u64();
            if f.last_done != done && job.status == JobStatus::Running {
                f.last_done = done;
                out.push(Ok::<_, Infallible>(progress_event(&value)));
            }
            if job.status.is_finished() {
                f.finished = true;
                out.push(Ok(status_event(&value)));
            }
            if !out.is_empty() {
                return Some((stream::iter(out), f));
            }
        }
    })
    .flatten();
    Ok(streaming(Sse::new(events).keep_alive(KeepAlive::default())))
}

/// What the all-jobs stream has sent so far: each job's last status and progress.
struct Everything {
    state: AppState,
    seen: HashMap<JobId, (JobStatus, u64)>,
    first: bool,
}

pub async fn all_events(State(state): State<AppState>) -> Response {
    let start = Everything { state, seen: HashMap::new(), first: true };
    let events = stream::unfold(start, |mut e| async move {
        loop {
            if !e.first {
                tokio::time::sleep(TICK).await;
            }
            let first = std::mem::replace(&mut e.first, false);
            let Ok(jobs) = e.state.store.jobs(&JobFilter::default(), FOLLOWED_JOBS, None).await else {
                continue;
            };
            let mut out = Vec::new();
            for job in jobs.iter().rev() {
                let value = job_json(job, e.state.runner.live_progress(job.id));
                let done = value["progress"]["done"].as_u64().unwrap_or(0);
                let before = e.seen.insert(job.id, (job.status, done));
                // The first poll reports where every job stands; later ones what changed.
                if before.map(|b| b.0) != Some(job.status) {
                    out.push(Ok::<_, Infallible>(status_event(&value)));
                } else if job.status == JobStatus::Running && before.map(|b| b.1) != Some(done) {
                    out.push(Ok(progress_event(&value)));
                }
            }
            if !out.is_empty() || first {
                return Some((stream::iter(out), e));
            }
        }
    })
    .flatten();
    streaming(Sse::new(events).keep_alive(KeepAlive::default()))
}
