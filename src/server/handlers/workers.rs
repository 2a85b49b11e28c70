//! `/v1/workers`: the live processes that run jobs (this server, unless `--api-only`, and every
//! `pegq worker` on the same database).

use axum::extract::State;
use axum::Json;
use serde_json::{json, Value};

use super::ApiResult;
use crate::server::query::QueryParams;
use crate::server::AppState;
use crate::store::WorkerRecord;

/// A worker is live while its last heartbeat is this recent (heartbeats come at least every
/// second).
pub(super) const LIVE_WORKER_SECONDS: f64 = 10.0;

pub(in crate::server) async fn live_workers(state: &AppState) -> ApiResult<Vec<WorkerRecord>> {
    Ok(state.store.live_workers(LIVE_WORKER_SECONDS).await?)
}

pub async fn list_workers(State(state): State<AppState>, q: QueryParams) -> ApiResult<Json<Value>> {
    q.finish()?;
    let workers = live_workers(&state).await?;
    Ok(Json(json!({ "workers": workers })))
}
