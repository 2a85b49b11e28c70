//! The dashboard in a real headless Chromium (driven through chromedriver by fantoccini),
//! against the real server with real jobs: every page loads without console errors and holds
//! the pictures it should; a progress bar on `/` moves while a job runs; a protected server's
//! pages ask for the token and work once it is given.
//!
//! Needs Debian's `chromium` and `chromium-driver`. Without them the tests print that they were
//! skipped, unless PEGQ_REQUIRE_BROWSER=1 (set by `.ci/run`) makes that a failure.
//! PEGQ_SCREENSHOTS=DIR saves a screenshot of each page there (how docs/img/ is made).

mod common;

use std::net::TcpListener;
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{client, get, post, uploaded, wait_finished, ServerProcess};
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
        // live.js opens its event stream after load: give an error from it time to show.
        tokio::time::sleep(Duration::from_millis(300)).await;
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_page_renders_its_jobs_without_console_errors() {
    let Some(browser) = Browser::start().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--name", "dashboard", "--workers", "2"], &[]);
    let c = client();

    let train = finished_job(&c, &s, "train", json!({"episodes": 300, "seed": 3})).await;
    let weights_id = train["result"]["weights_id"].as_i64().unwrap();
    let methods = ["m1", "m2", "m3", "seek"];
    let eval = finished_job(
        &c,
        &s,
        "evaluate",
        json!({"methods": methods, "weights_id": weights_id, "pursuers": 3, "episodes": 120, "seed": 4}),
    )
    .await;
    let evaluation_id = eval["result"]["evaluation_id"].as_i64().unwrap();
    let study = finished_job(
        &c,
        &s,
        "study",
        json!({"name": "pages", "methods": ["m2", "seek"], "episodes": 60,
               "vary": {"pursuers": [2, 3], "evader_speed": [0.8, 1.2]}}),
    )
    .await;
    let study_id = study["result"]["study_id"].as_i64().unwrap();

    // The jobs, newest first, each linking to its result.
    browser.visit(&s.url("/")).await;
    assert_eq!(browser.count("table.jobs tbody tr").await, 3);
    for href in [
        format!("/ui/weights/{weights_id}"),
        format!("/ui/evaluations/{evaluation_id}"),
        format!("/ui/studies/{study_id}"),
    ] {
        assert_eq!(browser.count(&format!("table.jobs a[href='{href}']")).await, 1, "a link to {href}");
    }
    let first_row =
        browser.eval("document.querySelector('table.jobs tbody tr td:nth-child(2)').textContent.trim()").await;
    assert_eq!(first_row, json!(study["id"].to_string()));
    assert_eq!(browser.count("progress[data-job-bar]").await, 3);
    // The live workers: this server, with what it did, as GET /v1/workers lists it.
    let (_, list) = get(&c, s.url("/v1/workers")).await;
    let w = &list["workers"][0];
    let cells = browser
        .eval("Array.from(document.querySelectorAll('table.workers tbody tr td')).slice(0, 7).map(td => td.textContent.trim())")
        .await;
    let stored = w["episodes_stored"].to_string();
    assert_eq!(cells, json!(["dashboard", w["host"], "2", "0", "0", "3", stored]), "{list}");
    browser.screenshot("jobs").await;
    // Filters narrow the list.
    browser.visit(&s.url("/?kind=train&status=succeeded")).await;
    assert_eq!(browser.count("table.jobs tbody tr").await, 1);

    // The evaluation: a bar per method and outcome whose height is its rate, and episodes.
    browser.visit(&s.url(&format!("/ui/evaluations/{evaluation_id}"))).await;
    let (_, e) = get(&c, s.url(&format!("/v1/evaluations/{evaluation_id}"))).await;
    let fills = ["#252525", "#888888", "#DADADA"];
    let heights = browser
        .eval(&format!(
            "Array.from(document.querySelectorAll('#rates svg rect')).filter(r => {fills:?}.includes(r.getAttribute('fill')))
                .map(r => Number(r.getAttribute('height')))"
        ))
        .await;
    let heights: Vec<f64> = heights.as_array().unwrap().iter().map(|h| h.as_f64().unwrap()).collect();
    assert!(heights.len() >= 3 * methods.len(), "a bar per method and outcome, then the legend: {heights:?}");
    let full: f64 = heights[..3].iter().sum();
    let mut labels: Vec<&str> = methods.to_vec();
    labels.sort_by_key(|m| *m); // bars follow the methods' order: m1, m2, m3, seek
    for (k, method) in labels.iter().enumerate() {
        for (j, outcome) in ["captured", "reached", "timeout"].iter().enumerate() {
            let rate = e["methods"][method][outcome]["rate"].as_f64().unwrap();
            assert!((heights[3 * k + j] - rate * full).abs() <= 1.5, "{method} {outcome}");
        }
    }
    assert_eq!(browser.count("table.rates tbody tr").await, methods.len());
    // M-1's weights are described in a line, not listed number by number.
    let weights = browser
        .eval("Array.from(document.querySelectorAll('.setting div')).filter(d => d.querySelector('.k').textContent === 'weights').map(d => d.querySelector('.v').textContent)")
        .await;
    assert!(weights[0].as_str().is_some_and(|w| w.starts_with("linear [") && !w.contains('{')), "{weights}");
    // Each method keyed in the colour its lines have in every picture.
    let swatches = browser
        .eval("Array.from(document.querySelectorAll('table.rates .swatch rect')).map(r => r.getAttribute('fill'))")
        .await;
    assert_eq!(swatches, json!(["#2166AC", "#B2182B", "#1B7837", "#404040"]), "M-1, M-2, M-3, seek");
    assert_eq!(browser.count("table.episodes tbody tr").await, 50, "the first page of episodes");
    assert!(browser.count("a[href*='/episodes/0?method=m1']").await >= 1);
    // Every game in one download: the link's CSV has a row per game.
    assert_eq!(download_rows(&browser, "a[download][href$='/episodes.csv']").await, 120);
    browser.screenshot("evaluation").await;
    prints_render_in_chromium(&browser, &s, 1).await;
    // Filtered by method and outcome: only those rows.
    browser.visit(&s.url(&format!("/ui/evaluations/{evaluation_id}?method=m2&outcome=captured"))).await;
    let outcomes = browser
        .eval("Array.from(document.querySelectorAll('table.episodes tbody tr')).map(r => r.children[1].textContent + ' ' + r.children[2].textContent)")
        .await;
    let captured_m2 = e["methods"]["m2"]["captured"]["count"].as_u64().unwrap() as usize;
    assert_eq!(outcomes.as_array().unwrap().len(), captured_m2.min(50));
    assert!(outcomes.as_array().unwrap().iter().all(|o| o == "m2 captured"), "{outcomes}");

    // One game, every method side by side: one path per player per panel, capture disks, the
    // active pursuer marked.
    browser.visit(&s.url(&format!("/ui/evaluations/{evaluation_id}/episodes/5"))).await;
    let panels = methods.len();
    assert_eq!(browser.count(&stroked("#B2182B", 1, "#trajectory")).await, 3 * panels, "three pursuers a panel");
    assert_eq!(browser.count(&stroked("#4DAF4A", 3, "#trajectory")).await, panels, "one evader a panel");
    assert!(browser.count(&stroked("#B2182B", 3, "#trajectory")).await >= panels, "the active pursuer's path");
    assert!(browser.count("#trajectory circle").await >= panels * 3 * 2, "capture disks");
    assert_eq!(browser.count("table.plays tbody tr").await, panels);
    browser.screenshot("episode").await;
    prints_render_in_chromium(&browser, &s, panels).await;
    browser.visit(&s.url(&format!("/ui/evaluations/{evaluation_id}/episodes/5?method=m1"))).await;
    assert_eq!(browser.count(&stroked("#4DAF4A", 3, "#trajectory")).await, 1);
    assert_eq!(browser.count("a[aria-current='page']").await, 1);

    // The training curves: return, outcome shares, four weights, |delta w|, alpha and beta.
    browser.visit(&s.url(&format!("/ui/weights/{weights_id}"))).await;
    let texts =
        browser.eval("Array.from(document.querySelectorAll('#curve svg text')).map(t => t.textContent.trim())").await;
    for label in ["w1", "w2", "w3", "w4", "|delta w|", "step size alpha", "exploration beta", "captured", "reached"] {
        assert!(texts.as_array().unwrap().iter().any(|t| t == label), "{label} in {texts}");
    }
    let (_, weights) = get(&c, s.url(&format!("/v1/weights/{weights_id}"))).await;
    assert_eq!(download_rows(&browser, "a[download][href$='/log.csv']").await, weights["episodes"].as_u64().unwrap());
    browser.screenshot("weights").await;

    // The study: a plot per varied parameter, a heatmap cell per pair of values and method,
    // the cells and their paired tests.
    browser.visit(&s.url(&format!("/ui/studies/{study_id}"))).await;
    assert_eq!(browser.count("figure.study-plot").await, 2);
    let heat_cells = browser
        .eval("Array.from(document.querySelectorAll('figure.heatmap svg text')).filter(t => /\\.[0-9]%$/.test(t.textContent.trim())).length")
        .await;
    assert_eq!(heat_cells, json!(2 * 2 * 2), "2 x 2 values x 2 methods");
    assert_eq!(browser.count("table.cells tbody tr").await, 4);
    assert_eq!(browser.count("table.paired tbody tr").await, 4 * 2, "M-2 against seek, captured and reached");
    assert_eq!(download_rows(&browser, "a[download][href$='/cells.csv']").await, 4 * 2, "a row per cell and method");
    // The paired tests: p-values in plain notation with a Holm-adjusted column over the study's
    // tests, filtered by pair and outcome.
    let headers =
        browser.eval("Array.from(document.querySelectorAll('table.paired thead th')).map(t => t.textContent)").await;
    assert!(headers.as_array().unwrap().iter().any(|h| h == "Holm p"), "{headers}");
    let p_texts = browser
        .eval("Array.from(document.querySelectorAll('table.paired tbody tr')).map(r => r.children[6].textContent)")
        .await;
    assert!(p_texts.as_array().unwrap().iter().all(|p| !p.as_str().unwrap().contains('e')), "plain: {p_texts}");
    let pair = browser.eval("document.querySelector('select[name=pair] option:nth-child(2)').value").await;
    let pair = pair.as_str().unwrap().to_string();
    let query = format!(
        "pair={}&test_outcome=captured",
        url::form_urlencoded::byte_serialize(pair.as_bytes()).collect::<String>()
    );
    browser.visit(&s.url(&format!("/ui/studies/{study_id}?{query}"))).await;
    let rows = browser
        .eval("Array.from(document.querySelectorAll('table.paired tbody tr')).map(r => r.children[1].textContent + ' vs ' + r.children[2].textContent + ' ' + r.children[3].textContent)")
        .await;
    assert_eq!(rows.as_array().unwrap().len(), 4, "one test a cell: {rows}");
    assert!(rows.as_array().unwrap().iter().all(|r| r == &json!(format!("{pair} captured"))), "{rows}");
    let (_, api) = get(&c, s.url(&format!("/v1/studies/{study_id}"))).await;
    let holm: Vec<f64> = api["cells"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|cell| cell["paired"].as_array().unwrap().iter().map(|t| t["p_holm"].as_f64().unwrap()))
        .collect();
    assert_eq!(holm.len(), 8, "every test has its Holm-adjusted p-value");

    // The console check can fail: a page answered 404 is an error in the browser's console.
    browser.client.goto(&s.url("/ui/evaluations/999")).await.unwrap();
    let errors = browser.console_errors().await;
    assert!(errors.iter().any(|e| e.contains("404")), "{errors:?}");

    // Unknown things are pages too, with the API's status.
    let r = c.get(s.url("/ui/evaluations/999")).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 404);
    assert!(r.headers()["content-type"].to_str().unwrap().starts_with("text/html"));
    assert!(r.headers()["content-security-policy"].to_str().unwrap().contains("default-src 'none'"));
    browser.client.clone().close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_api_only_server_says_no_worker_runs_its_jobs() {
    let Some(browser) = Browser::start().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--api-only"], &[]);
    let c = client();
    let (status, _) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"episodes": 10}})).await;
    assert_eq!(status, 202);
    browser.visit(&s.url("/")).await;
    assert_eq!(browser.count("table.jobs tbody tr").await, 1);
    assert_eq!(browser.count("table.workers").await, 0);
    let said = browser.eval("document.querySelector('h2 + p.empty').textContent").await;
    assert!(said.as_str().unwrap().starts_with("No live workers"), "{said}");
    browser.client.clone().close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_progress_bar_moves_while_its_job_runs() {
    let Some(browser) = Browser::start().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--workers", "1"], &[]);
    let c = client();
    let (_, job) = post(
        &c,
        s.url("/v1/jobs"),
        &json!({"kind": "evaluate", "params": {"methods": ["m2"], "pursuers": 10, "episodes": 1_000_000}}),
    )
    .await;
    let id = job["id"].as_i64().unwrap();
    browser.visit(&s.url("/")).await;
    // A mark that a reload would wipe: the bar must move by the live events, not by reloads.
    browser.eval("(window.notReloaded = true)").await;
    let bar = format!("Number(document.querySelector('progress[data-job-bar=\"{id}\"]').value)");
    let first = browser.eval(&bar).await.as_f64().unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut moves = Vec::new();
    while moves.len() < 2 {
        assert!(Instant::now() < deadline, "the bar stayed at {first} (moves: {moves:?})");
        tokio::time::sleep(Duration::from_millis(250)).await;
        let now = browser.eval(&bar).await.as_f64().unwrap();
        if now > moves.last().copied().unwrap_or(first) {
            moves.push(now);
        }
    }
    assert_eq!(browser.eval("window.notReloaded === true").await, json!(true));
    let count = browser.eval(&format!("document.querySelector('[data-job-count=\"{id}\"]').textContent")).await;
    assert!(count.as_str().unwrap().ends_with("/ 1000000"), "{count}");
    assert!(browser.console_errors().await.is_empty());

    // Cancelled, the status shows it without a reload.
    let (status, _) = post(&c, s.url(&format!("/v1/jobs/{id}/cancel")), &json!({})).await;
    assert_eq!(status, 202);
    let status_text = format!("document.querySelector('[data-job-status=\"{id}\"]').textContent");
    let deadline = Instant::now() + Duration::from_secs(30);
    while browser.eval(&status_text).await != json!("cancelled") {
        assert!(Instant::now() < deadline, "the status never showed the cancel");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    browser.client.clone().close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn protected_pages_ask_for_the_token_and_cookies_never_write() {
    let Some(browser) = Browser::start().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let env = [("PEGQ_API_TOKEN", "write-secret"), ("PEGQ_READ_TOKEN", "read-secret")];
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &env);

    browser.visit(&s.url("/?kind=train")).await;
    let here = browser.client.current_url().await.unwrap();
    assert_eq!(here.path(), "/ui/login", "a page without the token asks for it");
    // A wrong token is refused on the form's page.
    browser.client.find(Locator::Css("input[name=token]")).await.unwrap().send_keys("guess").await.unwrap();
    browser.client.find(Locator::Css("form.login button")).await.unwrap().click().await.unwrap();
    browser.client.wait().for_element(Locator::Css("p.error")).await.unwrap();
    // The chromedriver log shows the 401 of the refused form as an error; that one is expected.
    let _ = browser.console_errors().await;
    browser.client.find(Locator::Css("input[name=token]")).await.unwrap().send_keys("read-secret").await.unwrap();
    browser.client.find(Locator::Css("form.login button")).await.unwrap().click().await.unwrap();
    browser.client.wait().for_element(Locator::Css("form.filters")).await.unwrap();
    let here = browser.client.current_url().await.unwrap();
    assert_eq!((here.path(), here.query()), ("/", Some("kind=train")), "back where the browser was going");
    assert!(browser.console_errors().await.is_empty(), "the live events are authorized by the cookie too");

    // The cookie reads, but never writes: a page of another site cannot submit through it.
    let cookies = browser.client.get_all_cookies().await.unwrap();
    let cookie = cookies.iter().find(|c| c.name() == "pegq_session").expect("the session cookie");
    assert_eq!(cookie.http_only(), Some(true));
    assert!(!cookie.value().contains("write-secret") && !cookie.value().contains("read-secret"));
    let header = format!("pegq_session={}", cookie.value());
    let c = client();
    let r = c.get(s.url("/v1/jobs")).header("cookie", &header).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 200);
    let r = c
        .post(s.url("/v1/jobs"))
        .header("cookie", &header)
        .json(&json!({"kind": "train", "params": {"episodes": 10}}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 401);
    // The API itself still answers JSON 401 without a token, and no redirect.
    let r = c.get(s.url("/v1/jobs")).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 401);

    // The page's cancel button writes only with the API token, which it asks for (the read
    // cookie it has is refused), then uses.
    let r = c
        .post(s.url("/v1/jobs"))
        .bearer_auth("write-secret")
        .json(&json!({"kind": "evaluate", "params": {"methods": ["m2"], "pursuers": 10, "episodes": 1_000_000}}))
        .send()
        .await
        .unwrap();
    let id = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    browser.visit(&s.url("/")).await;
    browser.eval(&format!("document.querySelector('button[data-cancel=\"{id}\"]').click()")).await;
    let field = browser.client.wait().for_element(Locator::Css("form.token input[name=api_token]")).await.unwrap();
    let _ = browser.console_errors().await; // the refused (403) write is logged by the browser
    let job_status = || async {
        let r = c.get(s.url(&format!("/v1/jobs/{id}"))).bearer_auth("read-secret").send().await.unwrap();
        r.json::<Value>().await.unwrap()["status"].as_str().unwrap().to_string()
    };
    assert_ne!(job_status().await, "cancelled", "nothing is cancelled before the token is given");
    field.send_keys("write-secret").await.unwrap();
    browser.client.find(Locator::Css("form.token button")).await.unwrap().click().await.unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    while job_status().await != "cancelled" {
        assert!(Instant::now() < deadline, "the cancel with the token did not land");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    browser.client.clone().close().await.unwrap();
}

/// A page of another origin (`localhost` against the server's `127.0.0.1`) that tries what a
/// hostile site would: a `no-cors` fetch with a text/plain JSON body, a plain form post, and a
/// cancel, all against a server without a token.
fn attacker_page(target: &str, running: i64) -> String {
    format!(
        r#"<!doctype html><html><body><main>
<form id="f" method="post" action="{target}/v1/jobs" enctype="text/plain" target="sink">
<input name='{{"kind":"train","params":{{"episodes":10,"ignore":"' value='"}}}}'></form>
<iframe name="sink"></iframe>
<script>
fetch("{target}/v1/jobs", {{method: "POST", mode: "no-cors", headers: {{"Content-Type": "text/plain"}},
  body: JSON.stringify({{kind: "train", params: {{episodes: 10}}}})}});
fetch("{target}/v1/jobs/{running}/cancel", {{method: "POST", mode: "no-cors"}});
document.getElementById("f").submit();
</script></main></body></html>"#
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_page_of_another_origin_cannot_submit_or_cancel() {
    let Some(browser) = Browser::start().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--max-concurrent-jobs", "1"], &[]);
    let c = client();
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"episodes": 3000000}})).await;
    let running = job["id"].as_i64().unwrap();

    // The hostile site, served on another origin of this machine.
    let page = attacker_page(&s.base, running);
    let app = axum::Router::new().route("/", axum::routing::get(move || async move { axum::response::Html(page) }));
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    tokio::spawn(async move { axum::serve(listener, app).await });
    browser.client.goto(&format!("http://localhost:{port}/")).await.unwrap();
    browser.client.wait().for_element(Locator::Css("main")).await.unwrap();
    // The three hostile writes arrived, and were refused: wait for them in the server's count.
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    loop {
        let text = c.get(s.url("/metrics")).send().await.unwrap().text().await.unwrap();
        let refused = common::metric(&text, "pegq_http_requests_total{method=\"POST\",status=\"403\"}").unwrap_or(0.0);
        if refused >= 3.0 {
            break;
        }
        assert!(std::time::Instant::now() < deadline, "the hostile page's writes never arrived: {text}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }

    let (_, jobs) = get(&c, s.url("/v1/jobs")).await;
    assert_eq!(jobs["jobs"].as_array().unwrap().len(), 1, "another site submitted a job: {jobs}");
    let (_, job) = get(&c, s.url(&format!("/v1/jobs/{running}"))).await;
    assert_eq!(job["status"], "running", "another site cancelled a job: {job}");
    post(&c, s.url(&format!("/v1/jobs/{running}/cancel")), &json!({})).await;
    browser.client.clone().close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn signing_in_never_leads_to_another_origin() {
    let Some(browser) = Browser::start().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let env = [("PEGQ_API_TOKEN", "write-secret")];
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &env);
    let server = url::Url::parse(&s.base).unwrap();
    for next in ["/%09/evil.example/", "/%0A/evil.example/", "//evil.example/", "/%5Cevil.example/"] {
        browser.client.goto(&s.url(&format!("/ui/login?next={next}"))).await.unwrap();
        let token = browser.client.wait().for_element(Locator::Css("input[name=token]")).await.unwrap();
        token.send_keys("write-secret").await.unwrap();
        browser.client.find(Locator::Css("form.login button")).await.unwrap().click().await.unwrap();
        browser.client.wait().for_element(Locator::Css("form.filters")).await.unwrap();
        let here = browser.client.current_url().await.unwrap();
        assert_eq!((here.host_str(), here.port()), (server.host_str(), server.port()), "next={next} led to {here}");
        assert_eq!(here.path(), "/", "next={next}");
    }
    browser.client.clone().close().await.unwrap();
}

/// Submit a job under a name.
async fn named_job(c: &reqwest::Client, s: &ServerProcess, kind: &str, name: &str, params: Value) -> Value {
    let (status, job) = post(c, s.url("/v1/jobs"), &json!({"kind": kind, "name": name, "params": params})).await;
    assert_eq!(status, 202, "{job}");
    job
}

/// Click the job list's heading that starts with `heading`.
async fn sort_by(browser: &Browser, heading: &str) {
    browser
        .eval(&format!(
            "Array.from(document.querySelectorAll('table.jobs th')).find(h => h.textContent.trim().startsWith('{heading}')).click()"
        ))
        .await;
}

/// The texts of a table column (0-based) of the job list, top to bottom.
async fn job_column(browser: &Browser, column: usize) -> Vec<String> {
    let texts = browser
        .eval(&format!(
            "Array.from(document.querySelectorAll('table.jobs tbody tr')).map(r => r.children[{column}].textContent.trim())"
        ))
        .await;
    texts.as_array().unwrap().iter().map(|t| t.as_str().unwrap().to_string()).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_job_list_names_searches_sorts_compares_cancels_and_reruns() {
    let Some(browser) = Browser::start().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--workers", "1"], &[]);
    let c = client();
    let a = named_job(&c, &s, "train", "baseline linear", json!({"episodes": 300, "seed": 1})).await;
    let b = named_job(&c, &s, "train", "seed two", json!({"episodes": 300, "seed": 2})).await;
    let (a, b) = (
        wait_finished(&c, &s, a["id"].as_i64().unwrap()).await,
        wait_finished(&c, &s, b["id"].as_i64().unwrap()).await,
    );
    let e1 = named_job(
        &c,
        &s,
        "evaluate",
        "three pursuers",
        json!({"methods": ["m2", "m3"], "pursuers": 3, "episodes": 200}),
    )
    .await;
    let e2 = named_job(
        &c,
        &s,
        "evaluate",
        "four pursuers",
        json!({"methods": ["m2", "m3"], "pursuers": 4, "episodes": 200}),
    )
    .await;
    wait_finished(&c, &s, e1["id"].as_i64().unwrap()).await;
    wait_finished(&c, &s, e2["id"].as_i64().unwrap()).await;

    // Names, parameters as columns, and how long each took.
    browser.visit(&s.url("/")).await;
    assert_eq!(job_column(&browser, 2).await, ["four pursuers", "three pursuers", "seed two", "baseline linear"]);
    assert_eq!(job_column(&browser, 4).await, ["4", "3", "3", "3"], "N");
    assert_eq!(job_column(&browser, 7).await, ["0", "0", "2", "1"], "seed");
    assert!(job_column(&browser, 10).await.iter().all(|d| d.ends_with(" s")), "durations");
    // Sorted by a click on a heading, reversed by another.
    sort_by(&browser, "Job").await;
    let ids: Vec<String> = job_column(&browser, 1).await;
    assert_eq!(ids, [&a["id"], &b["id"], &e1["id"], &e2["id"]].map(|v| v.to_string()));
    sort_by(&browser, "Name").await;
    sort_by(&browser, "Name").await;
    assert_eq!(job_column(&browser, 2).await, ["three pursuers", "seed two", "four pursuers", "baseline linear"]);
    // Searched by name.
    browser.visit(&s.url("/?name=PURSUERS")).await;
    assert_eq!(job_column(&browser, 2).await, ["four pursuers", "three pursuers"]);

    // Ticked trainings compare: their curves overlaid and their differing parameters first.
    browser.visit(&s.url("/")).await;
    let (wa, wb) = (a["result"]["weights_id"].as_i64().unwrap(), b["result"]["weights_id"].as_i64().unwrap());
    for w in [wa, wb] {
        browser
            .eval(&format!("document.querySelector('input[data-compare-kind=weights][value=\"{w}\"]').click()"))
            .await;
    }
    browser.eval("document.querySelector('button[data-compare=weights]').click()").await;
    browser.client.wait().for_element(Locator::Css("figure.compare-curves")).await.unwrap();
    let here = browser.client.current_url().await.unwrap();
    assert_eq!(here.path(), "/ui/compare");
    let listed: Vec<i64> =
        here.query().unwrap().trim_start_matches("weights=").split(',').map(|v| v.parse().unwrap()).collect();
    assert_eq!(listed.iter().collect::<std::collections::BTreeSet<_>>(), [wa, wb].iter().collect());
    assert!(browser.console_errors().await.is_empty());
    let differing = browser.eval("Array.from(document.querySelectorAll('table.training-params tr.differs td:first-child')).map(t => t.textContent)").await;
    assert_eq!(differing, json!(["seed"]), "only the seed differs");
    let legend = browser.eval("Array.from(document.querySelectorAll('figure.compare-curves svg text')).map(t => t.textContent.trim()).filter(t => t.startsWith('weights '))").await;
    assert_eq!(legend.as_array().unwrap().len(), 2, "{legend}");
    // Runs that differ only in seed are also drawn as one learner over its seeds.
    let bands =
        browser.eval("document.querySelectorAll('figure.seed-bands svg polygon[fill=\"#0072B2\"]').length").await;
    assert_eq!(bands, json!(2), "a band on the return and the captured panels");
    let seeds = browser
        .eval("Array.from(document.querySelectorAll('figure.seed-bands svg text')).map(t => t.textContent.trim())")
        .await;
    assert!(seeds.as_array().unwrap().iter().any(|t| t == "2 seeds, min-max"), "{seeds}");
    browser.screenshot("compare").await;
    // Evaluations side by side: a rate row per evaluation and method, the pursuers differing.
    let (x1, x2) = (e1["result"]["evaluation_id"].as_i64().unwrap(), e2["result"]["evaluation_id"].as_i64().unwrap());
    browser.visit(&s.url(&format!("/ui/compare?evaluations={x1},{x2}"))).await;
    assert_eq!(browser.count("table.compare-rate-table tbody tr").await, 4);
    let differing = browser.eval("Array.from(document.querySelectorAll('table.evaluation-params tr.differs td:first-child')).map(t => t.textContent)").await;
    assert_eq!(differing, json!(["pursuers"]));
    let r = c.get(s.url("/ui/compare?weights=1,2,3,4,5,6,7,8,9")).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 422, "at most eight runs");
    // A run named twice is refused, not shown twice.
    let r = c.get(s.url(&format!("/ui/compare?evaluations={x1},{x2},{x1}"))).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 422, "a run named twice");
    let page = r.text().await.unwrap();
    assert!(page.contains(&format!("{x1} is listed more than once")), "{page}");

    // A running job has a cancel button; pressing it cancels it (no token on this server).
    let long =
        named_job(&c, &s, "evaluate", "long", json!({"methods": ["m2"], "pursuers": 10, "episodes": 1_000_000})).await;
    let long_id = long["id"].as_i64().unwrap();
    browser.visit(&s.url("/")).await;
    browser.eval(&format!("document.querySelector('button[data-cancel=\"{long_id}\"]').click()")).await;
    let cancelled = wait_finished(&c, &s, long_id).await;
    assert_eq!(cancelled["status"], "cancelled");

    // Rerun with changes: the form holds the parameters as submitted; a change makes a new job.
    browser.visit(&s.url(&format!("/ui/jobs/{}/rerun", e1["id"]))).await;
    let params: Value = serde_json::from_str(
        browser.eval("document.querySelector('form.rerun textarea').value").await.as_str().unwrap(),
    )
    .unwrap();
    assert_eq!(params, json!({"methods": ["m2", "m3"], "pursuers": 3, "episodes": 200}));
    assert_eq!(
        browser.eval("document.querySelector('form.rerun input[name=name]').value").await,
        json!("three pursuers")
    );
    browser
        .eval(r#"(() => { const t = document.querySelector('form.rerun textarea'); const p = JSON.parse(t.value); p.pursuers = 5; t.value = JSON.stringify(p); document.querySelector('form.rerun input[name=name]').value = 'five pursuers'; document.querySelector('form.rerun button').click(); return true; })()"#)
        .await;
    let deadline = Instant::now() + Duration::from_secs(30);
    while !browser.client.current_url().await.unwrap().path().starts_with("/ui/evaluations/") {
        assert!(Instant::now() < deadline, "the rerun did not lead to its evaluation");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let (_, jobs) = get(&c, s.url("/v1/jobs?name=five")).await;
    let rerun = &jobs["jobs"][0];
    assert_eq!((rerun["kind"].as_str(), rerun["params"]["pursuers"].as_u64()), (Some("evaluate"), Some(5)), "{jobs}");
    // A bad change is refused with the API's message on the page.
    browser.visit(&s.url(&format!("/ui/jobs/{}/rerun", e1["id"]))).await;
    browser
        .eval(r#"(() => { document.querySelector('form.rerun textarea').value = '{"episodes": 0}'; document.querySelector('form.rerun button').click(); return true; })()"#)
        .await;
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let said = browser.eval("document.querySelector('.action-error').textContent").await;
        if said.as_str().is_some_and(|t| t.contains("episodes")) {
            break;
        }
        assert!(Instant::now() < deadline, "no error shown: {said}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let _ = browser.console_errors().await; // the refused POST's 422 is logged by the browser
    browser.client.clone().close().await.unwrap();
}

/// The boxes (x0, y0, x1, y1, in page pixels) of what a figure's script selector finds.
async fn boxes(browser: &Browser, figure: &str, selector: &str) -> Vec<[f64; 4]> {
    let script = format!(
        "Array.from(document.querySelectorAll({})).map(e => {{ const r = e.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; }})",
        serde_json::to_string(&format!("{figure} {selector}")).unwrap()
    );
    let found = browser.eval(&script).await;
    found
        .as_array()
        .unwrap()
        .iter()
        .map(|b| {
            let v: Vec<f64> = b.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            [v[0], v[1], v[2], v[3]]
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_readme_study_renders_in_facets_with_method_colours_and_legends_beside_the_data() {
    let Some(browser) = Browser::start().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--workers", "2"], &[]);
    let c = client();
    // The README's study (three varied parameters, one of them categorical), on fewer games.
    let study = finished_job(
        &c,
        &s,
        "study",
        json!({"name": "readings", "episodes": 40, "seed": 7, "methods": ["m1", "m2", "m3", "seek"], "game": {"grid": 10},
               "vary": {"pursuers": [4, 5], "evader_speed": [0.9, 1.0], "pursuit": ["relay", "relay_intercept"]},
               "train": {"seeds": 1, "episodes": 200}}),
    )
    .await;
    let study_id = study["result"]["study_id"].as_i64().unwrap();
    browser.visit(&s.url(&format!("/ui/studies/{study_id}?pursuit=relay_intercept"))).await;
    // M-1 trained for each evader speed: a band per speed, labelled with it, apart in colour.
    let groups = browser
        .eval("Array.from(document.querySelectorAll('figure.training-bands svg text')).map(t => t.textContent.trim()).filter(t => t.startsWith('evader_speed'))")
        .await;
    assert_eq!(groups, json!(["evader_speed = 0.9", "evader_speed = 1"]));
    let fills = browser
        .eval("Array.from(new Set(Array.from(document.querySelectorAll('figure.training-bands svg polygon')).map(p => p.getAttribute('fill'))))")
        .await;
    assert_eq!(fills.as_array().unwrap().len(), 2, "{fills}");
    assert_eq!(browser.count("figure.study-plot").await, 3, "a plot per varied parameter");
    for param in ["evader_speed", "pursuers", "pursuit"] {
        let figure = format!("figure.study-plot[data-param='{param}']");
        let texts = browser
            .eval(&format!(
                "Array.from(document.querySelectorAll(\"{figure} svg text\")).map(t => t.textContent.trim())"
            ))
            .await;
        let texts: Vec<String> = texts.as_array().unwrap().iter().map(|t| t.as_str().unwrap().to_string()).collect();
        // Four facets: one per setting of the two other parameters.
        assert_eq!(texts.iter().filter(|t| t.contains(" = ") && t.contains(", ")).count(), 4, "{param}: {texts:?}");
        // Each method named once, in the legend.
        for m in ["m1", "m2", "m3", "seek"] {
            assert_eq!(texts.iter().filter(|t| *t == m).count(), 1, "{param}: {m} in {texts:?}");
        }
        match param {
            "pursuit" => {
                assert_eq!(texts.iter().filter(|t| *t == "relay").count(), 4, "category names as ticks");
                assert_eq!(texts.iter().filter(|t| *t == "relay_intercept").count(), 4);
            }
            "pursuers" => assert!(
                !texts.iter().any(|t| t.parse::<f64>().is_ok_and(|v| v.fract() != 0.0 && v > 3.0)),
                "integer ticks only: {texts:?}"
            ),
            _ => {}
        }
        // Every text at least 11 px as drawn, and the legend's box clear of every data line.
        let smallest =
            browser.eval(&format!("Math.min(...Array.from(document.querySelectorAll(\"{figure} svg text\")).map(t => parseFloat(getComputedStyle(t).fontSize)))")).await;
        assert!(smallest.as_f64().unwrap() >= 11.0, "{param}: {smallest}");
        let legend = boxes(&browser, &figure, "rect[stroke='#A0A0A0']").await;
        assert_eq!(legend.len(), 1, "one legend");
        let [lx0, ly0, lx1, ly1] = legend[0];
        for [x0, y0, x1, y1] in boxes(&browser, &figure, "polyline[stroke-width='2']").await {
            let inside = x0 >= lx0 - 0.5 && x1 <= lx1 + 0.5 && y0 >= ly0 - 0.5 && y1 <= ly1 + 0.5;
            let overlaps = x0 < lx1 && x1 > lx0 && y0 < ly1 && y1 > ly0;
            assert!(
                inside || !overlaps,
                "{param}: a line at {:?} crosses the legend {:?}",
                [x0, y0, x1, y1],
                legend[0]
            );
        }
    }
    // The same method in the same colour on every plot, and in the page's key.
    let colours = browser
        .eval("Array.from(new Set(Array.from(document.querySelectorAll('figure.study-plot polyline[stroke-width=\"2\"]')).map(p => p.getAttribute('stroke'))))")
        .await;
    assert_eq!(colours.as_array().unwrap().len(), 4, "four methods, four colours: {colours}");
    let key = browser
        .eval("Array.from(document.querySelectorAll('p.legend .swatch rect')).map(r => r.getAttribute('fill'))")
        .await;
    let mut key: Vec<String> = key.as_array().unwrap().iter().map(|c| c.as_str().unwrap().to_string()).collect();
    let mut drawn: Vec<String> = colours.as_array().unwrap().iter().map(|c| c.as_str().unwrap().to_string()).collect();
    key.sort();
    drawn.sort();
    assert_eq!(key, drawn);
    // The heatmap at the chosen pursuit law, which its selector shows.
    let heat_title = browser.eval("document.querySelector('figure.heatmap svg text').textContent").await;
    assert!(heat_title.as_str().unwrap().contains("pursuit = relay_intercept"), "{heat_title}");
    assert_eq!(
        browser.eval("document.querySelector('select[data-slice=pursuit]').value").await,
        json!("relay_intercept")
    );
    browser.screenshot("study").await;
    prints_render_in_chromium(&browser, &s, 4).await;

    // The weights page: log panels labelled with powers of ten only, integer episode ticks.
    let (_, list) = get(&c, s.url("/v1/weights")).await;
    let weights_id = list["weights"][0]["id"].as_i64().unwrap();
    browser.visit(&s.url(&format!("/ui/weights/{weights_id}"))).await;
    let texts =
        browser.eval("Array.from(document.querySelectorAll('#curve svg text')).map(t => t.textContent.trim())").await;
    let texts: Vec<String> = texts.as_array().unwrap().iter().map(|t| t.as_str().unwrap().to_string()).collect();
    let decades: Vec<&String> = texts.iter().filter(|t| t.starts_with("1e")).collect();
    assert!(decades.len() >= 4, "{texts:?}");
    for t in &decades {
        let v: f64 = t.parse().unwrap();
        assert_eq!(v.log10(), v.log10().round(), "{t} is a power of ten");
    }
    assert!(!texts.iter().any(|t| t.contains("9999") || t.ends_with('.')), "{texts:?}");
    let smallest = browser
        .eval("Math.min(...Array.from(document.querySelectorAll('#curve svg text')).map(t => parseFloat(getComputedStyle(t).fontSize)))")
        .await;
    assert!(smallest.as_f64().unwrap() >= 11.0, "{smallest}");
    prints_render_in_chromium(&browser, &s, 1).await;
    browser.client.clone().close().await.unwrap();
}

/// Every picture the page offers for print, opened in Chromium: the SVG at its stated
/// size, the PNG decoded at 300 dpi of it (3.125 pixels to the SVG's one) and inked, drawn
/// through a canvas. (pdfTeX reads the PDFs: tests/latex.rs.)
async fn prints_render_in_chromium(browser: &Browser, s: &ServerProcess, pictures: usize) {
    let links = browser
        .eval("Array.from(document.querySelectorAll('.downloads a, a.print')).map(a => a.getAttribute('href')).filter(h => h.includes('format=pdf'))")
        .await;
    let links: Vec<String> = links.as_array().unwrap().iter().map(|l| l.as_str().unwrap().to_string()).collect();
    assert!(links.len() >= pictures, "{pictures} pictures for print: {links:?}");
    for pdf in links {
        let svg = pdf.replace("&format=pdf", "").replace("?format=pdf", "");
        browser.client.goto(&s.url(&svg)).await.unwrap();
        let size = browser
            .eval("[document.documentElement.getAttribute('width'), document.documentElement.getAttribute('height')].map(Number)")
            .await;
        let (width, height) = (size[0].as_f64().unwrap(), size[1].as_f64().unwrap());
        assert!(width > 100.0 && height > 100.0, "{svg}: {size}");
        browser.client.goto(&s.url(&pdf.replace("format=pdf", "format=png"))).await.unwrap();
        let mut drawn = Value::Null;
        for _ in 0..100 {
            drawn = browser.eval(PNG_INK).await;
            if !drawn.is_null() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let scale = 300.0 / 96.0;
        assert_eq!(drawn[0].as_f64(), Some((width * scale).round()), "{pdf} as PNG: {drawn}");
        assert_eq!(drawn[1].as_f64(), Some((height * scale).round()), "{pdf} as PNG: {drawn}");
        let ink = drawn[2].as_f64().unwrap();
        assert!(ink > 0.005 && ink < 0.9, "{pdf} as PNG: inked {ink}");
    }
    // A picture opened on its own names no icon, so Chromium asks for /favicon.ico, which the
    // server answers: these visits leave no error at all.
    let errors = browser.console_errors().await;
    assert!(errors.is_empty(), "{errors:#?}");
}

/// The decoded size of the page's one image and the share of its pixels that are not near white.
const PNG_INK: &str = "(() => { const i = document.images[0]; if (!i || !i.complete || !i.naturalWidth) return null; \
    const c = document.createElement('canvas'); c.width = i.naturalWidth; c.height = i.naturalHeight; \
    const g = c.getContext('2d'); g.drawImage(i, 0, 0); const d = g.getImageData(0, 0, c.width, c.height).data; \
    let ink = 0; for (let k = 0; k < d.length; k += 4) if (d[k] < 200 || d[k + 1] < 200 || d[k + 2] < 200) ink++; \
    return [i.naturalWidth, i.naturalHeight, ink / (d.length / 4)]; })()";

/// An evaluation that played policies lists each one's games when it is chosen, under its
/// label, each linking to its replay in the policy's own evaluation; its rates table and the
/// study page of a study that played it show it in its colour.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_policys_games_are_listed_and_replayed_from_its_evaluation_page() {
    let Some(browser) = Browser::start().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    let model = pegq::engine::policy::onnx_build::random_network(&[14, 16, 4], 3, false);
    let policy = uploaded(&c, &s, "evader", &model).await;
    let params = json!({"methods": ["m2"], "policies": [policy], "pursuers": 2, "episodes": 80, "seed": 2});
    let job = finished_job(&c, &s, "evaluate", params).await;
    let id = job["result"]["evaluation_id"].as_i64().unwrap();
    let (_, listing) = get(&c, s.url("/v1/evaluations")).await;
    let child = listing["evaluations"].as_array().unwrap().iter().find(|e| e["policy_id"] == policy).unwrap()["id"]
        .as_i64()
        .unwrap();

    browser.visit(&s.url(&format!("/ui/evaluations/{id}"))).await;
    let options =
        browser.eval("Array.from(document.querySelectorAll('select[name=method] option')).map(o => o.value)").await;
    assert_eq!(options, json!(["", "m2", "policy:evader"]), "the policy is a choice of the games listed");
    let swatch = browser
        .eval("document.querySelector(\"span.swatch[data-method='Policy:evader'] rect\").getAttribute('fill')")
        .await;
    assert_ne!(
        swatch,
        browser.eval("document.querySelector(\"span.swatch[data-method='M-2'] rect\").getAttribute('fill')").await
    );

    browser.visit(&s.url(&format!("/ui/evaluations/{id}?method=policy:evader"))).await;
    let labels = browser.eval("Array.from(document.querySelectorAll('table.episodes tbody tr td:nth-child(2)')).map(td => td.textContent.trim())").await;
    let labels = labels.as_array().unwrap();
    assert_eq!(labels.len(), 50, "a page of the policy's games");
    assert!(labels.iter().all(|l| l == "policy:evader"), "{labels:?}");
    let replay = browser.eval("document.querySelector('table.episodes tbody tr a').getAttribute('href')").await;
    assert_eq!(replay, json!(format!("/ui/evaluations/{child}/episodes/0?method=policy")));
    let next = browser.eval("document.querySelector('p.pager a').getAttribute('href')").await;
    assert_eq!(
        next,
        json!(format!("/ui/evaluations/{id}?cursor=49:policy&method=policy:evader")),
        "the next page keeps the choice"
    );
    browser.visit(&s.url(&format!("/ui/evaluations/{id}?cursor=49:policy&method=policy:evader"))).await;
    assert_eq!(browser.count("table.episodes tbody tr").await, 30, "the rest of its 80 games");
    browser.visit(&s.url(replay.as_str().unwrap())).await;
    assert!(browser.count("svg polyline").await > 0, "the replay draws the game");
    browser.screenshot("policy-games").await;

    let r = c.get(s.url(&format!("/ui/evaluations/{id}?method=policy:absent"))).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 422, "a policy the job did not play");
}

/// The captured outcome of method `method` in each game of an evaluation, from its CSV.
async fn captured_games(c: &reqwest::Client, s: &ServerProcess, evaluation: i64, method: &str) -> Vec<bool> {
    let url = s.url(&format!("/v1/evaluations/{evaluation}/episodes.csv?method={method}"));
    let csv = c.get(url).send().await.unwrap().text().await.unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let column = header.iter().position(|h| *h == format!("{method}_outcome")).unwrap();
    lines.map(|l| l.split(',').nth(column).unwrap() == "captured").collect()
}

/// Evaluations of the same games are tested game by game on the compare page, method by
/// method; the counts are those of their episodes' CSVs, and evaluations of other games are not
/// paired.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_compare_page_tests_evaluations_of_the_same_games_game_by_game() {
    let Some(browser) = Browser::start().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    let mut evaluations = Vec::new();
    for (train_seed, seed) in [(1, 4), (2, 4), (2, 5)] {
        let train = finished_job(&c, &s, "train", json!({"episodes": 100, "seed": train_seed, "pursuers": 2})).await;
        let params = json!({"methods": ["m1", "m2"], "weights_id": train["result"]["weights_id"], "pursuers": 2,
            "episodes": 150, "seed": seed});
        let job = finished_job(&c, &s, "evaluate", params).await;
        evaluations.push(job["result"]["evaluation_id"].as_i64().unwrap());
    }
    let [e1, e2, e3] = [evaluations[0], evaluations[1], evaluations[2]];
    browser.visit(&s.url(&format!("/ui/compare?evaluations={e1},{e2},{e3}"))).await;
    let rows = browser
        .eval("Array.from(document.querySelectorAll('table.compare-paired tbody tr')).map(r => Array.from(r.cells).map(td => td.textContent.trim()))")
        .await;
    let rows = rows.as_array().unwrap();
    // Only the first two play the same games: M-1 and M-2, captures and arrivals.
    assert_eq!(rows.len(), 4, "{rows:?}");
    let row = |a: &str, outcome: &str| {
        rows.iter().find(|r| r[0] == a && r[2] == outcome).unwrap_or_else(|| panic!("no {a} {outcome}: {rows:?}"))
    };
    let m2 = row(&format!("E{e1} M-2"), "captured");
    assert_eq!(
        (m2[1].as_str(), m2[3].as_str(), m2[4].as_str(), m2[5].as_str()),
        (Some(format!("E{e2} M-2").as_str()), Some("150"), Some("0"), Some("0")),
        "M-2 plays the same games the same"
    );
    let (x, y) = (captured_games(&c, &s, e1, "m1").await, captured_games(&c, &s, e2, "m1").await);
    let a_only = x.iter().zip(&y).filter(|(a, b)| **a && !**b).count().to_string();
    let b_only = x.iter().zip(&y).filter(|(a, b)| !**a && **b).count().to_string();
    let m1 = row(&format!("E{e1} M-1"), "captured");
    assert_eq!((m1[4].as_str(), m1[5].as_str()), (Some(a_only.as_str()), Some(b_only.as_str())), "{m1:?}");
    browser.screenshot("compare-paired").await;

    browser.visit(&s.url(&format!("/ui/compare?evaluations={e1},{e3}"))).await;
    assert_eq!(browser.count("table.compare-paired").await, 0);
    let note = browser.eval("document.querySelector('section.compare-evaluations p.empty').textContent").await;
    assert!(note.as_str().unwrap().contains("No two of these evaluations played the same games"), "{note}");
}
