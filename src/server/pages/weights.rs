//! `/ui/weights/{id}`: learned weights and their training curves.

use askama::Template;
use axum::extract::{Path, State};

use super::common::setting_of;
use super::jobs::{job_row, JobRow};
use super::PageQuery;
use super::{Page, PageResult};
use crate::server::error::ApiError;
use crate::server::handlers::pictures;
use crate::server::AppState;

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
pub async fn weights_page(
    State(state): State<AppState>,
    Path(id): Path<String>,
    PageQuery(q): PageQuery,
) -> PageResult {
    q.finish()?;
    let w = pictures::find_weights(&state, &id).await?;
    let page = WeightsPage {
        id: w.id.0,
        job: job_row(&state, w.job_id).await?,
        q_label: if w.q.is_some() { "Q-function" } else { "w" },
        q: match &w.q {
            Some(model) => model.describe(),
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
