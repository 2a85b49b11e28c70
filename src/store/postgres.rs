//! The PostgreSQL backend, shared by the processes of many machines
//! (`postgres://USER@HOST/DB`). Migrations in `migrations/postgres/`; native types (bigint,
//! timestamptz, jsonb, boolean).

use std::str::FromStr;
use std::time::Duration;

use sqlx::postgres::{PgConnectOptions, PgPoolOptions};

use super::sql::{Arg, Dialect, Notice};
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

fn skip_locked(of: &str) -> String {
    format!(" FOR UPDATE OF {of} SKIP LOCKED")
}

fn later(seconds: &str) -> String {
    format!("now() + make_interval(secs => CAST({seconds} AS DOUBLE PRECISION))")
}

pub(super) static DIALECT: Dialect = Dialect {
    now: "now()",
    timestamp_text,
    greatest: "GREATEST",
    skip_locked,
    array_contains,
    later,
    bulk_binds_by_position: false,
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

pub(super) async fn open(url: &str, patience: Duration) -> Result<sqlx::PgPool, StoreError> {
    let options = PgConnectOptions::from_str(url)?
        .application_name("pegq")
        .options([("idle_in_transaction_session_timeout", IDLE_IN_TRANSACTION_TIMEOUT)]);
    // One connection first: a server that is down or refuses us fails at once with its own
    // error, instead of the pool retrying until its acquire timeout.
    sqlx::Connection::close(<sqlx::PgConnection as sqlx::Connection>::connect_with(&options).await?).await?;
    let pool = PgPoolOptions::new().max_connections(16).acquire_timeout(patience).connect_with(options).await?;
    sqlx::migrate!("./migrations/postgres").run(&pool).await?;
    Ok(pool)
}

/// Rows from which a PostgreSQL insert goes by `COPY`: below, one multi-row `INSERT` (one
/// round trip) beats `COPY`'s two.
pub(super) const COPY_FROM_ROWS: usize = 32;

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

/// Insert `rows` into `columns` (comma-separated) of `table` by one `COPY` in text format
/// (1.3 to 1.4 times the rows per second of multi-row inserts), `row` giving each row's values.
pub(super) async fn copy_rows<T>(
    tx: &mut sqlx::Transaction<'static, sqlx::Postgres>,
    table: &str,
    columns: &str,
    rows: &[T],
    row: impl Fn(&T) -> Vec<Arg>,
) -> Result<(), StoreError> {
    let mut data = String::with_capacity(rows.len() * 64);
    for r in rows {
        for (j, value) in row(r).iter().enumerate() {
            if j > 0 {
                data.push('\t');
            }
            write_copy_field(value, &mut data)?;
        }
        data.push('\n');
    }
    let mut copy = tx.copy_in_raw(&format!("COPY {table} ({columns}) FROM STDIN")).await?;
    copy.send(data.into_bytes()).await?;
    copy.finish().await?;
    Ok(())
}

/// The value as a field of PostgreSQL's `COPY` text format. Reals are written in the
/// shortest form that parses back to the same double, so they are stored bit for bit.
fn write_copy_field(arg: &Arg, out: &mut String) -> Result<(), StoreError> {
    use std::fmt::Write;
    const NULL: &str = "\\N";
    match arg {
        Arg::Int(Some(v)) => write!(out, "{v}").expect("writing to a String"),
        Arg::Real(Some(v)) if v.is_nan() => out.push_str("NaN"),
        Arg::Real(Some(v)) if v.is_infinite() => out.push_str(if *v > 0.0 { "Infinity" } else { "-Infinity" }),
        Arg::Real(Some(v)) => write!(out, "{v:e}").expect("writing to a String"),
        Arg::Str(v) => escape_copy_text(v, out),
        Arg::Text(Some(v)) => escape_copy_text(v, out),
        Arg::Bool(v) => out.push(if *v { 't' } else { 'f' }),
        Arg::Json(Some(v)) => escape_copy_text(&serde_json::to_string(v)?, out),
        // bytea's hex form, its backslash escaped for COPY's text format.
        Arg::Bytes(v) => {
            out.push_str("\\\\x");
            v.iter().for_each(|b| write!(out, "{b:02x}").expect("writing to a String"));
        }
        Arg::Int(None) | Arg::Real(None) | Arg::Text(None) | Arg::Json(None) => out.push_str(NULL),
    }
    Ok(())
}

/// Channels of the notifications that wake workers: a job was queued; a job's cancel was
/// requested (the payload is its id).
const JOBS_CHANNEL: &str = "pegq_jobs";
const CANCEL_CHANNEL: &str = "pegq_cancel";

/// The key of the advisory lock submissions take in turn.
const SUBMISSION_LOCK: i64 = 0x7065_6771_5375_626d; // "pegqSubm"

/// Submissions take a transaction-scoped advisory lock in turn: concurrent ones would each see
/// the queue below its bound under read committed.
pub(super) async fn serialize_submissions(
    tx: &mut sqlx::Transaction<'static, sqlx::Postgres>,
) -> Result<(), StoreError> {
    sqlx::query("SELECT pg_advisory_xact_lock($1)").bind(SUBMISSION_LOCK).execute(&mut **tx).await?;
    Ok(())
}

/// `NOTIFY` is delivered when the transaction commits, and not at all if it rolls back.
pub(super) async fn notify(
    tx: &mut sqlx::Transaction<'static, sqlx::Postgres>,
    notice: Notice,
) -> Result<(), StoreError> {
    let (channel, payload) = match notice {
        Notice::JobQueued => (JOBS_CHANNEL, String::new()),
        Notice::CancelRequested(job) => (CANCEL_CHANNEL, job.to_string()),
    };
    sqlx::query("SELECT pg_notify($1, $2)").bind(channel).bind(payload).execute(&mut **tx).await?;
    Ok(())
}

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

#[cfg(test)]
mod tests {
    use super::*;

    fn copy_text(arg: Arg) -> String {
        let mut out = String::new();
        write_copy_field(&arg, &mut out).unwrap();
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
    fn bytes_are_copied_as_bytea_hex_with_copys_backslash_escaped() {
        assert_eq!(copy_text(Arg::Bytes(vec![0, 0x5c, 0xff])), "\\\\x005cff");
    }

    #[test]
    fn text_fields_escape_what_copy_reads_as_separators() {
        assert_eq!(copy_text(Arg::from("a\tb\nc\\d\re".to_string())), "a\\tb\\nc\\\\d\\re");
        assert_eq!(copy_text(Arg::Json(Some(serde_json::json!({"k": "tab\there"})))), r#"{"k":"tab\\there"}"#);
        assert_eq!(copy_text(Arg::from(true)), "t");
        assert_eq!(copy_text(Arg::from(-7i64)), "-7");
    }
}
