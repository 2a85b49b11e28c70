//! Files and databases: output paths, bounded trajectories, a full or unusable database, a study's
//! CSV beside its spec.

use super::*;

#[test]
fn bad_output_paths_are_refused_before_the_run() {
    let started = std::time::Instant::now();
    for args in [
        vec!["eval", "--episodes", "1000000", "--trajectory", "/nonexistent/dir/t.json"],
        vec!["train", "--episodes", "1000000", "--out", "/nonexistent/dir/w.json"],
        vec!["train", "--episodes", "1000000", "--out", "/tmp"],
    ] {
        let out = pegq(&args, &[]);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let flag = if args[0] == "eval" { "--trajectory" } else { "--out" };
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(flag),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // A million episodes would take minutes: the refusals came before any of them.
    assert!(started.elapsed() < std::time::Duration::from_secs(60));
    let out = pegq(&["reproduce", "--training-episodes", "0"], &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--training-episodes"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn trajectories_are_bounded_before_they_are_computed_and_downsampled_on_request() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    let params = json!({"methods": ["m3"], "pursuers": 2, "grid": 6, "episodes": 4, "seed": 3});
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": params})).await;
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    let e = job["result"]["evaluation_id"].as_i64().unwrap();
    let url = |query: &str| s.url(&format!("/v1/evaluations/{e}/episodes/1/trajectory{query}"));
    let (status, full) = get(&c, url("")).await;
    assert_eq!(status, 200, "{full}");
    let stages = full["stages"].as_u64().unwrap() as usize;
    assert!(stages > 20, "a game long enough to downsample: {stages}");
    let all = full["trajectory"]["evader"].as_array().unwrap();
    assert_eq!((all.len(), full["trajectory"]["stride"].as_u64()), (stages + 1, Some(1)));
    // Every 5th stage and the last.
    let (_, sampled) = get(&c, url("?stride=5")).await;
    let every5 = sampled["trajectory"]["evader"].as_array().unwrap();
    assert_eq!(every5.len(), stages.div_ceil(5) + 1);
    for (j, p) in every5.iter().enumerate().take(every5.len() - 1) {
        assert_eq!(p, &all[5 * j]);
    }
    assert_eq!(every5.last(), all.last());
    assert_eq!(sampled["trajectory"]["pursuers"].as_array().unwrap().len(), every5.len());
    assert_eq!(sampled["stages"], full["stages"]);
    // max_points picks the stride itself.
    let (_, small) = get(&c, url("?max_points=30")).await;
    let points = small["trajectory"]["evader"].as_array().unwrap().len() * 3;
    assert!(points <= 30 && small["trajectory"]["stride"].as_u64().unwrap() > 1, "{small}");
    assert_eq!(small["trajectory"]["evader"].as_array().unwrap().last(), all.last());
    let (status, err) = get(&c, url("?stride=1&max_points=30")).await;
    assert_eq!((status, err["error"]["field"].as_str()), (422, Some("stride")), "{err}");
    for query in ["?stride=0", "?max_points=0", "?max_points=99999999"] {
        assert_eq!(get(&c, url(query)).await.0, 422, "{query}");
    }
    // An evaluation whose replays could run to billions of player-stages is refused at once.
    let huge = json!({"methods": ["seek"], "pursuers": 1000, "max_time": 24999, "episodes": 1,
                      "initial_conditions": {"evader": [0, 0], "target": [1e6, 1e6],
                      "pursuers": vec![[1e8, 1e8]; 1000]}});
    let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": huge})).await;
    assert_eq!(status, 202, "{job}");
    let e = job["result"]["evaluation_id"].as_i64().unwrap();
    post(&c, s.url(&format!("/v1/jobs/{}/cancel", job["id"])), &json!({})).await;
    let started = std::time::Instant::now();
    let (status, err) = get(&c, s.url(&format!("/v1/evaluations/{e}/episodes/0/trajectory"))).await;
    assert_eq!((status, err["error"]["field"].as_str()), (422, Some("index")), "{err}");
    assert!(started.elapsed() < std::time::Duration::from_secs(5));
}

#[tokio::test(flavor = "multi_thread")]
async fn a_full_database_fails_the_job_and_keeps_the_server_and_earlier_results() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--max-database-mib", "2"], &[]);
    let c = client();
    let small = json!({"methods": ["seek"], "grid": 2, "pursuers": 1, "episodes": 100, "seed": 1});
    let (_, first) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": small})).await;
    let first = wait_finished(&c, &s, first["id"].as_i64().unwrap()).await;
    assert_eq!(first["status"], "succeeded");
    let (_, before) = get(&c, s.url(&format!("/v1/evaluations/{}", first["result"]["evaluation_id"]))).await;
    // Far more episode rows than 2 MiB hold.
    let big = json!({"methods": ["seek", "m3"], "grid": 2, "pursuers": 1, "episodes": 400000, "seed": 2});
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": big})).await;
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    assert_eq!(job["status"], "failed", "{job}");
    assert!(job["error"].as_str().unwrap().contains("full"), "{job}");
    assert_eq!(get(&c, s.url("/healthz")).await.0, 200);
    let (_, after) = get(&c, s.url(&format!("/v1/evaluations/{}", first["result"]["evaluation_id"]))).await;
    assert_eq!(after, before, "earlier results are intact");
}

#[test]
fn unusable_database_files_stop_start_up_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let corrupt = dir.path().join("corrupt.db");
    std::fs::write(&corrupt, vec![0x5a; 8192]).unwrap();
    let url = format!("sqlite://{}", corrupt.display());
    let out = pegq(&["serve", "--addr", "127.0.0.1:0", "--database", &url], &[]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&corrupt.display().to_string()) && err.contains("not a database"), "{err}");
    // Read-only (a file mode would not stop root, which CI runs as; the URL's mode does).
    let empty = dir.path().join("empty.db");
    let url = format!("sqlite://{}?mode=ro", empty.display());
    std::fs::write(&empty, b"").unwrap();
    let out = pegq(&["serve", "--addr", "127.0.0.1:0", "--database", &url], &[]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&empty.display().to_string()) && err.contains("readonly"), "{err}");
}

#[test]
fn a_study_csv_never_overwrites_its_spec() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("study.json");
    let text = r#"{"episodes": 20, "methods": ["seek"], "vary": {"pursuers": [2, 3]}}"#;
    std::fs::write(&spec, text).unwrap();
    let spec_arg = spec.to_str().unwrap();
    let same = dir.path().join(".").join("study.json");
    for csv in [spec_arg, same.to_str().unwrap()] {
        let out = pegq(&["study", "--spec", spec_arg, "--csv", csv, "--quiet"], &[]);
        assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
        assert!(String::from_utf8_lossy(&out.stderr).contains("--csv"));
        assert_eq!(std::fs::read_to_string(&spec).unwrap(), text, "the spec is untouched");
    }
    let csv = dir.path().join("cells.csv");
    let out = pegq(&["study", "--spec", spec_arg, "--csv", csv.to_str().unwrap(), "--quiet"], &[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(std::fs::read_to_string(&csv).unwrap().lines().count() > 2);
}
