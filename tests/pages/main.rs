//! The dashboard in a real headless Chromium (driven through chromedriver by fantoccini),
//! against the real server with real jobs: every page loads without console errors and holds
//! the pictures it should; a progress bar on `/` moves while a job runs; a protected server's
//! pages ask for the token and work once it is given.
//!
//! Needs Debian's `chromium` and `chromium-driver`. Without them the tests print that they were
//! skipped, unless PEGQ_REQUIRE_BROWSER=1 (set by `.ci/run`) makes that a failure.
//! PEGQ_SCREENSHOTS=DIR saves a screenshot of each page there (how docs/img/ is made).

#[path = "../common/mod.rs"]
mod common;
mod games;
mod jobs;
mod origins;
mod pictures;

use std::net::TcpListener;
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{client, exchange, get, post, uploaded, wait_finished, ServerProcess};
use fantoccini::wd::WebDriverCompatibleCommand;
use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::{json, Value};

const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
const CHROMIUM: &str = "/usr/bin/chromium";

/// A chromedriver process and a browser session on it.
struct Browser {
    driver: Child,
    client: Client,
    /// The browser's profile, removed with it.
    _profile: tempfile::TempDir,
}

impl Drop for Browser {
    /// chromedriver leads a process group of its own holding the Chromium it started: the whole
    /// group goes, so no browser outlives its test (killing chromedriver alone orphaned them).
    fn drop(&mut self) {
        // SAFETY: kill(2) of a process group this test started; no memory is touched.
        unsafe {
            libc::kill(-(self.driver.id() as i32), libc::SIGKILL);
        }
        let _ = self.driver.wait();
    }
}

/// The browser's console since the last call (chromedriver's log endpoint).
#[derive(Debug)]
struct ConsoleLog;

impl WebDriverCompatibleCommand for ConsoleLog {
    fn endpoint(&self, base: &url::Url, session: Option<&str>) -> Result<url::Url, url::ParseError> {
        base.join(&format!("session/{}/se/log", session.unwrap_or_default()))
    }

    fn method_and_body(&self, _: &url::Url) -> (http::Method, Option<String>) {
        (http::Method::POST, Some(json!({"type": "browser"}).to_string()))
    }
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

impl Browser {
    /// Start chromedriver and a headless Chromium, or None (with a notice) where they are not
    /// installed and not required.
    async fn start() -> Option<Browser> {
        if !std::path::Path::new(CHROMEDRIVER).exists() || !std::path::Path::new(CHROMIUM).exists() {
            assert!(
                std::env::var("PEGQ_REQUIRE_BROWSER").as_deref() != Ok("1"),
                "PEGQ_REQUIRE_BROWSER=1 but {CHROMEDRIVER} or {CHROMIUM} is missing (apt-get install chromium chromium-driver)"
            );
            eprintln!(
                "SKIPPED: browser tests need {CHROMIUM} and {CHROMEDRIVER} (apt-get install chromium chromium-driver)"
            );
            return None;
        }
        let port = free_port();
        let driver = Command::new(CHROMEDRIVER)
            .process_group(0)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromedriver starts");
        let profile = tempfile::tempdir().unwrap();
        let capabilities = json!({
            "goog:chromeOptions": {
                "binary": CHROMIUM,
                // This machine's network is closed: no background connections, no first-run.
                "args": [
                    "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-quic",
                    "--no-first-run", "--disable-background-networking", "--disable-component-update",
                    "--disable-sync", "--window-size=1280,1000",
                    format!("--user-data-dir={}", profile.path().display()),
                ],
            },
            "goog:loggingPrefs": {"browser": "ALL"},
        });
        let Value::Object(capabilities) = capabilities else { unreachable!() };
        let deadline = Instant::now() + Duration::from_secs(30);
        let client = loop {
            let connector = hyper_util::client::legacy::connect::HttpConnector::new();
            match ClientBuilder::new(connector)
                .capabilities(capabilities.clone())
                .connect(&format!("http://127.0.0.1:{port}"))
                .await
            {
                Ok(client) => break client,
                Err(e) if Instant::now() < deadline => {
                    let _ = e;
                    tokio::time::sleep(Duration::from_millis(200)).await;
                }
                Err(e) => panic!("no browser session from chromedriver: {e}"),
            }
        };
        Some(Browser { driver, client, _profile: profile })
    }

    /// Errors the console received since the last call (JavaScript errors, refused
    /// resources, Content-Security-Policy violations).
    async fn console_errors(&self) -> Vec<String> {
        let log = self.client.issue_cmd(ConsoleLog).await.expect("the browser log");
        log.as_array()
            .expect("a list of log entries")
            .iter()
            .filter(|e| e["level"] == "SEVERE")
            .map(|e| e["message"].as_str().unwrap_or_default().to_string())
            .collect()
    }

    /// Open a page, wait for it to load, and check the console stayed clean.
    async fn visit(&self, url: &str) {
        self.client.goto(url).await.unwrap_or_else(|e| panic!("{url}: {e}"));
        self.client.wait().for_element(Locator::Css("main")).await.expect("the page has its main element");
        // live.js opens its event stream after load, on a page with live progress: an error
        // from it shows once the stream has opened (or failed), which the page marks.
        let live = self.eval("document.querySelector('[data-job], [data-live-jobs]') !== null").await;
        if live == Value::Bool(true) {
            let deadline = Instant::now() + Duration::from_secs(10);
            loop {
                let state = self.eval("document.documentElement.dataset.live || ''").await;
                if state == "open" {
                    break;
                }
                assert!(state != "closed", "{url}: the event stream closed");
                assert!(Instant::now() < deadline, "{url}: the event stream did not open ({state})");
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        }
        let errors = self.console_errors().await;
        assert!(errors.is_empty(), "{url}: console errors {errors:#?}");
    }

    /// Evaluate a JavaScript expression in the page.
    async fn eval(&self, expression: &str) -> Value {
        self.client.execute(&format!("return {expression};"), Vec::new()).await.expect("the script runs")
    }

    async fn count(&self, selector: &str) -> usize {
        let selector = serde_json::to_string(selector).unwrap();
        self.eval(&format!("document.querySelectorAll({selector}).length")).await.as_u64().unwrap() as usize
    }

    async fn screenshot(&self, name: &str) {
        if let Ok(dir) = std::env::var("PEGQ_SCREENSHOTS") {
            let png = self.client.screenshot().await.expect("a screenshot");
            std::fs::write(std::path::Path::new(&dir).join(format!("{name}.png")), png).unwrap();
        }
    }
}

/// Submit a job and wait for it to succeed.
async fn finished_job(c: &reqwest::Client, s: &ServerProcess, kind: &str, params: Value) -> Value {
    let (status, job) = post(c, s.url("/v1/jobs"), &json!({"kind": kind, "params": params})).await;
    assert_eq!(status, 202, "{job}");
    let job = wait_finished(c, s, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    job
}

/// Rows (after the header) of the CSV the page's download link `selector` leads to, as the
/// browser fetches it.
async fn download_rows(browser: &Browser, selector: &str) -> u64 {
    let selector = serde_json::to_string(selector).unwrap();
    let lines = browser
        .eval(&format!(
            "fetch(document.querySelector({selector}).href).then(r => r.text()).then(t => t.trim().split('\\n').length)"
        ))
        .await;
    lines.as_u64().unwrap_or_else(|| panic!("no download at {selector}: {lines}")) - 1
}

/// The polylines inside `scope` stroked with `color` at `width` (the trajectory's paths).
fn stroked(color: &str, width: u32, scope: &str) -> String {
    format!("{scope} polyline[stroke='{color}'][stroke-width='{width}']")
}
