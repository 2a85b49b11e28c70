//! `/v1/studies`: a study's cells with their statistics and paired tests, as JSON and CSV.

use std::collections::{BTreeMap, HashMap};

use axum::extract::{Path, Query, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::{json, Value};

use super::{cursor_id, evaluation_stats, next_cursor, page_json, ApiResult, DEFAULT_PAGE, MAX_PAGE};
use crate::domain::study::{cell_methods, cells_csv, CellEvaluation, CellResult, PairedTest};
use crate::domain::StudyId;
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

pub async fn list_studies(
    State(state): State<AppState>,
    Query(q): Query<HashMap<String, String>>,
) -> ApiResult<Json<Value>> {
    let mut q = QueryParams::new(q);
    let limit = q.limit(DEFAULT_PAGE, MAX_PAGE)?;
    let before = cursor_id::<StudyId>(&mut q)?;
    q.finish()?;
    let list = state.store.studies(limit, before).await?;
    let next = next_cursor(&list, limit, |s| s.id.to_string());
    Ok(page_json("studies", list.iter().map(study_summary).collect(), next))
}

async fn find_study(state: &AppState, raw: &str) -> ApiResult<StudyRecord> {
    let id: StudyId = path_id(raw)?;
    state.store.study(id).await?.ok_or_else(|| ApiError::not_found(format!("no study with id {id}")))
}

/// Every cell of a study as far as it has run (partial statistics for the running cell).
async fn cells(state: &AppState, study: &StudyRecord) -> ApiResult<Vec<CellResult>> {
    let mut by_cell: BTreeMap<usize, Vec<_>> = BTreeMap::new();
    for e in state.store.study_evaluations(study.id).await? {
        by_cell.entry(e.cell.unwrap_or_default()).or_default().push(e);
    }
    let finished: BTreeMap<usize, Value> =
        state.store.study_cells(study.id).await?.into_iter().map(|c| (c.cell, c.paired)).collect();
    let mut cells = Vec::with_capacity(study.params.cells);
    for index in 0..study.params.cells {
        let mut evaluations = Vec::new();
        let mut target_dominated = None;
        for e in by_cell.remove(&index).unwrap_or_default() {
            let (stats, _, _) = evaluation_stats(state, &e).await?;
            let stats: BTreeMap<Method, MethodStats> = serde_json::from_value(stats).map_err(ApiError::internal)?;
            target_dominated = target_dominated.or(e.target_dominated.clone());
            evaluations.push(CellEvaluation {
                evaluation_id: Some(e.id),
                methods: e.methods.clone(),
                weights_id: e.weights_id,
                train_seed: e.m1_run.and_then(|r| study.params.m1_runs.get(r)).and_then(|r| r.train_seed()),
                m1_run: e.m1_run,
                stats,
            });
        }
        let paired: Vec<PairedTest> = match finished.get(&index) {
            Some(p) => serde_json::from_value(p.clone()).map_err(ApiError::internal)?,
            None => Vec::new(),
        };
        cells.push(CellResult {
            index,
            setting: study.params.setting(index),
            finished: finished.contains_key(&index),
            methods: cell_methods(&evaluations),
            evaluations,
            target_dominated,
            paired,
        });
    }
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
    let csv = cells_csv(&study.params.vary, &cells);
    Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], csv).into_response())
}

/// An outcome rate against one varied parameter, one line per method (and per value of the
/// other varied parameters), with interval bars.
pub async fn plot_svg(
    State(state): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<HashMap<String, String>>,
) -> ApiResult<Response> {
    let study = find_study(&state, &id).await?;
    let mut q = QueryParams::new(q);
    let x = match q.take::<String>("x")? {
        Some(x) if study.params.vary.contains_key(&x) => x,
        Some(x) => return Err(ApiError::invalid("x", format!("the study does not vary '{x}'"))),
        None => match study.params.vary.keys().next() {
            Some(first) => first.clone(),
            None => return Err(ApiError::invalid("x", "the study varies nothing to plot against")),
        },
    };
    let outcome =
        q.take::<crate::engine::dynamics::Outcome>("outcome")?.unwrap_or(crate::engine::dynamics::Outcome::Captured);
    q.finish()?;
    let values = &study.params.vary[&x];
    // Numbers are plotted at their value, anything else at its place in the list.
    let position = |v: &Value| v.as_f64().unwrap_or_else(|| values.iter().position(|w| w == v).unwrap_or(0) as f64);
    let mut lines: BTreeMap<String, crate::charts::StudyLine> = BTreeMap::new();
    for cell in cells(&state, &study).await? {
        let rest: Vec<String> =
            cell.setting.iter().filter(|(k, _)| **k != x).map(|(k, v)| format!("{k} = {v}")).collect();
        let at = position(&cell.setting[&x]);
        for (method, stats) in &cell.methods {
            let rate = &stats[outcome.as_str()];
            let (Some(r), Some(lo), Some(hi)) =
                (rate["rate"].as_f64(), rate["ci95"][0].as_f64(), rate["ci95"][1].as_f64())
            else {
                continue;
            };
            let label = if rest.is_empty() { method.clone() } else { format!("{method} ({})", rest.join(", ")) };
            lines
                .entry(label.clone())
                .or_insert_with(|| crate::charts::StudyLine { label, points: Vec::new() })
                .points
                .push((at, r, [lo, hi]));
        }
    }
    let mut lines: Vec<_> = lines.into_values().collect();
    for line in &mut lines {
        line.points.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    let title = format!("Study {} ({})", study.id, study.name);
    let svg = crate::charts::study_plot_svg(&title, &x, outcome.as_str(), &lines).map_err(ApiError::internal)?;
    Ok(([(header::CONTENT_TYPE, "image/svg+xml")], svg).into_response())
}
