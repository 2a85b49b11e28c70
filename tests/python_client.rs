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

fn python_or_skip() -> Option<PathBuf> {
    python_venv("pyclient-venv", PACKAGES)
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
    run_command(
        Command::new(bin.join("pip"))
            .args(["install", "--quiet", "--disable-pip-version-check", "--force-reinstall", "--no-deps"])
            .arg(&package),
    )
    .unwrap();

    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--workers", "2"], &[]);
    let out =
        run_command(Command::new(bin.join("python")).arg(root.join("tests/python/client_walkthrough.py")).arg(&s.base))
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
    let printed = run_command(Command::new(bin.join("python")).arg(&script).env("PEGQ_URL", &s.base)).unwrap();
    assert!(printed.contains("m1 vs m3") && printed.contains("McNemar p = "), "{printed}");
}
