//! `/ui/evaluations/{id}`: an evaluation's setting, rates and episodes.

use askama::Template;
use axum::extract::{Path, State};

use super::common::{choices, chosen, percent, setting_of, shown_params, Choice};
use super::jobs::{job_row, JobRow};
use super::PageQuery;
use super::{Page, PageResult};
use crate::engine::dynamics::Outcome;
use crate::engine::policy::Method;
use crate::server::error::ApiError;
use crate::server::handlers::pictures;
use crate::server::AppState;
use crate::store::EpisodeFilter;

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
