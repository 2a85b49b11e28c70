//! `/ui/evaluations/{id}/episodes/{index}`: one game, as in the paper's figures.

use askama::Template;
use axum::extract::{Path, State};

use super::common::{choices, Choice};
use super::PageQuery;
use super::{Page, PageResult};
use crate::server::error::ApiError;
use crate::server::handlers::pictures;
use crate::server::AppState;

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
    PageQuery(q): PageQuery,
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
