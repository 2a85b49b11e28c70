//! What the commands draw and print: pictures, progress bars on a terminal, and ONNX policies
//! beside the methods.

use super::*;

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
        assert_eq!(out.status.code(), Some(2), "{args:?} succeeded");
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
    assert_eq!(refused.status.code(), Some(2), "bad input exits 2");
    assert!(stderr(&refused).contains("--policy"), "{}", stderr(&refused));
    let wrong_n = pegq(&["eval", "--policy", path, "--pursuers", "3", "--policy-pursuers", "4", "--episodes", "5"]);
    assert_eq!(wrong_n.status.code(), Some(2), "bad input exits 2");
    // The network's first layer takes 17 numbers, 3 pursuers' observation, not 4's 20.
    let message = stderr(&wrong_n);
    assert!(message.contains("on 20 inputs (N = 4)") && message.contains("17"), "{message}");
}
