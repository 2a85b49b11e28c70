//! The HTTP API (version 1). Handlers validate, talk to the store and the job runner, and
//! never run simulations on the async runtime (trajectories and game solving go to blocking
//! threads; jobs to the runner's rayon pool).

mod coalesce;
pub mod error;
mod handlers;
mod metrics;
pub mod pages;
pub mod query;

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;

use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{header, Method as HttpMethod};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::Router;
use subtle::ConstantTimeEq;

use crate::jobs::{JobRunner, RunnerConfig};
use crate::store::{Store, UnitEpisodes};
use error::ApiError;
use metrics::RequestCounts;

/// Request bodies larger than this are refused with 413.
pub const MAX_BODY_BYTES: usize = 1 << 20;

#[derive(Clone, Debug)]
pub struct ServerConfig {
    pub addr: SocketAddr,
    /// `sqlite://PATH` or `postgres://USER@HOST/DB`.
    pub database_url: String,
    /// The job runner of this process; `runs_jobs: false` serves the API only (workers
    /// elsewhere run the jobs).
    pub runner: RunnerConfig,
    /// Largest size the database may grow to (SQLite's max_page_count); a job that would
    /// grow it further fails, and the server and every earlier result stay.
    pub max_database_bytes: Option<u64>,
    /// Episodes per shard of the evaluations and study cells submitted here.
    pub unit_episodes: UnitEpisodes,
    /// When set, every route but /healthz needs `Authorization: Bearer <token>`.
    pub api_token: Option<String>,
    /// When set (with `api_token`), this token may read (GET) but not submit or cancel.
    pub read_token: Option<String>,
    /// Event streams open at once; beyond, `/v1/events` and `/v1/jobs/{id}/events` get 503.
    pub max_streams: usize,
}

impl ServerConfig {
    /// A server on `addr` over `database_url` with every other setting at its default.
    pub fn new(addr: SocketAddr, database_url: impl Into<String>) -> Self {
        ServerConfig {
            addr,
            database_url: database_url.into(),
            runner: RunnerConfig::default(),
            max_database_bytes: None,
            unit_episodes: UnitEpisodes::DEFAULT,
            api_token: None,
            read_token: None,
            max_streams: DEFAULT_MAX_STREAMS,
        }
    }
}

/// Default of [`ServerConfig::max_streams`]: a dashboard tab holds one or two.
pub const DEFAULT_MAX_STREAMS: usize = 4096;

/// How long a stopping server waits for its requests to finish before it stops serving them
/// (event streams end at once; a slow download is cut).
pub const SHUTDOWN_GRACE: std::time::Duration = std::time::Duration::from_secs(10);

/// The database URL for `--database`: `sqlite://PATH`, `sqlite:PATH`, a plain path (SQLite),
/// or `postgres://USER@HOST[:PORT]/DB`.
pub fn database_url(given: &str) -> Result<String, String> {
    if crate::store::Backend::of_url(given).is_some() {
        return Ok(given.to_string());
    }
    if let Some((scheme, _)) = given.split_once("://") {
        return Err(format!("unknown database scheme '{scheme}'; use sqlite://PATH or postgres://USER@HOST/DB"));
    }
    Ok(format!("sqlite://{given}"))
}

#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error("cannot open the database {url}: {source}")]
    Store { url: String, source: crate::store::StoreError },
    #[error("cannot start the job runner: {0}")]
    Jobs(#[from] crate::jobs::JobError),
    #[error("cannot listen on {addr}: {source}")]
    Bind { addr: SocketAddr, source: std::io::Error },
    #[error("server error: {0}")]
    Io(#[from] std::io::Error),
}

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
    get "/v1/studies/{id}/plot.svg" => handlers::plot_svg,
    get "/v1/studies/{id}/heatmap.svg" => handlers::heatmap_svg,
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

async fn count_requests(State(state): State<AppState>, request: Request, next: Next) -> Response {
    let method = request.method().as_str().to_string();
    let response = next.run(request).await;
    state.requests.count(&method, response.status().as_u16());
    response
}

/// Writes come from this server's own pages or from programs, never from another site's: a
/// write whose `Origin` is another origin, or that the browser marks `Sec-Fetch-Site:
/// cross-site` or `same-site`, is refused (403), and an API write with a body must say
/// `Content-Type: application/json` (415), which a page of another origin cannot send without
/// asking first (CORS preflight, which this server never grants). Callers that send neither
/// header (curl, scripts) are unaffected. Checked before the token: so even a server without
/// one takes no writes from other sites.
async fn same_origin_writes(request: Request, next: Next) -> Response {
    if matches!(*request.method(), HttpMethod::GET | HttpMethod::HEAD | HttpMethod::OPTIONS) {
        return next.run(request).await;
    }
    let headers = request.headers();
    if let Some(site) = headers.get("sec-fetch-site") {
        if !matches!(site.to_str(), Ok("same-origin" | "none")) {
            return ApiError::forbidden("writes from another site are refused (Sec-Fetch-Site)").into_response();
        }
    }
    if let Some(origin) = headers.get(header::ORIGIN) {
        let host = headers.get(header::HOST).and_then(|h| h.to_str().ok());
        if !origin.to_str().is_ok_and(|o| host.is_some_and(|h| same_origin(o, h))) {
            return ApiError::forbidden("writes from another origin are refused (Origin is not this server)")
                .into_response();
        }
    }
    let has_body = headers.get(header::CONTENT_LENGTH).is_some_and(|n| n.as_bytes() != b"0")
        || headers.contains_key(header::TRANSFER_ENCODING);
    if has_body && !pages::is_page(request.uri().path()) && !is_json(headers.get(header::CONTENT_TYPE)) {
        return ApiError::unsupported_media_type("a request body must be JSON: send Content-Type: application/json")
            .into_response();
    }
    next.run(request).await
}

/// Whether an `Origin` (`scheme://host[:port]`) names the host a request was sent to.
fn same_origin(origin: &str, host: &str) -> bool {
    let Some((scheme, authority)) = origin.split_once("://") else { return false };
    let default_port = match scheme {
        "http" => ":80",
        "https" => ":443",
        _ => return false,
    };
    let authority = authority.strip_suffix(default_port).unwrap_or(authority);
    let host = host.strip_suffix(default_port).unwrap_or(host);
    authority.eq_ignore_ascii_case(host)
}

/// Whether a Content-Type is JSON (`application/json`, with parameters such as a charset).
fn is_json(content_type: Option<&axum::http::HeaderValue>) -> bool {
    let Some(value) = content_type.and_then(|v| v.to_str().ok()) else { return false };
    let essence = value.split(';').next().unwrap_or("").trim();
    essence.eq_ignore_ascii_case("application/json")
}

/// The bearer token of a request (the scheme is case-insensitive, RFC 7235).
fn bearer(request: &Request) -> Option<&str> {
    let value = request.headers().get(header::AUTHORIZATION)?.to_str().ok()?;
    let (scheme, token) = value.trim().split_once(' ')?;
    scheme.eq_ignore_ascii_case("bearer").then(|| token.trim())
}

/// Constant time in the content (only a length mismatch returns early).
fn same_token(presented: &str, token: &str) -> bool {
    presented.as_bytes().ct_eq(token.as_bytes()).into()
}

impl SharedState {
    /// Whether `token` may read: the API token or the read token.
    fn reads_with(&self, token: &str) -> bool {
        let matches = |t: &Option<Arc<str>>| t.as_deref().is_some_and(|t| same_token(token, t));
        self.api_token.is_none() || matches(&self.api_token) || matches(&self.read_token)
    }
}

/// Bearer tokens guard every route but /healthz and the sign-in page. Pages and other reads
/// also take the token from the cookie the sign-in page sets; writes never do, so a page of
/// another site cannot make a signed-in browser submit or cancel.
async fn authorize(State(state): State<AppState>, request: Request, next: Next) -> Response {
    let Some(api_token) = &state.api_token else {
        return next.run(request).await;
    };
    let path = request.uri().path();
    if path == "/healthz" || pages::is_public_page(path) {
        return next.run(request).await;
    }
    let reading = matches!(*request.method(), HttpMethod::GET | HttpMethod::HEAD);
    let cookie = if reading { pages::cookie_token(request.headers()) } else { None };
    let presented = bearer(&request).or(cookie.as_deref()).unwrap_or("");
    if same_token(presented, api_token) {
        return next.run(request).await;
    }
    if let Some(read_token) = &state.read_token {
        if same_token(presented, read_token) {
            if reading {
                return next.run(request).await;
            }
            return ApiError::forbidden("the read token can only read; submitting and cancelling need PEGQ_API_TOKEN")
                .into_response();
        }
    }
    if reading && pages::is_page(path) {
        let here = request.uri().path_and_query().map_or(path, |p| p.as_str());
        let target = format!("/ui/login?next={}", percent_encode(here));
        return axum::response::Redirect::to(&target).into_response();
    }
    ApiError::unauthorized().into_response()
}

/// A URL query value: everything but unreserved characters percent-encoded.
fn percent_encode(text: &str) -> String {
    text.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' | b'/' => (b as char).to_string(),
            _ => format!("%{b:02X}"),
        })
        .collect()
}

/// A running server.
pub struct Server {
    pub addr: SocketAddr,
    router: Router,
    listener: tokio::net::TcpListener,
    runner: JobRunner,
    /// Turned true when the server starts stopping: event streams end on it.
    stopping: tokio::sync::watch::Sender<bool>,
}

impl Server {
    /// Bind, open the store, and start the job runner (resuming interrupted jobs). Binding
    /// comes first, so a port in use leaves no database behind.
    pub async fn start(config: &ServerConfig) -> Result<Server, ServerError> {
        let listener = tokio::net::TcpListener::bind(config.addr)
            .await
            .map_err(|source| ServerError::Bind { addr: config.addr, source })?;
        let opened = |patience| async move {
            Store::open_waiting(&config.database_url, config.max_database_bytes, patience)
                .await
                .map_err(|source| ServerError::Store { url: crate::store::redacted(&config.database_url), source })
                .map(|store| store.with_unit_episodes(config.unit_episodes))
        };
        // Jobs wait out a busy moment; requests answer 503 promptly when the database is down.
        let store = opened(crate::store::JOB_PATIENCE).await?;
        let requests_store = opened(crate::store::REQUEST_PATIENCE).await?;
        let runner =
            JobRunner::start(store.clone(), config.runner.clone()).await?.answering_through(requests_store.clone());
        let addr = listener.local_addr()?;
        if config.api_token.is_none() && !addr.ip().is_loopback() {
            tracing::warn!(%addr, "PEGQ_API_TOKEN is not set but the server listens beyond loopback: anyone who can reach it can submit jobs");
        }
        let (stopping, stopping_seen) = tokio::sync::watch::channel(false);
        let events = handlers::EventHub::start(requests_store.clone(), config.max_streams, stopping_seen);
        let state = AppState(Arc::new(SharedState {
            store: requests_store,
            runner: runner.clone(),
            requests: RequestCounts::default(),
            events,
            job_reads: coalesce::CoalescedReads::default(),
            api_token: config.api_token.as_deref().map(Arc::from),
            read_token: config.read_token.as_deref().map(Arc::from),
        }));
        Ok(Server { addr, router: router(state), listener, runner, stopping })
    }

    /// Serve until `shutdown` resolves; then end the event streams, finish in-flight requests
    /// (for at most [`SHUTDOWN_GRACE`]), checkpoint and requeue running jobs, and return.
    pub async fn run(self, shutdown: impl Future<Output = ()> + Send + 'static) -> Result<(), ServerError> {
        let Server { listener, router, runner, stopping, .. } = self;
        let (stopped_tx, mut stopped_rx) = tokio::sync::watch::channel(false);
        let signal = async move {
            shutdown.await;
            let _ = stopping.send(true);
            let _ = stopped_tx.send(true);
        };
        let serving =
            std::future::IntoFuture::into_future(axum::serve(listener, router).with_graceful_shutdown(signal));
        tokio::pin!(serving);
        let grace = async move {
            let _ = stopped_rx.wait_for(|&stopped| stopped).await;
            tokio::time::sleep(SHUTDOWN_GRACE).await;
        };
        tokio::select! {
            served = &mut serving => served?,
            _ = grace => tracing::warn!(grace = ?SHUTDOWN_GRACE, "requests still open after the grace period: stopping anyway"),
        }
        tracing::info!("stopping: checkpointing running jobs");
        runner.shutdown().await;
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
