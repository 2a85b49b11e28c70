//! `/v1/studies`: a study's cells with their statistics and paired tests, as JSON and CSV.

use std::collections::BTreeMap;

use axum::extract::{Path, State};
use axum::response::Response;
use axum::Json;
use serde_json::{json, Value};

use super::{
    csv_attachment, cursor_id, evaluation_stats, next_cursor, page_json, picture_format, picture_response, ApiResult,
    DEFAULT_PAGE, MAX_PAGE,
};
use crate::charts::{study_rate_heatmap, study_rate_plot, value_text};
use crate::domain::study::{adjust_holm, cells_csv, paired_csv, CellResult, PairedTest, RunCost};
use crate::domain::StudyId;
use crate::engine::dynamics::Outcome;
use crate::engine::policy::Method;
use crate::engine::stats::MethodStats;
use crate::server::error::ApiError;
use crate::server::query::{path_id, QueryParams};
use crate::server::AppState;
use crate::store::StudyRecord;

fn study_summary(s: &StudyRecord) -> Value {
    json!({
        "id": s.id,
        "job_id": s.job_id,
        "name": s.name,
        "status": s.status,
        "cells": s.params.cells,
        "created_at": s.created_at,
    })
}

pub async fn list_studies(State(state): State<AppState>, mut q: QueryParams) -> ApiResult<Json<Value>> {
    let limit = q.limit(DEFAULT_PAGE, MAX_PAGE)?;
    let before = cursor_id::<StudyId>(&mut q)?;
    q.finish()?;
    let list = state.store.studies(limit, before).await?;
    let next = next_cursor(&list, limit, |s| s.id.to_string());
    Ok(page_json("studies", list.iter().map(study_summary).collect(), next))
}

pub(in crate::server) async fn find_study(state: &AppState, raw: &str) -> ApiResult<StudyRecord> {
    let id: StudyId = path_id(raw)?;
    state.store.study(id).await?.ok_or_else(|| ApiError::not_found(format!("no study with id {id}")))
}

/// Every cell of a study as far as it has run (partial statistics for the running cell).
pub(in crate::server) async fn cells(state: &AppState, study: &StudyRecord) -> ApiResult<Vec<CellResult>> {
    let mut by_cell: BTreeMap<usize, Vec<_>> = BTreeMap::new();
    for e in state.store.study_evaluations(study.id).await? {
        by_cell.entry(e.cell.unwrap_or_default()).or_default().push(e);
    }
    let finished: BTreeMap<usize, Value> =
        state.store.study_cells(study.id).await?.into_iter().map(|c| (c.cell, c.paired)).collect();
    let costs: BTreeMap<usize, RunCost> = state
        .store
        .weights_of_job(study.job_id)
        .await?
        .into_iter()
        .map(|w| (w.run as usize, RunCost { episodes: w.episodes, seconds: w.seconds, converged: w.converged }))
        .collect();
    let mut cells = Vec::with_capacity(study.params.cells);
    for index in 0..study.params.cells {
        let mut evaluations = Vec::new();
        let mut target_dominated = None;
        for e in by_cell.remove(&index).unwrap_or_default() {
            let (stats, _, _) = evaluation_stats(state, &e).await?;
            let stats: BTreeMap<Method, MethodStats> = serde_json::from_value(stats).map_err(ApiError::internal)?;
            target_dominated = target_dominated.or(e.target_dominated.clone());
            evaluations.push(study.params.cell_evaluation(e.m1_run, &e.params, e.weights_id, Some(e.id), stats));
        }
        let paired: Vec<PairedTest> = match finished.get(&index) {
            Some(p) => serde_json::from_value(p.clone()).map_err(ApiError::internal)?,
            None => Vec::new(),
        };
        let done = finished.contains_key(&index);
        let cell = CellResult::new(index, study.params.setting(index), done, evaluations, target_dominated, paired);
        cells.push(cell.with_training(|run| costs.get(&run).copied()));
    }
    adjust_holm(&mut cells);
    Ok(cells)
}

pub async fn get_study(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Json<Value>> {
    let study = find_study(&state, &id).await?;
    let cells = cells(&state, &study).await?;
    Ok(Json(json!({
        "id": study.id,
        "job_id": study.job_id,
        "name": study.name,
        "status": study.status,
        "spec": study.params,
        "created_at": study.created_at,
        "cells": cells,
    })))
}

pub async fn study_cells_csv(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Response> {
    let study = find_study(&state, &id).await?;
    let cells = cells(&state, &study).await?;
    Ok(csv_attachment(&format!("study-{}-cells.csv", study.id), cells_csv(&study.params.vary, &cells)))
}

/// Every paired test of a study as one CSV row, with its Holm-adjusted p-value.
pub async fn study_paired_csv(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Response> {
    let study = find_study(&state, &id).await?;
    let cells = cells(&state, &study).await?;
    Ok(csv_attachment(&format!("study-{}-paired.csv", study.id), paired_csv(&study.params.vary, &cells)))
}

/// The study's rates and paired tests as LaTeX tables (booktabs, longtable), for `\input`.
pub async fn study_table_tex(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Response> {
    let study = find_study(&state, &id).await?;
    let cells = cells(&state, &study).await?;
    let body = crate::domain::study::study_table_tex(&study.params, &cells);
    let headers = [
        (axum::http::header::CONTENT_TYPE, "text/x-tex; charset=utf-8".to_string()),
        (axum::http::header::CONTENT_DISPOSITION, format!("attachment; filename=\"study-{}.tex\"", study.id)),
    ];
    Ok(axum::response::IntoResponse::into_response((headers, body)))
}

/// A varied parameter named by query parameter `key`, or the `default`-th varied one.
fn varied_parameter(study: &StudyRecord, q: &mut QueryParams, key: &str, default: usize) -> ApiResult<String> {
    match q.take::<String>(key)? {
        Some(x) if study.params.vary.contains_key(&x) => Ok(x),
        Some(x) => Err(ApiError::invalid(key, format!("the study does not vary '{x}'"))),
        None => study.params.vary.keys().nth(default).cloned().ok_or_else(|| {
            ApiError::invalid(
                key,
                format!("the study varies {} parameters: none to plot here", study.params.vary.len()),
            )
        }),
    }
}

/// An outcome rate against one varied parameter, one line per method (and per value of the
/// other varied parameters), with interval bars.
pub async fn plot_svg(
    State(state): State<AppState>,
    Path(id): Path<String>,
    mut q: QueryParams,
) -> ApiResult<Response> {
    let study = find_study(&state, &id).await?;
    let x = varied_parameter(&study, &mut q, "x", 0)?;
    let outcome = q.take::<Outcome>("outcome")?.unwrap_or(Outcome::Captured);
    let format = picture_format(&mut q)?;
    q.finish()?;
    let cells = cells(&state, &study).await?;
    picture_response(plot_picture(&study, &cells, &x, outcome)?, format).await
}

/// The picture of [`plot_svg`] (`x` is a varied parameter).
pub(in crate::server) fn plot_picture(
    study: &StudyRecord,
    cells: &[CellResult],
    x: &str,
    outcome: Outcome,
) -> ApiResult<String> {
    let title = study.params.setting_title();
    study_rate_plot(&title, &study.params.vary, cells, x, outcome).map_err(ApiError::internal)
}

/// An outcome rate over two varied parameters, a panel per method; every other varied
/// parameter at the value its query parameter names (default its first).
pub async fn heatmap_svg(
    State(state): State<AppState>,
    Path(id): Path<String>,
    mut q: QueryParams,
) -> ApiResult<Response> {
    let study = find_study(&state, &id).await?;
    let x = varied_parameter(&study, &mut q, "x", 0)?;
    let y = varied_parameter(&study, &mut q, "y", 1)?;
    if x == y {
        return Err(ApiError::invalid("y", "must differ from x"));
    }
    let outcome = q.take::<Outcome>("outcome")?.unwrap_or(Outcome::Captured);
    let format = picture_format(&mut q)?;
    let at = heatmap_slice(&study, (&x, &y), &mut q)?;
    q.finish()?;
    let cells = cells(&state, &study).await?;
    picture_response(heatmap_picture(&study, &cells, (&x, &y), outcome, &at)?, format).await
}

/// The values of the varied parameters a heatmap over (x, y) does not show: each named by a
/// query parameter of its own name (its value as the study lists it), or its first value.
pub(in crate::server) fn heatmap_slice(
    study: &StudyRecord,
    (x, y): (&str, &str),
    q: &mut QueryParams,
) -> ApiResult<BTreeMap<String, Value>> {
    let mut at = BTreeMap::new();
    for (name, values) in study.params.vary.iter().filter(|(k, _)| *k != x && *k != y) {
        let value = match q.take::<String>(name)? {
            None => values.first().cloned().unwrap_or(Value::Null),
            Some(text) => values.iter().find(|v| value_text(v) == text).cloned().ok_or_else(|| {
                let listed: Vec<String> = values.iter().map(value_text).collect();
                ApiError::invalid(
                    name.clone(),
                    format!("the study varies {name} over {}, not '{text}'", listed.join(", ")),
                )
            })?,
        };
        at.insert(name.clone(), value);
    }
    Ok(at)
}

/// The picture of [`heatmap_svg`] (`x` and `y` are two different varied parameters, `at` the
/// values of the others).
pub(in crate::server) fn heatmap_picture(
    study: &StudyRecord,
    cells: &[CellResult],
    (x, y): (&str, &str),
    outcome: Outcome,
    at: &BTreeMap<String, Value>,
) -> ApiResult<String> {
    let title = study.params.setting_title();
    study_rate_heatmap(&title, &study.params.vary, cells, (x, y), outcome, at).map_err(ApiError::internal)
}

/// A study's training over seeds: per learner (and training setting), the mean return,
/// captured share and loss over its seeds within their least-to-greatest band.
pub async fn training_svg(
    State(state): State<AppState>,
    Path(id): Path<String>,
    mut q: QueryParams,
) -> ApiResult<Response> {
    let format = picture_format(&mut q)?;
    q.finish()?;
    let study = find_study(&state, &id).await?;
    match training_picture(&state, &study).await? {
        Some(svg) => picture_response(svg, format).await,
        None => Err(ApiError::not_found(format!("study {} trains no M-1 (its weights were stored)", study.id))),
    }
}

/// The picture of [`training_svg`], from the study's stored training logs (None when it
/// trains nothing).
pub(in crate::server) async fn training_picture(state: &AppState, study: &StudyRecord) -> ApiResult<Option<String>> {
    let groups = study.params.training_groups();
    if groups.is_empty() {
        return Ok(None);
    }
    let weights: BTreeMap<usize, _> =
        state.store.weights_of_job(study.job_id).await?.into_iter().map(|w| (w.run as usize, w)).collect();
    let palette = crate::charts::Palette::new(&study.params.named_labels());
    // The setting names a group only where the study trains under several.
    let several_settings = groups.iter().any(|g| g.1 != groups[0].1);
    let mut drawn = Vec::with_capacity(groups.len());
    for (k, (label, setting, runs)) in groups.into_iter().enumerate() {
        let mut logs = Vec::with_capacity(runs.len());
        for run in runs {
            // A run not trained yet has no weights and adds nothing.
            if let Some(w) = weights.get(&run) {
                logs.push(super::weights::drawn_log(state, w).await?.0);
            }
        }
        if logs.is_empty() {
            continue;
        }
        // One learner under several settings would be one colour several times: there the
        // groups take the colours of compared runs, and their labels say which is which.
        let (text, colour) = if several_settings {
            (format!("{label}\n{setting}"), crate::charts::RUN_COLOURS[k % crate::charts::RUN_COLOURS.len()])
        } else {
            (label.to_string(), crate::charts::rgb(palette.colour(&label)))
        };
        drawn.push(crate::charts::SeedGroup { label: text, colour, runs: logs });
    }
    let title = format!("{}: training over seeds", study.params.name);
    super::drawn_off_runtime(move || crate::charts::training_bands_svg(&title, &drawn)).await.map(Some)
}
