//! Test harness: the real `pegq serve` binary on an ephemeral port with a SQLite file in a
//! temporary directory, driven over HTTP.

#![allow(dead_code)]

pub mod contract;
mod databases;
mod exchange;

// Each test crate uses some of the harness, none all of it.
#[allow(unused_imports)]
pub use databases::{PgTestDb, TestDb};
#[allow(unused_imports)]
pub use exchange::{exchange, stream, Answer, RAW_TRANSPORT};

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

pub struct ServerProcess {
    child: Option<Child>,
    pub base: String,
    pub db: PathBuf,
}

impl ServerProcess {
    /// Start `pegq serve` on port 0 with the SQLite database at `db`.
    pub fn start(db: &Path, args: &[&str], env: &[(&str, &str)]) -> ServerProcess {
        Self::start_on(&format!("sqlite://{}", db.display()), &db.with_extension("log"), args, env, db)
    }

    /// Start `pegq serve` on port 0 with a fresh PostgreSQL database; its log goes to `log`.
    pub fn start_postgres(pg: &PgTestDb, log: &Path, args: &[&str], env: &[(&str, &str)]) -> ServerProcess {
        Self::start_on(&pg.url, log, args, env, Path::new(""))
    }

    /// Start `pegq serve` on port 0 with the database at `url`; its log goes to `log`.
    pub fn start_on_url(url: &str, log: &Path, args: &[&str], env: &[(&str, &str)]) -> ServerProcess {
        Self::start_on(url, log, args, env, Path::new(""))
    }

    fn start_on(url: &str, log: &Path, args: &[&str], env: &[(&str, &str)], db: &Path) -> ServerProcess {
        let log = std::fs::OpenOptions::new().create(true).append(true).open(log).expect("server log file");
        let mut child = serve_command(&["--addr", "127.0.0.1:0", "--database", url], env)
            .args(args)
            .stderr(log)
            .spawn()
            .expect("pegq serve starts");
        let base = listening_url(&mut child);
        ServerProcess { child: Some(child), base, db: db.to_owned() }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    /// The server's process id (to read its memory use from /proc).
    pub fn pid(&self) -> u32 {
        self.child.as_ref().expect("running").id()
    }

    /// SIGKILL: no chance to checkpoint.
    pub fn kill(mut self) {
        kill(self.child.take());
    }

    /// SIGTERM, then wait for a clean exit.
    pub fn terminate(mut self) -> std::process::ExitStatus {
        terminate(self.child.take().expect("running"))
    }

    /// SIGTERM, then wait at most `limit` for the process to exit; None if it is still running
    /// then (it is killed).
    pub fn terminate_within(mut self, limit: Duration) -> Option<std::process::ExitStatus> {
        terminate_within(self.child.take().expect("running"), limit)
    }
}

/// The `http://HOST:PORT` a started `pegq serve` (stdout piped) prints first.
/// `pegq serve ARGS` with the environment's tokens removed (then `env` set) and stdout piped
/// for [`listening_url`].
pub fn serve_command(args: &[&str], env: &[(&str, &str)]) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_pegq"));
    command
        .arg("serve")
        .args(args)
        .env_remove("PEGQ_API_TOKEN")
        .env_remove("PEGQ_READ_TOKEN")
        .envs(env.iter().copied())
        .stdout(Stdio::piped());
    command
}

/// The value of one series in a Prometheus text exposition (its name and labels exactly).
#[allow(dead_code)]
pub fn metric(text: &str, series: &str) -> Option<f64> {
    text.lines()
        .filter(|line| !line.starts_with('#'))
        .find_map(|line| line.strip_prefix(series)?.strip_prefix(' ')?.trim().parse().ok())
}

/// Run a command to success, or say how it failed.
#[allow(dead_code)]
pub fn run_command(command: &mut Command) -> Result<String, String> {
    let out = command.output().map_err(|e| format!("{command:?}: {e}"))?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    } else {
        Err(format!(
            "{command:?} failed ({}):\n{}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ))
    }
}

/// The bin directory of a virtual environment `name` under the target directory holding
/// `packages` (made once per set of packages and kept); None, with a notice, where none can be
/// made, unless `PEGQ_REQUIRE_PYTHON=1` (set by `.ci/run`), which makes that a failure.
#[allow(dead_code)]
pub fn python_venv(name: &str, packages: &[&str]) -> Option<std::path::PathBuf> {
    let make = || -> Result<std::path::PathBuf, String> {
        let venv = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
        let bin = venv.join("bin");
        let ready = venv.join("pegq-packages");
        if std::fs::read_to_string(&ready).is_ok_and(|p| p == packages.join(" ")) {
            return Ok(bin);
        }
        let _ = std::fs::remove_dir_all(&venv);
        run_command(Command::new("python3").args(["-m", "venv"]).arg(&venv))?;
        run_command(
            Command::new(bin.join("pip")).args(["install", "--quiet", "--disable-pip-version-check"]).args(packages),
        )?;
        std::fs::write(&ready, packages.join(" ")).map_err(|e| e.to_string())?;
        Ok(bin)
    };
    match make() {
        Ok(bin) => Some(bin),
        Err(e) if std::env::var("PEGQ_REQUIRE_PYTHON").as_deref() != Ok("1") => {
            eprintln!("SKIPPED: no Python environment {name} ({e}); set PEGQ_REQUIRE_PYTHON=1 to fail instead");
            None
        }
        Err(e) => panic!("PEGQ_REQUIRE_PYTHON=1 but the Python environment {name} cannot be made: {e}"),
    }
}

pub fn listening_url(child: &mut Child) -> String {
    let stdout = child.stdout.take().expect("piped stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let _ = BufReader::new(stdout).read_line(&mut line);
        let _ = tx.send(line);
    });
    let line = rx.recv_timeout(Duration::from_secs(60)).expect("the server prints its address");
    line.trim().strip_prefix("pegq listening on ").expect("listening line").to_string()
}

fn kill(child: Option<Child>) {
    if let Some(mut child) = child {
        child.kill().expect("kill");
        child.wait().expect("wait");
    }
}

/// SIGTERM, then wait at most `limit` for the process to exit; None (and SIGKILL) if it has not.
fn terminate_within(mut child: Child, limit: Duration) -> Option<std::process::ExitStatus> {
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let deadline = Instant::now() + limit;
    while Instant::now() < deadline {
        if let Some(status) = child.try_wait().expect("try_wait") {
            return Some(status);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    kill(Some(child));
    None
}

/// SIGTERM, then wait (at most a minute) for the process to exit.
fn terminate(mut child: Child) -> std::process::ExitStatus {
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Some(status) = child.try_wait().expect("try_wait") {
            return status;
        }
        assert!(Instant::now() < deadline, "the process did not stop within 60 s of SIGTERM");
        std::thread::sleep(Duration::from_millis(20));
    }
}

impl Drop for ServerProcess {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// A `pegq worker` process on a database.
pub struct WorkerProcess {
    child: Option<Child>,
}

impl WorkerProcess {
    pub fn start(url: &str, name: &str, log: &Path, args: &[&str]) -> WorkerProcess {
        let log = std::fs::OpenOptions::new().create(true).append(true).open(log).expect("worker log file");
        let child = Command::new(env!("CARGO_BIN_EXE_pegq"))
            .args(["worker", "--database", url, "--name", name])
            .args(args)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .expect("pegq worker starts");
        WorkerProcess { child: Some(child) }
    }

    /// SIGKILL: its leases are left to expire.
    pub fn kill(mut self) {
        kill(self.child.take());
    }

    /// Send `signal` (SIGSTOP, SIGCONT, ...) and go on.
    pub fn signal(&self, signal: i32) {
        let child = self.child.as_ref().expect("running");
        unsafe {
            libc::kill(child.id() as i32, signal);
        }
    }

    /// SIGTERM, then wait for a clean exit.
    pub fn terminate(mut self) -> std::process::ExitStatus {
        terminate(self.child.take().expect("running"))
    }

    /// SIGTERM, then wait at most `limit` for the process to exit; None if it is still running
    /// then (it is killed).
    pub fn terminate_within(mut self, limit: Duration) -> Option<std::process::ExitStatus> {
        terminate_within(self.child.take().expect("running"), limit)
    }
}

impl Drop for WorkerProcess {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

pub fn client() -> reqwest::Client {
    reqwest::Client::builder().timeout(Duration::from_secs(60)).build().unwrap()
}

pub async fn get(c: &reqwest::Client, url: String) -> (u16, Value) {
    let answer = exchange(c.get(&url)).await;
    (answer.status().as_u16(), answer.json_or_null())
}

pub async fn post(c: &reqwest::Client, url: String, body: &Value) -> (u16, Value) {
    let answer = exchange(c.post(&url).json(body)).await;
    (answer.status().as_u16(), answer.json_or_null())
}

/// Poll a job until `done(job)` holds.
pub async fn wait_for(c: &reqwest::Client, s: &ServerProcess, id: i64, done: impl Fn(&Value) -> bool) -> Value {
    let deadline = Instant::now() + Duration::from_secs(300);
    loop {
        let (status, job) = get(c, s.url(&format!("/v1/jobs/{id}"))).await;
        assert_eq!(status, 200, "{job}");
        if done(&job) {
            return job;
        }
        assert!(Instant::now() < deadline, "job {id} did not get there in time: {job}");
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
}

pub async fn wait_finished(c: &reqwest::Client, s: &ServerProcess, id: i64) -> Value {
    wait_for(c, s, id, |j| ["succeeded", "failed", "cancelled"].contains(&j["status"].as_str().unwrap())).await
}

/// A result without the ids a local (CLI) run cannot have: weights and evaluation ids.
pub fn without_ids(value: &Value) -> Value {
    match value {
        Value::Object(map) => Value::Object(
            map.iter()
                .filter(|(k, _)| !["weights_id", "b_weights_id", "evaluation_id", "evaluations"].contains(&k.as_str()))
                .map(|(k, v)| (k.clone(), without_ids(v)))
                .collect(),
        ),
        Value::Array(items) => Value::Array(items.iter().map(without_ids).collect()),
        other => other.clone(),
    }
}

/// Run the CLI and parse its JSON output.
pub fn cli_json(args: &[&str]) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_pegq")).args(args).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The single-process CLI's `eval --json` on the same parameters as an evaluation job's
/// `params` (each key a flag: `evader_speed` is `--evader-speed`, a list is comma-separated).
pub fn cli_eval(params: &Value) -> Value {
    let mut args = vec!["eval".to_string()];
    for (key, value) in params.as_object().expect("evaluation params are an object") {
        args.push(format!("--{}", key.replace('_', "-")));
        args.push(match value {
            Value::Array(items) => {
                items.iter().map(|i| i.as_str().expect("a list of names")).collect::<Vec<_>>().join(",")
            }
            Value::String(text) => text.clone(),
            other => other.to_string(),
        });
    }
    args.push("--json".into());
    cli_json(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

/// The single-process CLI's run of a study (its spec written into `dir`).
pub fn cli_study(dir: &std::path::Path, params: &Value) -> Value {
    let path = dir.join("study.json");
    std::fs::write(&path, params.to_string()).unwrap();
    cli_json(&["study", "--spec", path.to_str().unwrap(), "--json"])
}

/// A test of `$test` (an async fn taking a `TestDb`) on SQLite, named `$sqlite`, and on
/// PostgreSQL, named `$postgres` (which skips without a server, unless PEGQ_REQUIRE_POSTGRES=1).
#[macro_export]
macro_rules! on_both_backends {
    ($test:ident: $sqlite:ident, $postgres:ident) => {
        #[tokio::test(flavor = "multi_thread")]
        async fn $sqlite() {
            $test($crate::common::TestDb::sqlite()).await;
        }

        #[tokio::test(flavor = "multi_thread")]
        async fn $postgres() {
            let Some(db) = $crate::common::TestDb::postgres().await else { return };
            $test(db).await;
        }
    };
}

/// An ONNX model as `POST /v1/policies` takes it.
pub fn encoded(model: &[u8]) -> String {
    use base64::Engine as _;
    base64::engine::general_purpose::STANDARD.encode(model)
}

/// The body of `POST /v1/policies`: `name`, `model`, and the fields of `extra`.
pub fn upload(name: &str, model: &[u8], extra: Value) -> Value {
    let mut body = serde_json::json!({"name": name, "model": encoded(model)});
    body.as_object_mut().unwrap().extend(extra.as_object().unwrap().clone());
    body
}

/// Upload `model` as policy `name`; its id.
pub async fn uploaded(c: &reqwest::Client, s: &ServerProcess, name: &str, model: &[u8]) -> i64 {
    let (status, policy) = post(c, s.url("/v1/policies"), &upload(name, model, serde_json::json!({}))).await;
    assert_eq!(status, 201, "{policy}");
    policy["id"].as_i64().unwrap()
}

/// The picture at `url` (an SVG route) in its print forms, drawn from the same SVG: a PDF
/// page of its size at 96 CSS px an inch, a PNG at 300 dpi that says so; any other format is
/// 422 naming `format`.
pub async fn assert_prints(c: &reqwest::Client, url: &str) {
    let with = |format: &str| format!("{url}{}format={format}", if url.contains('?') { '&' } else { '?' });
    let svg = exchange(c.get(with("svg"))).await.text();
    let doc = roxmltree::Document::parse(&svg).unwrap_or_else(|e| panic!("{url}: {e}"));
    let size = |name: &str| doc.root_element().attribute(name).and_then(|v| v.parse::<f64>().ok()).unwrap();
    let (width, height) = (size("width"), size("height"));
    for (format, content_type) in [("pdf", "application/pdf"), ("png", "image/png")] {
        let r = exchange(c.get(with(format))).await;
        assert_eq!(r.status(), 200, "{url} as {format}");
        assert_eq!(r.headers()["content-type"], content_type, "{url} as {format}");
        let bytes = r.bytes();
        if format == "pdf" {
            assert!(bytes.starts_with(b"%PDF-"), "{url}: a PDF");
            let text = String::from_utf8_lossy(bytes);
            let media = format!("/MediaBox [0 0 {} {}]", width * 0.75, height * 0.75);
            assert!(text.contains(&media) && text.contains("DejaVu"), "{url}: {media}, the font embedded");
        } else {
            assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{url}: a PNG");
            let word = |at: usize| u32::from_be_bytes(bytes[at..at + 4].try_into().unwrap());
            let scale = 300.0 / 96.0;
            assert_eq!((word(16), word(20)), ((width * scale).round() as u32, (height * scale).round() as u32));
            let phys = bytes.windows(4).position(|w| w == b"pHYs").expect("a pHYs chunk");
            assert_eq!(word(phys + 4), 11811, "{url}: 300 dpi");
        }
    }
    let (status, err) = get(c, with("gif")).await;
    assert_eq!((status, err["error"]["field"].as_str()), (422, Some("format")), "{url}: {err}");
}

/// Each training run a server's log records: (first episode, episode after the last) computed
/// by that process.
pub fn training_runs(log: &std::path::Path) -> Vec<(u64, u64)> {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    text.lines()
        .filter_map(|line| {
            let range = line.split("training ran episodes ").nth(1)?.split(' ').next()?;
            let (from, to) = range.split_once("..")?;
            Some((from.parse().ok()?, to.parse().ok()?))
        })
        .collect()
}
