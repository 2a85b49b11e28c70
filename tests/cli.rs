//! The `pegq` binary as a user runs it.

use std::process::{Command, Output};

fn pegq(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pegq")).args(args).output().expect("the pegq binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn solve_game_prints_value_and_strategies() {
    let out = pegq(&["solve-game", "--matrix", "[[3,1],[0,2]]"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert!((v["value"].as_f64().unwrap() - 1.5).abs() < 1e-12);
    assert_eq!(v["row_strategy"], serde_json::json!([0.5, 0.5]));
    assert_eq!(v["col_strategy"], serde_json::json!([0.25, 0.75]));
    // A larger game takes the LP path.
    let out = pegq(&["solve-game", "--matrix", "[[0,1,-1],[-1,0,1],[1,-1,0]]"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert!(v["value"].as_f64().unwrap().abs() < 1e-8);
}

#[test]
fn solve_game_rejects_bad_matrices() {
    for (matrix, needle) in [
        ("[[1,2],[3]]", "ragged"),
        ("[]", "empty"),
        ("[[1,NaN]]", "--matrix"),
        ("not json", "--matrix"),
        ("[[1e999]]", "--matrix"),
    ] {
        let out = pegq(&["solve-game", "--matrix", matrix]);
        assert!(!out.status.success(), "{matrix} should fail");
        assert!(stderr(&out).contains(needle), "{matrix}: {}", stderr(&out));
    }
}

#[test]
fn eval_json_has_the_server_shape() {
    let out = pegq(&[
        "eval",
        "--methods",
        "m2,m3",
        "--pursuers",
        "3",
        "--grid",
        "2",
        "--episodes",
        "20",
        "--seed",
        "7",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    for method in ["m2", "m3"] {
        let s = &v["methods"][method];
        assert_eq!(s["episodes"], 20);
        let counts: u64 = ["captured", "reached", "timeout"].iter().map(|k| s[k]["count"].as_u64().unwrap()).sum();
        assert_eq!(counts, 20);
        let rate = s["captured"]["rate"].as_f64().unwrap();
        let ci = s["captured"]["ci95"].as_array().unwrap();
        assert!(ci[0].as_f64().unwrap() <= rate && rate <= ci[1].as_f64().unwrap());
        assert!(s["mean_stages"].as_f64().unwrap() > 0.0);
    }
    let dominated = &v["target_dominated"];
    assert!(dominated["count"].as_u64().unwrap() <= 20);
    assert_eq!(dominated["rate"].as_f64().unwrap(), dominated["count"].as_f64().unwrap() / 20.0);
}

#[test]
fn every_pursuit_law_runs_and_intercepting_pursuers_capture_more() {
    let capture = |law: &str| {
        let out = pegq(&[
            "eval",
            "--methods",
            "seek",
            "--pursuers",
            "3",
            "--grid",
            "3",
            "--episodes",
            "400",
            "--pursuit",
            law,
            "--json",
        ]);
        assert!(out.status.success(), "{law}: {}", stderr(&out));
        let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
        (v["methods"]["seek"]["captured"]["count"].as_u64().unwrap(), v["target_dominated"]["count"].as_u64().unwrap())
    };
    let (relay, dominated) = capture("relay");
    let (relay_intercept, same) = capture("relay_intercept");
    let (all, _) = capture("all_pursue");
    let (all_intercept, _) = capture("all_intercept");
    // Against an evader that runs straight at its target, leading it beats chasing it.
    assert!(relay_intercept > relay, "{relay_intercept} vs {relay}");
    assert!(all_intercept >= all, "{all_intercept} vs {all}");
    // The target-dominated share depends on the games alone.
    assert_eq!(dominated, same);
    let out = pegq(&["eval", "--pursuit", "swarm"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("relay_intercept"), "{}", stderr(&out));
}

#[test]
fn study_runs_from_a_spec_file_and_writes_csv() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("study.json");
    std::fs::write(
        &spec,
        r#"{"episodes": 200, "methods": ["m2", "seek"], "vary": {"pursuers": [1, 2], "pursuit": ["relay", "all_pursue"]},
            "game": {"grid": 3}}"#,
    )
    .unwrap();
    let csv = dir.path().join("cells.csv");
    let paired = dir.path().join("paired.csv");
    let pictures = dir.path().join("pictures");
    let out = pegq(&[
        "study",
        "--spec",
        spec.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
        "--paired-csv",
        paired.to_str().unwrap(),
        "--svg",
        pictures.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    assert!(text.contains("Cell 1: pursuers = 1, pursuit = \"all_pursue\""), "{text}");
    assert!(text.contains("m2 vs seek captured"), "{text}");
    let rows = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(rows.lines().count(), 1 + 4 * 2);
    // A paired test a row: m2 against seek, captured and reached, in each of 4 cells.
    let tests = std::fs::read_to_string(&paired).unwrap();
    assert_eq!(tests.lines().count(), 1 + 4 * 2);
    assert!(tests.lines().next().unwrap().contains(",p_value,p_holm,"));
    // The pictures the server draws: a plot per varied parameter and outcome, and heatmaps.
    for (file, must) in [
        ("pursuit-captured.svg", vec!["relay", "all_pursue", "pursuers = 2", "seek"]),
        ("pursuers-reached.svg", vec!["pursuit = relay", "m2"]),
        ("heatmap-captured.svg", vec!["pursuers", "pursuit"]),
    ] {
        let svg = std::fs::read_to_string(pictures.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        let doc = roxmltree::Document::parse(&svg).expect("valid SVG");
        let texts: Vec<&str> = doc.descendants().filter(|n| n.has_tag_name("text")).filter_map(|n| n.text()).collect();
        for m in must {
            assert!(texts.iter().any(|t| t.trim() == m), "{file}: {m} in {texts:?}");
        }
    }
    // Bad specs exit 2 naming the field.
    std::fs::write(&spec, r#"{"vary": {"pursuers": 3}}"#).unwrap();
    let out = pegq(&["study", "--spec", spec.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("vary.pursuers"), "{}", stderr(&out));
}

#[test]
fn eval_is_the_same_for_any_thread_count() {
    let args = ["eval", "--methods", "m3", "--pursuers", "4", "--episodes", "30", "--seed", "3", "--json"];
    let one = pegq(&[&args[..], &["--threads", "1"]].concat());
    let two = pegq(&[&args[..], &["--threads", "2"]].concat());
    assert!(one.status.success() && two.status.success());
    let parse = |o: &Output| serde_json::from_str::<serde_json::Value>(&stdout(o)).unwrap();
    let (one, two) = (parse(&one), parse(&two));
    // The statistics are deterministic; the measured decision time is not.
    assert_eq!(one["methods"], two["methods"]);
    assert!(one["decision_time_us"]["m3"].as_f64().unwrap() > 0.0);
}

#[test]
fn eval_table_lists_every_method() {
    let out = pegq(&["eval", "--methods", "m3,seek", "--episodes", "10", "--grid", "3"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let table = stdout(&out);
    for needle in ["M-3", "Seek", "Evader captured", "Target reached", "Timeout", "Mean stages", "Decision (us/stage)"]
    {
        assert!(table.contains(needle), "{table}");
    }
}

#[test]
fn eval_rejects_bad_values_naming_the_flag() {
    for (args, needle) in [
        (vec!["--pursuers", "0"], "--pursuers"),
        (vec!["--evader-speed", "0"], "--evader-speed"),
        (vec!["--pursuer-speed", "-1"], "--pursuer-speed"),
        (vec!["--dt", "0"], "--dt"),
        (vec!["--dt", "NaN"], "--dt"),
        (vec!["--capture-radius", "inf"], "--capture-radius"),
        (vec!["--episodes", "0"], "--episodes"),
        (vec!["--methods", "m7"], "m7"),
        (vec!["--pursuit", "swarm"], "swarm"),
        (vec!["--threads", "0"], "--threads"),
        (vec!["--pursuers", "2", "--pursuer-speeds", "1,1,1"], "--pursuer-speeds"),
    ] {
        let out = pegq(&[&["eval", "--episodes", "1"][..], &args].concat());
        assert!(!out.status.success(), "{args:?} should fail");
        assert!(stderr(&out).contains(needle), "{args:?}: {}", stderr(&out));
    }
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("pegq-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn train_then_evaluate_m1_from_the_weights_file() {
    let dir = temp_dir("train");
    let weights = dir.join("weights.json");
    let out = pegq(&[
        "train",
        "--evader-speed",
        "0.9",
        "--episodes",
        "100",
        "--seed",
        "1",
        "--out",
        weights.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stdout(&out).contains("weights w = ["), "{}", stdout(&out));
    let file: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&weights).unwrap()).unwrap();
    assert_eq!(file["w"].as_array().unwrap().len(), 4);
    assert_eq!(file["params"]["game"]["evader_speed"], 0.9);
    assert_eq!(file["params"]["gamma"], 0.9);
    assert_eq!(file["log"].as_array().unwrap().len() as u64, file["episodes"].as_u64().unwrap());
    // Training is reproducible: the same seed writes the same weights.
    let again = pegq(&["train", "--evader-speed", "0.9", "--episodes", "100", "--seed", "1", "--json"]);
    let again: serde_json::Value = serde_json::from_str(&stdout(&again)).unwrap();
    assert_eq!(again["w"], file["w"]);

    let out = pegq(&[
        "eval",
        "--methods",
        "m1,m2,m3",
        "--weights",
        weights.to_str().unwrap(),
        "--grid",
        "3",
        "--episodes",
        "10",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    for m in ["m1", "m2", "m3"] {
        assert_eq!(v["methods"][m]["episodes"], 10);
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn m1_without_weights_and_bad_training_values_are_errors() {
    let out = pegq(&["eval", "--methods", "m1", "--episodes", "1"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--weights"), "{}", stderr(&out));
    let out = pegq(&["eval", "--methods", "m1", "--weights", "/nonexistent/w.json"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("/nonexistent/w.json"), "{}", stderr(&out));
    for (flag, value) in [("--gamma", "1.5"), ("--alpha", "-0.1"), ("--beta-final", "0.95"), ("--episodes", "0")] {
        let out = pegq(&["train", flag, value]);
        assert!(!out.status.success(), "{flag} {value}");
        assert!(stderr(&out).contains(flag), "{flag}: {}", stderr(&out));
    }
}

#[test]
fn fig3_scenario_writes_trajectories() {
    let dir = temp_dir("fig3");
    let path = dir.join("trajectory.json");
    let out = pegq(&[
        "eval",
        "--scenario",
        "fig3",
        "--methods",
        "m2,m3",
        "--evader-speed",
        "1",
        "--trajectory",
        path.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stdout(&out).contains("N = 4"), "{}", stdout(&out));
    let t: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    for m in ["m2", "m3"] {
        let evader = t[m]["trajectory"]["evader"].as_array().unwrap();
        assert_eq!(evader[0], serde_json::json!([4.0, 4.0]));
        assert_eq!(evader.len() as u64, t[m]["stages"].as_u64().unwrap() + 1);
    }
    // A scenario fixes the number of pursuers.
    let out = pegq(&["eval", "--scenario", "fig3", "--pursuers", "3"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--pursuers"), "{}", stderr(&out));
    // Initial conditions from a file.
    let ic = dir.join("ic.json");
    std::fs::write(&ic, r#"{"evader":[1,1],"pursuers":[[2,2],[0,3]],"target":[3,0]}"#).unwrap();
    let out =
        pegq(&["eval", "--initial-conditions", ic.to_str().unwrap(), "--methods", "m3", "--episodes", "3", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(v["methods"]["m3"]["episodes"], 3);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn reproduce_prints_both_tables_beside_the_paper() {
    let out = pegq(&["reproduce", "--episodes", "20", "--training-episodes", "40", "--train-seeds", "2"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    for needle in ["Table I", "Table II", "89.51%", "87.51%", "Timeout", "training seed 1"] {
        assert!(text.contains(needle), "{needle} missing from\n{text}");
    }
}

#[test]
fn reproduce_readings_reads_both_tables_under_every_pursuit_law() {
    let args = ["reproduce", "--readings", "--episodes", "30", "--training-episodes", "40", "--train-seeds", "2"];
    let out = pegq(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    for needle in ["Table I", "Table II", "relay_intercept", "all_intercept", "target-dominated", "89.51%", "McNemar"] {
        assert!(text.contains(needle), "{needle} missing from\n{text}");
    }
    let out = pegq(&[&args[..], &["--json"]].concat());
    let tables: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(tables.as_array().map(Vec::len), Some(2), "both tables");
    for table in tables.as_array().unwrap() {
        let cells = table["cells"].as_array().unwrap();
        let laws: Vec<&str> = cells.iter().map(|c| c["setting"]["pursuit"].as_str().unwrap()).collect();
        assert_eq!(laws, ["relay", "all_pursue", "relay_intercept", "all_intercept"]);
        // One game set for all laws: the target-dominated share is the same in every cell.
        assert!(cells.iter().all(|c| c["target_dominated"] == cells[0]["target_dominated"]));
        for cell in cells {
            assert_eq!(cell["methods"]["m1"]["per_seed"].as_array().unwrap().len(), 2);
            assert!(cell["methods"]["seek"]["episodes"] == 30);
        }
    }
    let out = pegq(&["reproduce", "--readings", "--training-episodes", "0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("--training-episodes"), "{}", stderr(&out));
}

#[test]
fn faster_pursuers_never_capture_less_with_the_continuous_check() {
    let captured = |speed: &str, check: &str| {
        let out = pegq(&[
            "eval",
            "--methods",
            "seek",
            "--pursuer-speed",
            speed,
            "--episodes",
            "200",
            "--capture-check",
            check,
            "--json",
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
        assert_eq!(v["params"]["capture_check"], check);
        v["methods"]["seek"]["captured"]["count"].as_u64().unwrap()
    };
    let speeds = ["1", "2", "5", "10", "50", "100", "1000"];
    let continuous: Vec<u64> = speeds.iter().map(|v| captured(v, "continuous")).collect();
    assert!(continuous.windows(2).all(|w| w[0] <= w[1]), "{continuous:?}");
    assert_eq!(*continuous.last().unwrap(), 200, "a pursuer 1000 times faster always catches the evader");
    // At the paper's letter a fast pursuer steps past the evader: capture falls with speed.
    let sampled: Vec<u64> = speeds.iter().map(|v| captured(v, "sampled")).collect();
    assert!(sampled[6] < sampled[2], "{sampled:?}");
    // A coarse step no longer times games out: arrival is found within the step.
    let out = pegq(&["eval", "--methods", "seek", "--dt", "0.5", "--episodes", "200", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(v["methods"]["seek"]["timeout"]["count"], 0);
    // A step longer than the time bound is refused.
    let out = pegq(&["eval", "--dt", "100", "--max-time", "1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("--dt"), "{}", stderr(&out));
}

#[test]
fn eval_and_bench_draw_their_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let (json, svg) = (dir.path().join("fig3.json"), dir.path().join("fig3.svg"));
    let out = pegq(&[
        "eval",
        "--scenario",
        "fig3",
        "--methods",
        "m2,m3",
        "--evader-speed",
        "1",
        "--trajectory",
        json.to_str().unwrap(),
        "--svg",
        svg.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = std::fs::read_to_string(&svg).unwrap();
    let doc = roxmltree::Document::parse(&text).expect("an SVG document");
    let evader_paths =
        doc.descendants().filter(|n| n.has_tag_name("polyline") && n.attribute("stroke") == Some("#4DAF4A")).count();
    assert_eq!(evader_paths, 2, "one panel per method");
    let cost = dir.path().join("cost.svg");
    let out = pegq(&[
        "bench",
        "--decisions",
        "20",
        "--episodes",
        "2",
        "--pursuers",
        "1,3",
        "--learner-episodes",
        "30",
        "--svg",
        cost.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stdout(&out).contains("mlp [32, 32] relu") && stdout(&out).contains("vs linear"), "{}", stdout(&out));
    let text = std::fs::read_to_string(&cost).unwrap();
    roxmltree::Document::parse(&text).expect("an SVG document");
    assert!(text.contains("M-1") && text.contains("M-2") && text.contains("M-3"));
}

#[test]
fn progress_bars_show_on_a_terminal_only() {
    // Off a terminal: nothing on stderr.
    let args = ["eval", "--methods", "m3", "--pursuers", "3", "--grid", "4", "--episodes", "5000"];
    let out = pegq(&args);
    assert!(out.status.success());
    assert!(out.stderr.is_empty(), "{}", stderr(&out));
    // On a pseudo-terminal (util-linux `script`): a bar with episodes and the rate, unless --quiet.
    let on_terminal = |extra: &str| {
        let command = format!("{} {} {extra}", env!("CARGO_BIN_EXE_pegq"), args.join(" "));
        let out = Command::new("script").args(["-qec", &command, "/dev/null"]).output().expect("script runs");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let shown = on_terminal("");
    assert!(shown.contains("/5,000 episodes") && shown.contains("/s"), "{shown}");
    assert!(shown.contains("Outcome of games"));
    let quiet = on_terminal("--quiet");
    assert!(!quiet.contains("/5,000 episodes"), "{quiet}");
    assert!(quiet.contains("Outcome of games"));
}

#[test]
fn a_network_trains_reproducibly_and_m1_plays_it_from_the_file() {
    let dir = temp_dir("mlp");
    let (a, b) = (dir.join("a.json"), dir.join("b.json"));
    let args =
        ["train", "--q", "mlp", "--hidden", "8,8", "--target-sync", "50", "--optimizer", "adam", "--alpha", "0.01"];
    for path in [&a, &b] {
        let out = pegq(&[&args[..], &["--episodes", "20", "--seed", "4", "--out", path.to_str().unwrap()]].concat());
        assert!(out.status.success(), "{}", stderr(&out));
        assert!(stdout(&out).contains("network q = mlp [8, 8]"), "{}", stdout(&out));
    }
    let file: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&a).unwrap()).unwrap();
    assert_eq!(file["q"]["kind"], "mlp");
    assert_eq!(file["q"]["layers"].as_array().unwrap().len(), 3);
    assert_eq!(file["params"]["q"], "mlp");
    assert_eq!(file["params"]["target_sync"], 50);
    assert!(file["log"].as_array().unwrap().iter().all(|e| e["loss"].is_number() && e.get("weights").is_none()));
    // The same seed writes the same network.
    assert_eq!(std::fs::read_to_string(&a).unwrap(), std::fs::read_to_string(&b).unwrap());

    let out = pegq(&[
        "eval",
        "--methods",
        "m1,m2",
        "--weights",
        a.to_str().unwrap(),
        "--episodes",
        "20",
        "--grid",
        "3",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(v["methods"]["m1"]["episodes"], 20);
    // pegq bench times M-1 playing the network.
    let args = ["--decisions", "20", "--episodes", "2", "--pursuers", "3", "--learner-episodes", "0", "--json"];
    let out = pegq(&[&["bench", "--weights", a.to_str().unwrap()][..], &args].concat());
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert!(v["decision"][0]["median_us"].as_f64().unwrap() > 0.0 && v["learners"] == serde_json::json!([]));

    for (flag, value) in
        [("--hidden", "0"), ("--replay", "10,20"), ("--reward-clip", "-1"), ("--activation", "sigmoid")]
    {
        let out = pegq(&["train", "--q", "mlp", flag, value]);
        assert!(!out.status.success(), "{flag} {value}");
        assert!(stderr(&out).contains(flag), "{flag}: {}", stderr(&out));
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn reproduce_plays_both_tables_with_every_learner_beside_the_paper() {
    let dir = temp_dir("learners");
    let file = dir.join("learners.json");
    std::fs::write(&file, r#"{"learners": {"linear": {}, "mlp": {"q": "mlp", "hidden": [4], "alpha": 0.01}}}"#)
        .unwrap();
    let args = ["reproduce", "--learners", file.to_str().unwrap(), "--train-seeds", "2", "--episodes", "100"];
    let args = [&args[..], &["--training-episodes", "20", "--quiet"]].concat();
    let out = pegq(&[&args[..], &["--json"]].concat());
    assert!(out.status.success(), "{}", stderr(&out));
    let tables: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(tables.as_array().unwrap().len(), 2);
    for table in tables.as_array().unwrap() {
        let cell = &table["cells"][0];
        let methods: Vec<&String> = cell["methods"].as_object().unwrap().keys().collect();
        assert_eq!(methods, ["m1:linear", "m1:mlp", "m2", "m3"]);
        let learner_tests =
            cell["paired"].as_array().unwrap().iter().filter(|t| t["a"] == "m1:linear" && t["b"] == "m1:mlp");
        assert_eq!(learner_tests.count(), 4, "2 seeds x 2 outcomes");
        assert_eq!(cell["training"].as_array().unwrap().len(), 4);
    }
    let out = pegq(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    assert!(text.contains("Table I") && text.contains("Table II") && text.contains("paper, captured / reached"));
    assert!(text.contains("M-1:mlp") && text.contains("M-1:linear vs M-1:mlp captured"), "{text}");
    // The file names the learners: no learner flags beside it; a file without learners is refused.
    let out = pegq(&[&args[..], &["--q", "mlp"]].concat());
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("--learners"), "{}", stderr(&out));
    std::fs::write(&file, "[1, 2]").unwrap();
    let out = pegq(&args);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("object of named learners"), "{}", stderr(&out));
    std::fs::write(&file, r#"{"x": {"hidden": [4]}}"#).unwrap();
    let out = pegq(&args);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("learners.x.hidden"), "{}", stderr(&out));
    let _ = std::fs::remove_dir_all(dir);
}

/// `pegq bench --policy` times an ONNX evader beside M-2 at its N on the same states, and a
/// file outside the contract fails at once, naming the file and what is wrong.
#[test]
fn bench_times_an_onnx_policy_beside_m2_and_refuses_bad_models() {
    use pegq::engine::policy::onnx_build::random_network;
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("evader.onnx");
    std::fs::write(&model, random_network(&[23, 64, 64, 4], 1, true)).unwrap();
    let path = model.to_str().unwrap();
    let quick = ["--decisions", "300", "--episodes", "2", "--pursuers", "1", "--learner-episodes", "0"];
    let out = pegq(&[&["bench", "--policy", path, "--policy-pursuers", "5", "--json"][..], &quick].concat());
    assert!(out.status.success(), "{}", stderr(&out));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let timing = &report["policies"][0];
    assert_eq!((timing["pursuers"].as_u64(), timing["decode"].as_str()), (Some(5), Some("argmax")));
    assert_eq!(timing["parameters"].as_u64(), Some(23 * 64 + 64 + 64 * 64 + 64 + 64 * 4 + 4));
    assert_eq!(timing["invalid"].as_u64(), Some(0));
    let (median, m2, ratio) = (
        timing["median_us"].as_f64().unwrap(),
        timing["m2_median_us"].as_f64().unwrap(),
        timing["vs_m2"].as_f64().unwrap(),
    );
    assert!(median > 0.0 && m2 > 0.0 && timing["p90_us"].as_f64().unwrap() >= median);
    assert_eq!(ratio, median / m2);
    let text = pegq(&[&["bench", "--policy", path, "--policy-pursuers", "5"][..], &quick].concat());
    assert!(stdout(&text).contains("M-2 median") && stdout(&text).contains("Policy"), "{}", stdout(&text));

    let refused = |args: &[&str], wanted: &[&str]| {
        let out = pegq(&[&["bench"][..], args, &quick].concat());
        assert!(!out.status.success(), "{args:?} succeeded");
        let message = stderr(&out);
        assert!(wanted.iter().all(|w| message.contains(w)), "{args:?}: {message}");
    };
    refused(&["--policy", path], &[path, "symbolic", "pursuers"]);
    refused(&["--policy", path, "--decode", "heading", "--policy-pursuers", "5"], &[path, "output", "[batch, 1]"]);
    refused(&["--policy", path, "--decode", "greedy"], &["greedy", "argmax"]);
    let junk = dir.path().join("junk.onnx");
    std::fs::write(&junk, b"\x08\x07 not a model \xff\xff").unwrap();
    refused(&["--policy", junk.to_str().unwrap()], &["junk.onnx", "not an ONNX model"]);
    refused(&["--policy", dir.path().join("absent.onnx").to_str().unwrap()], &["absent.onnx", "cannot read"]);
}

/// `pegq eval --policy` plays an ONNX evader as method policy beside M-2 and M-3 on the same
/// games, the same on one thread as on two; a network that cannot decide makes its games
/// invalid, and its rows in --episodes-csv say so.
#[test]
fn eval_plays_an_onnx_policy_beside_the_methods() {
    use pegq::engine::policy::onnx_build::{feed_forward, random_network, Dense};
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("evader.onnx");
    std::fs::write(&model, random_network(&[17, 32, 4], 3, true)).unwrap();
    let path = model.to_str().unwrap();
    let eval = |extra: &[&str]| {
        let out = pegq(
            &[&["eval", "--policy", path, "--pursuers", "3", "--episodes", "200", "--json", "--quiet"][..], extra]
                .concat(),
        );
        assert!(out.status.success(), "{}", stderr(&out));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let (one, two) = (eval(&["--threads", "1"]), eval(&["--threads", "2", "--decode", "sample"]));
    assert_eq!(one["methods"]["policy"]["episodes"], 200);
    assert_eq!(one["methods"]["m2"], two["methods"]["m2"], "the same games for M-2 beside either decoding");
    assert_ne!(one["methods"]["policy"], two["methods"]["policy"], "argmax and sample play differently");
    let again = eval(&["--threads", "2"]);
    assert_eq!(one["methods"], again["methods"], "the same on one thread as on two");

    let nan = dir.path().join("nan.onnx");
    let bias = vec![f32::NAN; 4];
    std::fs::write(&nan, feed_forward(Some(17), &[Dense { inputs: 17, outputs: 4, weights: vec![0.0; 68], bias }]))
        .unwrap();
    let csv = dir.path().join("episodes.csv");
    let args = ["eval", "--policy", nan.to_str().unwrap(), "--methods", "seek", "--pursuers", "3", "--episodes", "50"];
    let out = pegq(&[&args[..], &["--json", "--quiet", "--episodes-csv", csv.to_str().unwrap()]].concat());
    assert!(out.status.success(), "{}", stderr(&out));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["methods"]["policy"]["invalid"]["count"], 50);
    assert_eq!(report["methods"]["policy"]["captured"]["count"], 0);
    assert!(report["methods"]["seek"].get("invalid").is_none());
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().filter(|l| l.contains(",invalid,")).count(), 50, "{text}");

    let refused = pegq(&["eval", "--methods", "policy", "--episodes", "5"]);
    assert!(!refused.status.success());
    assert!(stderr(&refused).contains("--policy"), "{}", stderr(&refused));
    let wrong_n = pegq(&["eval", "--policy", path, "--pursuers", "3", "--policy-pursuers", "4", "--episodes", "5"]);
    assert!(!wrong_n.status.success());
    // The network's first layer takes 17 numbers, 3 pursuers' observation, not 4's 20.
    let message = stderr(&wrong_n);
    assert!(message.contains("on 20 inputs (N = 4)") && message.contains("17"), "{message}");
}
