//! Two evaluations of the same games compared game by game, in SQL: for every method both
//! played, how often each outcome of one met each outcome of the other on the same game.

use super::db::args;
use super::{Store, StoreError};
use crate::domain::EvaluationId;
use crate::engine::dynamics::Outcome;
use crate::engine::policy::Method;

/// Games of `method` on which evaluation a ended with `a` and evaluation b with `b`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OutcomePair {
    pub method: Method,
    pub a: Outcome,
    pub b: Outcome,
    pub games: u64,
}

impl Store {
    /// The cross table of outcomes of the games both evaluations stored (same index, same
    /// method). Meaningful when they play the same games (same seed and game); the caller
    /// checks that.
    pub async fn outcome_pairs(&self, a: EvaluationId, b: EvaluationId) -> Result<Vec<OutcomePair>, StoreError> {
        let sql = "SELECT x.method AS method, x.outcome AS a, y.outcome AS b, COUNT(*) AS games \
                   FROM episodes x JOIN episodes y ON y.evaluation_id = $2 AND y.method = x.method AND y.idx = x.idx \
                   WHERE x.evaluation_id = $1 GROUP BY x.method, x.outcome, y.outcome ORDER BY x.method, x.outcome, y.outcome";
        let rows = self.db.fetch_all(sql, args![a.0, b.0]).await?;
        rows.iter()
            .map(|row| {
                Ok(OutcomePair {
                    method: row.parsed("method")?,
                    a: row.parsed("a")?,
                    b: row.parsed("b")?,
                    games: row.count("games")?,
                })
            })
            .collect()
    }
}
