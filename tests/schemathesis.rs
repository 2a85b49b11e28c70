//! The spec as strict as the server, checked by a standard tool: Schemathesis runs every phase
//! (examples, coverage, fuzzing, stateful) with every check against a token-less server, and
//! finds nothing but the failures no schema can state, listed below with why.
//!
//! Python comes from a virtual environment the test makes (and keeps) under the target
//! directory, with Schemathesis pinned from PyPI. Where none can be made the test skips with a
//! notice, unless `PEGQ_REQUIRE_PYTHON=1` (set by `.ci/run`).

mod common;

use std::process::Command;

use common::*;

const SCHEMATHESIS: &str = "schemathesis==4.32.5";

/// Seconds of fuzzing and stateful testing (examples and coverage run whole first).
const MAX_TIME_SECONDS: &str = "60";

/// Refusals that depend on what the store holds or on relations between values, which JSON
/// Schema cannot state: (what the failure says, why it is right).
const STATEFUL_REFUSALS: &[(&str, &str)] = &[
    ("no weights with id", "an id the store does not hold"),
    ("did not run", "a method the named evaluation did not play"),
    ("the study does not vary", "an axis must be one of the study's varied parameters"),
    ("exceed max_points", "a stride too fine for that episode's length"),
    ("the matrix is ragged", "rows of equal length"),
    ("is listed more than once", "distinct ids"),
    ("is not a cursor returned by this endpoint", "a cursor must name a method the page lists"),
    ("this evaluation ran several methods", "the method may be left out only where the evaluation played one"),
    ("not an ONNX model", "an upload's bytes must be an ONNX model of the contract (docs/policies.md)"),
    ("3N + 8 for this policy's N", "an observation's length is that of the named policy's games"),
    ("no policy with id", "an id the store does not hold"),
    ("plays games of", "a policy plays only games of its own number of pursuers"),
];

/// Pages whose refusals (HTML, so without a JSON message) depend on the data: an evaluation
/// page's cursor names one of its methods, an episode page's max_points fits its length, and a
/// study page's `at` keys are its varied parameters (the spec's free-form object).
const STATEFUL_PAGES: &[&str] = &["/ui/evaluations/", "/ui/studies/"];

/// The failures of a Schemathesis report, one text block each (from "N. Test Case ID" to the
/// next).
fn failures(report: &str) -> Vec<String> {
    let body = report.split("=== SUMMARY ===").next().unwrap_or(report);
    let mut blocks: Vec<String> = Vec::new();
    for line in body.lines() {
        let starts = line.split_once(". Test Case ID:").is_some_and(|(n, _)| n.trim().parse::<u32>().is_ok());
        if starts {
            blocks.push(String::new());
        }
        if let Some(block) = blocks.last_mut() {
            block.push_str(line);
            block.push('\n');
        }
    }
    blocks
}

/// Whether a failure is one no schema can state (see the lists above).
fn stateful(block: &str) -> bool {
    if !block.contains("ST202 Schema-valid request rejected") {
        return false;
    }
    // A stateful case reproduces with the requests that made its data first: the failing
    // request is the last.
    let curl = block.lines().rev().find(|l| l.trim_start().starts_with("curl ")).unwrap_or("");
    STATEFUL_REFUSALS.iter().any(|(says, _)| block.contains(says)) || STATEFUL_PAGES.iter().any(|p| curl.contains(p))
}

#[test]
fn schemathesis_finds_nothing_a_schema_could_state() {
    let Some(bin) = python_venv("schemathesis-venv", &[SCHEMATHESIS]) else { return };
    let dir = tempfile::tempdir().unwrap();
    // Small caps keep the jobs it submits short; the API is the same.
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--max-job-work", "2000000"], &[]);
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.yaml");
    let out = Command::new(bin.join("schemathesis"))
        .args(["run", spec, "--url", &s.base, "--checks", "all", "--phases", "examples,coverage,fuzzing,stateful"])
        .args(["--max-time", MAX_TIME_SECONDS, "--workers", "2", "--request-timeout", "30", "--max-failures", "500"])
        // The same cases every run, so a failure here is reproducible (its report names the seed).
        .args(["--seed", "26"])
        .env("NO_COLOR", "1")
        .current_dir(dir.path())
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&out.stdout);
    assert!(report.contains("SUMMARY") && report.contains("Tested:"), "Schemathesis did not run:\n{report}");
    let unexpected: Vec<String> = failures(&report).into_iter().filter(|f| !stateful(f)).collect();
    assert!(
        unexpected.is_empty(),
        "{} failures a schema could state:\n{}\n{report}",
        unexpected.len(),
        unexpected.join("\n")
    );
}
