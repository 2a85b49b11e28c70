//! ONNX evaders as a resource (`/v1/policies`): stored as uploaded on both backends, checked
//! against the contract at upload with an answer naming what is wrong, never a panic, and
//! without harm to a job running beside.

mod common;

use common::*;
use pegq::engine::policy::onnx_build::random_network;
use serde_json::{json, Value};
use sha2::Digest as _;

/// The parameters of a [23, 64, 64, 4] network: its weights and biases.
const MLP_PARAMETERS: u64 = 23 * 64 + 64 + 64 * 64 + 64 + 64 * 4 + 4;

async fn stored_listed_and_downloaded(db: TestDb) {
    let s = db.start(&[], &[]);
    let c = client();
    let model = random_network(&[23, 64, 64, 4], 7, false);
    let (status, policy) = post(&c, s.url("/v1/policies"), &upload("ppo-mlp", &model, json!({}))).await;
    assert_eq!(status, 201, "{policy}");
    let id = policy["id"].as_i64().unwrap();
    assert_eq!(policy["name"], "ppo-mlp");
    assert_eq!(policy["decode"], "argmax", "argmax unless the upload says otherwise");
    assert_eq!(policy["pursuers"], 5, "N from the input size 3N + 8 = 23");
    assert_eq!(policy["input_shape"], json!(["batch", 23]));
    assert_eq!(policy["output_shape"], json!(["batch", 4]));
    assert_eq!(policy["parameters"].as_u64(), Some(MLP_PARAMETERS));
    assert_eq!(policy["size_bytes"].as_u64(), Some(model.len() as u64));
    let sha256: String = sha2::Sha256::digest(&model).iter().map(|b| format!("{b:02x}")).collect();
    assert_eq!(policy["sha256"], sha256);
    assert!(policy["decision_us"].as_f64().unwrap() > 0.0, "{policy}");
    assert_eq!(policy["model_url"], format!("/v1/policies/{id}/model.onnx"));

    // A symbolic input takes N from the upload; a heading regressor has one output.
    let heading = random_network(&[17, 16, 1], 8, true);
    let body = upload("heading.v1", &heading, json!({"decode": "heading", "pursuers": 3}));
    let (status, second) = post(&c, s.url("/v1/policies"), &body).await;
    assert_eq!(status, 201, "{second}");
    assert_eq!((second["pursuers"].as_u64(), second["decode"].as_str()), (Some(3), Some("heading")));
    assert_eq!(second["output_shape"], json!(["batch", 1]));

    let (status, page) = get(&c, s.url("/v1/policies")).await;
    assert_eq!(status, 200);
    let names: Vec<&str> = page["policies"].as_array().unwrap().iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["heading.v1", "ppo-mlp"], "newest first");
    let (_, first_page) = get(&c, s.url("/v1/policies?limit=1")).await;
    let cursor = first_page["next_cursor"].as_str().unwrap().to_string();
    let (_, rest) = get(&c, s.url(&format!("/v1/policies?limit=1&cursor={cursor}"))).await;
    assert_eq!(rest["policies"][0]["name"], "ppo-mlp");
    let (status, one) = get(&c, s.url(&format!("/v1/policies/{id}"))).await;
    assert_eq!((status, &one), (200, &policy));

    let r = exchange(c.get(s.url(&format!("/v1/policies/{id}/model.onnx")))).await;
    assert_eq!(r.status().as_u16(), 200);
    assert_eq!(r.headers()["content-type"], "application/octet-stream");
    assert_eq!(r.headers()["content-disposition"], "attachment; filename=\"ppo-mlp.onnx\"");
    assert_eq!(r.bytes(), model.as_slice(), "the bytes as uploaded");

    // Its outputs as the server's runtime computes them, on observations given.
    let observations: Vec<Vec<f32>> = (0..3).map(|k| (0..23).map(|i| (i * k) as f32 / 7.0 - 1.0).collect()).collect();
    let (status, out) =
        post(&c, s.url(&format!("/v1/policies/{id}/outputs")), &json!({"observations": observations})).await;
    assert_eq!(status, 200, "{out}");
    let local =
        pegq::engine::policy::onnx::OnnxModel::from_bytes(&model, pegq::engine::policy::onnx::Decode::Argmax, None)
            .unwrap();
    for (k, o) in observations.iter().enumerate() {
        let expected = local.outputs(o).unwrap();
        let served: Vec<f32> =
            out["outputs"][k].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect();
        assert_eq!(served, expected, "observation {k}");
        assert_eq!(out["decisions"][k].as_u64(), Some(pegq::engine::policy::onnx::argmax(&expected) as u64));
    }
    for (body, words) in [
        (json!({"observations": [vec![0.0; 22]]}), "list of 23 numbers"),
        (json!({"observations": []}), "1 to 10000"),
        (json!({"observations": [vec![1e39; 23]]}), "finite float32"),
        (json!({"rows": []}), "unknown field"),
    ] {
        let (status, answer) = post(&c, s.url(&format!("/v1/policies/{id}/outputs")), &body).await;
        assert_eq!(status, 422, "{answer}");
        assert!(answer["error"]["message"].as_str().unwrap().contains(words), "{answer}");
    }

    // Names label results: one model each.
    let (status, taken) =
        post(&c, s.url("/v1/policies"), &upload("ppo-mlp", &heading, json!({"pursuers": 3, "decode": "heading"})))
            .await;
    assert_eq!(status, 409, "{taken}");
    assert!(taken["error"]["message"].as_str().unwrap().contains(&format!("id {id}")), "{taken}");
    let (status, _) = get(&c, s.url("/v1/policies/999")).await;
    assert_eq!(status, 404);
    assert_eq!(db_policies(&db).await, 2, "nothing more was stored");
}

async fn db_policies(db: &TestDb) -> i64 {
    db.scalar("SELECT COUNT(*) FROM policies").await
}

crate::on_both_backends!(stored_listed_and_downloaded: policies_are_stored_listed_and_downloaded_as_uploaded_on_sqlite, policies_are_stored_listed_and_downloaded_as_uploaded_on_postgres);

/// The model of `model` with its first node's operator renamed.
fn with_operator(model: &[u8], op: &str) -> Vec<u8> {
    use prost::Message;
    let mut proto = tract_onnx::pb::ModelProto::decode(model).unwrap();
    proto.graph.as_mut().unwrap().node[0].op_type = op.into();
    proto.encode_to_vec()
}

async fn bad_models_are_refused(db: TestDb) {
    let s = db.start(&["--max-policy-bytes", "20000"], &[]);
    let c = client();
    // A job running beside the refusals, which must end as it would have alone.
    let eval = json!({"kind": "evaluate", "params": {"methods": ["m2", "m3"], "episodes": 40, "seed": 3}});
    let (status, job) = post(&c, s.url("/v1/jobs"), &eval).await;
    assert_eq!(status, 202, "{job}");

    let good = random_network(&[23, 16, 4], 1, false);
    let big = random_network(&[23, 256, 4], 1, false);
    assert!(good.len() < 20_000 && big.len() > 20_000, "{} {}", good.len(), big.len());
    let cases: Vec<(Value, u16, &str, &[&str])> = vec![
        (upload("junk", b"\x08\x07 certainly not a model \xff\xff", json!({})), 422, "model", &["not an ONNX model"]),
        (upload("cut", &good[..good.len() / 2], json!({})), 422, "model", &["not an ONNX model"]),
        (upload("shape", &good, json!({"decode": "heading"})), 422, "model", &["output", "[batch, 1]"]),
        (upload("size", &good, json!({"pursuers": 4})), 422, "pursuers", &["for 5 pursuers, not 4"]),
        (upload("sym", &random_network(&[23, 4], 1, true), json!({})), 422, "model", &["symbolic", "pursuers"]),
        (upload("op", &with_operator(&good, "NoSuchOperator"), json!({})), 422, "model", &["NoSuchOperator"]),
        (upload("big", &big, json!({})), 422, "model", &["20000", "--max-policy-bytes"]),
        (upload("bad name", &good, json!({})), 422, "name", &["policy:NAME"]),
        (upload("dec", &good, json!({"decode": "greedy"})), 422, "decode", &["greedy", "argmax"]),
        (upload("zero", &good, json!({"pursuers": 0})), 422, "pursuers", &["at least 1"]),
        (upload("extra", &good, json!({"weights": 1})), 422, "weights", &["unknown field"]),
        (json!({"name": "b64", "model": "not base64!"}), 422, "model", &["base64"]),
        (json!({"name": "none"}), 422, "model", &["required"]),
        (json!({"model": encoded(&good)}), 422, "name", &["required"]),
    ];
    for (body, status, field, words) in cases {
        let (got, answer) = post(&c, s.url("/v1/policies"), &body).await;
        assert_eq!(got, status, "{answer}");
        assert_eq!(answer["error"]["field"], field, "{answer}");
        let message = answer["error"]["message"].as_str().unwrap();
        assert!(words.iter().all(|w| message.contains(w)), "{field}: {message}");
    }
    // A body beyond the largest model's base64 is not read at all.
    let huge = json!({"name": "huge", "model": "A".repeat(120_000)});
    let (status, answer) = post(&c, s.url("/v1/policies"), &huge).await;
    assert_eq!(status, 413, "{answer}");
    // Writes from another site stay refused; a body that is not JSON too.
    let r = c.post(s.url("/v1/policies")).header("origin", "http://evil.example").json(&upload("x", &good, json!({})));
    assert_eq!(exchange(r).await.status().as_u16(), 403);
    let r = c.post(s.url("/v1/policies")).header("content-type", "application/octet-stream").body(good.clone());
    assert_eq!(exchange(r).await.status().as_u16(), 415);
    assert_eq!(db_policies(&db).await, 0, "no refused model was stored");

    let (status, stored) = post(&c, s.url("/v1/policies"), &upload("good", &good, json!({}))).await;
    assert_eq!(status, 201, "{stored}");
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let (_, health) = get(&c, s.url("/healthz")).await;
    assert_eq!(health["status"], "ok");
}

crate::on_both_backends!(bad_models_are_refused: bad_models_are_refused_naming_what_is_wrong_on_sqlite, bad_models_are_refused_naming_what_is_wrong_on_postgres);

/// A network that never decides: every output NaN.
fn nan_model(inputs: usize) -> Vec<u8> {
    use pegq::engine::policy::onnx_build::{feed_forward, Dense};
    let layer = Dense { inputs, outputs: 4, weights: vec![0.0; inputs * 4], bias: vec![f32::NAN; 4] };
    feed_forward(Some(inputs), &[layer])
}

/// `pegq eval --policy FILE` on the same games: the CLI's report.
fn cli_with_policy(dir: &std::path::Path, model: &[u8], methods: &str, episodes: u64, seed: u64) -> Value {
    let path = dir.join("policy.onnx");
    std::fs::write(&path, model).unwrap();
    let (episodes, seed) = (episodes.to_string(), seed.to_string());
    cli_json(&[
        "eval",
        "--policy",
        path.to_str().unwrap(),
        "--methods",
        methods,
        "--pursuers",
        "2",
        "--episodes",
        &episodes,
        "--seed",
        &seed,
        "--json",
        "--quiet",
    ])
}

async fn plays_beside_the_methods(db: TestDb) {
    let s = db.start(&[], &[]);
    let c = client();
    let dir = tempfile::tempdir().unwrap();
    let model = random_network(&[14, 16, 4], 11, false);
    let mlp = uploaded(&c, &s, "mlp", &model).await;
    let nan = uploaded(&c, &s, "nan", &nan_model(14)).await;
    let params = json!({"methods": ["m2", "seek"], "policies": [mlp, nan], "pursuers": 2, "episodes": 60, "seed": 5});
    let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": params})).await;
    assert_eq!(status, 202, "{job}");
    assert_eq!(job["progress"]["total"], 180, "60 games of the job's own evaluation and of each policy's");
    let named: Vec<&str> =
        job["params"]["policies"].as_array().unwrap().iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(named, ["mlp", "nan"]);
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["progress"]["done"], 180);
    let (_, e) = get(&c, s.url(&format!("/v1/evaluations/{}", job["result"]["evaluation_id"]))).await;
    let methods = e["methods"].as_object().unwrap();
    let labels: Vec<&str> = methods.keys().map(String::as_str).collect();
    assert_eq!(labels, ["m2", "policy:mlp", "policy:nan", "seek"], "{e}");
    assert_eq!(e["partial"], false);

    // The same games as the CLI's, for the policy as for the methods.
    let cli = cli_with_policy(dir.path(), &model, "m2,seek", 60, 5);
    assert_eq!(e["methods"]["policy:mlp"], cli["methods"]["policy"], "the server's policy differs from the CLI's");
    assert_eq!(e["methods"]["m2"], cli["methods"]["m2"]);
    assert_eq!(e["methods"]["seek"], cli["methods"]["seek"]);
    // A network that never decides makes every one of its games invalid, and no one else's.
    assert_eq!(e["methods"]["policy:nan"]["invalid"]["count"], 60, "{e}");
    assert_eq!(e["methods"]["policy:nan"]["captured"]["count"], 0);
    assert!(e["methods"]["m2"].get("invalid").is_none(), "{e}");

    // Every pair of the four, for both outcomes, on the same games, Holm-adjusted.
    let paired = e["paired"].as_array().unwrap();
    assert_eq!(paired.len(), 6 * 2, "{e}");
    let test = paired
        .iter()
        .find(|t| t["a"] == "m2" && t["b"] == "policy:mlp" && t["outcome"] == "captured")
        .unwrap_or_else(|| panic!("no m2 vs policy:mlp test: {paired:?}"));
    let (m2_captured, mlp_captured) = (
        cli["methods"]["m2"]["captured"]["count"].as_i64().unwrap(),
        cli["methods"]["policy"]["captured"]["count"].as_i64().unwrap(),
    );
    let (a_only, b_only) = (test["a_only"].as_i64().unwrap(), test["b_only"].as_i64().unwrap());
    assert_eq!(a_only - b_only, m2_captured - mlp_captured, "discordant counts differ by the captures' difference");
    assert!(paired.iter().all(|t| t["p_holm"].as_f64().unwrap() >= t["p_value"].as_f64().unwrap()));

    // Each policy's own evaluation is one of the job's, on the same games.
    let (_, listing) = get(&c, s.url("/v1/evaluations")).await;
    let of_mlp = listing["evaluations"].as_array().unwrap().iter().find(|x| x["policy_id"] == mlp).unwrap().clone();
    assert_eq!(
        (of_mlp["job_id"].clone(), of_mlp["methods"]["policy"].clone()),
        (job["id"].clone(), cli["methods"]["policy"].clone())
    );
    let svg = exchange(c.get(s.url(&format!("/v1/evaluations/{}/rates.svg", e["id"])))).await.text();
    assert!(svg.contains("Policy:mlp") && svg.contains("Policy:nan"), "the rates chart shows the policies");

    // One CSV row per game, the policies' columns beside the methods'.
    let csv_url = |query: &str| s.url(&format!("/v1/evaluations/{}/episodes.csv{query}", e["id"]));
    let csv = exchange(c.get(csv_url(""))).await.text();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 60, "{csv}");
    let column = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name}: {header:?}"));
    let (mlp_outcome, nan_outcome) = (column("policy:mlp_outcome"), column("policy:nan_outcome"));
    assert!(rows.iter().all(|r| r[nan_outcome] == "invalid"));
    let csv_captures = rows.iter().filter(|r| r[mlp_outcome] == "captured").count() as i64;
    assert_eq!(csv_captures, mlp_captured, "the CSV's games are the statistics' games");
    let some = exchange(c.get(csv_url("?method=policy:mlp,m2"))).await.text();
    assert!(
        some.lines()
            .next()
            .unwrap()
            .ends_with("policy:mlp_outcome,policy:mlp_stages,policy:mlp_final_time,m2_outcome,m2_stages,m2_final_time"),
        "{some}"
    );
    let r = exchange(c.get(csv_url("?method=policy:absent"))).await;
    assert_eq!(r.status().as_u16(), 422);
    // A policy's own evaluation lists and replays its games.
    let (status, games) = get(&c, s.url(&format!("/v1/evaluations/{}/episodes?limit=5", of_mlp["id"]))).await;
    assert_eq!((status, games["episodes"].as_array().unwrap().len()), (200, 5), "{games}");
    let (status, replay) = get(&c, s.url(&format!("/v1/evaluations/{}/episodes/3/trajectory", of_mlp["id"]))).await;
    assert_eq!(status, 200, "{replay}");

    // Refused: an unknown policy, one of other games, one twice.
    let other = uploaded(&c, &s, "three", &random_network(&[17, 4], 1, false)).await;
    for (policies, words) in [
        (json!([999]), "no policy with id 999"),
        (json!([other]), "plays games of 3 pursuers; this evaluation's have 2"),
        (json!([mlp, mlp]), "more than once"),
    ] {
        let body = json!({"kind": "evaluate", "params": {"pursuers": 2, "policies": policies}});
        let (status, answer) = post(&c, s.url("/v1/jobs"), &body).await;
        assert_eq!((status, answer["error"]["field"].as_str()), (422, Some("policies")), "{answer}");
        assert!(answer["error"]["message"].as_str().unwrap().contains(words), "{answer}");
    }
}

crate::on_both_backends!(plays_beside_the_methods: a_policy_plays_beside_the_methods_on_the_same_games_on_sqlite, a_policy_plays_beside_the_methods_on_the_same_games_on_postgres);

/// PostgreSQL workers share an evaluation with a policy by its units, each reading the model
/// from the database, and the results are the single-process CLI's bit for bit.
#[tokio::test(flavor = "multi_thread")]
async fn workers_share_a_policys_evaluation_and_match_the_cli() {
    let Some(pg) = PgTestDb::fresh().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let api = ServerProcess::start_postgres(&pg, &dir.path().join("api.log"), &["--api-only"], &[]);
    let c = client();
    let model = random_network(&[14, 32, 32, 4], 4, true);
    let body = upload("shared", &model, json!({"pursuers": 2, "decode": "sample"}));
    let (status, policy) = post(&c, api.url("/v1/policies"), &body).await;
    assert_eq!(status, 201, "{policy}");
    let params = json!({"methods": ["seek"], "policies": [policy["id"]], "pursuers": 2, "grid": 4, "max_time": 3, "episodes": 20000, "seed": 9});
    let (status, job) = post(&c, api.url("/v1/jobs"), &json!({"kind": "evaluate", "params": params})).await;
    assert_eq!(status, 202, "{job}");
    let workers: Vec<WorkerProcess> = (0..2)
        .map(|k| {
            WorkerProcess::start(&pg.url, &format!("w{k}"), &dir.path().join(format!("w{k}.log")), &["--threads", "1"])
        })
        .collect();
    let job = wait_finished(&c, &api, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let sharing = pg.scalar("SELECT COUNT(DISTINCT worker_id) FROM units").await;
    assert_eq!(sharing, 2, "both workers computed units of the evaluation");
    assert_eq!(pg.count("episodes").await, 2 * 20000, "every game of both evaluations stored once");
    let (_, e) = get(&c, api.url(&format!("/v1/evaluations/{}", job["result"]["evaluation_id"]))).await;
    let path = dir.path().join("shared.onnx");
    std::fs::write(&path, &model).unwrap();
    let cli = cli_json(&[
        "eval",
        "--policy",
        path.to_str().unwrap(),
        "--policy-pursuers",
        "2",
        "--decode",
        "sample",
        "--methods",
        "seek",
        "--pursuers",
        "2",
        "--grid",
        "4",
        "--max-time",
        "3",
        "--episodes",
        "20000",
        "--seed",
        "9",
        "--json",
        "--quiet",
    ]);
    assert_eq!(e["methods"]["policy:shared"], cli["methods"]["policy"], "the workers' policy differs from the CLI's");
    assert_eq!(e["methods"]["seek"], cli["methods"]["seek"]);
    for w in workers {
        assert!(w.terminate().success());
    }
}

/// The promises of every cell of evaluations hold for a policy's: SIGKILL mid-run resumes to
/// the uninterrupted statistics with every game stored once, and a cancel keeps every game
/// computed, with the job's progress what it kept, never going back.
async fn resume_and_cancel(db: TestDb) {
    let c = client();
    let dir = tempfile::tempdir().unwrap();
    let model = random_network(&[14, 16, 4], 5, false);
    let args = ["--workers", "2", "--lease-seconds", "1"];
    let s = db.start(&args, &[]);
    let policy = uploaded(&c, &s, "resumed", &model).await;
    let params = json!({"methods": ["seek"], "policies": [policy], "pursuers": 2, "grid": 3, "max_time": 3, "episodes": 12000, "seed": 5});
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": params})).await;
    let id = job["id"].as_i64().unwrap();
    let running = wait_for(&c, &s, id, |j| j["progress"]["done"].as_u64().unwrap() >= 4000).await;
    assert_eq!(running["status"], "running", "the job finished before the kill; make it longer: {running}");
    s.kill();
    let s = db.start(&args, &[]);
    let job = wait_finished(&c, &s, id).await;
    assert_eq!((job["status"].as_str(), job["progress"]["done"].as_u64()), (Some("succeeded"), Some(24000)), "{job}");
    assert!(job["progress"]["done"].as_u64() >= running["progress"]["done"].as_u64());
    let (_, e) = get(&c, s.url(&format!("/v1/evaluations/{}", job["result"]["evaluation_id"]))).await;
    let path = dir.path().join("resumed.onnx");
    std::fs::write(&path, &model).unwrap();
    let cli = cli_json(&[
        "eval",
        "--policy",
        path.to_str().unwrap(),
        "--methods",
        "seek",
        "--pursuers",
        "2",
        "--grid",
        "3",
        "--max-time",
        "3",
        "--episodes",
        "12000",
        "--seed",
        "5",
        "--json",
        "--quiet",
    ]);
    assert_eq!(e["methods"]["policy:resumed"], cli["methods"]["policy"], "the resumed policy differs");
    assert_eq!(e["methods"]["seek"], cli["methods"]["seek"]);
    assert_eq!(db.scalar("SELECT COUNT(*) FROM episodes").await, 2 * 12000, "every game stored once");

    let longer =
        json!({"methods": ["seek"], "policies": [policy], "pursuers": 2, "grid": 10, "episodes": 200000, "seed": 6});
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": longer})).await;
    let id = job["id"].as_i64().unwrap();
    let before = wait_for(&c, &s, id, |j| j["progress"]["done"].as_u64().unwrap() >= 3000).await;
    assert_eq!(before["status"], "running", "{before}");
    let (status, _) = post(&c, s.url(&format!("/v1/jobs/{id}/cancel")), &json!({})).await;
    assert_eq!(status, 202);
    let job = wait_finished(&c, &s, id).await;
    assert_eq!(job["status"], "cancelled", "{job}");
    let done = job["progress"]["done"].as_u64().unwrap();
    assert!(done >= before["progress"]["done"].as_u64().unwrap(), "progress went back: {before} then {job}");
    let (_, e) = get(&c, s.url(&format!("/v1/evaluations/{}", job["result"]["evaluation_id"]))).await;
    assert_eq!(e["partial"], true);
    let kept = e["methods"]["seek"]["episodes"].as_u64().unwrap()
        + e["methods"]["policy:resumed"]["episodes"].as_u64().unwrap();
    assert_eq!(kept, done, "its progress is what it kept: {e}");
    let stored = db
        .scalar(&format!(
            "SELECT COUNT(*) FROM episodes e JOIN evaluations v ON v.id = e.evaluation_id WHERE v.job_id = {id}"
        ))
        .await;
    assert_eq!(stored as u64, kept, "every kept game is stored once");
}

crate::on_both_backends!(resume_and_cancel: a_policys_evaluation_resumes_exactly_and_keeps_its_work_on_cancel_on_sqlite, a_policys_evaluation_resumes_exactly_and_keeps_its_work_on_cancel_on_postgres);
