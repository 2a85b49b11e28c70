//! `/ui/evaluations/{id}`: an evaluation's setting, rates and episodes.

use askama::Template;
use axum::extract::{Path, State};

use super::common::{choices, chosen, percent, setting_of, shown_params, Choice};
use super::jobs::{job_row, JobRow};
use super::PageQuery;
use super::{Page, PageResult};
use crate::domain::EvaluationId;
use crate::engine::dynamics::Outcome;
use crate::engine::policy::{Method, MethodLabel};
use crate::server::error::ApiError;
use crate::server::handlers::pictures;
use crate::server::AppState;
use crate::store::{EpisodeFilter, EvaluationRecord};

const EPISODES_PER_PAGE: u32 = 50;

struct RateRow {
    label: String,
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
    /// The method's label, and the evaluation and method of its replay.
    label: String,
    evaluation: i64,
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
pub async fn evaluation_page(
    State(state): State<AppState>,
    Path(id): Path<String>,
    PageQuery(mut q): PageQuery,
) -> PageResult {
    let e = pictures::find_evaluation(&state, &id).await?;
    let label = q.take::<String>("method")?.filter(|v| !v.is_empty());
    let listed = listed_games(&state, &e, label.as_deref()).await?;
    let outcome = chosen::<Outcome>(&mut q, "outcome")?;
    let after = match q.take::<String>("cursor")? {
        Some(c) => Some(pictures::parse_episode_cursor(&c)?),
        None => None,
    };
    q.finish()?;
    let (stats, partial, decision) = pictures::evaluation_stats(&state, &e).await?;
    let stats = pictures::labelled_stats(stats)?;
    let rates = stats
        .iter()
        .map(|(m, s)| RateRow {
            label: m.display(),
            colour: crate::charts::css_colour(crate::charts::method_colour(&m.to_string())),
            episodes: s.episodes,
            captured: percent(&s.captured),
            reached: percent(&s.reached),
            timeout: percent(&s.timeout),
            decision: decision[m.to_string()].as_f64().map_or_else(|| "–".into(), |us| format!("{us:.1} µs")),
        })
        .collect();
    let filter = EpisodeFilter { method: listed.method, outcome, after };
    let episodes = state.store.episodes(listed.evaluation, &filter, EPISODES_PER_PAGE).await?;
    let next = (episodes.len() == EPISODES_PER_PAGE as usize).then(|| {
        let last = episodes.last().expect("a full page");
        let mut query = format!("/ui/evaluations/{}?cursor={}:{}", e.id, last.index, last.method);
        if let Some(label) = &label {
            query.push_str(&format!("&method={label}"));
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
        methods: choices(listed.choices, label.as_deref()),
        outcomes: choices(Outcome::ALL.map(Outcome::as_str), outcome.map(Outcome::as_str)),
        episodes: episodes
            .iter()
            .map(|r| EpisodeRow {
                index: r.index,
                label: listed.policy.clone().unwrap_or_else(|| r.method.to_string()),
                evaluation: listed.evaluation.0,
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

/// The games the page lists: which evaluation's, of which method, and the labels to choose
/// from (the evaluation's methods, then the policies its job played beside them).
struct ListedGames {
    evaluation: EvaluationId,
    method: Option<Method>,
    /// The label of the policy listed (`policy:NAME`), when one is.
    policy: Option<String>,
    choices: Vec<String>,
}

/// `label` picks a method of the evaluation, or a policy its job played: that policy's own
/// evaluation holds its games.
async fn listed_games(state: &AppState, e: &EvaluationRecord, label: Option<&str>) -> Result<ListedGames, ApiError> {
    let mut choices: Vec<String> = e.methods.iter().map(|m| m.to_string()).collect();
    let policies = if e.policy_id.is_none() { e.params.policies.as_slice() } else { &[] };
    choices.extend(policies.iter().map(|p| MethodLabel::Policy(p.name.to_string()).to_string()));
    let own = |method| ListedGames { evaluation: e.id, method, policy: None, choices: choices.clone() };
    let Some(label) = label else { return Ok(own(None)) };
    let not_run = || ApiError::invalid("method", format!("evaluation {} did not run {label}", e.id));
    match MethodLabel::parse(label) {
        Some(MethodLabel::Method(m)) if e.methods.contains(&m) => Ok(own(Some(m))),
        Some(MethodLabel::Policy(name)) => {
            let policy = policies.iter().find(|p| p.name.to_string() == name).ok_or_else(not_run)?;
            let of_policy = state.store.policy_evaluations_of_job(e.job_id).await?;
            let child = of_policy.iter().find(|c| c.policy_id == Some(policy.id)).ok_or_else(not_run)?;
            let policy = Some(label.to_string());
            Ok(ListedGames { evaluation: child.id, method: Some(Method::Policy), policy, choices })
        }
        Some(_) => Err(not_run()),
        None => {
            Err(ApiError::invalid("method", format!("'{label}' is not a method (m1, m2, m3, seek or policy:NAME)")))
        }
    }
}
