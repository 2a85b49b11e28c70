//! The spec as strict as the server, checked by a standard tool: Schemathesis runs every phase
//! (examples, coverage, fuzzing, stateful) with every check against a token-less server, and
//! finds nothing but the failures no schema can state, listed below with why. What it found is
//! read from its exit status and its JUnit report, never from its text; a page's refusal
//! (HTML, cut short in the report) is asked again for its reason.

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

/// Refusals stateful on one route alone: (the route's path prefix, what the refusal says, why).
const SCOPED_REFUSALS: &[(&str, &str, &str)] = &[(
    "/ui/studies/",
    "unknown query parameter",
    "a study page's `at` keys must be the study's varied parameters, which the spec's free-form \
     object cannot list",
)];

/// Errors of the tool itself, not of the server, named with why they are not the server's:
/// (what the error says, why).
const TOOL_ERRORS: &[(&str, &str)] = &[(
    "AST constructor recursion depth mismatch",
    "CPython 3.11's ast is not thread-safe, and with two workers Hypothesis describes lambdas in \
     both threads at once: the tool fails before sending a request, and the operation's other \
     phases still run",
)];

/// A failure Schemathesis reported: the operation (`GET /v1/jobs`), the checks it names and
/// its text (the response and the curl command that reproduces it).
#[derive(Debug)]
struct Failure {
    operation: String,
    text: String,
}

/// Every failure and error of a Schemathesis JUnit report, with the report's own count.
fn failures(junit: &str) -> (Vec<Failure>, usize) {
    let doc = roxmltree::Document::parse(junit).expect("the JUnit report is XML");
    let suites = doc.root_element();
    let counted = ["failures", "errors"]
        .iter()
        .map(|a| suites.attribute(*a).and_then(|v| v.parse::<usize>().ok()).expect("the report counts its failures"))
        .sum();
    let mut found = Vec::new();
    for case in doc.descendants().filter(|n| n.has_tag_name("testcase")) {
        let operation = case.attribute("name").unwrap_or("").to_string();
        for failure in case.children().filter(|n| n.has_tag_name("failure") || n.has_tag_name("error")) {
            let text = failure.text().unwrap_or("").to_string();
            // A failure block may hold several cases, each its own "N. Test Case ID".
            let cases: Vec<String> = text.split("Test Case ID:").skip(1).map(str::to_string).collect();
            let kind = failure.tag_name().name();
            if kind == "error" || cases.is_empty() {
                found.push(Failure { operation: operation.clone(), text: format!("{kind}: {text}") });
            }
            found.extend(cases.into_iter().map(|text| Failure { operation: operation.clone(), text }));
        }
    }
    (found, counted)
}

/// Whether a failure is one no schema can state: a rejected schema-valid request (ST202, and
/// nothing else) refused for one of the named reasons. A page answers in HTML, which the report
/// cuts short: its reason is read from the page itself, asked again at the request that failed
/// (the last of the ones that reproduce it).
async fn stateful(failure: &Failure, c: &reqwest::Client, s: &ServerProcess) -> bool {
    if failure.text.starts_with("error:") {
        return TOOL_ERRORS.iter().any(|(says, _)| failure.text.contains(says));
    }
    let checks: Vec<&str> = failure.text.lines().filter_map(|l| l.trim().strip_prefix("- ")).collect();
    if checks.is_empty() || !checks.iter().all(|c| c.starts_with("ST202 ")) {
        return false;
    }
    // The request that failed: the last of the ones that reproduce it.
    let curl = failure.text.lines().rev().find(|l| l.trim_start().starts_with("curl ")).unwrap_or("");
    let quoted = curl.split('\'').find(|part| part.starts_with("http"));
    let url = quoted.or_else(|| curl.split_whitespace().rev().find(|t| t.starts_with("http"))).unwrap_or("");
    let path = url.split_once("://").map_or("", |(_, rest)| &rest[rest.find('/').unwrap_or(rest.len())..]);
    let named = |text: &str| {
        STATEFUL_REFUSALS.iter().any(|(says, _)| text.contains(says))
            || SCOPED_REFUSALS.iter().any(|(route, says, _)| path.starts_with(route) && text.contains(says))
    };
    if !failure.text.contains("<!doctype html>") {
        return named(&failure.text);
    }
    if !curl.trim_start().starts_with("curl -X GET '") || !path.starts_with("/ui/") {
        return false;
    }
    let page = exchange(c.get(s.url(path))).await;
    page.status() == 422 && named(&page.text())
}

#[tokio::test(flavor = "multi_thread")]
async fn schemathesis_finds_nothing_a_schema_could_state() {
    let Some(bin) = python_venv("schemathesis-venv", &[SCHEMATHESIS]) else { return };
    let dir = tempfile::tempdir().unwrap();
    // Small caps keep the jobs it submits short; the API is the same.
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--max-job-work", "2000000"], &[]);
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.yaml");
    let junit = dir.path().join("schemathesis.xml");
    let out = Command::new(bin.join("schemathesis"))
        .args(["run", spec, "--url", &s.base, "--checks", "all", "--phases", "examples,coverage,fuzzing,stateful"])
        .args(["--max-time", MAX_TIME_SECONDS, "--workers", "2", "--request-timeout", "30", "--max-failures", "500"])
        // The same cases every run, so a failure here is reproducible (its report names the seed).
        .args(["--seed", "26"])
        .args(["--report", "junit", "--report-junit-path"])
        .arg(&junit)
        .env("NO_COLOR", "1")
        .current_dir(dir.path())
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&out.stdout);
    // 0: nothing failed; 1: failures found (read below); anything else: the run itself broke.
    assert!(matches!(out.status.code(), Some(0 | 1)), "Schemathesis did not finish ({}):\n{report}", out.status);
    let junit = std::fs::read_to_string(&junit).unwrap_or_else(|e| panic!("no JUnit report ({e}):\n{report}"));
    let (found, counted) = failures(&junit);
    assert!(counted == 0 || !found.is_empty(), "the report counts {counted} failures and holds none:\n{junit}");
    assert_eq!(out.status.code() == Some(1), counted > 0, "the exit status and the report disagree:\n{report}");
    let c = client();
    let mut unexpected = Vec::new();
    for failure in &found {
        if !stateful(failure, &c, &s).await {
            unexpected.push(format!("{}:{}", failure.operation, failure.text));
        }
    }
    assert!(
        unexpected.is_empty(),
        "{} failures a schema could state:\n{}\n{report}",
        unexpected.len(),
        unexpected.join("\n")
    );
}
