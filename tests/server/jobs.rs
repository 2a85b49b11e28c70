//! Jobs through their lives: cancellation, SIGKILL and SIGTERM in the middle, resumption, a shared
//! pool.

use super::*;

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
    let checkpoint: i64 = {
        use sqlx::Connection;
        let mut conn = sqlx::SqliteConnection::connect(&format!("sqlite://{}", db.display())).await.unwrap();
        sqlx::query_scalar("SELECT json_extract(checkpoint, '$.episodes_done') FROM jobs WHERE id = ?")
            .bind(id)
            .fetch_one(&mut conn)
            .await
            .unwrap()
    };

    let s = ServerProcess::start(&db, &["--lease-seconds", "1"], &[]);
    let job = wait_finished(&c, &s, id).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let (_, weights) = get(&c, s.url(&format!("/v1/weights/{}", job["result"]["weights_id"]))).await;
    let cli = cli_json(&["train", "--grid", "4", "--episodes", "3000", "--seed", "3", "--json"]);
    assert_eq!(weights["w"], cli["w"], "resumed training differs from an uninterrupted run");
    assert_eq!(weights["episodes"], cli["episodes"]);
    let (_, log) = get(&c, s.url(&format!("/v1/weights/{}/log?limit=10000", weights["id"]))).await;
    assert_eq!(log["log"].as_array().unwrap().len() as u64, weights["episodes"].as_u64().unwrap());
    // The second process went on from the checkpoint stored before the kill (the killed one
    // logged no end): it ran only the episodes after it, not the whole run again (which gives
    // the same weights).
    let runs = training_runs(&db.with_extension("log"));
    assert_eq!(runs.len(), 1, "{runs:?}");
    assert!(checkpoint > 0, "a checkpoint was stored before the kill");
    assert_eq!(runs[0], (checkpoint as u64, weights["episodes"].as_u64().unwrap()), "{runs:?}");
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

crate::on_both_backends!(sigkill_mid_evaluation: sigkill_mid_evaluation_resumes_to_the_same_statistics, sigkill_mid_evaluation_on_postgres_resumes_to_the_same_statistics);
