//! Test harness: the real `pegq serve` binary on an ephemeral port with a SQLite file in a
//! temporary directory, driven over HTTP.

#![allow(dead_code)]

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
    /// Start `pegq serve` on port 0 with the database at `db`.
    pub fn start(db: &Path, args: &[&str], env: &[(&str, &str)]) -> ServerProcess {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(db.with_extension("log"))
            .expect("server log file");
        let mut child = Command::new(env!("CARGO_BIN_EXE_pegq"))
            .args(["serve", "--addr", "127.0.0.1:0", "--database", &format!("sqlite://{}", db.display())])
            .args(args)
            .envs(env.iter().copied())
            .env_remove("PEGQ_API_TOKEN")
            .env_remove("PEGQ_READ_TOKEN")
            .envs(env.iter().copied())
            .stdout(Stdio::piped())
            .stderr(log)
            .spawn()
            .expect("pegq serve starts");
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut line = String::new();
            let _ = BufReader::new(stdout).read_line(&mut line);
            let _ = tx.send(line);
        });
        let line = rx.recv_timeout(Duration::from_secs(60)).expect("the server prints its address");
        let base = line.trim().strip_prefix("pegq listening on ").expect("listening line").to_string();
        ServerProcess { child: Some(child), base, db: db.to_owned() }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    /// SIGKILL: no chance to checkpoint.
    pub fn kill(mut self) {
        if let Some(mut child) = self.child.take() {
            child.kill().expect("kill");
            child.wait().expect("wait");
        }
    }

    /// SIGTERM, then wait for a clean exit.
    pub fn terminate(mut self) -> std::process::ExitStatus {
        let mut child = self.child.take().expect("running");
        unsafe {
            libc::kill(child.id() as i32, libc::SIGTERM);
        }
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            if let Some(status) = child.try_wait().expect("try_wait") {
                return status;
            }
            assert!(Instant::now() < deadline, "the server did not stop within 60 s of SIGTERM");
            std::thread::sleep(Duration::from_millis(20));
        }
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

pub fn client() -> reqwest::Client {
    reqwest::Client::builder().timeout(Duration::from_secs(60)).build().unwrap()
}

pub async fn get(c: &reqwest::Client, url: String) -> (u16, Value) {
    let r = c.get(url).send().await.expect("GET");
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

pub async fn post(c: &reqwest::Client, url: String, body: &Value) -> (u16, Value) {
    let r = c.post(url).json(body).send().await.expect("POST");
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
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

/// Run the CLI and parse its JSON output.
pub fn cli_json(args: &[&str]) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_pegq")).args(args).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}
