//! The HTTP API (version 1). Handlers validate, talk to the store and the job runner, and
//! never run simulations on the async runtime (trajectories and game solving go to blocking
//! threads; jobs to the runner's rayon pool).

mod coalesce;
mod config;
pub mod error;
mod guard;
mod handlers;
pub mod hosts;
mod metrics;
pub mod pages;
pub mod query;
mod start;

pub use config::{
    database_url, ServerConfig, DEFAULT_MAX_DOWNLOADS, DEFAULT_MAX_STREAMS, MAX_BODY_BYTES, SHUTDOWN_GRACE,
};
pub use start::{shutdown_signal, Server, ServerError};

use std::sync::Arc;

use axum::extract::DefaultBodyLimit;
use axum::middleware;
use axum::response::{IntoResponse, Response};
use axum::Router;

use crate::jobs::JobRunner;
use crate::store::Store;
use error::ApiError;
use guard::{authorize, count_requests, same_origin_writes};
use metrics::RequestCounts;

/// Shared state of the handlers: one reference, since axum clones it for every request and
/// every layer (cloning the fields one by one cost a dozen contended atomic operations each
/// time).
#[derive(Clone)]
pub struct AppState(Arc<SharedState>);

impl std::ops::Deref for AppState {
    type Target = SharedState;
    fn deref(&self) -> &SharedState {
        &self.0
    }
}

pub struct SharedState {
    pub store: Store,
    pub runner: JobRunner,
    /// Requests answered, by method and status, for `/metrics`.
    pub requests: RequestCounts,
    /// The shared poller of the event streams.
    pub events: handlers::EventHub,
    /// Concurrent reads of one job share a database read (`GET /v1/jobs/{id}`).
    job_reads: coalesce::CoalescedReads<crate::domain::JobId>,
    api_token: Option<Arc<str>>,
    read_token: Option<Arc<str>>,
    /// What the sign-in cookie holds: a random value of this process, never a token.
    session: Arc<str>,
    allowed_hosts: hosts::AllowedHosts,
    /// The address the server listens on (its IP is a Host it answers to).
    bound: std::net::SocketAddr,
    /// A place for each CSV download streaming at once (`--max-downloads`).
    downloads: Arc<tokio::sync::Semaphore>,
    max_downloads: usize,
    /// Largest ONNX model an upload may hold (`--max-policy-bytes`).
    max_policy_bytes: usize,
}

/// Every route, written once: the macro makes both the router and [`ROUTES`], the list the
/// OpenAPI test compares with `api/openapi.yaml`.
macro_rules! routes {
    ($($method:ident $path:literal => $handler:path),* $(,)?) => {
        /// (method, path) of every route the router serves.
        pub const ROUTES: &[(&str, &str)] = &[$((stringify!($method), $path)),*];

        fn api_routes() -> Router<AppState> {
            Router::new()$(.route($path, axum::routing::$method($handler)))*
        }
    };
}

routes! {
    post "/v1/jobs" => handlers::create_job,
    get "/v1/jobs" => handlers::list_jobs,
    get "/v1/jobs/{id}" => handlers::get_job,
    post "/v1/jobs/{id}/cancel" => handlers::cancel_job,
    get "/v1/jobs/{id}/events" => handlers::job_events,
    get "/v1/events" => handlers::all_events,
    post "/v1/policies" => handlers::create_policy,
    get "/v1/policies" => handlers::list_policies,
    get "/v1/policies/{id}" => handlers::get_policy,
    get "/v1/policies/{id}/model.onnx" => handlers::policy_model,
    post "/v1/policies/{id}/outputs" => handlers::policy_outputs,
    get "/v1/weights" => handlers::list_weights,
    get "/v1/weights/{id}" => handlers::get_weights,
    get "/v1/weights/{id}/log" => handlers::weights_log,
    get "/v1/weights/{id}/log.csv" => handlers::weights_log_csv,
    get "/v1/weights/{id}/curve.svg" => handlers::curve_svg,
    get "/v1/evaluations" => handlers::list_evaluations,
    get "/v1/evaluations/{id}" => handlers::get_evaluation,
    get "/v1/evaluations/{id}/episodes" => handlers::list_episodes,
    get "/v1/evaluations/{id}/episodes.csv" => handlers::episodes_csv,
    get "/v1/evaluations/{id}/episodes/{index}/trajectory" => handlers::trajectory,
    get "/v1/evaluations/{id}/episodes/{index}/trajectory.svg" => handlers::trajectory_svg,
    get "/v1/evaluations/{id}/rates.svg" => handlers::rates_svg,
    get "/v1/studies" => handlers::list_studies,
    get "/v1/studies/{id}" => handlers::get_study,
    get "/v1/studies/{id}/cells.csv" => handlers::study_cells_csv,
    get "/v1/studies/{id}/paired.csv" => handlers::study_paired_csv,
    get "/v1/studies/{id}/episodes.csv" => handlers::study_episodes_csv,
    get "/v1/studies/{id}/table.tex" => handlers::study_table_tex,
    get "/v1/studies/{id}/plot.svg" => handlers::plot_svg,
    get "/v1/studies/{id}/heatmap.svg" => handlers::heatmap_svg,
    get "/v1/studies/{id}/training.svg" => handlers::study_training_svg,
    post "/v1/games/solve" => handlers::solve_game,
    get "/v1/workers" => handlers::list_workers,
    get "/healthz" => handlers::healthz,
    get "/metrics" => handlers::metrics,
    get "/" => pages::index_page,
    get "/ui/evaluations/{id}" => pages::evaluation_page,
    get "/ui/evaluations/{id}/episodes/{index}" => pages::episode_page,
    get "/ui/weights/{id}" => pages::weights_page,
    get "/ui/studies/{id}" => pages::study_page,
    get "/ui/compare" => pages::compare_page,
    get "/ui/jobs/{id}/rerun" => pages::rerun_page,
    get "/ui/login" => pages::login_page,
    post "/ui/login" => pages::login,
    get "/ui/assets/{name}" => pages::asset,
    get "/favicon.ico" => pages::favicon,
}

/// The router with every route and middleware.
pub fn router(state: AppState) -> Router {
    let api = api_routes().fallback(not_found).method_not_allowed_fallback(|| async {
        ApiError {
            status: axum::http::StatusCode::METHOD_NOT_ALLOWED,
            code: "method_not_allowed",
            message: "method not allowed on this route".into(),
            field: None,
        }
    });
    api.layer(middleware::from_fn_with_state(state.clone(), authorize))
        .layer(middleware::from_fn(same_origin_writes))
        .layer(middleware::from_fn_with_state(state.clone(), hosts::allowed_host))
        .layer(middleware::from_fn_with_state(state.clone(), count_requests))
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
        // gzip for clients that ask (Accept-Encoding), chunk by chunk for streamed downloads;
        // pictures and event streams stay as they are (the default predicate).
        .layer(tower_http::compression::CompressionLayer::new())
        .with_state(state)
}

/// An unknown route: a page for page paths, JSON for the API.
async fn not_found(uri: axum::http::Uri) -> Response {
    let error = ApiError::not_found("no such route");
    if pages::is_page(uri.path()) {
        pages::PageError::from(error).into_response()
    } else {
        error.into_response()
    }
}
