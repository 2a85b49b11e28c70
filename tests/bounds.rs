//! Bounded work per request: a job's total work and resolved size are capped, its units are
//! few enough to insert in one short transaction, concurrent submissions never overfill the
//! queue, a wrong request is told so even when the queue is full, no submission makes another
//! job fail, and a database that does not answer gets a prompt 503.
//!
//! The PostgreSQL tests need PEGQ_TEST_POSTGRES (default the local server); without one they
//! print that they were skipped, unless PEGQ_REQUIRE_POSTGRES=1 (set by `.ci/run`).

mod common;

use std::time::{Duration, Instant};

use common::*;
use serde_json::{json, Value};

/// The 615-byte study of the report: 1000 cells of 1e7 episodes and 200 training seeds,
/// two trillion games.
fn enormous_study() -> Value {
    let pursuers: Vec<u64> = (1..=10).collect();
    let radii: Vec<f64> = (1..=10).map(|k| 0.01 * k as f64).collect();
    let grids: Vec<u64> = (1..=10).collect();
    json!({"kind": "study", "params": {"episodes": 10000000, "methods": ["m1", "m2", "m3", "seek"],
        "vary": {"pursuers": pursuers, "capture_radius": radii, "grid": grids}, "train": {"seeds": 200}}})
}

/// 20 KB that resolve to megabytes: a game of 1000 pursuers with 1000 speeds, repeated in
/// each of 200 training runs.
fn bloated_study() -> Value {
    let speeds = vec![1.0; 1000];
    json!({"kind": "study", "params": {"episodes": 10, "methods": ["m1"],
        "train": {"seeds": 200, "episodes": 10, "pursuers": 1000, "pursuer_speeds": speeds}}})
}

/// A study that is allowed but large: 100 cells of a million episodes.
fn large_study() -> Value {
    let pursuers: Vec<u64> = (1..=100).collect();
    json!({"kind": "study", "params": {"episodes": 1000000, "methods": ["seek"], "vary": {"pursuers": pursuers}}})
}

#[tokio::test(flavor = "multi_thread")]
async fn a_job_is_bounded_in_its_work_and_its_resolved_size() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--api-only", "--max-job-work", "3000000"], &[]);
    let c = client();
    let started = Instant::now();
    let (status, error) = post(&c, s.url("/v1/jobs"), &enormous_study()).await;
    assert_eq!(status, 422, "{}", error["error"]);
    assert_eq!(error["error"]["field"], "params");
    let message = error["error"]["message"].as_str().unwrap();
    assert!(message.contains("--max-job-work") && message.contains("3000000"), "{message}");
    assert!(started.elapsed() < Duration::from_secs(30), "refusing took {:?}", started.elapsed());

    let (status, error) = post(&c, s.url("/v1/jobs"), &bloated_study()).await;
    assert_eq!(status, 422, "{}", error["error"]);
    assert_eq!(error["error"]["field"], "params");
    assert!(error["error"]["message"].as_str().unwrap().contains("bytes"), "{error}");

    // Work is episodes x methods (each M-1 run its own method), plus training episodes.
    let evaluation =
        |episodes: u64| json!({"kind": "evaluate", "params": {"methods": ["m2", "m3", "seek"], "episodes": episodes}});
    assert_eq!(post(&c, s.url("/v1/jobs"), &evaluation(1_000_000)).await.0, 202);
    assert_eq!(post(&c, s.url("/v1/jobs"), &evaluation(1_000_001)).await.0, 422);
    let training = |max: u64| json!({"kind": "train", "params": {"episodes": 100, "max_episodes": max}});
    assert_eq!(post(&c, s.url("/v1/jobs"), &training(3_000_000)).await.0, 202);
    assert_eq!(post(&c, s.url("/v1/jobs"), &training(3_000_001)).await.0, 422);
    let study = |seeds: u64| {
        json!({"kind": "study", "params": {"episodes": 100000, "methods": ["m1", "seek"], "vary": {"pursuers": [2, 3]},
               "train": {"seeds": seeds, "episodes": 1000, "max_episodes": 2000}}})
    };
    // 2 cells x 100,000 x (1 + seeds) + seeds x 2,000 (one speed: the runs serve both cells).
    assert_eq!(post(&c, s.url("/v1/jobs"), &study(13)).await.0, 202, "2,826,000 games");
    assert_eq!(post(&c, s.url("/v1/jobs"), &study(14)).await.0, 422, "3,028,000 games");
    let (_, jobs) = get(&c, s.url("/v1/jobs")).await;
    assert_eq!(jobs["jobs"].as_array().unwrap().len(), 3, "only the jobs within the bounds were queued");
}

#[tokio::test(flavor = "multi_thread")]
async fn concurrent_submissions_never_overfill_the_queue_and_wrong_ones_get_422() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--api-only", "--max-queued-jobs", "5"], &[]);
    let c = client();
    let job = json!({"kind": "train", "params": {"episodes": 100}});
    let answers = futures_util::future::join_all((0..40).map(|_| post(&c, s.url("/v1/jobs"), &job))).await;
    let accepted = answers.iter().filter(|(status, _)| *status == 202).count();
    let refused = answers.iter().filter(|(status, _)| *status == 429).count();
    assert_eq!((accepted, refused), (5, 35), "{answers:?}");
    let (_, queued) = get(&c, s.url("/v1/jobs?status=queued")).await;
    assert_eq!(queued["jobs"].as_array().unwrap().len(), 5);
    // The queue is full, but a wrong request is told what is wrong with it.
    let (status, error) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"episodes": -1}})).await;
    assert_eq!((status, error["error"]["field"].as_str()), (422, Some("episodes")), "{error}");
    let (status, _) = post(&c, s.url("/v1/jobs"), &job).await;
    assert_eq!(status, 429);
}

#[tokio::test(flavor = "multi_thread")]
async fn huge_submissions_make_no_running_job_fail() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--max-concurrent-jobs", "2", "--workers", "2"], &[]);
    let c = client();
    let (_, training) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"episodes": 1500}})).await;
    let evaluation = json!({"kind": "evaluate", "params": {"methods": ["m3"], "episodes": 20000, "grid": 4}});
    let (_, evaluation) = post(&c, s.url("/v1/jobs"), &evaluation).await;
    for job in [&training, &evaluation] {
        wait_for(&c, &s, job["id"].as_i64().unwrap(), |j| j["status"] == "running").await;
    }
    // Four at once of the largest kind the server takes, and four it refuses.
    let large = large_study();
    let enormous = enormous_study();
    let submissions = (0..8).map(|k| post(&c, s.url("/v1/jobs"), if k % 2 == 0 { &large } else { &enormous }));
    let answers = futures_util::future::join_all(submissions).await;
    for (k, (status, body)) in answers.iter().enumerate() {
        assert_eq!(*status, if k % 2 == 0 { 202 } else { 422 }, "{body}");
    }
    for job in [&training, &evaluation] {
        let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
        assert_eq!(job["status"], "succeeded", "{job}");
    }
    for (_, study) in answers.iter().step_by(2) {
        post(&c, s.url(&format!("/v1/jobs/{}/cancel", study["id"])), &json!({})).await;
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_large_job_has_few_units_that_cover_it_once() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let api = ServerProcess::start_postgres(&pg, &dir.path().join("api.log"), &["--api-only"], &[]);
    let c = client();
    let started = Instant::now();
    let (status, job) = post(&c, api.url("/v1/jobs"), &large_study()).await;
    assert_eq!(status, 202, "{job}");
    assert!(started.elapsed() < Duration::from_secs(10), "the submission took {:?}", started.elapsed());
    let units = pg.scalar("SELECT COUNT(*) FROM units").await;
    assert!((100..=4096).contains(&units), "{units} units");
    // Every cell's shards are whole batches and cover its million episodes once, in order.
    assert_eq!(pg.scalar("SELECT COUNT(*) FROM units WHERE (stop - start) % 1024 <> 0 AND stop <> 1000000").await, 0);
    assert_eq!(pg.scalar("SELECT CAST(SUM(stop - start) AS BIGINT) FROM units").await, 100 * 1_000_000);
    let gaps = "SELECT COUNT(*) FROM units a WHERE a.start > 0 AND NOT EXISTS \
                (SELECT 1 FROM units b WHERE b.part = a.part AND b.stop = a.start)";
    assert_eq!(pg.scalar(gaps).await, 0);
}

/// A TCP relay to the local PostgreSQL, which the test can cut (every connection closed, new
/// ones refused) or freeze (every connection held open and silent, new ones accepted and never
/// answered: a database that hangs).
struct Relay {
    port: u16,
    state: tokio::sync::watch::Sender<RelayState>,
}

#[derive(Clone, Copy, PartialEq, Debug)]
enum RelayState {
    Open,
    Frozen,
    Cut,
}

impl Relay {
    async fn start(target: &str) -> Relay {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let port = listener.local_addr().unwrap().port();
        let (state, watched) = tokio::sync::watch::channel(RelayState::Open);
        let target = target.to_string();
        tokio::spawn(async move {
            let mut held = Vec::new();
            loop {
                let mut cut = watched.clone();
                let accepted = tokio::select! {
                    accepted = listener.accept() => accepted,
                    _ = cut.wait_for(|&s| s == RelayState::Cut) => return,
                };
                let Ok((inbound, _)) = accepted else { return };
                if *watched.borrow() == RelayState::Frozen {
                    held.push(inbound);
                    continue;
                }
                tokio::spawn(Self::forward(inbound, target.clone(), watched.clone()));
            }
        });
        Relay { port, state }
    }

    async fn forward(
        mut inbound: tokio::net::TcpStream,
        target: String,
        mut state: tokio::sync::watch::Receiver<RelayState>,
    ) {
        let Ok(mut outbound) = tokio::net::TcpStream::connect(&target).await else { return };
        tokio::select! {
            _ = tokio::io::copy_bidirectional(&mut inbound, &mut outbound) => return,
            _ = state.wait_for(|&s| s != RelayState::Open) => {}
        }
        // Frozen: both ends stay open and nothing passes, until the relay is cut.
        let _ = state.wait_for(|&s| s == RelayState::Cut).await;
    }

    fn set(&self, state: RelayState) {
        let _ = self.state.send(state);
    }
}

/// A server on a relay to a fresh database; None without PostgreSQL.
async fn relayed_server(dir: &std::path::Path) -> Option<(PgTestDb, Relay, ServerProcess)> {
    let pg = PgTestDb::fresh().await?;
    let url = url::Url::parse(&pg.url).unwrap();
    let target = format!("{}:{}", url.host_str().unwrap(), url.port().unwrap_or(5432));
    let relay = Relay::start(&target).await;
    let mut relayed = url.clone();
    relayed.set_port(Some(relay.port)).unwrap();
    relayed.set_host(Some("127.0.0.1")).unwrap();
    let api = PgRelayed(relayed.to_string()).start(&dir.join("api.log"));
    Some((pg, relay, api))
}

/// Every kind of request answers 503 `unavailable` promptly, however the database fails.
async fn answers_503_promptly(c: &reqwest::Client, api: &ServerProcess, how: &str) {
    for (method, path) in [("get", "/healthz"), ("get", "/v1/jobs"), ("get", "/v1/evaluations"), ("post", "/v1/jobs")] {
        let started = Instant::now();
        let (status, body) = match method {
            "get" => get(c, api.url(path)).await,
            _ => post(c, api.url(path), &json!({"kind": "train"})).await,
        };
        let took = started.elapsed();
        assert_eq!(status, 503, "{how}: {method} {path}: {body}");
        assert_eq!(body["error"]["code"], "unavailable", "{body}");
        assert!(took < Duration::from_secs(5), "{how}: {method} {path} took {took:?} to answer 503");
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_database_that_does_not_answer_gets_a_prompt_503() {
    let dir = tempfile::tempdir().unwrap();
    let Some((_pg, relay, api)) = relayed_server(dir.path()).await else { return };
    let c = client();
    assert_eq!(get(&c, api.url("/healthz")).await.0, 200);
    relay.set(RelayState::Cut);
    answers_503_promptly(&c, &api, "refused").await;
}

#[tokio::test(flavor = "multi_thread")]
async fn a_database_that_hangs_gets_a_prompt_503() {
    let dir = tempfile::tempdir().unwrap();
    let Some((_pg, relay, api)) = relayed_server(dir.path()).await else { return };
    let c = client();
    // Connections in the pool, then silence on them and on every new one.
    for _ in 0..3 {
        assert_eq!(get(&c, api.url("/v1/jobs")).await.0, 200);
    }
    relay.set(RelayState::Frozen);
    answers_503_promptly(&c, &api, "hung").await;
    relay.set(RelayState::Cut);
}

/// An `--api-only` server on a database URL of the test's own making.
struct PgRelayed(String);

impl PgRelayed {
    fn start(&self, log: &std::path::Path) -> ServerProcess {
        ServerProcess::start_on_url(&self.0, log, &["--api-only"], &[])
    }
}

/// A refusal quotes a huge or tiny number in exponent form, never as hundreds of digits.
#[tokio::test(flavor = "multi_thread")]
async fn refusals_quote_huge_numbers_briefly() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--api-only"], &[]);
    let c = client();
    let cases = [
        (json!({"kind": "train", "params": {"alpha": 1e308}}), "alpha", "1e308"),
        (json!({"kind": "train", "params": {"gamma": -1e300}}), "gamma", "-1e300"),
        (json!({"kind": "train", "params": {"beta": 0.5, "beta_final": 0.75}}), "beta_final", "0.75"),
        (json!({"kind": "evaluate", "params": {"grid": 1e200}}), "grid", "1e200"),
        (json!({"kind": "train", "params": {"reward_clip": -1e250}}), "reward_clip", "-1e250"),
    ];
    for (request, field, quoted) in cases {
        let (status, error) = post(&c, s.url("/v1/jobs"), &request).await;
        assert_eq!(status, 422, "{request}: {error}");
        assert_eq!(error["error"]["field"], field, "{error}");
        let message = error["error"]["message"].as_str().unwrap();
        assert!(message.contains(quoted) && message.len() < 120, "{field}: {message}");
    }
}

/// An evaluation job of one game from `start` (evader, one pursuer, target), with `extra`.
fn one_game(evader: [f64; 2], extra: Value) -> Value {
    let mut params = json!({"methods": ["m2"], "pursuers": 1, "episodes": 1,
        "initial_conditions": {"evader": evader, "pursuers": [[0.0, 0.0]], "target": [5.0, 5.0]}});
    params.as_object_mut().unwrap().extend(extra.as_object().unwrap().clone());
    json!({"kind": "evaluate", "params": params})
}

/// The limits README states, at their edges: the last value in is taken, the first out is
/// refused naming its field.
#[tokio::test(flavor = "multi_thread")]
async fn the_limits_are_where_the_readme_puts_them() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--api-only"], &[]);
    let c = client();
    let submit = |body: Value| {
        let (c, url) = (c.clone(), s.url("/v1/jobs"));
        async move { post(&c, url, &body).await }
    };
    // Initial coordinates within +-1e9.
    assert_eq!(submit(one_game([1e9, -1e9], json!({}))).await.0, 202);
    let (status, error) = submit(one_game([1.000001e9, 0.0], json!({}))).await;
    assert_eq!((status, error["error"]["field"].as_str()), (422, Some("initial_conditions")), "{error}");
    // At most 1e7 stages: max_time / dt of 1e7 is taken, a hair more refused.
    assert_eq!(submit(one_game([1.0, 1.0], json!({"dt": 1e-6, "max_time": 10.0}))).await.0, 202);
    let (status, error) = submit(one_game([1.0, 1.0], json!({"dt": 1e-6, "max_time": 10.00001}))).await;
    assert_eq!((status, error["error"]["field"].as_str()), (422, Some("max_time")), "{error}");
    assert!(error["error"]["message"].as_str().unwrap().contains("10000000"), "{error}");
    // /v1/games/solve takes 10,000 entries, not one more.
    let matrix = |rows: usize, cols: usize| json!({"matrix": vec![vec![1.0; cols]; rows]});
    let (status, solved) = post(&c, s.url("/v1/games/solve"), &matrix(100, 100)).await;
    assert_eq!(status, 200, "{solved}");
    let (status, error) = post(&c, s.url("/v1/games/solve"), &matrix(100, 101)).await;
    assert_eq!((status, error["error"]["field"].as_str()), (422, Some("matrix")), "{error}");
    // M-1's weights within +-1e6, read by the command line.
    for (w, ok) in [(1e6, true), (1.000001e6, false)] {
        let file = dir.path().join(format!("w{ok}.json"));
        std::fs::write(&file, json!([w, -1e6, 0.5, 0.0]).to_string()).unwrap();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_pegq"))
            .args(["eval", "--methods", "m1", "--episodes", "1", "--pursuers", "1", "--quiet", "--weights"])
            .arg(&file)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        if ok {
            assert!(out.status.success(), "{stderr}");
        } else {
            assert_eq!(out.status.code(), Some(2), "{stderr}");
            assert!(stderr.contains("weight") && stderr.contains("1e6"), "{stderr}");
        }
    }
}
