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

fn url_of(s: &ServerProcess, path: &str) -> String {
    s.url(&path.replace("{id}", "1").replace("{index}", "0"))
}

#[tokio::test(flavor = "multi_thread")]
async fn every_documented_operation_is_served() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    for (method, path) in documented() {
        let url = s.url(&path.replace("{id}", "1").replace("{index}", "0"));
        let request = if method == "get" { c.get(url) } else { c.post(url).json(&serde_json::json!({})) };
        let response = request.send().await.unwrap();
        // The answer (404 for the missing ids, 422 for the empty bodies) is itself documented.
        let (status, body) = checked(&method, &url_of(&s, &path), response).await;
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
}
