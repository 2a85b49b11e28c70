//! The vocabulary both backends speak: bound values ([`Arg`]), SQL text with numbered
//! placeholders ([`Sql`]), what differs in their SQL ([`Dialect`]) and what a write tells other
//! processes ([`Notice`]). Below `db.rs` and the two backends, so neither names the other.

use serde_json::Value;

use super::StoreError;

/// What differs in the SQL of the two backends.
pub(super) struct Dialect {
    /// The current time, as a timestamp column's value.
    pub now: &'static str,
    /// A timestamp column read back as RFC 3339 text in UTC with milliseconds.
    pub timestamp_text: fn(&str) -> String,
    /// The larger of two values (a scalar function).
    pub greatest: &'static str,
    /// Appended to the subquery that picks a row to claim: lock the row of the table (alias)
    /// it names, skipping rows other transactions hold. Only that table's: a claim that joins
    /// another (a unit's job) must not skip every row while some transaction holds the joined
    /// one (a holder's store holds its job's row).
    pub skip_locked: fn(of: &str) -> String,
    /// Whether a JSON array column holds a string parameter.
    pub array_contains: fn(column: &str, param: &str) -> String,
    /// The time a number of seconds (a parameter) from now, as a timestamp column's value.
    pub later: fn(seconds_param: &str) -> String,
    /// Whether a multi-row insert binds its values by position (`?`) rather than by number.
    pub bulk_binds_by_position: bool,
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
    Bytes(Vec<u8>),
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
impl From<Vec<u8>> for Arg {
    fn from(v: Vec<u8>) -> Self {
        Arg::Bytes(v)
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
}

/// A position (an episode's index or number) as a bound value. Positions are stored as signed
/// 64-bit integers, so one past `i64::MAX` is past every stored one: it saturates there rather
/// than wrapping to a negative position that every row is past.
pub(super) fn position(v: u64) -> i64 {
    i64::try_from(v).unwrap_or(i64::MAX)
}

/// `args![a, b, ...]`: the bound values of a query, in `$1, $2, ...` order.
macro_rules! args {
    ($($value:expr),* $(,)?) => { vec![$($crate::store::sql::Arg::from($value)),*] };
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

/// What a write tells the other processes, on a backend that carries notifications.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Notice {
    /// A job was queued: idle workers look for work.
    JobQueued,
    /// A job's cancel was requested: its holder stops it.
    CancelRequested(crate::domain::JobId),
}
