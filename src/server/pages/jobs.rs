//! `/`: every job with its progress, filtered and paged, and the live workers; the job row the
//! compare page shares.

use askama::Template;
use axum::extract::State;
use serde_json::Value;

use super::common::{choices, chosen, url_encoded, Choice};
use super::PageQuery;
use super::{Page, PageResult};
use crate::domain::{JobId, JobKind, JobSpec, JobStatus};
use crate::server::error::ApiError;
use crate::server::handlers::pictures;
use crate::server::AppState;
use crate::store::{Job, JobFilter, WorkerRecord};

const JOBS_PER_PAGE: u32 = 50;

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
pub async fn index_page(State(state): State<AppState>, PageQuery(mut q): PageQuery) -> PageResult {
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
