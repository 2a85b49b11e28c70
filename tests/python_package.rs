//! The Python package (`python/`): `pip install ./python` builds it with maturin in a fresh
//! virtual environment, and its own suite (`python/tests`, pytest) runs there: Gymnasium's
//! `check_env`, PettingZoo's `parallel_api_test` and seed test, determinism over threads, the
//! parity of the paper's methods with `pegq eval` (this crate's binary) on the same games, bad
//! parameters, the worked example of `docs/python-env.md` as written, and ONNX evaders on a
//! real server against onnxruntime (`test_onnx_server.py`).
//!
//! The venv's packages are pinned and come from PyPI. Where no venv can be made the test
//! skips with a notice, unless `PEGQ_REQUIRE_PYTHON=1` (set by `.ci/run`); a package that does
//! not build, or a Python test that fails, always fails this test.

mod common;

use std::path::Path;
use std::process::Command;

use common::*;

/// The build backend and what the package and its tests import, pinned.
const PACKAGES: &[&str] = &[
    "maturin==1.16.0",
    "numpy==2.4.6",
    "gymnasium==1.4.0",
    "pettingzoo==1.28.0",
    "pytest==9.2.0",
    // The suite on every core: its tests are independent (each its own games and server).
    "pytest-xdist==3.9.0",
    // The independent runtime and model builder the ONNX cross-check compares the server with.
    "onnx==1.24.0",
    "onnxruntime==1.32.0",
];

#[test]
fn the_python_package_installs_and_passes_its_suite() {
    let Some(bin) = python_venv("pegq-package-venv", PACKAGES) else { return };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default());
    // A target directory of its own: the one `cargo test` builds in may be locked while the
    // tests run.
    let target = Path::new(env!("CARGO_TARGET_TMPDIR")).join("python-package-target");
    let installed = run_command(
        Command::new(bin.join("pip"))
            .args([
                "install",
                "--quiet",
                "--disable-pip-version-check",
                "--no-build-isolation",
                "--force-reinstall",
                "--no-deps",
            ])
            .arg(root.join("python"))
            .env("PATH", &path)
            .env("CARGO_TARGET_DIR", &target),
    );
    if let Err(e) = installed {
        panic!("pip install ./python failed: {e}");
    }
    let pytest = |args: &[&str]| {
        run_command(
            Command::new(bin.join("python"))
                .args(["-m", "pytest", "-p", "no:cacheprovider"])
                .args(args)
                .arg(root.join("python/tests"))
                .current_dir(root)
                .env("PATH", &path)
                .env("PEGQ_BIN", env!("CARGO_BIN_EXE_pegq")),
        )
    };
    // What the suite holds, counted apart from the run: every test it collects must pass.
    let collected = pytest(&["--collect-only", "-q"]).unwrap_or_else(|e| panic!("pytest cannot collect: {e}"));
    let collected = collected.lines().filter(|l| l.contains("::")).count();
    assert!(collected > 50, "pytest collected {collected} tests");
    let junit = Path::new(env!("CARGO_TARGET_TMPDIR")).join("python-package-junit.xml");
    let _ = std::fs::remove_file(&junit);
    let report = pytest(&["-q", "-rfEs", "-n", "auto", &format!("--junitxml={}", junit.display())])
        .unwrap_or_else(|e| panic!("the Python package's tests failed (pytest's exit status is not 0):\n{e}"));
    println!("{report}");
    let xml = std::fs::read_to_string(&junit).expect("pytest writes its JUnit report");
    let doc = roxmltree::Document::parse(&xml).expect("the JUnit report is XML");
    let suite = doc.descendants().find(|n| n.has_tag_name("testsuite")).expect("a testsuite element");
    let count = |attribute: &str| suite.attribute(attribute).and_then(|v| v.parse::<usize>().ok());
    assert_eq!(count("tests"), Some(collected), "every collected test ran: {report}");
    for outcome in ["failures", "errors", "skipped"] {
        assert_eq!(count(outcome), Some(0), "{outcome}: {report}");
    }
}
