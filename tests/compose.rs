//! docker/compose.yaml without a container engine: the file is parsed, its profiles and
//! healthchecks checked, and every service's command line (with its environment as compose
//! would pass it with no variables set) run against the real binary, healthchecks included.
//! No log line shows the database password.
//!
//! The cluster's services need PostgreSQL (PEGQ_TEST_POSTGRES, default the local server);
//! without one that test prints that it was skipped, unless PEGQ_REQUIRE_POSTGRES=1.

mod common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use serde_yaml::Value as Yaml;

const PASSWORD: &str = "s3cret-never-logged";

fn compose() -> Yaml {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docker/compose.yaml")).unwrap();
    serde_yaml::from_str(&text).expect("compose.yaml is YAML")
}

fn service<'a>(compose: &'a Yaml, name: &str) -> &'a Yaml {
    &compose["services"][name]
}

fn strings(value: &Yaml) -> Vec<String> {
    value.as_sequence().map_or_else(Vec::new, |s| s.iter().map(|v| v.as_str().unwrap().to_string()).collect())
}

/// `${VAR:-default}` and `${VAR}` as compose expands them when no variable is set.
fn interpolate(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(start) = rest.find("${") {
        out.push_str(&rest[..start]);
        let end = rest[start..].find('}').expect("a closed ${...}") + start;
        let inner = &rest[start + 2..end];
        if let Some((_, default)) = inner.split_once(":-") {
            out.push_str(default);
        }
        rest = &rest[end + 1..];
    }
    out.push_str(rest);
    out
}

/// The environment compose passes a service with no variables set (its `environment` map).
fn environment(service: &Yaml) -> Vec<(String, String)> {
    service["environment"]
        .as_mapping()
        .map(|m| m.iter().map(|(k, v)| (k.as_str().unwrap().to_string(), interpolate(v.as_str().unwrap()))).collect())
        .unwrap_or_default()
}

/// The image's `CMD` and `ENV DATABASE_URL` (what a service without `command` runs).
fn dockerfile() -> (Vec<String>, String) {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docker/Dockerfile")).unwrap();
    let cmd = text.lines().find_map(|l| l.strip_prefix("CMD ")).expect("a CMD line");
    let url = text.lines().find_map(|l| l.strip_prefix("ENV DATABASE_URL=")).expect("an ENV DATABASE_URL line");
    (serde_json::from_str(cmd).expect("CMD in exec form"), url.to_string())
}

#[test]
fn profiles_split_one_machine_from_the_cluster_and_every_service_has_a_healthcheck() {
    let compose = compose();
    let services = compose["services"].as_mapping().unwrap();
    let names: Vec<&str> = services.keys().map(|k| k.as_str().unwrap()).collect();
    assert_eq!(names, ["pegq", "postgres", "api", "worker"]);
    assert_eq!(strings(&service(&compose, "pegq")["profiles"]), ["single"]);
    for name in ["postgres", "api", "worker"] {
        assert_eq!(strings(&service(&compose, name)["profiles"]), ["cluster"], "{name}");
    }
    // With no profile given, docker/.env selects the single machine.
    let dot_env = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docker/.env")).unwrap();
    assert!(dot_env.lines().any(|l| l.trim() == "COMPOSE_PROFILES=single"), "{dot_env}");
    for (name, s) in services {
        let test = strings(&s["healthcheck"]["test"]);
        assert!(!test.is_empty(), "{name:?} has no healthcheck");
        // No variable expands to an empty value (an empty token is refused, so the service
        // would crash-loop), and tokens come only from the optional env file.
        for (key, value) in environment(s) {
            assert!(!value.is_empty(), "{name:?}: {key} is empty when no variable is set");
            assert!(!key.starts_with("PEGQ_") || key == "PEGQ_DB_PASSWORD", "{name:?} passes {key}");
        }
        if let Some(files) = s["env_file"].as_sequence() {
            for f in files {
                assert_eq!((f["path"].as_str(), f["required"].as_bool()), (Some("pegq.env"), Some(false)), "{name:?}");
            }
        }
    }
    let example = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docker/pegq.env.example")).unwrap();
    assert!(example.contains("PEGQ_API_TOKEN="));
}

/// A service's process: `pegq` with `args` and `env`, its stderr into `log`.
fn spawn(args: &[String], env: &[(String, String)], log: &Path) -> Child {
    let log = std::fs::OpenOptions::new().create(true).append(true).open(log).unwrap();
    Command::new(env!("CARGO_BIN_EXE_pegq"))
        .args(args)
        .env_remove("PEGQ_API_TOKEN")
        .env_remove("PEGQ_READ_TOKEN")
        .env_remove("DATABASE_URL")
        .envs(env.iter().map(|(k, v)| (k.as_str(), v.as_str())))
        .stdout(Stdio::piped())
        .stderr(log)
        .spawn()
        .expect("pegq starts")
}

/// The HOST:PORT a started server prints.
fn listening(child: &mut Child) -> String {
    listening_url(child).strip_prefix("http://").expect("an http URL").to_string()
}

/// A service's command with its port 8080 on `--addr` replaced by 0 (tests run side by side).
fn on_free_port(command: Vec<String>) -> Vec<String> {
    command.into_iter().map(|a| a.replace(":8080", ":0")).collect()
}

/// Run a service's healthcheck (`["CMD", "pegq", ...]`) with `env`, its port 8080 replaced by
/// `port`; the exit status.
fn healthcheck(service: &Yaml, port: Option<&str>, env: &[(String, String)]) -> std::process::ExitStatus {
    let test = strings(&service["healthcheck"]["test"]);
    assert_eq!(&test[..2], ["CMD", "pegq"], "{test:?}");
    let args: Vec<String> =
        test[2..].iter().map(|a| port.map_or_else(|| a.clone(), |p| a.replace(":8080", &format!(":{p}")))).collect();
    Command::new(env!("CARGO_BIN_EXE_pegq"))
        .args(&args)
        .env_remove("DATABASE_URL")
        .envs(env.iter().map(|(k, v)| (k.as_str(), v.as_str())))
        .status()
        .unwrap()
}

fn stop(mut child: Child) {
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let deadline = Instant::now() + Duration::from_secs(30);
    while child.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "no exit within 30 s of SIGTERM");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn the_single_machine_service_starts_with_no_variables_set_and_is_healthy() {
    let compose = compose();
    let pegq = service(&compose, "pegq");
    let dir = tempfile::tempdir().unwrap();
    let (cmd, url) = dockerfile();
    assert!(pegq["command"].is_null(), "the service runs the image's CMD");
    // The image's /data volume is a temporary directory here.
    let url = url.replace("/data", &dir.path().display().to_string());
    let mut env = environment(pegq);
    env.push(("DATABASE_URL".into(), url));
    let mut child = spawn(&on_free_port(cmd), &env, &dir.path().join("pegq.log"));
    let addr = listening(&mut child);
    let port = addr.rsplit_once(':').unwrap().1.to_string();
    assert!(healthcheck(pegq, Some(&port), &[]).success());
    stop(child);
    // Stopped, the healthcheck fails.
    assert!(!healthcheck(pegq, Some(&port), &[]).success());
}

#[tokio::test(flavor = "multi_thread")]
async fn the_cluster_services_start_on_postgres_are_healthy_and_never_log_the_password() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let compose = compose();
    let dir = tempfile::tempdir().unwrap();
    // The compose URL's host and database are the test server's; its password is one the
    // logs must not show (the test server trusts any).
    let (base, name) = pg.url.rsplit_once('/').unwrap();
    let host = base.split('@').nth(1).expect("the test URL names its user");
    let database_url = format!("postgres://postgres:{PASSWORD}@{host}/{name}");
    let env_for = |service: &Yaml| -> Vec<(String, String)> {
        let mut env = environment(service);
        let compose_url = env.iter().find(|(k, _)| k == "DATABASE_URL").map(|(_, v)| v.clone()).unwrap();
        assert!(compose_url.starts_with("postgres://pegq:pegq@postgres:5432/"), "{compose_url}");
        env.retain(|(k, _)| k != "DATABASE_URL");
        env.push(("DATABASE_URL".into(), database_url.clone()));
        env
    };

    let api = service(&compose, "api");
    let api_env = env_for(api);
    let mut api_child = spawn(&on_free_port(strings(&api["command"])), &api_env, &dir.path().join("api.log"));
    let addr = listening(&mut api_child);
    let port = addr.rsplit_once(':').unwrap().1.to_string();
    assert!(healthcheck(api, Some(&port), &[]).success());

    let worker = service(&compose, "worker");
    let worker_env = env_for(worker);
    let worker_child = spawn(&strings(&worker["command"]), &worker_env, &dir.path().join("worker.log"));
    let c = client();
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let (_, workers) = get(&c, format!("http://127.0.0.1:{port}/v1/workers")).await;
        if workers["workers"].as_array().is_some_and(|w| !w.is_empty()) {
            break;
        }
        assert!(Instant::now() < deadline, "the worker never registered: {workers}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(healthcheck(worker, None, &worker_env).success());
    stop(worker_child);
    stop(api_child);

    // A database that does not answer: the error names it, without its password.
    let down = format!("postgres://pegq:{PASSWORD}@127.0.0.1:1/pegq");
    let failed = Command::new(env!("CARGO_BIN_EXE_pegq"))
        .args(["serve", "--addr", "127.0.0.1:0", "--database", &down])
        .env_remove("PEGQ_API_TOKEN")
        .output()
        .unwrap();
    assert!(!failed.status.success());
    let message = String::from_utf8_lossy(&failed.stderr);
    assert!(message.contains("postgres://pegq:***@127.0.0.1:1/pegq"), "{message}");
    let failed = Command::new(env!("CARGO_BIN_EXE_pegq")).args(["healthcheck", "--database", &down]).output().unwrap();
    assert!(!failed.status.success());
    let mut logs = String::from_utf8_lossy(&failed.stderr).into_owned();
    logs.push_str(&message);
    for log in ["api.log", "worker.log"] {
        logs.push_str(&std::fs::read_to_string(dir.path().join(log)).unwrap());
    }
    assert!(!logs.contains(PASSWORD), "a log shows the password:\n{logs}");
}

/// The image builds from what the build needs: every workspace member, the sources, the
/// embedded migrations, the bench targets the manifest names and the build script.
#[test]
fn the_image_copies_every_part_of_the_workspace() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docker/Dockerfile")).unwrap();
    let copied: Vec<&str> = text
        .lines()
        .filter_map(|l| l.strip_prefix("COPY "))
        .filter(|l| !l.starts_with("--from"))
        .flat_map(|l| {
            let parts: Vec<&str> = l.split_whitespace().collect();
            parts[..parts.len() - 1].to_vec()
        })
        .collect();
    let manifest = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml")).unwrap();
    let members = manifest.lines().find_map(|l| l.strip_prefix("members = ")).expect("a workspace members line");
    let members: Vec<&str> = serde_json::from_str(members).expect("members as a list of strings");
    assert!(!members.is_empty());
    for needed in
        members.iter().copied().chain(["Cargo.toml", "Cargo.lock", "build.rs", "src", "migrations", "benches"])
    {
        assert!(copied.contains(&needed), "docker/Dockerfile does not copy {needed}: {copied:?}");
    }
}
