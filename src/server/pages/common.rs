//! What the pages share: filter forms, percentages, an evaluation's parameters as shown.

use serde_json::Value;

use crate::engine::stats::Rate;
use crate::server::error::ApiError;
use crate::server::query::QueryParams;

/// A query value percent-encoded (form encoding).
pub(super) fn url_encoded(text: &str) -> String {
    serde_urlencoded::to_string([("", text)]).map(|s| s[1..].to_string()).unwrap_or_default()
}

/// A query parameter of a filter form, where the empty choice means "any".
pub(super) fn chosen<T: std::str::FromStr>(q: &mut QueryParams, key: &str) -> Result<Option<T>, ApiError>
where
    T::Err: std::fmt::Display,
{
    match q.take::<String>(key)?.filter(|v| !v.is_empty()) {
        None => Ok(None),
        Some(v) => v.parse().map(Some).map_err(|e: T::Err| ApiError::invalid(key, e.to_string())),
    }
}

/// An evaluation's parameters as the pages show them: M-1's weights (a network may hold
/// thousands of numbers) described in a line rather than listed.
pub(super) fn shown_params(params: &crate::domain::params::EvaluateParams) -> Result<Value, ApiError> {
    let mut value = serde_json::to_value(params).map_err(ApiError::internal)?;
    if let (Some(model), Some(object)) = (&params.weights, value.as_object_mut()) {
        object.insert("weights".into(), Value::String(model.describe()));
    }
    Ok(value)
}

/// `key=value` pairs of a setting, nested values as compact JSON.
pub(super) fn setting_of(value: &Value) -> Vec<(String, String)> {
    let Value::Object(map) = value else { return Vec::new() };
    map.iter().filter(|(_, v)| !v.is_null()).map(|(k, v)| (k.clone(), crate::charts::value_text(v))).collect()
}

/// A rate with its 95% interval, in percent.
pub(super) fn percent(r: &Rate) -> String {
    format!("{:.1}% [{:.1}, {:.1}]", 100.0 * r.rate, 100.0 * r.ci95[0], 100.0 * r.ci95[1])
}

/// An option of a filter form's select, and whether it is the chosen one.
pub(super) struct Choice {
    pub value: String,
    pub selected: bool,
}

pub(super) fn choices<V: Into<String>>(values: impl IntoIterator<Item = V>, chosen: Option<&str>) -> Vec<Choice> {
    values
        .into_iter()
        .map(|value| {
            let value = value.into();
            Choice { selected: Some(value.as_str()) == chosen, value }
        })
        .collect()
}
