//! Leases and what a worker does with them: a late write under an expired lease changes nothing,
//! a claim locks only the row it takes, a cancel and a SIGTERM reach a worker at once, a paused
//! worker requeues nothing, and a worker's own replay memory bound.

use super::*;

/// The store of `pg` with an M-2 evaluation of `episodes` queued, and two workers, a and b.
async fn a_queued_evaluation_and_two_workers(pg: &PgTestDb, episodes: u64) -> (Store, WorkerId, WorkerId) {
    let store = Store::open(&pg.url, None).await.unwrap();
    let input = EvaluateInput { methods: Some(vec![Method::M2]), episodes: Some(episodes), ..Default::default() };
    store.insert_job(&JobSpec::Evaluate(input.resolve(None, u64::MAX).unwrap())).await.unwrap();
    let info = |name: &str| WorkerInfo { name: name.into(), host: "test".into(), pid: 1, threads: 1 };
    let (a, b) = (store.register_worker(&info("a")).await.unwrap(), store.register_worker(&info("b")).await.unwrap());
    (store, a, b)
}

#[tokio::test(flavor = "multi_thread")]
async fn a_write_under_an_expired_lease_changes_nothing() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let (store, a, b) = a_queued_evaluation_and_two_workers(&pg, 10).await;

    let (job, stale) = store.claim_job(a, 0.2).await.unwrap().expect("a queued job");
    assert!(store.claim_job(b, 0.2).await.unwrap().is_none(), "a live lease is never taken");
    // Once the lease expires (waited for, not slept through), b takes the job over, and a's
    // heartbeat no longer holds it.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    let (taken, fresh) = loop {
        if let Some(claimed) = store.claim_job(b, 30.0).await.unwrap() {
            break claimed;
        }
        assert!(std::time::Instant::now() < deadline, "the expired lease was never taken over");
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    };
    assert_eq!(taken.id, job.id);
    assert_ne!(stale.token, fresh.token);
    assert!(store.heartbeat(a, &[(stale.clone(), 0)], 30.0).await.unwrap().is_empty());

    let evaluation = store.evaluation_of_job(job.id).await.unwrap().unwrap().id;
    let episode = |index| EpisodeRecord {
        index,
        method: Method::M2,
        outcome: Outcome::Reached,
        stages: 3,
        final_time: 0.03,
        decision_ns: 1,
    };
    let late = store.store_episodes(&stale, &[(evaluation, &[episode(0), episode(1)])], 2, None).await;
    assert!(matches!(late, Err(StoreError::LeaseLost(id)) if id == job.id), "{late:?}");
    assert_eq!(pg.count("episodes").await, 0, "the late write stored nothing");
    assert_eq!(store.job(job.id).await.unwrap().unwrap().progress_done, 0);
    store.store_episodes(&fresh, &[(evaluation, &[episode(0)])], 1, None).await.unwrap();
    assert_eq!(pg.count("episodes").await, 1);
    // Nor can the stale holder end the job.
    let end = store.finish_job(&stale, pegq::domain::JobStatus::Failed, Some("late"), 0).await;
    assert!(matches!(end, Err(StoreError::LeaseLost(_))));
    assert_eq!(store.job(job.id).await.unwrap().unwrap().status, pegq::domain::JobStatus::Running);
}

/// A helper's claim locks the unit it takes, not the job it joins: while another transaction
/// holds the job's row (as a holder's every store under the job's lease does), a free unit of
/// the job is still claimed. Locking both made the claim skip every unit while the holder
/// stored, and the helper sat out half a second of polling each time.
#[tokio::test(flavor = "multi_thread")]
async fn a_free_unit_is_claimed_while_its_jobs_row_is_held() {
    use sqlx::Connection;
    let Some(pg) = PgTestDb::fresh().await else { return };
    let (store, a, b) = a_queued_evaluation_and_two_workers(&pg, 20_000).await;
    let (job, _) = store.claim_job(a, 30.0).await.unwrap().expect("a queued job");
    let mut holder = sqlx::PgConnection::connect(&pg.url).await.unwrap();
    let mut storing = holder.begin().await.unwrap();
    sqlx::query("SELECT id FROM jobs WHERE id = $1 FOR UPDATE").bind(job.id.0).execute(&mut *storing).await.unwrap();
    let claim = tokio::time::timeout(std::time::Duration::from_secs(30), store.claim_unit(b, 30.0));
    let claimed = claim.await.expect("the claim waits on nothing").unwrap();
    let (claimed_job, unit, _) = claimed.expect("a free unit, with the job's row held elsewhere");
    assert_eq!((claimed_job.id, unit.start), (job.id, 0));
    storing.rollback().await.unwrap();
}

#[tokio::test(flavor = "multi_thread")]
async fn a_cancel_reaches_the_worker_in_another_process() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let api = api_only(&pg, dir.path());
    let workers = workers(&pg, dir.path(), 2);
    let c = client();
    let long = json!({"methods": ["m2"], "pursuers": 10, "episodes": 5_000_000});
    let ids = [submit(&c, &api, "evaluate", &long).await, submit(&c, &api, "evaluate", &long).await];
    for &id in &ids {
        wait_for(&c, &api, id, |j| j["status"] == "running" && j["progress"]["done"].as_u64().unwrap() > 0).await;
    }
    for &id in &ids {
        let (status, _) = post(&c, api.url(&format!("/v1/jobs/{id}/cancel")), &json!({})).await;
        assert_eq!(status, 202);
    }
    for &id in &ids {
        let job = wait_finished(&c, &api, id).await;
        assert_eq!(job["status"], "cancelled", "{job}");
        // What the worker finished before it stopped is kept.
        let (_, e) = get(&c, api.url(&format!("/v1/evaluations/{}", job["result"]["evaluation_id"]))).await;
        assert!(e["methods"]["m2"]["episodes"].as_u64().unwrap() > 0);
    }
    for w in workers {
        assert!(w.terminate().success());
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_worker_paused_past_its_lease_says_it_lost_the_job_and_requeues_nothing() {
    let Some((pg, dir, api, c)) = api_on_a_fresh_database().await else { return };
    let log = dir.path().join("paused.log");
    let paused = WorkerProcess::start(&pg.url, "paused", &log, &worker_args());
    // An episode of this game takes minutes: the paused worker is inside one when it resumes,
    // so its heartbeat, not a write, finds the lease gone.
    let huge = json!({"methods": ["m2"], "pursuers": 1000, "episodes": 2});
    let id = submit(&c, &api, "evaluate", &huge).await;
    wait_for(&c, &api, id, |j| j["status"] == "running").await;
    // Inside its run: the worker says it started the job (then its first stage takes minutes).
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while !std::fs::read_to_string(&log).unwrap().contains(&format!("job started job={id}")) {
        assert!(std::time::Instant::now() < deadline, "the worker never started the job");
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    paused.signal(libc::SIGSTOP);
    let other = WorkerProcess::start(&pg.url, "other", &dir.path().join("other.log"), &worker_args());
    // Its lease (1 s) expires and the other worker takes the job over.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    let paused_id = pg.scalar("SELECT id FROM workers WHERE name = 'paused'").await;
    while pg.scalar(&format!("SELECT COALESCE(worker_id, 0) FROM jobs WHERE id = {id}")).await == paused_id {
        assert!(std::time::Instant::now() < deadline, "the job was not taken over");
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
    paused.signal(libc::SIGCONT);
    // The paused worker hears it lost the job, stops its run within a stage and says so.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(15);
    let text = loop {
        let text = std::fs::read_to_string(&log).unwrap();
        if text.contains(&format!("job ended job={id}")) {
            break text;
        }
        assert!(std::time::Instant::now() < deadline, "the paused worker's run did not end:\n{text}");
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    };
    assert!(text.contains("lease was lost"), "the paused worker did not say it lost the job:\n{text}");
    assert!(!text.contains("job requeued"), "the paused worker claims to have requeued a job it lost:\n{text}");
    let (_, job) = get(&c, api.url(&format!("/v1/jobs/{id}"))).await;
    assert_eq!(job["status"], "running", "the other worker runs it on: {job}");
    post(&c, api.url(&format!("/v1/jobs/{id}/cancel")), &json!({})).await;
    assert_eq!(wait_finished(&c, &api, id).await["status"], "cancelled");
    assert!(paused.terminate().success() && other.terminate().success());
}

#[tokio::test(flavor = "multi_thread")]
async fn a_workers_replay_memory_bound_fails_a_training_that_could_never_fit() {
    let Some((pg, dir, api, c)) = api_on_a_fresh_database().await else { return };
    // The API admits it (its own bound is the default); the worker that takes it has 1 MiB.
    let replay = json!({"q": "mlp", "hidden": [8], "episodes": 3, "max_episodes": 3,
                        "replay": {"capacity": 100000, "batch": 8}});
    let id = submit(&c, &api, "train", &replay).await;
    let args = ["--threads", WORKER_THREADS, "--lease-seconds", LEASE, "--max-replay-mib", "1"];
    let _worker = WorkerProcess::start(&pg.url, "small", &dir.path().join("small.log"), &args);
    let job = wait_finished(&c, &api, id).await;
    assert_eq!(job["status"], "failed", "{job}");
    let error = job["error"].as_str().unwrap_or_default();
    assert!(error.contains("--max-replay-mib"), "the failure names the worker's flag: {error}");
    // One that fits trains on the same worker.
    let fits = json!({"q": "mlp", "hidden": [8], "episodes": 3, "max_episodes": 3,
                      "replay": {"capacity": 1000, "batch": 8}});
    let job = wait_finished(&c, &api, submit(&c, &api, "train", &fits).await).await;
    assert_eq!(job["status"], "succeeded", "{job}");
}

#[tokio::test(flavor = "multi_thread")]
async fn a_workers_sigterm_hands_its_job_back_at_once() {
    let Some((pg, dir, api, c)) = api_on_a_fresh_database().await else { return };
    let long = json!({"methods": ["m2"], "pursuers": 3, "grid": 4, "episodes": 2_000_000, "seed": 5});
    let id = submit(&c, &api, "evaluate", &long).await;
    // A long lease: a job handed back only when its lease ran out would wait 60 s here.
    let args = ["--threads", WORKER_THREADS, "--lease-seconds", "60"];
    let first = WorkerProcess::start(&pg.url, "first", &dir.path().join("first.log"), &args);
    wait_for(&c, &api, id, |j| j["status"] == "running" && j["progress"]["done"].as_u64().unwrap() > 0).await;
    assert!(first.terminate().success());
    // Queued again the moment the worker has gone, its lease released ...
    let handed_back = "SELECT COUNT(*) FROM jobs WHERE id = {id} AND status = 'queued' AND lease_token IS NULL";
    assert_eq!(pg.scalar(&handed_back.replace("{id}", &id.to_string())).await, 1, "the job is queued at once");
    // ... so another worker takes it now, not after the lease.
    let second = WorkerProcess::start(&pg.url, "second", &dir.path().join("second.log"), &args);
    let started = std::time::Instant::now();
    wait_for(&c, &api, id, |j| j["status"] == "running").await;
    assert!(started.elapsed() < std::time::Duration::from_secs(30), "taken after {:?}", started.elapsed());
    post(&c, api.url(&format!("/v1/jobs/{id}/cancel")), &json!({})).await;
    wait_finished(&c, &api, id).await;
    drop(second);
}
