//! Divergence and stops inside a training, on SQLite and PostgreSQL: a run whose numbers
//! leave the finite range (or the weights' range) fails with "diverged at episode k" and
//! stores nothing non-finite; a row an older version stored that cannot be read back spoils
//! that resource alone, not the listing; a cancel is heard inside a network's episode.
//!
//! The PostgreSQL tests need PEGQ_TEST_POSTGRES (default the local server); without one they
//! print that they were skipped, unless PEGQ_REQUIRE_POSTGRES=1 (set by `.ci/run`).

mod common;

use std::time::{Duration, Instant};

use common::*;
use serde_json::{json, Value};

/// The two diverging runs: a network at a unit step size without decay or discount,
/// and the linear learner in a large arena with a coarse step.
fn diverging() -> [Value; 2] {
    [
        json!({"q": "mlp", "hidden": [64, 64], "alpha": 1, "alpha_decay": 1, "gamma": 1, "episodes": 50,
               "max_episodes": 50, "seed": 3}),
        json!({"alpha": 1, "alpha_decay": 1, "gamma": 1, "episodes": 50, "max_episodes": 50, "grid": 1000, "dt": 1}),
    ]
}

async fn train(c: &reqwest::Client, s: &ServerProcess, params: &Value) -> Value {
    let (status, job) = post(c, s.url("/v1/jobs"), &json!({"kind": "train", "params": params})).await;
    assert_eq!(status, 202, "{job}");
    wait_finished(c, s, job["id"].as_i64().unwrap()).await
}

async fn diverged_runs_fail_and_store_nothing_non_finite(db: TestDb) {
    let s = db.start(&[], &[]);
    let c = client();
    let good = train(&c, &s, &json!({"episodes": 5, "seed": 1})).await;
    assert_eq!(good["status"], "succeeded", "{good}");
    let mut failed = Vec::new();
    for params in diverging() {
        let job = train(&c, &s, &params).await;
        assert_eq!(job["status"], "failed", "{params}: {job}");
        let error = job["error"].as_str().unwrap();
        assert!(error.starts_with("diverged at episode "), "{job}");
        failed.push(job["id"].clone());
    }
    // Every weights route still answers, and no failed run left weights.
    let (status, page) = get(&c, s.url("/v1/weights?limit=1000")).await;
    assert_eq!(status, 200, "{page}");
    let listed = page["weights"].as_array().unwrap();
    assert_eq!(listed.len(), 1, "{page}");
    assert!(listed.iter().all(|w| !failed.contains(&w["job_id"])));
    let good_id = listed[0]["id"].as_i64().unwrap();
    for path in [
        format!("/v1/weights/{good_id}/log"),
        format!("/ui/weights/{good_id}"),
        format!("/ui/compare?weights={good_id}"),
    ] {
        let status = exchange(c.get(s.url(&path))).await.status();
        assert_eq!(status, 200, "{path}");
    }
    // The diverged jobs logged their finite episodes only.
    for job in &failed {
        assert_eq!(
            db.scalar(&format!("SELECT COUNT(*) FROM training_log WHERE job_id = {job} AND ret IS NULL")).await,
            0
        );
    }

    // A row an older version stored with nulls for NaN: it spoils itself, not the listing.
    let second = train(&c, &s, &json!({"episodes": 5, "seed": 2})).await;
    assert_eq!(second["status"], "succeeded", "{second}");
    db.execute(&format!("UPDATE weights SET w = '[null, null, null, null]' WHERE id = {good_id}")).await;
    let (status, page) = get(&c, s.url("/v1/weights?limit=1")).await;
    assert_eq!(status, 200, "{page}");
    assert_ne!(page["weights"][0]["id"].as_i64(), Some(good_id), "{page}");
    let (status, page) = get(&c, s.url(&format!("/v1/weights?cursor={}", page["next_cursor"].as_str().unwrap()))).await;
    assert_eq!((status, page["weights"].as_array().map(Vec::len)), (200, Some(0)), "the unreadable row is left out");
    let (status, body) = get(&c, s.url(&format!("/v1/weights/{good_id}"))).await;
    assert_eq!((status, body["error"]["code"].as_str()), (500, Some("unreadable")), "{body}");
    assert!(body["error"]["message"].as_str().unwrap().contains(&format!("weights {good_id}")), "{body}");
}

crate::on_both_backends!(diverged_runs_fail_and_store_nothing_non_finite: diverged_runs_fail_and_store_nothing_non_finite_on_sqlite, diverged_runs_fail_and_store_nothing_non_finite_on_postgres);

#[test]
fn the_command_line_says_diverged_and_writes_no_weights() {
    let dir = tempfile::tempdir().unwrap();
    let out_file = dir.path().join("w.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pegq"))
        .args(["train", "--q", "mlp", "--hidden", "64,64", "--alpha", "1", "--alpha-decay", "1", "--gamma", "1"])
        .args(["--episodes", "50", "--max-episodes", "50", "--seed", "3", "--quiet", "--out"])
        .arg(&out_file)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("diverged at episode "), "{stderr}");
    assert!(!out_file.exists(), "no weights file for a diverged run");
}

/// The network whose first episode (a 1000-unit arena) takes minutes.
fn long_network() -> Value {
    json!({"q": "mlp", "hidden": [256, 256], "alpha": 0.001, "episodes": 5, "max_episodes": 5, "grid": 1000,
           "pursuers": 1})
}

async fn a_cancel_is_heard_inside_a_networks_episode(db: TestDb) {
    let s = db.start(&[], &[]);
    let c = client();
    let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": long_network()})).await;
    assert_eq!(status, 202, "{job}");
    let id = job["id"].as_i64().unwrap();
    let running = wait_for(&c, &s, id, |j| j["status"] != "queued").await;
    assert_eq!(running["status"], "running", "{running}");
    tokio::time::sleep(Duration::from_secs(2)).await;
    let asked = Instant::now();
    let (status, _) = post(&c, s.url(&format!("/v1/jobs/{id}/cancel")), &json!({})).await;
    assert_eq!(status, 202);
    let job = wait_finished(&c, &s, id).await;
    let took = asked.elapsed();
    assert_eq!(job["status"], "cancelled", "{job}");
    assert_eq!(job["progress"]["done"], 0, "the cancel came inside the first episode: {job}");
    // Generous for a shared machine: before, the episode ran on for minutes.
    assert!(took < Duration::from_secs(30), "the cancel took {took:?}");
    // Nothing finished, so nothing is kept (the rule for stopped runs).
    let (_, page) = get(&c, s.url("/v1/weights")).await;
    assert_eq!(page["weights"].as_array().unwrap().len(), 0, "{page}");

    // SIGTERM inside an episode: the server stops promptly and the run waits to resume.
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": long_network()})).await;
    let id = job["id"].as_i64().unwrap();
    wait_for(&c, &s, id, |j| j["status"] == "running").await;
    tokio::time::sleep(Duration::from_secs(2)).await;
    let status = s.terminate_within(Duration::from_secs(30)).expect("SIGTERM is heard inside an episode");
    assert!(status.success(), "{status:?}");
    // Inside it, not after it: no episode finished, and the run waits in the queue from episode 0.
    let stopped = format!("SELECT COUNT(*) FROM jobs WHERE id = {id} AND status = 'queued' AND progress_done = 0");
    assert_eq!(db.scalar(&stopped).await, 1, "the stop came inside the first episode, and the job is queued");
}

crate::on_both_backends!(a_cancel_is_heard_inside_a_networks_episode: a_cancel_is_heard_inside_a_networks_episode_on_sqlite, a_cancel_is_heard_inside_a_networks_episode_on_postgres);
