//! Statistics over training seeds: a study of two learners over five seeds reports each
//! learner's per-seed rates, the t-interval over them beside the pooled Wilson interval, and
//! the tests over seeds (sign and signed-rank, against M-2 and against each other), all
//! recomputed by scipy from the study's own JSON; `pegq study` reports the same; the page and
//! cells.csv show them.

mod common;

use common::*;
use serde_json::{json, Value};

const SCIPY: &[&str] = &["numpy==2.2.6", "scipy==1.15.3"];

fn spec() -> Value {
    json!({"name": "seeds", "episodes": 400, "seed": 3, "methods": ["m1", "m2"], "game": {"pursuers": 2},
        "learners": {"linear": {}, "quick": {"alpha": 0.3}}, "train": {"seeds": 5, "episodes": 60}})
}

#[tokio::test(flavor = "multi_thread")]
async fn a_study_of_two_learners_over_five_seeds_reports_intervals_and_tests_over_seeds() {
    let Some(python) = python_venv("scipy-venv", SCIPY) else { return };
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "study", "params": spec()})).await;
    assert_eq!(status, 202, "{job}");
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let id = job["result"]["study_id"].as_i64().unwrap();
    let (_, study) = get(&c, s.url(&format!("/v1/studies/{id}"))).await;
    let cell = &study["cells"][0];
    for learner in ["m1:linear", "m1:quick"] {
        let entry = &cell["methods"][learner];
        assert_eq!(entry["per_seed"].as_array().unwrap().len(), 5, "{entry}");
        let [lo, hi] = [0, 1].map(|k| entry["spread"]["captured"]["ci95"][k].as_f64().unwrap());
        let mean = entry["spread"]["captured"]["mean"].as_f64().unwrap();
        assert!(lo <= mean && mean <= hi, "the interval over seeds holds its mean: {entry}");
    }
    // Each learner against M-2, and the two learners seed by seed, for captures and arrivals.
    let tests = cell["seed_tests"].as_array().unwrap();
    let pairs: Vec<(&str, &str)> = tests.iter().map(|t| (t["a"].as_str().unwrap(), t["b"].as_str().unwrap())).collect();
    assert_eq!(tests.len(), 6, "{pairs:?}");
    for pair in [("m1:linear", "m2"), ("m1:quick", "m2"), ("m1:linear", "m1:quick")] {
        assert_eq!(pairs.iter().filter(|p| **p == pair).count(), 2, "{pair:?} in {pairs:?}");
    }
    for t in tests {
        assert_eq!(t["train_seeds"].as_array().unwrap().len(), 5, "{t}");
        let untied = t["a_higher"].as_u64().unwrap() + t["b_higher"].as_u64().unwrap();
        assert_eq!(t["smallest_p"].as_f64().unwrap(), (2.0 * 0.5f64.powi(untied as i32)).min(1.0), "{t}");
        assert!(t["wilcoxon_p"].as_f64().unwrap() >= t["smallest_p"].as_f64().unwrap(), "{t}");
    }

    // scipy agrees with every interval and test, Holm included.
    let path = dir.path().join("study.json");
    std::fs::write(&path, study.to_string()).unwrap();
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/seed_statistics_check.py");
    let out = run_command(std::process::Command::new(python.join("python")).arg(&script).arg(&path))
        .unwrap_or_else(|e| panic!("scipy disagrees: {e}"));
    assert_eq!(out.trim(), "6", "every test checked: {out}");

    // The command line's study reports the same.
    let cli = cli_study(dir.path(), &spec());
    assert_eq!(cli["cells"][0]["seed_tests"], cell["seed_tests"], "pegq study's tests over seeds differ");
    assert_eq!(cli["cells"][0]["methods"]["m1:quick"]["spread"], cell["methods"]["m1:quick"]["spread"]);

    // cells.csv: a pooled row per learner with its seeds' interval beside the per-seed rows.
    let csv = exchange(c.get(s.url(&format!("/v1/studies/{id}/cells.csv")))).await.text();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.iter().all(|r| r.len() == header.len()), "{csv}");
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name}: {header:?}"));
    let pooled: Vec<&Vec<&str>> = rows.iter().filter(|r| !r[col("seeds")].is_empty()).collect();
    assert_eq!(pooled.len(), 2, "{csv}");
    let linear = pooled.iter().find(|r| r[col("method")] == "m1:linear").unwrap();
    assert_eq!((linear[col("train_seed")], linear[col("seeds")]), ("", "5"));
    let expected = cell["methods"]["m1:linear"]["spread"]["captured"]["ci95"][0].as_f64().unwrap();
    assert_eq!(linear[col("captured_seeds_ci_low")].parse::<f64>().unwrap(), expected);
    assert_eq!(rows.iter().filter(|r| r[col("method")] == "m1:linear" && r[col("seeds")].is_empty()).count(), 5);

    let page = exchange(c.get(s.url(&format!("/ui/studies/{id}")))).await.text();
    assert!(page.contains("Tests over training seeds") && page.contains("over seeds"), "the page shows them");
    let table = page.split("class=\"seed-tests\"").nth(1).and_then(|t| t.split("</table>").next()).unwrap();
    assert_eq!(table.matches("<tr").count(), 1 + 6, "a header and a row per test over seeds");

    // Training over seeds: a band and a mean per learner on each panel, in the learners'
    // colours (the study's first learner by name the first of the palette), on the page too.
    let url = s.url(&format!("/v1/studies/{id}/training.svg"));
    let svg = exchange(c.get(&url)).await.text();
    let doc = roxmltree::Document::parse(&svg).expect("the picture is XML");
    for (learner, colour) in [("m1:linear", "#762A83"), ("m1:quick", "#E66101")] {
        let bands =
            doc.descendants().filter(|n| n.has_tag_name("polygon") && n.attribute("fill") == Some(colour)).count();
        assert_eq!(bands, 2, "{learner}: a band on the return and the captured panels");
        assert!(svg.contains(&format!(">\n{learner}\n<")), "{learner} in the legend");
    }
    assert!(svg.contains(">\n5 seeds, min-max\n<"));
    assert!(page.contains("class=\"chart training-bands\""), "the study page draws it");
    assert_prints(&c, &url).await;
}
