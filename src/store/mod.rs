//! The SQLite result store: jobs, weight vectors, training logs, evaluations, per-episode
//! outcomes and studies. The only code that speaks SQL, split by resource.
//!
//! Queries are checked at run time (no database is needed to build); the schema lives in
//! `migrations/` and is applied on open. Job specs and evaluation parameters are stored as
//! typed JSON: a row that does not decode is a [`StoreError::Corrupt`], never a params error.

mod evaluations;
mod jobs;
mod studies;
mod training;

use std::str::FromStr;
use std::time::Duration;

use sqlx::query_builder::Separated;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{QueryBuilder, Sqlite, SqliteConnection, SqlitePool};

pub use evaluations::{EpisodeFilter, EvaluationFilter, EvaluationRecord, OutcomeCounts};
pub use jobs::{CancelOutcome, Job, JobFilter};
pub use studies::{StudyCellRecord, StudyRecord};
pub use training::{NewWeights, WeightsRecord};

use crate::domain::JobId;

/// The current time as stored: RFC 3339 in UTC with milliseconds.
const NOW: &str = "strftime('%Y-%m-%dT%H:%M:%fZ', 'now')";

/// SQLite's limit on bound parameters per statement is 32766; stay well below it.
const ROWS_PER_INSERT: usize = 1_000;

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("database error: {0}")]
    Database(#[from] sqlx::Error),
    #[error("migration failed: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("stored JSON is invalid: {0}")]
    Json(#[from] serde_json::Error),
    #[error("stored value is invalid: {0}")]
    Corrupt(String),
}

fn parse<T: FromStr<Err = String>>(s: &str) -> Result<T, StoreError> {
    s.parse().map_err(StoreError::Corrupt)
}

/// Decode a typed JSON column, naming the row when it does not decode.
fn typed_json<T: serde::de::DeserializeOwned>(
    row: &sqlx::sqlite::SqliteRow,
    column: &str,
    what: impl std::fmt::Display,
) -> Result<T, StoreError> {
    use sqlx::Row;
    row.try_get::<sqlx::types::Json<T>, _>(column)
        .map(|j| j.0)
        .map_err(|e| StoreError::Corrupt(format!("{what}: column {column}: {e}")))
}

/// Insert `rows` in multi-row statements of at most [`ROWS_PER_INSERT`] rows each.
async fn insert_rows<T>(
    conn: &mut SqliteConnection,
    head: &'static str,
    rows: &[T],
    bind: impl Fn(&mut Separated<'_, '_, Sqlite, &'static str>, &T),
) -> Result<(), StoreError> {
    for chunk in rows.chunks(ROWS_PER_INSERT) {
        let mut q = QueryBuilder::<Sqlite>::new(head);
        q.push_values(chunk, |mut b, row| bind(&mut b, row));
        q.build().execute(&mut *conn).await?;
    }
    Ok(())
}

/// Mark a job succeeded with `done` units of work, which is then also its total (a training
/// run may end past its configured episodes).
async fn mark_succeeded(conn: &mut SqliteConnection, job_id: JobId, done: u64) -> Result<(), StoreError> {
    sqlx::query(&format!(
        "UPDATE jobs SET status = 'succeeded', progress_done = ?1, progress_total = ?1, finished_at = {NOW} WHERE id = ?2"
    ))
    .bind(done as i64)
    .bind(job_id.0)
    .execute(conn)
    .await?;
    Ok(())
}

/// Set a running job's progress (never backwards).
async fn set_progress(conn: &mut SqliteConnection, job_id: JobId, done: u64) -> Result<(), StoreError> {
    sqlx::query("UPDATE jobs SET progress_done = MAX(progress_done, ?1) WHERE id = ?2")
        .bind(done as i64)
        .bind(job_id.0)
        .execute(conn)
        .await?;
    Ok(())
}

#[derive(Clone, Debug)]
pub struct Store {
    pool: SqlitePool,
}

impl Store {
    /// Open (creating if needed) the database at `url` (`sqlite://PATH`) and migrate it.
    /// `max_bytes` caps the size it may grow to.
    pub async fn open(url: &str, max_bytes: Option<u64>) -> Result<Store, StoreError> {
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
        let pool = SqlitePoolOptions::new().max_connections(8).connect_with(options).await?;
        sqlx::migrate!("./migrations").run(&pool).await?;
        Ok(Store { pool })
    }

    pub async fn ping(&self) -> Result<(), StoreError> {
        sqlx::query("SELECT 1").execute(&self.pool).await?;
        Ok(())
    }
}
