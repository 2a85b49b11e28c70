//! The HTTP API (version 1). Handlers validate, talk to the store and the job runner, and
//! never run simulations on the async runtime (trajectories and game solving go to blocking
//! threads; jobs to the runner's rayon pool).

pub mod error;
mod handlers;
pub mod query;

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;

use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{header, Method as HttpMethod};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::Router;
use subtle::ConstantTimeEq;

use crate::jobs::{JobRunner, Metrics, RunnerConfig};
use crate::store::Store;
use error::ApiError;

/// Request bodies larger than this are refused with 413.
pub const MAX_BODY_BYTES: usize = 1 << 20;

#[derive(Clone, Debug)]
pub struct ServerConfig {
    pub addr: SocketAddr,
    /// `sqlite://PATH`.
    pub database_url: String,
    pub workers: usize,
    pub max_concurrent_jobs: usize,
    /// Most episodes one job may ask for (evaluation episodes, training max_episodes).
    pub max_episodes: u64,
    /// When set, every POST needs `Authorization: Bearer <token>`.
    pub api_token: Option<String>,
}

#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error("cannot open the database: {0}")]
    Store(#[from] crate::store::StoreError),
    #[error("cannot start the job runner: {0}")]
    Jobs(#[from] crate::jobs::JobError),
    #[error("cannot listen on {addr}: {source}")]
    Bind { addr: SocketAddr, source: std::io::Error },
    #[error("server error: {0}")]
    Io(#[from] std::io::Error),
}

/// Shared state of the handlers.
#[derive(Clone)]
pub struct AppState {
    pub store: Store,
    pub runner: JobRunner,
    pub metrics: Arc<Metrics>,
    api_token: Option<Arc<str>>,
}

/// The router with every route and middleware.
pub fn router(state: AppState) -> Router {
    let api = Router::new()
        .route("/v1/jobs", post(handlers::create_job).get(handlers::list_jobs))
        .route("/v1/jobs/{id}", get(handlers::get_job))
        .route("/v1/jobs/{id}/cancel", post(handlers::cancel_job))
        .route("/v1/weights", get(handlers::list_weights))
        .route("/v1/weights/{id}", get(handlers::get_weights))
        .route("/v1/weights/{id}/log", get(handlers::weights_log))
        .route("/v1/evaluations", get(handlers::list_evaluations))
        .route("/v1/evaluations/{id}", get(handlers::get_evaluation))
        .route("/v1/evaluations/{id}/episodes", get(handlers::list_episodes))
        .route("/v1/evaluations/{id}/episodes/{index}/trajectory", get(handlers::trajectory))
        .route("/v1/studies", get(handlers::list_studies))
        .route("/v1/studies/{id}", get(handlers::get_study))
        .route("/v1/studies/{id}/cells.csv", get(handlers::study_cells_csv))
        .route("/v1/games/solve", post(handlers::solve_game))
        .route("/healthz", get(handlers::healthz))
        .route("/metrics", get(handlers::metrics))
        .fallback(|| async { ApiError::not_found("no such route") })
        .method_not_allowed_fallback(|| async {
            ApiError {
                status: axum::http::StatusCode::METHOD_NOT_ALLOWED,
                code: "method_not_allowed",
                message: "method not allowed on this route".into(),
                field: None,
            }
        });
    api.layer(middleware::from_fn_with_state(state.clone(), authorize))
        .layer(middleware::from_fn_with_state(state.clone(), count_requests))
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
        .with_state(state)
}

async fn count_requests(State(state): State<AppState>, request: Request, next: Next) -> Response {
    let method = request.method().as_str().to_string();
    let response = next.run(request).await;
    state.metrics.count_request(&method, response.status().as_u16());
    response
}

async fn authorize(State(state): State<AppState>, request: Request, next: Next) -> Response {
    if let (Some(token), &HttpMethod::POST) = (&state.api_token, request.method()) {
        let presented = request
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
            .unwrap_or("");
        // Constant time in the content (only a length mismatch returns early).
        let ok: bool = presented.as_bytes().ct_eq(token.as_bytes()).into();
        if !ok {
            return ApiError::unauthorized().into_response();
        }
    }
    next.run(request).await
}

/// A running server.
pub struct Server {
    pub addr: SocketAddr,
    router: Router,
    listener: tokio::net::TcpListener,
    runner: JobRunner,
}

impl Server {
    /// Open the store, start the job runner (resuming interrupted jobs) and bind.
    pub async fn start(config: &ServerConfig) -> Result<Server, ServerError> {
        let store = Store::open(&config.database_url).await?;
        let metrics = Arc::new(Metrics::default());
        let runner = JobRunner::start(
            store.clone(),
            RunnerConfig {
                workers: config.workers,
                max_concurrent_jobs: config.max_concurrent_jobs,
                max_episodes: config.max_episodes,
            },
            metrics.clone(),
        )
        .await?;
        let listener = tokio::net::TcpListener::bind(config.addr)
            .await
            .map_err(|source| ServerError::Bind { addr: config.addr, source })?;
        let addr = listener.local_addr()?;
        if config.api_token.is_none() && !addr.ip().is_loopback() {
            tracing::warn!(%addr, "PEGQ_API_TOKEN is not set but the server listens beyond loopback: anyone who can reach it can submit jobs");
        }
        let state =
            AppState { store, runner: runner.clone(), metrics, api_token: config.api_token.as_deref().map(Arc::from) };
        Ok(Server { addr, router: router(state), listener, runner })
    }

    /// Serve until `shutdown` resolves; then finish in-flight requests, checkpoint and
    /// requeue running jobs, and return.
    pub async fn run(self, shutdown: impl Future<Output = ()> + Send + 'static) -> Result<(), ServerError> {
        axum::serve(self.listener, self.router).with_graceful_shutdown(shutdown).await?;
        tracing::info!("stopping: checkpointing running jobs");
        self.runner.shutdown().await;
        Ok(())
    }
}

/// Resolves on Ctrl-C or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {}
        _ = terminate => {}
    }
}
