//! Many-process benchmark on PostgreSQL: `cargo bench --bench workers`.
//!
//! 1. Evaluation throughput of one API process (`serve --api-only`) with 1 worker process of 1
//!    or 2 threads against 2 worker processes of 1 thread each, on a queue of evaluations and on
//!    one long evaluation (which the second process helps with by its units).
//!    Then the wall time of one study (its trainings and cells' shards are units).
//! 2. The database cost of the coordination a worker does: a claim, a heartbeat, and an
//!    episode batch written under its lease (mean time per operation, one client), from which
//!    docs/scaling.md works out how many workers one server can feed.
//!
//! Needs a PostgreSQL server (PEGQ_TEST_POSTGRES, default the local one); without one it says so.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use pegq::domain::params::EvaluateInput;
use pegq::domain::JobSpec;
use pegq::engine::dynamics::Outcome;
use pegq::engine::evaluation::EpisodeRecord;
use pegq::engine::policy::Method;
use pegq::store::{Store, WorkerInfo};
use serde_json::{json, Value};

const JOBS: usize = 4;
const EPISODES: u64 = 20_000;
const LONG_EPISODES: u64 = 80_000;
const OPERATIONS: u32 = 2_000;
const BATCH_ROWS: u64 = 2_048;

async fn fresh_database(name: &str) -> Option<String> {
    use sqlx::Connection;
    let admin =
        std::env::var("PEGQ_TEST_POSTGRES").unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/postgres".into());
    let mut conn = sqlx::PgConnection::connect(&admin).await.ok()?;
    sqlx::query(&format!("DROP DATABASE IF EXISTS {name} WITH (FORCE)")).execute(&mut conn).await.ok()?;
    sqlx::query(&format!("CREATE DATABASE {name}")).execute(&mut conn).await.ok()?;
    let (base, _) = admin.rsplit_once('/')?;
    Some(format!("{base}/{name}"))
}

struct Killed(Vec<Child>);

impl Drop for Killed {
    fn drop(&mut self) {
        for child in &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// Wall time for `processes` workers of `threads` threads each to finish the jobs `bodies`
/// (queued before the workers start).
async fn time_to_finish(url: &str, processes: usize, threads: usize, bodies: &[Value]) -> Duration {
    let bin = env!("CARGO_BIN_EXE_pegq");
    let mut api = Command::new(bin)
        .args(["serve", "--api-only", "--addr", "127.0.0.1:0", "--database", url])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(api.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let base = line.trim().strip_prefix("pegq listening on ").unwrap().to_string();
    let mut children = Killed(vec![api]);
    let client = reqwest::Client::new();
    let mut ids = Vec::new();
    for body in bodies {
        let job: Value = client.post(format!("{base}/v1/jobs")).json(body).send().await.unwrap().json().await.unwrap();
        ids.push(job["id"].as_i64().unwrap());
    }
    let start = Instant::now();
    for k in 0..processes {
        let worker = Command::new(bin)
            .args(["worker", "--database", url, "--name", &format!("bench-{k}"), "--threads", &threads.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        children.0.push(worker);
    }
    for id in ids {
        loop {
            let job: Value = client.get(format!("{base}/v1/jobs/{id}")).send().await.unwrap().json().await.unwrap();
            if job["status"] == "succeeded" {
                break;
            }
            assert!(job["status"] != "failed", "{job}");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
    start.elapsed()
}

/// Episodes per second of `processes` workers of `threads` threads each on a queue of `jobs`
/// evaluations of `episodes` episodes.
async fn throughput(url: &str, processes: usize, threads: usize, jobs: usize, episodes: u64) -> f64 {
    let bodies: Vec<Value> = (0..jobs)
        .map(|seed| json!({"kind": "evaluate", "params": {"methods": ["m2"], "pursuers": 3, "episodes": episodes, "seed": seed}}))
        .collect();
    (jobs as u64 * episodes) as f64 / time_to_finish(url, processes, threads, &bodies).await.as_secs_f64()
}

/// A study of 4 M-1 trainings and 4 cells of 2 shards each.
fn bench_study() -> Value {
    json!({"kind": "study", "params": {"name": "bench", "episodes": 16384, "seed": 1, "methods": ["m1", "m2"],
           "game": {"grid": 4}, "vary": {"pursuers": [2, 3], "evader_speed": [0.8, 1.0]},
           "train": {"seeds": 4, "episodes": 4000, "evader_speed": 1.0}}})
}

/// Mean time of a claim, a heartbeat and an episode batch write, in milliseconds.
async fn coordination_costs(url: &str) -> (f64, f64, f64) {
    let store = Store::open(url, None).await.unwrap();
    let info = WorkerInfo { name: "bench".into(), host: "localhost".into(), pid: std::process::id(), threads: 1 };
    let worker = store.register_worker(&info).await.unwrap();
    let input = EvaluateInput { methods: Some(vec![Method::M2]), episodes: Some(BATCH_ROWS), ..Default::default() };
    let spec = JobSpec::Evaluate(input.resolve(None, u64::MAX).unwrap());
    for _ in 0..OPERATIONS {
        store.insert_job(&spec).await.unwrap();
    }
    let mut leases = Vec::new();
    let start = Instant::now();
    for _ in 0..OPERATIONS {
        leases.push(store.claim_job(worker, 3600.0).await.unwrap().unwrap().1);
    }
    let claim = start.elapsed().as_secs_f64() * 1e3 / f64::from(OPERATIONS);
    let held = &[(leases[0].clone(), 0)];
    let start = Instant::now();
    for _ in 0..OPERATIONS {
        store.heartbeat(worker, held, 3600.0).await.unwrap();
    }
    let heartbeat = start.elapsed().as_secs_f64() * 1e3 / f64::from(OPERATIONS);
    let batch: Vec<EpisodeRecord> = (0..BATCH_ROWS)
        .map(|index| EpisodeRecord {
            index,
            method: Method::M2,
            outcome: Outcome::Reached,
            stages: 300,
            final_time: 3.0,
            decision_ns: 1000,
        })
        .collect();
    let writes = 200;
    let start = Instant::now();
    for lease in leases.iter().take(writes) {
        let evaluation = store.evaluation_of_job(lease.job).await.unwrap().unwrap().id;
        store.store_episodes(lease, &[(evaluation, &batch)], BATCH_ROWS, None).await.unwrap();
    }
    let write = start.elapsed().as_secs_f64() * 1e3 / writes as f64;
    (claim, heartbeat, write)
}

fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    runtime.block_on(async {
        let Some(url) = fresh_database("pegq_bench_workers").await else {
            println!("skipped: no PostgreSQL at PEGQ_TEST_POSTGRES");
            return;
        };
        // PEGQ_BENCH_LONG_ONLY=1: the one long evaluation on one and on two processes alone,
        // the path where a second worker's share is lost to the store (docs/scaling.md).
        let long_only = std::env::var("PEGQ_BENCH_LONG_ONLY").as_deref() == Ok("1");
        // A queue of evaluations, and one long evaluation that idle workers share by its units.
        let runs: &[(usize, u64)] = if long_only { &[(1, LONG_EPISODES)] } else { &[(JOBS, EPISODES), (1, LONG_EPISODES)] };
        for &(jobs, episodes) in runs {
            let shapes: &[(usize, usize)] = if long_only { &[(1, 1), (2, 1)] } else { &[(1, 1), (1, 2), (2, 1)] };
            for &(processes, threads) in shapes {
                let url = fresh_database(&format!("pegq_bench_workers_{processes}_{threads}")).await.unwrap();
                let rate = throughput(&url, processes, threads, jobs, episodes).await;
                println!(
                    "evaluation throughput, {processes} worker process(es) x {threads} thread(s), {jobs} job(s) x {episodes} M-2 episodes (N = 3): {rate:.0} episodes/s"
                );
            }
        }
        if long_only {
            return;
        }
        // One study, shared by its units: trainings first, then the cells' shards.
        for (processes, threads) in [(1, 1), (1, 2), (2, 1)] {
            let url = fresh_database(&format!("pegq_bench_study_{processes}_{threads}")).await.unwrap();
            let took = time_to_finish(&url, processes, threads, &[bench_study()]).await;
            println!(
                "study of 4 trainings x 4000 episodes and 4 cells x 16384 games, {processes} worker process(es) x {threads} thread(s): {:.1} s",
                took.as_secs_f64()
            );
        }
        let (claim, heartbeat, write) = coordination_costs(&url).await;
        println!(
            "PostgreSQL per operation (one client): claim {claim:.3} ms, heartbeat of one lease {heartbeat:.3} ms, batch of {BATCH_ROWS} episodes {write:.2} ms"
        );
    });
}
