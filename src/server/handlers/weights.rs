//! `/v1/weights`: learned weight vectors and their training logs.

use axum::extract::{Path, State};
use axum::Json;
use serde_json::{json, Value};

use super::{csv_download, cursor_id, next_cursor, page_json, patiently, ApiResult, DEFAULT_PAGE, MAX_PAGE};
use crate::domain::csv::{write_training_log_row, TRAINING_LOG_HEADER};
use crate::domain::WeightsId;
use crate::engine::q::QKind;
use crate::engine::training::{EpisodeLog, Schedule, STEP_SIZE_FLOOR};
use crate::server::error::ApiError;
use crate::server::query::{path_id, QueryParams};
use crate::server::AppState;
use crate::store::{WeightsHead, WeightsRecord};

/// A weights record as the API serves it: its head, and `q` for every learner but the
/// paper's.
pub(in crate::server) fn weights_json(w: &WeightsRecord) -> Value {
    let mut object = head_json(w);
    if let Some(q) = &w.q {
        object["q"] = serde_json::to_value(q).expect("models serialize");
    }
    object
}

/// What a listing shows of a weight vector: `w` for a linear Q-function, the model's summary
/// (a network's shape and size, not its parameters), and the episode at which the step size
/// vanished.
fn head_json(w: &WeightsHead) -> Value {
    let mut object = json!({
        "id": w.id,
        "job_id": w.job_id,
        "params": w.params,
        "converged": w.converged,
        "step_size_vanished_at": step_size_vanished_at(w),
        "step_size_floor": STEP_SIZE_FLOOR,
        "partial": w.partial,
        "episodes": w.episodes,
        "last_delta_w": w.last_delta_w,
        "seconds": w.seconds,
        "summary": w.summary,
        "created_at": w.created_at,
        "model": w.model,
    });
    if w.model.kind == QKind::Linear {
        object["w"] = json!(w.w);
    }
    object
}

/// The first episode of a stored run whose learning rate was below [`STEP_SIZE_FLOOR`], from
/// its parameters (so rows stored before it was recorded have it too).
pub(in crate::server) fn step_size_vanished_at(w: &WeightsHead) -> Option<u64> {
    schedule_of(w)?.first_below(STEP_SIZE_FLOOR, w.episodes)
}

pub async fn list_weights(State(state): State<AppState>, mut q: QueryParams) -> ApiResult<Json<Value>> {
    let limit = q.limit(DEFAULT_PAGE, MAX_PAGE)?;
    let before = cursor_id::<WeightsId>(&mut q)?;
    q.finish()?;
    let list = state.store.weights_list(limit, before).await?;
    let next = next_cursor(&list, limit, |w| w.as_ref().map_or_else(|(id, _)| *id, |w| w.id).to_string());
    let readable = list
        .iter()
        .filter_map(|w| {
            w.as_ref()
                .inspect_err(|(id, e)| tracing::warn!("weights {id} left out of the listing: {e}"))
                .ok()
                .map(head_json)
        })
        .collect();
    Ok(page_json("weights", readable, next))
}

pub(in crate::server) async fn find_weights(state: &AppState, raw: &str) -> ApiResult<WeightsRecord> {
    let id: WeightsId = path_id(raw)?;
    state.store.weights(id).await?.ok_or_else(|| ApiError::not_found(format!("no weights with id {id}")))
}

pub async fn get_weights(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Json<Value>> {
    Ok(Json(weights_json(&find_weights(&state, &id).await?)))
}

pub async fn weights_log(
    State(state): State<AppState>,
    Path(id): Path<String>,
    mut q: QueryParams,
) -> ApiResult<Json<Value>> {
    let weights = find_weights(&state, &id).await?;
    let limit = q.limit(500, 10_000)?;
    let from = q.take::<u64>("cursor")?.unwrap_or(0);
    q.finish()?;
    let log = state.store.training_log(weights.job_id, weights.run, from, limit).await?;
    let next = next_cursor(&log, limit, |e| (e.episode + 1).to_string());
    let items = log.iter().map(|e| serde_json::to_value(e).expect("log entries serialize")).collect();
    Ok(page_json("log", items, next))
}

/// Log entries a chunk of `log.csv` reads at a time.
const CSV_CHUNK_EPISODES: u32 = 10_000;

/// A run's whole training log as CSV, streamed a chunk at a time.
pub async fn weights_log_csv(
    State(state): State<AppState>,
    Path(id): Path<String>,
    q: QueryParams,
) -> ApiResult<axum::response::Response> {
    q.finish()?;
    let weights = find_weights(&state, &id).await?;
    let (store, job_id, run) = (state.store.clone(), weights.job_id, weights.run);
    let filename = format!("weights-{}-log.csv", weights.id);
    csv_download(&state, &filename, TRAINING_LOG_HEADER.to_string(), Some(0u64), move |from| {
        let store = store.clone();
        async move {
            let Some(from) = from else { return Ok(None) };
            let log = patiently(|| store.training_log(job_id, run, from, CSV_CHUNK_EPISODES)).await?;
            let mut out = String::with_capacity(log.len() * 64);
            log.iter().for_each(|e| write_training_log_row(&mut out, e));
            let next = (log.len() == CSV_CHUNK_EPISODES as usize).then(|| log.last().map(|e| e.episode + 1)).flatten();
            Ok(Some((out, next)))
        }
    })
}

/// The alpha and beta schedule of a run, from its stored training parameters.
pub(crate) fn schedule_of(weights: &WeightsHead) -> Option<Schedule> {
    weights.training().ok().map(|t| t.schedule())
}

/// Episodes a training curve may draw: longer logs are sampled evenly.
const CURVE_EPISODES: u64 = 100_000;

/// The training curve of a weight vector, from its stored log.
pub async fn curve_svg(
    State(state): State<AppState>,
    Path(id): Path<String>,
    mut q: QueryParams,
) -> ApiResult<axum::response::Response> {
    let format = super::picture_format(&mut q)?;
    q.finish()?;
    let weights = find_weights(&state, &id).await?;
    super::picture_response(curve_picture(&state, &weights).await?, format).await
}

/// A run's training log as a curve draws it: every `every`-th episode, so that at most
/// [`CURVE_EPISODES`] are drawn (and held in memory).
pub(in crate::server) async fn drawn_log(
    state: &AppState,
    weights: &WeightsRecord,
) -> ApiResult<(Vec<EpisodeLog>, u64)> {
    let every = weights.episodes.div_ceil(CURVE_EPISODES).max(1);
    let mut log = Vec::new();
    let mut from = 0;
    loop {
        let page = state.store.training_log_every(weights.job_id, weights.run, every, from, 10_000).await?;
        let Some(last) = page.last() else { break };
        from = last.episode + 1;
        log.extend(page);
    }
    Ok((log, every))
}

/// The picture of [`curve_svg`].
pub(in crate::server) async fn curve_picture(state: &AppState, weights: &WeightsRecord) -> ApiResult<String> {
    let (log, every) = drawn_log(state, weights).await?;
    let title = format!(
        "Weights {} ({} episodes{}{})",
        weights.id,
        weights.episodes,
        if every > 1 { format!(", one in {every} drawn") } else { String::new() },
        if weights.partial { ", cancelled" } else { "" }
    );
    let schedule = schedule_of(weights);
    super::drawn_off_runtime(move || crate::charts::training_curve_svg(&title, &log, schedule.as_ref())).await
}
