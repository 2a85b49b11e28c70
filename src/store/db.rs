//! One way to run SQL on either backend. The store's queries are written once, with `$n`
//! placeholders (which both SQLite and PostgreSQL read by number), over [`Arg`] values; what
//! differs between the backends (the current time, timestamps as text, `GREATEST`, row locks,
//! JSON containment) comes from each backend's [`Dialect`], in `sqlite.rs` and `postgres.rs`.

use serde_json::Value;
use sqlx::postgres::PgRow;
use sqlx::sqlite::SqliteRow;
use sqlx::types::Json;
use sqlx::{PgPool, Postgres, Sqlite, SqlitePool};

use super::StoreError;

/// What differs in the SQL of the two backends.
pub(super) struct Dialect {
    /// The current time, as a timestamp column's value.
    pub now: &'static str,
    /// A timestamp column read back as RFC 3339 text in UTC with milliseconds.
    pub timestamp_text: fn(&str) -> String,
    /// The larger of two values (a scalar function).
    pub greatest: &'static str,
    /// Appended to the subquery that picks a row to claim: skip rows other transactions hold.
    pub skip_locked: &'static str,
    /// Whether a JSON array column holds a string parameter.
    pub array_contains: fn(column: &str, param: &str) -> String,
    /// The time a number of seconds (a parameter) from now, as a timestamp column's value.
    pub later: fn(seconds_param: &str) -> String,
}

/// A bound value.
#[derive(Clone, Debug)]
pub(super) enum Arg {
    Int(Option<i64>),
    Real(Option<f64>),
    Str(&'static str),
    Text(Option<String>),
    Bool(bool),
    Json(Option<Value>),
}

/// Ids bind as their integers.
impl From<crate::domain::UnitId> for Arg {
    fn from(id: crate::domain::UnitId) -> Self {
        Arg::from(id.0)
    }
}

impl From<crate::domain::WorkerId> for Arg {
    fn from(id: crate::domain::WorkerId) -> Self {
        Arg::from(id.0)
    }
}

impl From<i64> for Arg {
    fn from(v: i64) -> Self {
        Arg::Int(Some(v))
    }
}
impl From<Option<i64>> for Arg {
    fn from(v: Option<i64>) -> Self {
        Arg::Int(v)
    }
}
impl From<f64> for Arg {
    fn from(v: f64) -> Self {
        Arg::Real(Some(v))
    }
}
impl From<Option<f64>> for Arg {
    fn from(v: Option<f64>) -> Self {
        Arg::Real(v)
    }
}
impl From<&'static str> for Arg {
    fn from(v: &'static str) -> Self {
        Arg::Str(v)
    }
}
impl From<String> for Arg {
    fn from(v: String) -> Self {
        Arg::Text(Some(v))
    }
}
impl From<Option<String>> for Arg {
    fn from(v: Option<String>) -> Self {
        Arg::Text(v)
    }
}
impl From<bool> for Arg {
    fn from(v: bool) -> Self {
        Arg::Bool(v)
    }
}

impl Arg {
    /// A value stored as JSON (jsonb on PostgreSQL, text on SQLite).
    pub fn json<T: serde::Serialize + ?Sized>(value: &T) -> Result<Arg, StoreError> {
        Ok(Arg::Json(Some(serde_json::to_value(value)?)))
    }

    /// The value as a field of PostgreSQL's `COPY` text format. Reals are written in the
    /// shortest form that parses back to the same double, so they are stored bit for bit.
    pub(super) fn write_copy_text(&self, out: &mut String) -> Result<(), StoreError> {
        use std::fmt::Write;
        const NULL: &str = "\\N";
        match self {
            Arg::Int(Some(v)) => write!(out, "{v}").expect("writing to a String"),
            Arg::Real(Some(v)) if v.is_nan() => out.push_str("NaN"),
            Arg::Real(Some(v)) if v.is_infinite() => out.push_str(if *v > 0.0 { "Infinity" } else { "-Infinity" }),
            Arg::Real(Some(v)) => write!(out, "{v:e}").expect("writing to a String"),
            Arg::Str(v) => escape_copy_text(v, out),
            Arg::Text(Some(v)) => escape_copy_text(v, out),
            Arg::Bool(v) => out.push(if *v { 't' } else { 'f' }),
            Arg::Json(Some(v)) => escape_copy_text(&serde_json::to_string(v)?, out),
            Arg::Int(None) | Arg::Real(None) | Arg::Text(None) | Arg::Json(None) => out.push_str(NULL),
        }
        Ok(())
    }
}

/// Rows from which a PostgreSQL insert goes by `COPY`: below, one multi-row `INSERT` (one
/// round trip) beats `COPY`'s two.
const COPY_FROM_ROWS: usize = 32;

/// `text` as a `COPY` text field: backslash, tab, newline and carriage return escaped.
fn escape_copy_text(text: &str, out: &mut String) {
    for c in text.chars() {
        match c {
            '\\' => out.push_str("\\\\"),
            '\t' => out.push_str("\\t"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            c => out.push(c),
        }
    }
}

/// `args![a, b, ...]`: the bound values of a query, in `$1, $2, ...` order.
macro_rules! args {
    ($($value:expr),* $(,)?) => { vec![$($crate::store::db::Arg::from($value)),*] };
}
pub(super) use args;

/// SQL text with its arguments; `bind` appends the next `$n`.
#[derive(Debug, Default)]
pub(super) struct Sql {
    pub text: String,
    pub args: Vec<Arg>,
}

impl Sql {
    pub fn new(text: impl Into<String>) -> Self {
        Sql { text: text.into(), args: Vec::new() }
    }

    pub fn push(&mut self, text: &str) -> &mut Self {
        self.text.push_str(text);
        self
    }

    pub fn bind(&mut self, arg: impl Into<Arg>) -> &mut Self {
        self.args.push(arg.into());
        self.text.push_str(&format!("${}", self.args.len()));
        self
    }
}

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
}

impl Tx {
    pub fn dialect(&self) -> &'static Dialect {
        match self {
            Tx::Sqlite(_) => &super::sqlite::DIALECT,
            Tx::Postgres(_) => &super::postgres::DIALECT,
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
            if rows.len() >= COPY_FROM_ROWS {
                let mut data = String::with_capacity(rows.len() * 64);
                for r in rows {
                    for (j, value) in row(r).iter().enumerate() {
                        if j > 0 {
                            data.push('\t');
                        }
                        value.write_copy_text(&mut data)?;
                    }
                    data.push('\n');
                }
                return super::postgres::copy_in(tx, table, &columns, data).await;
            }
        }
        // SQLite looks a numbered parameter's name up by a linear scan, so thousands of `$n` in
        // one statement cost quadratic time: there, bulk inserts bind by position (`?`).
        let positional = matches!(self, Tx::Sqlite(_));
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

#[cfg(test)]
mod tests {
    use super::*;

    fn copy_text(arg: Arg) -> String {
        let mut out = String::new();
        arg.write_copy_text(&mut out).unwrap();
        out
    }

    #[test]
    fn reals_are_copied_in_a_form_that_parses_back_to_the_same_bits() {
        for v in [0.0, -0.0, 0.1, 1.0 / 3.0, 5e-324, 2.2250738585072014e-308, f64::MAX, -1e300, 123456.789e-7] {
            let text = copy_text(Arg::from(v));
            assert_eq!(text.parse::<f64>().unwrap().to_bits(), v.to_bits(), "{v} as {text}");
        }
        assert_eq!(copy_text(Arg::from(f64::NEG_INFINITY)), "-Infinity");
        assert_eq!(copy_text(Arg::Real(None)), "\\N");
    }

    #[test]
    fn text_fields_escape_what_copy_reads_as_separators() {
        assert_eq!(copy_text(Arg::from("a\tb\nc\\d\re".to_string())), "a\\tb\\nc\\\\d\\re");
        assert_eq!(copy_text(Arg::Json(Some(serde_json::json!({"k": "tab\there"})))), r#"{"k":"tab\\there"}"#);
        assert_eq!(copy_text(Arg::from(true)), "t");
        assert_eq!(copy_text(Arg::from(-7i64)), "-7");
    }
}
