//! The SQLite backend: the embedded default of one machine (`sqlite://PATH`). Migrations in
//! `migrations/sqlite/`.

use std::str::FromStr;
use std::time::Duration;

use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};

use super::sql::{Dialect, Notice};
use super::StoreError;

/// Timestamps are stored as RFC 3339 text already.
fn timestamp_text(column: &str) -> String {
    column.to_string()
}

fn array_contains(column: &str, param: &str) -> String {
    format!("EXISTS (SELECT 1 FROM json_each({column}) WHERE value = {param})")
}

fn later(seconds: &str) -> String {
    format!("strftime('%Y-%m-%dT%H:%M:%fZ', 'now', {seconds} || ' seconds')")
}

/// A write transaction locks the whole database: nothing to skip.
fn skip_locked(_of: &str) -> String {
    String::new()
}

pub(super) static DIALECT: Dialect = Dialect {
    now: "strftime('%Y-%m-%dT%H:%M:%fZ', 'now')",
    timestamp_text,
    greatest: "MAX",
    skip_locked,
    array_contains,
    later,
    // SQLite looks a numbered parameter's name up by a linear scan, so thousands of `$n` in one
    // statement cost quadratic time: bulk inserts bind by position (`?`).
    bulk_binds_by_position: true,
};

/// Nothing to take: a submission's insert takes SQLite's one write lock first, so submissions
/// are already serialized.
pub(super) fn serialize_submissions() -> Result<(), StoreError> {
    Ok(())
}

/// One process shares an SQLite file: it wakes its own dispatcher in-process, so no notice
/// goes anywhere.
pub(super) fn notify(_notice: Notice) -> Result<(), StoreError> {
    Ok(())
}

/// Whether the database file opens and answers (never creating it, never migrating).
pub(super) async fn ping(url: &str) -> Result<(), StoreError> {
    let options = SqliteConnectOptions::from_str(url)?.create_if_missing(false).read_only(true);
    let mut conn = <sqlx::SqliteConnection as sqlx::Connection>::connect_with(&options).await?;
    sqlx::query("SELECT 1").execute(&mut conn).await?;
    Ok(sqlx::Connection::close(conn).await?)
}

/// Open (creating if needed) and migrate; `max_bytes` caps the size the file may grow to.
pub(super) async fn open(
    url: &str,
    max_bytes: Option<u64>,
    patience: Duration,
) -> Result<sqlx::SqlitePool, StoreError> {
    let mut options = SqliteConnectOptions::from_str(url)?
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Normal)
        .busy_timeout(Duration::from_secs(10))
        .foreign_keys(true);
    if let Some(bytes) = max_bytes {
        // SQLite's default page size; the cap is per connection, so every one sets it.
        options = options.pragma("max_page_count", (bytes / 4096).max(1).to_string());
    }
    let pool = SqlitePoolOptions::new().max_connections(8).acquire_timeout(patience).connect_with(options).await?;
    sqlx::migrate!("./migrations/sqlite").run(&pool).await?;
    Ok(pool)
}
