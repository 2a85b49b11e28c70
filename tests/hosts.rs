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
    let r = exchange(
        request.header("host", host).header("origin", format!("http://{host}")).header("sec-fetch-site", "same-origin"),
    )
    .await;
    r.status_and_json()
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
async fn the_allowed_hosts_come_from_the_environment_too() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(
        &dir.path().join("pegq.db"),
        &[],
        &[("PEGQ_ALLOWED_HOSTS", "pegq.lab.example,lab2.example")],
    );
    let c = client();
    let port = s.url("/").split(':').nth(2).unwrap().trim_end_matches('/').to_string();
    for host in ["pegq.lab.example", "lab2.example", "localhost"] {
        assert_eq!(with_host(&c, "get", s.url("/v1/jobs"), &format!("{host}:{port}")).await.0, 200, "{host}");
    }
    assert_eq!(with_host(&c, "get", s.url("/v1/jobs"), &format!("other.example:{port}")).await.0, 421);
}

#[tokio::test(flavor = "multi_thread")]
async fn an_origin_must_match_the_scheme_too() {
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[]);
    let c = client();
    let url = s.url("/v1/jobs");
    let authority = url.split('/').nth(2).unwrap().to_string();
    let body = json!({"kind": "train", "params": {"episodes": 5}});
    let r = exchange(c.post(&url).header("origin", format!("https://{authority}")).json(&body)).await;
    let (status, refused) = r.status_and_json();
    assert_eq!(status, 403, "an https origin on an http server: {refused}");
    let r = exchange(c.post(&url).header("origin", format!("http://{authority}")).json(&body)).await;
    assert_eq!(r.status_and_json().0, 202);
    // Behind a TLS proxy that says so, the https origin is this server's.
    let r = exchange(
        c.post(&url).header("origin", format!("https://{authority}")).header("x-forwarded-proto", "https").json(&body),
    )
    .await;
    assert_eq!(r.status_and_json().0, 202);
}

#[tokio::test(flavor = "multi_thread")]
async fn the_sign_in_cookie_holds_no_token_and_pages_are_never_framed() {
    let dir = tempfile::tempdir().unwrap();
    let token = "write-s3cret";
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[("PEGQ_API_TOKEN", token)]);
    let c = reqwest::Client::builder().redirect(reqwest::redirect::Policy::none()).build().unwrap();
    let r = exchange(
        c.post(s.url("/ui/login"))
            .header("content-type", "application/x-www-form-urlencoded")
            .body(format!("token={token}&next=/")),
    )
    .await;
    assert_eq!(r.status().as_u16(), 303);
    assert_eq!(r.headers()["x-frame-options"], "DENY");
    let set_cookie = r.headers()["set-cookie"].to_str().unwrap().to_string();
    assert!(set_cookie.starts_with("pegq_session=") && set_cookie.contains("HttpOnly"), "{set_cookie}");
    let attributes: Vec<&str> = set_cookie.split(';').map(str::trim).collect();
    assert!(attributes.contains(&"SameSite=Strict") && attributes.contains(&"Path=/"), "{set_cookie}");
    assert!(
        !set_cookie.contains(token) && !set_cookie.contains(&hex(token)),
        "the cookie holds the token: {set_cookie}"
    );
    let cookie = set_cookie.split(';').next().unwrap().to_string();
    // The session reads, never writes; a cookie holding the token (as before) is no session.
    let url = s.url("/v1/jobs");
    let r = exchange(c.get(&url).header("cookie", &cookie)).await;
    assert_eq!(r.status_and_json().0, 200);
    let r = exchange(c.post(&url).header("cookie", &cookie).json(&json!({"kind": "train", "params": {}}))).await;
    assert_eq!(r.status_and_json().0, 401);
    for old in [format!("pegq_token={}", hex(token)), format!("pegq_session={}", hex(token))] {
        let r = exchange(c.get(&url).header("cookie", old.as_str())).await;
        assert_eq!(r.status_and_json().0, 401, "{old}");
    }
    // Every page says it may not be framed, beside its CSP.
    let r = exchange(c.get(s.url("/ui/login"))).await;
    assert_eq!(r.headers()["x-frame-options"], "DENY");
    assert!(r.headers()["content-security-policy"].to_str().unwrap().contains("frame-ancestors 'none'"));
    let r = exchange(c.get(s.url("/")).header("cookie", &cookie)).await;
    assert_eq!((r.status().as_u16(), &r.headers()["x-frame-options"]), (200, &"DENY".parse().unwrap()));
    // A restart signs browsers out: the session is a value of the process, not of the database.
    s.terminate();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &[("PEGQ_API_TOKEN", token)]);
    let r = exchange(c.get(s.url("/v1/jobs")).header("cookie", &cookie)).await;
    assert_eq!(r.status().as_u16(), 401, "the old session still reads after a restart");
    let r = exchange(c.get(s.url("/")).header("cookie", &cookie)).await;
    assert_eq!(r.status().as_u16(), 303, "a page sends the signed-out browser to sign in");
}
