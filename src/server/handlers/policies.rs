//! `/v1/policies`: ONNX evaders uploaded to play beside the methods. An upload is checked
//! against the contract (`engine::policy::onnx`) and timed before it is stored, so a stored
//! policy is one that plays.
//!
//! Uploads are JSON with the model base64-encoded, like every other write: a page of another
//! site cannot send `Content-Type: application/json` without a CORS preflight (never granted),
//! so the cross-site protections of `guard.rs` hold here unchanged.

use axum::body::{Body, Bytes};
use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use base64::Engine as _;
use serde_json::{Map, Value};
use sha2::Digest as _;

use super::{cursor_id, next_cursor, page_json, ApiResult, DEFAULT_PAGE, MAX_PAGE};
use crate::domain::policy::{PolicyName, PolicyTerms};
use crate::domain::PolicyId;
use crate::engine::policy::onnx::{Decode, OnnxError, OnnxModel};
use crate::server::error::ApiError;
use crate::server::query::{path_id, QueryParams};
use crate::server::AppState;
use crate::store::{NewPolicy, PolicyInsert, PolicyRecord, PolicySummary};

/// Room in an upload's body beside the base64 of a model of the largest size.
const UPLOAD_ENVELOPE_BYTES: usize = 64 << 10;

/// The largest upload body a server taking models of `max_model_bytes` reads.
fn upload_body_limit(max_model_bytes: usize) -> usize {
    max_model_bytes.div_ceil(3) * 4 + UPLOAD_ENVELOPE_BYTES
}

fn policy_json(p: &PolicyRecord) -> Value {
    let mut object = serde_json::to_value(p).expect("policies serialize");
    object["model_url"] = Value::String(format!("/v1/policies/{}/model.onnx", p.id));
    object
}

pub async fn create_policy(State(state): State<AppState>, body: Body) -> ApiResult<Response> {
    let limit = upload_body_limit(state.max_policy_bytes);
    let bytes = axum::body::to_bytes(body, limit).await.map_err(|_| {
        ApiError::too_large(format!(
            "a policy upload is limited to {limit} bytes: a model of at most {} bytes (--max-policy-bytes), base64-encoded",
            state.max_policy_bytes
        ))
    })?;
    let body = crate::domain::json::strict_json(&bytes)
        .map_err(|e| ApiError::malformed(format!("the body is not valid JSON: {e}")))?;
    let (terms, model) = parse_upload(body, state.max_policy_bytes)?;
    // Reading and optimizing a model is CPU work: off the runtime.
    let (model, terms, (summary, pursuers)) = tokio::task::spawn_blocking(move || {
        let found = checked(&model, &terms);
        found.map(|found| (model, terms, found))
    })
    .await
    .map_err(ApiError::internal)??;
    let sha256 = hex(&sha2::Sha256::digest(&model));
    let new = NewPolicy {
        name: &terms.name,
        decode: terms.decode,
        pursuers,
        summary: &summary,
        sha256: &sha256,
        model: &model,
    };
    let id = match state.store.insert_policy(&new).await? {
        PolicyInsert::Stored(id) => id,
        PolicyInsert::NameTaken(existing) => {
            return Err(ApiError::conflict(format!(
                "a policy named '{}' exists (id {existing}); names label results, so give this model another",
                terms.name
            )))
        }
    };
    let stored = state.store.policy(id).await?.ok_or_else(|| ApiError::internal("the stored policy vanished"))?;
    let location = format!("/v1/policies/{id}");
    Ok((StatusCode::CREATED, [(header::LOCATION, location)], Json(policy_json(&stored))).into_response())
}

/// The upload's fields: `name`, `model` (base64), and `decode`, `pursuers` if given.
fn parse_upload(body: Value, max_model_bytes: usize) -> ApiResult<(PolicyTerms, Vec<u8>)> {
    let Value::Object(mut fields) = body else {
        return Err(ApiError::malformed("the body must be a JSON object"));
    };
    let name = take_string(&mut fields, "name")?.ok_or_else(|| ApiError::invalid("name", "is required"))?;
    let name: PolicyName = name.parse().map_err(|why: String| ApiError::invalid("name", why))?;
    let decode = match take_string(&mut fields, "decode")? {
        None => Decode::Argmax,
        Some(d) => d.parse().map_err(|why: String| ApiError::invalid("decode", why))?,
    };
    let pursuers = match fields.remove("pursuers") {
        None | Some(Value::Null) => None,
        Some(v) => Some(
            v.as_u64()
                .and_then(|n| usize::try_from(n).ok())
                .filter(|&n| n >= 1)
                .ok_or_else(|| ApiError::invalid("pursuers", "must be a whole number, at least 1"))?,
        ),
    };
    let encoded = take_string(&mut fields, "model")?
        .ok_or_else(|| ApiError::invalid("model", "is required: the ONNX file, base64-encoded"))?;
    if let Some(key) = fields.keys().next() {
        return Err(ApiError::invalid(key.clone(), "unknown field (expected name, decode, pursuers, model)"));
    }
    let model = base64::engine::general_purpose::STANDARD
        .decode(encoded.trim())
        .map_err(|e| ApiError::invalid("model", format!("is not base64: {e}")))?;
    if model.len() > max_model_bytes {
        return Err(ApiError::invalid(
            "model",
            format!(
                "is {} bytes; this server takes models of at most {max_model_bytes} (--max-policy-bytes)",
                model.len()
            ),
        ));
    }
    Ok((PolicyTerms { name, decode, pursuers }, model))
}

fn take_string(fields: &mut Map<String, Value>, key: &str) -> ApiResult<Option<String>> {
    match fields.remove(key) {
        None | Some(Value::Null) => Ok(None),
        Some(Value::String(s)) => Ok(Some(s)),
        Some(_) => Err(ApiError::invalid(key, "must be a string")),
    }
}

/// Check the model against the contract and time its decisions: (summary, pursuers). A
/// runtime that panics on a malformed model refuses it like any other fault.
fn checked(model: &[u8], terms: &PolicyTerms) -> ApiResult<(PolicySummary, usize)> {
    let read = std::panic::catch_unwind(|| {
        let onnx = OnnxModel::from_bytes(model, terms.decode, terms.pursuers)?;
        let decision_us = onnx.time_decisions(crate::domain::policy::TIMED_DECISIONS)?;
        Ok::<_, OnnxError>((onnx, decision_us))
    });
    let (onnx, decision_us) = match read {
        Ok(Ok(read)) => read,
        Ok(Err(e)) => {
            let field = if matches!(e, OnnxError::Pursuers(_)) { "pursuers" } else { "model" };
            return Err(ApiError::invalid(field, e.to_string()));
        }
        Err(_) => {
            return Err(ApiError::invalid("model", "the runtime failed reading it (it is not a model tract runs)"))
        }
    };
    let summary = PolicySummary {
        input_shape: onnx.input_shape().to_vec(),
        output_shape: onnx.output_shape().to_vec(),
        parameters: onnx.parameters(),
        decision_us,
    };
    Ok((summary, onnx.pursuers()))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

pub async fn list_policies(State(state): State<AppState>, mut q: QueryParams) -> ApiResult<Json<Value>> {
    let limit = q.limit(DEFAULT_PAGE, MAX_PAGE)?;
    let before = cursor_id::<PolicyId>(&mut q)?;
    q.finish()?;
    let list = state.store.policies(limit, before).await?;
    let next = next_cursor(&list, limit, |p| p.as_ref().map_or_else(|(id, _)| *id, |p| p.id).to_string());
    let readable = list
        .iter()
        .filter_map(|p| {
            p.as_ref()
                .inspect_err(|(id, e)| tracing::warn!("policy {id} left out of the listing: {e}"))
                .ok()
                .map(policy_json)
        })
        .collect();
    Ok(page_json("policies", readable, next))
}

pub(in crate::server) async fn find_policy(state: &AppState, raw: &str) -> ApiResult<PolicyRecord> {
    let id: PolicyId = path_id(raw)?;
    state.store.policy(id).await?.ok_or_else(|| ApiError::not_found(format!("no policy with id {id}")))
}

pub async fn get_policy(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Json<Value>> {
    Ok(Json(policy_json(&find_policy(&state, &id).await?)))
}

/// The model's bytes as uploaded. Each download holds a place of `--max-downloads` until its
/// last byte, so the memory models being sent hold is bounded.
pub async fn policy_model(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Response> {
    let policy = find_policy(&state, &id).await?;
    let place = state.downloads.clone().try_acquire_owned().map_err(|_| {
        ApiError::unavailable(format!(
            "{} downloads are streaming (--max-downloads); try again when one has finished",
            state.max_downloads
        ))
    })?;
    let model = state.store.policy_model(policy.id).await?.ok_or_else(|| ApiError::not_found("no such policy"))?;
    let body = futures_util::stream::once(async move {
        let _held = place;
        Ok::<_, std::convert::Infallible>(Bytes::from(model))
    });
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_string()),
            (header::CONTENT_DISPOSITION, format!("attachment; filename=\"{}.onnx\"", policy.name)),
        ],
        Body::from_stream(body),
    )
        .into_response())
}

/// Most observations one `outputs` request may hold.
const MAX_OUTPUT_OBSERVATIONS: usize = 10_000;

/// The model's outputs as the server's runtime computes them, for observations a caller
/// gives: how a researcher checks the server against the runtime they trained with.
pub async fn policy_outputs(
    State(state): State<AppState>,
    Path(id): Path<String>,
    body: Result<Bytes, axum::extract::rejection::BytesRejection>,
) -> ApiResult<Json<Value>> {
    let policy = find_policy(&state, &id).await?;
    let Value::Object(mut fields) = super::json_body(body)? else {
        return Err(ApiError::malformed("the body must be a JSON object {\"observations\": [[...], ...]}"));
    };
    if let Some(key) = fields.keys().find(|k| *k != "observations") {
        return Err(ApiError::invalid(key.clone(), "unknown field (expected observations)"));
    }
    let observations = fields.remove("observations").ok_or_else(|| ApiError::invalid("observations", "is required"))?;
    let size = crate::engine::observation::observation_len(policy.pursuers);
    let observations = parse_observations(observations, size)?;
    let bytes = state.store.policy_model(policy.id).await?.ok_or_else(|| ApiError::not_found("no such policy"))?;
    let (decode, pursuers) = (policy.decode, policy.pursuers);
    let rows = tokio::task::spawn_blocking(move || -> Result<Vec<Option<Vec<f32>>>, OnnxError> {
        let model = OnnxModel::from_bytes(&bytes, decode, Some(pursuers))?;
        observations
            .iter()
            .map(|o| model.outputs(o).map(|out| out.iter().all(|v| v.is_finite()).then_some(out)))
            .collect()
    })
    .await
    .map_err(ApiError::internal)?
    .map_err(|e| ApiError::invalid("observations", e.to_string()))?;
    let decisions: Vec<Value> = rows
        .iter()
        .map(|row| match (row, decode) {
            (Some(out), Decode::Argmax) => Value::from(crate::engine::policy::onnx::argmax(out)),
            (Some(out), Decode::Heading) => Value::from(f64::from(out[0])),
            _ => Value::Null,
        })
        .collect();
    Ok(Json(serde_json::json!({
        "policy_id": policy.id,
        "decode": decode,
        "outputs": rows,
        "decisions": decisions,
    })))
}

/// `observations`: 1 to [`MAX_OUTPUT_OBSERVATIONS`] rows of `size` finite numbers each.
fn parse_observations(value: Value, size: usize) -> ApiResult<Vec<Vec<f32>>> {
    let invalid = |why: String| ApiError::invalid("observations", why);
    let Value::Array(rows) = value else { return Err(invalid("must be a list of observations".into())) };
    if rows.is_empty() || rows.len() > MAX_OUTPUT_OBSERVATIONS {
        return Err(invalid(format!("must hold 1 to {MAX_OUTPUT_OBSERVATIONS} observations, not {}", rows.len())));
    }
    rows.iter()
        .enumerate()
        .map(|(i, row)| {
            let numbers = row.as_array().filter(|r| r.len() == size).ok_or_else(|| {
                invalid(format!("observation {i} must be a list of {size} numbers (3N + 8 for this policy's N)"))
            })?;
            numbers
                .iter()
                .map(|v| v.as_f64().map(|x| x as f32).filter(|x| x.is_finite()))
                .collect::<Option<Vec<f32>>>()
                .ok_or_else(|| invalid(format!("observation {i} holds a value that is not a finite float32")))
        })
        .collect()
}
