//! The defects found by trying pegq as a new user and as an attacker would, each fixed at the
//! root: tokens on every route, admission limits, short errors, start-up checks, bounded flags.

#[path = "../common/mod.rs"]
mod common;
mod files;
mod requests;

use std::process::Command;

use common::*;
use serde_json::{json, Value};

fn pegq(args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pegq"))
        .args(args)
        .env_remove("PEGQ_API_TOKEN")
        .env_remove("PEGQ_READ_TOKEN")
        .envs(env.iter().copied())
        .output()
        .unwrap()
}

#[tokio::test(flavor = "multi_thread")]
async fn tokens_protect_every_route_but_healthz() {
    let dir = tempfile::tempdir().unwrap();
    let env = [("PEGQ_API_TOKEN", "s3cret"), ("PEGQ_READ_TOKEN", "l00k")];
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &env);
    let c = client();
    let solve = json!({"matrix": [[1, 2], [3, 0]]});
    for path in ["/v1/jobs", "/v1/weights", "/v1/evaluations", "/v1/studies", "/v1/jobs/1", "/metrics"] {
        let r = exchange(c.get(s.url(path))).await;
        assert_eq!(r.status().as_u16(), 401, "GET {path} without a token");
        let body: Value = r.json();
        assert_eq!(body["error"]["code"], "unauthorized");
        let r = exchange(c.get(s.url(path)).bearer_auth("wrong")).await;
        assert_eq!(r.status().as_u16(), 401, "GET {path} with a wrong token");
    }
    assert_eq!(exchange(c.get(s.url("/healthz"))).await.status().as_u16(), 200);
    // The read token reads, and only reads.
    let r = exchange(c.get(s.url("/v1/jobs")).bearer_auth("l00k")).await;
    assert_eq!(r.status().as_u16(), 200);
    let r = exchange(c.post(s.url("/v1/games/solve")).bearer_auth("l00k").json(&solve)).await;
    assert_eq!(r.status().as_u16(), 403);
    let r = exchange(c.post(s.url("/v1/jobs")).bearer_auth("l00k").json(&json!({"kind": "train"}))).await;
    assert_eq!(r.status().as_u16(), 403);
    // The API token does everything; the scheme is case-insensitive.
    let r = exchange(c.post(s.url("/v1/games/solve")).header("authorization", "bearer s3cret").json(&solve)).await;
    assert_eq!(r.status().as_u16(), 200);
    let r = exchange(c.get(s.url("/metrics")).header("authorization", "BEARER s3cret")).await;
    assert_eq!(r.status().as_u16(), 200);
    let r = exchange(c.post(s.url("/v1/games/solve")).json(&solve)).await;
    assert_eq!(r.status().as_u16(), 401);
}

#[test]
fn empty_or_lonely_tokens_refuse_to_start() {
    let dir = tempfile::tempdir().unwrap();
    let db = format!("sqlite://{}", dir.path().join("x.db").display());
    let args = ["serve", "--addr", "127.0.0.1:0", "--database", &db];
    let out = pegq(&args, &[("PEGQ_API_TOKEN", "")]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("PEGQ_API_TOKEN is set but empty"));
    let out = pegq(&args, &[("PEGQ_READ_TOKEN", "r")]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("PEGQ_READ_TOKEN"));
    assert!(!dir.path().join("x.db").exists(), "refused before creating a database");
}

#[test]
fn start_up_refuses_bad_addresses_and_databases_before_creating_anything() {
    let dir = tempfile::tempdir().unwrap();
    let db_path = dir.path().join("never.db");
    let db = format!("sqlite://{}", db_path.display());
    let out = pegq(&["serve", "--addr", "nowhere.invalid:99999", "--database", &db], &[]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--addr"));
    let out = pegq(&["serve", "--database", "mysql://root@127.0.0.1/x"], &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown database scheme 'mysql'"));
    // A PostgreSQL server that does not answer: the error names the URL.
    let closed = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let url = format!("postgres://postgres@127.0.0.1:{closed}/x");
    let out = pegq(&["serve", "--addr", "127.0.0.1:0", "--database", &url], &[]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains(&url), "{}", String::from_utf8_lossy(&out.stderr));
    // A port already in use: the error names it and no database file is left behind.
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let out = pegq(&["serve", "--addr", &addr, "--database", &db], &[]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains(&addr), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(!db_path.exists());
    for (flag, value) in [
        ("--workers", "100000"),
        ("--workers", "0"),
        ("--max-episodes", "0"),
        ("--max-queued-jobs", "0"),
        ("--unit-episodes", "1000"),
        ("--unit-episodes", "0"),
    ] {
        let out = pegq(&["serve", flag, value, "--database", &db], &[]);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(flag),
            "{flag}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let out = pegq(&["eval", "--threads", "100000"], &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--threads"));
}

#[tokio::test(flavor = "multi_thread")]
async fn localhost_names_are_resolved() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("pegq.db");
    let mut child = Command::new(env!("CARGO_BIN_EXE_pegq"))
        .args(["serve", "--addr", "localhost:0", "--database", &format!("sqlite://{}", db.display())])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(&mut std::io::BufReader::new(child.stdout.take().unwrap()), &mut line).unwrap();
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(line.starts_with("pegq listening on http://"), "{line}");
}

#[tokio::test(flavor = "multi_thread")]
async fn a_full_queue_answers_429_with_retry_after() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(
        &dir.path().join("pegq.db"),
        &["--max-concurrent-jobs", "1", "--max-queued-jobs", "2"],
        &[],
    );
    let c = client();
    let long = json!({"kind": "evaluate", "params": {"methods": ["m3"], "episodes": 5000000}});
    let (_, running) = post(&c, s.url("/v1/jobs"), &long).await;
    wait_for(&c, &s, running["id"].as_i64().unwrap(), |j| j["status"] == "running").await;
    for _ in 0..2 {
        assert_eq!(post(&c, s.url("/v1/jobs"), &long).await.0, 202);
    }
    let r = exchange(c.post(s.url("/v1/jobs")).json(&long)).await;
    assert_eq!(r.status().as_u16(), 429);
    assert_eq!(r.headers()["retry-after"], "10");
    let body: Value = r.json();
    assert_eq!(body["error"]["code"], "queue_full");
    // Cancelling a queued job makes room again.
    let (_, jobs) = get(&c, s.url("/v1/jobs?status=queued")).await;
    let queued = jobs["jobs"][0]["id"].as_i64().unwrap();
    post(&c, s.url(&format!("/v1/jobs/{queued}/cancel")), &json!({})).await;
    assert_eq!(post(&c, s.url("/v1/jobs"), &long).await.0, 202);
    post(&c, s.url(&format!("/v1/jobs/{}/cancel", running["id"])), &json!({})).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn errors_quote_only_a_short_prefix_of_the_input() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    let huge = "k".repeat(500_000);
    let mut params = serde_json::Map::new();
    params.insert(huge.clone(), json!(1));
    let r = exchange(c.post(s.url("/v1/jobs")).json(&json!({"kind": "train", "params": params}))).await;
    assert_eq!(r.status().as_u16(), 422);
    let text = r.text();
    assert!(text.len() < 2_000, "a {} byte error for a 500 KB key", text.len());
    let r = exchange(c.get(s.url(&format!("/v1/jobs?status={}", "x".repeat(8_000))))).await;
    assert_eq!(r.status().as_u16(), 422);
    assert!(r.text().len() < 2_000);
}

#[tokio::test(flavor = "multi_thread")]
async fn smaller_defects_of_the_api() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("pegq.db");
    let s = ServerProcess::start(&db, &[], &[]);
    let c = client();
    // Duplicate keys are malformed, not "last one wins".
    let body = r#"{"kind":"train","params":{"seed":1},"kind":"evaluate"}"#;
    let r = exchange(c.post(s.url("/v1/jobs")).header("content-type", "application/json").body(body)).await;
    assert_eq!(r.status().as_u16(), 400);
    let err: Value = r.json();
    assert!(err["error"]["message"].as_str().unwrap().contains("duplicate key 'kind'"), "{err}");
    // weights_id without m1 is a mistake, not silently dropped.
    let (status, err) =
        post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": {"methods": ["m2"], "weights_id": 1}})).await;
    assert_eq!((status, err["error"]["field"].as_str()), (422, Some("weights_id")), "{err}");
    for (query, field) in [("/v1/jobs?cursor=-5", "cursor"), ("/v1/evaluations?evader_speed=NaN", "evader_speed")] {
        let (status, err) = get(&c, s.url(query)).await;
        assert_eq!((status, err["error"]["field"].as_str()), (422, Some(field)), "{query}: {err}");
    }
    // Huge numbers are refused where they are written, never stored as null.
    let (status, err) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"evader_speed": 1e308}})).await;
    assert_eq!((status, err["error"]["field"].as_str()), (422, Some("evader_speed")), "{err}");
    let (status, err) =
        post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"max_episodes": 20000000}})).await;
    assert_eq!((status, err["error"]["field"].as_str()), (422, Some("max_episodes")), "{err}");
    let (status, err) =
        post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"dt": 100, "max_time": 1}})).await;
    assert_eq!((status, err["error"]["field"].as_str()), (422, Some("dt")), "{err}");
    // Games of any finite size up to the cap are solved right; beyond, a 422.
    let (status, sol) =
        post(&c, s.url("/v1/games/solve"), &json!({"matrix": [[1e308, -1e308], [-1e308, 1e308]]})).await;
    assert_eq!((status, sol["value"].as_f64()), (200, Some(0.0)), "{sol}");
    let big = vec![vec![1.0; 101]; 100];
    let (status, err) = post(&c, s.url("/v1/games/solve"), &json!({"matrix": big})).await;
    assert_eq!((status, err["error"]["field"].as_str()), (422, Some("matrix")), "{err}");
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"episodes": 5}})).await;
    wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    drop(s);
    // Logs written to a file carry no colour codes.
    let log = std::fs::read_to_string(db.with_extension("log")).unwrap();
    assert!(log.contains("job queued"), "{log}");
    assert!(!log.contains('\u{1b}'), "escape codes in a log file");
}
