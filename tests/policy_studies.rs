//! ONNX evaders in studies: each stored policy plays in every cell of its number of pursuers,
//! on the cell's games, bit for bit as `pegq eval --policy` plays them; paired tests set it
//! against every method and every learner's M-1 seed by seed; workers of other processes play
//! it the same; a killed study resumes to the same results with every game stored once.

mod common;

use common::*;
use pegq::engine::policy::onnx_build::random_network;
use serde_json::{json, Value};

/// `pegq eval --policy FILE` with `args` after it: the CLI's report.
fn cli_policy(dir: &std::path::Path, model: &[u8], args: &[&str]) -> Value {
    let path = dir.join("policy.onnx");
    std::fs::write(&path, model).unwrap();
    let mut all = vec!["eval", "--policy", path.to_str().unwrap()];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--json", "--quiet"]);
    cli_json(&all)
}

async fn study_of(c: &reqwest::Client, s: &ServerProcess, job: &Value) -> Value {
    let (status, study) = get(c, s.url(&format!("/v1/studies/{}", job["result"]["study_id"]))).await;
    assert_eq!(status, 200, "{study}");
    study
}

async fn text(c: &reqwest::Client, url: String) -> String {
    let r = exchange(c.get(url)).await;
    assert_eq!(r.status().as_u16(), 200);
    r.text()
}

async fn plays_in_a_study(db: TestDb) {
    let s = db.start(&[], &[]);
    let c = client();
    let dir = tempfile::tempdir().unwrap();
    let two = random_network(&[14, 16, 4], 11, false);
    let p2 = uploaded(&c, &s, "two", &two).await;
    let p3 = uploaded(&c, &s, "three", &random_network(&[17, 16, 4], 12, false)).await;
    let params = json!({"name": "with policies", "episodes": 60, "seed": 5, "methods": ["m1", "m2"],
        "vary": {"pursuers": [2, 3]}, "train": {"seeds": 2, "episodes": 30}, "policies": [p2, p3]});
    let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "study", "params": params})).await;
    assert_eq!(status, 202, "{job}");
    // Two trainings of 30 episodes, and in each cell 60 games of m2, of each seed's M-1 and of
    // the one policy of its number of pursuers.
    assert_eq!(job["progress"]["total"], 2 * 30 + 2 * 4 * 60, "{job}");
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let study = study_of(&c, &s, &job).await;
    let cells = study["cells"].as_array().unwrap();
    let (cell2, cell3) = (&cells[0], &cells[1]);
    assert_eq!((cell2["setting"]["pursuers"].as_i64(), cell3["setting"]["pursuers"].as_i64()), (Some(2), Some(3)));
    let labels = |cell: &Value| cell["methods"].as_object().unwrap().keys().cloned().collect::<Vec<_>>();
    assert_eq!(labels(cell2), ["m1", "m2", "policy:two"], "{cell2}");
    assert_eq!(labels(cell3), ["m1", "m2", "policy:three"], "{cell3}");
    let last = cell2["evaluations"].as_array().unwrap().last().unwrap().clone();
    assert_eq!(
        (&last["policy_id"], &last["policy"], &last["methods"]),
        (&json!(p2), &json!("two"), &json!(["policy"]))
    );

    // The cell's games are `pegq eval`'s: the policy's and the methods' statistics its own.
    let cli = cli_policy(dir.path(), &two, &["--methods", "m2", "--pursuers", "2", "--episodes", "60", "--seed", "5"]);
    assert_eq!(cell2["methods"]["policy:two"], cli["methods"]["policy"], "the study's policy differs from the CLI's");
    assert_eq!(cell2["methods"]["m2"], cli["methods"]["m2"]);

    // Tested against m2 and against each seed's M-1, for both outcomes; the learner's seeds
    // are not tested against each other.
    let paired = cell2["paired"].as_array().unwrap();
    assert_eq!(paired.len(), 5 * 2, "{paired:?}");
    let of_policy: Vec<&Value> = paired.iter().filter(|t| t["b"] == "policy:two").collect();
    assert_eq!(of_policy.len(), 3 * 2, "{paired:?}");
    let seeds: std::collections::BTreeSet<i64> =
        of_policy.iter().filter(|t| t["a"] == "m1").map(|t| t["train_seed"].as_i64().unwrap()).collect();
    assert_eq!(seeds.len(), 2, "M-1 against the policy seed by seed: {paired:?}");
    let m2_test = of_policy.iter().find(|t| t["a"] == "m2" && t["outcome"] == "captured").unwrap();
    let count = |label: &str| cli["methods"][label]["captured"]["count"].as_i64().unwrap();
    let (a_only, b_only) = (m2_test["a_only"].as_i64().unwrap(), m2_test["b_only"].as_i64().unwrap());
    assert_eq!(a_only - b_only, count("m2") - count("policy"), "discordant counts differ by the captures' difference");
    assert!(paired.iter().all(|t| t["p_holm"].as_f64().unwrap() >= t["p_value"].as_f64().unwrap()));

    // The tables and the pictures name it.
    let id = job["result"]["study_id"].as_i64().unwrap();
    let cells_csv = text(&c, s.url(&format!("/v1/studies/{id}/cells.csv"))).await;
    let rows: Vec<&str> = cells_csv.lines().filter(|l| l.contains(",policy:")).collect();
    assert_eq!(rows.len(), 2, "{cells_csv}");
    assert!(rows[0].starts_with("0,2,policy:two,") && rows[1].starts_with("1,3,policy:three,"), "{rows:?}");
    let paired_csv = text(&c, s.url(&format!("/v1/studies/{id}/paired.csv"))).await;
    assert_eq!(paired_csv.lines().filter(|l| l.contains(",policy:two,")).count(), 6, "{paired_csv}");
    let page = text(&c, s.url(&format!("/ui/studies/{id}"))).await;
    assert!(page.contains("Policy:two") && page.contains("Policy:three"), "the study page shows the policies");
    let plot = text(&c, s.url(&format!("/v1/studies/{id}/plot.svg?x=pursuers"))).await;
    assert!(plot.contains("policy:two") && plot.contains("policy:three"), "the study's plot draws the policies");

    // `pegq study --policy` plays the same files to the same results, cell by cell.
    let three = random_network(&[17, 16, 4], 12, false);
    let local = cli_study_with_policies(dir.path(), &params, &[("two", &two), ("three", &three)]);
    let local_cells = local["cells"].as_array().unwrap();
    assert_eq!(local_cells.len(), cells.len(), "{local}");
    for (local, served) in local_cells.iter().zip(cells) {
        assert_eq!(without_ids(&local["methods"]), without_ids(&served["methods"]));
        assert_eq!(without_ids(&local["paired"]), without_ids(&served["paired"]));
    }

    // Refused: an unknown policy, one that plays in no cell, one twice.
    let four = uploaded(&c, &s, "four", &random_network(&[20, 4], 1, false)).await;
    for (policies, words) in [
        (json!([999]), "no policy with id 999"),
        (json!([four]), "plays games of 4 pursuers; this study's cells have 2 or 3"),
        (json!([p2, p2]), "more than once"),
    ] {
        let body =
            json!({"kind": "study", "params": {"methods": ["m2"], "vary": {"pursuers": [2, 3]}, "policies": policies}});
        let (status, answer) = post(&c, s.url("/v1/jobs"), &body).await;
        assert_eq!((status, answer["error"]["field"].as_str()), (422, Some("policies")), "{answer}");
        assert!(answer["error"]["message"].as_str().unwrap().contains(words), "{answer}");
    }
}

crate::on_both_backends!(plays_in_a_study: a_policy_plays_in_a_study_beside_methods_and_learners_on_sqlite, a_policy_plays_in_a_study_beside_methods_and_learners_on_postgres);

/// `pegq study` of `params` (without their stored `policies`) playing `models` by
/// `--policy NAME=FILE`: its JSON report.
fn cli_study_with_policies(dir: &std::path::Path, params: &Value, models: &[(&str, &[u8])]) -> Value {
    let mut spec = params.clone();
    spec.as_object_mut().unwrap().remove("policies");
    let spec_path = dir.join("policy-study.json");
    std::fs::write(&spec_path, spec.to_string()).unwrap();
    let mut args = vec!["study".to_string(), "--spec".into(), spec_path.to_str().unwrap().into(), "--json".into()];
    for (name, model) in models {
        let path = dir.join(format!("{name}.onnx"));
        std::fs::write(&path, model).unwrap();
        args.extend(["--policy".into(), format!("{name}={}", path.display())]);
    }
    cli_json(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

/// `pegq study --policy` refuses what the server refuses of a study's policies, and what its
/// flags get wrong, with exit 2 and a message naming the flag.
#[test]
fn pegq_study_refuses_bad_policies_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("study.json");
    std::fs::write(&spec, json!({"methods": ["m2"], "episodes": 10, "vary": {"pursuers": [2, 3]}}).to_string())
        .unwrap();
    let two = dir.path().join("two.onnx");
    std::fs::write(&two, random_network(&[14, 16, 4], 11, false)).unwrap();
    let four = dir.path().join("four.onnx");
    std::fs::write(&four, random_network(&[20, 4], 1, false)).unwrap();
    let (spec, two, four) = (spec.to_str().unwrap(), two.to_str().unwrap(), four.to_str().unwrap());
    let with_ids = dir.path().join("ids.json");
    std::fs::write(&with_ids, json!({"methods": ["m2"], "policies": [1]}).to_string()).unwrap();
    let again = format!("two={four}");
    for (args, words) in [
        (vec!["--policy", four], "plays games of 4 pursuers; this study's cells have 2 or 3"),
        (vec!["--policy", two, "--policy", &again], "two policies are named 'two'"),
        (vec!["--policy", two, "--decode", "sample", "--decode", "argmax"], "--decode: given 2 times for 1 --policy"),
        (vec!["--decode", "sample"], "--decode and --policy-pursuers read --policy"),
        (vec!["--policy", "/nonexistent/p.onnx"], "--policy: cannot read /nonexistent/p.onnx"),
        (vec!["--policy", "bad name=x.onnx"], "write NAME=FILE"),
        (vec!["--policy", two, "--policy-pursuers", "3"], "for 2 pursuers, not 3"),
    ] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_pegq"))
            .args(["study", "--spec", spec, "--quiet"])
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(words), "{args:?}: {stderr}");
    }
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pegq"))
        .args(["study", "--spec", with_ids.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--policy NAME=FILE"), "{stderr}");
}

/// The games of a one-cell study long enough to be shared and interrupted.
fn long_study(policy: i64, episodes: u64) -> Value {
    json!({"kind": "study", "params": {"methods": ["seek"], "episodes": episodes, "seed": 9, "policies": [policy],
        "game": {"pursuers": 2, "grid": 4, "max_time": 3}}})
}

fn long_cli(dir: &std::path::Path, model: &[u8], episodes: u64) -> Value {
    let episodes = episodes.to_string();
    cli_policy(
        dir,
        model,
        &["--decode", "sample", "--methods", "seek", "--pursuers", "2", "--grid", "4", "--max-time", "3"]
            .into_iter()
            .chain(["--episodes", &episodes, "--seed", "9"])
            .collect::<Vec<_>>(),
    )
}

/// PostgreSQL workers share a study cell with a policy by its units, each reading the model
/// from the database, and the results are the single-process CLI's bit for bit.
#[tokio::test(flavor = "multi_thread")]
async fn workers_share_a_study_cell_with_a_policy_and_match_the_cli() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let api = ServerProcess::start_postgres(&pg, &dir.path().join("api.log"), &["--api-only"], &[]);
    let c = client();
    let model = random_network(&[14, 32, 32, 4], 4, true);
    let (status, policy) =
        post(&c, api.url("/v1/policies"), &upload("shared", &model, json!({"decode": "sample", "pursuers": 2}))).await;
    assert_eq!(status, 201, "{policy}");
    let (status, job) = post(&c, api.url("/v1/jobs"), &long_study(policy["id"].as_i64().unwrap(), 20000)).await;
    assert_eq!(status, 202, "{job}");
    let workers: Vec<WorkerProcess> = (0..2)
        .map(|k| {
            WorkerProcess::start(&pg.url, &format!("w{k}"), &dir.path().join(format!("w{k}.log")), &["--threads", "1"])
        })
        .collect();
    let job = wait_finished(&c, &api, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(pg.scalar("SELECT COUNT(DISTINCT worker_id) FROM units").await, 2, "both workers computed units");
    assert_eq!(pg.count("episodes").await, 2 * 20000, "every game of both evaluations stored once");
    let study = study_of(&c, &api, &job).await;
    let cli = long_cli(dir.path(), &model, 20000);
    let cell = &study["cells"][0];
    assert_eq!(
        cell["methods"]["policy:shared"], cli["methods"]["policy"],
        "the workers' policy differs from the CLI's"
    );
    assert_eq!(cell["methods"]["seek"], cli["methods"]["seek"]);
    for w in workers {
        assert!(w.terminate().success());
    }
}

/// A study killed inside a cell with a policy resumes to the uninterrupted results, finding
/// the cell's evaluations it had made (none made twice) and storing every game once.
async fn resumes_exactly(db: TestDb) {
    let c = client();
    let dir = tempfile::tempdir().unwrap();
    let model = random_network(&[14, 16, 4], 5, false);
    let args = ["--workers", "2", "--lease-seconds", "1"];
    let s = db.start(&args, &[]);
    let policy = upload("resumed", &model, json!({"decode": "sample"}));
    let (_, policy) = post(&c, s.url("/v1/policies"), &policy).await;
    let (_, job) = post(&c, s.url("/v1/jobs"), &long_study(policy["id"].as_i64().unwrap(), 12000)).await;
    let id = job["id"].as_i64().unwrap();
    let running = wait_for(&c, &s, id, |j| j["progress"]["done"].as_u64().unwrap() >= 4000).await;
    assert_eq!(running["status"], "running", "the job finished before the kill; make it longer: {running}");
    s.kill();
    let s = db.start(&args, &[]);
    let job = wait_finished(&c, &s, id).await;
    assert_eq!((job["status"].as_str(), job["progress"]["done"].as_u64()), (Some("succeeded"), Some(24000)), "{job}");
    let study = study_of(&c, &s, &job).await;
    assert_eq!(study["cells"][0]["evaluations"].as_array().unwrap().len(), 2, "{study}");
    assert_eq!(db.scalar("SELECT COUNT(*) FROM evaluations").await, 2, "the cell's evaluations made once");
    assert_eq!(db.scalar("SELECT COUNT(*) FROM episodes").await, 2 * 12000, "every game stored once");
    let cli = long_cli(dir.path(), &model, 12000);
    assert_eq!(study["cells"][0]["methods"]["policy:resumed"], cli["methods"]["policy"], "the resumed policy differs");
    assert_eq!(study["cells"][0]["methods"]["seek"], cli["methods"]["seek"]);
}

crate::on_both_backends!(resumes_exactly: a_study_with_a_policy_resumes_exactly_on_sqlite, a_study_with_a_policy_resumes_exactly_on_postgres);
