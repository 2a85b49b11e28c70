//! The HTTP server end to end: the README walkthrough, persistence, crash recovery,
//! cancellation, bad input and authentication.

mod common;

use common::*;
use serde_json::{json, Value};

#[tokio::test(flavor = "multi_thread")]
async fn readme_walkthrough() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--workers", "2"], &[]);
    walkthrough(&s).await;
}

/// The same walkthrough with PostgreSQL as the store answers the same.
#[tokio::test(flavor = "multi_thread")]
async fn readme_walkthrough_on_postgres() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start_postgres(&pg, &dir.path().join("server.log"), &["--workers", "2"], &[]);
    walkthrough(&s).await;
}

async fn walkthrough(s: &ServerProcess) {
    let c = client();

    let (status, health) = get(&c, s.url("/healthz")).await;
    assert_eq!((status, health["status"].as_str()), (200, Some("ok")));

    // Train with the paper's defaults but v_e = 0.9.
    let (status, job) = post(
        &c,
        s.url("/v1/jobs"),
        &json!({"kind": "train", "params": {"evader_speed": 0.9, "episodes": 300, "seed": 1}}),
    )
    .await;
    assert_eq!(status, 202, "{job}");
    assert_eq!(job["status"], "queued");
    assert_eq!(job["params"]["gamma"], 0.9, "defaults are resolved: {job}");
    assert_eq!(job["params"]["pursuers"], 3);
    let job = wait_finished(&c, s, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let weights_id = job["result"]["weights_id"].as_i64().unwrap();

    let (status, weights) = get(&c, s.url(&format!("/v1/weights/{weights_id}"))).await;
    assert_eq!(status, 200);
    let w = weights["w"].as_array().unwrap().clone();
    assert_eq!(w.len(), 4);
    assert_eq!(weights["params"]["evader_speed"], 0.9);
    let episodes = weights["episodes"].as_u64().unwrap();
    assert!(episodes >= 300);
    // The server trains exactly like the CLI.
    let cli = cli_json(&["train", "--evader-speed", "0.9", "--episodes", "300", "--seed", "1", "--json"]);
    assert_eq!(cli["w"].as_array().unwrap(), &w);

    // The training log, paged.
    let (_, page) = get(&c, s.url(&format!("/v1/weights/{weights_id}/log?limit=100"))).await;
    assert_eq!(page["log"].as_array().unwrap().len(), 100);
    assert_eq!(page["log"][0]["episode"], 0);
    let cursor = page["next_cursor"].as_str().unwrap().to_string();
    let (_, page2) = get(&c, s.url(&format!("/v1/weights/{weights_id}/log?limit=100&cursor={cursor}"))).await;
    assert_eq!(page2["log"][0]["episode"], 100);
    // A cursor past every stored episode is an empty last page, never the first page again
    // (2^63 and beyond once wrapped to a negative episode).
    for beyond in ["9223372036854775807", "9223372036854775808", "18446744073709551615"] {
        let (status, page) = get(&c, s.url(&format!("/v1/weights/{weights_id}/log?cursor={beyond}"))).await;
        assert_eq!(status, 200, "{page}");
        assert_eq!(page["log"], json!([]), "cursor {beyond}");
        assert!(page["next_cursor"].is_null(), "cursor {beyond}: {page}");
    }
    let (_, list) = get(&c, s.url("/v1/weights")).await;
    assert_eq!(list["weights"][0]["id"], weights_id);

    // Evaluate all three methods on the same games.
    let params = json!({"methods": ["m1", "m2", "m3"], "weights_id": weights_id, "pursuers": 4, "evader_speed": 1.0,
                        "grid": 5, "episodes": 1500, "seed": 7});
    let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": params})).await;
    assert_eq!(status, 202, "{job}");
    let evaluation_id = job["result"]["evaluation_id"].as_i64().unwrap();
    let job = wait_finished(&c, s, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["progress"], json!({"done": 1500, "total": 1500}));

    let (status, evaluation) = get(&c, s.url(&format!("/v1/evaluations/{evaluation_id}"))).await;
    assert_eq!(status, 200);
    assert_eq!(evaluation["partial"], false);
    for m in ["m1", "m2", "m3"] {
        let stats = &evaluation["methods"][m];
        assert_eq!(stats["episodes"], 1500);
        let total: u64 = ["captured", "reached", "timeout"].iter().map(|k| stats[k]["count"].as_u64().unwrap()).sum();
        assert_eq!(total, 1500);
    }
    // Same statistics, to the bit, as the command line on the same parameters.
    let dir = tempfile::tempdir().unwrap();
    let weights_file = dir.path().join("w.json");
    std::fs::write(&weights_file, serde_json::to_string(&w).unwrap()).unwrap();
    let cli = cli_json(&[
        "eval",
        "--methods",
        "m1,m2,m3",
        "--weights",
        weights_file.to_str().unwrap(),
        "--pursuers",
        "4",
        "--evader-speed",
        "1",
        "--grid",
        "5",
        "--episodes",
        "1500",
        "--seed",
        "7",
        "--json",
    ]);
    assert_eq!(cli["methods"], evaluation["methods"]);
    for m in ["m1", "m2", "m3"] {
        assert!(evaluation["decision_time_us"][m].as_f64().unwrap() > 0.0, "{evaluation}");
    }
    // The share of games a pursuer can win by waiting at the target, as the CLI counts it.
    assert_eq!(evaluation["target_dominated"], cli["target_dominated"]);
    assert!(evaluation["target_dominated"]["count"].as_u64().unwrap() > 0, "{evaluation}");

    // Query rates by filters.
    let (_, found) =
        get(&c, s.url(&format!("/v1/evaluations?method=m1&pursuers=4&evader_speed=1&weights_id={weights_id}"))).await;
    assert_eq!(found["evaluations"].as_array().unwrap().len(), 1);
    let (_, none) = get(&c, s.url("/v1/evaluations?pursuers=9")).await;
    assert!(none["evaluations"].as_array().unwrap().is_empty());

    // Page through M-1's captures.
    let (_, page) =
        get(&c, s.url(&format!("/v1/evaluations/{evaluation_id}/episodes?method=m1&outcome=captured&limit=5"))).await;
    let rows = page["episodes"].as_array().unwrap();
    let captured = evaluation["methods"]["m1"]["captured"]["count"].as_u64().unwrap();
    assert_eq!(rows.len() as u64, captured.min(5));
    assert!(rows.iter().all(|r| r["method"] == "m1" && r["outcome"] == "captured"));
    let (_, all) = get(&c, s.url(&format!("/v1/evaluations/{evaluation_id}/episodes?limit=1000"))).await;
    let first = &all["episodes"][0];
    assert_eq!((first["index"].as_u64(), first["method"].as_str()), (Some(0), Some("m1")));
    assert_eq!(all["episodes"][1]["method"], "m2");
    let cursor = all["next_cursor"].as_str().unwrap().to_string();
    let (_, next) =
        get(&c, s.url(&format!("/v1/evaluations/{evaluation_id}/episodes?limit=1000&cursor={cursor}"))).await;
    assert_eq!(next["episodes"][0]["index"].as_u64().unwrap(), 333);
    assert_eq!(next["episodes"][0]["method"], "m2");

    // A trajectory, recomputed exactly from the seed and index.
    let row = &all["episodes"][3 * 17 + 1];
    assert_eq!(row["index"], 17);
    let (status, t) =
        get(&c, s.url(&format!("/v1/evaluations/{evaluation_id}/episodes/17/trajectory?method=m2"))).await;
    assert_eq!(status, 200, "{t}");
    assert_eq!(t["stages"], row["stages"]);
    assert_eq!(t["outcome"], row["outcome"]);
    assert_eq!(t["trajectory"]["evader"][0], row["initial_conditions"]["evader"]);
    assert_eq!(t["trajectory"]["evader"].as_array().unwrap().len() as u64, row["stages"].as_u64().unwrap() + 1);

    // Solve a game.
    let (status, sol) = post(&c, s.url("/v1/games/solve"), &json!({"matrix": [[3, 1], [0, 2]]})).await;
    assert_eq!(status, 200);
    assert_eq!(sol["value"], 1.5);
    assert_eq!(sol["col_strategy"], json!([0.25, 0.75]));

    // Jobs listing with filters and paging.
    let (_, jobs) = get(&c, s.url("/v1/jobs?kind=train")).await;
    assert_eq!(jobs["jobs"].as_array().unwrap().len(), 1);
    let (_, jobs) = get(&c, s.url("/v1/jobs?status=succeeded&limit=1")).await;
    assert_eq!(jobs["jobs"].as_array().unwrap().len(), 1);
    let cursor = jobs["next_cursor"].as_str().unwrap().to_string();
    let (_, older) = get(&c, s.url(&format!("/v1/jobs?status=succeeded&limit=1&cursor={cursor}"))).await;
    assert_ne!(older["jobs"][0]["id"], jobs["jobs"][0]["id"]);

    // Metrics.
    let text = c.get(s.url("/metrics")).send().await.unwrap().text().await.unwrap();
    assert_eq!(metric(&text, "pegq_jobs{status=\"succeeded\"}"), Some(2.0), "{text}");
    // The training's episodes and the evaluation's 1500 games of three methods.
    assert_eq!(metric(&text, "pegq_episodes_simulated_total"), Some((episodes + 3 * 1500) as f64), "{text}");
    let answered = metric(&text, "pegq_http_requests_total{method=\"GET\",status=\"200\"}");
    assert!(answered.is_some_and(|n| n >= 10.0), "every GET above was counted: {text}");
}

#[tokio::test(flavor = "multi_thread")]
async fn bad_input_is_rejected_with_the_field_named() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--max-episodes", "5000"], &[]);
    let c = client();
    // Said to be JSON (a body of another type is 415 now), but not JSON.
    let raw =
        c.post(s.url("/v1/jobs")).header("content-type", "application/json").body("{not json").send().await.unwrap();
    assert_eq!(raw.status().as_u16(), 400);
    let body: Value = raw.json().await.unwrap();
    assert_eq!(body["error"]["code"], "malformed_request");

    let cases = [
        (json!({"kind": "dance"}), "kind"),
        (json!({"params": {}}), "kind"),
        (json!({"kind": "train", "extra": 1}), "extra"),
        (json!({"kind": "train", "params": {"gird": 10}}), "gird"),
        (json!({"kind": "train", "params": {"pursuers": 0}}), "pursuers"),
        (json!({"kind": "train", "params": {"evader_speed": -1}}), "evader_speed"),
        (json!({"kind": "train", "params": {"evader_speed": "NaN"}}), "evader_speed"),
        (json!({"kind": "train", "params": {"gamma": 1.5}}), "gamma"),
        (json!({"kind": "train", "params": {"episodes": 10000}}), "episodes"),
        (json!({"kind": "train", "params": "fast"}), "params"),
        (json!({"kind": "evaluate", "params": {"episodes": 6000}}), "episodes"),
        (json!({"kind": "evaluate", "params": {"methods": ["m1"]}}), "weights_id"),
        (json!({"kind": "evaluate", "params": {"methods": ["m1"], "weights_id": 99}}), "weights_id"),
        (json!({"kind": "evaluate", "params": {"methods": ["m9"]}}), "methods"),
        (json!({"kind": "evaluate", "params": {"methods": []}}), "methods"),
        // Until policies are uploaded, method policy has no evader to play.
        (json!({"kind": "evaluate", "params": {"methods": ["m2", "policy"]}}), "methods"),
        (json!({"kind": "evaluate", "params": {"dt": 0}}), "dt"),
        (json!({"kind": "evaluate", "params": {"pursuit": "swarm"}}), "pursuit"),
        (json!({"kind": "evaluate", "params": {"gamma": 0.5}}), "gamma"),
    ];
    for (body, field) in cases {
        let (status, err) = post(&c, s.url("/v1/jobs"), &body).await;
        assert_eq!(status, 422, "{body}: {err}");
        assert_eq!(err["error"]["field"], field, "{body}: {err}");
        assert!(!err["error"]["message"].as_str().unwrap().is_empty());
    }
    // Nothing half-written: no job exists after all that.
    let (_, jobs) = get(&c, s.url("/v1/jobs")).await;
    assert!(jobs["jobs"].as_array().unwrap().is_empty(), "{jobs}");

    for path in
        ["/v1/jobs/999", "/v1/jobs/abc", "/v1/weights/1", "/v1/evaluations/5", "/v1/evaluations/5/episodes", "/nope"]
    {
        let (status, err) = get(&c, s.url(path)).await;
        assert_eq!(status, 404, "{path}: {err}");
        assert_eq!(err["error"]["code"], "not_found");
    }
    let (status, _) = post(&c, s.url("/v1/jobs/999/cancel"), &json!({})).await;
    assert_eq!(status, 404);
    for (path, field) in
        [("/v1/jobs?status=done", "status"), ("/v1/jobs?limit=0", "limit"), ("/v1/jobs?color=red", "color")]
    {
        let (status, err) = get(&c, s.url(path)).await;
        assert_eq!((status, err["error"]["field"].as_str()), (422, Some(field)), "{path}: {err}");
    }

    let huge = format!("{{\"kind\":\"train\",\"params\":{{\"pad\":\"{}\"}}}}", "x".repeat(1 << 20));
    let r = c.post(s.url("/v1/jobs")).header("content-type", "application/json").body(huge).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 413);

    for (body, status) in [
        (json!({"matrix": [[1, 2], [3]]}), 422),
        (json!({"matrix": []}), 422),
        (json!({"matrix": "[[1]]"}), 422),
        (json!({}), 422),
    ] {
        let (got, err) = post(&c, s.url("/v1/games/solve"), &body).await;
        assert_eq!(got, status, "{body}: {err}");
        assert_eq!(err["error"]["field"], "matrix");
    }
    // The server is still healthy.
    assert_eq!(get(&c, s.url("/healthz")).await.0, 200);
}

#[tokio::test(flavor = "multi_thread")]
async fn cancellation_of_running_and_queued_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--max-concurrent-jobs", "1", "--workers", "2"], &[]);
    let c = client();
    let long = json!({"kind": "evaluate", "params": {"methods": ["m3"], "episodes": 2000000, "grid": 10}});
    let (_, a) = post(&c, s.url("/v1/jobs"), &long).await;
    let (_, b) = post(&c, s.url("/v1/jobs"), &long).await;
    let (a, b) = (a["id"].as_i64().unwrap(), b["id"].as_i64().unwrap());
    // A runs and stores some batches; B waits in the queue.
    wait_for(&c, &s, a, |j| j["status"] == "running" && j["progress"]["done"].as_u64().unwrap() >= 1024).await;
    assert_eq!(get(&c, s.url(&format!("/v1/jobs/{b}"))).await.1["status"], "queued");

    let (status, job) = post(&c, s.url(&format!("/v1/jobs/{b}/cancel")), &json!({})).await;
    assert_eq!((status, job["status"].as_str()), (202, Some("cancelled")), "{job}");

    // Cancel in the middle of a batch: every episode it finished is kept, and its progress
    // does not go back.
    let before = wait_for(&c, &s, a, |j| j["progress"]["done"].as_u64().unwrap() % 1024 > 100).await;
    let (status, _) = post(&c, s.url(&format!("/v1/jobs/{a}/cancel")), &json!({})).await;
    assert_eq!(status, 202);
    let job = wait_finished(&c, &s, a).await;
    assert_eq!(job["status"], "cancelled");
    let done = job["progress"]["done"].as_u64().unwrap();
    assert!(done >= before["progress"]["done"].as_u64().unwrap(), "{before} then {job}");
    let evaluation_id = job["result"]["evaluation_id"].as_i64().unwrap();
    let (_, e) = get(&c, s.url(&format!("/v1/evaluations/{evaluation_id}"))).await;
    assert_eq!(e["partial"], true);
    assert_eq!(e["methods"]["m3"]["episodes"].as_u64().unwrap(), done, "{e}");
    // Trajectories only of episodes it played.
    let (status, _) = get(&c, s.url(&format!("/v1/evaluations/{evaluation_id}/episodes/1999999/trajectory"))).await;
    assert_eq!(status, 404);
    let (status, _) = get(&c, s.url(&format!("/v1/evaluations/{evaluation_id}/episodes/0/trajectory"))).await;
    assert_eq!(status, 200);

    // A cancelled training keeps its last weights, marked partial.
    let (_, t) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"episodes": 3000000}})).await;
    let t = t["id"].as_i64().unwrap();
    wait_for(&c, &s, t, |j| j["progress"]["done"].as_u64().unwrap() >= 1000).await;
    post(&c, s.url(&format!("/v1/jobs/{t}/cancel")), &json!({})).await;
    let t = wait_finished(&c, &s, t).await;
    assert_eq!(t["status"], "cancelled");
    let weights_id = t["result"]["weights_id"].as_i64().expect("the partial weights are reachable");
    let (_, w) = get(&c, s.url(&format!("/v1/weights/{weights_id}"))).await;
    assert_eq!((w["partial"].as_bool(), w["converged"].as_bool()), (Some(true), Some(false)));
    assert_eq!(w["episodes"], t["progress"]["done"]);
    let (_, log) = get(&c, s.url(&format!("/v1/weights/{weights_id}/log?limit=10000"))).await;
    assert_eq!(log["log"].as_array().unwrap().len() as u64, w["episodes"].as_u64().unwrap());

    let (status, err) = post(&c, s.url(&format!("/v1/jobs/{a}/cancel")), &json!({})).await;
    assert_eq!((status, err["error"]["code"].as_str()), (409, Some("conflict")));
}

crate::on_both_backends!(sigkill_mid_evaluation: sigkill_mid_evaluation_resumes_to_the_same_statistics, sigkill_mid_evaluation_on_postgres_resumes_to_the_same_statistics);

async fn sigkill_mid_evaluation(db: TestDb) {
    let c = client();
    let params = json!({"methods": ["m2", "m3"], "pursuers": 3, "grid": 3, "episodes": 40000, "seed": 5});
    let s = db.start(&["--workers", "2", "--lease-seconds", "1"], &[]);
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": params})).await;
    let id = job["id"].as_i64().unwrap();
    let running = wait_for(&c, &s, id, |j| j["progress"]["done"].as_u64().unwrap() >= 3000).await;
    assert_eq!(running["status"], "running", "the job finished before the kill; make it longer: {running}");
    s.kill();

    let s = db.start(&["--workers", "2", "--lease-seconds", "1"], &[]);
    let job = wait_finished(&c, &s, id).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let evaluation_id = job["result"]["evaluation_id"].as_i64().unwrap();
    let (_, e) = get(&c, s.url(&format!("/v1/evaluations/{evaluation_id}"))).await;
    let cli = cli_eval(&params);
    assert_eq!(e["methods"], cli["methods"], "resumed statistics differ from an uninterrupted run");
    // Every (episode, method) is stored exactly once.
    let (_, last) = get(&c, s.url(&format!("/v1/evaluations/{evaluation_id}/episodes?cursor=39999:m2"))).await;
    assert_eq!(last["episodes"].as_array().unwrap().len(), 1);
    assert_eq!(last["episodes"][0]["index"], 39999);
    // Counted row by row on both backends (the key makes a row twice impossible, a lost or a
    // spare one shows here).
    assert_eq!(db.scalar("SELECT COUNT(*) FROM episodes").await, 2 * 40000, "every episode stored once");
}

#[tokio::test(flavor = "multi_thread")]
async fn sigkill_mid_training_resumes_to_the_same_weights() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("pegq.db");
    let c = client();
    let params = json!({"grid": 4, "episodes": 3000, "seed": 3});
    let s = ServerProcess::start(&db, &["--lease-seconds", "1"], &[]);
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": params})).await;
    let id = job["id"].as_i64().unwrap();
    let running = wait_for(&c, &s, id, |j| j["progress"]["done"].as_u64().unwrap() >= 600).await;
    assert_eq!(running["status"], "running", "the job finished before the kill; make it longer: {running}");
    s.kill();

    let s = ServerProcess::start(&db, &["--lease-seconds", "1"], &[]);
    let job = wait_finished(&c, &s, id).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let (_, weights) = get(&c, s.url(&format!("/v1/weights/{}", job["result"]["weights_id"]))).await;
    let cli = cli_json(&["train", "--grid", "4", "--episodes", "3000", "--seed", "3", "--json"]);
    assert_eq!(weights["w"], cli["w"], "resumed training differs from an uninterrupted run");
    assert_eq!(weights["episodes"], cli["episodes"]);
    let (_, log) = get(&c, s.url(&format!("/v1/weights/{}/log?limit=10000", weights["id"]))).await;
    assert_eq!(log["log"].as_array().unwrap().len() as u64, weights["episodes"].as_u64().unwrap());
}

#[tokio::test(flavor = "multi_thread")]
async fn sigterm_checkpoints_and_a_restart_finishes_the_job() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("pegq.db");
    let c = client();
    let s = ServerProcess::start(&db, &[], &[]);
    let (_, done) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"episodes": 50}})).await;
    let done = wait_finished(&c, &s, done["id"].as_i64().unwrap()).await;
    let params = json!({"methods": ["m3"], "grid": 3, "episodes": 30000, "seed": 2});
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": params})).await;
    let id = job["id"].as_i64().unwrap();
    wait_for(&c, &s, id, |j| j["progress"]["done"].as_u64().unwrap() >= 2048).await;
    let status = s.terminate();
    assert!(status.success(), "graceful shutdown exits 0: {status:?}");

    let s = ServerProcess::start(&db, &[], &[]);
    // What finished before is still there.
    let (_, again) = get(&c, s.url(&format!("/v1/jobs/{}", done["id"]))).await;
    assert_eq!(again, done);
    let job = wait_finished(&c, &s, id).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let (_, e) = get(&c, s.url(&format!("/v1/evaluations/{}", job["result"]["evaluation_id"]))).await;
    let cli = cli_json(&["eval", "--methods", "m3", "--grid", "3", "--episodes", "30000", "--seed", "2", "--json"]);
    assert_eq!(e["methods"], cli["methods"]);
}

#[tokio::test(flavor = "multi_thread")]
async fn concurrent_jobs_share_the_pool() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--max-concurrent-jobs", "2", "--workers", "2"], &[]);
    let c = client();
    let long =
        |seed: u64| json!({"kind": "evaluate", "params": {"methods": ["m3"], "episodes": 5000000, "seed": seed}});
    let (_, a) = post(&c, s.url("/v1/jobs"), &long(1)).await;
    let (_, b) = post(&c, s.url("/v1/jobs"), &long(2)).await;
    // A training job submitted after them also gets its turn.
    let (_, t) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"episodes": 200}})).await;
    let mut reached = Vec::new();
    for job in [&a, &b] {
        let id = job["id"].as_i64().unwrap();
        let j =
            wait_for(&c, &s, id, |j| j["status"] == "running" && j["progress"]["done"].as_u64().unwrap() >= 1024).await;
        reached.push(j["progress"]["done"].as_u64().unwrap());
    }
    // Both advance while both run: they take turns on the one pool, neither starves the other.
    for (job, &from) in [&a, &b].iter().zip(&reached) {
        let id = job["id"].as_i64().unwrap();
        let j = wait_for(&c, &s, id, |j| j["progress"]["done"].as_u64().unwrap() >= from + 2048).await;
        assert_eq!(j["status"], "running", "{j}");
    }
    for job in [&a, &b] {
        let (_, j) = get(&c, s.url(&format!("/v1/jobs/{}", job["id"]))).await;
        assert_eq!(j["status"], "running", "both at once: {j}");
    }
    // The third waits for a slot meanwhile.
    let (_, waiting) = get(&c, s.url(&format!("/v1/jobs/{}", t["id"]))).await;
    assert_eq!(waiting["status"], "queued", "{waiting}");
    for job in [&a, &b] {
        post(&c, s.url(&format!("/v1/jobs/{}/cancel", job["id"])), &json!({})).await;
    }
    let t = wait_finished(&c, &s, t["id"].as_i64().unwrap()).await;
    assert_eq!(t["status"], "succeeded");
}

/// The events of a server-sent event stream until it ends or `enough` holds.
async fn read_events(
    response: &mut reqwest::Response,
    enough: impl Fn(&[(String, Value)]) -> bool,
) -> Vec<(String, Value)> {
    let mut buffer = String::new();
    let mut events = Vec::new();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while std::time::Instant::now() < deadline && !enough(&events) {
        let Some(chunk) = response.chunk().await.expect("the stream stays readable") else { break };
        buffer.push_str(&String::from_utf8_lossy(&chunk));
        while let Some(end) = buffer.find("\n\n") {
            let block: String = buffer.drain(..end + 2).collect();
            let name = block.lines().find_map(|l| l.strip_prefix("event: ")).map(str::to_string);
            let data = block.lines().find_map(|l| l.strip_prefix("data: "));
            if let (Some(name), Some(data)) = (name, data) {
                let data: Value = serde_json::from_str(data).expect("event data is JSON");
                contract::check_event(response.url().as_str(), &name, &data);
                events.push((name, data));
            }
        }
    }
    events
}

#[tokio::test(flavor = "multi_thread")]
async fn live_progress_streams_as_server_sent_events() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--workers", "2"], &[]);
    let c = client();
    let mut all = c.get(s.url("/v1/events")).send().await.unwrap();
    assert_eq!(all.headers()["content-type"], "text/event-stream");
    let params = json!({"methods": ["m2", "m3"], "pursuers": 3, "grid": 4, "episodes": 30000, "seed": 4});
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": params})).await;
    let id = job["id"].as_i64().unwrap();
    let mut one = c.get(s.url(&format!("/v1/jobs/{id}/events"))).send().await.unwrap();
    assert_eq!(one.status().as_u16(), 200);
    let events = read_events(&mut one, |_| false).await;
    // Progress while it ran, never backwards, then its end; then the stream closed.
    let progress: Vec<u64> =
        events.iter().filter(|(n, _)| n == "progress").map(|(_, d)| d["done"].as_u64().unwrap()).collect();
    assert!(progress.len() >= 2, "{events:?}");
    assert!(progress.windows(2).all(|w| w[0] < w[1]), "{progress:?}");
    assert!(events.iter().all(|(n, d)| n != "progress" || d["total"] == 30000));
    let (last, job) = events.last().unwrap();
    assert_eq!((last.as_str(), job["status"].as_str()), ("status", Some("succeeded")));
    assert_eq!(job["progress"]["done"], 30000);
    // The all-jobs stream saw it queued or running, then finished.
    let seen =
        read_events(&mut all, |e| e.iter().any(|(n, d)| n == "status" && d["id"] == id && d["status"] == "succeeded"))
            .await;
    assert!(seen.iter().any(|(n, d)| n == "status" && d["id"] == id && d["status"] == "succeeded"), "{seen:?}");
    // A finished job's stream ends at once with its status; unknown jobs are 404.
    let mut again = c.get(s.url(&format!("/v1/jobs/{id}/events"))).send().await.unwrap();
    let events = read_events(&mut again, |_| false).await;
    assert_eq!(events.len(), 1);
    assert_eq!(get(&c, s.url("/v1/jobs/999/events")).await.0, 404);
}

/// (fill, height) of the outcome bars in a rates picture.
fn outcome_bars(svg: &str) -> Vec<(String, f64)> {
    let fills: Vec<String> =
        pegq::charts::OUTCOME_FILLS.iter().map(|c| format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)).collect();
    let doc = roxmltree::Document::parse(svg).expect("the picture is XML");
    doc.descendants()
        .filter(|n| n.has_tag_name("rect"))
        .filter_map(|n| {
            let fill = n.attribute("fill")?.to_string();
            fills.contains(&fill).then(|| (fill, n.attribute("height").unwrap().parse().unwrap()))
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread")]
async fn pictures_of_an_evaluation_match_its_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    let params = json!({"methods": ["m2", "m3", "seek"], "pursuers": 3, "grid": 5, "episodes": 300, "seed": 9});
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": params})).await;
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    let id = job["result"]["evaluation_id"].as_i64().unwrap();
    let (_, e) = get(&c, s.url(&format!("/v1/evaluations/{id}"))).await;
    let r = c.get(s.url(&format!("/v1/evaluations/{id}/rates.svg"))).send().await.unwrap();
    assert_eq!(r.headers()["content-type"], "image/svg+xml");
    let bars = outcome_bars(&r.text().await.unwrap());
    // Three bars a method (then three legend swatches), each its share of the full height.
    let full: f64 = bars[..3].iter().map(|b| b.1).sum();
    for (k, method) in ["m2", "m3", "seek"].iter().enumerate() {
        for (j, outcome) in ["captured", "reached", "timeout"].iter().enumerate() {
            let rate = e["methods"][method][outcome]["rate"].as_f64().unwrap();
            let height = bars[3 * k + j].1;
            assert!((height - rate * full).abs() <= 1.5, "{method} {outcome}: {height} px for {rate} of {full}");
        }
    }
    // The game: a panel per method, each with one path per pursuer and one for the evader.
    let r = c.get(s.url(&format!("/v1/evaluations/{id}/episodes/2/trajectory.svg"))).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 200);
    let svg = r.text().await.unwrap();
    let doc = roxmltree::Document::parse(&svg).expect("the picture is XML");
    let stroked = |color: &str, width: &str| {
        let path =
            |n: &roxmltree::Node| n.attribute("stroke") == Some(color) && n.attribute("stroke-width") == Some(width);
        doc.descendants().filter(|n| n.has_tag_name("polyline") && path(n)).count()
    };
    assert_eq!((stroked("#B2182B", "1"), stroked("#4DAF4A", "3")), (3 * 3, 3), "{svg}");
    // Under relay pursuit one pursuer is active at a time: its stretches are drawn thick.
    assert!(stroked("#B2182B", "3") >= 3, "{svg}");
    assert!(doc.descendants().filter(|n| n.has_tag_name("circle")).count() >= 3 * 3 * 2);
    for label in ["M-2", "M-3", "Seek"] {
        assert!(svg.contains(label), "{label}");
    }
    let one = c.get(s.url(&format!("/v1/evaluations/{id}/episodes/2/trajectory.svg?method=m3"))).send().await.unwrap();
    let one = roxmltree::Document::parse(&one.text().await.unwrap())
        .unwrap()
        .descendants()
        .filter(|n| n.has_tag_name("polyline") && n.attribute("stroke") == Some("#4DAF4A"))
        .count();
    assert_eq!(one, 1);
    assert_eq!(get(&c, s.url(&format!("/v1/evaluations/{id}/episodes/300/trajectory.svg"))).await.0, 404);
    for picture in ["rates.svg", "episodes/2/trajectory.svg?method=m3"] {
        assert_prints(&c, &s.url(&format!("/v1/evaluations/{id}/{picture}"))).await;
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn jobs_carry_names_that_the_list_searches_on_sqlite() {
    named_jobs(&TestDb::sqlite()).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn jobs_carry_names_that_the_list_searches_on_postgres() {
    let Some(db) = TestDb::postgres().await else { return };
    named_jobs(&db).await;
}

async fn named_jobs(db: &TestDb) {
    let s = db.start(&["--workers", "1"], &[]);
    let c = client();
    let submit = |name: Value| {
        let c = c.clone();
        let url = s.url("/v1/jobs");
        async move { post(&c, url, &json!({"kind": "train", "name": name, "params": {"episodes": 20}})).await }
    };
    let (status, job) = submit(json!("  Sweep 100% of_seeds  ")).await;
    assert_eq!(status, 202, "{job}");
    assert_eq!(job["name"], "Sweep 100% of_seeds", "trimmed");
    let (_, unnamed) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"episodes": 20}})).await;
    assert!(unnamed["name"].is_null());
    let (_, other) = submit(json!("another run")).await;
    // The list searches names: case-insensitive, wildcards taken literally.
    for (query, expected) in [
        ("sweep", vec![&job["id"]]),
        ("100%25", vec![&job["id"]]),
        ("%25", vec![&job["id"]]),
        ("of_", vec![&job["id"]]),
        ("_", vec![&job["id"]]),
        ("RUN", vec![&other["id"]]),
        ("E", vec![&other["id"], &job["id"]]),
        ("zzz", vec![]),
    ] {
        let (status, list) = get(&c, s.url(&format!("/v1/jobs?name={query}"))).await;
        assert_eq!(status, 200);
        let ids: Vec<&Value> = list["jobs"].as_array().unwrap().iter().map(|j| &j["id"]).collect();
        assert_eq!(ids, expected, "name={query}");
    }
    // A name survives a restart with the rest of the job.
    assert!(s.terminate().success());
    let s = db.start(&["--workers", "1"], &[]);
    let (_, stored) = get(&c, s.url(&format!("/v1/jobs/{}", job["id"]))).await;
    assert_eq!(stored["name"], "Sweep 100% of_seeds");
    let submit = |name: Value| {
        let c = c.clone();
        let url = s.url("/v1/jobs");
        async move { post(&c, url, &json!({"kind": "train", "name": name, "params": {"episodes": 20}})).await }
    };
    // Bad names are refused, naming the field.
    for bad in [json!(""), json!("   "), json!("x".repeat(201)), json!("tab\there"), json!(7)] {
        let (status, body) = submit(bad.clone()).await;
        assert_eq!((status, body["error"]["field"].as_str()), (422, Some("name")), "{bad}: {body}");
    }
    // The rerun page starts from the parameters as submitted.
    let page = c.get(s.url(&format!("/ui/jobs/{}/rerun", job["id"]))).send().await.unwrap().text().await.unwrap();
    assert!(page.contains("&#34;episodes&#34;: 20") && !page.contains("&#34;gamma&#34;"), "{page}");
}
