//! Start-up (bind, open the store twice, start the runner and the event hub) and shutdown
//! (end the streams, finish in-flight requests for at most SHUTDOWN_GRACE, checkpoint jobs).

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;

use axum::Router;

use super::metrics::RequestCounts;
use super::{coalesce, handlers, router, AppState, ServerConfig, SharedState, SHUTDOWN_GRACE};
use crate::jobs::JobRunner;
use crate::store::Store;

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
            session: super::pages::new_session(),
            allowed_hosts: config.allowed_hosts.clone(),
            bound: addr,
            downloads: Arc::new(tokio::sync::Semaphore::new(config.max_downloads)),
            max_downloads: config.max_downloads,
            max_policy_bytes: config.max_policy_bytes,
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
