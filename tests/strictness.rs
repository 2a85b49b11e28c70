//! The spec as strict as the server: what the server refuses, the spec states (patterns,
//! minimum lengths and items), and what the spec allows, the server takes; a null is never
//! read as "use the default".

mod common;

use common::*;
use serde_json::{json, Value};

/// Every query parameter of the spec named `name`, with its route.
fn query_parameters(name: &str) -> Vec<(String, Value)> {
    let spec = contract::spec();
    let mut found = Vec::new();
    for (path, item) in spec["paths"].as_object().unwrap() {
        for (_, operation) in item.as_object().unwrap() {
            for parameter in operation["parameters"].as_array().into_iter().flatten() {
                let parameter = contract::inline(parameter);
                if parameter["in"] == "query" && parameter["name"] == name {
                    found.push((path.clone(), parameter["schema"].clone()));
                }
            }
        }
    }
    found
}

/// Where the server takes an empty value and the spec says so: (route, parameter, why).
const EMPTY_TAKEN: &[(&str, &str, &str)] =
    &[("/ui/evaluations/{id}", "method", "the page's form sends an empty method for every method")];

#[test]
fn the_spec_states_that_cursors_axes_and_method_names_are_not_empty() {
    for name in ["cursor", "x", "method"] {
        let parameters = query_parameters(name);
        assert!(!parameters.is_empty(), "no query parameter {name}");
        for (path, schema) in parameters {
            if EMPTY_TAKEN.iter().any(|(p, n, _)| *p == path && *n == name) {
                let empty = schema["anyOf"].as_array().is_some_and(|a| a.iter().any(|s| s["maxLength"] == 0));
                assert!(empty, "{path}: the server takes an empty {name}, and the spec must say so: {schema}");
                continue;
            }
            let schema = contract::inline(&schema);
            let bounded = schema["minLength"] == 1
                || schema.get("enum").is_some()
                || schema.get("$ref").is_some()
                || schema.get("pattern").is_some();
            assert!(bounded, "{path}: {name} may be empty by the spec, which the server refuses: {schema}");
        }
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn what_the_spec_refuses_the_server_refuses_and_the_other_way_round() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    // Nulls are refused, naming the field.
    for (params, field) in [
        (json!({"weights_ids": null}), "weights_ids"),
        (json!({"learners": null}), "learners"),
        (json!({"vary": null}), "vary"),
        (json!({"game": null}), "game"),
        (json!({"train": null}), "train"),
        (json!({"train": {"seeds": null}}), "train.seeds"),
    ] {
        let (status, body) = post(&c, s.url("/v1/jobs"), &json!({"kind": "study", "params": params})).await;
        assert_eq!(status, 422, "{params}: {body}");
        assert_eq!(body["error"]["field"], field, "{body}");
    }
    let (status, body) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": null})).await;
    assert_eq!((status, body["error"]["field"].as_str()), (422, Some("params")), "{body}");
    // Empty cursors and axes, and an empty matrix, are refused as the spec says.
    for path in ["/v1/jobs?cursor=", "/v1/weights?cursor=", "/v1/evaluations?cursor=", "/v1/studies?cursor="] {
        let (status, body) = get(&c, s.url(path)).await;
        assert_eq!(status, 422, "{path}: {body}");
    }
    for matrix in [json!([]), json!([[]])] {
        let (status, body) = post(&c, s.url("/v1/games/solve"), &json!({"matrix": matrix})).await;
        assert_eq!(status, 422, "{matrix}: {body}");
    }
    // The compare page naming nothing is a page that says how to name runs.
    let r = exchange(c.get(s.url("/ui/compare"))).await;
    assert_eq!(r.status().as_u16(), 200);
    assert!(r.text().contains("No runs named"));

    // A study page's `significant` takes what the spec lists, nothing else; its pictures and
    // tests are of the game's own outcomes, so `invalid` is refused there.
    let study = json!({"episodes": 20, "methods": ["seek", "m2"], "vary": {"pursuers": [1, 2]}});
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "study", "params": study})).await;
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    let page = format!("/ui/studies/{}", job["result"]["study_id"]);
    for (query, status) in [
        ("?significant=1", 200),
        ("?significant=on", 200),
        ("?significant=AAA", 422),
        ("?outcome=timeout&test_outcome=reached", 200),
        ("?outcome=invalid", 422),
        ("?test_outcome=invalid", 422),
    ] {
        let r = exchange(c.get(s.url(&format!("{page}{query}")))).await;
        assert_eq!(r.status().as_u16(), status, "{query}");
    }
}
