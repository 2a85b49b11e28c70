//! Route handlers.

use std::collections::HashMap;
use std::fmt::Write;

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, Query, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::de::DeserializeOwned;
use serde_json::{json, Map, Value};

use super::error::ApiError;
use super::query::{path_id, QueryParams};
use super::AppState;
use crate::engine::dynamics::Outcome;
use crate::engine::evaluation::Evaluator;
use crate::engine::policy::{Method, QWeights};
use crate::engine::solver::{solve, PayoffMatrix};
use crate::engine::stats::StatsAccumulator;
use crate::jobs::params::{
    split_game_fields, EvaluateInput, EvaluateParams, TrainInput, EVALUATE_FIELDS, GAME_FIELDS, TRAIN_FIELDS,
};
use crate::store::{
    CancelOutcome, EpisodeFilter, EvaluationFilter, EvaluationRecord, Id, Job, JobFilter, JobKind, JobStatus,
    WeightsRecord,
};

const DEFAULT_PAGE: u32 = 50;
/// Most positions (players x stages) one trajectory response may hold.
const MAX_TRAJECTORY_POINTS: usize = 5_000_000;
const MAX_PAGE: u32 = 1000;

type ApiResult<T> = Result<T, ApiError>;

/// Parse a JSON body, mapping size and syntax problems to 413 and 400.
fn json_body(body: Result<Bytes, BytesRejection>) -> ApiResult<Value> {
    let bytes = body.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::too_large(format!("request bodies are limited to {} bytes", super::MAX_BODY_BYTES))
        } else {
            ApiError::malformed(e.body_text())
        }
    })?;
    serde_json::from_slice(&bytes).map_err(|e| ApiError::malformed(format!("the body is not valid JSON: {e}")))
}

/// Deserialize an object whose keys were already checked, naming the field of a type error.
fn typed<T: DeserializeOwned>(value: Value) -> ApiResult<T> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let field = path.split(['.', '[']).next().unwrap_or("").to_string();
        ApiError::invalid(
            if field.is_empty() || field == "?" { "params".to_string() } else { field },
            e.inner().to_string(),
        )
    })
}

fn reject_unknown_keys(object: &Map<String, Value>, allowed: &[&[&str]]) -> ApiResult<()> {
    for key in object.keys() {
        if !allowed.iter().any(|list| list.contains(&key.as_str())) {
            return Err(ApiError::invalid(key.clone(), format!("unknown field '{key}'")));
        }
    }
    Ok(())
}

fn job_json(job: &Job, live_progress: Option<u64>) -> Value {
    let result = match job.kind {
        JobKind::Train => job.weights_id.map(|id| json!({ "weights_id": id })),
        JobKind::Evaluate => job.evaluation_id.map(|id| json!({ "evaluation_id": id })),
    };
    let done = match (job.status, live_progress) {
        (JobStatus::Running, Some(live)) => live.max(job.progress_done),
        _ => job.progress_done,
    };
    json!({
        "id": job.id,
        "kind": job.kind,
        "status": job.status,
        "progress": { "done": done, "total": job.progress_total },
        "params": job.params,
        "error": job.error,
        "created_at": job.created_at,
        "started_at": job.started_at,
        "finished_at": job.finished_at,
        "result": result,
    })
}

fn page_json(key: &str, items: Vec<Value>, next_cursor: Option<String>) -> Json<Value> {
    Json(json!({ key: items, "next_cursor": next_cursor }))
}

/// The cursor of the page after `items`: a full page may have a successor, a short one has not.
fn next_cursor<T>(items: &[T], limit: u32, cursor: impl Fn(&T) -> String) -> Option<String> {
    if items.len() == limit as usize {
        items.last().map(cursor)
    } else {
        None
    }
}

fn cursor_id(params: &mut QueryParams) -> ApiResult<Option<Id>> {
    params.take::<Id>("cursor")
}

pub async fn create_job(State(state): State<AppState>, body: Result<Bytes, BytesRejection>) -> ApiResult<Response> {
    let Value::Object(mut request) = json_body(body)? else {
        return Err(ApiError::invalid("kind", "the body must be an object {\"kind\": ..., \"params\": {...}}"));
    };
    reject_unknown_keys(&request, &[&["kind", "params"]])?;
    let kind: JobKind = match request.remove("kind") {
        Some(Value::String(s)) => s.parse().map_err(|e: String| ApiError::invalid("kind", e))?,
        Some(_) => return Err(ApiError::invalid("kind", "must be \"train\" or \"evaluate\"")),
        None => return Err(ApiError::invalid("kind", "required: \"train\" or \"evaluate\"")),
    };
    let params = match request.remove("params") {
        None | Some(Value::Null) => Map::new(),
        Some(Value::Object(m)) => m,
        Some(_) => return Err(ApiError::invalid("params", "must be an object")),
    };
    let job = match kind {
        JobKind::Train => {
            reject_unknown_keys(&params, &[&GAME_FIELDS, &TRAIN_FIELDS])?;
            let (game, rest) = split_game_fields(params);
            let input = TrainInput { game: typed(Value::Object(game))?, ..typed(Value::Object(rest))? };
            let resolved = input.resolve(state.max_episodes)?;
            let json = serde_json::to_value(&resolved).map_err(ApiError::internal)?;
            state.store.insert_training_job(&json, resolved.episodes).await?
        }
        JobKind::Evaluate => {
            reject_unknown_keys(&params, &[&GAME_FIELDS, &EVALUATE_FIELDS])?;
            let (game, rest) = split_game_fields(params);
            let input = EvaluateInput { game: typed(Value::Object(game))?, ..typed(Value::Object(rest))? };
            let weights = match input.weights_id {
                Some(id) if input.methods.as_ref().is_some_and(|m| m.iter().any(|m| m.needs_weights())) => {
                    let record = state
                        .store
                        .weights(id)
                        .await?
                        .ok_or_else(|| ApiError::invalid("weights_id", format!("no weights with id {id}")))?;
                    Some(QWeights(record.w))
                }
                _ => None,
            };
            let resolved: EvaluateParams = input.resolve(weights, state.max_episodes)?;
            let json = serde_json::to_value(&resolved).map_err(ApiError::internal)?;
            state
                .store
                .insert_evaluation_job(
                    &json,
                    resolved.episodes,
                    &resolved.methods,
                    resolved.game.pursuers as u64,
                    resolved.game.evader_speed,
                    resolved.weights_id,
                )
                .await?
        }
    };
    state.runner.notify();
    tracing::info!(job = job.id, kind = job.kind.as_str(), "job queued");
    Ok((StatusCode::ACCEPTED, Json(job_json(&job, None))).into_response())
}

pub async fn list_jobs(
    State(state): State<AppState>,
    Query(q): Query<HashMap<String, String>>,
) -> ApiResult<Json<Value>> {
    let mut q = QueryParams::new(q);
    let filter = JobFilter { status: q.take::<JobStatus>("status")?, kind: q.take::<JobKind>("kind")? };
    let limit = q.limit(DEFAULT_PAGE, MAX_PAGE)?;
    let before = cursor_id(&mut q)?;
    q.finish()?;
    let jobs = state.store.jobs(&filter, limit, before).await?;
    let next = next_cursor(&jobs, limit, |j| j.id.to_string());
    let items = jobs.iter().map(|j| job_json(j, state.runner.live_progress(j.id))).collect();
    Ok(page_json("jobs", items, next))
}

async fn find_job(state: &AppState, raw: &str) -> ApiResult<Job> {
    let id = path_id(raw, "job")?;
    state.store.job(id).await?.ok_or_else(|| ApiError::not_found(format!("no job with id {id}")))
}

pub async fn get_job(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Json<Value>> {
    let job = find_job(&state, &id).await?;
    Ok(Json(job_json(&job, state.runner.live_progress(job.id))))
}

pub async fn cancel_job(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Response> {
    let id = path_id(&id, "job")?;
    match state.store.request_cancel(id).await? {
        CancelOutcome::NotFound => Err(ApiError::not_found(format!("no job with id {id}"))),
        CancelOutcome::AlreadyFinished(status) => {
            Err(ApiError::conflict(format!("job {id} has already finished ({})", status.as_str())))
        }
        outcome => {
            if outcome == CancelOutcome::Requested {
                state.runner.cancel(id);
            }
            let job = state.store.job(id).await?.ok_or_else(|| ApiError::not_found(format!("no job with id {id}")))?;
            Ok((StatusCode::ACCEPTED, Json(job_json(&job, state.runner.live_progress(id)))).into_response())
        }
    }
}

fn weights_json(w: &WeightsRecord) -> Value {
    json!({
        "id": w.id,
        "job_id": w.job_id,
        "w": w.w,
        "params": w.params,
        "converged": w.converged,
        "episodes": w.episodes,
        "last_delta_w": w.last_delta_w,
        "summary": w.summary,
        "created_at": w.created_at,
    })
}

pub async fn list_weights(
    State(state): State<AppState>,
    Query(q): Query<HashMap<String, String>>,
) -> ApiResult<Json<Value>> {
    let mut q = QueryParams::new(q);
    let limit = q.limit(DEFAULT_PAGE, MAX_PAGE)?;
    let before = cursor_id(&mut q)?;
    q.finish()?;
    let list = state.store.weights_list(limit, before).await?;
    let next = next_cursor(&list, limit, |w| w.id.to_string());
    Ok(page_json("weights", list.iter().map(weights_json).collect(), next))
}

async fn find_weights(state: &AppState, raw: &str) -> ApiResult<WeightsRecord> {
    let id = path_id(raw, "weights")?;
    state.store.weights(id).await?.ok_or_else(|| ApiError::not_found(format!("no weights with id {id}")))
}

pub async fn get_weights(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Json<Value>> {
    Ok(Json(weights_json(&find_weights(&state, &id).await?)))
}

pub async fn weights_log(
    State(state): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<HashMap<String, String>>,
) -> ApiResult<Json<Value>> {
    let weights = find_weights(&state, &id).await?;
    let mut q = QueryParams::new(q);
    let limit = q.limit(500, 10_000)?;
    let from = q.take::<u64>("cursor")?.unwrap_or(0);
    q.finish()?;
    let log = state.store.training_log(weights.job_id, from, limit).await?;
    let next = next_cursor(&log, limit, |e| (e.episode + 1).to_string());
    let items = log.iter().map(|e| serde_json::to_value(e).expect("log entries serialize")).collect();
    Ok(page_json("log", items, next))
}

/// Statistics of an evaluation (final ones when it finished, otherwise aggregated from the
/// episodes stored so far), whether they are partial, and the mean decision time per method.
async fn evaluation_stats(state: &AppState, e: &EvaluationRecord) -> ApiResult<(Value, bool, Value)> {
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

async fn evaluation_json(state: &AppState, e: &EvaluationRecord) -> ApiResult<Value> {
    let (methods, partial, decision_time_us) = evaluation_stats(state, e).await?;
    Ok(json!({
        "id": e.id,
        "job_id": e.job_id,
        "status": e.status,
        "params": e.params,
        "weights_id": e.weights_id,
        "methods": methods,
        "decision_time_us": decision_time_us,
        "partial": partial,
        "created_at": e.created_at,
    }))
}

pub async fn list_evaluations(
    State(state): State<AppState>,
    Query(q): Query<HashMap<String, String>>,
) -> ApiResult<Json<Value>> {
    let mut q = QueryParams::new(q);
    let filter = EvaluationFilter {
        method: q.take::<Method>("method")?,
        pursuers: q.take::<u64>("pursuers")?,
        evader_speed: q.take::<f64>("evader_speed")?,
        weights_id: q.take::<Id>("weights_id")?,
    };
    let limit = q.limit(DEFAULT_PAGE, MAX_PAGE)?;
    let before = cursor_id(&mut q)?;
    q.finish()?;
    let list = state.store.evaluations(&filter, limit, before).await?;
    let next = next_cursor(&list, limit, |e| e.id.to_string());
    let mut items = Vec::with_capacity(list.len());
    for e in &list {
        items.push(evaluation_json(&state, e).await?);
    }
    Ok(page_json("evaluations", items, next))
}

async fn find_evaluation(state: &AppState, raw: &str) -> ApiResult<EvaluationRecord> {
    let id = path_id(raw, "evaluation")?;
    state.store.evaluation(id).await?.ok_or_else(|| ApiError::not_found(format!("no evaluation with id {id}")))
}

pub async fn get_evaluation(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Json<Value>> {
    let e = find_evaluation(&state, &id).await?;
    Ok(Json(evaluation_json(&state, &e).await?))
}

fn evaluator_of(e: &EvaluationRecord) -> ApiResult<Evaluator> {
    let params: EvaluateParams = serde_json::from_value(e.params.clone()).map_err(ApiError::internal)?;
    Evaluator::new(&params.to_spec()).map_err(ApiError::internal)
}

fn parse_cursor(raw: &str) -> ApiResult<(u64, Method)> {
    let invalid = || ApiError::invalid("cursor", format!("'{raw}' is not a cursor returned by this endpoint"));
    let (idx, method) = raw.split_once(':').ok_or_else(invalid)?;
    Ok((idx.parse().map_err(|_| invalid())?, method.parse().map_err(|_| invalid())?))
}

pub async fn list_episodes(
    State(state): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<HashMap<String, String>>,
) -> ApiResult<Json<Value>> {
    let e = find_evaluation(&state, &id).await?;
    let mut q = QueryParams::new(q);
    let method = q.take::<Method>("method")?;
    if let Some(m) = method {
        if !e.methods.contains(&m) {
            return Err(ApiError::invalid("method", format!("evaluation {} did not run {m}", e.id)));
        }
    }
    let outcome = q.take::<Outcome>("outcome")?;
    let limit = q.limit(DEFAULT_PAGE, MAX_PAGE)?;
    let after = q.take::<String>("cursor")?.map(|c| parse_cursor(&c)).transpose()?;
    q.finish()?;
    let evaluator = evaluator_of(&e)?;
    let episodes = state.store.episodes(e.id, &EpisodeFilter { method, outcome, after }, limit).await?;
    let next = next_cursor(&episodes, limit, |r| format!("{}:{}", r.index, r.method));
    let items = episodes
        .iter()
        .map(|r| {
            json!({
                "index": r.index,
                "method": r.method,
                "outcome": r.outcome,
                "stages": r.stages,
                "final_time": r.final_time,
                "decision_us_per_stage": if r.stages == 0 { 0.0 } else { r.decision_ns as f64 / f64::from(r.stages) / 1e3 },
                "initial_conditions": evaluator.initial_conditions(r.index),
            })
        })
        .collect();
    Ok(page_json("episodes", items, next))
}

pub async fn trajectory(
    State(state): State<AppState>,
    Path((id, index)): Path<(String, String)>,
    Query(q): Query<HashMap<String, String>>,
) -> ApiResult<Json<Value>> {
    let e = find_evaluation(&state, &id).await?;
    let mut q = QueryParams::new(q);
    let method = match q.take::<Method>("method")? {
        Some(m) if e.methods.contains(&m) => m,
        Some(m) => return Err(ApiError::invalid("method", format!("evaluation {} did not run {m}", e.id))),
        None if e.methods.len() == 1 => e.methods[0],
        None => return Err(ApiError::invalid("method", "required: this evaluation ran several methods")),
    };
    q.finish()?;
    let evaluator = evaluator_of(&e)?;
    let index = index
        .parse::<u64>()
        .ok()
        .filter(|&i| i < evaluator.episodes())
        .ok_or_else(|| ApiError::not_found(format!("evaluation {} has no episode '{index}'", e.id)))?;
    // One episode is milliseconds to seconds of simulation: keep it off the async runtime.
    // Replay once without recording to learn its length, so that a pathological setting
    // (a tiny dt with a huge time bound) cannot make the server build gigabytes of JSON.
    let result = tokio::task::spawn_blocking(move || {
        let stages = evaluator.play(method, index, false).stages as usize;
        let points = (stages + 1) * (evaluator.game().pursuers() + 1);
        if points > MAX_TRAJECTORY_POINTS {
            return Err(stages);
        }
        Ok((evaluator.initial_conditions(index), evaluator.play(method, index, true)))
    })
    .await
    .map_err(ApiError::internal)?;
    let (initial, episode) = result.map_err(|stages| {
        ApiError::invalid(
            "index",
            format!("episode {index} has {stages} stages: its trajectory exceeds {MAX_TRAJECTORY_POINTS} positions"),
        )
    })?;
    Ok(Json(json!({
        "evaluation_id": e.id,
        "index": index,
        "method": method,
        "outcome": episode.outcome,
        "stages": episode.stages,
        "final_time": episode.final_time,
        "initial_conditions": initial,
        "trajectory": episode.trajectory,
    })))
}

pub async fn solve_game(body: Result<Bytes, BytesRejection>) -> ApiResult<Json<Value>> {
    let Value::Object(mut request) = json_body(body)? else {
        return Err(ApiError::invalid("matrix", "the body must be an object {\"matrix\": [[...], ...]}"));
    };
    reject_unknown_keys(&request, &[&["matrix"]])?;
    let rows: Vec<Vec<f64>> = match request.remove("matrix") {
        Some(m) => serde_json::from_value(m)
            .map_err(|e| ApiError::invalid("matrix", format!("must be an array of rows of numbers: {e}")))?,
        None => return Err(ApiError::invalid("matrix", "required")),
    };
    let matrix = PayoffMatrix::from_rows(&rows).map_err(|e| ApiError::invalid("matrix", e.to_string()))?;
    let solution = tokio::task::spawn_blocking(move || solve(&matrix))
        .await
        .map_err(ApiError::internal)?
        .map_err(|e| ApiError::invalid("matrix", e.to_string()))?;
    Ok(Json(serde_json::to_value(solution).expect("solutions serialize")))
}

pub async fn healthz(State(state): State<AppState>) -> ApiResult<Json<Value>> {
    state.store.ping().await.map_err(|e| ApiError::unavailable(format!("database: {e}")))?;
    Ok(Json(json!({ "status": "ok" })))
}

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
    let episodes = state.metrics.episodes_simulated.load(std::sync::atomic::Ordering::Relaxed);
    let _ = writeln!(out, "pegq_episodes_simulated_total {episodes}");
    out.push_str("# HELP pegq_http_requests_total HTTP requests served, by method and status.\n");
    out.push_str("# TYPE pegq_http_requests_total counter\n");
    for ((method, status), n) in state.metrics.http_requests.lock().expect("metrics lock").iter() {
        let _ = writeln!(out, "pegq_http_requests_total{{method=\"{method}\",status=\"{status}\"}} {n}");
    }
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], out).into_response())
}
