//! api/openapi.yaml describes exactly the routes the server has.

mod common;

use std::collections::BTreeSet;

use common::*;

fn documented() -> BTreeSet<(String, String)> {
    let spec = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.yaml")).unwrap();
    let mut ops = BTreeSet::new();
    let mut in_paths = false;
    let mut path = None;
    for line in spec.lines() {
        if line == "paths:" {
            in_paths = true;
            continue;
        }
        if in_paths && !line.starts_with(' ') && !line.is_empty() {
            break;
        }
        if let Some(p) = line.strip_prefix("  ").filter(|l| !l.starts_with(' ')) {
            path = Some(p.trim_end_matches(':').to_string());
        } else if let Some(m) = line.strip_prefix("    ").filter(|l| !l.starts_with(' ')) {
            let method = m.trim_end_matches(':');
            if ["get", "post", "put", "delete", "patch"].contains(&method) {
                ops.insert((method.to_string(), path.clone().expect("a method under a path")));
            }
        }
    }
    ops
}

fn routed() -> BTreeSet<(String, String)> {
    pegq::server::ROUTES.iter().map(|&(method, path)| (method.to_string(), path.to_string())).collect()
}

#[test]
fn the_spec_lists_every_route_and_nothing_else() {
    let documented = documented();
    assert!(documented.len() >= 13, "{documented:?}");
    assert_eq!(documented, routed());
}

#[tokio::test(flavor = "multi_thread")]
async fn every_documented_operation_is_served() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    for (method, path) in documented() {
        let url = s.url(&path.replace("{id}", "1").replace("{index}", "0"));
        let request = if method == "get" { c.get(url) } else { c.post(url).json(&serde_json::json!({})) };
        // The answer (404 for the missing ids, 422 for the empty bodies) is itself documented;
        // a stream's body never ends, so only its route, status and media type are checked.
        let (status, body) = if path.ends_with("/events") {
            (stream(request).await.status().as_u16(), serde_json::Value::Null)
        } else {
            exchange(request).await.status_and_json()
        };
        assert_ne!(status, 405, "{method} {path}");
        assert!(!body.to_string().contains("no such route"), "{method} {path}: {body}");
    }
}

#[test]
fn the_contract_check_catches_bodies_statuses_and_routes_the_spec_does_not_allow() {
    let job = serde_json::json!({"id": 1, "name": null, "kind": "train", "status": "queued", "progress": {"done": 0, "total": 5},
        "params": {}, "error": null, "created_at": "x", "started_at": null, "finished_at": null, "result": null});
    contract::check("get", "http://h/v1/jobs/1", 200, Some(&job));
    let mut wrong = job.clone();
    wrong["result"] = serde_json::json!({"weights_id": 1, "evaluation_id": 2});
    for (method, url, status, body) in [
        ("get", "http://h/v1/jobs/1", 200, Some(wrong)),
        ("get", "http://h/v1/jobs/1", 418, None),
        ("delete", "http://h/v1/jobs/1", 200, None),
        ("get", "http://h/v1/nothing", 200, None),
    ] {
        let caught = std::panic::catch_unwind(|| contract::check(method, url, status, body.as_ref()));
        assert!(caught.is_err(), "{method} {url} {status} passed the contract check");
    }
    contract::check_media("get", "http://h/v1/jobs/1", 200, "application/json");
    contract::check_media("get", "http://h/ui/assets/pegq.css", 200, "text/css; charset=utf-8");
    let caught = std::panic::catch_unwind(|| contract::check_media("get", "http://h/v1/jobs/1", 200, "text/html"));
    assert!(caught.is_err(), "a job answered as HTML passed the media check");
}

/// The spec's enumerations are the code's own lists: the method table, and every named enum.
#[test]
fn the_specs_enumerations_are_the_method_table_and_the_named_enums() {
    use pegq::domain::{JobKind, JobStatus};
    use pegq::engine::dynamics::Outcome;
    use pegq::engine::params::CaptureCheck;
    use pegq::engine::policy::{Method, METHODS};
    use pegq::engine::pursuit::PursuitPolicy;

    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.yaml")).unwrap();
    let spec: serde_yaml::Value = serde_yaml::from_str(&text).unwrap();
    let schemas = &spec["components"]["schemas"];
    let listed = |schema: &serde_yaml::Value| -> Vec<String> {
        schema["enum"].as_sequence().expect("an enum").iter().map(|v| v.as_str().unwrap().to_string()).collect()
    };
    let names = |all: &[&str]| all.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    assert_eq!(listed(&schemas["Method"]), names(&METHODS.iter().map(|m| m.name).collect::<Vec<_>>()));
    assert_eq!(listed(&schemas["Outcome"]), names(&Outcome::ALL.map(Outcome::as_str)));
    assert_eq!(listed(&schemas["JobStatus"]), names(&JobStatus::ALL.map(JobStatus::as_str)));
    assert_eq!(listed(&schemas["JobKind"]), names(&JobKind::ALL.map(JobKind::as_str)));
    assert_eq!(listed(&schemas["Pursuit"]), names(&PursuitPolicy::ALL.map(PursuitPolicy::as_str)));
    let check = &schemas["GameParams"]["properties"]["capture_check"];
    assert_eq!(listed(check), names(&CaptureCheck::ALL.map(CaptureCheck::as_str)));
    // A study's method labels: every method, and M-1's learners.
    let pattern = schemas["MethodLabel"]["pattern"].as_str().unwrap();
    let alternatives: Vec<&str> = pattern.trim_start_matches("^(").trim_end_matches(")$").split('|').collect();
    for method in Method::ALL {
        assert!(alternatives.contains(&method.as_str()), "MethodLabel's pattern leaves out {method}");
    }
    assert!(alternatives.iter().any(|a| a.starts_with(&format!("{}:", Method::M1))), "{pattern}");
    // Every pattern that lists methods (the episode cursors' INDEX:METHOD, the labels) lists
    // exactly the method table's names beside its learner and policy forms.
    let mut patterns = Vec::new();
    collect_patterns(&spec, &mut patterns);
    let with_methods: Vec<&String> = patterns.iter().filter(|p| p.contains("|seek|")).collect();
    assert!(with_methods.len() >= 3, "the cursors and the labels: {with_methods:?}");
    let table: Vec<&str> = METHODS.iter().map(|m| m.name).collect();
    for pattern in with_methods {
        let group = pattern.split_once('(').and_then(|(_, rest)| rest.split_once(')')).map(|(g, _)| g).unwrap();
        let bare: Vec<&str> = group.split('|').filter(|a| a.chars().all(|c| c.is_ascii_alphanumeric())).collect();
        assert_eq!(bare, table, "{pattern} lists other methods than the table");
    }
}

/// Every `pattern` string anywhere in the spec.
fn collect_patterns(value: &serde_yaml::Value, out: &mut Vec<String>) {
    match value {
        serde_yaml::Value::Mapping(map) => {
            for (key, v) in map {
                match (key.as_str(), v.as_str()) {
                    (Some("pattern"), Some(pattern)) => out.push(pattern.to_string()),
                    _ => collect_patterns(v, out),
                }
            }
        }
        serde_yaml::Value::Sequence(items) => items.iter().for_each(|v| collect_patterns(v, out)),
        _ => {}
    }
}

/// The spec names every embedded asset the server has, and each (and /favicon.ico) answers
/// with its own type through the contract check.
#[tokio::test(flavor = "multi_thread")]
async fn every_asset_is_named_by_the_spec_and_served() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.yaml")).unwrap();
    let spec: serde_yaml::Value = serde_yaml::from_str(&text).unwrap();
    let name = &spec["paths"]["/ui/assets/{name}"]["get"]["parameters"][0];
    assert_eq!(name["name"].as_str(), Some("name"));
    let listed: Vec<&str> = name["schema"]["enum"].as_sequence().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    let served: Vec<&str> = pegq::server::pages::ASSETS.iter().map(|&(name, ..)| name).collect();
    assert_eq!(listed, served);

    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    let icon =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/src/server/pages/assets/favicon.svg")).unwrap();
    let mut paths: Vec<(String, &str)> =
        pegq::server::pages::ASSETS.iter().map(|&(name, kind, _)| (format!("/ui/assets/{name}"), kind)).collect();
    paths.push(("/favicon.ico".into(), "image/svg+xml"));
    for (path, kind) in paths {
        let response = exchange(c.get(s.url(&path))).await;
        let content_type = response.headers()[reqwest::header::CONTENT_TYPE].to_str().unwrap().to_string();
        let text = response.text();
        contract::check_media("get", &s.url(&path), 200, &content_type);
        contract::check("get", &s.url(&path), 200, None);
        assert_eq!(content_type, kind, "{path}");
        assert!(!text.is_empty(), "{path}");
        if kind == "image/svg+xml" {
            assert_eq!(text, icon, "{path}");
        }
    }
}
