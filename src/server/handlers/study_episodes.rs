//! A whole study's games as one CSV: a row per (cell, game), the cell's varied values as
//! columns, then every method, learner seed and policy side by side, as an evaluation's
//! `episodes.csv` writes them; streamed a chunk of games at a time.

use std::collections::BTreeMap;
use std::sync::Arc;

use axum::extract::{Path, State};
use axum::response::Response;

use super::evaluations::{evaluator_of, CSV_CHUNK_GAMES};
use super::studies::find_study;
use super::{csv_download, patiently, ApiResult};
use crate::domain::csv::{EpisodeColumns, EpisodesTable};
use crate::domain::study::csv_value;
use crate::domain::EvaluationId;
use crate::engine::evaluation::{EpisodeRecord, Evaluator};
use crate::engine::policy::Method;
use crate::server::error::ApiError;
use crate::server::query::QueryParams;
use crate::server::AppState;
use crate::store::EvaluationRecord;

/// One cell's part of the file: its evaluations, the table that reads them into the study's
/// columns, the values that open its rows, and its games.
struct CellPart {
    sources: Vec<EvaluationId>,
    table: EpisodesTable,
    lead: String,
    evaluator: Evaluator,
}

pub async fn study_episodes_csv(
    State(state): State<AppState>,
    Path(id): Path<String>,
    q: QueryParams,
) -> ApiResult<Response> {
    q.finish()?;
    let study = find_study(&state, &id).await?;
    let (labels, pursuers) = study.params.episode_columns().map_err(ApiError::internal)?;
    let mut by_cell: BTreeMap<usize, Vec<EvaluationRecord>> = BTreeMap::new();
    for e in state.store.study_evaluations(study.id).await? {
        by_cell.entry(e.cell.unwrap_or_default()).or_default().push(e);
    }
    let mut lead_names = vec!["cell".to_string()];
    lead_names.extend(study.params.vary.keys().cloned());
    let mut parts = Vec::with_capacity(by_cell.len());
    for (cell, evaluations) in by_cell {
        // Every column reads from none of the cell's evaluations until one gives it.
        let mut columns: Vec<EpisodeColumns> = labels
            .iter()
            .map(|label| EpisodeColumns { label: label.clone(), source: usize::MAX, method: Method::M1 })
            .collect();
        for (source, e) in evaluations.iter().enumerate() {
            for (label, method) in study.params.evaluation_columns(e.m1_run, &e.params) {
                if let Some(column) = columns.iter_mut().find(|c| c.label == label) {
                    *column = EpisodeColumns { label, source, method };
                }
            }
        }
        // Any evaluation of the cell draws its games; one without a policy needs no model.
        let drawer = evaluations.iter().find(|e| e.policy_id.is_none()).unwrap_or(&evaluations[0]);
        let evaluator = evaluator_of(&state, drawer).await?;
        let setting = study.params.setting(cell);
        let mut lead = format!("{cell},");
        for key in study.params.vary.keys() {
            lead.push_str(&setting.get(key).map(csv_value).unwrap_or_default());
            lead.push(',');
        }
        let table = EpisodesTable::with_columns(columns, pursuers);
        parts.push(CellPart { sources: evaluations.iter().map(|e| e.id).collect(), table, lead, evaluator });
    }
    let header = EpisodesTable::with_columns(
        labels.iter().map(|l| EpisodeColumns { label: l.clone(), source: 0, method: Method::M1 }).collect(),
        pursuers,
    )
    .with_lead(lead_names)
    .header();
    let (store, parts) = (state.store.clone(), Arc::new(parts));
    csv_download(&state, &format!("study-{}-episodes.csv", study.id), header, (0usize, 0u64), move |(part, from)| {
        let (store, parts) = (store.clone(), parts.clone());
        async move {
            let Some(cell) = parts.get(part) else { return Ok(None) };
            let total = cell.evaluator.episodes();
            if from >= total {
                return Ok(Some((String::new(), (part + 1, 0))));
            }
            let to = (from + CSV_CHUNK_GAMES).min(total);
            let episodes = patiently(|| store.cell_episodes_in_range(&cell.sources, from, to)).await?;
            // Drawing each game's initial conditions is simulation work: off the runtime.
            let chunk = tokio::task::spawn_blocking(move || {
                let cell = &parts[part];
                let mut out = String::with_capacity(episodes.iter().map(Vec::len).sum::<usize>() * 48);
                let slices: Vec<&[EpisodeRecord]> = episodes.iter().map(Vec::as_slice).collect();
                cell.table.write_led(&mut out, &cell.lead, &slices, None, |i| cell.evaluator.initial_conditions(i));
                out
            })
            .await?;
            Ok(Some((chunk, (part, to))))
        }
    })
}
