//! Host names, origins and the sign-in cookie: a request under a name the server was not bound
//! to or configured with is refused (DNS rebinding), an origin is compared with its scheme, the
//! sign-in cookie never holds a token, and pages may not be framed.

mod common;

use common::*;
use serde_json::json;

fn hex(text: &str) -> String {
    text.bytes().map(|b| format!("{b:02x}")).collect()
}

/// A request with its Host header set to `host`, answered as the spec says.
async fn with_host(c: &reqwest::Client, method: &str, url: String, host: &str) -> (u16, serde_json::Value) {
    let request = match method {
        "post" => c.post(&url).json(&json!({"kind": "train", "params": {"episodes": 5}})),
        _ => c.get(&url),
    };
    let r = request
        .header("host", host)
        .header("origin", format!("http://{host}"))
        .header("sec-fetch-site", "same-origin")
        .send()
        .await
        .unwrap();
    checked(method, &url, r).await
}

#[tokio::test(flavor = "multi_thread")]
async fn only_the_hosts_this_server_answers_to_are_served() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--allowed-hosts", "pegq.lab.example"], &[]);
    let c = client();
    let port = s.url("/").split(':').nth(2).unwrap().trim_end_matches('/').to_string();
    let rebound = format!("rebind.attacker.example:{port}");
    // The rebinding page's writes and reads are refused, whatever its Origin says.
    for (method, path) in [("post", "/v1/jobs"), ("get", "/v1/jobs"), ("get", "/ui/compare"), ("get", "/metrics")] {
        let (status, body) = with_host(&c, method, s.url(path), &rebound).await;
        assert_eq!(status, 421, "{method} {path}: {body}");
        assert_eq!(body["error"]["code"], "misdirected_request");
        assert!(body["error"]["message"].as_str().unwrap().contains("--allowed-hosts"), "{body}");
    }
    let (status, jobs) = get(&c, s.url("/v1/jobs")).await;
    assert_eq!((status, jobs["jobs"].as_array().map(Vec::len)), (200, Some(0)), "nothing was queued");
    // Load balancers probe /healthz by any name.
    assert_eq!(with_host(&c, "get", s.url("/healthz"), &rebound).await.0, 200);
    // Loopback names and the configured name are served.
    for host in [format!("localhost:{port}"), format!("127.0.0.1:{port}"), format!("PEGQ.lab.example:{port}")] {
        assert_eq!(with_host(&c, "get", s.url("/v1/jobs"), &host).await.0, 200, "{host}");
    }
    let (status, job) = with_host(&c, "post", s.url("/v1/jobs"), &format!("pegq.lab.example:{port}")).await;
    assert_eq!(status, 202, "{job}");
}

#[tokio::test(flavor = "multi_thread")]
async fn an_origin_must_match_the_scheme_too() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    let url = s.url("/v1/jobs");
    let authority = url.split('/').nth(2).unwrap().to_string();
    let body = json!({"kind": "train", "params": {"episodes": 5}});
    let r = c.post(&url).header("origin", format!("https://{authority}")).json(&body).send().await.unwrap();
    let (status, refused) = checked("post", &url, r).await;
    assert_eq!(status, 403, "an https origin on an http server: {refused}");
    let r = c.post(&url).header("origin", format!("http://{authority}")).json(&body).send().await.unwrap();
    assert_eq!(checked("post", &url, r).await.0, 202);
    // Behind a TLS proxy that says so, the https origin is this server's.
    let r = c
        .post(&url)
        .header("origin", format!("https://{authority}"))
        .header("x-forwarded-proto", "https")
        .json(&body)
        .send()
        .await
        .unwrap();
    assert_eq!(checked("post", &url, r).await.0, 202);
}

#[tokio::test(flavor = "multi_thread")]
async fn the_sign_in_cookie_holds_no_token_and_pages_are_never_framed() {
    let dir = tempfile::tempdir().unwrap();
    let token = "write-s3cret";
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[("PEGQ_API_TOKEN", token)]);
    let c = reqwest::Client::builder().redirect(reqwest::redirect::Policy::none()).build().unwrap();
    let r = c
        .post(s.url("/ui/login"))
        .header("content-type", "application/x-www-form-urlencoded")
        .body(format!("token={token}&next=/"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 303);
    assert_eq!(r.headers()["x-frame-options"], "DENY");
    let set_cookie = r.headers()["set-cookie"].to_str().unwrap().to_string();
    assert!(set_cookie.starts_with("pegq_session=") && set_cookie.contains("HttpOnly"), "{set_cookie}");
    assert!(
        !set_cookie.contains(token) && !set_cookie.contains(&hex(token)),
        "the cookie holds the token: {set_cookie}"
    );
    let cookie = set_cookie.split(';').next().unwrap().to_string();
    // The session reads, never writes; a cookie holding the token (as before) is no session.
    let url = s.url("/v1/jobs");
    let r = c.get(&url).header("cookie", &cookie).send().await.unwrap();
    assert_eq!(checked("get", &url, r).await.0, 200);
    let r = c.post(&url).header("cookie", &cookie).json(&json!({"kind": "train", "params": {}})).send().await.unwrap();
    assert_eq!(checked("post", &url, r).await.0, 401);
    for old in [format!("pegq_token={}", hex(token)), format!("pegq_session={}", hex(token))] {
        let r = c.get(&url).header("cookie", old.as_str()).send().await.unwrap();
        assert_eq!(checked("get", &url, r).await.0, 401, "{old}");
    }
    // Every page says it may not be framed, beside its CSP.
    let r = c.get(s.url("/ui/login")).send().await.unwrap();
    assert_eq!(r.headers()["x-frame-options"], "DENY");
    assert!(r.headers()["content-security-policy"].to_str().unwrap().contains("frame-ancestors 'none'"));
    let r = c.get(s.url("/")).header("cookie", &cookie).send().await.unwrap();
    assert_eq!((r.status().as_u16(), &r.headers()["x-frame-options"]), (200, &"DENY".parse().unwrap()));
}
