//! Load benchmark of the experiment server: `cargo bench --bench server_load`.
//!
//! Starts the real server (library entry point, real SQLite file) and measures
//! 1. per-episode rows stored per second through the store's batched writes, on SQLite and
//!    (where `PEGQ_TEST_POSTGRES` or the local default answers) PostgreSQL, and
//! 2. GET /v1/jobs/{id} latency while two evaluation jobs keep both cores busy, and
//! 3. GET /healthz latency with 2000 event streams open (`PEGQ_BENCH_STREAMS_ONLY=1`: only this).
//!
//! `PEGQ_BENCH_CONNECTIONS_ONLY=1` measures only GET /v1/jobs/{id} with 64 connections (at
//! `--worker-nice 10`, or `PEGQ_BENCH_NICE`), busy and then idle (its jobs cancelled): the
//! idle figure is the floor of 64 connections and the load generator on the same cores.

use std::time::{Duration, Instant};

use pegq::domain::params::EvaluateInput;
use pegq::domain::JobSpec;
use pegq::engine::dynamics::Outcome;
use pegq::engine::evaluation::EpisodeRecord;
use pegq::engine::policy::Method;
use pegq::jobs::{RunnerConfig, SubmissionLimits, Threads};
use pegq::server::{Server, ServerConfig};
use pegq::store::{Store, WorkerInfo};
use serde_json::{json, Value};

const ROWS: u64 = 600_000;
const BATCH_ROWS: u64 = 3 * 1024;
const REQUESTS: usize = 4_000;

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() as f64 - 1.0) * p).round() as usize]
}

/// A fresh PostgreSQL database for the benchmark on the server of `PEGQ_TEST_POSTGRES`, or None.
async fn bench_postgres() -> Option<String> {
    use sqlx::Connection;
    let admin =
        std::env::var("PEGQ_TEST_POSTGRES").unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/postgres".into());
    let mut conn = sqlx::PgConnection::connect(&admin).await.ok()?;
    sqlx::query("DROP DATABASE IF EXISTS pegq_bench WITH (FORCE)").execute(&mut conn).await.ok()?;
    sqlx::query("CREATE DATABASE pegq_bench").execute(&mut conn).await.ok()?;
    let (base, _) = admin.rsplit_once('/')?;
    Some(format!("{base}/pegq_bench"))
}

async fn store_throughput(url: &str) -> f64 {
    let store = Store::open(url, None).await.unwrap();
    let input = EvaluateInput {
        methods: Some(vec![Method::M2, Method::M3, Method::Seek]),
        episodes: Some(ROWS / 3),
        ..Default::default()
    };
    store.insert_job(&JobSpec::Evaluate(input.resolve(None, u64::MAX).unwrap())).await.unwrap();
    let info = WorkerInfo { name: "bench".into(), host: "localhost".into(), pid: std::process::id(), threads: 1 };
    let worker = store.register_worker(&info).await.unwrap();
    let (job, lease) = store.claim_job(worker, 3600.0).await.unwrap().expect("the job just queued");
    let evaluation = store.evaluation_of_job(job.id).await.unwrap().unwrap().id;
    let methods = [Method::M2, Method::M3, Method::Seek];
    let batches: Vec<Vec<EpisodeRecord>> = (0..ROWS / BATCH_ROWS)
        .map(|b| {
            (0..BATCH_ROWS)
                .map(|k| {
                    let row = b * BATCH_ROWS + k;
                    EpisodeRecord {
                        index: row / 3,
                        method: methods[(row % 3) as usize],
                        outcome: if row.is_multiple_of(2) { Outcome::Captured } else { Outcome::Reached },
                        stages: (row % 997) as u32,
                        final_time: (row % 997) as f64 * 0.01,
                        decision_ns: row % 1000,
                    }
                })
                .collect()
        })
        .collect();
    let start = Instant::now();
    for (b, batch) in batches.iter().enumerate() {
        store.store_episodes(&lease, &[(evaluation, batch)], (b as u64 + 1) * BATCH_ROWS / 3, None).await.unwrap();
    }
    (ROWS / BATCH_ROWS * BATCH_ROWS) as f64 / start.elapsed().as_secs_f64()
}

/// Submit two long evaluations and wait until both run and have stored a batch.
async fn two_running_jobs(client: &reqwest::Client, base: &str) -> Vec<i64> {
    let mut ids = Vec::new();
    for seed in 0..2 {
        let body =
            json!({"kind": "evaluate", "params": {"methods": ["m2", "m3"], "episodes": 10_000_000, "seed": seed}});
        let job: Value = client.post(format!("{base}/v1/jobs")).json(&body).send().await.unwrap().json().await.unwrap();
        ids.push(job["id"].as_i64().unwrap());
    }
    loop {
        let mut ready = 0;
        for id in &ids {
            let job: Value = client.get(format!("{base}/v1/jobs/{id}")).send().await.unwrap().json().await.unwrap();
            if job["status"] == "running" && job["progress"]["done"].as_u64().unwrap() > 0 {
                ready += 1;
            }
        }
        if ready == ids.len() {
            return ids;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn latency_under_load(dir: &std::path::Path) -> Vec<Duration> {
    let config = ServerConfig {
        runner: RunnerConfig {
            threads: Threads::new(2).unwrap(),
            limits: SubmissionLimits { max_episodes: 100_000_000, max_job_work: u64::MAX, ..Default::default() },
            ..Default::default()
        },
        ..ServerConfig::new("127.0.0.1:0".parse().unwrap(), format!("sqlite://{}", dir.join("load.db").display()))
    };
    let server = Server::start(&config).await.unwrap();
    let base = format!("http://{}", server.addr);
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let serving = tokio::spawn(server.run(async {
        let _ = stopped.await;
    }));
    let client = reqwest::Client::new();
    let ids = two_running_jobs(&client, &base).await;
    eprintln!("both jobs running; measuring");
    let mut latencies = Vec::with_capacity(REQUESTS);
    for k in 0..REQUESTS {
        let id = ids[k % ids.len()];
        let start = Instant::now();
        let response = client.get(format!("{base}/v1/jobs/{id}")).send().await.unwrap();
        assert_eq!(response.status().as_u16(), 200);
        let _ = response.bytes().await.unwrap();
        latencies.push(start.elapsed());
        // About 200 requests per second: a busy dashboard, not a flood.
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    for id in &ids {
        client.post(format!("{base}/v1/jobs/{id}/cancel")).send().await.unwrap();
    }
    let _ = stop.send(());
    serving.await.unwrap().unwrap();
    latencies.sort();
    latencies
}

/// `pegq serve` in its own process on a SQLite file with 2 simulation threads and `args`, and
/// the base URL it listens on.
fn serve_process(db: &std::path::Path, args: &[&str]) -> (std::process::Child, String) {
    use std::io::BufRead;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_pegq"))
        .args(["serve", "--addr", "127.0.0.1:0", "--workers", "2"])
        .args(["--database", &format!("sqlite://{}", db.display())])
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let base = line.trim().strip_prefix("pegq listening on ").unwrap().to_string();
    (child, base)
}

/// `pegq serve` in its own process, two evaluation jobs keeping both cores busy, and 64
/// connections asking for a job as fast as they can: the latency the API keeps while it
/// simulates, with the simulation threads at nice `nice`.
/// Latencies of GET /v1/jobs/{id} from 64 connections asking as fast as they can, against
/// `pegq serve` busy with two jobs, and then against the same server once they are cancelled
/// (the floor that 64 connections and the load generator on the same cores make alone).
async fn latency_with_64_connections(dir: &std::path::Path, nice: u32) -> (Vec<Duration>, Vec<Duration>) {
    let (mut child, base) =
        serve_process(&dir.join(format!("load-nice{nice}.db")), &["--worker-nice", &nice.to_string()]);
    let client = reqwest::Client::new();
    let ids = two_running_jobs(&client, &base).await;
    // Requests per connection (`PEGQ_BENCH_REQUESTS`, e.g. for a profile of the server).
    let per_connection: usize = std::env::var("PEGQ_BENCH_REQUESTS").ok().and_then(|n| n.parse().ok()).unwrap_or(100);
    let busy = from_64_connections(&client, &base, &ids, per_connection).await;
    for id in &ids {
        client.post(format!("{base}/v1/jobs/{id}/cancel")).send().await.unwrap();
    }
    for id in &ids {
        loop {
            let job: Value = client.get(format!("{base}/v1/jobs/{id}")).send().await.unwrap().json().await.unwrap();
            if job["status"] == "cancelled" {
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
    let idle = from_64_connections(&client, &base, &ids, per_connection).await;
    let _ = child.kill();
    let _ = child.wait();
    (busy, idle)
}

/// `per_connection` requests for the jobs `ids` from each of 64 connections; the latencies,
/// sorted.
async fn from_64_connections(
    client: &reqwest::Client,
    base: &str,
    ids: &[i64],
    per_connection: usize,
) -> Vec<Duration> {
    let tasks: Vec<_> = (0..64)
        .map(|k| {
            let (client, base, id) = (client.clone(), base.to_string(), ids[k % ids.len()]);
            tokio::spawn(async move {
                let mut latencies = Vec::with_capacity(per_connection);
                for _ in 0..per_connection {
                    let start = Instant::now();
                    let response = client.get(format!("{base}/v1/jobs/{id}")).send().await.unwrap();
                    assert_eq!(response.status().as_u16(), 200);
                    let _ = response.bytes().await.unwrap();
                    latencies.push(start.elapsed());
                }
                latencies
            })
        })
        .collect();
    let mut latencies = Vec::new();
    for task in tasks {
        latencies.extend(task.await.unwrap());
    }
    latencies.sort();
    latencies
}

/// `pegq serve` in its own process with `streams` event streams of /v1/events open and a job
/// running (so the streams have progress to send): the latency of /healthz.
async fn healthz_with_open_streams(dir: &std::path::Path, streams: usize) -> Vec<Duration> {
    let (mut child, base) = serve_process(&dir.join("streams.db"), &[]);
    let client = reqwest::Client::builder().pool_max_idle_per_host(streams + 16).build().unwrap();
    let job = json!({"kind": "evaluate", "params": {"methods": ["m3"], "episodes": 10_000_000}});
    let response = client.post(format!("{base}/v1/jobs")).json(&job).send().await.unwrap();
    assert_eq!(response.status().as_u16(), 202);
    let mut open = Vec::with_capacity(streams);
    for _ in 0..streams {
        let response = client.get(format!("{base}/v1/events")).send().await.unwrap();
        assert_eq!(response.status().as_u16(), 200);
        // Read them as a dashboard would, so the server's writes never block.
        open.push(tokio::spawn(async move {
            let mut response = response;
            while let Ok(Some(_)) = response.chunk().await {}
        }));
    }
    eprintln!("{streams} event streams open; measuring");
    let health = reqwest::Client::new();
    let mut latencies = Vec::with_capacity(REQUESTS);
    for _ in 0..REQUESTS {
        let start = Instant::now();
        let response = health.get(format!("{base}/healthz")).send().await.unwrap();
        assert_eq!(response.status().as_u16(), 200);
        let _ = response.bytes().await.unwrap();
        latencies.push(start.elapsed());
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    for task in open {
        task.abort();
    }
    let _ = child.kill();
    let _ = child.wait();
    latencies.sort();
    latencies
}

fn main() {
    // `cargo test --benches` runs bench targets with --bench absent; do nothing then.
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    let dir = tempfile::tempdir().unwrap();
    runtime.block_on(async {
        if std::env::var("PEGQ_BENCH_CONNECTIONS_ONLY").is_ok() {
            let nice = std::env::var("PEGQ_BENCH_NICE").ok().and_then(|n| n.parse().ok()).unwrap_or(10);
            print_64_connections(dir.path(), nice).await;
            return;
        }
        if std::env::var("PEGQ_BENCH_STREAMS_ONLY").is_err() {
            rows_and_requests(dir.path()).await;
        }
        if std::env::var("PEGQ_BENCH_STORE_ONLY").is_ok() {
            return;
        }
        let streams = 2000;
        let latencies = healthz_with_open_streams(dir.path(), streams).await;
        print_latencies(&format!("GET /healthz with {streams} /v1/events streams open and a job running"), &latencies);
    });
}

async fn rows_and_requests(dir: &std::path::Path) {
    {
        eprintln!("storing {ROWS} rows");
        let rows_per_s = store_throughput(&format!("sqlite://{}", dir.join("rows.db").display())).await;
        println!("episode rows stored, SQLite: {rows_per_s:.0} rows/s ({ROWS} rows in batches of {BATCH_ROWS})");
        match bench_postgres().await {
            Some(url) => {
                let rows_per_s = store_throughput(&url).await;
                println!(
                    "episode rows stored, PostgreSQL: {rows_per_s:.0} rows/s ({ROWS} rows in batches of {BATCH_ROWS})"
                );
            }
            None => println!("episode rows stored, PostgreSQL: skipped (no server at PEGQ_TEST_POSTGRES)"),
        }
        if std::env::var("PEGQ_BENCH_STORE_ONLY").is_ok() {
            return;
        }
        let latencies = latency_under_load(dir).await;
        print_latencies("GET /v1/jobs/{id} under load, 2 evaluation jobs on 2 workers", &latencies);
        for nice in [0, 10] {
            print_64_connections(dir, nice).await;
        }
    }
}

async fn print_64_connections(dir: &std::path::Path, nice: u32) {
    let (busy, idle) = latency_with_64_connections(dir, nice).await;
    for (latencies, what) in
        [(busy, format!("`pegq serve --worker-nice {nice}` busy with 2 jobs")), (idle, "the same server idle".into())]
    {
        print_latencies(&format!("GET /v1/jobs/{{id}}, 64 connections, {what}"), &latencies);
    }
}

/// One line of `latencies` (sorted): how many, their median, 99th percentile and largest.
fn print_latencies(what: &str, latencies: &[Duration]) {
    println!(
        "{what} ({} requests): p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        latencies.len(),
        percentile(latencies, 0.50).as_secs_f64() * 1e3,
        percentile(latencies, 0.99).as_secs_f64() * 1e3,
        latencies.last().map_or(0.0, |l| l.as_secs_f64() * 1e3),
    );
}
