//! Learners beyond the paper's through the server: a network is trained, stored, served and
//! played by M-1 as the command line trains and plays it, bit for bit; a training resumes
//! exactly after SIGKILL on SQLite and PostgreSQL (from its checkpoint, or from its seed when
//! it learns from replay); bad learner options get 422 naming the field.
//!
//! The PostgreSQL tests need PEGQ_TEST_POSTGRES (default the local server); without one they
//! print that they were skipped, unless PEGQ_REQUIRE_POSTGRES=1 (set by `.ci/run`).

mod common;

use common::*;
use serde_json::{json, Value};

/// The command line's flags for a training job's params (`hidden` comma-joined, `replay` as
/// CAPACITY,BATCH).
fn train_args(params: &Value) -> Vec<String> {
    let mut args = vec!["train".to_string()];
    for (key, value) in params.as_object().unwrap() {
        args.push(format!("--{}", key.replace('_', "-")));
        args.push(match (key.as_str(), value) {
            ("hidden", Value::Array(widths)) => widths.iter().map(Value::to_string).collect::<Vec<_>>().join(","),
            ("replay", r) => format!("{},{}", r["capacity"], r["batch"]),
            (_, Value::String(text)) => text.clone(),
            (_, other) => other.to_string(),
        });
    }
    args.push("--json".into());
    args
}

fn cli_train(params: &Value) -> Value {
    let args = train_args(params);
    cli_json(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

#[tokio::test(flavor = "multi_thread")]
async fn a_network_is_trained_served_and_played_as_the_command_line_does() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    let params = json!({"q": "mlp", "hidden": [8, 8], "activation": "tanh", "optimizer": "adam", "alpha": 0.01,
        "target_sync": 100, "loss": "huber", "input_scaling": "standardize", "episodes": 150, "seed": 5});
    let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": params})).await;
    assert_eq!(status, 202, "{job}");
    assert_eq!(job["params"]["hidden"], json!([8, 8]));
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let weights_id = job["result"]["weights_id"].as_i64().unwrap();
    let (_, weights) = get(&c, s.url(&format!("/v1/weights/{weights_id}"))).await;
    assert_eq!(weights["q"]["kind"], "mlp");
    assert_eq!(weights["q"]["activation"], "tanh");
    assert_eq!(weights["q"]["layers"].as_array().unwrap().len(), 3);
    assert!(weights["q"]["scaler"]["count"].as_u64().unwrap() > 0, "{weights}");
    assert!(weights.get("w").is_none(), "a network has no linear weights: {weights}");
    assert_eq!(weights["params"]["optimizer"], "adam");
    assert!(weights["seconds"].as_f64().unwrap() > 0.0);
    // alpha 0.01 with the paper's decay 0.9 is below 1e-6 from episode 88 (0.01 * 0.9^88 < 1e-6).
    assert_eq!(weights["step_size_vanished_at"], 88);
    let cli = cli_train(&params);
    assert_eq!(weights["q"], cli["q"], "the server's network differs from the command line's");
    assert_eq!(weights["episodes"], cli["episodes"]);
    assert_eq!(weights["step_size_vanished_at"], cli["step_size_vanished_at"]);

    let (_, log) = get(&c, s.url(&format!("/v1/weights/{weights_id}/log?limit=1000"))).await;
    let log = log["log"].as_array().unwrap();
    assert_eq!(log.len(), 150);
    assert!(log.iter().all(|e| e["loss"].as_f64().is_some_and(|l| l >= 0.0) && e.get("weights").is_none()));
    let response = exchange(c.get(s.url(&format!("/v1/weights/{weights_id}/curve.svg")))).await;
    let svg = response.text();
    assert!(svg.contains("loss (50-ep. mean)") && svg.contains("alpha &lt; 1e-6") && svg.contains("from episode 88"));
    let page = exchange(c.get(s.url(&format!("/ui/weights/{weights_id}")))).await.text();
    assert!(page.contains("mlp [8, 8] tanh") && page.contains("episode 88"), "{page}");

    // M-1 plays the stored network as `pegq eval --weights FILE` plays the file.
    let evaluation = json!({"methods": ["m1", "m3"], "weights_id": weights_id, "grid": 3, "pursuers": 3,
        "episodes": 300, "seed": 2});
    let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": evaluation})).await;
    assert_eq!(status, 202, "{job}");
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let (_, e) = get(&c, s.url(&format!("/v1/evaluations/{}", job["result"]["evaluation_id"]))).await;
    assert!(e["decision_time_us"]["m1"].as_f64().unwrap() > 0.0, "{e}");
    let file = dir.path().join("weights.json");
    std::fs::write(&file, weights.to_string()).unwrap();
    let played = cli_json(&[
        "eval",
        "--methods",
        "m1,m3",
        "--weights",
        file.to_str().unwrap(),
        "--grid",
        "3",
        "--pursuers",
        "3",
        "--episodes",
        "300",
        "--seed",
        "2",
        "--json",
    ]);
    assert_eq!(e["methods"], played["methods"]);
    assert!(
        e["methods"]["m1"]["captured"]["count"] != e["methods"]["m3"]["captured"]["count"]
            || e["methods"]["m1"]["reached"]["count"] != e["methods"]["m3"]["reached"]["count"]
            || e["methods"]["m1"]["mean_stages"] != e["methods"]["m3"]["mean_stages"],
        "M-1 played the network, not M-3: {e}"
    );

    // Bad options are named.
    for (params, field) in [
        (json!({"hidden": [8]}), "hidden"),
        (json!({"q": "mlp", "hidden": [0]}), "hidden"),
        (json!({"q": "mlp", "hidden": [8, 8, 8, 8, 8]}), "hidden"),
        (json!({"q": "cnn"}), "q"),
        (json!({"q": "mlp", "activation": "sigmoid"}), "activation"),
        (json!({"replay": {"capacity": 0, "batch": 1}}), "replay"),
        (json!({"replay": {"capacity": 10, "batch": 20}}), "replay"),
        (json!({"replay": {"capacity": 10}}), "replay"),
        (json!({"reward_clip": -1}), "reward_clip"),
        (json!({"target_sync": -1}), "target_sync"),
        (json!({"pursuers_in_env": "yes"}), "pursuers_in_env"),
    ] {
        let (status, body) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": params})).await;
        assert_eq!(status, 422, "{params}: {body}");
        assert_eq!(body["error"]["field"], field, "{params}: {body}");
    }
}

/// The episodes of the checkpoint a training job stored, if any.
async fn checkpoint_episodes(db: &TestDb, job: i64) -> Option<i64> {
    use sqlx::Connection;
    match db {
        TestDb::Sqlite(dir) => {
            let url = format!("sqlite://{}", dir.path().join("pegq.db").display());
            let mut conn = sqlx::SqliteConnection::connect(&url).await.unwrap();
            sqlx::query_scalar("SELECT json_extract(checkpoint, '$.episodes_done') FROM jobs WHERE id = ?")
                .bind(job)
                .fetch_one(&mut conn)
                .await
                .unwrap()
        }
        TestDb::Postgres(pg, _) => {
            let mut conn = sqlx::PgConnection::connect(&pg.url).await.unwrap();
            sqlx::query_scalar("SELECT (checkpoint->>'episodes_done')::bigint FROM jobs WHERE id = $1")
                .bind(job)
                .fetch_one(&mut conn)
                .await
                .unwrap()
        }
    }
}

/// Kill a server mid-training of `params`, restart it, and compare the network with the
/// command line's; returns the checkpoint's episodes at the kill.
async fn killed_and_resumed(db: &TestDb, params: &Value) -> Option<i64> {
    let c = client();
    let s = db.start(&["--lease-seconds", "1"], &[]);
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": params})).await;
    let id = job["id"].as_i64().unwrap();
    wait_for(&c, &s, id, |j| j["progress"]["done"].as_u64().unwrap() >= 400).await;
    // A run without replay checkpoints: wait for one to be stored (a run with replay never
    // stores one and restarts from its seed).
    if params.get("replay").is_none() {
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
        while checkpoint_episodes(db, id).await.is_none() {
            assert!(std::time::Instant::now() < deadline, "no checkpoint was stored");
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        }
    }
    // Still running when killed, read just before the kill.
    let (_, running) = get(&c, s.url(&format!("/v1/jobs/{id}"))).await;
    assert_eq!(running["status"], "running", "the job finished before the kill; make it longer: {running}");
    s.kill();
    let at_kill = checkpoint_episodes(db, id).await;

    let s = db.start(&["--lease-seconds", "1"], &[]);
    let job = wait_finished(&c, &s, id).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let (_, weights) = get(&c, s.url(&format!("/v1/weights/{}", job["result"]["weights_id"]))).await;
    let cli = cli_train(params);
    assert_eq!(weights["q"], cli["q"], "resumed training differs from an uninterrupted run");
    assert_eq!(weights["episodes"], cli["episodes"]);
    let (_, log) = get(&c, s.url(&format!("/v1/weights/{}/log?limit=10000", weights["id"]))).await;
    let log = log["log"].as_array().unwrap();
    assert_eq!(log.len() as u64, weights["episodes"].as_u64().unwrap());
    assert!(log.iter().enumerate().all(|(i, e)| e["episode"] == i));
    // The restarted process ran from the checkpoint at the kill, or from the seed without one
    // (the same weights either way, so only this tells them apart).
    let runs = training_runs(&db.log_path());
    let last = *runs.last().expect("the restarted server logged its run");
    let total = weights["episodes"].as_u64().unwrap();
    assert_eq!(last, (at_kill.map_or(0, |n| n as u64), total), "{runs:?}");
    at_kill
}

async fn networks_resume_exactly(db: TestDb) {
    // Without replay: from the checkpoint (target network, Adam's moments and the scaler in it).
    let params = json!({"q": "mlp", "hidden": [8, 8], "optimizer": "adam", "alpha": 0.01, "alpha_decay": 0.999,
        "target_sync": 200, "input_scaling": "standardize", "grid": 4, "episodes": 1200, "max_episodes": 1200,
        "seed": 3});
    let at_kill = killed_and_resumed(&db, &params).await;
    assert!(at_kill.is_some_and(|n| n > 0), "a network's run is checkpointed as it goes: {at_kill:?}");
    // With replay: no checkpoint, so it restarts from its seed, to the same bits.
    let params = json!({"q": "mlp", "hidden": [8], "replay": {"capacity": 2000, "batch": 4}, "alpha": 0.01,
        "alpha_decay": 0.999, "grid": 4, "episodes": 4000, "max_episodes": 4000, "seed": 4});
    assert_eq!(killed_and_resumed(&db, &params).await, None, "a replay run stores no checkpoint");
}

crate::on_both_backends!(networks_resume_exactly: networks_resume_exactly_after_sigkill_on_sqlite, networks_resume_exactly_after_sigkill_on_postgres);

/// A study of two learners over a sweep of the training capture radius: 3 cells, each playing
/// M-2 and both learners' M-1 trained with its radius, two seeds each.
fn learners_study() -> Value {
    json!({"name": "learners", "episodes": 600, "seed": 9, "methods": ["m1", "m2"],
        "game": {"grid": 3, "pursuers": 3},
        "learners": {"linear": {}, "mlp": {"q": "mlp", "hidden": [8], "alpha": 0.01}},
        "train": {"seeds": 2, "episodes": 100},
        "vary": {"train.capture_radius": [0.01, 0.05, 0.1]}})
}

/// Discordant games of two M-1 evaluations of a cell, counted from their stored episodes.
async fn discordant_from_episodes(c: &reqwest::Client, s: &ServerProcess, a: i64, b: i64, outcome: &str) -> (u64, u64) {
    let outcomes = |id: i64| {
        let url = s.url(&format!("/v1/evaluations/{id}/episodes?method=m1&limit=1000"));
        async move {
            let (_, page) = get(c, url).await;
            assert!(page["next_cursor"].is_null(), "one page holds the cell: {page}");
            page["episodes"].as_array().unwrap().iter().map(|e| e["outcome"] == outcome).collect::<Vec<bool>>()
        }
    };
    let (a, b) = (outcomes(a).await, outcomes(b).await);
    assert_eq!(a.len(), b.len());
    a.iter().zip(&b).fold((0, 0), |(x, y), (p, q)| (x + u64::from(*p && !*q), y + u64::from(*q && !*p)))
}

/// Check a finished learners study as served: every learner in every cell, trained with the
/// cell's capture radius, compared seed by seed with counts from the stored episodes.
async fn check_learners_study(c: &reqwest::Client, s: &ServerProcess, job: &Value) -> Value {
    assert_eq!(job["status"], "succeeded", "{job}");
    let (_, study) = get(c, s.url(&format!("/v1/studies/{}", job["result"]["study_id"]))).await;
    assert_eq!(study["spec"]["m1_runs"].as_array().unwrap().len(), 12);
    let cells = study["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 3);
    let mut learner_tests = 0;
    for cell in cells {
        let keys: Vec<&String> = cell["methods"].as_object().unwrap().keys().collect();
        assert_eq!(keys, ["m1:linear", "m1:mlp", "m2"], "{cell}");
        assert_eq!(cell["methods"]["m1:mlp"]["per_seed"].as_array().unwrap().len(), 2);
        let radius = &cell["setting"]["train.capture_radius"];
        let evaluations = cell["evaluations"].as_array().unwrap();
        assert_eq!(evaluations.len(), 5, "{cell}");
        let trained: Vec<&Value> = evaluations.iter().filter(|e| e["weights_id"].is_i64()).collect();
        assert_eq!(trained.len(), 4, "two seeds of each learner: {cell}");
        for e in trained {
            let (_, w) = get(c, s.url(&format!("/v1/weights/{}", e["weights_id"]))).await;
            assert_eq!(&w["params"]["capture_radius"], radius, "trained with the cell's radius");
            assert_eq!(w["q"]["kind"].as_str(), (e["learner"] == "mlp").then_some("mlp"), "{w}");
        }
        let training = cell["training"].as_array().unwrap();
        assert_eq!(training.len(), 4);
        assert!(training
            .iter()
            .all(|t| t["episodes"].as_u64().unwrap() >= 100 && t["seconds"].as_f64().unwrap() > 0.0));
        for t in cell["paired"].as_array().unwrap().iter().filter(|t| t["a"] == "m1:linear" && t["b"] == "m1:mlp") {
            learner_tests += 1;
            let evaluation = |weights: &Value| {
                evaluations.iter().find(|e| &e["weights_id"] == weights).unwrap()["evaluation_id"].as_i64().unwrap()
            };
            let (a, b) = (evaluation(&t["weights_id"]), evaluation(&t["b_weights_id"]));
            let seed = |id: i64| evaluations.iter().find(|e| e["evaluation_id"] == id).unwrap()["train_seed"].clone();
            assert_eq!((seed(a), seed(b)), (t["train_seed"].clone(), t["train_seed"].clone()), "same seed: {t}");
            let counted = discordant_from_episodes(c, s, a, b, t["outcome"].as_str().unwrap()).await;
            assert_eq!(counted, (t["a_only"].as_u64().unwrap(), t["b_only"].as_u64().unwrap()), "{t}");
        }
    }
    // Each cell: 2 seeds x 2 outcomes.
    assert_eq!(learner_tests, 12);
    study
}

#[tokio::test(flavor = "multi_thread")]
async fn a_study_compares_two_learners_over_a_training_sweep_from_curl_and_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--workers", "2"], &[]);
    let c = client();
    let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "study", "params": learners_study()})).await;
    assert_eq!(status, 202, "{job}");
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    let study = check_learners_study(&c, &s, &job).await;
    let local = cli_study(dir.path(), &learners_study());
    let (local_cells, served_cells) = (local["cells"].as_array().unwrap(), study["cells"].as_array().unwrap());
    assert!(!served_cells.is_empty() && local_cells.len() == served_cells.len(), "{} cells", local_cells.len());
    for (l, served) in local_cells.iter().zip(served_cells) {
        assert_eq!(without_ids(&l["methods"]), without_ids(&served["methods"]));
        assert_eq!(without_ids(&l["paired"]), without_ids(&served["paired"]));
    }
    let csv = exchange(c.get(s.url(&format!("/v1/studies/{}/cells.csv", study["id"])))).await;
    let csv = csv.text();
    assert!(csv.lines().next().unwrap().starts_with("cell,train.capture_radius,method"), "{csv}");
    // A row per seed and cell, and one of the seeds pooled per cell.
    assert_eq!(csv.lines().filter(|l| l.contains(",m1:mlp,")).count(), 6 + 3);
    let page = exchange(c.get(s.url(&format!("/ui/studies/{}", study["id"])))).await.text();
    assert!(page.contains("M-1:mlp"), "the page names the learners");
}

#[tokio::test(flavor = "multi_thread")]
async fn postgres_workers_share_a_learners_study_to_the_same_results() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let api = ServerProcess::start_postgres(&pg, &dir.path().join("api.log"), &["--api-only"], &[]);
    let c = client();
    let (status, job) = post(&c, api.url("/v1/jobs"), &json!({"kind": "study", "params": learners_study()})).await;
    assert_eq!(status, 202, "{job}");
    let workers: Vec<WorkerProcess> = (0..2)
        .map(|k| {
            let log = dir.path().join(format!("w{k}.log"));
            WorkerProcess::start(&pg.url, &format!("w{k}"), &log, &["--threads", "1", "--lease-seconds", "1"])
        })
        .collect();
    let job = wait_finished(&c, &api, job["id"].as_i64().unwrap()).await;
    let study = check_learners_study(&c, &api, &job).await;
    let local = cli_study(dir.path(), &learners_study());
    let (local_cells, served_cells) = (local["cells"].as_array().unwrap(), study["cells"].as_array().unwrap());
    assert!(!served_cells.is_empty() && local_cells.len() == served_cells.len(), "{} cells", local_cells.len());
    for (l, served) in local_cells.iter().zip(served_cells) {
        assert_eq!(without_ids(&l["methods"]), without_ids(&served["methods"]));
        assert_eq!(without_ids(&l["paired"]), without_ids(&served["paired"]));
    }
    assert_eq!(pg.count("weights").await, 12, "every training stored once");
    for w in workers {
        assert!(w.terminate().success());
    }
}
