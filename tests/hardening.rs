//! The defects found by trying pegq as a new user and as an attacker would, each fixed at the
//! root: tokens on every route, admission limits, short errors, start-up checks, bounded flags.

mod common;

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
        let r = c.get(s.url(path)).send().await.unwrap();
        assert_eq!(r.status().as_u16(), 401, "GET {path} without a token");
        let body: Value = r.json().await.unwrap();
        assert_eq!(body["error"]["code"], "unauthorized");
        let r = c.get(s.url(path)).bearer_auth("wrong").send().await.unwrap();
        assert_eq!(r.status().as_u16(), 401, "GET {path} with a wrong token");
    }
    assert_eq!(c.get(s.url("/healthz")).send().await.unwrap().status().as_u16(), 200);
    // The read token reads, and only reads.
    let r = c.get(s.url("/v1/jobs")).bearer_auth("l00k").send().await.unwrap();
    assert_eq!(r.status().as_u16(), 200);
    let r = c.post(s.url("/v1/games/solve")).bearer_auth("l00k").json(&solve).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 403);
    let r = c.post(s.url("/v1/jobs")).bearer_auth("l00k").json(&json!({"kind": "train"})).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 403);
    // The API token does everything; the scheme is case-insensitive.
    let r =
        c.post(s.url("/v1/games/solve")).header("authorization", "bearer s3cret").json(&solve).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 200);
    let r = c.get(s.url("/metrics")).header("authorization", "BEARER s3cret").send().await.unwrap();
    assert_eq!(r.status().as_u16(), 200);
    let r = c.post(s.url("/v1/games/solve")).json(&solve).send().await.unwrap();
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
    let r = c.post(s.url("/v1/jobs")).json(&long).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 429);
    assert_eq!(r.headers()["retry-after"], "10");
    let body: Value = r.json().await.unwrap();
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
    let r = c.post(s.url("/v1/jobs")).json(&json!({"kind": "train", "params": params})).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 422);
    let text = r.text().await.unwrap();
    assert!(text.len() < 2_000, "a {} byte error for a 500 KB key", text.len());
    let r = c.get(s.url(&format!("/v1/jobs?status={}", "x".repeat(8_000)))).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 422);
    assert!(r.text().await.unwrap().len() < 2_000);
}

#[tokio::test(flavor = "multi_thread")]
async fn smaller_defects_of_the_api() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("pegq.db");
    let s = ServerProcess::start(&db, &[], &[]);
    let c = client();
    // Duplicate keys are malformed, not "last one wins".
    let body = r#"{"kind":"train","params":{"seed":1},"kind":"evaluate"}"#;
    let r = c.post(s.url("/v1/jobs")).header("content-type", "application/json").body(body).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 400);
    let err: Value = r.json().await.unwrap();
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

#[test]
fn bad_output_paths_are_refused_before_the_run() {
    let started = std::time::Instant::now();
    for args in [
        vec!["eval", "--episodes", "1000000", "--trajectory", "/nonexistent/dir/t.json"],
        vec!["train", "--episodes", "1000000", "--out", "/nonexistent/dir/w.json"],
        vec!["train", "--episodes", "1000000", "--out", "/tmp"],
    ] {
        let out = pegq(&args, &[]);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let flag = if args[0] == "eval" { "--trajectory" } else { "--out" };
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(flag),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // A million episodes would take minutes: the refusals came before any of them.
    assert!(started.elapsed() < std::time::Duration::from_secs(60));
    let out = pegq(&["reproduce", "--training-episodes", "0"], &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--training-episodes"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn trajectories_are_bounded_before_they_are_computed_and_downsampled_on_request() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    let params = json!({"methods": ["m3"], "pursuers": 2, "grid": 6, "episodes": 4, "seed": 3});
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": params})).await;
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    let e = job["result"]["evaluation_id"].as_i64().unwrap();
    let url = |query: &str| s.url(&format!("/v1/evaluations/{e}/episodes/1/trajectory{query}"));
    let (status, full) = get(&c, url("")).await;
    assert_eq!(status, 200, "{full}");
    let stages = full["stages"].as_u64().unwrap() as usize;
    assert!(stages > 20, "a game long enough to downsample: {stages}");
    let all = full["trajectory"]["evader"].as_array().unwrap();
    assert_eq!((all.len(), full["trajectory"]["stride"].as_u64()), (stages + 1, Some(1)));
    // Every 5th stage and the last.
    let (_, sampled) = get(&c, url("?stride=5")).await;
    let every5 = sampled["trajectory"]["evader"].as_array().unwrap();
    assert_eq!(every5.len(), stages.div_ceil(5) + 1);
    for (j, p) in every5.iter().enumerate().take(every5.len() - 1) {
        assert_eq!(p, &all[5 * j]);
    }
    assert_eq!(every5.last(), all.last());
    assert_eq!(sampled["trajectory"]["pursuers"].as_array().unwrap().len(), every5.len());
    assert_eq!(sampled["stages"], full["stages"]);
    // max_points picks the stride itself.
    let (_, small) = get(&c, url("?max_points=30")).await;
    let points = small["trajectory"]["evader"].as_array().unwrap().len() * 3;
    assert!(points <= 30 && small["trajectory"]["stride"].as_u64().unwrap() > 1, "{small}");
    assert_eq!(small["trajectory"]["evader"].as_array().unwrap().last(), all.last());
    let (status, err) = get(&c, url("?stride=1&max_points=30")).await;
    assert_eq!((status, err["error"]["field"].as_str()), (422, Some("stride")), "{err}");
    for query in ["?stride=0", "?max_points=0", "?max_points=99999999"] {
        assert_eq!(get(&c, url(query)).await.0, 422, "{query}");
    }
    // An evaluation whose replays could run to billions of player-stages is refused at once.
    let huge = json!({"methods": ["seek"], "pursuers": 1000, "max_time": 24999, "episodes": 1,
                      "initial_conditions": {"evader": [0, 0], "target": [1e6, 1e6],
                      "pursuers": vec![[1e8, 1e8]; 1000]}});
    let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": huge})).await;
    assert_eq!(status, 202, "{job}");
    let e = job["result"]["evaluation_id"].as_i64().unwrap();
    post(&c, s.url(&format!("/v1/jobs/{}/cancel", job["id"])), &json!({})).await;
    let started = std::time::Instant::now();
    let (status, err) = get(&c, s.url(&format!("/v1/evaluations/{e}/episodes/0/trajectory"))).await;
    assert_eq!((status, err["error"]["field"].as_str()), (422, Some("index")), "{err}");
    assert!(started.elapsed() < std::time::Duration::from_secs(5));
}

#[tokio::test(flavor = "multi_thread")]
async fn a_full_database_fails_the_job_and_keeps_the_server_and_earlier_results() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--max-database-mib", "2"], &[]);
    let c = client();
    let small = json!({"methods": ["seek"], "grid": 2, "pursuers": 1, "episodes": 100, "seed": 1});
    let (_, first) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": small})).await;
    let first = wait_finished(&c, &s, first["id"].as_i64().unwrap()).await;
    assert_eq!(first["status"], "succeeded");
    let (_, before) = get(&c, s.url(&format!("/v1/evaluations/{}", first["result"]["evaluation_id"]))).await;
    // Far more episode rows than 2 MiB hold.
    let big = json!({"methods": ["seek", "m3"], "grid": 2, "pursuers": 1, "episodes": 400000, "seed": 2});
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": big})).await;
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "failed", "{job}");
    assert!(job["error"].as_str().unwrap().contains("full"), "{job}");
    assert_eq!(get(&c, s.url("/healthz")).await.0, 200);
    let (_, after) = get(&c, s.url(&format!("/v1/evaluations/{}", first["result"]["evaluation_id"]))).await;
    assert_eq!(after, before, "earlier results are intact");
}

#[test]
fn unusable_database_files_stop_start_up_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let corrupt = dir.path().join("corrupt.db");
    std::fs::write(&corrupt, vec![0x5a; 8192]).unwrap();
    let url = format!("sqlite://{}", corrupt.display());
    let out = pegq(&["serve", "--addr", "127.0.0.1:0", "--database", &url], &[]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&corrupt.display().to_string()) && err.contains("not a database"), "{err}");
    // Read-only (a file mode would not stop root, which CI runs as; the URL's mode does).
    let empty = dir.path().join("empty.db");
    let url = format!("sqlite://{}?mode=ro", empty.display());
    std::fs::write(&empty, b"").unwrap();
    let out = pegq(&["serve", "--addr", "127.0.0.1:0", "--database", &url], &[]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&empty.display().to_string()) && err.contains("readonly"), "{err}");
}

#[tokio::test(flavor = "multi_thread")]
async fn writes_need_json_and_a_caller_of_this_origin() {
    let dir = tempfile::tempdir().unwrap();
    // No token (the default): only the origin rules stand between another site and a write.
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--max-concurrent-jobs", "1"], &[]);
    let c = client();
    let train = json!({"kind": "train", "params": {"episodes": 3000000}});
    let (status, job) = post(&c, s.url("/v1/jobs"), &train).await;
    assert_eq!(status, 202, "a plain JSON client (curl, a script) writes as before");
    let running = job["id"].as_i64().unwrap();
    // Running before the refused cancels, so that one taking effect would show.
    wait_for(&c, &s, running, |j| j["status"] == "running").await;
    let host = s.base.strip_prefix("http://").unwrap().to_string();
    let body = train.to_string();
    let cancel = s.url(&format!("/v1/jobs/{running}/cancel"));
    let jobs = s.url("/v1/jobs");

    // What another site's page can send without asking first: a text/plain or form body, an
    // Origin of its own, Sec-Fetch-Site: cross-site.
    let refused: Vec<(reqwest::RequestBuilder, u16)> = vec![
        (c.post(&jobs).header("content-type", "text/plain").body(body.clone()), 415),
        (c.post(&jobs).header("content-type", "application/x-www-form-urlencoded").body(body.clone()), 415),
        (c.post(&jobs).body(body.clone()), 415),
        (c.post(&jobs).json(&train).header("origin", "http://evil.example"), 403),
        (c.post(&jobs).json(&train).header("origin", "null"), 403),
        (c.post(&jobs).json(&train).header("origin", format!("http://{host}.evil.example")), 403),
        (c.post(&jobs).json(&train).header("sec-fetch-site", "cross-site"), 403),
        (c.post(&jobs).json(&train).header("sec-fetch-site", "same-site"), 403),
        (c.post(&cancel).header("origin", "http://evil.example"), 403),
        (c.post(&cancel).header("sec-fetch-site", "cross-site"), 403),
        (c.post(&cancel).header("content-type", "text/plain").body("{}"), 415),
    ];
    for (request, expected) in refused {
        let request = request.build().unwrap();
        let described = format!("{:?} {:?}", request.headers(), request.body().and_then(|b| b.as_bytes()));
        let url = request.url().to_string();
        let (status, error) = checked("post", &url, c.execute(request).await.unwrap()).await;
        assert_eq!(status, expected, "{described}: {error}");
        let code = if expected == 403 { "forbidden" } else { "unsupported_media_type" };
        assert_eq!(error["error"]["code"], code, "{error}");
    }
    let (_, list) = get(&c, s.url("/v1/jobs")).await;
    assert_eq!(list["jobs"].as_array().unwrap().len(), 1, "a refused write queued a job: {list}");
    let (_, job) = get(&c, s.url(&format!("/v1/jobs/{running}"))).await;
    assert_eq!(job["status"], "running", "a refused cancel cancelled: {job}");

    // This server's own origin, a JSON type with parameters, and an empty cancel are fine.
    let r = c
        .post(&jobs)
        .header("content-type", "application/json; charset=utf-8")
        .header("origin", format!("http://{host}"))
        .header("sec-fetch-site", "same-origin")
        .body(json!({"kind": "train", "params": {"episodes": 5}}).to_string())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 202);
    let r = c.post(&cancel).header("origin", format!("http://{host}")).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 202);
}

#[tokio::test(flavor = "multi_thread")]
async fn sign_in_redirects_only_to_paths_of_this_server() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[("PEGQ_API_TOKEN", "s3cret")]);
    let c = reqwest::Client::builder().redirect(reqwest::redirect::Policy::none()).build().unwrap();
    for (next, expected) in [
        ("/%09/evil.example/", "/"),
        ("/%0A/evil.example/", "/"),
        ("/%0D%0ASet-Cookie:%20x=1", "/"),
        ("//evil.example/", "/"),
        ("/%5Cevil.example", "/"),
        ("https://evil.example/", "/"),
        ("/ui/studies/1?x=fixed", "/ui/studies/1?x=fixed"),
    ] {
        let r = c
            .post(s.url("/ui/login"))
            .header("content-type", "application/x-www-form-urlencoded")
            .body(format!("token=s3cret&next={next}"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status().as_u16(), 303, "next={next}");
        assert_eq!(r.headers()["location"], expected, "next={next}");
        assert_eq!(r.headers().get_all("set-cookie").iter().count(), 1, "next={next}");
    }
}

#[test]
fn a_study_csv_never_overwrites_its_spec() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("study.json");
    let text = r#"{"episodes": 20, "methods": ["seek"], "vary": {"pursuers": [2, 3]}}"#;
    std::fs::write(&spec, text).unwrap();
    let spec_arg = spec.to_str().unwrap();
    let same = dir.path().join(".").join("study.json");
    for csv in [spec_arg, same.to_str().unwrap()] {
        let out = pegq(&["study", "--spec", spec_arg, "--csv", csv, "--quiet"], &[]);
        assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
        assert!(String::from_utf8_lossy(&out.stderr).contains("--csv"));
        assert_eq!(std::fs::read_to_string(&spec).unwrap(), text, "the spec is untouched");
    }
    let csv = dir.path().join("cells.csv");
    let out = pegq(&["study", "--spec", spec_arg, "--csv", csv.to_str().unwrap(), "--quiet"], &[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(std::fs::read_to_string(&csv).unwrap().lines().count() > 2);
}

async fn names_cursors_and_query_parameters(s: &ServerProcess) {
    let c = client();
    // Names the store or a picture cannot hold.
    for name in ["a\u{0}b", "tab\there", "bell\u{7}"] {
        let study = json!({"kind": "study", "params": {"name": name, "episodes": 10, "methods": ["seek"]}});
        let (status, error) = post(&c, s.url("/v1/jobs"), &study).await;
        assert_eq!((status, error["error"]["field"].as_str()), (422, Some("name")), "{name:?}: {error}");
    }
    let study = json!({"kind": "study", "params": {"name": "a <b> & \"c\"", "episodes": 20, "methods": ["seek", "m3"],
                       "vary": {"pursuers": [2, 3], "grid": [3, 4]}}});
    let (status, job) = post(&c, s.url("/v1/jobs"), &study).await;
    assert_eq!(status, 202, "{job}");
    let job = wait_finished(&c, s, job["id"].as_i64().unwrap()).await;
    let study_id = job["result"]["study_id"].as_i64().unwrap();
    for picture in ["plot.svg", "heatmap.svg"] {
        let r = c.get(s.url(&format!("/v1/studies/{study_id}/{picture}"))).send().await.unwrap();
        assert_eq!(r.status().as_u16(), 200, "{picture}");
        let svg = r.text().await.unwrap();
        roxmltree::Document::parse(&svg).unwrap_or_else(|e| panic!("{picture} is not XML: {e}"));
    }
    // An M-1-only study is a study.
    let alone =
        json!({"kind": "study", "params": {"episodes": 10, "methods": ["m1"], "train": {"seeds": 1, "episodes": 5}}});
    assert_eq!(post(&c, s.url("/v1/jobs"), &alone).await.0, 202);
    // vary without nulls or repeats; weights pooled once.
    for (params, field) in [
        (json!({"methods": ["seek"], "vary": {"pursuers": [2, null]}}), "vary.pursuers"),
        (json!({"methods": ["seek"], "vary": {"grid": [3, 3]}}), "vary.grid"),
    ] {
        let (status, error) = post(&c, s.url("/v1/jobs"), &json!({"kind": "study", "params": params})).await;
        assert_eq!((status, error["error"]["field"].as_str()), (422, Some(field)), "{error}");
    }
    let (_, training) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"episodes": 20}})).await;
    let training = wait_finished(&c, s, training["id"].as_i64().unwrap()).await;
    let w = training["result"]["weights_id"].as_i64().unwrap();
    let pooled = json!({"kind": "study", "params": {"episodes": 10, "methods": ["m1"], "weights_ids": [w, w]}});
    let (status, error) = post(&c, s.url("/v1/jobs"), &pooled).await;
    assert_eq!((status, error["error"]["field"].as_str()), (422, Some("weights_ids")), "{error}");

    // Cursors beyond what any id or index can be; parameters given twice.
    let (_, evaluation) =
        post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": {"methods": ["seek"], "episodes": 30}}))
            .await;
    let evaluation = wait_finished(&c, s, evaluation["id"].as_i64().unwrap()).await;
    let e = evaluation["result"]["evaluation_id"].as_i64().unwrap();
    for path in [
        format!("/v1/evaluations/{e}/episodes?cursor=9223372036854775808:seek"),
        format!("/v1/evaluations/{e}/episodes?cursor=18446744073709551615:seek"),
        "/v1/jobs?cursor=9223372036854775808".to_string(),
        "/v1/evaluations?cursor=18446744073709551616".to_string(),
    ] {
        let (status, body) = get(&c, s.url(&path)).await;
        assert_eq!((status, body["error"]["field"].as_str()), (422, Some("cursor")), "{path}: {body}");
    }
    for path in [
        format!("/v1/evaluations/{e}/episodes?limit=5&limit=6"),
        format!("/v1/evaluations/{e}/episodes?outcome=captured&outcome=reached"),
        "/v1/jobs?status=queued&status=running".to_string(),
        "/v1/weights?limit=1&limit=2".to_string(),
    ] {
        let (status, body) = get(&c, s.url(&path)).await;
        assert_eq!(status, 422, "{path}: {body}");
        assert!(body["error"]["message"].as_str().unwrap().contains("more than once"), "{path}: {body}");
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn names_cursors_and_query_parameters_are_checked() {
    let db = TestDb::sqlite();
    names_cursors_and_query_parameters(&db.start(&[], &[])).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn names_cursors_and_query_parameters_are_checked_on_postgres() {
    let Some(db) = TestDb::postgres().await else { return };
    names_cursors_and_query_parameters(&db.start(&[], &[])).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn stored_weights_of_another_evader_speed_are_named_in_the_cell() {
    let db = TestDb::sqlite();
    let s = db.start(&[], &[]);
    let c = client();
    let train = json!({"kind": "train", "params": {"episodes": 20, "evader_speed": 1.0}});
    let (_, training) = post(&c, s.url("/v1/jobs"), &train).await;
    let training = wait_finished(&c, &s, training["id"].as_i64().unwrap()).await;
    let w = training["result"]["weights_id"].as_i64().unwrap();
    let study = json!({"kind": "study", "params": {"episodes": 20, "methods": ["m1", "seek"], "weights_ids": [w],
                       "vary": {"evader_speed": [0.9, 1.0]}}});
    let (status, job) = post(&c, s.url("/v1/jobs"), &study).await;
    assert_eq!(status, 202, "{job}");
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    let (_, study) = get(&c, s.url(&format!("/v1/studies/{}", job["result"]["study_id"]))).await;
    let cells = study["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 2, "one cell per evader speed: {study}");
    for cell in cells {
        let speed = cell["setting"]["evader_speed"].as_f64().unwrap();
        let m1 =
            cell["evaluations"].as_array().unwrap().iter().find(|e| e["weights_id"] == w).expect("M-1's evaluation");
        let expected = if speed == 1.0 { Value::Null } else { json!(1.0) };
        assert_eq!(m1["trained_evader_speed"], expected, "cell at speed {speed}: {m1}");
    }
}
