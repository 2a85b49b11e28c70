//! Many processes on one PostgreSQL database: an API process (`serve --api-only`) and
//! `pegq worker` processes share the queue under leases. Results equal the single-process CLI
//! run bit for bit; a killed worker's job is taken over from what it stored, with nothing lost
//! or stored twice; a late write under an expired lease changes nothing; a cancel reaches the
//! worker in another process. A study, too, is shared by its units (trainings and cells' shards).
//!
//! Needs PostgreSQL (PEGQ_TEST_POSTGRES, default the local server); without one the tests
//! print that they were skipped, unless PEGQ_REQUIRE_POSTGRES=1 (set by `.ci/run`).

#[path = "../common/mod.rs"]
mod common;
mod leases;

use common::*;
use pegq::domain::params::EvaluateInput;
use pegq::domain::{JobSpec, WorkerId};
use pegq::engine::dynamics::Outcome;
use pegq::engine::evaluation::EpisodeRecord;
use pegq::engine::policy::Method;
use pegq::store::{Store, StoreError, WorkerInfo};
use serde_json::{json, Value};

/// Leases short enough that a takeover after SIGKILL comes quickly.
const LEASE: &str = "1";

/// Each test worker's simulation threads.
const WORKER_THREADS: &str = "1";

fn worker_args() -> [&'static str; 4] {
    ["--threads", WORKER_THREADS, "--lease-seconds", LEASE]
}

/// An `--api-only` server on the database, logging into `dir`.
fn api_only(pg: &PgTestDb, dir: &std::path::Path) -> ServerProcess {
    ServerProcess::start_postgres(pg, &dir.join("api.log"), &["--api-only"], &[])
}

/// A fresh database with an `--api-only` server on it (logging into a temporary directory) and
/// a client; None without PostgreSQL.
async fn api_on_a_fresh_database() -> Option<(PgTestDb, tempfile::TempDir, ServerProcess, reqwest::Client)> {
    let pg = PgTestDb::fresh().await?;
    let dir = tempfile::tempdir().unwrap();
    let api = api_only(&pg, dir.path());
    Some((pg, dir, api, client()))
}

/// `n` workers named w0, w1, ... on the database, logging into `dir`.
fn workers(pg: &PgTestDb, dir: &std::path::Path, n: usize) -> Vec<WorkerProcess> {
    workers_leasing(pg, dir, n, LEASE)
}

/// `n` workers whose leases last `lease` seconds.
fn workers_leasing(pg: &PgTestDb, dir: &std::path::Path, n: usize, lease: &str) -> Vec<WorkerProcess> {
    let args = ["--threads", WORKER_THREADS, "--lease-seconds", lease];
    (0..n).map(|k| WorkerProcess::start(&pg.url, &format!("w{k}"), &dir.join(format!("w{k}.log")), &args)).collect()
}

async fn submit(c: &reqwest::Client, s: &ServerProcess, kind: &str, params: &Value) -> i64 {
    let (status, job) = post(c, s.url("/v1/jobs"), &json!({"kind": kind, "params": params})).await;
    assert_eq!(status, 202, "{job}");
    job["id"].as_i64().unwrap()
}

#[tokio::test(flavor = "multi_thread")]
async fn an_api_process_and_three_workers_match_the_cli() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let api = api_only(&pg, dir.path());
    let workers = workers(&pg, dir.path(), 3);
    let c = client();

    let evaluation = json!({"methods": ["m2", "m3", "seek"], "pursuers": 3, "grid": 4, "episodes": 6000, "seed": 11});
    let training = json!({"grid": 4, "episodes": 1500, "seed": 5});
    let study = json!({"name": "spread", "episodes": 1500, "seed": 3, "methods": ["m2", "seek"], "game": {"grid": 4},
                       "vary": {"pursuers": [2, 3]}});
    let ids = [
        submit(&c, &api, "evaluate", &evaluation).await,
        submit(&c, &api, "train", &training).await,
        submit(&c, &api, "study", &study).await,
    ];
    let mut jobs = Vec::new();
    for id in ids {
        let job = wait_finished(&c, &api, id).await;
        assert_eq!(job["status"], "succeeded", "{job}");
        jobs.push(job);
    }

    let (_, e) = get(&c, api.url(&format!("/v1/evaluations/{}", jobs[0]["result"]["evaluation_id"]))).await;
    let cli = cli_eval(&evaluation);
    assert_eq!(e["methods"], cli["methods"], "the workers' statistics differ from the CLI's");
    assert_eq!(pg.count("episodes").await, 3 * 6000 + 2 * 2 * 1500, "every episode stored once");

    let (_, w) = get(&c, api.url(&format!("/v1/weights/{}", jobs[1]["result"]["weights_id"]))).await;
    let cli = cli_json(&["train", "--grid", "4", "--episodes", "1500", "--seed", "5", "--json"]);
    assert_eq!((&w["w"], &w["episodes"]), (&cli["w"], &cli["episodes"]));

    assert_study_matches_cli(&c, &api, &jobs[2], dir.path(), &study).await;

    // The three workers are listed live; the API process is not one.
    let (status, list) = get(&c, api.url("/v1/workers")).await;
    assert_eq!(status, 200);
    let mut names: Vec<&str> =
        list["workers"].as_array().unwrap().iter().map(|w| w["name"].as_str().unwrap()).collect();
    names.sort_unstable();
    assert_eq!(names, ["w0", "w1", "w2"]);
    let done: u64 = list["workers"].as_array().unwrap().iter().map(|w| w["jobs_done"].as_u64().unwrap()).sum();
    assert_eq!(done, 3);
    let stored: u64 = list["workers"].as_array().unwrap().iter().map(|w| w["episodes_stored"].as_u64().unwrap()).sum();
    assert_eq!(stored as i64, pg.count("episodes").await);
    // /metrics has every worker series of every worker, as the list says; with every job done
    // none holds a job or a unit.
    let metrics = exchange(c.get(api.url("/metrics"))).await.text();
    for w in list["workers"].as_array().unwrap() {
        let labels = format!("{{worker=\"{}\",id=\"{}\"}}", w["name"].as_str().unwrap(), w["id"]);
        let series = |name: &str| {
            metric(&metrics, &format!("{name}{labels}")).unwrap_or_else(|| panic!("{name}{labels} in {metrics}"))
        };
        assert_eq!(series("pegq_worker_threads"), w["threads"].as_f64().unwrap());
        assert_eq!(series("pegq_worker_threads"), WORKER_THREADS.parse::<f64>().unwrap(), "each worker's --threads");
        assert_eq!((series("pegq_worker_jobs_held"), series("pegq_worker_units_held")), (0.0, 0.0));
        assert_eq!(series("pegq_worker_jobs_done_total"), w["jobs_done"].as_f64().unwrap());
        assert_eq!(series("pegq_worker_episodes_stored_total"), w["episodes_stored"].as_f64().unwrap());
    }

    // SIGTERM: each worker stops cleanly and leaves the list.
    for w in workers {
        assert!(w.terminate().success());
    }
    let (_, list) = get(&c, api.url("/v1/workers")).await;
    assert_eq!(list["workers"], json!([]));
}

#[tokio::test(flavor = "multi_thread")]
async fn idle_workers_share_one_evaluation_by_its_units() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let api = ServerProcess::start_postgres(
        &pg,
        &dir.path().join("api.log"),
        &["--api-only", "--unit-episodes", "16384"],
        &[],
    );
    let c = client();
    let evaluation = json!({"methods": ["m2", "seek"], "pursuers": 3, "grid": 4, "episodes": 60000, "seed": 21});
    let id = submit(&c, &api, "evaluate", &evaluation).await;
    // Leases long enough that no takeover is real on a loaded machine (the suite runs this beside
    // other tests on two cores): a warning below is then the holder's mistake, never the load's.
    let workers = workers_leasing(&pg, dir.path(), 3, "10");
    let job = wait_finished(&c, &api, id).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    // 60,000 episodes are 2 units of 16,384, then a tail of halving units (13,312, 6,144,
    // 3,072, 2,048, 1,024, 1,024, and the last 608), all done; the two workers that do not
    // hold the job computed some.
    assert_eq!(pg.scalar("SELECT COUNT(*) FROM units WHERE status = 'done'").await, 9);
    assert_eq!(pg.scalar("SELECT COUNT(*) FROM units WHERE stop - start = 16384").await, 2);
    assert_eq!(pg.scalar("SELECT MIN(stop - start) FROM units").await, 608);
    assert_eq!(pg.scalar("SELECT CAST(SUM(stop - start) AS BIGINT) FROM units").await, 60000);
    let sharing = pg.scalar("SELECT COUNT(DISTINCT worker_id) FROM units").await;
    assert!(sharing >= 2, "only {sharing} worker(s) computed units");
    let (_, e) = get(&c, api.url(&format!("/v1/evaluations/{}", job["result"]["evaluation_id"]))).await;
    let cli = cli_eval(&evaluation);
    assert_eq!(e["methods"], cli["methods"], "the shared evaluation differs from the CLI's");
    assert_eq!(pg.count("episodes").await, 2 * 60000, "every episode stored once");
    for w in workers {
        assert!(w.terminate().success());
    }
    // Nothing went wrong on the way: no worker took a unit it had stored for a lost lease.
    for k in 0..3 {
        let log = std::fs::read_to_string(dir.path().join(format!("w{k}.log"))).unwrap();
        assert!(!log.contains("WARN") && !log.contains("ERROR"), "w{k} warned:\n{log}");
    }
}

/// Check a finished study job's cells against the single-process CLI run of `params`: the
/// statistics and paired tests bit for bit. Returns the served study.
async fn assert_study_matches_cli(
    c: &reqwest::Client,
    api: &ServerProcess,
    job: &Value,
    dir: &std::path::Path,
    params: &Value,
) -> Value {
    assert_eq!(job["status"], "succeeded", "{job}");
    let (_, served) = get(c, api.url(&format!("/v1/studies/{}", job["result"]["study_id"]))).await;
    let local = cli_study(dir, params);
    let (local, cells) = (local["cells"].as_array().unwrap(), served["cells"].as_array().unwrap());
    assert_eq!(local.len(), cells.len());
    for (l, s) in local.iter().zip(cells) {
        assert_eq!(without_ids(&l["methods"]), without_ids(&s["methods"]), "cell {}", s["index"]);
        assert_eq!(without_ids(&l["paired"]), without_ids(&s["paired"]), "cell {}", s["index"]);
    }
    served
}

/// A study that is 7 units: 3 M-1 trainings, and 2 cells of 2 shards each (8,192 + 1,808
/// episodes), each cell 5 (evaluation, method) pairs (m2 and seek, and m1 once per seed).
fn shared_study() -> Value {
    json!({"name": "shared", "episodes": 10000, "seed": 4, "methods": ["m1", "m2", "seek"], "game": {"grid": 4},
           "vary": {"pursuers": [2, 3]}, "train": {"seeds": 3, "episodes": 5000}})
}

/// An `--api-only` process with the shared study queued (no worker runs yet); its job id.
async fn api_with_shared_study(pg: &PgTestDb, dir: &std::path::Path) -> (ServerProcess, reqwest::Client, i64) {
    let api = api_only(pg, dir);
    let c = client();
    let id = submit(&c, &api, "study", &shared_study()).await;
    (api, c, id)
}

/// What the shared study stores, each exactly once: episode rows, weights and log rows.
async fn assert_shared_study_stored_once(pg: &PgTestDb) {
    assert_eq!(pg.count("episodes").await, 2 * 5 * 10000, "every episode stored once");
    assert_eq!(pg.count("weights").await, 3, "every training stored once");
    let trained = pg.scalar("SELECT CAST(SUM(episodes) AS BIGINT) FROM weights").await;
    assert_eq!(pg.count("training_log").await, trained, "one log row per training episode");
    // 3 trainings, and each cell's 10,000 games in a tail of halving shards (4,096, 2,048,
    // 1,024, 1,024, 1,024, 784).
    assert_eq!(pg.scalar("SELECT COUNT(*) FROM units WHERE status = 'done'").await, 3 + 2 * 6);
}

#[tokio::test(flavor = "multi_thread")]
async fn idle_workers_share_one_study_by_its_units() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let (api, c, id) = api_with_shared_study(&pg, dir.path()).await;
    let workers = workers(&pg, dir.path(), 3);
    let job = wait_finished(&c, &api, id).await;
    assert_study_matches_cli(&c, &api, &job, dir.path(), &shared_study()).await;
    assert_shared_study_stored_once(&pg).await;
    // The two workers that do not hold the job trained runs and computed cells' shards.
    for kind in ["training", "cell"] {
        let sharing = pg.scalar(&format!("SELECT COUNT(DISTINCT worker_id) FROM units WHERE kind = '{kind}'")).await;
        assert!(sharing >= 2, "only {sharing} worker(s) computed {kind} units");
    }
    for w in workers {
        assert!(w.terminate().success());
    }
}

/// Wait until the worker `name` holds a running unit of `kind`.
async fn wait_for_unit(pg: &PgTestDb, name: &str, kind: &str) {
    let held = format!(
        "SELECT COUNT(*) FROM units u JOIN workers w ON w.id = u.worker_id \
         WHERE w.name = '{name}' AND u.status = 'running' AND u.kind = '{kind}'"
    );
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while pg.scalar(&held).await == 0 {
        assert!(std::time::Instant::now() < deadline, "{name} never took a {kind} unit");
        tokio::time::sleep(std::time::Duration::from_millis(10)).await;
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn helpers_killed_in_a_study_training_and_shard_lose_nothing() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let (api, c, id) = api_with_shared_study(&pg, dir.path()).await;
    let holder = WorkerProcess::start(&pg.url, "holder", &dir.path().join("holder.log"), &worker_args());
    wait_for(&c, &api, id, |j| j["status"] == "running").await;
    // Each helper has nothing to take whole, so it takes a unit; it dies in the middle of it.
    let trainer = WorkerProcess::start(&pg.url, "trainer", &dir.path().join("trainer.log"), &worker_args());
    wait_for_unit(&pg, "trainer", "training").await;
    trainer.kill();
    let evaluator = WorkerProcess::start(&pg.url, "evaluator", &dir.path().join("evaluator.log"), &worker_args());
    wait_for_unit(&pg, "evaluator", "cell").await;
    // The workers list says who holds what: the holder its job, the helper one unit.
    let (status, list) = get(&c, api.url("/v1/workers")).await;
    assert_eq!(status, 200);
    let held = |name: &str| {
        let w = list["workers"].as_array().unwrap().iter().find(|w| w["name"] == name).unwrap();
        (w["jobs_held"].as_u64().unwrap(), w["units_held"].as_u64().unwrap())
    };
    assert_eq!(held("evaluator"), (0, 1), "{list}");
    assert_eq!(held("holder").0, 1, "{list}");
    evaluator.kill();
    let job = wait_finished(&c, &api, id).await;
    assert_study_matches_cli(&c, &api, &job, dir.path(), &shared_study()).await;
    assert_shared_study_stored_once(&pg).await;
    assert!(holder.terminate().success());
}

#[tokio::test(flavor = "multi_thread")]
async fn a_helper_killed_in_its_unit_loses_nothing() {
    let Some((pg, dir, api, c)) = api_on_a_fresh_database().await else { return };
    let evaluation = json!({"methods": ["m2", "m3"], "pursuers": 3, "grid": 4, "episodes": 30000, "seed": 8});
    let id = submit(&c, &api, "evaluate", &evaluation).await;
    let _holder = WorkerProcess::start(&pg.url, "holder", &dir.path().join("holder.log"), &worker_args());
    wait_for(&c, &api, id, |j| j["status"] == "running").await;
    // The helper has nothing to take whole: it takes a unit; it dies in the middle of it.
    let helper = WorkerProcess::start(&pg.url, "helper", &dir.path().join("helper.log"), &worker_args());
    wait_for_unit(&pg, "helper", "episodes").await;
    helper.kill();
    let job = wait_finished(&c, &api, id).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let (_, e) = get(&c, api.url(&format!("/v1/evaluations/{}", job["result"]["evaluation_id"]))).await;
    let cli = cli_eval(&evaluation);
    assert_eq!(e["methods"], cli["methods"]);
    assert_eq!(pg.count("episodes").await, 2 * 30000, "every episode stored exactly once");
}

#[tokio::test(flavor = "multi_thread")]
async fn a_killed_workers_jobs_are_taken_over_and_nothing_is_lost_or_doubled() {
    let Some((pg, dir, api, c)) = api_on_a_fresh_database().await else { return };
    let log = |name: &str| dir.path().join(format!("{name}.log"));

    // An evaluation and a training, both held by the first worker when it is killed.
    let evaluation = json!({"methods": ["m2", "m3"], "pursuers": 3, "grid": 3, "episodes": 20000, "seed": 5});
    let training = json!({"grid": 4, "episodes": 4000, "seed": 3});
    let eval_id = submit(&c, &api, "evaluate", &evaluation).await;
    let train_id = submit(&c, &api, "train", &training).await;
    let first = WorkerProcess::start(
        &pg.url,
        "first",
        &log("first"),
        &["--threads", "1", "--lease-seconds", LEASE, "--max-concurrent-jobs", "2"],
    );
    wait_for(&c, &api, eval_id, |j| j["progress"]["done"].as_u64().unwrap() >= 4000).await;
    let running = wait_for(&c, &api, train_id, |j| j["progress"]["done"].as_u64().unwrap() >= 500).await;
    assert_eq!(running["status"], "running", "{running}");
    first.kill();
    let (_, evaluating) = get(&c, api.url(&format!("/v1/jobs/{eval_id}"))).await;
    assert_eq!(evaluating["status"], "running", "the evaluation finished before the kill: {evaluating}");
    // The API process dies too, and comes back: it holds nothing, so nothing is lost.
    api.kill();
    let api = ServerProcess::start_postgres(&pg, &log("api2"), &["--api-only"], &[]);

    let second = WorkerProcess::start(
        &pg.url,
        "second",
        &log("second"),
        &["--threads", "2", "--lease-seconds", LEASE, "--max-concurrent-jobs", "2"],
    );
    let e_job = wait_finished(&c, &api, eval_id).await;
    let t_job = wait_finished(&c, &api, train_id).await;
    assert_eq!(
        (e_job["status"].as_str(), t_job["status"].as_str()),
        (Some("succeeded"), Some("succeeded")),
        "{e_job}\n{t_job}"
    );

    let (_, e) = get(&c, api.url(&format!("/v1/evaluations/{}", e_job["result"]["evaluation_id"]))).await;
    let cli = cli_eval(&evaluation);
    assert_eq!(e["methods"], cli["methods"], "the taken-over evaluation differs from an uninterrupted run");
    assert_eq!(pg.count("episodes").await, 2 * 20000, "every episode stored exactly once");
    let (_, w) = get(&c, api.url(&format!("/v1/weights/{}", t_job["result"]["weights_id"]))).await;
    let cli = cli_json(&["train", "--grid", "4", "--episodes", "4000", "--seed", "3", "--json"]);
    assert_eq!((&w["w"], &w["episodes"]), (&cli["w"], &cli["episodes"]));
    assert_eq!(pg.count("training_log").await, cli["episodes"].as_i64().unwrap(), "one log row per episode");
    assert!(second.terminate().success());
}
