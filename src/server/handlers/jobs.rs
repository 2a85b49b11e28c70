//! `/v1/jobs`: submit, list, read and cancel jobs (submission and cancellation belong to the
//! runner; these handlers parse and answer).

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::{json, Map, Value};

use super::{cursor_id, json_body, next_cursor, page_json, ApiResult, DEFAULT_PAGE, MAX_PAGE};
use crate::domain::json::reject_unknown_keys;
use crate::domain::{JobId, JobInput, JobKind, JobName, JobSpec, JobStatus};
use crate::jobs::SubmitError;
use crate::server::error::ApiError;
use crate::server::query::{path_id, QueryParams};
use crate::server::AppState;
use crate::store::{CancelOutcome, Job, JobFilter, Submitted};

/// A job as its events tell it: everything but the parameters.
pub(super) fn job_summary_json(job: &Job) -> Value {
    let mut json = job_json(job);
    json.as_object_mut().expect("a job is an object").remove("params");
    json
}

pub(super) fn job_json(job: &Job) -> Value {
    let result = match &job.spec {
        JobSpec::Train(_) => job.weights_id.map(|id| json!({ "weights_id": id })),
        JobSpec::Evaluate(_) => job.evaluation_id.map(|id| json!({ "evaluation_id": id })),
        JobSpec::Study(_) => job.study_id.map(|id| json!({ "study_id": id })),
    };
    // What is stored, which the holder's heartbeat raises at least once a second with its
    // own count and its helpers' units: shown from any process, and never lowered (a count
    // kept only in memory would go back after a crash).
    let done = job.progress_done;
    json!({
        "id": job.id,
        "name": job.name,
        "kind": job.kind(),
        "status": job.status,
        "progress": { "done": done, "total": job.progress_total },
        "params": job.spec.params_json(),
        "error": job.error,
        "created_at": job.created_at,
        "started_at": job.started_at,
        "finished_at": job.finished_at,
        "result": result,
    })
}

pub async fn create_job(State(state): State<AppState>, body: Result<Bytes, BytesRejection>) -> ApiResult<Response> {
    let Value::Object(mut request) = json_body(body)? else {
        return Err(ApiError::invalid("kind", "the body must be an object {\"kind\": ..., \"params\": {...}}"));
    };
    reject_unknown_keys(&request, &[&["kind", "name", "params"]])?;
    let name: Option<JobName> = match request.remove("name") {
        None => None,
        Some(Value::Null) => {
            return Err(ApiError::invalid("name", "must be a string, not null (leave it out for none)"))
        }
        Some(Value::String(s)) => Some(s.parse().map_err(|e: String| ApiError::invalid("name", e))?),
        Some(_) => return Err(ApiError::invalid("name", "must be a string")),
    };
    let expected = "\"train\", \"evaluate\" or \"study\"";
    let kind: JobKind = match request.remove("kind") {
        Some(Value::String(s)) => s.parse().map_err(|e: String| ApiError::invalid("kind", e))?,
        Some(_) => return Err(ApiError::invalid("kind", format!("must be {expected}"))),
        None => return Err(ApiError::invalid("kind", format!("required: {expected}"))),
    };
    let params = match request.remove("params") {
        None => Map::new(),
        Some(Value::Object(m)) => m,
        Some(Value::Null) => {
            return Err(ApiError::invalid("params", "must be an object, not null (leave it out for every default)"))
        }
        Some(_) => return Err(ApiError::invalid("params", "must be an object")),
    };
    let submitted =
        Submitted { name: name.map(|n| n.as_str().to_string()), input: Some(Value::Object(params.clone())) };
    let input = JobInput::from_json(kind, params)?;
    let job = state.runner.submit(input, &submitted).await.map_err(|e| match e {
        SubmitError::Invalid(e) => ApiError::from(e),
        e @ SubmitError::QueueFull(_) => ApiError::queue_full(e.to_string()),
        SubmitError::Store(e) => ApiError::from(e),
    })?;
    Ok((StatusCode::ACCEPTED, Json(job_json(&job))).into_response())
}

pub async fn list_jobs(State(state): State<AppState>, mut q: QueryParams) -> ApiResult<Json<Value>> {
    let filter = JobFilter {
        status: q.take::<JobStatus>("status")?,
        kind: q.take::<JobKind>("kind")?,
        name: q.take::<String>("name")?.filter(|n| !n.trim().is_empty()).map(|n| n.trim().to_string()),
    };
    let limit = q.limit(DEFAULT_PAGE, MAX_PAGE)?;
    let before = cursor_id::<JobId>(&mut q)?;
    q.finish()?;
    let jobs = state.store.jobs(&filter, limit, before).await?;
    let next = next_cursor(&jobs, limit, |j| j.id.to_string());
    let items = jobs.iter().map(job_json).collect();
    Ok(page_json("jobs", items, next))
}

pub async fn get_job(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Response> {
    let id: JobId = path_id(&id)?;
    let body = state
        .job_reads
        .read(id, || async {
            let job = state.store.job(id).await?.ok_or_else(|| ApiError::not_found(format!("no job with id {id}")))?;
            serde_json::to_vec(&job_json(&job)).map(Bytes::from).map_err(ApiError::internal)
        })
        .await?;
    Ok(([(header::CONTENT_TYPE, "application/json")], body).into_response())
}

pub async fn cancel_job(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Response> {
    let id: JobId = path_id(&id)?;
    match state.runner.cancel(id).await? {
        CancelOutcome::NotFound => Err(ApiError::not_found(format!("no job with id {id}"))),
        CancelOutcome::AlreadyFinished(status) => {
            Err(ApiError::conflict(format!("job {id} has already finished ({status})")))
        }
        CancelOutcome::CancelledQueued | CancelOutcome::Requested => {
            let job = state.store.job(id).await?.ok_or_else(|| ApiError::not_found(format!("no job with id {id}")))?;
            Ok((StatusCode::ACCEPTED, Json(job_json(&job))).into_response())
        }
    }
}
