//! The databases a test's servers share: a SQLite file in a temporary directory or a fresh
//! PostgreSQL database, dropped when the test ends.

use super::ServerProcess;

/// The database a test's servers share: a SQLite file or a fresh PostgreSQL database.
pub enum TestDb {
    Sqlite(tempfile::TempDir),
    Postgres(PgTestDb, tempfile::TempDir),
}

impl TestDb {
    pub fn sqlite() -> TestDb {
        TestDb::Sqlite(tempfile::tempdir().unwrap())
    }

    /// None where PostgreSQL is not there and not required (see [`PgTestDb::fresh`]).
    pub async fn postgres() -> Option<TestDb> {
        Some(TestDb::Postgres(PgTestDb::fresh().await?, tempfile::tempdir().unwrap()))
    }

    /// A query's one integer, on either backend.
    #[allow(dead_code)]
    pub async fn scalar(&self, sql: &str) -> i64 {
        use sqlx::Connection;
        match self {
            TestDb::Sqlite(dir) => {
                let url = format!("sqlite://{}", dir.path().join("pegq.db").display());
                let mut conn = sqlx::SqliteConnection::connect(&url).await.unwrap();
                sqlx::query_scalar(sql).fetch_one(&mut conn).await.unwrap()
            }
            TestDb::Postgres(pg, _) => pg.scalar(sql).await,
        }
    }

    /// Run a statement directly on the database (to plant what an older version stored).
    #[allow(dead_code)]
    pub async fn execute(&self, sql: &str) {
        use sqlx::Connection;
        match self {
            TestDb::Sqlite(dir) => {
                let url = format!("sqlite://{}", dir.path().join("pegq.db").display());
                let mut conn = sqlx::SqliteConnection::connect(&url).await.unwrap();
                sqlx::query(sql).execute(&mut conn).await.unwrap();
            }
            TestDb::Postgres(pg, _) => {
                let mut conn = sqlx::PgConnection::connect(&pg.url).await.unwrap();
                sqlx::query(sql).execute(&mut conn).await.unwrap();
            }
        }
    }

    /// Where the servers [`TestDb::start`] starts write their logs.
    pub fn log_path(&self) -> std::path::PathBuf {
        match self {
            TestDb::Sqlite(dir) => dir.path().join("pegq.log"),
            TestDb::Postgres(_, dir) => dir.path().join("server.log"),
        }
    }

    /// Start a server on this database.
    pub fn start(&self, args: &[&str], env: &[(&str, &str)]) -> ServerProcess {
        match self {
            TestDb::Sqlite(dir) => ServerProcess::start(&dir.path().join("pegq.db"), args, env),
            TestDb::Postgres(pg, dir) => ServerProcess::start_postgres(pg, &dir.path().join("server.log"), args, env),
        }
    }
}

/// A fresh PostgreSQL database on the server of `PEGQ_TEST_POSTGRES` (default: the local one),
/// dropped when the test ends.
pub struct PgTestDb {
    pub url: String,
    admin: String,
    name: String,
}

const DEFAULT_TEST_POSTGRES: &str = "postgres://postgres@127.0.0.1:5432/postgres";

impl PgTestDb {
    /// A new database, or None (with a notice) where no PostgreSQL server answers and
    /// `PEGQ_REQUIRE_POSTGRES=1` (set by `.ci/run`) does not demand one.
    pub async fn fresh() -> Option<PgTestDb> {
        use sqlx::Connection;
        static COUNTER: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let admin = std::env::var("PEGQ_TEST_POSTGRES").unwrap_or_else(|_| DEFAULT_TEST_POSTGRES.into());
        let mut conn = match sqlx::PgConnection::connect(&admin).await {
            Ok(conn) => conn,
            Err(e) => {
                assert!(
                    std::env::var("PEGQ_REQUIRE_POSTGRES").as_deref() != Ok("1"),
                    "PEGQ_REQUIRE_POSTGRES=1 but PostgreSQL at {admin} does not answer: {e}"
                );
                eprintln!("SKIPPED: no PostgreSQL at {admin} ({e}); set PEGQ_TEST_POSTGRES to test against one");
                return None;
            }
        };
        let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let name = format!("pegq_test_{}_{n}", std::process::id());
        sqlx::query(&format!("DROP DATABASE IF EXISTS {name}")).execute(&mut conn).await.unwrap();
        sqlx::query(&format!("CREATE DATABASE {name}")).execute(&mut conn).await.unwrap();
        conn.close().await.unwrap();
        let (base, _) = admin.rsplit_once('/').expect("a database URL ends in /DB");
        Some(PgTestDb { url: format!("{base}/{name}"), admin, name })
    }

    /// Rows of a table (to check that nothing was lost or stored twice).
    pub async fn count(&self, table: &str) -> i64 {
        self.scalar(&format!("SELECT COUNT(*) FROM {table}")).await
    }

    /// A query's one bigint.
    pub async fn scalar(&self, sql: &str) -> i64 {
        use sqlx::Connection;
        let mut conn = sqlx::PgConnection::connect(&self.url).await.unwrap();
        sqlx::query_scalar(sql).fetch_one(&mut conn).await.unwrap()
    }
}

impl Drop for PgTestDb {
    fn drop(&mut self) {
        let (admin, name) = (self.admin.clone(), self.name.clone());
        // Drop runs outside any runtime the test may still be in: a thread with its own.
        let _ = std::thread::spawn(move || {
            tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap().block_on(async {
                use sqlx::Connection;
                if let Ok(mut conn) = sqlx::PgConnection::connect(&admin).await {
                    let _ =
                        sqlx::query(&format!("DROP DATABASE IF EXISTS {name} WITH (FORCE)")).execute(&mut conn).await;
                }
            })
        })
        .join();
    }
}
