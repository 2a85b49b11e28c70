//! Requests: JSON bodies from this origin, sign-in redirects, names, cursors and query parameters,
//! stored weights in a cell.

use super::*;

#[tokio::test(flavor = "multi_thread")]
async fn writes_need_json_and_a_caller_of_this_origin() {
    let dir = tempfile::tempdir().unwrap();
    // No token (the default): only the origin rules stand between another site and a write.
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--max-concurrent-jobs", "1"], &[]);
    let c = client();
    let train = json!({"kind": "train", "params": {"episodes": 3000000}});
    let (status, job) = post(&c, s.url("/v1/jobs"), &train).await;
    assert_eq!(status, 202, "a plain JSON client (curl, a script) writes as before");
    let running = job["id"].as_i64().unwrap();
    // Running before the refused cancels, so that one taking effect would show.
    wait_for(&c, &s, running, |j| j["status"] == "running").await;
    let host = s.base.strip_prefix("http://").unwrap().to_string();
    let body = train.to_string();
    let cancel = s.url(&format!("/v1/jobs/{running}/cancel"));
    let jobs = s.url("/v1/jobs");

    // What another site's page can send without asking first: a text/plain or form body, an
    // Origin of its own, Sec-Fetch-Site: cross-site.
    let refused: Vec<(reqwest::RequestBuilder, u16)> = vec![
        (c.post(&jobs).header("content-type", "text/plain").body(body.clone()), 415),
        (c.post(&jobs).header("content-type", "application/x-www-form-urlencoded").body(body.clone()), 415),
        (c.post(&jobs).body(body.clone()), 415),
        (c.post(&jobs).json(&train).header("origin", "http://evil.example"), 403),
        (c.post(&jobs).json(&train).header("origin", "null"), 403),
        (c.post(&jobs).json(&train).header("origin", format!("http://{host}.evil.example")), 403),
        (c.post(&jobs).json(&train).header("sec-fetch-site", "cross-site"), 403),
        (c.post(&jobs).json(&train).header("sec-fetch-site", "same-site"), 403),
        (c.post(&cancel).header("origin", "http://evil.example"), 403),
        (c.post(&cancel).header("sec-fetch-site", "cross-site"), 403),
        (c.post(&cancel).header("content-type", "text/plain").body("{}"), 415),
    ];
    for (request, expected) in refused {
        let built = request.try_clone().expect("the request clones").build().unwrap();
        let described = format!("{:?} {:?}", built.headers(), built.body().and_then(|b| b.as_bytes()));
        let (status, error) = exchange(request).await.status_and_json();
        assert_eq!(status, expected, "{described}: {error}");
        let code = if expected == 403 { "forbidden" } else { "unsupported_media_type" };
        assert_eq!(error["error"]["code"], code, "{error}");
    }
    let (_, list) = get(&c, s.url("/v1/jobs")).await;
    assert_eq!(list["jobs"].as_array().unwrap().len(), 1, "a refused write queued a job: {list}");
    let (_, job) = get(&c, s.url(&format!("/v1/jobs/{running}"))).await;
    assert_eq!(job["status"], "running", "a refused cancel cancelled: {job}");

    // This server's own origin, a JSON type with parameters, and an empty cancel are fine.
    let r = exchange(
        c.post(&jobs)
            .header("content-type", "application/json; charset=utf-8")
            .header("origin", format!("http://{host}"))
            .header("sec-fetch-site", "same-origin")
            .body(json!({"kind": "train", "params": {"episodes": 5}}).to_string()),
    )
    .await;
    assert_eq!(r.status().as_u16(), 202);
    let r = exchange(c.post(&cancel).header("origin", format!("http://{host}"))).await;
    assert_eq!(r.status().as_u16(), 202);
}

#[tokio::test(flavor = "multi_thread")]
async fn sign_in_redirects_only_to_paths_of_this_server() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[("PEGQ_API_TOKEN", "s3cret")]);
    let c = reqwest::Client::builder().redirect(reqwest::redirect::Policy::none()).build().unwrap();
    for (next, expected) in [
        ("/%09/evil.example/", "/"),
        ("/%0A/evil.example/", "/"),
        ("/%0D%0ASet-Cookie:%20x=1", "/"),
        ("//evil.example/", "/"),
        ("/%5Cevil.example", "/"),
        ("https://evil.example/", "/"),
        ("/ui/studies/1?x=fixed", "/ui/studies/1?x=fixed"),
    ] {
        let r = exchange(
            c.post(s.url("/ui/login"))
                .header("content-type", "application/x-www-form-urlencoded")
                .body(format!("token=s3cret&next={next}")),
        )
        .await;
        assert_eq!(r.status().as_u16(), 303, "next={next}");
        assert_eq!(r.headers()["location"], expected, "next={next}");
        assert_eq!(r.headers().get_all("set-cookie").iter().count(), 1, "next={next}");
    }
}

async fn names_cursors_and_query_parameters(s: &ServerProcess) {
    let c = client();
    // Names the store or a picture cannot hold.
    for name in ["a\u{0}b", "tab\there", "bell\u{7}"] {
        let study = json!({"kind": "study", "params": {"name": name, "episodes": 10, "methods": ["seek"]}});
        let (status, error) = post(&c, s.url("/v1/jobs"), &study).await;
        assert_eq!((status, error["error"]["field"].as_str()), (422, Some("name")), "{name:?}: {error}");
    }
    let study = json!({"kind": "study", "params": {"name": "a <b> & \"c\"", "episodes": 20, "methods": ["seek", "m3"],
                       "vary": {"pursuers": [2, 3], "grid": [3, 4]}}});
    let (status, job) = post(&c, s.url("/v1/jobs"), &study).await;
    assert_eq!(status, 202, "{job}");
    let job = wait_finished(&c, s, job["id"].as_i64().unwrap()).await;
    let study_id = job["result"]["study_id"].as_i64().unwrap();
    for picture in ["plot.svg", "heatmap.svg"] {
        let r = exchange(c.get(s.url(&format!("/v1/studies/{study_id}/{picture}")))).await;
        assert_eq!(r.status().as_u16(), 200, "{picture}");
        let svg = r.text();
        roxmltree::Document::parse(&svg).unwrap_or_else(|e| panic!("{picture} is not XML: {e}"));
    }
    // An M-1-only study is a study.
    let alone =
        json!({"kind": "study", "params": {"episodes": 10, "methods": ["m1"], "train": {"seeds": 1, "episodes": 5}}});
    assert_eq!(post(&c, s.url("/v1/jobs"), &alone).await.0, 202);
    // vary without nulls or repeats; weights pooled once.
    for (params, field) in [
        (json!({"methods": ["seek"], "vary": {"pursuers": [2, null]}}), "vary.pursuers"),
        (json!({"methods": ["seek"], "vary": {"grid": [3, 3]}}), "vary.grid"),
    ] {
        let (status, error) = post(&c, s.url("/v1/jobs"), &json!({"kind": "study", "params": params})).await;
        assert_eq!((status, error["error"]["field"].as_str()), (422, Some(field)), "{error}");
    }
    let (_, training) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"episodes": 20}})).await;
    let training = wait_finished(&c, s, training["id"].as_i64().unwrap()).await;
    let w = training["result"]["weights_id"].as_i64().unwrap();
    let pooled = json!({"kind": "study", "params": {"episodes": 10, "methods": ["m1"], "weights_ids": [w, w]}});
    let (status, error) = post(&c, s.url("/v1/jobs"), &pooled).await;
    assert_eq!((status, error["error"]["field"].as_str()), (422, Some("weights_ids")), "{error}");

    // Cursors beyond what any id or index can be; parameters given twice.
    let (_, evaluation) =
        post(&c, s.url("/v1/jobs"), &json!({"kind": "evaluate", "params": {"methods": ["seek"], "episodes": 30}}))
            .await;
    let evaluation = wait_finished(&c, s, evaluation["id"].as_i64().unwrap()).await;
    let e = evaluation["result"]["evaluation_id"].as_i64().unwrap();
    for path in [
        format!("/v1/evaluations/{e}/episodes?cursor=9223372036854775808:seek"),
        format!("/v1/evaluations/{e}/episodes?cursor=18446744073709551615:seek"),
        "/v1/jobs?cursor=9223372036854775808".to_string(),
        "/v1/evaluations?cursor=18446744073709551616".to_string(),
    ] {
        let (status, body) = get(&c, s.url(&path)).await;
        assert_eq!((status, body["error"]["field"].as_str()), (422, Some("cursor")), "{path}: {body}");
    }
    for path in [
        format!("/v1/evaluations/{e}/episodes?limit=5&limit=6"),
        format!("/v1/evaluations/{e}/episodes?outcome=captured&outcome=reached"),
        "/v1/jobs?status=queued&status=running".to_string(),
        "/v1/weights?limit=1&limit=2".to_string(),
    ] {
        let (status, body) = get(&c, s.url(&path)).await;
        assert_eq!(status, 422, "{path}: {body}");
        assert!(body["error"]["message"].as_str().unwrap().contains("more than once"), "{path}: {body}");
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn names_cursors_and_query_parameters_are_checked() {
    let db = TestDb::sqlite();
    names_cursors_and_query_parameters(&db.start(&[], &[])).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn names_cursors_and_query_parameters_are_checked_on_postgres() {
    let Some(db) = TestDb::postgres().await else { return };
    names_cursors_and_query_parameters(&db.start(&[], &[])).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn stored_weights_of_another_evader_speed_are_named_in_the_cell() {
    let db = TestDb::sqlite();
    let s = db.start(&[], &[]);
    let c = client();
    let train = json!({"kind": "train", "params": {"episodes": 20, "evader_speed": 1.0}});
    let (_, training) = post(&c, s.url("/v1/jobs"), &train).await;
    let training = wait_finished(&c, &s, training["id"].as_i64().unwrap()).await;
    let w = training["result"]["weights_id"].as_i64().unwrap();
    let study = json!({"kind": "study", "params": {"episodes": 20, "methods": ["m1", "seek"], "weights_ids": [w],
                       "vary": {"evader_speed": [0.9, 1.0]}}});
    let (status, job) = post(&c, s.url("/v1/jobs"), &study).await;
    assert_eq!(status, 202, "{job}");
    let job = wait_finished(&c, &s, job["id"].as_i64().unwrap()).await;
    let (_, study) = get(&c, s.url(&format!("/v1/studies/{}", job["result"]["study_id"]))).await;
    let cells = study["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 2, "one cell per evader speed: {study}");
    for cell in cells {
        let speed = cell["setting"]["evader_speed"].as_f64().unwrap();
        let m1 =
            cell["evaluations"].as_array().unwrap().iter().find(|e| e["weights_id"] == w).expect("M-1's evaluation");
        let expected = if speed == 1.0 { Value::Null } else { json!(1.0) };
        assert_eq!(m1["trained_evader_speed"], expected, "cell at speed {speed}: {m1}");
    }
}

/// Each route of the spec with its path parameters filled (`{id}` 1, `{index}` 0, `{name}` a
/// name no asset has): (method, path, template).
fn every_route() -> Vec<(String, String, String)> {
    let paths = contract::spec()["paths"].as_object().expect("the spec has paths");
    let mut routes = Vec::new();
    for (template, operations) in paths {
        let path = template.replace("{id}", "1").replace("{index}", "0").replace("{name}", "none.css");
        for method in operations.as_object().unwrap().keys() {
            if ["get", "post", "put", "delete", "patch"].contains(&method.as_str()) {
                routes.push((method.clone(), path.clone(), template.clone()));
            }
        }
    }
    routes
}

#[tokio::test(flavor = "multi_thread")]
async fn every_route_of_the_spec_answers_each_token_as_its_kind_allows() {
    let dir = tempfile::tempdir().unwrap();
    let env = [("PEGQ_API_TOKEN", "s3cret"), ("PEGQ_READ_TOKEN", "l00k")];
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &env);
    // Redirects are answers here: a page sends a caller without a token to sign in.
    let c = reqwest::Client::builder().redirect(reqwest::redirect::Policy::none()).build().unwrap();
    let routes = every_route();
    assert!(routes.len() > 40, "{} routes read from the spec", routes.len());
    let (mut pages, mut writes, mut streams) = (0, 0, 0);
    for (method, path, template) in routes {
        let public =
            path == "/healthz" || path == "/ui/login" || path == "/favicon.ico" || path.starts_with("/ui/assets/");
        let page = path == "/" || path.starts_with("/ui/");
        let write = method != "get";
        let is_stream = path.ends_with("/events");
        let send = |token: Option<&str>| {
            let mut request = c.request(method.to_uppercase().parse().unwrap(), s.url(&path));
            if write {
                request = request.json(&json!({}));
            }
            if let Some(token) = token {
                request = request.bearer_auth(token);
            }
            stream(request)
        };
        let statuses = [None, Some("wrong"), Some("l00k"), Some("s3cret")];
        let mut answered = Vec::new();
        for token in statuses {
            // A stream's body is never read: its status and headers are the answer.
            let response = send(token).await;
            answered.push(response.status().as_u16());
            if page && !public && !write && (token.is_none() || token == Some("wrong")) {
                let to = response.headers().get("location").map(|l| l.to_str().unwrap().to_string());
                assert!(to.as_deref().is_some_and(|l| l.starts_with("/ui/login?next=")), "{method} {path}: {to:?}");
            }
        }
        let [none, wrong, read, api] = answered[..] else { unreachable!() };
        let refused = |status: u16| [401, 403, 303].contains(&status);
        if public {
            assert!(!refused(none) && !refused(api), "{method} {template} is public: {answered:?}");
        } else if page && !write {
            assert_eq!((none, wrong), (303, 303), "{method} {template} sends a stranger to sign in");
            assert!(!refused(read) && !refused(api), "{method} {template}: {answered:?}");
            pages += 1;
        } else if write {
            assert_eq!((none, wrong, read), (401, 401, 403), "{method} {template}: the read token cannot write");
            assert!(!refused(api), "{method} {template}: {answered:?}");
            writes += 1;
        } else {
            assert_eq!((none, wrong), (401, 401), "{method} {template}");
            assert!(!refused(read) && !refused(api), "{method} {template}: {answered:?}");
            streams += usize::from(is_stream);
        }
    }
    assert!(pages >= 7 && writes >= 4 && streams == 2, "pages {pages}, writes {writes}, streams {streams}");
}

#[tokio::test(flavor = "multi_thread")]
async fn a_cross_site_write_is_refused_even_with_the_token() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[("PEGQ_API_TOKEN", "s3cret")]);
    let c = client();
    let train = json!({"kind": "train", "params": {"episodes": 5}});
    // A page of another site that holds the token (or tricks a tool into sending it) still
    // cannot write: the origin is refused before the token is looked at.
    for (header, value) in [("origin", "http://evil.example"), ("sec-fetch-site", "cross-site")] {
        let r = exchange(c.post(s.url("/v1/jobs")).bearer_auth("s3cret").header(header, value).json(&train)).await;
        assert_eq!(r.status(), 403, "{header}: {value}");
        assert_eq!(r.json()["error"]["code"], "forbidden");
    }
    let listed = exchange(c.get(s.url("/v1/jobs")).bearer_auth("s3cret")).await.json();
    assert_eq!(listed["jobs"], json!([]), "nothing was queued");
    // The same write from this origin goes through.
    let here = s.url("");
    let r = exchange(
        c.post(s.url("/v1/jobs")).bearer_auth("s3cret").header("origin", here.trim_end_matches('/')).json(&train),
    )
    .await;
    assert_eq!(r.status(), 202);
}
