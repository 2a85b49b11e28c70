//! Promises the README makes that had no test of their own: 503 past `--max-streams`, the
//! warning when listening beyond loopback without a token, `--max-database-mib` refused on
//! PostgreSQL, jobs run in submission order, and a SIGTERM inside a network's training resumes
//! exactly.
//!
//! The PostgreSQL tests need PEGQ_TEST_POSTGRES (default the local server); without one they
//! print that they were skipped, unless PEGQ_REQUIRE_POSTGRES=1 (set by `.ci/run`).

mod common;

use std::time::Duration;

use common::*;
use serde_json::json;

#[tokio::test(flavor = "multi_thread")]
async fn event_streams_past_the_cap_get_503() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--max-streams", "2"], &[]);
    let c = client();
    let first = stream(c.get(s.url("/v1/events"))).await;
    let second = stream(c.get(s.url("/v1/events"))).await;
    assert_eq!((first.status().as_u16(), second.status().as_u16()), (200, 200));
    let (status, body) = get(&c, s.url("/v1/events")).await;
    assert_eq!(status, 503, "{body}");
    let (status, _) = get(&c, s.url("/v1/jobs/1/events")).await;
    assert_eq!(status, 503, "both routes share the cap");
    // A stream that closes gives its place back.
    drop(first);
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    loop {
        let r = stream(c.get(s.url("/v1/events"))).await;
        if r.status() == 200 {
            break;
        }
        assert!(std::time::Instant::now() < deadline, "the closed stream's place never came back");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    drop(second);
}

/// Start `pegq serve` with `args` and the environment's tokens removed (plus `env`); its
/// first stdout line, and its log so far once that line came.
fn serve(dir: &std::path::Path, args: &[&str], env: &[(&str, &str)]) -> (std::process::Child, String) {
    let log = std::fs::File::create(dir.join("serve.log")).unwrap();
    let mut child = serve_command(args, env).stderr(log).spawn().unwrap();
    let url = listening_url(&mut child);
    (child, url)
}

#[test]
fn listening_beyond_loopback_without_a_token_warns() {
    let dir = tempfile::tempdir().unwrap();
    let db = format!("sqlite://{}", dir.path().join("pegq.db").display());
    for (env, warned) in [(vec![], true), (vec![("PEGQ_API_TOKEN", "s3cret")], false)] {
        let (mut child, url) = serve(dir.path(), &["--addr", "0.0.0.0:0", "--database", &db], &env);
        assert!(url.starts_with("http://0.0.0.0:"), "{url}");
        child.kill().unwrap();
        child.wait().unwrap();
        let log = std::fs::read_to_string(dir.path().join("serve.log")).unwrap();
        let warning = "PEGQ_API_TOKEN is not set but the server listens beyond loopback";
        assert_eq!(log.contains(warning), warned, "{env:?}: {log}");
    }
    // On loopback, no warning either.
    let (mut child, _) = serve(dir.path(), &["--addr", "127.0.0.1:0", "--database", &db], &[]);
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!std::fs::read_to_string(dir.path().join("serve.log")).unwrap().contains("beyond loopback"));
}

#[tokio::test(flavor = "multi_thread")]
async fn the_database_size_cap_is_refused_on_postgres() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let out = serve_command(&["--addr", "127.0.0.1:0", "--database", &pg.url, "--max-database-mib", "64"], &[])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "a flag that cannot go with the database is bad input: {stderr}");
    assert!(stderr.contains("--max-database-mib"), "{stderr}");
}

#[tokio::test(flavor = "multi_thread")]
async fn jobs_run_in_submission_order() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--max-concurrent-jobs", "1"], &[]);
    let c = client();
    let mut ids = Vec::new();
    for seed in 0..4 {
        let params = json!({"episodes": 200, "max_episodes": 200, "seed": seed});
        let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": params})).await;
        assert_eq!(status, 202, "{job}");
        ids.push(job["id"].as_i64().unwrap());
    }
    let mut jobs = Vec::new();
    for &id in &ids {
        jobs.push(wait_finished(&c, &s, id).await);
    }
    for pair in jobs.windows(2) {
        let (earlier, later) = (&pair[0], &pair[1]);
        assert_eq!(later["status"], "succeeded", "{later}");
        // One slot: each starts once the one submitted before it has finished.
        let (finished, started) = (earlier["finished_at"].as_str().unwrap(), later["started_at"].as_str().unwrap());
        assert!(
            started >= finished,
            "job {} started at {started}, before {} finished at {finished}",
            later["id"],
            earlier["id"]
        );
    }
}

async fn sigterm_inside_a_networks_training_resumes_exactly(db: TestDb) {
    let c = client();
    // Long enough (a few seconds here) that the stop lands mid-run.
    let params = json!({"q": "mlp", "hidden": [32, 32], "alpha": 0.001, "alpha_decay": 1, "grid": 4,
                        "episodes": 3000, "max_episodes": 3000, "seed": 6});
    let s = db.start(&[], &[]);
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": params})).await;
    let id = job["id"].as_i64().unwrap();
    let running = wait_for(&c, &s, id, |j| j["progress"]["done"].as_u64().unwrap() >= 200).await;
    assert_eq!(running["status"], "running", "the job finished before the stop; make it longer: {running}");
    assert!(s.terminate().success());
    let s = db.start(&[], &[]);
    let (_, requeued) = get(&c, s.url(&format!("/v1/jobs/{id}"))).await;
    assert!(requeued["progress"]["done"].as_u64().unwrap() >= 200, "the stop kept its episodes: {requeued}");
    let job = wait_finished(&c, &s, id).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let (_, weights) = get(&c, s.url(&format!("/v1/weights/{}", job["result"]["weights_id"]))).await;
    let flags = "train --q mlp --hidden 32,32 --alpha 0.001 --alpha-decay 1 --grid 4 --episodes 3000 \
                 --max-episodes 3000 --seed 6 --json";
    let cli = cli_json(&flags.split_whitespace().collect::<Vec<_>>());
    assert_eq!(weights["q"], cli["q"], "the resumed network differs from an uninterrupted run");
    let (_, log) = get(&c, s.url(&format!("/v1/weights/{}/log?limit=10000", weights["id"]))).await;
    assert_eq!(log["log"].as_array().unwrap().len(), 3000, "every episode logged once");
    // The first process ran up to its stop and the second on from there: each episode was
    // computed once (a restart from the seed gives the same network).
    let runs = training_runs(&db.log_path());
    let stopped_at = requeued["progress"]["done"].as_u64().unwrap();
    assert_eq!(runs, [(0, stopped_at), (stopped_at, 3000)], "{runs:?}");
}

crate::on_both_backends!(sigterm_inside_a_networks_training_resumes_exactly: sigterm_inside_a_networks_training_resumes_exactly_on_sqlite, sigterm_inside_a_networks_training_resumes_exactly_on_postgres);

/// Each thread of process `pid`: (name, nice value), read from /proc.
fn thread_priorities(pid: u32) -> Vec<(String, i64)> {
    let mut threads = Vec::new();
    for task in std::fs::read_dir(format!("/proc/{pid}/task")).unwrap().flatten() {
        let name = std::fs::read_to_string(task.path().join("comm")).unwrap_or_default().trim().to_string();
        let stat = std::fs::read_to_string(task.path().join("stat")).unwrap_or_default();
        // Fields after the parenthesised name: state is field 3, nice field 19.
        let Some((_, rest)) = stat.rsplit_once(')') else { continue };
        let nice = rest.split_whitespace().nth(16).and_then(|n| n.parse().ok()).unwrap_or(i64::MIN);
        threads.push((name, nice));
    }
    threads
}

#[test]
fn worker_nice_lowers_the_simulation_threads_alone() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--workers", "2", "--worker-nice", "7"], &[]);
    // The pool starts beside the listener: wait for its threads to show.
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    let threads = loop {
        let threads = thread_priorities(s.pid());
        if threads.iter().filter(|(n, _)| n.starts_with("pegq-worker-")).count() == 2 {
            break threads;
        }
        assert!(std::time::Instant::now() < deadline, "no simulation threads: {threads:?}");
        std::thread::sleep(Duration::from_millis(20));
    };
    // Relative to the process's own priority, which it inherits from whoever started it.
    let (others, workers): (Vec<_>, Vec<_>) = threads.iter().partition(|(n, _)| !n.starts_with("pegq-worker-"));
    let base = others.first().map(|(_, nice)| *nice).expect("the server has threads of its own");
    assert!(others.iter().all(|(_, nice)| *nice == base), "the API's threads keep the process's priority: {threads:?}");
    let workers: Vec<i64> = workers.iter().map(|(_, nice)| *nice - base).collect();
    assert_eq!(workers, [7, 7], "the two simulation threads 7 below the rest: {threads:?}");
}

/// The DEBUG and INFO lines a server started with `env` logs from its start to a clean stop.
async fn level_lines(dir: &std::path::Path, env: &[(&str, &str)], name: &str) -> [usize; 2] {
    let db = dir.join(format!("{name}.db"));
    let s = ServerProcess::start(&db, &["--workers", "1"], env);
    // Up and answering (its signal handler in place) before it is asked to stop.
    assert_eq!(get(&client(), s.url("/healthz")).await.0, 200);
    assert!(s.terminate().success());
    let log = std::fs::read_to_string(db.with_extension("log")).unwrap();
    ["DEBUG", "INFO"].map(|level| log.lines().filter(|l| l.contains(&format!(" {level} "))).count())
}

#[tokio::test(flavor = "multi_thread")]
async fn rust_log_sets_the_servers_log_level() {
    let dir = tempfile::tempdir().unwrap();
    if std::env::var_os("RUST_LOG").is_none() {
        let [debug, info] = level_lines(dir.path(), &[], "default").await;
        assert!(debug == 0 && info > 0, "info by default: {debug} debug, {info} info lines");
    }
    let [debug, info] = level_lines(dir.path(), &[("RUST_LOG", "warn")], "warn").await;
    assert_eq!((debug, info), (0, 0), "RUST_LOG=warn leaves warnings and errors only");
    let [debug, _] = level_lines(dir.path(), &[("RUST_LOG", "pegq=debug")], "debug").await;
    assert!(debug > 0, "RUST_LOG=pegq=debug shows pegq's debug lines");
}
