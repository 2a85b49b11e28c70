//! `/v1/evaluations`: statistics, stored episodes and replayed trajectories.

use std::collections::HashMap;

use axum::extract::{Path, Query, State};
use axum::Json;
use serde_json::{json, Value};

use super::{cursor_id, evaluation_json, next_cursor, page_json, ApiResult, DEFAULT_PAGE, MAX_PAGE};
use crate::domain::{EvaluationId, WeightsId};
use crate::engine::dynamics::Outcome;
use crate::engine::evaluation::Evaluator;
use crate::engine::policy::Method;
use crate::server::error::ApiError;
use crate::server::query::{path_id, QueryParams};
use crate::server::AppState;
use crate::store::{EpisodeFilter, EvaluationFilter, EvaluationRecord};

/// Most positions (players x stages) one trajectory response may hold.
const MAX_TRAJECTORY_POINTS: usize = 5_000_000;

pub async fn list_evaluations(
    State(state): State<AppState>,
    Query(q): Query<HashMap<String, String>>,
) -> ApiResult<Json<Value>> {
    let mut q = QueryParams::new(q);
    let filter = EvaluationFilter {
        method: q.take::<Method>("method")?,
        pursuers: q.take::<u64>("pursuers")?,
        evader_speed: match q.take::<f64>("evader_speed")? {
            Some(v) if !v.is_finite() => return Err(ApiError::invalid("evader_speed", "must be a finite number")),
            v => v,
        },
        weights_id: q.take::<WeightsId>("weights_id")?,
    };
    let limit = q.limit(DEFAULT_PAGE, MAX_PAGE)?;
    let before = cursor_id::<EvaluationId>(&mut q)?;
    q.finish()?;
    let list = state.store.evaluations(&filter, limit, before).await?;
    let next = next_cursor(&list, limit, |e| e.id.to_string());
    let mut items = Vec::with_capacity(list.len());
    for e in &list {
        items.push(evaluation_json(&state, e).await?);
    }
    Ok(page_json("evaluations", items, next))
}

pub(super) async fn find_evaluation(state: &AppState, raw: &str) -> ApiResult<EvaluationRecord> {
    let id: EvaluationId = path_id(raw)?;
    state.store.evaluation(id).await?.ok_or_else(|| ApiError::not_found(format!("no evaluation with id {id}")))
}

pub async fn get_evaluation(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Json<Value>> {
    let e = find_evaluation(&state, &id).await?;
    Ok(Json(evaluation_json(&state, &e).await?))
}

fn evaluator_of(e: &EvaluationRecord) -> ApiResult<Evaluator> {
    Evaluator::new(&e.params.to_spec()).map_err(ApiError::internal)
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
    // A running or cancelled evaluation has not played every episode: replay only those it did.
    if !e.is_complete() && !state.store.has_episode(e.id, index, method).await? {
        return Err(ApiError::not_found(format!("evaluation {} has not played episode {index} of {method}", e.id)));
    }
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
