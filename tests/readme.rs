//! README.md's curl walkthrough run as written: every command of its block, in order, through
//! `sh` against a fresh server (the README's `localhost:8080` is the test server's address),
//! each waiting, as a reader would, until the jobs before it have finished; every output the
//! README shows (`# -> ...`) is checked against what curl printed, and every file a command
//! writes is checked to be of its kind.
//!
//! A shown output is a partial JSON value: `...` stands for what is left out (members of an
//! object, elements of an array, a string's text), numbers hold to the digits shown, and a status
//! before the body (`202 {...}`) is the HTTP status. Measured times are shown for their size and
//! not checked (`MEASURED`).

mod common;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use common::*;
use serde_json::Value;

/// Keys whose values are measured times, which no two runs repeat.
const MEASURED: [&str; 3] = ["seconds", "decision_us", "decision_time_us"];

#[tokio::test(flavor = "multi_thread")]
async fn the_readme_walkthrough_answers_what_it_shows() {
    // The walkthrough is curl's: without it the test says so, unless `.ci/run` (which
    // installs it) requires it with PEGQ_REQUIRE_CURL=1.
    if Command::new("curl").arg("--version").output().is_err() {
        assert!(
            std::env::var("PEGQ_REQUIRE_CURL").as_deref() != Ok("1"),
            "PEGQ_REQUIRE_CURL=1 but curl is not installed"
        );
        eprintln!("SKIPPED: the README walkthrough needs curl (apt-get install curl); set PEGQ_REQUIRE_CURL=1 to fail instead");
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let steps = walkthrough_steps(&std::fs::read_to_string(root.join("README.md")).unwrap());
    assert!(steps.len() >= 30, "the walkthrough has its commands: {}", steps.len());
    assert!(steps.iter().filter(|s| s.shown.is_some()).count() >= 10, "and shows their outputs");

    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--workers", "2"], &[]);
    // Step 12 uploads the reader's own evader.onnx: a [64, 64] network over N = 5's observation.
    let model = pegq::engine::policy::onnx_build::random_network(&[23, 64, 64, 4], 12, false);
    std::fs::write(dir.path().join("evader.onnx"), model).unwrap();
    // curl reports each status on stderr (the commands print only the body, as written).
    std::fs::write(dir.path().join(".curlrc"), "write-out = \"%{stderr}%{http_code}\\n\"\n").unwrap();

    let c = client();
    let address = s.base.trim_start_matches("http://").to_string();
    for step in &steps {
        wait_until_idle(&c, &s).await;
        let command = step.command.replace("localhost:8080", &address);
        let out =
            Command::new("sh").arg("-c").arg(&command).current_dir(dir.path()).env("CURL_HOME", dir.path()).output();
        let out = out.expect("sh runs");
        let printed = String::from_utf8_lossy(&out.stdout).into_owned();
        let status: u16 = String::from_utf8_lossy(&out.stderr).trim().parse().unwrap_or(0);
        assert!(out.status.success(), "{command}: exit {} {}", out.status, String::from_utf8_lossy(&out.stderr));
        // Cancelling a job that has finished is the walkthrough's one refusal, as it says.
        let expected_refusal = command.contains("/cancel") && status == 409;
        assert!((200..300).contains(&status) || expected_refusal, "{command}: HTTP {status}\n{printed}");
        if let Some(shown) = &step.shown {
            check_shown(&command, shown, status, &printed);
        }
        if let Some(file) = command.split("> ").nth(1).and_then(|rest| rest.split_whitespace().next()) {
            check_written_file(&dir.path().join(file));
        }
    }
}

/// The reading of a shown output: what `...` leaves open and what it does not.
#[test]
fn shown_outputs_hold_to_their_digits_and_leave_out_only_the_dots() {
    let shown = Parser::new(
        r#"{"w":[1.0497,4.11],"n":557,"list":[...,{"a":"m1"},...],"id":"...","t":{...},"seconds":1.4,...}"#,
    )
    .value();
    let answer = |w0: f64, n: u64, a: &str| {
        serde_json::json!({"w": [w0, 4.1099], "n": n, "list": [{"a": "m2"}, {"a": a, "b": 1}], "id": "x", "t": {"k": 1},
                           "seconds": 9.9, "more": true})
    };
    assert!(shown.matches(&answer(1.04974, 557, "m1"), ""), "to the digits shown, the rest left out");
    assert!(!shown.matches(&answer(1.0498, 557, "m1"), ""), "a digit off");
    assert!(!shown.matches(&answer(1.0497, 558, "m1"), ""), "a count off");
    assert!(!shown.matches(&answer(1.0497, 557, "m3"), ""), "no element as shown");
    let closed = Parser::new("[1,2]").value();
    assert!(closed.matches(&serde_json::json!([1, 2]), "") && !closed.matches(&serde_json::json!([1, 2, 3]), ""));
    assert!(!Parser::new(r#"{"x":null}"#).value().matches(&serde_json::json!({"y": null}), ""), "a member missing");
    assert_eq!(number_as_shown("1e-6"), (1e-6, 0.5e-6 * (1.0 + 1e-9)));
}

struct Step {
    command: String,
    shown: Option<String>,
}

/// The commands of the walkthrough's `sh` block, each with the output shown after it. A command
/// continues over lines while a single quote is open; a shown output over `#` lines while a
/// bracket is open.
fn walkthrough_steps(readme: &str) -> Vec<Step> {
    let section = readme.split("## Curl walkthrough").nth(1).expect("README has its walkthrough");
    let block = section.split("```sh\n").nth(1).and_then(|b| b.split("\n```").next()).expect("in a sh block");
    let mut steps: Vec<Step> = Vec::new();
    let mut shown_open = false;
    for line in block.lines() {
        let last = steps.last_mut();
        match last {
            Some(step) if in_single_quotes(&step.command) => {
                step.command.push('\n');
                step.command.push_str(line);
            }
            Some(step) if shown_open => {
                let text = step.shown.as_mut().unwrap();
                text.push_str(line.trim_start_matches('#').trim_start());
                shown_open = bracket_depth(text) > 0;
            }
            Some(step) if line.starts_with("# -> ") => {
                assert!(step.shown.is_none(), "one output shown per command: {line}");
                let text = line["# -> ".len()..].to_string();
                shown_open = bracket_depth(&text) > 0;
                step.shown = Some(text);
            }
            _ if line.starts_with("curl ") => steps.push(Step { command: line.to_string(), shown: None }),
            _ => assert!(line.starts_with('#') || line.trim().is_empty(), "a line the test cannot read: {line}"),
        }
    }
    steps
}

/// Whether a shell command ends inside single quotes (a `#` comment's apostrophes aside).
fn in_single_quotes(command: &str) -> bool {
    let (mut single, mut double, mut comment, mut previous) = (false, false, false, ' ');
    for ch in command.chars() {
        match ch {
            '\n' => comment = false,
            _ if comment => {}
            '\'' if !double => single = !single,
            '"' if !single => double = !double,
            '#' if !single && !double && previous.is_whitespace() => comment = true,
            _ => {}
        }
        previous = ch;
    }
    single
}

fn bracket_depth(text: &str) -> i64 {
    let (mut depth, mut in_string, mut escaped) = (0, false, false);
    for ch in text.chars() {
        match ch {
            _ if escaped => escaped = false,
            '\\' if in_string => escaped = true,
            '"' => in_string = !in_string,
            '{' | '[' if !in_string => depth += 1,
            '}' | ']' if !in_string => depth -= 1,
            _ => {}
        }
    }
    depth
}

async fn wait_until_idle(c: &reqwest::Client, s: &ServerProcess) {
    let deadline = Instant::now() + Duration::from_secs(300);
    for status in ["queued", "running"] {
        loop {
            let (_, page) = get(c, s.url(&format!("/v1/jobs?status={status}"))).await;
            if page["jobs"].as_array().expect("a job list").is_empty() {
                break;
            }
            assert!(Instant::now() < deadline, "jobs still {status}: {page}");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
}

fn check_shown(command: &str, shown: &str, status: u16, printed: &str) {
    let (shown_status, body) = match shown.split_once(' ') {
        Some((code, rest)) if code.len() == 3 && code.parse::<u16>().is_ok() => (code.parse::<u16>().ok(), rest),
        _ => (None, shown),
    };
    if let Some(code) = shown_status {
        assert_eq!(status, code, "{command}: the status shown");
    }
    let pattern = Parser::new(body).value();
    // An event stream shows one of its events' data.
    let answers: Vec<Value> = if printed.starts_with("event:") || printed.contains("\ndata:") {
        printed
            .lines()
            .filter_map(|l| l.strip_prefix("data:"))
            .filter_map(|d| serde_json::from_str(d.trim()).ok())
            .collect()
    } else {
        vec![serde_json::from_str(printed).unwrap_or_else(|e| panic!("{command}: not JSON ({e}): {printed}"))]
    };
    assert!(
        answers.iter().any(|answer| pattern.matches(answer, "")),
        "{command}\nshows   {body}\nanswered {printed}\n(first difference: {})",
        answers.iter().map(|a| pattern.difference(a, "")).next().flatten().unwrap_or_default()
    );
}

fn check_written_file(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let text = String::from_utf8_lossy(&bytes);
    let name = path.file_name().unwrap().to_string_lossy();
    match path.extension().and_then(|e| e.to_str()) {
        Some("png") => assert!(bytes.starts_with(b"\x89PNG\r\n"), "{name} is a PNG"),
        Some("pdf") => assert!(bytes.starts_with(b"%PDF-"), "{name} is a PDF"),
        Some("svg") => assert!(text.contains("<svg") && text.trim_end().ends_with("</svg>"), "{name} is an SVG"),
        Some("tex") => assert!(text.contains("\\begin{tabular}") && text.contains("\\toprule"), "{name} is a table"),
        Some("csv") => {
            let rows = text.lines().count();
            assert!(rows > 1 && text.lines().all(|l| l.split(',').count() > 1), "{name}: a header and rows ({rows})");
        }
        other => panic!("{name}: a file of a kind the test does not know ({other:?})"),
    }
}

/// A shown output: JSON with `...` for what is left out.
enum Pattern {
    Any,
    Object(Vec<(String, Pattern)>),
    Array { items: Vec<Pattern>, more: bool },
    Number(String),
    Text(String),
    Literal(Value),
}

impl Pattern {
    fn matches(&self, actual: &Value, key: &str) -> bool {
        self.difference(actual, key).is_none()
    }

    /// Where the actual value departs from the shown one, if it does.
    fn difference(&self, actual: &Value, key: &str) -> Option<String> {
        let differs = |why: &str| Some(format!("{key}: {why}, answered {actual}"));
        match (self, actual) {
            (Pattern::Any, _) => None,
            _ if MEASURED.contains(&key) => None,
            (Pattern::Object(members), Value::Object(map)) => members.iter().find_map(|(k, p)| match map.get(k) {
                Some(v) => p.difference(v, k),
                None => differs(&format!("no member {k}")),
            }),
            (Pattern::Array { items, more: false }, Value::Array(values)) => {
                if items.len() != values.len() {
                    return differs(&format!("{} elements shown", items.len()));
                }
                items.iter().zip(values).find_map(|(p, v)| p.difference(v, key))
            }
            (Pattern::Array { items, more: true }, Value::Array(values)) => {
                // The shown elements, in order, among the answered ones.
                let mut rest = values.iter();
                let unmatched = items.iter().find(|p| !rest.any(|v| p.matches(v, key)));
                unmatched.and_then(|_| differs("a shown element is missing"))
            }
            (Pattern::Number(shown), Value::Number(n)) => {
                let (value, tolerance) = number_as_shown(shown);
                let answered = n.as_f64().unwrap();
                ((answered - value).abs() > tolerance).then(|| format!("{key}: shown {shown}, answered {answered}"))
            }
            (Pattern::Text(shown), Value::String(s)) if shown == s => None,
            (Pattern::Literal(shown), actual) if shown == actual => None,
            _ => differs("not what is shown"),
        }
    }
}

/// A shown number and how far the answer may be from it: half a unit of its last digit.
fn number_as_shown(shown: &str) -> (f64, f64) {
    let (mantissa, exponent) = match shown.split_once(['e', 'E']) {
        Some((m, e)) => (m, e.parse::<i32>().expect("an exponent")),
        None => (shown, 0),
    };
    let decimals = mantissa.split_once('.').map_or(0, |(_, d)| d.len() as i32);
    (shown.parse().expect("a number"), 0.5 * 10f64.powi(exponent - decimals) * (1.0 + 1e-9))
}

struct Parser<'a> {
    text: &'a [u8],
    at: usize,
}

impl<'a> Parser<'a> {
    fn new(text: &'a str) -> Self {
        Parser { text: text.as_bytes(), at: 0 }
    }

    fn peek(&mut self) -> u8 {
        while self.at < self.text.len() && self.text[self.at].is_ascii_whitespace() {
            self.at += 1;
        }
        *self.text.get(self.at).unwrap_or(&0)
    }

    fn expect(&mut self, byte: u8) {
        let found = self.peek();
        assert_eq!(found as char, byte as char, "shown output, at {}: {}", self.at, String::from_utf8_lossy(self.text));
        self.at += 1;
    }

    /// `...` and words around it (`...resolved...`): something left out.
    fn ellipsis(&mut self) -> bool {
        if self.peek() != b'.' {
            return false;
        }
        while self.at < self.text.len() && (self.text[self.at] == b'.' || self.text[self.at].is_ascii_alphabetic()) {
            self.at += 1;
        }
        true
    }

    fn value(&mut self) -> Pattern {
        if self.ellipsis() {
            return Pattern::Any;
        }
        match self.peek() {
            b'{' => self.object(),
            b'[' => self.array(),
            b'"' => match self.string() {
                text if text == "..." => Pattern::Any,
                text => Pattern::Text(text),
            },
            b'-' | b'0'..=b'9' => {
                let start = self.at;
                while self.at < self.text.len() && b"+-.eE0123456789".contains(&self.text[self.at]) {
                    self.at += 1;
                }
                Pattern::Number(String::from_utf8_lossy(&self.text[start..self.at]).into_owned())
            }
            _ => {
                let literal =
                    ["true", "false", "null"].into_iter().find(|w| self.text[self.at..].starts_with(w.as_bytes()));
                let literal = literal.unwrap_or_else(|| panic!("shown output, at {}: not JSON", self.at));
                self.at += literal.len();
                Pattern::Literal(serde_json::from_str(literal).unwrap())
            }
        }
    }

    fn string(&mut self) -> String {
        self.expect(b'"');
        let start = self.at;
        while self.text[self.at] != b'"' {
            self.at += if self.text[self.at] == b'\\' { 2 } else { 1 };
        }
        self.at += 1;
        serde_json::from_slice(&self.text[start - 1..self.at]).expect("a JSON string")
    }

    fn object(&mut self) -> Pattern {
        self.expect(b'{');
        let mut members = Vec::new();
        while self.peek() != b'}' {
            if !self.ellipsis() {
                let key = self.string();
                self.expect(b':');
                members.push((key, self.value()));
            }
            if self.peek() == b',' {
                self.at += 1;
            }
        }
        self.expect(b'}');
        Pattern::Object(members)
    }

    fn array(&mut self) -> Pattern {
        self.expect(b'[');
        let (mut items, mut more) = (Vec::new(), false);
        while self.peek() != b']' {
            if self.ellipsis() {
                more = true;
            } else {
                items.push(self.value());
            }
            if self.peek() == b',' {
                self.at += 1;
            }
        }
        self.expect(b']');
        Pattern::Array { items, more }
    }
}
