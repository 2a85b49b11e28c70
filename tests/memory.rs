//! Work and memory bounded by what a job really costs: a network's training counts its size
//! and batch in the work cap, a replay buffer counts against the runner's replay memory, and
//! the weights listing gives each Q-function's summary, never a network's parameters (on
//! SQLite and PostgreSQL).
//!
//! The PostgreSQL tests need PEGQ_TEST_POSTGRES (default the local server); without one they
//! print that they were skipped, unless PEGQ_REQUIRE_POSTGRES=1 (set by `.ci/run`).

mod common;

use common::*;
use serde_json::{json, Value};

async fn refused(c: &reqwest::Client, s: &ServerProcess, body: Value) -> Value {
    let (status, answer) = post(c, s.url("/v1/jobs"), &body).await;
    assert_eq!(status, 422, "{body}: {answer}");
    answer["error"].clone()
}

#[tokio::test(flavor = "multi_thread")]
async fn a_learners_cost_and_replay_memory_count_at_submission() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--max-replay-mib", "100"], &[]);
    let c = client();
    // The network: 1% of the cap by its episodes alone, far beyond it at its cost.
    let huge = json!({"q": "mlp", "hidden": [256, 256, 256, 256], "replay": {"capacity": 100000, "batch": 1024},
                      "episodes": 10000000});
    let error = refused(&c, &s, json!({"kind": "train", "params": huge})).await;
    assert!(error["message"].as_str().unwrap().contains("--max-job-work"), "{error}");
    // The same network varied over four widths in a study.
    let widths = json!([[256, 256, 256, 256], [256, 256, 256], [256, 256], [256]]);
    let study = json!({"episodes": 10, "methods": ["m1"], "vary": {"train.hidden": widths},
                       "train": {"q": "mlp", "replay": {"capacity": 100000, "batch": 1024}, "episodes": 100000}});
    let error = refused(&c, &s, json!({"kind": "study", "params": study})).await;
    assert!(error["message"].as_str().unwrap().contains("--max-job-work"), "{error}");
    // A small network, its episodes at about six games each, is taken.
    let (status, job) =
        post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"q": "mlp", "episodes": 3}})).await;
    assert_eq!(status, 202, "{job}");

    // A buffer of a million transitions is beyond this server's 100 MiB of replay memory.
    let big_buffer = json!({"q": "mlp", "episodes": 3, "replay": {"capacity": 1000000, "batch": 32}});
    let error = refused(&c, &s, json!({"kind": "train", "params": big_buffer})).await;
    assert_eq!(error["field"], "replay", "{error}");
    let message = error["message"].as_str().unwrap();
    assert!(message.contains("--max-replay-mib of 100") && message.contains("bytes each"), "{error}");
    let study = json!({"episodes": 10, "methods": ["m1"], "train": {"q": "mlp", "episodes": 3,
                       "replay": {"capacity": 1000000, "batch": 32}}});
    assert_eq!(refused(&c, &s, json!({"kind": "study", "params": study})).await["field"], "replay");
    // One that fits trains.
    let fits = json!({"q": "mlp", "episodes": 3, "max_episodes": 3, "replay": {"capacity": 1000, "batch": 8}});
    let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": fits})).await;
    assert_eq!(status, 202, "{job}");
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
}

async fn the_listing_gives_summaries(db: TestDb) {
    let s = db.start(&[], &[]);
    let c = client();
    let mut ids = Vec::new();
    for params in [json!({"episodes": 3, "max_episodes": 3}), json!({"q": "mlp", "hidden": [8], "episodes": 3})] {
        let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": params})).await;
        assert_eq!(status, 202, "{job}");
        let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
        assert_eq!(job["status"], "succeeded", "{job}");
        ids.push(job["result"]["weights_id"].as_i64().unwrap());
    }
    let check_listing = |page: &Value| {
        let items = page["weights"].as_array().unwrap();
        assert_eq!(items.len(), 2, "{page}");
        let (network, linear) = (&items[0], &items[1]);
        assert_eq!(network["id"].as_i64(), Some(ids[1]));
        assert!(network.get("q").is_none(), "the listing holds no network: {network}");
        // 4 x 8 + 8 weights and biases into the layer, 8 + 1 out of it.
        let expected = json!({"kind": "mlp", "hidden": [8], "activation": "relu", "parameters": 49,
                              "standardized_inputs": false, "pursuers_in_env": false});
        assert_eq!(network["model"], expected);
        assert_eq!(linear["model"]["kind"], "linear");
        assert_eq!(linear["model"]["parameters"], 4);
        assert_eq!(linear["w"].as_array().map(Vec::len), Some(4), "{linear}");
    };
    let (status, page) = get(&c, s.url("/v1/weights")).await;
    assert_eq!(status, 200);
    check_listing(&page);
    // The whole network, by its id.
    let (status, one) = get(&c, s.url(&format!("/v1/weights/{}", ids[1]))).await;
    assert_eq!(status, 200);
    assert_eq!(one["q"]["kind"], "mlp", "{one}");
    assert_eq!(one["model"], page["weights"][0]["model"]);
    // Rows stored before summaries were have theirs read off the model.
    db.execute("UPDATE weights SET model = NULL").await;
    let (_, again) = get(&c, s.url("/v1/weights")).await;
    check_listing(&again);
}

crate::on_both_backends!(the_listing_gives_summaries: the_weights_listing_gives_summaries_on_sqlite, the_weights_listing_gives_summaries_on_postgres);

#[tokio::test(flavor = "multi_thread")]
async fn downloads_are_bounded_and_each_one_completes() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--max-downloads", "1"], &[]);
    let c = client();
    let params = json!({"methods": ["seek"], "episodes": 100000, "seed": 4});
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": params})).await;
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let csv = s.url(&format!("/v1/evaluations/{}/episodes.csv", job["result"]["evaluation_id"]));
    // The first download streams (more than the sockets buffer: it waits on this reader)...
    let first = stream(c.get(&csv)).await;
    assert_eq!(first.status().as_u16(), 200);
    // ...so the second is refused before its first byte.
    let (status, body) = get(&c, csv.clone()).await;
    assert_eq!(status, 503, "{body}");
    assert!(body["error"]["message"].as_str().unwrap().contains("--max-downloads"), "{body}");
    // The first completes, every game in it; then the place is free again.
    let text = first.text().await.unwrap();
    assert_eq!(text.lines().count(), 1 + 100_000);
    let again = exchange(c.get(&csv)).await;
    assert_eq!(again.status().as_u16(), 200);
    assert_eq!(again.text(), text);
}
