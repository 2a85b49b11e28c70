//! Route handlers, one module per resource, and what they share: body and query parsing,
//! paging, and the JSON shapes of jobs and evaluations.

mod evaluations;
mod events;
mod games;
mod jobs;
mod policies;
mod studies;
mod study_episodes;
mod weights;
mod workers;

pub use evaluations::{
    episodes_csv, get_evaluation, list_episodes, list_evaluations, rates_svg, trajectory, trajectory_svg,
};
pub use events::{all_events, job_events, EventHub};
pub use games::solve_game;
pub use jobs::{cancel_job, create_job, get_job, list_jobs};
pub use policies::{create_policy, get_policy, list_policies, policy_model, policy_outputs};
pub use studies::{
    get_study, heatmap_svg, list_studies, plot_svg, study_cells_csv, study_paired_csv, study_table_tex,
    training_svg as study_training_svg,
};
pub use study_episodes::study_episodes_csv;
pub use weights::{curve_svg, get_weights, list_weights, weights_log, weights_log_csv};
pub use workers::list_workers;

/// What the dashboard pages share with the API handlers: lookups, statistics, pictures and
/// the live workers.
pub(super) mod pictures {
    pub(in crate::server) use super::evaluations::{
        find_evaluation, parse_cursor as parse_episode_cursor, rates_picture, trajectory_picture,
    };
    pub(in crate::server) use super::studies::{
        cells as study_cells, find_study, heatmap_picture, heatmap_slice, plot_picture, training_picture,
    };
    pub(in crate::server) use super::weights::{curve_picture, drawn_log, find_weights, step_size_vanished_at};
    pub(in crate::server) use super::workers::live_workers;
    pub(in crate::server) use super::{drawn_off_runtime, evaluation_stats, labelled_stats};
}

use std::collections::BTreeMap;
use std::fmt::Write;

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::{json, Map, Value};

use super::error::ApiError;
use super::query::QueryParams;
use super::AppState;
use crate::charts::PictureFormat;
use crate::domain::JobStatus;
use crate::engine::policy::{Method, MethodLabel};
use crate::engine::stats::{MethodStats, StatsAccumulator};
use crate::store::EvaluationRecord;

const DEFAULT_PAGE: u32 = 50;
const MAX_PAGE: u32 = 1000;

type ApiResult<T> = Result<T, ApiError>;

/// Parse a JSON body, mapping size and syntax problems to 413 and 400.
pub(super) fn json_body(body: Result<Bytes, BytesRejection>) -> ApiResult<Value> {
    let bytes = body.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::too_large(format!("request bodies are limited to {} bytes", super::MAX_BODY_BYTES))
        } else {
            ApiError::malformed(e.body_text())
        }
    })?;
    crate::domain::json::strict_json(&bytes)
        .map_err(|e| ApiError::malformed(format!("the body is not valid JSON: {e}")))
}

/// Draw a picture on the blocking pool (drawing is CPU work the async runtime must not do).
pub(in crate::server) async fn drawn_off_runtime(
    draw: impl FnOnce() -> Result<String, crate::charts::ChartError> + Send + 'static,
) -> ApiResult<String> {
    tokio::task::spawn_blocking(draw).await.map_err(ApiError::internal)?.map_err(ApiError::internal)
}

/// The form a picture is asked for in (`format`: svg, the default, pdf or png).
pub(super) fn picture_format(q: &mut QueryParams) -> ApiResult<PictureFormat> {
    Ok(q.take::<PictureFormat>("format")?.unwrap_or_default())
}

/// A picture as a response in `format`: the SVG as drawn, or printed from it to PDF or PNG
/// on the blocking pool.
pub(super) async fn picture_response(svg: String, format: PictureFormat) -> ApiResult<Response> {
    let bytes = match format {
        PictureFormat::Svg => svg.into_bytes(),
        _ => tokio::task::spawn_blocking(move || crate::charts::render(svg, format))
            .await
            .map_err(ApiError::internal)?
            .map_err(ApiError::internal)?,
    };
    Ok(([(header::CONTENT_TYPE, format.content_type())], bytes).into_response())
}

pub(super) fn page_json(key: &str, items: Vec<Value>, next_cursor: Option<String>) -> Json<Value> {
    Json(json!({ key: items, "next_cursor": next_cursor }))
}

/// A CSV file as a download (`Content-Disposition: attachment`).
pub(super) fn csv_attachment(filename: &str, csv: impl Into<axum::body::Body>) -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/csv; charset=utf-8".to_string()),
            (header::CONTENT_DISPOSITION, format!("attachment; filename=\"{filename}\"")),
        ],
        csv.into(),
    )
        .into_response()
}

/// Why a streamed download stopped early (the client sees a truncated body).
pub(super) type StreamError = Box<dyn std::error::Error + Send + Sync>;

/// A CSV download streamed a chunk at a time: `header`, then the chunks `next_chunk` makes
/// from each cursor until it says None, so memory holds one chunk whatever the table's size.
/// At most `--max-downloads` stream at once, each holding its place until its last byte; one
/// more is refused (503) before its first byte, so an answered download is not starved of the
/// database halfway (a cut one ends without chunked encoding's last chunk: never a whole file).
pub(super) fn csv_download<C, F, Fut>(
    state: &AppState,
    filename: &str,
    header: String,
    start: C,
    mut next_chunk: F,
) -> ApiResult<Response>
where
    C: Send + 'static,
    F: FnMut(C) -> Fut + Send + 'static,
    Fut: std::future::Future<Output = Result<Option<(String, C)>, StreamError>> + Send + 'static,
{
    use futures_util::StreamExt;
    let place = state.downloads.clone().try_acquire_owned().map_err(|_| {
        ApiError::unavailable(format!(
            "{} downloads are streaming (--max-downloads); try again when one has finished",
            state.max_downloads
        ))
    })?;
    let next_chunk = move |cursor| {
        let _held = &place;
        next_chunk(cursor)
    };
    let rows = futures_util::stream::try_unfold(start, next_chunk)
        .filter(|chunk| std::future::ready(!matches!(chunk, Ok(text) if text.is_empty())))
        .map(|chunk| chunk.map(Bytes::from).inspect_err(|e| tracing::warn!("a CSV download stopped early: {e}")));
    let body = futures_util::stream::once(std::future::ready(Ok(Bytes::from(header)))).chain(rows);
    Ok(csv_attachment(filename, axum::body::Body::from_stream(body)))
}

/// How long a download's chunk waits out a busy database before the stream is cut.
const DOWNLOAD_PATIENCE: std::time::Duration = std::time::Duration::from_secs(30);

/// A download's read of the store, tried again while the database is busy (no connection free
/// in time): a download that has begun has promised its rows.
pub(super) async fn patiently<T, Fut>(read: impl Fn() -> Fut) -> Result<T, crate::store::StoreError>
where
    Fut: std::future::Future<Output = Result<T, crate::store::StoreError>>,
{
    let deadline = std::time::Instant::now() + DOWNLOAD_PATIENCE;
    loop {
        match read().await {
            Err(e) if e.is_unavailable() && std::time::Instant::now() < deadline => {
                tokio::time::sleep(std::time::Duration::from_millis(50)).await;
            }
            result => return result,
        }
    }
}

/// The cursor of the page after `items`: a full page may have a successor, a short one has not.
pub(super) fn next_cursor<T>(items: &[T], limit: u32, cursor: impl Fn(&T) -> String) -> Option<String> {
    if items.len() == limit as usize {
        items.last().map(cursor)
    } else {
        None
    }
}

/// The `cursor` query parameter of pages ordered by id.
pub(super) fn cursor_id<T: std::str::FromStr>(params: &mut QueryParams) -> ApiResult<Option<T>>
where
    T::Err: std::fmt::Display,
{
    params.take::<T>("cursor")
}

/// Statistics of an evaluation by method label (final ones when it finished, otherwise
/// aggregated from the episodes stored so far), whether they are partial, and the mean
/// decision time per label. An evaluation job's policies play in evaluations of their own:
/// theirs are shown beside its methods, as `policy:NAME`.
pub(in crate::server) async fn evaluation_stats(
    state: &AppState,
    e: &EvaluationRecord,
) -> ApiResult<(Value, bool, Value)> {
    let (mut methods, mut partial, mut decision) = own_stats(state, e).await?;
    if e.policy_id.is_none() && !e.params.policies.is_empty() {
        let of_policies = state.store.policy_evaluations_of_job(e.job_id).await?;
        for (of_policy, played) in of_policies.iter().zip(&e.params.policies) {
            let (stats, part, time) = own_stats(state, of_policy).await?;
            let label = MethodLabel::Policy(played.name.to_string()).to_string();
            methods[&label] = stats[Method::Policy.as_str()].clone();
            decision[&label] = time[Method::Policy.as_str()].clone();
            partial |= part;
        }
    }
    Ok((methods, partial, decision))
}

/// Statistics by label (of [`evaluation_stats`]), methods first in the method table's order,
/// then policies by name.
pub(in crate::server) fn labelled_stats(stats: Value) -> ApiResult<BTreeMap<MethodLabel, MethodStats>> {
    let stats: BTreeMap<String, MethodStats> = serde_json::from_value(stats).map_err(ApiError::internal)?;
    stats
        .into_iter()
        .map(|(label, s)| {
            let parsed =
                MethodLabel::parse(&label).ok_or_else(|| ApiError::internal(format!("stored label '{label}'")))?;
            Ok((parsed, s))
        })
        .collect()
}

/// [`evaluation_stats`] of one evaluation's own methods.
async fn own_stats(state: &AppState, e: &EvaluationRecord) -> ApiResult<(Value, bool, Value)> {
    if let (Some(stats), Some(decision)) = (&e.stats, &e.decision_time) {
        return Ok((stats.clone(), false, decision.clone()));
    }
    let counts = state.store.outcome_counts(e.id).await?;
    let mut decision = Map::new();
    for c in &counts {
        decision.insert(c.method.as_str().to_string(), json!(c.totals.mean_decision_us()));
    }
    let mut methods = Map::new();
    for &m in &e.methods {
        let acc = counts.iter().find(|c| c.method == m).map_or_else(StatsAccumulator::default, |c| c.totals.clone());
        methods.insert(m.as_str().to_string(), serde_json::to_value(acc.stats()).expect("stats serialize"));
    }
    Ok((Value::Object(methods), true, Value::Object(decision)))
}

pub(super) async fn evaluation_json(state: &AppState, e: &EvaluationRecord) -> ApiResult<Value> {
    let (methods, partial, decision_time_us) = evaluation_stats(state, e).await?;
    Ok(json!({
        "id": e.id,
        "job_id": e.job_id,
        "status": e.status,
        "params": e.params,
        "weights_id": e.weights_id,
        "study": e.study_id.map(|study_id| json!({"study_id": study_id, "cell": e.cell})),
        "policy_id": e.policy_id,
        "paired": e.paired,
        "methods": methods,
        "target_dominated": e.target_dominated,
        "decision_time_us": decision_time_us,
        "partial": partial,
        "created_at": e.created_at,
    }))
}

pub async fn healthz(State(state): State<AppState>) -> ApiResult<Json<Value>> {
    state.store.ping().await.map_err(|e| ApiError::unavailable(format!("database: {e}")))?;
    Ok(Json(json!({ "status": "ok" })))
}

/// A per-worker series of /metrics: name, type, help, and its value for a worker.
type WorkerSeries = (&'static str, &'static str, &'static str, fn(&crate::store::WorkerRecord) -> u64);

pub async fn metrics(State(state): State<AppState>) -> ApiResult<Response> {
    let counts = state.store.job_counts().await?;
    let mut out = String::new();
    out.push_str("# HELP pegq_jobs Jobs in the store by status.\n# TYPE pegq_jobs gauge\n");
    for status in JobStatus::ALL {
        let n = counts.iter().find(|(s, _)| *s == status).map_or(0, |(_, n)| *n);
        let _ = writeln!(out, "pegq_jobs{{status=\"{}\"}} {n}", status.as_str());
    }
    out.push_str(
        "# HELP pegq_episodes_simulated_total Episodes simulated and stored by this process (one per method).\n",
    );
    out.push_str("# TYPE pegq_episodes_simulated_total counter\n");
    let episodes = state.runner.episodes_simulated();
    let _ = writeln!(out, "pegq_episodes_simulated_total {episodes}");
    out.push_str("# HELP pegq_http_requests_total HTTP requests served, by method and status.\n");
    out.push_str("# TYPE pegq_http_requests_total counter\n");
    for ((method, status), n) in &state.requests.snapshot() {
        let _ = writeln!(out, "pegq_http_requests_total{{method=\"{method}\",status=\"{status}\"}} {n}");
    }
    let workers = workers::live_workers(&state).await?;
    let series: [WorkerSeries; 5] = [
        ("pegq_worker_threads", "gauge", "Simulation threads of each live worker.", |w| w.threads),
        ("pegq_worker_jobs_held", "gauge", "Running jobs each live worker holds under a lease.", |w| w.jobs_held),
        ("pegq_worker_units_held", "gauge", "Units each live worker computes under a lease.", |w| w.units_held),
        ("pegq_worker_jobs_done_total", "counter", "Jobs each live worker finished.", |w| w.jobs_done),
        ("pegq_worker_episodes_stored_total", "counter", "Episodes each live worker stored.", |w| w.episodes_stored),
    ];
    for (name, kind, help, value) in series {
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} {kind}");
        for w in &workers {
            let label = w.name.replace('\\', "\\\\").replace('"', "\\\"");
            let _ = writeln!(out, "{name}{{worker=\"{label}\",id=\"{}\"}} {}", w.id, value(w));
        }
    }
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], out).into_response())
}
