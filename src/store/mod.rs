//! The result store: jobs, weight vectors, training logs, evaluations, per-episode outcomes
//! and studies, on SQLite (one machine, embedded) or PostgreSQL (shared by many). The only code
//! that speaks SQL, split by resource; each query is written once for both backends (see
//! `db.rs`), and what differs lives in `sqlite.rs` and `postgres.rs`.
//!
//! Queries are checked at run time (no database is needed to build); each backend's schema
//! lives in `migrations/<backend>/` and is applied on open. Job specs and evaluation parameters are stored as
//! typed JSON: a row that does not decode is a [`StoreError::Corrupt`], never a params error.

mod db;
mod evaluations;
mod job_row;
mod jobs;
mod leases;
mod paired;
mod policies;
mod postgres;
mod sql;
mod sqlite;
mod studies;
mod training;
mod units;
mod writes;

pub use evaluations::{EpisodeFilter, EvaluationFilter, EvaluationRecord, OutcomeCounts};
pub use job_row::Job;
pub use jobs::{Admission, CancelOutcome, JobFilter, JobState, Submitted};
pub use leases::{HeldLease, WorkerInfo, WorkerRecord};
pub use paired::OutcomePair;
pub use policies::{NewPolicy, PolicyInsert, PolicyRecord, PolicySummary};
pub use studies::{StudyCellRecord, StudyRecord};
pub use training::{NewWeights, WeightsHead, WeightsRecord};
pub use units::{Unit, UnitEpisodes, UnitPart, UnitState, UNIT_EPISODES};
pub use writes::Lease;

use std::time::Duration;

use db::Db;

use crate::domain::JobId;

/// How long a job's store operation waits for a connection before it fails.
pub const JOB_PATIENCE: Duration = Duration::from_secs(30);

/// How long a request's store operation waits for a connection before the server answers 503.
pub const REQUEST_PATIENCE: Duration = Duration::from_secs(1);

/// Rows per multi-row insert: within SQLite's 32766 and PostgreSQL's 65535 bound parameters.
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
    #[error("{0}")]
    Unsupported(String),
    /// A write that would store NaN or an infinity (which PostgreSQL's JSON turns into null
    /// and no reader takes back): refused whole, so nothing of it is stored.
    #[error("refused to store a number that is not finite: {0}")]
    NotFinite(String),
    #[error("job {0}: this worker's lease expired and another worker holds the job now")]
    LeaseLost(JobId),
}

impl StoreError {
    /// Whether the database did not answer (down, unreachable, or no connection free in
    /// time), rather than answering with an error: worth trying again later.
    pub fn is_unavailable(&self) -> bool {
        matches!(
            self,
            StoreError::Database(
                sqlx::Error::PoolTimedOut | sqlx::Error::PoolClosed | sqlx::Error::Io(_) | sqlx::Error::Tls(_)
            )
        )
    }
}

/// Which database a URL names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    Sqlite,
    Postgres,
}

impl Backend {
    pub fn of_url(url: &str) -> Option<Backend> {
        if url.starts_with("sqlite:") {
            Some(Backend::Sqlite)
        } else if url.starts_with("postgres://") || url.starts_with("postgresql://") {
            Some(Backend::Postgres)
        } else {
            None
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Backend::Sqlite => "sqlite",
            Backend::Postgres => "postgres",
        }
    }
}

/// The store over one of its backends.
#[derive(Clone, Debug)]
pub struct Store {
    db: Db,
    /// Shard size of the jobs this store queues.
    unit_episodes: UnitEpisodes,
}

impl Store {
    /// Open the database at `url` (`sqlite://PATH`, created if missing, or
    /// `postgres://USER@HOST/DB`, which must exist) and migrate it. `max_bytes` caps the size
    /// a SQLite file may grow to; PostgreSQL's space is its administrator's to bound.
    pub async fn open(url: &str, max_bytes: Option<u64>) -> Result<Store, StoreError> {
        Self::open_waiting(url, max_bytes, JOB_PATIENCE).await
    }

    /// Whether the database at `url` answers: connect and `SELECT 1`, creating and migrating
    /// nothing (a healthcheck).
    pub async fn ping_url(url: &str) -> Result<(), StoreError> {
        match Backend::of_url(url) {
            Some(Backend::Sqlite) => sqlite::ping(url).await,
            Some(Backend::Postgres) => postgres::ping(url).await,
            None => Err(StoreError::Unsupported(format!("'{}' is neither sqlite:// nor postgres://", redacted(url)))),
        }
    }

    /// Like [`Store::open`], with operations that fail ([`StoreError::is_unavailable`]) after waiting
    /// `patience` for a connection: short for answering requests, so a database that is down
    /// gets a prompt 503; long for running jobs, so a busy moment fails none of them.
    pub async fn open_waiting(url: &str, max_bytes: Option<u64>, patience: Duration) -> Result<Store, StoreError> {
        let db = match Backend::of_url(url) {
            Some(Backend::Sqlite) => Db::Sqlite(sqlite::open(url, max_bytes, patience).await?),
            Some(Backend::Postgres) if max_bytes.is_some() => {
                return Err(StoreError::Unsupported(
                    "a database size cap (--max-database-mib) applies to SQLite only".into(),
                ))
            }
            Some(Backend::Postgres) => Db::Postgres(postgres::open(url, patience).await?),
            None => {
                return Err(StoreError::Unsupported(format!(
                    "'{}' is neither sqlite:// nor postgres://",
                    redacted(url)
                )))
            }
        };
        Ok(Store { db, unit_episodes: UnitEpisodes::DEFAULT })
    }

    /// Split the jobs queued from now on into shards of `size` episodes (jobs already queued
    /// keep theirs: every process reads a job's units from the database).
    pub fn with_unit_episodes(mut self, size: UnitEpisodes) -> Store {
        self.unit_episodes = size;
        self
    }

    pub fn backend(&self) -> Backend {
        match self.db {
            Db::Sqlite(_) => Backend::Sqlite,
            Db::Postgres(_) => Backend::Postgres,
        }
    }

    pub async fn ping(&self) -> Result<(), StoreError> {
        self.db.execute("SELECT 1", Vec::new()).await?;
        Ok(())
    }
}

/// A database URL fit to print: the password of `scheme://user:password@host/...` replaced by
/// `***` (log lines and error messages never show it).
pub fn redacted(url: &str) -> String {
    let Some((scheme, rest)) = url.split_once("://") else { return url.to_string() };
    let authority_end = rest.find(['/', '?']).unwrap_or(rest.len());
    let (authority, tail) = rest.split_at(authority_end);
    match authority.rsplit_once('@') {
        Some((userinfo, host)) => match userinfo.split_once(':') {
            Some((user, _password)) => format!("{scheme}://{user}:***@{host}{tail}"),
            None => url.to_string(),
        },
        None => url.to_string(),
    }
}

#[cfg(test)]
mod redaction_tests {
    use super::redacted;

    #[test]
    fn passwords_never_print() {
        assert_eq!(redacted("postgres://pegq:s3cret@db:5432/pegq"), "postgres://pegq:***@db:5432/pegq");
        assert_eq!(redacted("postgres://a:b:c@db/x?sslmode=disable"), "postgres://a:***@db/x?sslmode=disable");
        assert_eq!(redacted("postgres://pegq@db/pegq"), "postgres://pegq@db/pegq");
        assert_eq!(redacted("sqlite:///data/pegq.db"), "sqlite:///data/pegq.db");
        assert_eq!(redacted("pegq.db"), "pegq.db");
    }
}
