//! The PostgreSQL backend, shared by the processes of many machines
//! (`postgres://USER@HOST/DB`). Migrations in `migrations/postgres/`; native types (bigint,
//! timestamptz, jsonb, boolean).

use std::str::FromStr;
use std::time::Duration;

use sqlx::postgres::{PgConnectOptions, PgPoolOptions};

use super::db::{Db, Dialect};
use super::StoreError;

fn timestamp_text(column: &str) -> String {
    format!("to_char({column} AT TIME ZONE 'UTC', 'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"') AS {}", bare(column))
}

/// `j.created_at` -> `created_at`: the name a formatted column keeps.
fn bare(column: &str) -> &str {
    column.rsplit('.').next().unwrap_or(column)
}

fn array_contains(column: &str, param: &str) -> String {
    format!("{column} ? {param}")
}

fn later(seconds: &str) -> String {
    format!("now() + make_interval(secs => CAST({seconds} AS DOUBLE PRECISION))")
}

pub(super) static DIALECT: Dialect = Dialect {
    now: "now()",
    timestamp_text,
    greatest: "GREATEST",
    skip_locked: " FOR UPDATE SKIP LOCKED",
    array_contains,
    later,
};

/// Connect and migrate (the database must exist). A server-side `max_bytes` is not PostgreSQL's
/// to enforce per client: it is refused by the caller.
/// Whether the server accepts us and answers (never migrating).
pub(super) async fn ping(url: &str) -> Result<(), StoreError> {
    let options = PgConnectOptions::from_str(url)?.application_name("pegq healthcheck");
    let mut conn = <sqlx::PgConnection as sqlx::Connection>::connect_with(&options).await?;
    sqlx::query("SELECT 1").execute(&mut conn).await?;
    Ok(sqlx::Connection::close(conn).await?)
}

/// How long PostgreSQL lets one of our sessions sit idle inside a transaction before ending
/// it. Our transactions never wait on anything but their own statements, so only a process
/// that was frozen mid-transaction (SIGSTOP, a suspended machine) reaches it: its row locks
/// would otherwise keep every other worker from taking its jobs over (claims skip locked
/// rows) for as long as it stays frozen.
const IDLE_IN_TRANSACTION_TIMEOUT: &str = "10s";

pub(super) async fn open(url: &str, patience: Duration) -> Result<Db, StoreError> {
    let options = PgConnectOptions::from_str(url)?
        .application_name("pegq")
        .options([("idle_in_transaction_session_timeout", IDLE_IN_TRANSACTION_TIMEOUT)]);
    // One connection first: a server that is down or refuses us fails at once with its own
    // error, instead of the pool retrying until its acquire timeout.
    sqlx::Connection::close(<sqlx::PgConnection as sqlx::Connection>::connect_with(&options).await?).await?;
    let pool = PgPoolOptions::new().max_connections(16).acquire_timeout(patience).connect_with(options).await?;
    sqlx::migrate!("./migrations/postgres").run(&pool).await?;
    Ok(Db::Postgres(pool))
}

/// Stream `data`, rows of `COPY`'s text format, into `columns` (comma-separated) of `table`.
pub(super) async fn copy_in(
    tx: &mut sqlx::Transaction<'static, sqlx::Postgres>,
    table: &str,
    columns: &str,
    data: String,
) -> Result<(), StoreError> {
    let mut copy = tx.copy_in_raw(&format!("COPY {table} ({columns}) FROM STDIN")).await?;
    copy.send(data.into_bytes()).await?;
    copy.finish().await?;
    Ok(())
}

/// Channels of the notifications that wake workers: a job was queued; a job's cancel was
/// requested (the payload is its id).
pub(super) const JOBS_CHANNEL: &str = "pegq_jobs";
pub(super) const CANCEL_CHANNEL: &str = "pegq_cancel";

/// Follow both channels on a connection of its own, for as long as the process runs
/// (reconnecting after a dropped connection).
pub(super) async fn listen(
    pool: &sqlx::PgPool,
    on_job: impl Fn() + Send + 'static,
    on_cancel: impl Fn(crate::domain::JobId) + Send + 'static,
) -> Result<(), StoreError> {
    let mut listener = sqlx::postgres::PgListener::connect_with(pool).await?;
    listener.listen_all([JOBS_CHANNEL, CANCEL_CHANNEL]).await?;
    tokio::spawn(async move {
        loop {
            match listener.recv().await {
                Ok(n) if n.channel() == CANCEL_CHANNEL => {
                    if let Ok(id) = n.payload().parse() {
                        on_cancel(crate::domain::JobId(id));
                    }
                }
                Ok(_) => on_job(),
                Err(e) => {
                    tracing::warn!(error = %e, "lost the notification connection; reconnecting");
                    tokio::time::sleep(Duration::from_secs(1)).await;
                    // Work queued meanwhile is found by the dispatcher's periodic poll.
                    on_job();
                }
            }
        }
    });
    Ok(())
}
