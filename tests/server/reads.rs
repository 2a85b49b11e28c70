//! What the server shows of its jobs: live events, pictures that match their numbers, names the
//! list searches.

use super::*;

/// The events of a server-sent event stream until it ends or `enough` holds.
async fn read_events(
    response: &mut reqwest::Response,
    enough: impl Fn(&[(String, Value)]) -> bool,
) -> Vec<(String, Value)> {
    let mut buffer = String::new();
    let mut events = Vec::new();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while std::time::Instant::now() < deadline && !enough(&events) {
        let Some(chunk) = response.chunk().await.expect("the stream stays readable") else { break };
        buffer.push_str(&String::from_utf8_lossy(&chunk));
        while let Some(end) = buffer.find("\n\n") {
            let block: String = buffer.drain(..end + 2).collect();
            let name = block.lines().find_map(|l| l.strip_prefix("event: ")).map(str::to_string);
            let data = block.lines().find_map(|l| l.strip_prefix("data: "));
            if let (Some(name), Some(data)) = (name, data) {
                let data: Value = serde_json::from_str(data).expect("event data is JSON");
                contract::check_event(response.url().as_str(), &name, &data);
                events.push((name, data));
            }
        }
    }
    events
}

#[tokio::test(flavor = "multi_thread")]
async fn live_progress_streams_as_server_sent_events() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--workers", "2"], &[]);
    let c = client();
    let mut all = stream(c.get(s.url("/v1/events"))).await;
    assert_eq!(all.headers()["content-type"], "text/event-stream");
    let params = json!({"methods": ["m2", "m3"], "pursuers": 3, "grid": 4, "episodes": 30000, "seed": 4});
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": params})).await;
    let id = job["id"].as_i64().unwrap();
    let mut one = stream(c.get(s.url(&format!("/v1/jobs/{id}/events")))).await;
    assert_eq!(one.status().as_u16(), 200);
    let events = read_events(&mut one, |_| false).await;
    // Progress while it ran, never backwards, then its end; then the stream closed.
    let progress: Vec<u64> =
        events.iter().filter(|(n, _)| n == "progress").map(|(_, d)| d["done"].as_u64().unwrap()).collect();
    assert!(progress.len() >= 2, "{events:?}");
    assert!(progress.windows(2).all(|w| w[0] < w[1]), "{progress:?}");
    assert!(events.iter().all(|(n, d)| n != "progress" || d["total"] == 30000));
    let (last, job) = events.last().unwrap();
    assert_eq!((last.as_str(), job["status"].as_str()), ("status", Some("succeeded")));
    assert_eq!(job["progress"]["done"], 30000);
    // The all-jobs stream saw it queued or running, then finished.
    let seen =
        read_events(&mut all, |e| e.iter().any(|(n, d)| n == "status" && d["id"] == id && d["status"] == "succeeded"))
            .await;
    assert!(seen.iter().any(|(n, d)| n == "status" && d["id"] == id && d["status"] == "succeeded"), "{seen:?}");
    // A finished job's stream ends at once with its status; unknown jobs are 404.
    let mut again = stream(c.get(s.url(&format!("/v1/jobs/{id}/events")))).await;
    let events = read_events(&mut again, |_| false).await;
    assert_eq!(events.len(), 1);
    assert_eq!(get(&c, s.url("/v1/jobs/999/events")).await.0, 404);
}

/// (fill, height) of the outcome bars in a rates picture.
fn outcome_bars(svg: &str) -> Vec<(String, f64)> {
    let fills: Vec<String> =
        pegq::charts::OUTCOME_FILLS.iter().map(|c| format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)).collect();
    let doc = roxmltree::Document::parse(svg).expect("the picture is XML");
    doc.descendants()
        .filter(|n| n.has_tag_name("rect"))
        .filter_map(|n| {
            let fill = n.attribute("fill")?.to_string();
            fills.contains(&fill).then(|| (fill, n.attribute("height").unwrap().parse().unwrap()))
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread")]
async fn pictures_of_an_evaluation_match_its_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    let params = json!({"methods": ["m2", "m3", "seek"], "pursuers": 3, "grid": 5, "episodes": 300, "seed": 9});
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": params})).await;
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    let id = job["result"]["evaluation_id"].as_i64().unwrap();
    let (_, e) = get(&c, s.url(&format!("/v1/evaluations/{id}"))).await;
    let r = exchange(c.get(s.url(&format!("/v1/evaluations/{id}/rates.svg")))).await;
    assert_eq!(r.headers()["content-type"], "image/svg+xml");
    let bars = outcome_bars(&r.text());
    // Three bars a method (then three legend swatches), each its share of the full height.
    let full: f64 = bars[..3].iter().map(|b| b.1).sum();
    for (k, method) in ["m2", "m3", "seek"].iter().enumerate() {
        for (j, outcome) in ["captured", "reached", "timeout"].iter().enumerate() {
            let rate = e["methods"][method][outcome]["rate"].as_f64().unwrap();
            let height = bars[3 * k + j].1;
            assert!((height - rate * full).abs() <= 1.5, "{method} {outcome}: {height} px for {rate} of {full}");
        }
    }
    // The game: a panel per method, each with one path per pursuer and one for the evader.
    let r = exchange(c.get(s.url(&format!("/v1/evaluations/{id}/episodes/2/trajectory.svg")))).await;
    assert_eq!(r.status().as_u16(), 200);
    let svg = r.text();
    let doc = roxmltree::Document::parse(&svg).expect("the picture is XML");
    let stroked = |color: &str, width: &str| {
        let path =
            |n: &roxmltree::Node| n.attribute("stroke") == Some(color) && n.attribute("stroke-width") == Some(width);
        doc.descendants().filter(|n| n.has_tag_name("polyline") && path(n)).count()
    };
    assert_eq!((stroked("#B2182B", "1"), stroked("#4DAF4A", "3")), (3 * 3, 3), "{svg}");
    // Under relay pursuit one pursuer is active at a time: its stretches are drawn thick.
    assert!(stroked("#B2182B", "3") >= 3, "{svg}");
    assert!(doc.descendants().filter(|n| n.has_tag_name("circle")).count() >= 3 * 3 * 2);
    for label in ["M-2", "M-3", "Seek"] {
        assert!(svg.contains(label), "{label}");
    }
    let one = exchange(c.get(s.url(&format!("/v1/evaluations/{id}/episodes/2/trajectory.svg?method=m3")))).await;
    let one = roxmltree::Document::parse(&one.text())
        .unwrap()
        .descendants()
        .filter(|n| n.has_tag_name("polyline") && n.attribute("stroke") == Some("#4DAF4A"))
        .count();
    assert_eq!(one, 1);
    assert_eq!(get(&c, s.url(&format!("/v1/evaluations/{id}/episodes/300/trajectory.svg"))).await.0, 404);
    for picture in ["rates.svg", "episodes/2/trajectory.svg?method=m3"] {
        assert_prints(&c, &s.url(&format!("/v1/evaluations/{id}/{picture}"))).await;
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn jobs_carry_names_that_the_list_searches_on_sqlite() {
    named_jobs(&TestDb::sqlite()).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn jobs_carry_names_that_the_list_searches_on_postgres() {
    let Some(db) = TestDb::postgres().await else { return };
    named_jobs(&db).await;
}

async fn named_jobs(db: &TestDb) {
    let s = db.start(&["--workers", "1"], &[]);
    let c = client();
    let submit = |name: Value| {
        let c = c.clone();
        let url = s.url("/v1/jobs");
        async move { post(&c, url, &json!({"kind": "train", "name": name, "params": {"episodes": 20}})).await }
    };
    let (status, job) = submit(json!("  Sweep 100% of_seeds  ")).await;
    assert_eq!(status, 202, "{job}");
    assert_eq!(job["name"], "Sweep 100% of_seeds", "trimmed");
    let (_, unnamed) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"episodes": 20}})).await;
    assert!(unnamed["name"].is_null());
    let (_, other) = submit(json!("another run")).await;
    // The list searches names: case-insensitive, wildcards taken literally.
    for (query, expected) in [
        ("sweep", vec![&job["id"]]),
        ("100%25", vec![&job["id"]]),
        ("%25", vec![&job["id"]]),
        ("of_", vec![&job["id"]]),
        ("_", vec![&job["id"]]),
        ("RUN", vec![&other["id"]]),
        ("E", vec![&other["id"], &job["id"]]),
        ("zzz", vec![]),
    ] {
        let (status, list) = get(&c, s.url(&format!("/v1/jobs?name={query}"))).await;
        assert_eq!(status, 200);
        let ids: Vec<&Value> = list["jobs"].as_array().unwrap().iter().map(|j| &j["id"]).collect();
        assert_eq!(ids, expected, "name={query}");
    }
    // A name survives a restart with the rest of the job.
    assert!(s.terminate().success());
    let s = db.start(&["--workers", "1"], &[]);
    let (_, stored) = get(&c, s.url(&format!("/v1/jobs/{}", job["id"]))).await;
    assert_eq!(stored["name"], "Sweep 100% of_seeds");
    let submit = |name: Value| {
        let c = c.clone();
        let url = s.url("/v1/jobs");
        async move { post(&c, url, &json!({"kind": "train", "name": name, "params": {"episodes": 20}})).await }
    };
    // Bad names are refused, naming the field.
    for bad in [json!(""), json!("   "), json!("x".repeat(201)), json!("tab\there"), json!(7)] {
        let (status, body) = submit(bad.clone()).await;
        assert_eq!((status, body["error"]["field"].as_str()), (422, Some("name")), "{bad}: {body}");
    }
    // The rerun page starts from the parameters as submitted.
    let page = exchange(c.get(s.url(&format!("/ui/jobs/{}/rerun", job["id"])))).await.text();
    assert!(page.contains("&#34;episodes&#34;: 20") && !page.contains("&#34;gamma&#34;"), "{page}");
}
