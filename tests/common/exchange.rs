//! The one way a test sends a request: [`exchange`] sends it and checks the answer against
//! api/openapi.yaml (the route, the status, the media type, and a JSON body against its
//! schema) before the test reads it; [`stream`] checks all but the body of an answer the test
//! reads as it comes (an event stream, a download held open). A request sent any other way
//! must be listed in [`RAW_TRANSPORT`] with the reason; tests/architecture holds every other
//! request to this.

use std::io::Read;

use serde_json::Value;

use super::contract;

/// The tests that send requests of their own, by file and function, and why they cannot go
/// through [`exchange`] (which reads a whole body and checks it).
/// (None so far: gzip bodies, redirects, cookies and hostile headers all go through
/// [`exchange`], and open streams through [`stream`].)
pub const RAW_TRANSPORT: &[(&str, &str, &str)] = &[];

/// A response, read whole and checked.
pub struct Answer {
    status: reqwest::StatusCode,
    headers: reqwest::header::HeaderMap,
    /// As received (still gzip-encoded if the server compressed it).
    body: Vec<u8>,
    /// The body with its content encoding undone.
    decoded: Vec<u8>,
}

impl Answer {
    pub fn status(&self) -> reqwest::StatusCode {
        self.status
    }

    pub fn headers(&self) -> &reqwest::header::HeaderMap {
        &self.headers
    }

    /// The body as it came over the wire.
    pub fn bytes(&self) -> &[u8] {
        &self.body
    }

    /// The body as text, its content encoding undone.
    pub fn text(&self) -> String {
        String::from_utf8(self.decoded.clone()).expect("a text body is UTF-8")
    }

    /// The status and [`Answer::json_or_null`], as `get` and `post` give them.
    pub fn status_and_json(&self) -> (u16, Value) {
        (self.status.as_u16(), self.json_or_null())
    }

    /// The body as JSON where it is JSON, else null (what `get` and `post` give).
    pub fn json_or_null(&self) -> Value {
        let json =
            self.headers.get("content-type").is_some_and(|t| t.to_str().unwrap_or("").starts_with("application/json"));
        if json {
            self.json()
        } else {
            Value::Null
        }
    }

    /// The body as JSON, its content encoding undone.
    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.decoded).unwrap_or_else(|e| panic!("a JSON body: {e}: {}", self.text()))
    }
}

/// Send `request`: its method, its URL and the response.
async fn send(request: reqwest::RequestBuilder) -> (String, String, reqwest::Response) {
    let (client, request) = request.build_split();
    let request = request.expect("the test's request builds");
    let method = request.method().as_str().to_lowercase();
    let url = request.url().to_string();
    let response = client.execute(request).await.unwrap_or_else(|e| panic!("{method} {url}: {e}"));
    (method, url, response)
}

/// The response's content type, or "" without one.
fn content_type(response: &reqwest::Response) -> String {
    response.headers().get("content-type").map(|v| v.to_str().unwrap_or("").to_string()).unwrap_or_default()
}

/// Send `request` and check its answer's route, status and media type against the spec,
/// leaving the body to be read as it comes.
pub async fn stream(request: reqwest::RequestBuilder) -> reqwest::Response {
    let (method, url, response) = send(request).await;
    let status = response.status().as_u16();
    contract::check_media(&method, &url, status, &content_type(&response));
    contract::check(&method, &url, status, None);
    response
}

/// Send `request`, read its answer and check it against the spec.
pub async fn exchange(request: reqwest::RequestBuilder) -> Answer {
    let (method, url, response) = send(request).await;
    let status = response.status();
    let headers = response.headers().clone();
    let content_type = content_type(&response);
    assert!(!content_type.starts_with("text/event-stream"), "{method} {url}: a stream is read raw (RAW_TRANSPORT)");
    contract::check_media(&method, &url, status.as_u16(), &content_type);
    let body = response.bytes().await.unwrap_or_else(|e| panic!("{method} {url}: no body: {e}")).to_vec();
    let decoded = if headers.get("content-encoding").is_some_and(|e| e == "gzip") {
        let mut plain = Vec::new();
        flate2::read::GzDecoder::new(&body[..]).read_to_end(&mut plain).expect("a gzip body decodes");
        plain
    } else {
        body.clone()
    };
    let json = content_type.starts_with("application/json").then(|| {
        serde_json::from_slice::<Value>(&decoded).unwrap_or_else(|e| panic!("{method} {url}: a JSON body: {e}"))
    });
    contract::check(&method, &url, status.as_u16(), json.as_ref());
    Answer { status, headers, body, decoded }
}
