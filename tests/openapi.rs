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
    let source = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/src/server/mod.rs")).unwrap();
    let mut ops = BTreeSet::new();
    for line in source.lines().map(str::trim).filter(|l| l.starts_with(".route(\"")) {
        let rest = &line[".route(\"".len()..];
        let (path, handlers) = rest.split_once('"').unwrap();
        for method in ["get", "post", "put", "delete", "patch"] {
            if handlers.contains(&format!("{method}(")) {
                ops.insert((method.to_string(), path.to_string()));
            }
        }
    }
    ops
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
        let response = request.send().await.unwrap();
        let status = response.status().as_u16();
        let body = response.text().await.unwrap();
        assert_ne!(status, 405, "{method} {path}");
        assert!(!body.contains("no such route"), "{method} {path}: {body}");
    }
}
