//! The HTTP server end to end: the README walkthrough, persistence, crash recovery,
//! cancellation, bad input and authentication.

#[path = "../common/mod.rs"]
mod common;
mod jobs;
mod reads;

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
    let text = exchange(c.get(s.url("/metrics"))).await.text();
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
    let raw = exchange(c.post(s.url("/v1/jobs")).header("content-type", "application/json").body("{not json")).await;
    assert_eq!(raw.status().as_u16(), 400);
    let body: Value = raw.json();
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
    let r = exchange(c.post(s.url("/v1/jobs")).header("content-type", "application/json").body(huge)).await;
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
