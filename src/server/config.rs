//! What a server is started with: its address, database, tokens, limits and the runner's
//! settings.

use std::net::SocketAddr;

use crate::jobs::RunnerConfig;
use crate::store::UnitEpisodes;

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
    /// Host names answered besides the loopback ones and the bound address (421 otherwise).
    pub allowed_hosts: super::hosts::AllowedHosts,
    /// CSV downloads streaming at once; beyond, 503 before the first byte.
    pub max_downloads: usize,
    /// Largest ONNX model a policy upload may hold; a larger one gets 422 (413 for a body
    /// beyond its base64).
    pub max_policy_bytes: usize,
}

/// Default of [`ServerConfig::max_downloads`]: each reads the database a chunk at a time, and
/// the pools hold 8 (SQLite) and 16 (PostgreSQL) connections for every request.
pub const DEFAULT_MAX_DOWNLOADS: usize = 4;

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
            allowed_hosts: Default::default(),
            max_downloads: DEFAULT_MAX_DOWNLOADS,
            max_policy_bytes: crate::domain::policy::DEFAULT_MAX_POLICY_BYTES,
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
