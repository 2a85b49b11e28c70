//! Training, reproduction and studies from the command line: weights files, learners, the paper's
//! tables and scenarios.

use super::*;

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
    // --format draws the same pictures as PDF or 300 dpi PNG, a file for each SVG.
    let drawn: Vec<String> =
        std::fs::read_dir(&pictures).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    assert!(drawn.len() >= 3 && drawn.iter().all(|f| f.ends_with(".svg")), "{drawn:?}");
    for (format, magic) in [("pdf", &b"%PDF-"[..]), ("png", &b"\x89PNG\r\n"[..])] {
        let printed = dir.path().join(format!("pictures-{format}"));
        let args = ["study", "--spec", spec.to_str().unwrap(), "--svg", printed.to_str().unwrap(), "--format", format];
        let out = pegq(&args);
        assert!(out.status.success(), "{}", stderr(&out));
        for svg in &drawn {
            let file = printed.join(svg.replace(".svg", &format!(".{format}")));
            let bytes = std::fs::read(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
            assert!(bytes.starts_with(magic), "{} is not a {format}", file.display());
        }
    }
    // The same cells on one thread as on two: statistics and paired tests bit for bit.
    let on = |threads: &str| {
        let out = pegq(&["study", "--spec", spec.to_str().unwrap(), "--json", "--threads", threads]);
        assert!(out.status.success(), "{}", stderr(&out));
        let cells = serde_json::from_str::<serde_json::Value>(&stdout(&out)).unwrap()["cells"].clone();
        cells.as_array().unwrap().iter().map(|c| (c["methods"].clone(), c["paired"].clone())).collect::<Vec<_>>()
    };
    let (one, two) = (on("1"), on("2"));
    assert!(one.len() == 4 && one == two, "a study's cells depend on its threads");
    // Bad specs exit 2 naming the field.
    std::fs::write(&spec, r#"{"vary": {"pursuers": 3}}"#).unwrap();
    let out = pegq(&["study", "--spec", spec.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("vary.pursuers"), "{}", stderr(&out));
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
    assert_eq!(out.status.code(), Some(2), "bad input exits 2");
    assert!(stderr(&out).contains("--weights"), "{}", stderr(&out));
    let out = pegq(&["eval", "--methods", "m1", "--weights", "/nonexistent/w.json"]);
    assert_eq!(out.status.code(), Some(2), "bad input exits 2");
    assert!(stderr(&out).contains("/nonexistent/w.json"), "{}", stderr(&out));
    for (flag, value) in [("--gamma", "1.5"), ("--alpha", "-0.1"), ("--beta-final", "0.95"), ("--episodes", "0")] {
        let out = pegq(&["train", flag, value]);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}");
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
    assert_eq!(out.status.code(), Some(2), "bad input exits 2");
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
        assert_eq!(out.status.code(), Some(2), "{flag} {value}");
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
