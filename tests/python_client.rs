//! The spec is a client's contract: openapi-python-client generates a package from
//! `api/openapi.yaml`, pip installs it, and it drives the walkthrough against the real server
//! (train, evaluate, study, the rates, the cells and `episodes.csv`); the `requests` + `pandas`
//! example of `docs/python.md` runs as written.
//!
//! Python comes from a virtual environment the test makes (and keeps) under the target
//! directory, with pinned packages from PyPI. Where none can be made the test skips with a
//! notice, unless `PEGQ_REQUIRE_PYTHON=1` (set by `.ci/run`).

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::*;
use serde_json::Value;

/// What the venv holds: the generator (and ruff, which it runs over what it writes) and the
/// example's libraries.
const PACKAGES: &[&str] = &["openapi-python-client==0.29.1", "ruff==0.17.7", "requests==2.34.2", "pandas==3.1.2"];

fn run(command: &mut Command) -> Result<String, String> {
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

/// The venv's bin directory, made once per set of packages.
fn python_env() -> Result<PathBuf, String> {
    let venv = Path::new(env!("CARGO_TARGET_TMPDIR")).join("pyclient-venv");
    let bin = venv.join("bin");
    let ready = venv.join("pegq-packages");
    if std::fs::read_to_string(&ready).is_ok_and(|p| p == PACKAGES.join(" ")) {
        return Ok(bin);
    }
    let _ = std::fs::remove_dir_all(&venv);
    run(Command::new("python3").args(["-m", "venv"]).arg(&venv))?;
    run(Command::new(bin.join("pip")).args(["install", "--quiet", "--disable-pip-version-check"]).args(PACKAGES))?;
    std::fs::write(&ready, PACKAGES.join(" ")).map_err(|e| e.to_string())?;
    Ok(bin)
}

fn python_or_skip() -> Option<PathBuf> {
    match python_env() {
        Ok(bin) => Some(bin),
        Err(e) if std::env::var("PEGQ_REQUIRE_PYTHON").as_deref() != Ok("1") => {
            eprintln!("SKIPPED: no Python environment for the generated client ({e}); set PEGQ_REQUIRE_PYTHON=1 to fail instead");
            None
        }
        Err(e) => panic!("PEGQ_REQUIRE_PYTHON=1 but the Python environment cannot be made: {e}"),
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_generated_python_client_drives_the_walkthrough() {
    let Some(bin) = python_or_skip() else { return };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let package = dir.path().join("pegq-client");
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default());
    let generate = Command::new(bin.join("openapi-python-client"))
        .args(["generate", "--path"])
        .arg(root.join("api/openapi.yaml"))
        .arg("--config")
        .arg(root.join("api/openapi-python-client.yaml"))
        .arg("--output-path")
        .arg(&package)
        .env("PATH", &path)
        .output()
        .unwrap();
    let generated =
        format!("{}{}", String::from_utf8_lossy(&generate.stdout), String::from_utf8_lossy(&generate.stderr));
    assert!(generate.status.success(), "openapi-python-client failed:\n{generated}");
    // The generator says what it had to leave out: nothing may be.
    assert!(!generated.contains("Warning"), "the spec generates with warnings:\n{generated}");
    run(Command::new(bin.join("pip"))
        .args(["install", "--quiet", "--disable-pip-version-check", "--force-reinstall", "--no-deps"])
        .arg(&package))
    .unwrap();

    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--workers", "2"], &[]);
    let out = run(Command::new(bin.join("python")).arg(root.join("tests/python/client_walkthrough.py")).arg(&s.base))
        .unwrap();
    let read: Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"));

    // What the client read is what the server answers.
    let c = client();
    let (_, weights) = get(&c, s.url(&format!("/v1/weights/{}", read["weights_id"]))).await;
    assert_eq!(read["w"], weights["w"]);
    let (_, evaluation) = get(&c, s.url(&format!("/v1/evaluations/{}", read["evaluation_id"]))).await;
    for m in ["m1", "m2"] {
        for outcome in ["captured", "reached", "timeout"] {
            assert_eq!(read["rates"][m][outcome], evaluation["methods"][m][outcome]["rate"], "{m} {outcome}");
        }
    }
    assert_eq!(read["games"], evaluation["params"]["episodes"]);
    let (_, study) = get(&c, s.url(&format!("/v1/studies/{}", read["study_id"]))).await;
    let cells = study["cells"].as_array().unwrap();
    assert_eq!(read["cells"].as_array().unwrap().len(), cells.len());
    for (mine, theirs) in read["cells"].as_array().unwrap().iter().zip(cells) {
        assert_eq!(mine["setting"], theirs["setting"]);
        for m in ["m2", "seek"] {
            assert_eq!(mine["captured"][m], theirs["methods"][m]["captured"]["rate"]);
        }
    }

    // docs/python.md's example, as written there.
    let doc = std::fs::read_to_string(root.join("docs/python.md")).unwrap();
    let code: String = doc.split("```python\n").skip(1).filter_map(|b| b.split_once("```")).map(|(b, _)| b).collect();
    assert!(code.contains("episodes.csv"), "docs/python.md has its example");
    let script = dir.path().join("example.py");
    std::fs::write(&script, code).unwrap();
    let printed = run(Command::new(bin.join("python")).arg(&script).env("PEGQ_URL", &s.base)).unwrap();
    assert!(printed.contains("m1 vs m3") && printed.contains("McNemar p = "), "{printed}");
}
