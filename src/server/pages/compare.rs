//! Runs side by side (`/ui/compare`), and a job rerun with changes (`/ui/jobs/{id}/rerun`).

use std::collections::BTreeSet;

use askama::Template;
use axum::extract::{Path, State};
use serde_json::Value;

use super::common::{percent, shown_params};
use super::jobs::{job_row, JobRow};
use super::PageQuery;
use super::{Page, PageResult};
use crate::domain::{EvaluationId, JobId, JobSpec, WeightsId};
use crate::engine::policy::{Method, MethodLabel};
use crate::engine::stats::{holm_adjusted, mcnemar_exact, MethodStats};
use crate::engine::study::PAIRED_OUTCOMES;
use crate::server::error::ApiError;
use crate::server::handlers::pictures;
use crate::server::query::{path_id, QueryParams};
use crate::server::AppState;
use crate::store::{EvaluationRecord, OutcomePair};

/// Most runs one comparison shows (its pictures stay legible).
pub const MAX_COMPARED: usize = 8;

/// A comma-separated list of ids from the query, at most [`MAX_COMPARED`].
fn id_list<T: std::str::FromStr + PartialEq + std::fmt::Display>(
    q: &mut QueryParams,
    key: &str,
) -> Result<Vec<T>, ApiError>
where
    T::Err: std::fmt::Display,
{
    // Empty is none; otherwise ids and commas only, as the spec's pattern says.
    let list = q.take::<String>(key)?.unwrap_or_default();
    if list.is_empty() {
        return Ok(Vec::new());
    }
    let ids = list
        .split(',')
        .map(|s| s.parse::<T>().map_err(|e| ApiError::invalid(key, format!("'{s}': {e}"))))
        .collect::<Result<Vec<_>, _>>()?;
    if let Some(twice) = ids.iter().enumerate().find_map(|(i, id)| ids[..i].contains(id).then_some(id)) {
        return Err(ApiError::invalid(key, format!("{twice} is listed more than once")));
    }
    if ids.len() > MAX_COMPARED {
        return Err(ApiError::invalid(key, format!("at most {MAX_COMPARED} runs compare at once, got {}", ids.len())));
    }
    Ok(ids)
}

/// A parameters table: a row per parameter any run has, a column per run, and whether the
/// runs differ in it (those rows come first and are highlighted).
struct ParamRow {
    name: String,
    values: Vec<String>,
    differs: bool,
}

fn param_rows(params: &[&Value]) -> Vec<ParamRow> {
    let names: BTreeSet<&String> = params.iter().filter_map(|p| p.as_object()).flat_map(|o| o.keys()).collect();
    let text = |v: Option<&Value>| match v {
        None | Some(Value::Null) => "–".to_string(),
        Some(value) => crate::charts::value_text(value),
    };
    let mut rows: Vec<ParamRow> = names
        .into_iter()
        .map(|name| {
            let values: Vec<String> = params.iter().map(|p| text(p.get(name))).collect();
            let differs = values.iter().any(|v| v != &values[0]);
            ParamRow { name: name.clone(), values, differs }
        })
        .collect();
    rows.sort_by_key(|r| !r.differs);
    rows
}

struct RunColumn {
    label: String,
    href: String,
    colour: String,
}

struct RateRow {
    run: String,
    method: String,
    episodes: u64,
    captured: String,
    reached: String,
    timeout: String,
}

/// A paired test of one method across two evaluations of the same games.
struct PairedRow {
    a: String,
    b: String,
    outcome: &'static str,
    games: u64,
    a_only: u64,
    b_only: u64,
    p_value: f64,
    p_holm: f64,
}

/// Whether two evaluations play the same games: episode i of each is drawn from (seed, i)
/// alone, so the same game, seed, pursuit law and initial conditions make the same games.
fn same_games(a: &EvaluationRecord, b: &EvaluationRecord) -> bool {
    let (x, y) = (a.params.spec(), b.params.spec());
    (&x.game, x.seed, x.pursuit, &x.initial_conditions) == (&y.game, y.seed, y.pursuit, &y.initial_conditions)
}

/// How the page names a method of an evaluation: `E3 M-1`, `E5 Policy:ppo`.
fn run_method(e: &EvaluationRecord, method: Method) -> String {
    let label = match (method, e.params.played_policy()) {
        (Method::Policy, Some(p)) => MethodLabel::Policy(p.name.to_string()),
        _ => MethodLabel::Method(method),
    };
    format!("E{} {}", e.id, label.display())
}

/// The exact McNemar tests of every method two evaluations of the same games both played,
/// game by game on the games both stored, for captures and arrivals; Holm over the page's.
async fn paired_rows(state: &AppState, evaluations: &[EvaluationRecord]) -> Result<Vec<PairedRow>, ApiError> {
    let mut rows = Vec::new();
    for (i, a) in evaluations.iter().enumerate() {
        for b in evaluations.iter().skip(i + 1).filter(|b| same_games(a, b)) {
            let pairs = state.store.outcome_pairs(a.id, b.id).await?;
            let methods: BTreeSet<Method> = pairs.iter().map(|p| p.method).collect();
            for method in methods {
                let of = |keep: &dyn Fn(&OutcomePair) -> bool| -> u64 {
                    pairs.iter().filter(|p| p.method == method && keep(p)).map(|p| p.games).sum()
                };
                for outcome in PAIRED_OUTCOMES {
                    let (a_only, b_only) =
                        (of(&|p| p.a == outcome && p.b != outcome), of(&|p| p.b == outcome && p.a != outcome));
                    rows.push(PairedRow {
                        a: run_method(a, method),
                        b: run_method(b, method),
                        outcome: outcome.as_str(),
                        games: of(&|_| true),
                        a_only,
                        b_only,
                        p_value: mcnemar_exact(a_only, b_only),
                        p_holm: 1.0,
                    });
                }
            }
        }
    }
    let adjusted = holm_adjusted(&rows.iter().map(|r| r.p_value).collect::<Vec<_>>());
    for (row, p) in rows.iter_mut().zip(adjusted) {
        row.p_holm = p;
    }
    Ok(rows)
}

#[derive(Template)]
#[template(path = "compare.html", config = "src/server/pages/askama.toml")]
struct ComparePage {
    trainings: Vec<RunColumn>,
    training_params: Vec<ParamRow>,
    curves: Option<String>,
    /// The runs as one learner over seeds (mean and band), where they differ only in seed.
    bands: Option<String>,
    evaluations: Vec<RunColumn>,
    evaluation_params: Vec<ParamRow>,
    rates: Option<String>,
    rate_rows: Vec<RateRow>,
    paired: Vec<PairedRow>,
}

impl ComparePage {
    fn names_nothing(&self) -> bool {
        self.trainings.is_empty() && self.evaluations.is_empty()
    }
}

/// `/ui/compare?weights=1,2,3&evaluations=4,5`: training curves overlaid, and evaluations'
/// rates side by side, each with the parameters they differ in first and highlighted.
pub async fn compare_page(State(state): State<AppState>, PageQuery(mut q): PageQuery) -> PageResult {
    let weights_ids = id_list::<WeightsId>(&mut q, "weights")?;
    let evaluation_ids = id_list::<EvaluationId>(&mut q, "evaluations")?;
    q.finish()?;
    // Nothing named: the page says how to name runs (it is where the job list's links lead).
    let mut weights = Vec::new();
    for id in &weights_ids {
        weights.push(pictures::find_weights(&state, &id.to_string()).await?);
    }
    let runs = training_logs(&state, &weights).await?;
    let trainings: Vec<RunColumn> = weights
        .iter()
        .enumerate()
        .map(|(k, w)| RunColumn {
            label: format!("weights {}", w.id),
            href: format!("/ui/weights/{}", w.id),
            colour: crate::charts::css_colour(crate::charts::RUN_COLOURS[k % crate::charts::RUN_COLOURS.len()]),
        })
        .collect();
    let training_params = param_rows(&weights.iter().map(|w| &w.params).collect::<Vec<_>>());
    let bands = seed_bands(&weights, &runs).await?;
    let curves = if runs.is_empty() {
        None
    } else {
        let title =
            format!("Training runs {}", weights_ids.iter().map(ToString::to_string).collect::<Vec<_>>().join(", "));
        Some(pictures::drawn_off_runtime(move || crate::charts::training_comparison_svg(&title, &runs)).await?)
    };

    let mut evaluations = Vec::new();
    let mut bars: Vec<(String, MethodStats)> = Vec::new();
    let mut rate_rows = Vec::new();
    let mut evaluation_params = Vec::new();
    let mut records = Vec::new();
    for id in &evaluation_ids {
        let e = pictures::find_evaluation(&state, &id.to_string()).await?;
        let (stats, partial, _) = pictures::evaluation_stats(&state, &e).await?;
        let stats = pictures::labelled_stats(stats)?;
        let run = format!("E{}{}", e.id, if partial { " (partial)" } else { "" });
        for (m, s) in &stats {
            bars.push((format!("E{} {}", e.id, m.display()), s.clone()));
            rate_rows.push(RateRow {
                run: run.clone(),
                method: m.display(),
                episodes: s.episodes,
                captured: percent(&s.captured),
                reached: percent(&s.reached),
                timeout: percent(&s.timeout),
            });
        }
        evaluations.push(RunColumn {
            label: format!("evaluation {}", e.id),
            href: format!("/ui/evaluations/{}", e.id),
            colour: String::new(),
        });
        evaluation_params.push(shown_params(&e.params)?);
        records.push(e);
    }
    let paired = paired_rows(&state, &records).await?;
    let evaluation_params = param_rows(&evaluation_params.iter().collect::<Vec<_>>());
    let rates = if bars.is_empty() {
        None
    } else {
        let title =
            format!("Evaluations {}", evaluation_ids.iter().map(ToString::to_string).collect::<Vec<_>>().join(", "));
        Some(pictures::drawn_off_runtime(move || crate::charts::rates_svg(&title, &bars)).await?)
    };
    let page = ComparePage {
        trainings,
        training_params,
        curves,
        bands,
        evaluations,
        evaluation_params,
        rates,
        rate_rows,
        paired,
    };
    Ok(Page::ok(&page))
}

#[derive(Template)]
#[template(path = "rerun.html", config = "src/server/pages/askama.toml")]
struct RerunPage {
    job: JobRow,
    kind: &'static str,
    name: String,
    params: String,
    /// The job was stored before submitted parameters were kept: the form holds its resolved
    /// ones.
    resolved: bool,
}

/// `/ui/jobs/{id}/rerun`: a form prefilled with the job's parameters as submitted (its
/// resolved ones for older jobs), posted to `POST /v1/jobs` by actions.js.
pub async fn rerun_page(State(state): State<AppState>, Path(id): Path<String>, PageQuery(q): PageQuery) -> PageResult {
    q.finish()?;
    let id: JobId = path_id(&id)?;
    let job = state.store.job(id).await?.ok_or_else(|| ApiError::not_found(format!("no job with id {id}")))?;
    let (params, resolved) = match &job.input {
        Some(input) => (input.clone(), false),
        None => {
            let mut params = job.spec.params_json();
            // What resolution derived from a study's input is not input.
            if let (JobSpec::Study(_), Some(object)) = (&job.spec, params.as_object_mut()) {
                object.remove("cells");
                object.remove("m1_runs");
            }
            (params, true)
        }
    };
    Ok(Page::ok(&RerunPage {
        job: job_row(&state, id).await?,
        kind: job.kind().as_str(),
        name: job.name.clone().unwrap_or_default(),
        params: serde_json::to_string_pretty(&params).map_err(ApiError::internal)?,
        resolved,
    }))
}

/// Where two or more compared runs differ only in their training seed: their curves as the
/// mean over the seeds within the band of least to greatest.
async fn seed_bands(
    weights: &[crate::store::WeightsRecord],
    runs: &[(String, Vec<crate::engine::training::EpisodeLog>)],
) -> Result<Option<String>, ApiError> {
    let without_seed = |p: &Value| {
        let mut p = p.clone();
        if let Some(o) = p.as_object_mut() {
            o.remove("seed");
        }
        p
    };
    let seeds_only =
        weights.len() >= 2 && weights.iter().all(|w| without_seed(&w.params) == without_seed(&weights[0].params));
    if !seeds_only {
        return Ok(None);
    }
    let q = weights[0].training().map_or("linear", |t| t.q.as_str());
    let seeds: Vec<String> = weights.iter().map(|w| crate::charts::value_text(&w.params["seed"])).collect();
    let group = crate::charts::SeedGroup {
        label: format!("{q}, seeds {}", seeds.join(", ")),
        colour: crate::charts::RUN_COLOURS[0],
        runs: runs.iter().map(|(_, log)| log.clone()).collect(),
    };
    let title = format!("{} runs over seeds", weights.len());
    Ok(Some(pictures::drawn_off_runtime(move || crate::charts::training_bands_svg(&title, &[group])).await?))
}

/// Each compared run's log as its curves draw it, labelled with its weights and learner.
async fn training_logs(
    state: &AppState,
    weights: &[crate::store::WeightsRecord],
) -> Result<Vec<(String, Vec<crate::engine::training::EpisodeLog>)>, ApiError> {
    let mut runs = Vec::with_capacity(weights.len());
    for w in weights {
        let (log, _) = pictures::drawn_log(state, w).await?;
        let q = w.training().map_or("linear", |t| t.q.as_str());
        runs.push((format!("weights {}: {q}", w.id), log));
    }
    Ok(runs)
}
