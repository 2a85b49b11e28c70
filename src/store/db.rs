//! One way to run SQL on either backend. The store's queries are written once, with `$n`
//! placeholders (which both SQLite and PostgreSQL read by number), over [`Arg`] values; what
//! differs between the backends (the current time, timestamps as text, `GREATEST`, row locks,
//! JSON containment) comes from each backend's [`Dialect`], in `sqlite.rs` and `postgres.rs`.

use serde_json::Value;
use sqlx::postgres::PgRow;
use sqlx::sqlite::SqliteRow;
use sqlx::types::Json;
use sqlx::{PgPool, Postgres, Sqlite, SqlitePool};

pub(super) use super::sql::{args, position, Arg, Dialect, Notice, Sql};
use super::StoreError;

/// Decodes from a column of either backend.
pub(super) trait Field: Sized {
    fn from_sqlite(row: &SqliteRow, column: &str) -> Result<Self, sqlx::Error>;
    fn from_postgres(row: &PgRow, column: &str) -> Result<Self, sqlx::Error>;
}

impl<T> Field for T
where
    T: for<'r> sqlx::Decode<'r, Sqlite>
        + sqlx::Type<Sqlite>
        + for<'r> sqlx::Decode<'r, Postgres>
        + sqlx::Type<Postgres>,
{
    fn from_sqlite(row: &SqliteRow, column: &str) -> Result<Self, sqlx::Error> {
        sqlx::Row::try_get(row, column)
    }
    fn from_postgres(row: &PgRow, column: &str) -> Result<Self, sqlx::Error> {
        sqlx::Row::try_get(row, column)
    }
}

/// A result row of either backend.
pub(super) enum DbRow {
    Sqlite(SqliteRow),
    Postgres(PgRow),
}

impl DbRow {
    pub fn get<T: Field>(&self, column: &str) -> Result<T, StoreError> {
        Ok(match self {
            DbRow::Sqlite(r) => T::from_sqlite(r, column)?,
            DbRow::Postgres(r) => T::from_postgres(r, column)?,
        })
    }

    /// A non-negative integer column.
    pub fn count(&self, column: &str) -> Result<u64, StoreError> {
        let v: i64 = self.get(column)?;
        u64::try_from(v).map_err(|_| StoreError::Corrupt(format!("column {column} holds {v}, below 0")))
    }

    /// A typed JSON column, naming the row when it does not decode.
    pub fn json<T: serde::de::DeserializeOwned + 'static>(
        &self,
        column: &str,
        what: impl std::fmt::Display,
    ) -> Result<T, StoreError> {
        self.get::<Json<T>>(column)
            .map(|j| j.0)
            .map_err(|e| StoreError::Corrupt(format!("{what}: column {column}: {e}")))
    }

    /// A nullable JSON column.
    pub fn json_opt(&self, column: &str) -> Result<Option<Value>, StoreError> {
        Ok(self.get::<Option<Json<Value>>>(column)?.map(|j| j.0))
    }

    /// A text column that parses into `T`.
    pub fn parsed<T: std::str::FromStr<Err = String>>(&self, column: &str) -> Result<T, StoreError> {
        self.get::<String>(column)?.parse().map_err(StoreError::Corrupt)
    }
}

/// Binds `args` to a query of one backend (the body is the same for both).
macro_rules! bind_all {
    ($query:expr, $args:expr) => {{
        let mut q = $query;
        for arg in $args {
            q = match arg {
                Arg::Int(v) => q.bind(v),
                Arg::Real(v) => q.bind(v),
                Arg::Str(v) => q.bind(v),
                Arg::Text(v) => q.bind(v),
                Arg::Bool(v) => q.bind(v),
                Arg::Json(v) => q.bind(v.map(Json)),
                Arg::Bytes(v) => q.bind(v),
            };
        }
        q
    }};
}

/// A connection pool of either backend.
#[derive(Clone, Debug)]
pub(super) enum Db {
    Sqlite(SqlitePool),
    Postgres(PgPool),
}

/// A transaction of either backend.
pub(super) enum Tx {
    Sqlite(sqlx::Transaction<'static, Sqlite>),
    Postgres(sqlx::Transaction<'static, Postgres>),
}

/// Run `$body` with `$conn` bound to the executor of whichever backend `$on` holds.
macro_rules! on_backend {
    ($on:expr, $sqlite:path, $postgres:path, |$conn:ident| $body:expr) => {
        match $on {
            $sqlite($conn) => $body,
            $postgres($conn) => $body,
        }
    };
}

impl Db {
    pub fn dialect(&self) -> &'static Dialect {
        match self {
            Db::Sqlite(_) => &super::sqlite::DIALECT,
            Db::Postgres(_) => &super::postgres::DIALECT,
        }
    }

    pub async fn begin(&self) -> Result<Tx, StoreError> {
        Ok(match self {
            Db::Sqlite(pool) => Tx::Sqlite(pool.begin().await?),
            Db::Postgres(pool) => Tx::Postgres(pool.begin().await?),
        })
    }

    /// Rows affected.
    pub async fn execute(&self, sql: &str, args: Vec<Arg>) -> Result<u64, StoreError> {
        Ok(on_backend!(self, Db::Sqlite, Db::Postgres, |pool| bind_all!(sqlx::query(sql), args)
            .execute(pool)
            .await?
            .rows_affected()))
    }

    pub async fn fetch_all(&self, sql: &str, args: Vec<Arg>) -> Result<Vec<DbRow>, StoreError> {
        Ok(match self {
            Db::Sqlite(pool) => {
                bind_all!(sqlx::query(sql), args).fetch_all(pool).await?.into_iter().map(DbRow::Sqlite).collect()
            }
            Db::Postgres(pool) => {
                bind_all!(sqlx::query(sql), args).fetch_all(pool).await?.into_iter().map(DbRow::Postgres).collect()
            }
        })
    }

    pub async fn fetch_optional(&self, sql: &str, args: Vec<Arg>) -> Result<Option<DbRow>, StoreError> {
        Ok(match self {
            Db::Sqlite(pool) => bind_all!(sqlx::query(sql), args).fetch_optional(pool).await?.map(DbRow::Sqlite),
            Db::Postgres(pool) => bind_all!(sqlx::query(sql), args).fetch_optional(pool).await?.map(DbRow::Postgres),
        })
    }

    pub async fn run(&self, sql: &Sql) -> Result<Vec<DbRow>, StoreError> {
        self.fetch_all(&sql.text, sql.args.clone()).await
    }

    /// Follow the other processes' [`Notice`]s for as long as this one runs: `on_job` when a
    /// job is queued, `on_cancel` with the id of a job whose cancel was requested. False on a
    /// backend that carries none (SQLite: one process, woken in-process).
    pub async fn listen(
        &self,
        on_job: impl Fn() + Send + 'static,
        on_cancel: impl Fn(crate::domain::JobId) + Send + 'static,
    ) -> Result<bool, StoreError> {
        match self {
            Db::Sqlite(_) => Ok(false),
            Db::Postgres(pool) => {
                super::postgres::listen(pool, on_job, on_cancel).await?;
                Ok(true)
            }
        }
    }
}

impl Tx {
    pub fn dialect(&self) -> &'static Dialect {
        match self {
            Tx::Sqlite(_) => &super::sqlite::DIALECT,
            Tx::Postgres(_) => &super::postgres::DIALECT,
        }
    }

    /// Make this transaction the only submission in flight until it ends, so the queue bound
    /// it checks cannot be passed by a concurrent one.
    pub async fn serialize_submissions(&mut self) -> Result<(), StoreError> {
        match self {
            Tx::Sqlite(_) => super::sqlite::serialize_submissions(),
            Tx::Postgres(tx) => super::postgres::serialize_submissions(tx).await,
        }
    }

    /// Send `notice` to the other processes when this transaction commits.
    pub async fn notify(&mut self, notice: Notice) -> Result<(), StoreError> {
        match self {
            Tx::Sqlite(_) => super::sqlite::notify(notice),
            Tx::Postgres(tx) => super::postgres::notify(tx, notice).await,
        }
    }

    pub async fn commit(self) -> Result<(), StoreError> {
        on_backend!(self, Tx::Sqlite, Tx::Postgres, |tx| tx.commit().await?);
        Ok(())
    }

    pub async fn execute(&mut self, sql: &str, args: Vec<Arg>) -> Result<u64, StoreError> {
        Ok(on_backend!(self, Tx::Sqlite, Tx::Postgres, |tx| bind_all!(sqlx::query(sql), args)
            .execute(&mut **tx)
            .await?
            .rows_affected()))
    }

    pub async fn fetch_optional(&mut self, sql: &str, args: Vec<Arg>) -> Result<Option<DbRow>, StoreError> {
        Ok(match self {
            Tx::Sqlite(tx) => bind_all!(sqlx::query(sql), args).fetch_optional(&mut **tx).await?.map(DbRow::Sqlite),
            Tx::Postgres(tx) => bind_all!(sqlx::query(sql), args).fetch_optional(&mut **tx).await?.map(DbRow::Postgres),
        })
    }

    /// The one row a statement returns (an `INSERT ... RETURNING id`, say).
    pub async fn fetch_one(&mut self, sql: &str, args: Vec<Arg>) -> Result<DbRow, StoreError> {
        self.fetch_optional(sql, args).await?.ok_or_else(|| StoreError::Corrupt(format!("no row from: {sql}")))
    }

    /// Insert `rows` into `columns` of `table`, `row` giving each row's values (one per
    /// column). PostgreSQL takes many rows by `COPY` (text format, 1.3 to 1.4 times the rows per
    /// second of multi-row inserts there); otherwise they go in multi-row `INSERT`s of at most
    /// `ROWS_PER_INSERT` rows each.
    pub async fn insert_rows<T>(
        &mut self,
        table: &str,
        columns: &[&str],
        rows: &[T],
        row: impl Fn(&T) -> Vec<Arg>,
    ) -> Result<(), StoreError> {
        let columns = columns.join(", ");
        if let Tx::Postgres(tx) = self {
            if rows.len() >= super::postgres::COPY_FROM_ROWS {
                return super::postgres::copy_rows(tx, table, &columns, rows, row).await;
            }
        }
        let positional = self.dialect().bulk_binds_by_position;
        for chunk in rows.chunks(super::ROWS_PER_INSERT) {
            let mut sql = Sql::new(format!("INSERT INTO {table} ({columns})"));
            sql.push(" VALUES ");
            for (i, r) in chunk.iter().enumerate() {
                sql.push(if i == 0 { "(" } else { ", (" });
                for (j, value) in row(r).into_iter().enumerate() {
                    if j > 0 {
                        sql.push(", ");
                    }
                    if positional {
                        sql.args.push(value);
                        sql.push("?");
                    } else {
                        sql.bind(value);
                    }
                }
                sql.push(")");
            }
            self.execute(&sql.text, sql.args).await?;
        }
        Ok(())
    }
}
