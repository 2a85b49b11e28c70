//! Many-process benchmark on PostgreSQL: `cargo bench --bench workers`.
//!
//! 1. Evaluation throughput of one API process (`serve --api-only`) with 1 worker process of 1
//!    or 2 threads against 2 worker processes of 1 thread each, on a queue of evaluations and on
//!    one long evaluation (which the second process helps with by its units; in alternating
//!    rounds, `PEGQ_BENCH_ROUNDS`, default 3, with the median ratio). Each run also reports
//!    how much of the time the workers were on a core, which the machine's drifting speed
//!    leaves alone.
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

/// How a set of workers did on a set of jobs.
struct Finished {
    wall: Duration,
    /// CPU seconds the worker processes used (all their threads), read before they stop.
    worker_cpu: f64,
}

/// CPU seconds (user and system) a live process has used so far: /proc/PID/stat's utime and
/// stime, in clock ticks.
fn cpu_seconds(child: &Child) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{}/stat", child.id())).unwrap_or_default();
    // The fields after the command name, which is in parentheses: utime and stime are the
    // 14th and 15th fields of the line, the 12th and 13th after the name.
    let after_name = stat.rsplit_once(')').map_or("", |(_, rest)| rest);
    let ticks: f64 = after_name.split_whitespace().skip(11).take(2).filter_map(|t| t.parse::<f64>().ok()).sum();
    // SAFETY: sysconf only reads a configuration value.
    ticks / unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64
}

/// Wall time for `processes` workers of `threads` threads each to finish the jobs `bodies`
/// (queued before the workers start), and the CPU time the workers used.
async fn time_to_finish(url: &str, processes: usize, threads: usize, bodies: &[Value]) -> Finished {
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
    let wall = start.elapsed();
    let worker_cpu = children.0[1..].iter().map(cpu_seconds).sum();
    Finished { wall, worker_cpu }
}

/// Episodes per second of `processes` workers of `threads` threads each on a queue of `jobs`
/// evaluations of `episodes` episodes.
/// With the share of the time the worker processes were on a core (their CPU time over
/// processes x threads x wall time): below 1 where they waited, on each other, the database
/// or a core that something else held.
async fn throughput(url: &str, processes: usize, threads: usize, jobs: usize, episodes: u64) -> (f64, f64) {
    let bodies: Vec<Value> = (0..jobs)
        .map(|seed| json!({"kind": "evaluate", "params": {"methods": ["m2"], "pursuers": 3, "episodes": episodes, "seed": seed}}))
        .collect();
    let finished = time_to_finish(url, processes, threads, &bodies).await;
    let wall = finished.wall.as_secs_f64();
    ((jobs as u64 * episodes) as f64 / wall, finished.worker_cpu / ((processes * threads) as f64 * wall))
}

/// The machine's own ceiling for two processes against one: `pegq eval` of half the long
/// evaluation's M-2 games on one thread, alone and then two at once (different seeds), with
/// no database, no API process and no coordination; twice the one's time over the two's.
/// Two busy cores each run slower than one busy core alone (shared caches and memory, or a
/// host's hyperthreads), which no coordination can win back.
fn independent_pair_ratio() -> f64 {
    let eval = |seed: u64| {
        Command::new(env!("CARGO_BIN_EXE_pegq"))
            .args(["eval", "--methods", "m2", "--pursuers", "3", "--threads", "1", "--quiet"])
            .args(["--episodes", &(LONG_EPISODES / 2).to_string(), "--seed", &seed.to_string()])
            .stdout(Stdio::null())
            .spawn()
            .unwrap()
    };
    let start = Instant::now();
    assert!(eval(0).wait().unwrap().success());
    let alone = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let pair = [eval(0), eval(1)];
    for mut child in pair {
        assert!(child.wait().unwrap().success());
    }
    2.0 * alone / start.elapsed().as_secs_f64()
}

/// The long evaluation on one process and on two, in alternating rounds: the machine's speed
/// drifts by 10 to 20% from one minute to the next, so one pair of runs can put the ratio
/// anywhere from 1.6 to 2.2; each round's ratio compares runs a minute apart, and the median
/// of the rounds is the figure.
async fn long_rounds(rounds: usize, shapes: &[(usize, usize)]) {
    let (mut ratios, mut ceilings) = (Vec::new(), Vec::new());
    for round in 1..=rounds {
        let ceiling = independent_pair_ratio();
        println!(
            "round {round}: two independent `pegq eval` processes (no database) ran {ceiling:.2} times as fast as one"
        );
        ceilings.push(ceiling);
        let mut rates = Vec::new();
        for &(processes, threads) in shapes {
            let url = fresh_database(&format!("pegq_bench_workers_{processes}_{threads}")).await.unwrap();
            let (rate, busy) = throughput(&url, processes, threads, 1, LONG_EPISODES).await;
            println!(
                "round {round}: evaluation throughput, {processes} worker process(es) x {threads} thread(s), 1 job x {LONG_EPISODES} M-2 episodes (N = 3): {rate:.0} episodes/s, workers on a core {:.1}% of the time",
                busy * 100.0
            );
            rates.push(((processes, threads), rate));
        }
        let rate_of = |shape| rates.iter().find(|(s, _)| *s == shape).map(|(_, r)| *r);
        if let (Some(one), Some(two)) = (rate_of((1, 1)), rate_of((2, 1))) {
            println!("round {round}: 2 processes x 1 thread ran {:.2} times as fast as 1 x 1", two / one);
            ratios.push(two / one);
        }
    }
    for (what, figures) in [("2 worker processes against 1", &mut ratios), ("the machine's ceiling", &mut ceilings)] {
        figures.sort_by(f64::total_cmp);
        if let Some(median) = figures.get(figures.len() / 2) {
            let shown: Vec<String> = figures.iter().map(|r| format!("{r:.2}")).collect();
            println!("{what} over {} rounds: median {median:.2}x (sorted: {})", figures.len(), shown.join(", "));
        }
    }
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
        // the path where a second worker's share would be lost to coordination
        // (docs/scaling.md); PEGQ_BENCH_ROUNDS rounds of it (default 3).
        let long_only = std::env::var("PEGQ_BENCH_LONG_ONLY").as_deref() == Ok("1");
        let rounds = std::env::var("PEGQ_BENCH_ROUNDS").ok().and_then(|n| n.parse().ok()).unwrap_or(3);
        if !long_only {
            // A queue of evaluations, one job per worker at a time.
            for (processes, threads) in [(1, 1), (1, 2), (2, 1)] {
                let url = fresh_database(&format!("pegq_bench_workers_{processes}_{threads}")).await.unwrap();
                let (rate, busy) = throughput(&url, processes, threads, JOBS, EPISODES).await;
                println!(
                    "evaluation throughput, {processes} worker process(es) x {threads} thread(s), {JOBS} jobs x {EPISODES} M-2 episodes (N = 3): {rate:.0} episodes/s, workers on a core {:.1}% of the time",
                    busy * 100.0
                );
            }
        }
        // One long evaluation, which idle workers share by its units.
        let shapes: &[(usize, usize)] = if long_only { &[(1, 1), (2, 1)] } else { &[(1, 1), (1, 2), (2, 1)] };
        long_rounds(rounds, shapes).await;
        if long_only {
            return;
        }
        // One study, shared by its units: trainings first, then the cells' shards.
        for (processes, threads) in [(1, 1), (1, 2), (2, 1)] {
            let url = fresh_database(&format!("pegq_bench_study_{processes}_{threads}")).await.unwrap();
            let took = time_to_finish(&url, processes, threads, &[bench_study()]).await.wall;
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
