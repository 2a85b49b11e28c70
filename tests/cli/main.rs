//! The `pegq` binary as a user runs it.

mod outputs;
mod training;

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
        assert_eq!(out.status.code(), Some(2), "{matrix} should fail");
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
        assert_eq!(out.status.code(), Some(2), "{args:?} should fail");
        assert!(stderr(&out).contains(needle), "{args:?}: {}", stderr(&out));
    }
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("pegq-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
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
