//! The open arena and walls on every path: an evaluation, a training, a study that varies the
//! arena (and trains in it), the command line and the stored params all name it; a walled
//! game keeps every player in the square, an open one does not, and both replay the same.

mod common;

use common::*;
use serde_json::{json, Value};

/// Table II's setting, where linear M-1 runs out of the square.
fn table2(arena: &str, methods: &[&str]) -> Value {
    json!({"methods": methods, "pursuers": 4, "evader_speed": 1.0, "grid": 10.0, "episodes": 200, "seed": 0,
           "arena": arena})
}

/// Every position of a replayed game, evader's and pursuers'.
fn positions(trajectory: &Value) -> Vec<[f64; 2]> {
    let t = &trajectory["trajectory"];
    let point = |p: &Value| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()];
    let evader = t["evader"].as_array().unwrap().iter().map(point);
    let pursuers =
        t["pursuers"].as_array().unwrap().iter().flat_map(|frame| frame.as_array().unwrap().iter().map(point));
    evader.chain(pursuers).collect()
}

async fn evaluated(c: &reqwest::Client, s: &ServerProcess, params: &Value) -> Value {
    let (status, job) = post(c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": params})).await;
    assert_eq!(status, 202, "{job}");
    let job = wait_finished(c, s, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    get(c, s.url(&format!("/v1/evaluations/{}", job["result"]["evaluation_id"]))).await.1
}

#[tokio::test(flavor = "multi_thread")]
async fn walls_hold_on_every_path_and_open_games_are_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();

    // M-1 trained in a walled unit arena: the training's params say so.
    let train = json!({"arena": "walled", "evader_speed": 1.0, "episodes": 300, "seed": 1});
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": train})).await;
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    assert_eq!((job["status"].as_str(), job["params"]["arena"].as_str()), (Some("succeeded"), Some("walled")), "{job}");
    let weights_id = job["result"]["weights_id"].as_i64().unwrap();

    // The same games, open and walled.
    let mut open = table2("open", &["m1", "m2"]);
    open["weights_id"] = json!(weights_id);
    let mut walled = open.clone();
    walled["arena"] = json!("walled");
    let (open_e, walled_e) = (evaluated(&c, &s, &open).await, evaluated(&c, &s, &walled).await);
    assert_eq!(walled_e["params"]["arena"], "walled");
    assert!(open_e["params"].get("arena").is_none(), "an open spec stores no arena: {}", open_e["params"]);
    let timeouts = |e: &Value| e["methods"]["m1"]["timeout"]["count"].as_u64().unwrap();
    assert!(timeouts(&open_e) > 0, "M-1 runs out of the open square: {}", open_e["methods"]["m1"]);
    assert!(timeouts(&walled_e) < timeouts(&open_e), "walls end its flights: {}", walled_e["methods"]["m1"]);

    // Replays: a walled game never leaves [0, 10]^2; an open game that timed out does.
    let (_, page) =
        get(&c, s.url(&format!("/v1/evaluations/{}/episodes?method=m1&outcome=timeout&limit=1", open_e["id"]))).await;
    let index = page["episodes"][0]["index"].as_u64().unwrap();
    let inside = |p: &[f64; 2]| (0.0..=10.0).contains(&p[0]) && (0.0..=10.0).contains(&p[1]);
    let url = |e: &Value| s.url(&format!("/v1/evaluations/{}/episodes/{index}/trajectory?method=m1", e["id"]));
    let (_, played_open) = get(&c, url(&open_e)).await;
    let (_, played_walled) = get(&c, url(&walled_e)).await;
    assert!(!positions(&played_open).iter().all(inside), "the open game leaves the square");
    assert!(positions(&played_walled).iter().all(inside), "the walled game stays in it");
    assert_eq!(played_open["initial_conditions"], played_walled["initial_conditions"], "the same game");

    // The command line plays the same walled games to the same numbers.
    let cli = cli_eval(&table2("walled", &["m2", "m3"]));
    let served = evaluated(&c, &s, &table2("walled", &["m2", "m3"])).await;
    for m in ["m2", "m3"] {
        assert_eq!(cli["methods"][m]["captured"], served["methods"][m]["captured"], "{m}");
    }

    // A study varying the arena, training in walls: a cell per arena, its games in episodes.csv.
    let study = json!({"name": "walls", "episodes": 100, "seed": 2, "methods": ["m1", "m2"],
        "game": {"pursuers": 4, "evader_speed": 1.0, "grid": 10.0}, "vary": {"arena": ["open", "walled"]},
        "train": {"seeds": 1, "episodes": 100, "evader_speed": 1.0, "arena": "walled"}});
    let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "study", "params": study})).await;
    assert_eq!(status, 202, "{job}");
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let id = job["result"]["study_id"].as_i64().unwrap();
    let (_, st) = get(&c, s.url(&format!("/v1/studies/{id}"))).await;
    let settings: Vec<&Value> = st["cells"].as_array().unwrap().iter().map(|c| &c["setting"]["arena"]).collect();
    assert_eq!(settings, [&json!("open"), &json!("walled")]);
    let csv = exchange(c.get(s.url(&format!("/v1/studies/{id}/episodes.csv")))).await.text();
    assert!(csv.starts_with("cell,arena,index,"), "{}", &csv[..80]);
    assert_eq!(csv.lines().filter(|l| l.starts_with("1,walled,")).count(), 100);

    // A bad arena is named.
    let (status, err) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": {"arena": "round"}})).await;
    assert_eq!((status, err["error"]["field"].as_str()), (422, Some("arena")), "{err}");
}
