//! `/v1/games/solve`: one zero-sum matrix game.

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::Json;
use serde_json::Value;

use super::{json_body, ApiResult};
use crate::domain::json::reject_unknown_keys;
use crate::engine::solver::{solve, PayoffMatrix};
use crate::server::error::ApiError;

/// Most entries a game sent to the server may have: a 100 x 100 game solves in well under a
/// second, a 500 x 500 one takes seconds of a core.
pub const MAX_GAME_ENTRIES: usize = 10_000;

pub async fn solve_game(body: Result<Bytes, BytesRejection>) -> ApiResult<Json<Value>> {
    let Value::Object(mut request) = json_body(body)? else {
        return Err(ApiError::invalid("matrix", "the body must be an object {\"matrix\": [[...], ...]}"));
    };
    reject_unknown_keys(&request, &[&["matrix"]])?;
    let rows: Vec<Vec<f64>> = match request.remove("matrix") {
        Some(m) => serde_json::from_value(m)
            .map_err(|e| ApiError::invalid("matrix", format!("must be an array of rows of numbers: {e}")))?,
        None => return Err(ApiError::invalid("matrix", "required")),
    };
    let entries: usize = rows.iter().map(Vec::len).sum();
    if entries > MAX_GAME_ENTRIES {
        return Err(ApiError::invalid(
            "matrix",
            format!(
                "{entries} entries exceed this server's limit of {MAX_GAME_ENTRIES}; solve it with pegq solve-game"
            ),
        ));
    }
    let matrix = PayoffMatrix::from_rows(&rows).map_err(|e| ApiError::invalid("matrix", e.to_string()))?;
    let solution = tokio::task::spawn_blocking(move || solve(&matrix))
        .await
        .map_err(ApiError::internal)?
        .map_err(|e| ApiError::invalid("matrix", e.to_string()))?;
    Ok(Json(serde_json::to_value(solution).expect("solutions serialize")))
}
