//! Progress and cancel on every path, on SQLite and PostgreSQL: a job split into units (whose
//! shards helpers compute, in the same process or in other workers) keeps every episode it
//! computed when it is cancelled; its progress is live wherever it runs, counts its helpers'
//! work and never goes back, across cancel, SIGKILL and restart; a cancel takes effect within
//! a stage even when one stage takes seconds; a stopping server exits with event streams open.
//!
//! The PostgreSQL tests need PEGQ_TEST_POSTGRES (default the local server); without one they
//! print that they were skipped, unless PEGQ_REQUIRE_POSTGRES=1 (set by `.ci/run`).

mod common;

use std::time::{Duration, Instant};

use common::*;
use serde_json::{json, Value};

/// Every progress a job showed, in order, with a check that it never went back.
#[derive(Default)]
struct ProgressSeen {
    samples: Vec<u64>,
}

impl ProgressSeen {
    fn saw(&mut self, job: &Value) -> u64 {
        let done = job["progress"]["done"].as_u64().expect("progress.done");
        if let Some(&last) = self.samples.last() {
            assert!(done >= last, "progress went back from {last} to {done}: {job}");
        }
        self.samples.push(done);
        done
    }

    fn last(&self) -> u64 {
        self.samples.last().copied().unwrap_or(0)
    }
}

/// Poll a job (recording its progress) until `until(job)` holds.
async fn follow(
    c: &reqwest::Client,
    s: &ServerProcess,
    id: i64,
    seen: &mut ProgressSeen,
    until: impl Fn(&Value) -> bool,
) -> Value {
    let deadline = Instant::now() + Duration::from_secs(300);
    loop {
        let (status, job) = get(c, s.url(&format!("/v1/jobs/{id}"))).await;
        assert_eq!(status, 200, "{job}");
        seen.saw(&job);
        if until(&job) {
            return job;
        }
        assert!(Instant::now() < deadline, "job {id} did not get there in time: {job}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

fn finished(job: &Value) -> bool {
    ["succeeded", "failed", "cancelled"].contains(&job["status"].as_str().unwrap())
}

/// An evaluation of many shards: far more than one unit of 8,192 episodes.
fn long_evaluation(seed: u64) -> Value {
    json!({"kind": "evaluate", "params": {"methods": ["m3"], "episodes": 100000, "grid": 10, "seed": seed}})
}

/// A shorter one (smaller games), run to its end.
fn resumed_evaluation() -> Value {
    json!({"kind": "evaluate", "params": {"methods": ["m3"], "episodes": 30000, "grid": 4, "pursuers": 3, "seed": 5}})
}

/// Cancel a long evaluation in the middle of its units: every episode computed by then is
/// kept, its progress equals what it stored, and the progress never went back.
async fn cancel_keeps_every_computed_episode(c: &reqwest::Client, s: &ServerProcess) -> u64 {
    let (status, job) = post(c, s.url("/v1/jobs"), &long_evaluation(3)).await;
    assert_eq!(status, 202, "{job}");
    let id = job["id"].as_i64().unwrap();
    let mut seen = ProgressSeen::default();
    // Early, while the first shards are still being computed (one is 8,192 episodes).
    let before = follow(c, s, id, &mut seen, |j| j["progress"]["done"].as_u64().unwrap() >= 2000).await;
    assert_eq!(before["status"], "running", "{before}");
    let (status, _) = post(c, s.url(&format!("/v1/jobs/{id}/cancel")), &json!({})).await;
    assert_eq!(status, 202);
    let at_cancel = seen.last();
    let job = follow(c, s, id, &mut seen, finished).await;
    assert_eq!(job["status"], "cancelled", "{job}");
    // A little later it still shows the same.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let (_, again) = get(c, s.url(&format!("/v1/jobs/{id}"))).await;
    seen.saw(&again);
    assert_eq!(again["progress"], job["progress"]);

    let evaluation = job["result"]["evaluation_id"].as_i64().unwrap();
    let (_, e) = get(c, s.url(&format!("/v1/evaluations/{evaluation}"))).await;
    assert_eq!(e["partial"], true, "{e}");
    let kept = e["methods"]["m3"]["episodes"].as_u64().unwrap();
    assert!(kept >= at_cancel, "{at_cancel} episodes were computed when the cancel came, {kept} kept");
    assert_eq!(kept, job["progress"]["done"].as_u64().unwrap(), "its progress is what it kept: {job}");
    kept
}

#[tokio::test(flavor = "multi_thread")]
async fn a_cancelled_evaluation_keeps_the_shards_its_helpers_computed() {
    // Two job slots: the second helps the job of the first with its units.
    let db = TestDb::sqlite();
    let s = db.start(&["--max-concurrent-jobs", "2", "--workers", "2"], &[]);
    cancel_keeps_every_computed_episode(&client(), &s).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn a_cancelled_evaluation_keeps_what_every_worker_computed_on_postgres() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let api = ServerProcess::start_postgres(&pg, &dir.path().join("api.log"), &["--api-only"], &[]);
    let args = ["--threads", "1", "--lease-seconds", "1"];
    let _workers: Vec<_> = (0..2)
        .map(|k| WorkerProcess::start(&pg.url, &format!("w{k}"), &dir.path().join(format!("w{k}.log")), &args))
        .collect();
    let kept = cancel_keeps_every_computed_episode(&client(), &api).await;
    assert_eq!(pg.count("episodes").await as u64, kept, "every kept episode is stored once");
    assert_eq!(pg.scalar("SELECT COUNT(*) FROM workers WHERE episodes > 0").await, 2, "both workers stored episodes");
}

#[tokio::test(flavor = "multi_thread")]
async fn a_clusters_progress_is_live_on_the_api_server_and_counts_its_helpers() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let api = ServerProcess::start_postgres(&pg, &dir.path().join("api.log"), &["--api-only"], &[]);
    let c = client();
    let (_, job) = post(&c, api.url("/v1/jobs"), &long_evaluation(4)).await;
    let id = job["id"].as_i64().unwrap();
    let args = ["--threads", "1", "--lease-seconds", "1"];
    let _workers: Vec<_> = (0..3)
        .map(|k| WorkerProcess::start(&pg.url, &format!("w{k}"), &dir.path().join(format!("w{k}.log")), &args))
        .collect();
    let mut seen = ProgressSeen::default();
    let (mut checked, mut checked_work) = (0, 0);
    loop {
        // What the units have finished by now shows in the job: waited for (a few heartbeats
        // here; 30 s at most on a busy machine), never assumed after a fixed sleep.
        let finished_work =
            pg.scalar("SELECT CAST(COALESCE(SUM(stop - start), 0) AS BIGINT) FROM units WHERE status = 'done'").await;
        let deadline = Instant::now() + Duration::from_secs(30);
        let (job, done) = loop {
            let (_, job) = get(&c, api.url(&format!("/v1/jobs/{id}"))).await;
            let done = seen.saw(&job);
            if finished(&job) || done as i64 >= finished_work || Instant::now() > deadline {
                break (job, done);
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        };
        assert!(!finished(&job), "the job ended before its progress was checked twice against its units: {job}");
        assert!(done as i64 >= finished_work, "the units finished {finished_work} episodes, the job shows {done}");
        if finished_work > checked_work {
            (checked, checked_work) = (checked + 1, finished_work);
        }
        // Checked at two counts of finished units: enough to show the job's count is live and
        // counts every helper; the rest of the 100,000 games would only repeat it.
        if checked >= 2 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    post(&c, api.url(&format!("/v1/jobs/{id}/cancel")), &serde_json::json!({})).await;
    let job = follow(&c, &api, id, &mut seen, finished).await;
    assert_eq!(job["status"], "cancelled", "{job}");
}

async fn sigkill_and_restart_never_lower_progress(db: TestDb) {
    let c = client();
    let args = ["--max-concurrent-jobs", "2", "--workers", "2", "--lease-seconds", "1"];
    let s = db.start(&args, &[]);
    let (_, job) = post(&c, s.url("/v1/jobs"), &resumed_evaluation()).await;
    let id = job["id"].as_i64().unwrap();
    let mut seen = ProgressSeen::default();
    let before = follow(&c, &s, id, &mut seen, |j| j["progress"]["done"].as_u64().unwrap() >= 12000).await;
    assert_eq!(before["status"], "running", "{before}");
    s.kill();
    let s = db.start(&args, &[]);
    let job = follow(&c, &s, id, &mut seen, finished).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["progress"]["done"], 30000);
    let (_, e) = get(&c, s.url(&format!("/v1/evaluations/{}", job["result"]["evaluation_id"]))).await;
    let cli = cli_eval(&resumed_evaluation()["params"]);
    assert_eq!(e["methods"], cli["methods"], "resumed statistics differ from an uninterrupted run");
}

crate::on_both_backends!(sigkill_and_restart_never_lower_progress: progress_never_goes_back_across_sigkill_and_restart, progress_never_goes_back_across_sigkill_and_restart_on_postgres);

/// One stage of M-2 with a thousand pursuers solves a 1000 x 1001 linear program, seconds
/// long; an episode takes minutes.
fn huge_game() -> Value {
    json!({"kind": "evaluate", "params": {"methods": ["m2"], "pursuers": 1000, "episodes": 4}})
}

/// A server on `db` running [`huge_game`], a client, and the job's id.
async fn running_huge_game(db: &TestDb) -> (ServerProcess, reqwest::Client, i64) {
    let s = db.start(&["--workers", "2"], &[]);
    let c = client();
    let (_, job) = post(&c, s.url("/v1/jobs"), &huge_game()).await;
    let id = job["id"].as_i64().unwrap();
    wait_for(&c, &s, id, |j| j["status"] == "running").await;
    (s, c, id)
}

#[tokio::test(flavor = "multi_thread")]
async fn a_cancel_stops_a_huge_game_inside_its_stage() {
    let db = TestDb::sqlite();
    let (s, c, id) = running_huge_game(&db).await;
    // Inside its first stage games by now.
    tokio::time::sleep(Duration::from_secs(2)).await;
    post(&c, s.url(&format!("/v1/jobs/{id}/cancel")), &json!({})).await;
    let asked = Instant::now();
    let deadline = asked + Duration::from_secs(10);
    loop {
        let (_, job) = get(&c, s.url(&format!("/v1/jobs/{id}"))).await;
        if job["status"] == "cancelled" {
            break;
        }
        assert!(Instant::now() < deadline, "the cancel was not heard within 10 s (one episode takes minutes): {job}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn sigterm_ends_event_streams_and_a_huge_game_within_the_grace_period() {
    let db = TestDb::sqlite();
    let (s, c, id) = running_huge_game(&db).await;
    // Streams that would never end by themselves.
    let mut streams = Vec::new();
    for path in ["/v1/events".to_string(), format!("/v1/jobs/{id}/events")] {
        let response = stream(c.get(s.url(&path))).await;
        assert_eq!(response.status(), 200);
        streams.push(response);
    }
    tokio::time::sleep(Duration::from_secs(1)).await;
    let status = s.terminate_within(Duration::from_secs(15)).expect("the server exits within its grace period");
    assert!(status.success(), "a graceful stop exits 0: {status:?}");
    for response in streams {
        // The streams were ended by the server, not cut: the body completes (chunked
        // encoding's last chunk came), and it held events.
        let body = tokio::time::timeout(Duration::from_secs(5), response.text()).await;
        let body = body.expect("an event stream did not end").expect("an event stream was cut, not ended");
        assert!(body.contains("event: "), "{body}");
    }
    // The job went back to the queue (as stored, with no server running) ...
    let queued = db.scalar(&format!("SELECT COUNT(*) FROM jobs WHERE id = {id} AND status = 'queued'")).await;
    assert_eq!(queued, 1, "the stopped job is queued again");
    // ... and the next start runs it.
    let s = db.start(&["--workers", "2"], &[]);
    let job = wait_for(&c, &s, id, |j| j["status"] != "queued").await;
    assert_eq!(job["status"], "running", "{job}");
    post(&c, s.url(&format!("/v1/jobs/{id}/cancel")), &json!({})).await;
}
