//! Data out in one request: `episodes.csv` (every game of an evaluation, wide) and `log.csv`
//! (a training log), streamed, narrowed by method and outcome, gzip on request, on both
//! backends, and in flat memory however many games there are.

mod common;

use std::collections::BTreeMap;
use std::io::Read;

use common::*;
use serde_json::json;

/// A CSV body as rows of fields keyed by the header (none of ours is quoted).
fn parse_csv(text: &str) -> (Vec<String>, Vec<BTreeMap<String, String>>) {
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().expect("a header row").split(',').map(str::to_string).collect();
    let rows = lines
        .map(|line| {
            let fields: Vec<&str> = line.split(',').collect();
            assert_eq!(fields.len(), header.len(), "row '{line}' has {} fields", fields.len());
            header.iter().cloned().zip(fields.into_iter().map(str::to_string)).collect()
        })
        .collect();
    (header, rows)
}

async fn get_text(c: &reqwest::Client, url: String) -> (u16, String, reqwest::header::HeaderMap) {
    let r = exchange(c.get(&url)).await;
    (r.status().as_u16(), r.text(), r.headers().clone())
}

#[tokio::test(flavor = "multi_thread")]
async fn episodes_and_training_log_as_csv_on_sqlite() {
    exports(&TestDb::sqlite()).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn episodes_and_training_log_as_csv_on_postgres() {
    let Some(db) = TestDb::postgres().await else { return };
    exports(&db).await;
}

async fn exports(db: &TestDb) {
    let s = db.start(&["--workers", "2"], &[]);
    let c = client();
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"episodes": 300, "seed": 3}})).await;
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    let weights_id = job["result"]["weights_id"].as_i64().unwrap();

    // More games than one chunk of the stream (4096), so rows cross chunk boundaries.
    let games = 5000;
    let params = json!({"methods": ["m1", "m2", "m3"], "weights_id": weights_id, "pursuers": 2,
                        "grid": 5, "episodes": games, "seed": 11});
    let (status, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": params})).await;
    assert_eq!(status, 202, "{job}");
    let id = job["result"]["evaluation_id"].as_i64().unwrap();
    wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    let (_, evaluation) = get(&c, s.url(&format!("/v1/evaluations/{id}"))).await;

    let (status, text, headers) = get_text(&c, s.url(&format!("/v1/evaluations/{id}/episodes.csv"))).await;
    assert_eq!(status, 200, "{text}");
    assert_eq!(headers["content-type"], "text/csv; charset=utf-8");
    assert!(headers["content-disposition"].to_str().unwrap().contains(&format!("evaluation-{id}-episodes.csv")));
    let (header, rows) = parse_csv(&text);
    assert_eq!(
        header,
        "index,evader_x,evader_y,target_x,target_y,pursuer1_x,pursuer1_y,pursuer2_x,pursuer2_y,\
         m1_outcome,m1_stages,m1_final_time,m2_outcome,m2_stages,m2_final_time,m3_outcome,m3_stages,m3_final_time"
            .split(',')
            .collect::<Vec<_>>()
    );
    assert_eq!(rows.len(), games);
    assert!(rows.iter().enumerate().all(|(i, r)| r["index"] == i.to_string()), "one row per game, in order");
    // Each method's outcomes add up to the evaluation's statistics.
    for m in ["m1", "m2", "m3"] {
        for outcome in ["captured", "reached", "timeout"] {
            let n = rows.iter().filter(|r| r[&format!("{m}_outcome")] == outcome).count();
            assert_eq!(n as u64, evaluation["methods"][m][outcome]["count"].as_u64().unwrap(), "{m} {outcome}");
        }
    }
    // The same numbers, to the bit, as the JSON pages (read past the first chunk too).
    for cursor in ["", "&cursor=4400:m3"] {
        let (_, page) = get(&c, s.url(&format!("/v1/evaluations/{id}/episodes?limit=300{cursor}"))).await;
        for e in page["episodes"].as_array().unwrap() {
            let row = &rows[e["index"].as_u64().unwrap() as usize];
            let m = e["method"].as_str().unwrap();
            assert_eq!(row[&format!("{m}_outcome")], e["outcome"].as_str().unwrap());
            assert_eq!(row[&format!("{m}_stages")], e["stages"].to_string());
            let time: f64 = row[&format!("{m}_final_time")].parse().unwrap();
            assert_eq!(time, e["final_time"].as_f64().unwrap());
            let ic = &e["initial_conditions"];
            let number = |key: &str| row[key].parse::<f64>().unwrap();
            assert_eq!(
                [number("evader_x"), number("evader_y")],
                [ic["evader"][0].as_f64().unwrap(), ic["evader"][1].as_f64().unwrap()]
            );
            assert_eq!(number("target_y"), ic["target"][1].as_f64().unwrap());
            assert_eq!(number("pursuer2_x"), ic["pursuers"][1][0].as_f64().unwrap());
        }
    }

    // Narrowed: two methods' columns, and the games M-1 lost.
    let (_, text, _) =
        get_text(&c, s.url(&format!("/v1/evaluations/{id}/episodes.csv?method=m3,m1&outcome=captured"))).await;
    let (narrow_header, narrow) = parse_csv(&text);
    assert_eq!(
        &narrow_header[9..],
        ["m3_outcome", "m3_stages", "m3_final_time", "m1_outcome", "m1_stages", "m1_final_time"]
    );
    let expected: Vec<&BTreeMap<String, String>> =
        rows.iter().filter(|r| r["m1_outcome"] == "captured" || r["m3_outcome"] == "captured").collect();
    assert!(!expected.is_empty());
    assert_eq!(narrow.len(), expected.len());
    assert!(narrow.iter().zip(&expected).all(|(a, b)| a["index"] == b["index"] && a["m1_stages"] == b["m1_stages"]));
    // A method named twice is refused (the CSV would hold two columns of one name).
    let (status, error) = get(&c, s.url(&format!("/v1/evaluations/{id}/episodes.csv?method=m2,m3,m2"))).await;
    assert_eq!(status, 422, "{error}");
    assert_eq!(error["error"]["field"], "method");
    assert!(error["error"]["message"].as_str().unwrap().contains("m2 is listed more than once"), "{error}");
    let (_, text, _) =
        get_text(&c, s.url(&format!("/v1/evaluations/{id}/episodes.csv?method=m2&outcome=reached"))).await;
    let reached = evaluation["methods"]["m2"]["reached"]["count"].as_u64().unwrap();
    assert_eq!(text.lines().count() as u64, reached + 1);

    // gzip when asked for: the same bytes once inflated.
    let r =
        exchange(c.get(s.url(&format!("/v1/evaluations/{id}/episodes.csv"))).header("accept-encoding", "gzip")).await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-encoding"], "gzip");
    let compressed = r.bytes();
    assert!(compressed.len() * 2 < text_len(&rows, &header), "gzip compresses: {} bytes", compressed.len());
    let mut inflated = String::new();
    flate2::read::GzDecoder::new(compressed).read_to_string(&mut inflated).unwrap();
    let (_, plain, _) = get_text(&c, s.url(&format!("/v1/evaluations/{id}/episodes.csv"))).await;
    assert_eq!(inflated, plain);

    // Bad input names the parameter.
    for (query, field) in [("method=m4", "method"), ("method=seek", "method"), ("outcome=won", "outcome"), ("x=1", "x")]
    {
        let (status, body) = get(&c, s.url(&format!("/v1/evaluations/{id}/episodes.csv?{query}"))).await;
        assert_eq!((status, body["error"]["field"].as_str()), (422, Some(field)), "{query}: {body}");
    }
    let (status, _) = get(&c, s.url("/v1/evaluations/999/episodes.csv")).await;
    assert_eq!(status, 404);

    // The training log: every episode, the same numbers as the JSON log.
    let (status, text, headers) = get_text(&c, s.url(&format!("/v1/weights/{weights_id}/log.csv"))).await;
    assert_eq!(status, 200);
    assert!(headers["content-disposition"].to_str().unwrap().contains(&format!("weights-{weights_id}-log.csv")));
    let (header, log) = parse_csv(&text);
    assert_eq!(header.join(","), "episode,outcome,stages,return,delta_w,w0,w1,w2,w3,loss");
    let (_, weights) = get(&c, s.url(&format!("/v1/weights/{weights_id}"))).await;
    assert_eq!(log.len() as u64, weights["episodes"].as_u64().unwrap());
    let (_, page) = get(&c, s.url(&format!("/v1/weights/{weights_id}/log?limit=10000"))).await;
    assert_eq!(page["log"].as_array().unwrap().len(), log.len(), "one page holds the log");
    for (row, e) in log.iter().zip(page["log"].as_array().unwrap()) {
        assert_eq!(row["episode"], e["episode"].to_string());
        assert_eq!(row["return"].parse::<f64>().unwrap(), e["return"].as_f64().unwrap());
        assert_eq!(row["w3"].parse::<f64>().unwrap(), e["weights"][3].as_f64().unwrap());
        assert_eq!(row["loss"], "", "the paper's learner logs no loss");
    }
    let last = &log[log.len() - 1];
    assert_eq!(last["w0"].parse::<f64>().unwrap(), weights["w"][0].as_f64().unwrap());
    let (status, _) = get(&c, s.url("/v1/weights/999/log.csv")).await;
    assert_eq!(status, 404);
    // The log gzipped, when asked for: the same bytes once inflated.
    let r =
        exchange(c.get(s.url(&format!("/v1/weights/{weights_id}/log.csv"))).header("accept-encoding", "gzip")).await;
    assert_eq!((r.status().as_u16(), &r.headers()["content-encoding"]), (200, &"gzip".parse().unwrap()));
    let compressed = r.bytes();
    let mut inflated = String::new();
    flate2::read::GzDecoder::new(compressed).read_to_string(&mut inflated).unwrap();
    assert_eq!(inflated, text);
    assert!(compressed.len() < text.len(), "gzip compresses the log: {} of {} bytes", compressed.len(), text.len());
}

fn text_len(rows: &[BTreeMap<String, String>], header: &[String]) -> usize {
    header.join(",").len() + rows.iter().map(|r| r.values().map(|v| v.len() + 1).sum::<usize>()).sum::<usize>()
}

/// Resident and peak memory of a process, in KiB.
fn memory_kib(pid: u32) -> (u64, u64) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
            .unwrap_or_else(|| panic!("no {name} in /proc/{pid}/status"))
    };
    (field("VmRSS:"), field("VmHWM:"))
}

/// The stream holds one chunk of games at a time: serving a CSV many times larger than the
/// bound leaves the server's peak memory within it. Games are written straight into the store
/// (simulating a million would take minutes); `PEGQ_CSV_GAMES` sets how many (the figure in
/// the docs comes from 10,000,000).
#[tokio::test(flavor = "multi_thread")]
async fn episodes_csv_streams_in_flat_memory() {
    use sqlx::Connection;
    let games: u64 = std::env::var("PEGQ_CSV_GAMES").map_or(1_000_000, |v| v.parse().expect("a number of games"));
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("pegq.db");
    let s = ServerProcess::start(&db, &["--workers", "1"], &[]);
    let c = client();
    let params = json!({"methods": ["seek"], "pursuers": 1, "episodes": games, "seed": 5});
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": params})).await;
    let id = job["result"]["evaluation_id"].as_i64().unwrap();
    let (status, _) = post(&c, s.url(&format!("/v1/jobs/{}/cancel", job["id"])), &json!({})).await;
    assert_eq!(status, 202);
    wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    let mut conn = sqlx::SqliteConnection::connect(&format!("sqlite://{}", db.display())).await.unwrap();
    sqlx::query(
        "WITH RECURSIVE n(i) AS (SELECT 0 UNION ALL SELECT i + 1 FROM n WHERE i + 1 < ?) \
         INSERT OR IGNORE INTO episodes (evaluation_id, idx, method, outcome, stages, final_time, decision_ns) \
         SELECT ?, i, 'seek', CASE i % 3 WHEN 0 THEN 'captured' WHEN 1 THEN 'reached' ELSE 'timeout' END, \
                i % 500, (i % 500) * 0.1 + 0.123456789, 1000 FROM n",
    )
    .bind(games as i64)
    .bind(id)
    .execute(&mut conn)
    .await
    .unwrap();
    conn.close().await.unwrap();

    let (rss_before, _) = memory_kib(s.pid());
    let started = std::time::Instant::now();
    let mut r = stream(c.get(s.url(&format!("/v1/evaluations/{id}/episodes.csv")))).await;
    assert_eq!(r.status(), 200);
    let (mut bytes, mut lines) = (0u64, 0u64);
    let mut peak = 0;
    while let Some(chunk) = r.chunk().await.unwrap() {
        bytes += chunk.len() as u64;
        lines += chunk.iter().filter(|&&b| b == b'\n').count() as u64;
        peak = peak.max(memory_kib(s.pid()).0);
    }
    let (_, hwm_after) = memory_kib(s.pid());
    assert_eq!(lines, games + 1, "every game and the header");
    let growth_mib = (hwm_after.max(peak).saturating_sub(rss_before)) / 1024;
    eprintln!(
        "episodes.csv: {games} games, {} MiB sent in {:.1} s; server RSS {} MiB before, peak {} MiB",
        bytes >> 20,
        started.elapsed().as_secs_f64(),
        rss_before / 1024,
        hwm_after / 1024
    );
    assert!(bytes > 100 << 20 || games < 1_000_000, "the CSV is large ({bytes} bytes)");
    assert!(growth_mib < 48, "the server's memory grew by {growth_mib} MiB while streaming {} MiB", bytes >> 20);
}
