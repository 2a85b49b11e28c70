//! A policy's games on its evaluation page, and the compare page's game-by-game test.

use super::*;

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

    let r = exchange(c.get(s.url(&format!("/ui/evaluations/{id}?method=policy:absent")))).await;
    assert_eq!(r.status().as_u16(), 422, "a policy the job did not play");
}

/// The captured outcome of method `method` in each game of an evaluation, from its CSV.
async fn captured_games(c: &reqwest::Client, s: &ServerProcess, evaluation: i64, method: &str) -> Vec<bool> {
    let url = s.url(&format!("/v1/evaluations/{evaluation}/episodes.csv?method={method}"));
    let csv = exchange(c.get(url)).await.text();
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
