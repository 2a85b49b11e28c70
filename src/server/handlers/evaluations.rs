//! `/v1/evaluations`: statistics, stored episodes and replayed trajectories.

use axum::body::{Body, Bytes};
use axum::extract::{Path, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::{json, Value};

use super::{
    csv_download, cursor_id, evaluation_json, next_cursor, page_json, patiently, picture_format, picture_response,
    ApiResult, DEFAULT_PAGE, MAX_PAGE,
};
use crate::charts::{rates_svg as charts_rates_svg, trajectories_svg, TrajectoryPanel};
use crate::domain::csv::{EpisodeColumns, EpisodesTable};
use crate::domain::{EvaluationId, WeightsId};
use crate::engine::dynamics::Outcome;
use crate::engine::episode::{EpisodeResult, Trajectory};
use crate::engine::evaluation::EpisodeRecord;
use crate::engine::evaluation::Evaluator;
use crate::engine::policy::onnx::OnnxModel;
use crate::engine::policy::{Method, MethodLabel};
use crate::engine::stats::MethodStats;
use crate::server::error::ApiError;
use crate::server::query::{path_id, QueryParams};
use crate::server::AppState;
use crate::store::{EpisodeFilter, EvaluationFilter, EvaluationRecord};

/// Positions (players x recorded stages) a trajectory response holds unless `max_points` says
/// otherwise, and the most it may ask for.
const DEFAULT_TRAJECTORY_POINTS: usize = 100_000;
const MAX_TRAJECTORY_POINTS: usize = 1_000_000;
/// Most player-stages one replay may simulate (the bound of its work, known before it runs).
const MAX_REPLAY_POSITIONS: u64 = 200_000_000;

pub async fn list_evaluations(State(state): State<AppState>, mut q: QueryParams) -> ApiResult<Json<Value>> {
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

pub(in crate::server) async fn find_evaluation(state: &AppState, raw: &str) -> ApiResult<EvaluationRecord> {
    let id: EvaluationId = path_id(raw)?;
    state.store.evaluation(id).await?.ok_or_else(|| ApiError::not_found(format!("no evaluation with id {id}")))
}

pub async fn get_evaluation(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Json<Value>> {
    let e = find_evaluation(&state, &id).await?;
    Ok(Json(evaluation_json(&state, &e).await?))
}

/// What plays an evaluation's games: for a policy's evaluation, with its model read from the
/// store (off the runtime), so that its games replay as they were played.
pub(in crate::server) async fn evaluator_of(state: &AppState, e: &EvaluationRecord) -> ApiResult<Evaluator> {
    let Some(policy_id) = e.policy_id else {
        return e.params.evaluator().cloned().map_err(ApiError::internal);
    };
    let policy = state.store.policy(policy_id).await?.ok_or_else(|| ApiError::internal("its policy vanished"))?;
    let bytes = state.store.policy_model(policy_id).await?.ok_or_else(|| ApiError::internal("its model vanished"))?;
    let spec = e.params.spec().clone();
    tokio::task::spawn_blocking(move || {
        let model = OnnxModel::from_bytes(&bytes, policy.decode, Some(policy.pursuers)).map_err(ApiError::internal)?;
        Evaluator::with_external(&spec, Some(std::sync::Arc::new(model))).map_err(ApiError::internal)
    })
    .await
    .map_err(ApiError::internal)?
}

pub(in crate::server) fn parse_cursor(raw: &str) -> ApiResult<(u64, Method)> {
    let invalid = || ApiError::invalid("cursor", format!("'{raw}' is not a cursor returned by this endpoint"));
    let (idx, method) = raw.split_once(':').ok_or_else(invalid)?;
    // Indices are stored as signed 64-bit integers: a larger one is no index of ours.
    let idx = idx.parse::<u64>().ok().filter(|&i| i64::try_from(i).is_ok()).ok_or_else(invalid)?;
    Ok((idx, method.parse().map_err(|_| invalid())?))
}

pub async fn list_episodes(
    State(state): State<AppState>,
    Path(id): Path<String>,
    mut q: QueryParams,
) -> ApiResult<Json<Value>> {
    let e = find_evaluation(&state, &id).await?;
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
    let evaluator = evaluator_of(&state, &e).await?;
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

/// Games a chunk of `episodes.csv` reads from the store at a time.
pub(super) const CSV_CHUNK_GAMES: u64 = 4096;

/// Every game of an evaluation as one wide CSV row, streamed a chunk of games at a time: an
/// evaluation job's policies beside its methods, as `policy:NAME`.
pub async fn episodes_csv(
    State(state): State<AppState>,
    Path(id): Path<String>,
    mut q: QueryParams,
) -> ApiResult<Response> {
    let e = find_evaluation(&state, &id).await?;
    let (sources, every) = csv_columns(&state, &e).await?;
    let columns = match q.take::<String>("method")? {
        None => every,
        Some(list) => {
            let mut columns: Vec<EpisodeColumns> = Vec::new();
            for name in list.split(',') {
                let label = MethodLabel::parse(name)
                    .ok_or_else(|| {
                        ApiError::invalid("method", format!("'{name}' is neither a method nor policy:NAME"))
                    })?
                    .to_string();
                let column = every
                    .iter()
                    .find(|c| c.label == label)
                    .ok_or_else(|| ApiError::invalid("method", format!("evaluation {} did not run {label}", e.id)))?;
                // A column twice would be a CSV no reader can address by name.
                if columns.iter().any(|c| c.label == label) {
                    return Err(ApiError::invalid("method", format!("{label} is listed more than once")));
                }
                columns.push(column.clone());
            }
            columns
        }
    };
    let outcome = q.take::<Outcome>("outcome")?;
    q.finish()?;
    let evaluator = std::sync::Arc::new(evaluator_of(&state, &e).await?);
    let table = std::sync::Arc::new(EpisodesTable::with_columns(columns, evaluator.game().pursuers()));
    let (store, total) = (state.store.clone(), evaluator.episodes());
    let sources = std::sync::Arc::new(sources);
    let header = table.header();
    csv_download(&state, &format!("evaluation-{}-episodes.csv", e.id), header, 0u64, move |from| {
        let (store, evaluator, table, sources) = (store.clone(), evaluator.clone(), table.clone(), sources.clone());
        async move {
            if from >= total {
                return Ok(None);
            }
            let to = (from + CSV_CHUNK_GAMES).min(total);
            let episodes = patiently(|| store.cell_episodes_in_range(&sources, from, to)).await?;
            // Drawing each game's initial conditions is simulation work: off the runtime.
            let chunk = tokio::task::spawn_blocking(move || {
                let mut out = String::with_capacity(episodes.iter().map(Vec::len).sum::<usize>() * 48);
                let slices: Vec<&[EpisodeRecord]> = episodes.iter().map(Vec::as_slice).collect();
                table.write_sources(&mut out, &slices, outcome, |i| evaluator.initial_conditions(i));
                out
            })
            .await?;
            Ok(Some((chunk, to)))
        }
    })
}

/// The evaluations an evaluation's CSV reads (its own, then its policies') and every column
/// they give, in that order.
async fn csv_columns(state: &AppState, e: &EvaluationRecord) -> ApiResult<(Vec<EvaluationId>, Vec<EpisodeColumns>)> {
    let mut sources = vec![e.id];
    let mut columns: Vec<EpisodeColumns> =
        e.methods.iter().map(|&method| EpisodeColumns { label: method.to_string(), source: 0, method }).collect();
    if e.policy_id.is_none() && !e.params.policies.is_empty() {
        let of_policies = state.store.policy_evaluations_of_job(e.job_id).await?;
        for (of_policy, played) in of_policies.iter().zip(&e.params.policies) {
            columns.push(EpisodeColumns {
                label: MethodLabel::Policy(played.name.to_string()).to_string(),
                source: sources.len(),
                method: Method::Policy,
            });
            sources.push(of_policy.id);
        }
    }
    Ok((sources, columns))
}

/// Which replays a trajectory request asks for, and how finely to record them.
struct Replay {
    evaluation: EvaluationRecord,
    evaluator: Evaluator,
    index: u64,
    methods: Vec<Method>,
    stride: Option<u32>,
    max_points: usize,
}

/// Parse and check a trajectory request. `all_methods_by_default` lets the picture show every
/// method side by side when none is named.
async fn replay_request(
    state: &AppState,
    id: &str,
    index: &str,
    mut q: QueryParams,
    all_methods_by_default: bool,
) -> ApiResult<Replay> {
    let e = find_evaluation(state, id).await?;
    let methods = match q.take::<Method>("method")? {
        Some(m) if e.methods.contains(&m) => vec![m],
        Some(m) => return Err(ApiError::invalid("method", format!("evaluation {} did not run {m}", e.id))),
        None if e.methods.len() == 1 || all_methods_by_default => e.methods.clone(),
        None => return Err(ApiError::invalid("method", "required: this evaluation ran several methods")),
    };
    let stride = q.take::<u32>("stride")?;
    if stride == Some(0) {
        return Err(ApiError::invalid("stride", "must be at least 1"));
    }
    let max_points = q.take::<usize>("max_points")?.unwrap_or(DEFAULT_TRAJECTORY_POINTS);
    if max_points == 0 || max_points > MAX_TRAJECTORY_POINTS {
        return Err(ApiError::invalid("max_points", format!("must be between 1 and {MAX_TRAJECTORY_POINTS}")));
    }
    q.finish()?;
    let evaluator = evaluator_of(state, &e).await?;
    // Bound the work before doing any: a replay costs up to its stages times its players.
    let players = evaluator.game().pursuers() + 1;
    let work = u64::from(evaluator.game().max_stages()) * players as u64 * methods.len() as u64;
    if work > MAX_REPLAY_POSITIONS {
        return Err(ApiError::invalid(
            "index",
            format!(
                "replaying this episode may take {work} player-stages, above this server's limit of {MAX_REPLAY_POSITIONS}"
            ),
        ));
    }
    let index = index
        .parse::<u64>()
        .ok()
        .filter(|&i| i < evaluator.episodes())
        .ok_or_else(|| ApiError::not_found(format!("evaluation {} has no episode '{index}'", e.id)))?;
    // A running or cancelled evaluation has not played every episode: replay only those it did.
    for &method in &methods {
        if !e.is_complete() && !state.store.has_episode(e.id, index, method).await? {
            return Err(ApiError::not_found(format!("evaluation {} has not played episode {index} of {method}", e.id)));
        }
    }
    Ok(Replay { evaluation: e, evaluator, index, methods, stride, max_points })
}

/// Replay the requested episodes off the async runtime, each recorded at the stride that keeps
/// all of them within `max_points` positions (without a stride, a first unrecorded replay
/// learns the length).
async fn replayed(r: &Replay) -> ApiResult<Vec<(Method, EpisodeResult)>> {
    let (evaluator, methods, index, stride, max_points) =
        (r.evaluator.clone(), r.methods.clone(), r.index, r.stride, r.max_points);
    let players = evaluator.game().pursuers() + 1;
    let result = tokio::task::spawn_blocking(move || {
        let budget = (max_points / methods.len()).max(1);
        let mut out = Vec::with_capacity(methods.len());
        for method in methods {
            let stride = match stride {
                Some(s) => s,
                None => {
                    // Recorded frames are ceil(stages / stride) + 1 (the first and the last).
                    let stages = u64::from(evaluator.play(method, index, false).stages);
                    let frames = (budget / players).max(2) as u64;
                    stages.div_ceil(frames - 1).clamp(1, u64::from(u32::MAX)) as u32
                }
            };
            let episode = evaluator.play_recording_every(method, index, stride);
            let recorded = episode.trajectory.as_ref().map_or(0, |t| t.evader.len()) * players;
            if recorded > budget {
                return Err((episode.stages, recorded));
            }
            out.push((method, episode));
        }
        Ok(out)
    })
    .await
    .map_err(ApiError::internal)?;
    result.map_err(|(stages, recorded)| {
        ApiError::invalid(
            "stride",
            format!("episode {index} has {stages} stages: {recorded} positions at this stride exceed max_points ({max_points})"),
        )
    })
}

pub async fn trajectory(
    State(state): State<AppState>,
    Path((id, index)): Path<(String, String)>,
    q: QueryParams,
) -> ApiResult<Response> {
    let request = replay_request(&state, &id, &index, q, false).await?;
    let (method, episode) = replayed(&request).await?.remove(0);
    let head = json!({
        "evaluation_id": request.evaluation.id,
        "index": request.index,
        "method": method,
        "outcome": episode.outcome,
        "stages": episode.stages,
        "final_time": episode.final_time,
        "initial_conditions": request.evaluator.initial_conditions(request.index),
    });
    let trajectory = episode.trajectory.expect("recorded");
    let body = Body::from_stream(futures_util::stream::iter(
        trajectory_json_chunks(head, trajectory).map(Ok::<_, std::convert::Infallible>),
    ));
    Ok(([(header::CONTENT_TYPE, "application/json")], body).into_response())
}

/// The game as in the paper's figures; every method of the evaluation side by side unless
/// `method` names one.
pub async fn trajectory_svg(
    State(state): State<AppState>,
    Path((id, index)): Path<(String, String)>,
    mut q: QueryParams,
) -> ApiResult<Response> {
    let format = picture_format(&mut q)?;
    let (_, _, svg) = trajectory_picture(&state, &id, &index, q).await?;
    picture_response(svg, format).await
}

/// A replayed game of an evaluation (what the query asks for), its plays and their picture.
pub(in crate::server) async fn trajectory_picture(
    state: &AppState,
    id: &str,
    index: &str,
    q: QueryParams,
) -> ApiResult<(EvaluationRecord, Vec<(Method, EpisodeResult)>, String)> {
    let request = replay_request(state, id, index, q, true).await?;
    let played = replayed(&request).await?;
    let evaluator = request.evaluator.clone();
    let (played, svg) = tokio::task::spawn_blocking(move || {
        let panels: Vec<TrajectoryPanel<'_>> =
            played.iter().map(|(method, episode)| TrajectoryPanel::of_play(&evaluator, *method, episode)).collect();
        let svg = trajectories_svg(&panels);
        drop(panels);
        svg.map(|svg| (played, svg))
    })
    .await
    .map_err(ApiError::internal)?
    .map_err(ApiError::internal)?;
    Ok((request.evaluation, played, svg))
}

/// Each method's outcome rates as bars with their 95% intervals.
pub async fn rates_svg(
    State(state): State<AppState>,
    Path(id): Path<String>,
    mut q: QueryParams,
) -> ApiResult<Response> {
    let format = picture_format(&mut q)?;
    q.finish()?;
    let e = find_evaluation(&state, &id).await?;
    picture_response(rates_picture(&state, &e).await?, format).await
}

/// The picture of [`rates_svg`].
pub(in crate::server) async fn rates_picture(state: &AppState, e: &EvaluationRecord) -> ApiResult<String> {
    let (methods, partial, _) = super::evaluation_stats(state, e).await?;
    let stats = super::labelled_stats(methods)?;
    let bars: Vec<(String, MethodStats)> = stats.into_iter().map(|(m, s)| (m.display(), s)).collect();
    let title = format!("Evaluation {}: {} games{}", e.id, e.params.episodes, if partial { " (partial)" } else { "" });
    charts_rates_svg(&title, &bars).map_err(ApiError::internal)
}

/// The items of a JSON list without its brackets, led by a comma unless `first`.
fn list_items<T: serde::Serialize>(items: &[T], first: bool) -> Bytes {
    let text = serde_json::to_string(items).expect("positions serialize");
    let inner = &text[1..text.len() - 1];
    Bytes::from(if first || inner.is_empty() { inner.to_string() } else { format!(",{inner}") })
}

/// Positions serialized per chunk of a streamed trajectory.
const POINTS_PER_CHUNK: usize = 4096;

/// The trajectory response as JSON text in chunks, so a large one is never held whole.
fn trajectory_json_chunks(head: Value, t: Trajectory) -> impl Iterator<Item = Bytes> {
    let mut opening = head.to_string();
    opening.pop(); // the closing brace: the trajectory follows
    let opening = format!(
        "{opening},\"trajectory\":{{\"dt\":{},\"target\":{},\"stride\":{},\"evader\":[",
        json!(t.dt),
        json!(t.target),
        t.stride
    );
    let closing = format!("],\"actions\":{}}}}}", json!(t.actions));
    // Serialized lazily, a chunk at a time, as the body is sent.
    let Trajectory { evader, pursuers, .. } = t;
    let frames_per_chunk = (POINTS_PER_CHUNK / pursuers.first().map_or(1, Vec::len).max(1)).max(1);
    let evader_chunks = (0..evader.len().div_ceil(POINTS_PER_CHUNK)).map(move |i| {
        list_items(&evader[i * POINTS_PER_CHUNK..((i + 1) * POINTS_PER_CHUNK).min(evader.len())], i == 0)
    });
    let pursuer_chunks = (0..pursuers.len().div_ceil(frames_per_chunk)).map(move |i| {
        list_items(&pursuers[i * frames_per_chunk..((i + 1) * frames_per_chunk).min(pursuers.len())], i == 0)
    });
    std::iter::once(Bytes::from(opening))
        .chain(evader_chunks)
        .chain(std::iter::once(Bytes::from_static(b"],\"pursuers\":[")))
        .chain(pursuer_chunks)
        .chain(std::iter::once(Bytes::from(closing)))
}
