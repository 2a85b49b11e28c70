//! The OpenAPI document as the tests read it, and the check of every response against it.

use std::sync::OnceLock;

use serde_json::Value;

pub fn spec() -> &'static Value {
    static SPEC: OnceLock<Value> = OnceLock::new();
    SPEC.get_or_init(|| {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.yaml")).unwrap();
        serde_yaml::from_str(&text).expect("api/openapi.yaml is YAML")
    })
}

/// Replace every local `$ref` by what it points to (the spec's schemas are not recursive).
pub fn inline(value: &Value) -> Value {
    match value {
        Value::Object(map) => {
            if let Some(Value::String(target)) = map.get("$ref") {
                let pointer = target.strip_prefix('#').expect("local references only");
                return inline(spec().pointer(pointer).unwrap_or_else(|| panic!("dangling $ref {target}")));
            }
            Value::Object(map.iter().map(|(k, v)| (k.clone(), inline(v))).collect())
        }
        Value::Array(items) => Value::Array(items.iter().map(inline).collect()),
        other => other.clone(),
    }
}

/// The documented path template matching `path` (`/v1/jobs/7` -> `/v1/jobs/{id}`).
pub fn template(path: &str) -> Option<String> {
    let segments: Vec<&str> = path.split('/').collect();
    spec()["paths"]
        .as_object()?
        .keys()
        .find(|t| {
            let parts: Vec<&str> = t.split('/').collect();
            parts.len() == segments.len()
                && parts.iter().zip(&segments).all(|(p, s)| p == s || (p.starts_with('{') && p.ends_with('}')))
        })
        .cloned()
}

/// Check one server-sent event of the stream at `url` against the event schema its route
/// documents (the `schema` of its text/event-stream, standing for 3.2's `itemSchema`): its name is one the schema lists, and its data matches the
/// `contentSchema` for that name.
pub fn check_event(url: &str, name: &str, data: &Value) {
    let path = url.split_once("://").map_or(url, |(_, rest)| rest);
    let path = &path[path.find('/').unwrap_or(path.len())..];
    let path = path.split('?').next().unwrap_or(path);
    let template = template(path).unwrap_or_else(|| panic!("{path} is not in the spec"));
    let item = inline(&spec()["paths"][&template]["get"]["responses"]["200"]["content"]["text/event-stream"]["schema"]);
    let variants = item["oneOf"].as_array().unwrap_or_else(|| panic!("{template}: no schema of events"));
    let variant = variants
        .iter()
        .find(|v| v["properties"]["event"]["const"] == name)
        .unwrap_or_else(|| panic!("{template}: event '{name}' is not in the spec"));
    let schema = &variant["properties"]["data"]["contentSchema"];
    let validator = jsonschema::validator_for(schema).expect("the spec's schema compiles");
    let errors: Vec<String> = validator.iter_errors(data).map(|e| format!("{} at {}", e, e.instance_path)).collect();
    assert!(errors.is_empty(), "{template} event '{name}' breaks the spec: {errors:#?}\n{data}");
}

/// The response's media type (without parameters such as `charset`) is one its status
/// documents, where the spec gives it content.
pub fn check_media(method: &str, url: &str, status: u16, content_type: &str) {
    let path = url.split_once("://").map_or(url, |(_, rest)| rest);
    let path = &path[path.find('/').unwrap_or(path.len())..];
    let Some(template) = template(path.split('?').next().unwrap_or(path)) else { return };
    let response = inline(&spec()["paths"][&template][method]["responses"][status.to_string()]);
    let Some(documented) = response["content"].as_object() else { return };
    let media = content_type.split(';').next().unwrap_or("").trim();
    assert!(
        documented.contains_key(media),
        "{method} {template} {status} answered '{content_type}'; the spec documents {:?}",
        documented.keys().collect::<Vec<_>>()
    );
}

pub fn check(method: &str, url: &str, status: u16, body: Option<&Value>) {
    let path = url.split_once("://").map_or(url, |(_, rest)| rest);
    let path = &path[path.find('/').unwrap_or(path.len())..];
    let path = path.split('?').next().unwrap_or(path);
    let Some(template) = template(path) else {
        // Unknown routes answer the documented error shape.
        assert_eq!(status, 404, "{method} {path} is not in the spec");
        return;
    };
    let operation = &spec()["paths"][&template][method];
    if operation.is_null() {
        assert_eq!(status, 405, "{method} {template} is not in the spec");
        return;
    }
    let response = inline(&operation["responses"][status.to_string()]);
    assert!(!response.is_null(), "{method} {template} answered {status}, which the spec does not list");
    let (Some(body), Some(schema)) = (body, response.pointer("/content/application~1json/schema")) else { return };
    let validator = jsonschema::validator_for(schema).expect("the spec's schema compiles");
    let errors: Vec<String> = validator.iter_errors(body).map(|e| format!("{} at {}", e, e.instance_path)).collect();
    assert!(errors.is_empty(), "{method} {template} {status}: the body breaks the spec: {errors:#?}\n{body}");
}
