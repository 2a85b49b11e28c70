//! Studies end to end against the real server: submission, cells stored as evaluations, paired
//! tests, CSV, the command line's identical results, bad input, cancel and crash resume.

mod common;

use common::*;
use serde_json::{json, Value};

/// The study of these tests: 4 cells, M-1 over two training seeds, two other methods.
fn study_params(episodes: u64) -> Value {
    json!({
        "name": "readings", "episodes": episodes, "seed": 7, "methods": ["m1", "m2", "seek"],
        "game": {"grid": 4},
        "vary": {"pursuers": [2, 3], "pursuit": ["relay", "relay_intercept"]},
        "train": {"seeds": 2, "episodes": 150}
    })
}

/// The exact two-sided McNemar p-value for small counts, by plain binomial sums.
fn mcnemar_by_hand(a: u64, b: u64) -> f64 {
    let n = a + b;
    assert!(n < 1000, "too many discordant games for plain f64 sums: {n}");
    let k = a.min(b);
    let mut tail = 0.0;
    let mut choose = 1.0f64; // C(n, 0)
    for j in 0..=k {
        tail += choose;
        choose = choose * (n - j) as f64 / (j + 1) as f64;
    }
    (2.0 * tail / 2f64.powi(n as i32)).min(1.0)
}

#[tokio::test(flavor = "multi_thread")]
async fn a_study_runs_from_curl_with_cells_paired_tests_and_csv() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--workers", "2"], &[]);
    let c = client();
    let params = study_params(1500);
    let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "study", "params": params})).await;
    assert_eq!(status, 202, "{job}");
    assert_eq!(job["kind"], "study");
    // Trainings (2 seeds x 1 speed x 150) + 4 cells x 3 evaluations x 1500 episodes.
    assert_eq!(job["progress"]["total"], 2 * 150 + 4 * 3 * 1500);
    let study_id = job["result"]["study_id"].as_i64().unwrap();
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["progress"]["done"], job["progress"]["total"]);

    let (status, study) = get(&c, s.url(&format!("/v1/studies/{study_id}"))).await;
    assert_eq!(status, 200, "{study}");
    assert_eq!((study["name"].as_str(), study["status"].as_str()), (Some("readings"), Some("succeeded")));
    let cells = study["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 4);
    let discordant: u64 = cells
        .iter()
        .flat_map(|c| c["paired"].as_array().unwrap())
        .map(|t| t["a_only"].as_u64().unwrap() + t["b_only"].as_u64().unwrap())
        .sum();
    assert!(discordant > 0, "the methods differ on some games, so the tests test something");
    assert_eq!(cells[1]["setting"], json!({"pursuers": 2, "pursuit": "relay_intercept"}));
    for cell in cells {
        assert_eq!(cell["finished"], true);
        for m in ["m1", "m2", "seek"] {
            let stats = &cell["methods"][m];
            let total: u64 =
                ["captured", "reached", "timeout"].iter().map(|k| stats[k]["count"].as_u64().unwrap()).sum();
            assert_eq!(total, stats["episodes"].as_u64().unwrap(), "{m} in {cell}");
        }
        // M-1 pools its two training seeds.
        let m1 = &cell["methods"]["m1"];
        assert_eq!(m1["episodes"], 3000);
        let per_seed = m1["per_seed"].as_array().unwrap();
        assert_eq!(per_seed.len(), 2);
        let captured: u64 = per_seed.iter().map(|p| p["captured"]["count"].as_u64().unwrap()).sum();
        assert_eq!(m1["captured"]["count"].as_u64().unwrap(), captured);
        let rates: Vec<f64> = per_seed.iter().map(|p| p["captured"]["rate"].as_f64().unwrap()).collect();
        let spread = &m1["spread"]["captured"];
        assert_eq!(spread["min"].as_f64().unwrap(), rates[0].min(rates[1]));
        assert_eq!(spread["max"].as_f64().unwrap(), rates[0].max(rates[1]));
        // m2-seek, and m2 and seek against each M-1 seed, for captured and reached.
        let paired = cell["paired"].as_array().unwrap();
        assert_eq!(paired.len(), 10, "{cell}");
        for t in paired {
            let (a, b) = (t["a_only"].as_u64().unwrap(), t["b_only"].as_u64().unwrap());
            let p = t["p_value"].as_f64().unwrap();
            assert!((p - mcnemar_by_hand(a, b)).abs() <= 1e-12 * p.max(1e-300), "{t}: {}", mcnemar_by_hand(a, b));
            assert_eq!(t["train_seed"].is_null(), t["a"] != "m1" && t["b"] != "m1", "{t}");
        }
        assert!(cell["target_dominated"]["count"].as_u64().unwrap() <= 1500);
    }

    // Holm's adjustment over the study's 40 tests, worked here: sorted p_(i) x (m - i + 1),
    // running maximum, capped at 1.
    let tests: Vec<&Value> = cells.iter().flat_map(|c| c["paired"].as_array().unwrap()).collect();
    let mut order: Vec<usize> = (0..tests.len()).collect();
    order.sort_by(|&i, &j| tests[i]["p_value"].as_f64().unwrap().total_cmp(&tests[j]["p_value"].as_f64().unwrap()));
    let mut running = 0.0f64;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((tests.len() - rank) as f64 * tests[i]["p_value"].as_f64().unwrap()).min(1.0));
        assert_eq!(tests[i]["p_holm"].as_f64().unwrap(), running, "{}", tests[i]);
    }
    // ... and in the paired tests' CSV, a row per test.
    let paired_csv = exchange(c.get(s.url(&format!("/v1/studies/{study_id}/paired.csv")))).await;
    let paired_csv = paired_csv.text();
    let lines: Vec<Vec<&str>> = paired_csv.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(lines[0][..7], ["cell", "pursuers", "pursuit", "a", "b", "outcome", "a_only"]);
    assert_eq!(lines.len(), 1 + tests.len());
    let holm_col = lines[0].iter().position(|h| *h == "p_holm").unwrap();
    for (line, t) in lines[1..].iter().zip(&tests) {
        assert_eq!(line[holm_col].parse::<f64>().unwrap(), t["p_holm"].as_f64().unwrap());
    }

    // The study's games in one file: a row per (cell, game), every method and seed beside.
    check_study_episodes_csv(&c, &s, study_id, cells).await;

    // A cell is stored as evaluations: bit-identical to standalone evaluations of its setting.
    let cell = &cells[3];
    let evaluations = cell["evaluations"].as_array().unwrap();
    assert_eq!(evaluations.len(), 3);
    let base_id = evaluations[0]["evaluation_id"].as_i64().unwrap();
    let (_, base) = get(&c, s.url(&format!("/v1/evaluations/{base_id}"))).await;
    assert_eq!(base["study"], json!({"study_id": study_id, "cell": 3}));
    let standalone = json!({"methods": ["m2", "seek"], "grid": 4, "pursuers": 3, "pursuit": "relay_intercept",
                            "episodes": 1500, "seed": 7});
    let (_, alone) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": standalone})).await;
    let alone = wait_finished(&c, &s, alone["id"].as_i64().unwrap()).await;
    let (_, alone) = get(&c, s.url(&format!("/v1/evaluations/{}", alone["result"]["evaluation_id"]))).await;
    assert_eq!(alone["methods"], base["methods"], "a cell's statistics equal a standalone evaluation's");
    assert_eq!(alone["target_dominated"], cell["target_dominated"]);
    assert_eq!(cell["methods"]["m2"], base["methods"]["m2"]);
    let weights_id = evaluations[1]["weights_id"].as_i64().unwrap();
    let m1_alone = json!({"methods": ["m1"], "weights_id": weights_id, "grid": 4, "pursuers": 3,
                          "pursuit": "relay_intercept", "episodes": 1500, "seed": 7});
    let (_, alone) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": m1_alone})).await;
    let alone = wait_finished(&c, &s, alone["id"].as_i64().unwrap()).await;
    let (_, alone) = get(&c, s.url(&format!("/v1/evaluations/{}", alone["result"]["evaluation_id"]))).await;
    assert_eq!(alone["methods"]["m1"], {
        let mut per_seed = cell["methods"]["m1"]["per_seed"][0].clone();
        let o = per_seed.as_object_mut().unwrap();
        o.remove("train_seed");
        o.remove("weights_id");
        per_seed
    });
    // Its weights are stored like any training's, log included.
    let (_, w) = get(&c, s.url(&format!("/v1/weights/{weights_id}"))).await;
    assert_eq!(w["params"]["seed"], evaluations[1]["train_seed"]);
    let (_, log) = get(&c, s.url(&format!("/v1/weights/{weights_id}/log?limit=10000"))).await;
    assert_eq!(log["log"].as_array().unwrap().len() as u64, w["episodes"].as_u64().unwrap());
    // Episodes and trajectories work on a cell's evaluations.
    let (_, page) = get(&c, s.url(&format!("/v1/evaluations/{base_id}/episodes?limit=4"))).await;
    assert_eq!(page["episodes"].as_array().unwrap().len(), 4);
    let (status, t) = get(&c, s.url(&format!("/v1/evaluations/{base_id}/episodes/3/trajectory?method=seek"))).await;
    assert_eq!(status, 200, "{t}");

    // The CSV: one row per cell and method (per training seed for M-1, and M-1's seeds
    // pooled), numbers as in JSON.
    let response = exchange(c.get(s.url(&format!("/v1/studies/{study_id}/cells.csv")))).await;
    assert_eq!(response.headers()["content-type"], "text/csv; charset=utf-8");
    let csv = response.text();
    let rows: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    let header = &rows[0];
    assert_eq!(&header[..4], &["cell", "pursuers", "pursuit", "method"]);
    assert_eq!(rows.len(), 1 + 4 * (4 + 1));
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for row in &rows[1..] {
        assert_eq!(row.len(), header.len());
        let cell = &cells[row[col("cell")].parse::<usize>().unwrap()];
        let method = row[col("method")];
        let stats = if method == "m1" && !row[col("seeds")].is_empty() {
            assert_eq!(row[col("seeds")], "2", "the pooled row of M-1's two seeds");
            &cell["methods"]["m1"]
        } else if method == "m1" {
            let seed: u64 = row[col("train_seed")].parse().unwrap();
            cell["methods"]["m1"]["per_seed"].as_array().unwrap().iter().find(|p| p["train_seed"] == seed).unwrap()
        } else {
            &cell["methods"][method]
        };
        assert_eq!(row[col("captured")], stats["captured"]["count"].to_string());
        assert_eq!(row[col("reached_rate")].parse::<f64>().unwrap(), stats["reached"]["rate"].as_f64().unwrap());
        assert_eq!(row[col("pursuers")], cell["setting"]["pursuers"].to_string());
    }

    // The pictures: a rate against a varied parameter, and a training curve.
    let r = exchange(c.get(s.url(&format!("/v1/studies/{study_id}/plot.svg?x=pursuers&outcome=reached")))).await;
    assert_eq!(r.headers()["content-type"], "image/svg+xml");
    let svg = r.text();
    roxmltree::Document::parse(&svg).expect("the plot is XML");
    // A facet per pursuit law, a line per method in each (m1, m2 and seek), named once in the
    // legend beside them.
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let texts: Vec<String> = doc
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| n.text().unwrap_or("").trim().to_string())
        .collect();
    for label in ["pursuit = relay", "pursuit = relay_intercept", "m1", "m2", "seek"] {
        assert_eq!(texts.iter().filter(|t| *t == label).count(), 1, "{label} once in {texts:?}");
    }
    assert!(
        texts.contains(&"2".to_string()) && texts.contains(&"3".to_string()) && !texts.contains(&"2.5".to_string())
    );
    // The heatmap: per method (in name order), per pursuit law, per N, the rate written in its cell.
    let r = exchange(c.get(s.url(&format!("/v1/studies/{study_id}/heatmap.svg?outcome=reached")))).await;
    assert_eq!(r.headers()["content-type"], "image/svg+xml");
    let svg = r.text();
    let doc = roxmltree::Document::parse(&svg).expect("the heatmap is XML");
    let written: Vec<String> = doc
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| n.text().unwrap_or("").trim().to_string())
        // The cells' rates (one decimal), not the colour bar's ticks.
        .filter(|t| t.ends_with('%') && t.contains('.'))
        .collect();
    let bar: Vec<&str> =
        ["0%", "25%", "50%", "75%", "100%"].into_iter().filter(|t| svg.contains(&format!(">\n{t}\n<"))).collect();
    assert_eq!(bar.len(), 5, "the colour bar's ticks: {bar:?}");
    let mut expected = Vec::new();
    for method in ["m1", "m2", "seek"] {
        for pursuit in ["relay", "relay_intercept"] {
            for pursuers in [2, 3] {
                let cell = cells
                    .iter()
                    .find(|c| c["setting"] == json!({"pursuers": pursuers, "pursuit": pursuit}))
                    .expect("every pair of values has a cell");
                let rate = cell["methods"][method]["reached"]["rate"].as_f64().unwrap();
                expected.push(format!("{:.1}%", 100.0 * rate));
            }
        }
    }
    assert_eq!(written, expected);
    let (status, err) = get(&c, s.url(&format!("/v1/studies/{study_id}/heatmap.svg?x=pursuit&y=pursuit"))).await;
    assert_eq!((status, err["error"]["field"].as_str()), (422, Some("y")));
    let (status, err) = get(&c, s.url(&format!("/v1/studies/{study_id}/plot.svg?x=grid"))).await;
    assert_eq!((status, err["error"]["field"].as_str()), (422, Some("x")));
    let r = exchange(c.get(s.url(&format!("/v1/weights/{weights_id}/curve.svg")))).await;
    assert_eq!(r.status().as_u16(), 200);
    roxmltree::Document::parse(&r.text()).expect("the curve is XML");
    for picture in ["plot.svg?x=pursuit&outcome=captured", "heatmap.svg?outcome=reached"] {
        assert_prints(&c, &s.url(&format!("/v1/studies/{study_id}/{picture}"))).await;
    }
    assert_prints(&c, &s.url(&format!("/v1/weights/{weights_id}/curve.svg"))).await;

    // The command line runs the same study to the same numbers.
    let cli = cli_study(dir.path(), &params);
    let local_cells = cli["cells"].as_array().unwrap();
    assert!(!cells.is_empty() && local_cells.len() == cells.len(), "{} cells here, {}", local_cells.len(), cells.len());
    for (local, served) in local_cells.iter().zip(cells) {
        assert_eq!(without_ids(&local["methods"]), without_ids(&served["methods"]));
        assert_eq!(without_ids(&local["paired"]), without_ids(&served["paired"]));
        assert_eq!(local["target_dominated"], served["target_dominated"]);
    }

    let (_, list) = get(&c, s.url("/v1/studies")).await;
    assert_eq!(list["studies"][0]["id"], study_id);
    assert_eq!(list["studies"][0]["cells"], 4);
    let (status, _) = get(&c, s.url("/v1/studies/999")).await;
    assert_eq!(status, 404);
}

#[tokio::test(flavor = "multi_thread")]
async fn bad_studies_get_422_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    let cases = [
        (json!({"vary": {"methods": [["m2"]]}}), "vary.methods"),
        (json!({"vary": {"pursuers": [3, 0]}}), "vary.pursuers"),
        (json!({"vary": {"grid": 5}}), "vary.grid"),
        (json!({"game": {"evader_speed": -1}}), "game.evader_speed"),
        (json!({"train": {"seeds": 0}}), "train.seeds"),
        (json!({"train": {"alpha": 3}}), "train.alpha"),
        (json!({"weights_ids": [42]}), "weights_ids"),
        (json!({"methods": ["m2"], "weights_ids": [1]}), "weights_ids"),
        (json!({"episodes": 0, "methods": ["m2"]}), "episodes"),
        (json!({"vary": {"grid": (1..=50).collect::<Vec<_>>(), "pursuers": (1..=25).collect::<Vec<_>>()}}), "vary"),
    ];
    for (params, field) in cases {
        let (status, body) = post(&c, s.url("/v1/jobs"), &json!({"kind": "study", "params": params})).await;
        assert_eq!(status, 422, "{params}: {body}");
        assert_eq!(body["error"]["field"], field, "{params}: {body}");
    }
    let (_, jobs) = get(&c, s.url("/v1/jobs")).await;
    assert!(jobs["jobs"].as_array().unwrap().is_empty(), "nothing was queued");
}

#[tokio::test(flavor = "multi_thread")]
async fn sigkill_mid_study_resumes_to_the_same_results() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("pegq.db");
    let c = client();
    let params = study_params(6000);
    let s = ServerProcess::start(&db, &["--workers", "2", "--lease-seconds", "1"], &[]);
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "study", "params": params})).await;
    let id = job["id"].as_i64().unwrap();
    let study_id = job["result"]["study_id"].as_i64().unwrap();
    // Past the trainings and the first cell, inside the second.
    let threshold = 2 * 150 + 3 * 6000 + 3 * 2048;
    let running = wait_for(&c, &s, id, |j| j["progress"]["done"].as_u64().unwrap() >= threshold).await;
    assert_eq!(running["status"], "running", "the study finished before the kill; make it longer: {running}");
    s.kill();

    let s = ServerProcess::start(&db, &["--workers", "2", "--lease-seconds", "1"], &[]);
    let job = wait_finished(&c, &s, id).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let (_, study) = get(&c, s.url(&format!("/v1/studies/{study_id}"))).await;
    let cli = cli_study(dir.path(), &params);
    let (local_cells, served_cells) = (cli["cells"].as_array().unwrap(), study["cells"].as_array().unwrap());
    assert!(!served_cells.is_empty() && local_cells.len() == served_cells.len(), "{} cells", local_cells.len());
    for (local, served) in local_cells.iter().zip(served_cells) {
        assert_eq!(without_ids(&local["methods"]), without_ids(&served["methods"]), "cell {}", served["index"]);
        assert_eq!(without_ids(&local["paired"]), without_ids(&served["paired"]), "cell {}", served["index"]);
    }
    // Every (episode, method) of every evaluation is stored exactly once (the key makes each
    // row unique; 6000 rows from index 0 to 5999 leave none out), and the trainings were stored
    // once each.
    use sqlx::Connection;
    let mut conn = sqlx::SqliteConnection::connect(&format!("sqlite://{}", db.display())).await.unwrap();
    let mut evaluations = 0;
    for cell in study["cells"].as_array().unwrap() {
        for e in cell["evaluations"].as_array().unwrap() {
            let id = e["evaluation_id"].as_i64().unwrap();
            for method in e["methods"].as_array().unwrap() {
                let method = method.as_str().unwrap();
                let (rows, first, last): (i64, i64, i64) = sqlx::query_as(
                    "SELECT COUNT(*), MIN(idx), MAX(idx) FROM episodes WHERE evaluation_id = ? AND method = ?",
                )
                .bind(id)
                .bind(method)
                .fetch_one(&mut conn)
                .await
                .unwrap();
                assert_eq!((rows, first, last), (6000, 0, 5999), "evaluation {id}, {method}");
            }
            evaluations += 1;
        }
    }
    assert_eq!(evaluations, 4 * 3, "every cell's evaluations were read");
    let (_, weights) = get(&c, s.url("/v1/weights")).await;
    assert_eq!(weights["weights"].as_array().unwrap().len(), 2);
}

#[tokio::test(flavor = "multi_thread")]
async fn a_cancelled_study_stops() {
    let db = TestDb::sqlite();
    let s = db.start(&[], &[]);
    let c = client();
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "study", "params": study_params(2_000_000)})).await;
    let id = job["id"].as_i64().unwrap();
    let running = wait_for(&c, &s, id, |j| j["progress"]["done"].as_u64().unwrap() > 2 * 150 + 2048).await;
    let at_cancel = running["progress"]["done"].as_u64().unwrap();
    let (status, _) = post(&c, s.url(&format!("/v1/jobs/{id}/cancel")), &json!({})).await;
    assert_eq!(status, 202);
    let job = wait_finished(&c, &s, id).await;
    assert_eq!(job["status"], "cancelled", "{job}");
    // It stopped: far from its 2 million games a cell, and it keeps what it finished, its
    // trainings and the episodes played (progress never goes back).
    let done = job["progress"]["done"].as_u64().unwrap();
    assert!(done >= at_cancel && done < job["progress"]["total"].as_u64().unwrap() / 10, "{job}");
    let (_, weights) = get(&c, s.url("/v1/weights")).await;
    assert_eq!(weights["weights"].as_array().unwrap().len(), 2, "both trainings were kept");
    let stored = db.scalar("SELECT COUNT(*) FROM episodes").await;
    assert!(stored >= (at_cancel - 2 * 150) as i64, "{stored} episode rows for {at_cancel} units of progress");
    // And still does after a restart: a cancelled study is not resumed.
    assert!(s.terminate().success());
    let s = db.start(&[], &[]);
    let (_, again) = get(&c, s.url(&format!("/v1/jobs/{id}"))).await;
    assert_eq!((again["status"].as_str(), &again["progress"]), (Some("cancelled"), &job["progress"]));
    assert_eq!(db.scalar("SELECT COUNT(*) FROM episodes").await, stored);
}

/// `episodes.csv` of the study of [`study_params`]: the cell and its varied values lead each
/// row; every method and M-1 seed has its columns; each column's outcomes count to the cell's
/// statistics; a cell of two pursuers leaves the third's positions empty; and the games are
/// the cell's own (its base evaluation's episodes.csv, column for column).
async fn check_study_episodes_csv(c: &reqwest::Client, s: &ServerProcess, study_id: i64, cells: &[Value]) {
    let r = exchange(c.get(s.url(&format!("/v1/studies/{study_id}/episodes.csv")))).await;
    assert_eq!(r.status().as_u16(), 200);
    contract::check("get", &s.url(&format!("/v1/studies/{study_id}/episodes.csv")), 200, None);
    let csv = r.text();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[..4], ["cell", "pursuers", "pursuit", "index"]);
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name}: {header:?}"));
    let seeds: Vec<u64> = cells[0]["methods"]["m1"]["per_seed"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["train_seed"].as_u64().unwrap())
        .collect();
    let mut labels = vec!["m2".to_string(), "seek".to_string()];
    labels.extend(seeds.iter().map(|s| format!("m1_seed{s}")));
    for label in &labels {
        col(&format!("{label}_outcome"));
    }
    col("pursuer3_y");
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.iter().all(|r| r.len() == header.len()), "every row as wide as the header");
    assert_eq!(rows.len(), cells.len() * 1500);
    for (k, cell) in cells.iter().enumerate() {
        let mine: Vec<&Vec<&str>> = rows.iter().filter(|r| r[0] == k.to_string()).collect();
        assert_eq!(mine.len(), 1500, "cell {k}");
        let pursuers = cell["setting"]["pursuers"].as_u64();
        assert!(mine.iter().all(|r| r[col("pursuers")].parse::<u64>().ok() == pursuers));
        assert!(mine.iter().all(|r| r[col("pursuit")] == cell["setting"]["pursuit"].as_str().unwrap()));
        let two = cell["setting"]["pursuers"] == 2;
        assert!(mine.iter().all(|r| r[col("pursuer3_x")].is_empty() == two), "cell {k}'s third pursuer");
        for label in &labels {
            let stats = match label.strip_prefix("m1_seed") {
                Some(seed) => cell["methods"]["m1"]["per_seed"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|p| p["train_seed"].as_u64() == seed.parse().ok())
                    .unwrap()
                    .clone(),
                None => cell["methods"][label].clone(),
            };
            for outcome in ["captured", "reached", "timeout"] {
                let counted = mine.iter().filter(|r| r[col(&format!("{label}_outcome"))] == outcome).count() as u64;
                assert_eq!(counted, stats[outcome]["count"].as_u64().unwrap(), "cell {k}: {label} {outcome}");
            }
        }
    }
    // The last cell's rows are its base evaluation's episodes.csv, shifted by the lead columns.
    let base_id = cells[3]["evaluations"][0]["evaluation_id"].as_i64().unwrap();
    let own = exchange(c.get(s.url(&format!("/v1/evaluations/{base_id}/episodes.csv")))).await.text();
    let own: Vec<Vec<&str>> = own.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let last: Vec<&Vec<&str>> = rows.iter().filter(|r| r[0] == "3").collect();
    assert!(
        !own.is_empty() && last.len() == own.len(),
        "{} rows of the last cell, {} of its evaluation",
        last.len(),
        own.len()
    );
    for (mine, theirs) in last.iter().zip(&own) {
        assert_eq!(mine[3..3 + theirs.len() - 6], theirs[..theirs.len() - 6], "positions as the evaluation's");
        assert_eq!(mine[col("m2_outcome")..col("m2_outcome") + 3], theirs[theirs.len() - 6..theirs.len() - 3]);
    }
}
