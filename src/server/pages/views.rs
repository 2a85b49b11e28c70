//! One handler per page: read what the API reads, shape it for its template.

use std::collections::BTreeMap;

use askama::Template;
use axum::extract::{Path, State};
use serde_json::Value;

use super::{Page, PageResult};
use crate::domain::study::{display_label, PairedTest};
use crate::domain::{JobId, JobKind, JobSpec, JobStatus};
use crate::engine::dynamics::Outcome;
use crate::engine::policy::Method;
use crate::engine::stats::{MethodStats, Rate};
use crate::server::error::ApiError;
use crate::server::handlers::pictures;
use crate::server::query::QueryParams;
use crate::server::AppState;
use crate::store::{EpisodeFilter, Job, JobFilter, WorkerRecord};

const JOBS_PER_PAGE: u32 = 50;
const EPISODES_PER_PAGE: u32 = 50;

/// A job as its progress bar and list row show it.
pub struct JobRow {
    pub(super) id: JobId,
    pub(super) name: String,
    pub(super) kind: &'static str,
    pub(super) status: &'static str,
    pub(super) done: u64,
    pub(super) total: u64,
    pub(super) created_at: String,
    pub(super) started_at: String,
    pub(super) finished_at: String,
    pub(super) error: Option<String>,
    /// The job's result page and its name.
    pub(super) link: Option<(String, String)>,
    /// The main parameters, in the list's columns ([`PARAM_COLUMNS`]).
    pub(super) params: Vec<String>,
    /// What the compare page takes: ("weights" or "evaluations", the id).
    pub(super) compare: Option<(&'static str, i64)>,
    pub(super) cancellable: bool,
}

/// The job list's parameter columns: (heading, the parameter's key in a train or evaluate
/// job's params, in a study's `game`).
const PARAM_COLUMNS: [(&str, &str); 4] =
    [("N", "pursuers"), ("v_e", "evader_speed"), ("episodes", "episodes"), ("seed", "seed")];

/// A parameter's value as a list cell: strings bare, lists comma-separated.
fn cell_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Array(items) => items.iter().map(cell_text).collect::<Vec<_>>().join(", "),
        Value::Null => "–".into(),
        other => other.to_string(),
    }
}

impl JobRow {
    fn of(job: &Job) -> Self {
        // As in the API: the stored progress, which the holder's heartbeat keeps live.
        let done = job.progress_done;
        let link = match &job.spec {
            JobSpec::Train(_) => job.weights_id.map(|id| (format!("/ui/weights/{id}"), format!("weights {id}"))),
            JobSpec::Evaluate(_) => {
                job.evaluation_id.map(|id| (format!("/ui/evaluations/{id}"), format!("evaluation {id}")))
            }
            JobSpec::Study(_) => job.study_id.map(|id| (format!("/ui/studies/{id}"), format!("study {id}"))),
        };
        let compare = match &job.spec {
            JobSpec::Train(_) => job.weights_id.map(|id| ("weights", id.0)),
            JobSpec::Evaluate(_) => job.evaluation_id.map(|id| ("evaluations", id.0)),
            JobSpec::Study(_) => None,
        };
        let params = job.spec.params_json();
        let mut columns: Vec<String> = PARAM_COLUMNS
            .iter()
            .map(|(_, key)| {
                let value = match &job.spec {
                    JobSpec::Study(p) if p.vary.contains_key(*key) => return "varied".into(),
                    JobSpec::Study(_) if *key != "episodes" && *key != "seed" => &params["game"][*key],
                    _ => &params[*key],
                };
                if value.is_null() {
                    "–".into()
                } else {
                    cell_text(value)
                }
            })
            .collect();
        columns.push(match &job.spec {
            JobSpec::Train(_) => match &params["q"] {
                Value::Null => "q linear".into(),
                q => format!("q {}", cell_text(q)),
            },
            JobSpec::Evaluate(_) => cell_text(&params["methods"]),
            JobSpec::Study(p) => {
                format!("{} cells; vary {}", p.cells, p.vary.keys().cloned().collect::<Vec<_>>().join(", "))
            }
        });
        JobRow {
            id: job.id,
            name: job.name.clone().unwrap_or_default(),
            kind: job.kind().as_str(),
            status: job.status.as_str(),
            done,
            total: job.progress_total,
            created_at: job.created_at.clone(),
            started_at: job.started_at.clone().unwrap_or_default(),
            finished_at: job.finished_at.clone().unwrap_or_default(),
            error: job.error.clone(),
            link,
            params: columns,
            compare,
            cancellable: !job.status.is_finished(),
        }
    }

    /// The creation time to the second, as the list shows it ("2026-12-15 15:31:52"; the
    /// `<time>` element keeps the exact one).
    pub(super) fn created_short(&self) -> String {
        let text = self.created_at.replacen('T', " ", 1);
        text.split('.').next().unwrap_or(&text).trim_end_matches('Z').to_string()
    }

    /// A `<progress>` needs a positive maximum.
    pub(super) fn total_or_one(&self) -> u64 {
        self.total.max(1)
    }
}

pub(super) async fn job_row(state: &AppState, id: JobId) -> Result<JobRow, ApiError> {
    let job = state.store.job(id).await?.ok_or_else(|| ApiError::internal(format!("job {id} is missing")))?;
    Ok(JobRow::of(&job))
}

/// A query value percent-encoded (form encoding).
fn url_encoded(text: &str) -> String {
    serde_urlencoded::to_string([("", text)]).map(|s| s[1..].to_string()).unwrap_or_default()
}

/// A query parameter of a filter form, where the empty choice means "any".
fn chosen<T: std::str::FromStr>(q: &mut QueryParams, key: &str) -> Result<Option<T>, ApiError>
where
    T::Err: std::fmt::Display,
{
    match q.take::<String>(key)?.filter(|v| !v.is_empty()) {
        None => Ok(None),
        Some(v) => v.parse().map(Some).map_err(|e: T::Err| ApiError::invalid(key, e.to_string())),
    }
}

/// `key=value` pairs of a setting, nested values as compact JSON.
/// An evaluation's parameters as the pages show them: M-1's weights (a network may hold
/// thousands of numbers) described in a line rather than listed.
pub(super) fn shown_params(params: &crate::domain::params::EvaluateParams) -> Result<Value, ApiError> {
    let mut value = serde_json::to_value(params).map_err(ApiError::internal)?;
    if let (Some(model), Some(object)) = (&params.weights, value.as_object_mut()) {
        object.insert("weights".into(), Value::String(crate::report::describe_q(model)));
    }
    Ok(value)
}

pub(super) fn setting_of(value: &Value) -> Vec<(String, String)> {
    let Value::Object(map) = value else { return Vec::new() };
    map.iter().filter(|(_, v)| !v.is_null()).map(|(k, v)| (k.clone(), crate::charts::value_text(v))).collect()
}

pub(super) fn percent(r: &Rate) -> String {
    format!("{:.1}% [{:.1}, {:.1}]", 100.0 * r.rate, 100.0 * r.ci95[0], 100.0 * r.ci95[1])
}

/// An option of a filter form's select, and whether it is the chosen one.
struct Choice {
    value: &'static str,
    selected: bool,
}

fn choices(values: impl IntoIterator<Item = &'static str>, chosen: Option<&str>) -> Vec<Choice> {
    values.into_iter().map(|value| Choice { value, selected: Some(value) == chosen }).collect()
}

#[derive(Template)]
#[template(path = "index.html", config = "src/server/pages/askama.toml")]
struct IndexPage {
    jobs: Vec<JobRow>,
    kinds: Vec<Choice>,
    statuses: Vec<Choice>,
    filtered: bool,
    /// The name searched for ("" for none).
    name: String,
    param_columns: [&'static str; 4],
    /// The newest job on the page (live.js reloads the first page when a newer one starts).
    newest: i64,
    next: Option<String>,
    /// The live processes that run jobs on this database, as `GET /v1/workers` lists them.
    workers: Vec<WorkerRecord>,
}

/// `/`: every job, newest first, filtered by kind, status and name; and the live workers.
pub async fn index_page(State(state): State<AppState>, mut q: QueryParams) -> PageResult {
    let kind = chosen::<JobKind>(&mut q, "kind")?;
    let status = chosen::<JobStatus>(&mut q, "status")?;
    let name = q.take::<String>("name")?.map(|n| n.trim().to_string()).filter(|n| !n.is_empty());
    let before = chosen::<JobId>(&mut q, "cursor")?;
    q.finish()?;
    let filter = JobFilter { status, kind, name: name.clone() };
    let jobs = state.store.jobs(&filter, JOBS_PER_PAGE, before).await?;
    let next = (jobs.len() == JOBS_PER_PAGE as usize).then(|| {
        let last = jobs.last().expect("a full page").id;
        let mut query = format!("/?cursor={last}");
        if let Some(k) = kind {
            query.push_str(&format!("&kind={}", k.as_str()));
        }
        if let Some(s) = status {
            query.push_str(&format!("&status={}", s.as_str()));
        }
        if let Some(n) = &name {
            query.push_str(&format!("&name={}", url_encoded(n)));
        }
        query
    });
    let page = IndexPage {
        newest: jobs.first().map_or(0, |j| j.id.0),
        jobs: jobs.iter().map(JobRow::of).collect(),
        kinds: choices(JobKind::ALL.map(JobKind::as_str), kind.map(JobKind::as_str)),
        statuses: choices(JobStatus::ALL.map(JobStatus::as_str), status.map(JobStatus::as_str)),
        filtered: kind.is_some() || status.is_some() || name.is_some(),
        name: name.unwrap_or_default(),
        param_columns: PARAM_COLUMNS.map(|(heading, _)| heading),
        next,
        workers: pictures::live_workers(&state).await?,
    };
    Ok(Page::ok(&page))
}

struct RateRow {
    label: &'static str,
    /// The method's colour, as its lines are drawn in every picture.
    colour: String,
    episodes: u64,
    captured: String,
    reached: String,
    timeout: String,
    decision: String,
}

struct EpisodeRow {
    index: u64,
    method: &'static str,
    outcome: &'static str,
    stages: u32,
    final_time: String,
}

#[derive(Template)]
#[template(path = "evaluation.html", config = "src/server/pages/askama.toml")]
struct EvaluationPage {
    id: i64,
    job: JobRow,
    partial: bool,
    weights_id: Option<i64>,
    study: Option<(i64, usize)>,
    setting: Vec<(String, String)>,
    rates_svg: String,
    rates: Vec<RateRow>,
    target_dominated: Option<String>,
    methods: Vec<Choice>,
    outcomes: Vec<Choice>,
    episodes: Vec<EpisodeRow>,
    next: Option<String>,
}

/// `/ui/evaluations/{id}`: the setting, the rates with their intervals, and the episodes.
pub async fn evaluation_page(State(state): State<AppState>, Path(id): Path<String>, mut q: QueryParams) -> PageResult {
    let e = pictures::find_evaluation(&state, &id).await?;
    let method = chosen::<Method>(&mut q, "method")?;
    if let Some(m) = method.filter(|m| !e.methods.contains(m)) {
        return Err(ApiError::invalid("method", format!("evaluation {} did not run {m}", e.id)).into());
    }
    let outcome = chosen::<Outcome>(&mut q, "outcome")?;
    let after = match q.take::<String>("cursor")? {
        Some(c) => Some(pictures::parse_episode_cursor(&c)?),
        None => None,
    };
    q.finish()?;
    let (stats, partial, decision) = pictures::evaluation_stats(&state, &e).await?;
    let stats: BTreeMap<Method, MethodStats> = serde_json::from_value(stats).map_err(ApiError::internal)?;
    let rates = stats
        .iter()
        .map(|(m, s)| RateRow {
            label: m.label(),
            colour: crate::charts::css_colour(crate::charts::method_colour(m.as_str())),
            episodes: s.episodes,
            captured: percent(&s.captured),
            reached: percent(&s.reached),
            timeout: percent(&s.timeout),
            decision: decision[m.as_str()].as_f64().map_or_else(|| "–".into(), |us| format!("{us:.1} µs")),
        })
        .collect();
    let episodes = state.store.episodes(e.id, &EpisodeFilter { method, outcome, after }, EPISODES_PER_PAGE).await?;
    let next = (episodes.len() == EPISODES_PER_PAGE as usize).then(|| {
        let last = episodes.last().expect("a full page");
        let mut query = format!("/ui/evaluations/{}?cursor={}:{}", e.id, last.index, last.method);
        if let Some(m) = method {
            query.push_str(&format!("&method={m}"));
        }
        if let Some(o) = outcome {
            query.push_str(&format!("&outcome={}", o.as_str()));
        }
        query
    });
    let page = EvaluationPage {
        id: e.id.0,
        job: job_row(&state, e.job_id).await?,
        partial,
        weights_id: e.weights_id.map(|w| w.0),
        study: e.study_id.map(|s| (s.0, e.cell.unwrap_or_default())),
        setting: setting_of(&shown_params(&e.params)?),
        rates_svg: pictures::rates_picture(&state, &e).await?,
        rates,
        target_dominated: e.target_dominated.as_ref().map(percent),
        methods: choices(e.methods.iter().map(|m| m.as_str()), method.map(Method::as_str)),
        outcomes: choices(Outcome::ALL.map(Outcome::as_str), outcome.map(Outcome::as_str)),
        episodes: episodes
            .iter()
            .map(|r| EpisodeRow {
                index: r.index,
                method: r.method.as_str(),
                outcome: r.outcome.as_str(),
                stages: r.stages,
                final_time: format!("{:.3}", r.final_time),
            })
            .collect(),
        next,
    };
    Ok(Page::ok(&page))
}

struct PlayRow {
    method: &'static str,
    label: &'static str,
    outcome: &'static str,
    stages: u32,
    final_time: String,
}

#[derive(Template)]
#[template(path = "episode.html", config = "src/server/pages/askama.toml")]
struct EpisodePage {
    evaluation_id: i64,
    index: u64,
    /// A link per method (showing it alone), and whether it is what the page shows.
    methods: Vec<Choice>,
    side_by_side: bool,
    svg: String,
    plays: Vec<PlayRow>,
}

/// `/ui/evaluations/{id}/episodes/{index}?method=`: one game as in the paper's figures, every
/// method side by side unless `method` names one.
pub async fn episode_page(
    State(state): State<AppState>,
    Path((id, index)): Path<(String, String)>,
    q: QueryParams,
) -> PageResult {
    let (e, played, svg) = pictures::trajectory_picture(&state, &id, &index, q).await?;
    let index = index.parse().map_err(ApiError::internal)?;
    let page = EpisodePage {
        evaluation_id: e.id.0,
        index,
        methods: choices(
            e.methods.iter().map(|m| m.as_str()),
            if played.len() == 1 { Some(played[0].0.as_str()) } else { None },
        ),
        side_by_side: played.len() > 1,
        svg,
        plays: played
            .iter()
            .map(|(m, p)| PlayRow {
                method: m.as_str(),
                label: m.label(),
                outcome: p.outcome.as_str(),
                stages: p.stages,
                final_time: format!("{:.3}", p.final_time),
            })
            .collect(),
    };
    Ok(Page::ok(&page))
}

#[derive(Template)]
#[template(path = "weights.html", config = "src/server/pages/askama.toml")]
struct WeightsPage {
    id: i64,
    job: JobRow,
    /// The linear weights, or the learned Q-function in a line.
    q_label: &'static str,
    q: String,
    episodes: u64,
    converged: bool,
    step_size_vanished_at: String,
    seconds: String,
    partial: bool,
    last_delta_w: String,
    setting: Vec<(String, String)>,
    svg: String,
}

/// `/ui/weights/{id}`: the learned weights and their training curves.
pub async fn weights_page(State(state): State<AppState>, Path(id): Path<String>, q: QueryParams) -> PageResult {
    q.finish()?;
    let w = pictures::find_weights(&state, &id).await?;
    let page = WeightsPage {
        id: w.id.0,
        job: job_row(&state, w.job_id).await?,
        q_label: if w.q.is_some() { "Q-function" } else { "w" },
        q: match &w.q {
            Some(model) => crate::report::describe_q(model),
            None => serde_json::to_string(&w.w).map_err(ApiError::internal)?,
        },
        episodes: w.episodes,
        converged: w.converged,
        step_size_vanished_at: match pictures::step_size_vanished_at(&w) {
            Some(n) => format!("episode {n} (alpha below {:e} from then on)", crate::engine::training::STEP_SIZE_FLOOR),
            None => "never".into(),
        },
        seconds: w.seconds.map_or_else(|| "not recorded".into(), |s| format!("{s:.2} s")),
        partial: w.partial,
        last_delta_w: format!("{:.3e}", w.last_delta_w),
        setting: setting_of(&w.params),
        svg: pictures::curve_picture(&state, &w).await?,
    };
    Ok(Page::ok(&page))
}

struct CellRow {
    index: usize,
    finished: bool,
    values: Vec<String>,
    rates: Vec<String>,
    evaluations: Vec<i64>,
}

struct TestRow {
    cell: usize,
    a: String,
    b: String,
    outcome: &'static str,
    a_only: u64,
    b_only: u64,
    p_value: String,
    p_holm: String,
    /// The exact values, for the cell's tooltip.
    p_exact: String,
    significant: bool,
    seed: String,
}

/// A select of a filter form whose options are data (a study's values, its method pairs).
struct Select {
    name: String,
    options: Vec<(String, bool)>,
}

/// The family-wise level the page marks Holm-adjusted p-values against.
const SIGNIFICANCE: f64 = 0.05;

/// A p-value in plain notation: four decimals, "< 0.0001" below (the exact value is in the
/// JSON, the CSV and the cell's tooltip).
fn plain_p(p: f64) -> String {
    if p < 1e-4 {
        "< 0.0001".into()
    } else {
        let text = format!("{p:.4}");
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

#[derive(Template)]
#[template(path = "study.html", config = "src/server/pages/askama.toml")]
struct StudyPage {
    id: i64,
    name: String,
    job: JobRow,
    outcomes: Vec<Choice>,
    outcome: &'static str,
    /// (varied parameter, its plot).
    plots: Vec<(String, String)>,
    heatmap: Option<String>,
    /// A select per varied parameter the heatmap does not show.
    slices: Vec<Select>,
    varied: Vec<String>,
    methods: Vec<(String, String)>,
    cells: Vec<CellRow>,
    pairs: Select,
    test_outcomes: Vec<Choice>,
    only_significant: bool,
    tests_total: usize,
    tests: Vec<TestRow>,
}

/// `/ui/studies/{id}`: an outcome rate against each varied parameter, a heatmap over the first
/// two (at chosen values of the others), the cells, and the paired tests, filtered by method
/// pair, outcome and Holm-adjusted significance.
pub async fn study_page(State(state): State<AppState>, Path(id): Path<String>, mut q: QueryParams) -> PageResult {
    let study = pictures::find_study(&state, &id).await?;
    let outcome = chosen::<Outcome>(&mut q, "outcome")?.unwrap_or(Outcome::Captured);
    let pair = q.take::<String>("pair")?.filter(|p| !p.is_empty());
    let test_outcome = chosen::<Outcome>(&mut q, "test_outcome")?;
    let only_significant = q.take::<String>("significant")?.is_some_and(|v| v == "1" || v == "on");
    let varied: Vec<String> = study.params.vary.keys().cloned().collect();
    let at = match varied.as_slice() {
        [x, y, ..] => pictures::heatmap_slice(&study, (x, y), &mut q)?,
        _ => Default::default(),
    };
    q.finish()?;
    let cells = pictures::study_cells(&state, &study).await?;
    let plots = varied
        .iter()
        .map(|x| Ok((x.clone(), pictures::plot_picture(&study, &cells, x, outcome)?)))
        .collect::<Result<Vec<_>, ApiError>>()?;
    let heatmap = match varied.as_slice() {
        [x, y, ..] => Some(pictures::heatmap_picture(&study, &cells, (x, y), outcome, &at)?),
        _ => None,
    };
    let text = crate::charts::value_text;
    let slices = at
        .iter()
        .map(|(name, value)| Select {
            name: name.clone(),
            options: study.params.vary[name].iter().map(|v| (text(v), v == value)).collect(),
        })
        .collect();
    let mut methods: Vec<(String, String)> = Vec::new();
    for cell in &cells {
        for m in cell.methods.keys() {
            if !methods.iter().any(|(name, _)| name == m) {
                methods.push((m.clone(), crate::charts::css_colour(crate::charts::method_colour(m))));
            }
        }
    }
    let rate_text = |stats: Option<&Value>| {
        stats
            .and_then(|s| serde_json::from_value::<Rate>(s[outcome.as_str()].clone()).ok())
            .map_or_else(|| "–".to_string(), |r| percent(&r))
    };
    let rows = cells
        .iter()
        .map(|c| CellRow {
            index: c.index,
            finished: c.finished,
            values: varied.iter().map(|k| c.setting.get(k).map_or_else(String::new, text)).collect(),
            rates: methods.iter().map(|(m, _)| rate_text(c.methods.get(m))).collect(),
            evaluations: c.evaluations.iter().filter_map(|e| e.evaluation_id.map(|id| id.0)).collect(),
        })
        .collect();
    let pair_of = |t: &PairedTest| format!("{} vs {}", display_label(&t.a), display_label(&t.b));
    let mut pair_names: Vec<String> = Vec::new();
    for t in cells.iter().flat_map(|c| &c.paired) {
        let name = pair_of(t);
        if !pair_names.contains(&name) {
            pair_names.push(name);
        }
    }
    let all_tests: Vec<(usize, &PairedTest)> =
        cells.iter().flat_map(|c| c.paired.iter().map(|t| (c.index, t))).collect();
    let tests = all_tests
        .iter()
        .filter(|(_, t)| pair.as_ref().is_none_or(|p| &pair_of(t) == p))
        .filter(|(_, t)| test_outcome.is_none_or(|o| t.outcome == o))
        .filter(|(_, t)| !only_significant || t.p_holm.is_some_and(|p| p <= SIGNIFICANCE))
        .map(|&(cell, t)| {
            let holm = t.p_holm.unwrap_or(t.p_value);
            TestRow {
                cell,
                a: display_label(&t.a),
                b: display_label(&t.b),
                outcome: t.outcome.as_str(),
                a_only: t.a_only,
                b_only: t.b_only,
                p_value: plain_p(t.p_value),
                p_holm: plain_p(holm),
                p_exact: format!("p = {:e}, Holm-adjusted {holm:e}", t.p_value),
                significant: holm <= SIGNIFICANCE,
                seed: t.train_seed.map_or_else(|| "–".into(), |s| s.to_string()),
            }
        })
        .collect();
    let page = StudyPage {
        id: study.id.0,
        name: study.name.clone(),
        job: job_row(&state, study.job_id).await?,
        outcomes: choices(Outcome::ALL.map(Outcome::as_str), Some(outcome.as_str())),
        outcome: outcome.as_str(),
        plots,
        heatmap,
        slices,
        varied,
        methods,
        cells: rows,
        pairs: Select {
            name: "pair".into(),
            options: pair_names.into_iter().map(|p| (p.clone(), Some(&p) == pair.as_ref())).collect(),
        },
        test_outcomes: choices(Outcome::ALL.map(Outcome::as_str), test_outcome.map(Outcome::as_str)),
        only_significant,
        tests_total: all_tests.len(),
        tests,
    };
    Ok(Page::ok(&page))
}
