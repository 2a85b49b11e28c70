//! Tokens and origins: a protected server's pages ask for the token, cookies never write, and a
//! page of another origin can neither submit nor cancel.

use super::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn protected_pages_ask_for_the_token_and_cookies_never_write() {
    let Some(browser) = Browser::start().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let env = [("PEGQ_API_TOKEN", "write-secret"), ("PEGQ_READ_TOKEN", "read-secret")];
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &env);

    browser.visit(&s.url("/?kind=train")).await;
    let here = browser.client.current_url().await.unwrap();
    assert_eq!(here.path(), "/ui/login", "a page without the token asks for it");
    // A wrong token is refused on the form's page.
    browser.client.find(Locator::Css("input[name=token]")).await.unwrap().send_keys("guess").await.unwrap();
    browser.client.find(Locator::Css("form.login button")).await.unwrap().click().await.unwrap();
    browser.client.wait().for_element(Locator::Css("p.error")).await.unwrap();
    // The chromedriver log shows the 401 of the refused form as an error; that one is expected.
    let _ = browser.console_errors().await;
    browser.client.find(Locator::Css("input[name=token]")).await.unwrap().send_keys("read-secret").await.unwrap();
    browser.client.find(Locator::Css("form.login button")).await.unwrap().click().await.unwrap();
    browser.client.wait().for_element(Locator::Css("form.filters")).await.unwrap();
    let here = browser.client.current_url().await.unwrap();
    assert_eq!((here.path(), here.query()), ("/", Some("kind=train")), "back where the browser was going");
    assert!(browser.console_errors().await.is_empty(), "the live events are authorized by the cookie too");

    // The cookie reads, but never writes: a page of another site cannot submit through it.
    let cookies = browser.client.get_all_cookies().await.unwrap();
    let cookie = cookies.iter().find(|c| c.name() == "pegq_session").expect("the session cookie");
    assert_eq!(cookie.http_only(), Some(true));
    assert!(!cookie.value().contains("write-secret") && !cookie.value().contains("read-secret"));
    let header = format!("pegq_session={}", cookie.value());
    let c = client();
    let r = exchange(c.get(s.url("/v1/jobs")).header("cookie", &header)).await;
    assert_eq!(r.status().as_u16(), 200);
    let r = exchange(
        c.post(s.url("/v1/jobs")).header("cookie", &header).json(&json!({"kind": "train", "params": {"episodes": 10}})),
    )
    .await;
    assert_eq!(r.status().as_u16(), 401);
    // The API itself still answers JSON 401 without a token, and no redirect.
    let r = exchange(c.get(s.url("/v1/jobs"))).await;
    assert_eq!(r.status().as_u16(), 401);

    // The page's cancel button writes only with the API token, which it asks for (the read
    // cookie it has is refused), then uses.
    let r = exchange(
        c.post(s.url("/v1/jobs"))
            .bearer_auth("write-secret")
            .json(&json!({"kind": "evaluate", "params": {"methods": ["m2"], "pursuers": 10, "episodes": 1_000_000}})),
    )
    .await;
    let id = r.json()["id"].as_i64().unwrap();
    browser.visit(&s.url("/")).await;
    browser.eval(&format!("document.querySelector('button[data-cancel=\"{id}\"]').click()")).await;
    let field = browser.client.wait().for_element(Locator::Css("form.token input[name=api_token]")).await.unwrap();
    let _ = browser.console_errors().await; // the refused (403) write is logged by the browser
    let job_status = || async {
        let r = exchange(c.get(s.url(&format!("/v1/jobs/{id}"))).bearer_auth("read-secret")).await;
        r.json()["status"].as_str().unwrap().to_string()
    };
    assert_ne!(job_status().await, "cancelled", "nothing is cancelled before the token is given");
    field.send_keys("write-secret").await.unwrap();
    browser.client.find(Locator::Css("form.token button")).await.unwrap().click().await.unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    while job_status().await != "cancelled" {
        assert!(Instant::now() < deadline, "the cancel with the token did not land");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    browser.client.clone().close().await.unwrap();
}

/// A page of another origin (`localhost` against the server's `127.0.0.1`) that tries what a
/// hostile site would: a `no-cors` fetch with a text/plain JSON body, a plain form post, and a
/// cancel, all against a server without a token.
fn attacker_page(target: &str, running: i64) -> String {
    format!(
        r#"<!doctype html><html><body><main>
<form id="f" method="post" action="{target}/v1/jobs" enctype="text/plain" target="sink">
<input name='{{"kind":"train","params":{{"episodes":10,"ignore":"' value='"}}}}'></form>
<iframe name="sink"></iframe>
<script>
fetch("{target}/v1/jobs", {{method: "POST", mode: "no-cors", headers: {{"Content-Type": "text/plain"}},
  body: JSON.stringify({{kind: "train", params: {{episodes: 10}}}})}});
fetch("{target}/v1/jobs/{running}/cancel", {{method: "POST", mode: "no-cors"}});
document.getElementById("f").submit();
</script></main></body></html>"#
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_page_of_another_origin_cannot_submit_or_cancel() {
    let Some(browser) = Browser::start().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--max-concurrent-jobs", "1"], &[]);
    let c = client();
    let (_, job) = post(&c, s.url("/v1/jobs"), &json!({"kind": "train", "params": {"episodes": 3000000}})).await;
    let running = job["id"].as_i64().unwrap();

    // The hostile site, served on another origin of this machine.
    let page = attacker_page(&s.base, running);
    let app = axum::Router::new().route("/", axum::routing::get(move || async move { axum::response::Html(page) }));
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    tokio::spawn(async move { axum::serve(listener, app).await });
    browser.client.goto(&format!("http://localhost:{port}/")).await.unwrap();
    browser.client.wait().for_element(Locator::Css("main")).await.unwrap();
    // The three hostile writes arrived, and were refused: wait for them in the server's count.
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    loop {
        let text = exchange(c.get(s.url("/metrics"))).await.text();
        let refused = common::metric(&text, "pegq_http_requests_total{method=\"POST\",status=\"403\"}").unwrap_or(0.0);
        if refused >= 3.0 {
            break;
        }
        assert!(std::time::Instant::now() < deadline, "the hostile page's writes never arrived: {text}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }

    let (_, jobs) = get(&c, s.url("/v1/jobs")).await;
    assert_eq!(jobs["jobs"].as_array().unwrap().len(), 1, "another site submitted a job: {jobs}");
    let (_, job) = get(&c, s.url(&format!("/v1/jobs/{running}"))).await;
    assert_eq!(job["status"], "running", "another site cancelled a job: {job}");
    post(&c, s.url(&format!("/v1/jobs/{running}/cancel")), &json!({})).await;
    browser.client.clone().close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn signing_in_never_leads_to_another_origin() {
    let Some(browser) = Browser::start().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let env = [("PEGQ_API_TOKEN", "write-secret")];
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &[], &env);
    let server = url::Url::parse(&s.base).unwrap();
    for next in ["/%09/evil.example/", "/%0A/evil.example/", "//evil.example/", "/%5Cevil.example/"] {
        browser.client.goto(&s.url(&format!("/ui/login?next={next}"))).await.unwrap();
        let token = browser.client.wait().for_element(Locator::Css("input[name=token]")).await.unwrap();
        token.send_keys("write-secret").await.unwrap();
        browser.client.find(Locator::Css("form.login button")).await.unwrap().click().await.unwrap();
        browser.client.wait().for_element(Locator::Css("form.filters")).await.unwrap();
        let here = browser.client.current_url().await.unwrap();
        assert_eq!((here.host_str(), here.port()), (server.host_str(), server.port()), "next={next} led to {here}");
        assert_eq!(here.path(), "/", "next={next}");
    }
    browser.client.clone().close().await.unwrap();
}
