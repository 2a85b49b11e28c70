//! The job list: its workers' note, live progress bars, names, search, sorting, compare, cancel and
//! rerun.

use super::*;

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
    let r = exchange(c.get(s.url("/ui/compare?weights=1,2,3,4,5,6,7,8,9"))).await;
    assert_eq!(r.status().as_u16(), 422, "at most eight runs");
    // A run named twice is refused, not shown twice.
    let r = exchange(c.get(s.url(&format!("/ui/compare?evaluations={x1},{x2},{x1}")))).await;
    assert_eq!(r.status().as_u16(), 422, "a run named twice");
    let page = r.text();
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
