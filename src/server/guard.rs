//! The layers every request passes: request counts, same-origin writes, JSON bodies, and
//! the tokens (constant-time comparison, the read cookie for GET and HEAD only).

use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::{header, Method as HttpMethod};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use subtle::ConstantTimeEq;

use super::error::ApiError;
use super::{pages, AppState, SharedState};

pub(super) async fn count_requests(State(state): State<AppState>, request: Request, next: Next) -> Response {
    let method = request.method().as_str().to_string();
    let response = next.run(request).await;
    state.requests.count(&method, response.status().as_u16());
    response
}

/// Writes come from this server's own pages or from programs, never from another site's: a
/// write whose `Origin` is another origin, or that the browser marks `Sec-Fetch-Site:
/// cross-site` or `same-site`, is refused (403), and an API write with a body must say
/// `Content-Type: application/json` (415), which a page of another origin cannot send without
/// asking first (CORS preflight, which this server never grants). Callers that send neither
/// header (curl, scripts) are unaffected. Checked before the token: so even a server without
/// one takes no writes from other sites.
pub(super) async fn same_origin_writes(request: Request, next: Next) -> Response {
    if matches!(*request.method(), HttpMethod::GET | HttpMethod::HEAD | HttpMethod::OPTIONS) {
        return next.run(request).await;
    }
    let headers = request.headers();
    if let Some(site) = headers.get("sec-fetch-site") {
        if !matches!(site.to_str(), Ok("same-origin" | "none")) {
            return ApiError::forbidden("writes from another site are refused (Sec-Fetch-Site)").into_response();
        }
    }
    if let Some(origin) = headers.get(header::ORIGIN) {
        let host = headers.get(header::HOST).and_then(|h| h.to_str().ok());
        // This server speaks plain HTTP; a TLS proxy in front says so in X-Forwarded-Proto
        // (which a page of another site cannot send without a preflight, never granted).
        let scheme = headers.get("x-forwarded-proto").and_then(|p| p.to_str().ok()).unwrap_or("http");
        if !origin.to_str().is_ok_and(|o| host.is_some_and(|h| same_origin(o, scheme, h))) {
            return ApiError::forbidden("writes from another origin are refused (Origin is not this server)")
                .into_response();
        }
    }
    let has_body = headers.get(header::CONTENT_LENGTH).is_some_and(|n| n.as_bytes() != b"0")
        || headers.contains_key(header::TRANSFER_ENCODING);
    if has_body && !pages::is_page(request.uri().path()) && !is_json(headers.get(header::CONTENT_TYPE)) {
        return ApiError::unsupported_media_type("a request body must be JSON: send Content-Type: application/json")
            .into_response();
    }
    next.run(request).await
}

/// Whether an `Origin` (`scheme://host[:port]`) names the scheme and host a request was sent
/// to.
pub(super) fn same_origin(origin: &str, server_scheme: &str, host: &str) -> bool {
    let Some((scheme, authority)) = origin.split_once("://") else { return false };
    if !scheme.eq_ignore_ascii_case(server_scheme.trim()) {
        return false;
    }
    let default_port = match scheme {
        "http" => ":80",
        "https" => ":443",
        _ => return false,
    };
    let authority = authority.strip_suffix(default_port).unwrap_or(authority);
    let host = host.strip_suffix(default_port).unwrap_or(host);
    authority.eq_ignore_ascii_case(host)
}

/// Whether a Content-Type is JSON (`application/json`, with parameters such as a charset).
pub(super) fn is_json(content_type: Option<&axum::http::HeaderValue>) -> bool {
    let Some(value) = content_type.and_then(|v| v.to_str().ok()) else { return false };
    let essence = value.split(';').next().unwrap_or("").trim();
    essence.eq_ignore_ascii_case("application/json")
}

/// The bearer token of a request (the scheme is case-insensitive, RFC 7235).
pub(super) fn bearer(request: &Request) -> Option<&str> {
    let value = request.headers().get(header::AUTHORIZATION)?.to_str().ok()?;
    let (scheme, token) = value.trim().split_once(' ')?;
    scheme.eq_ignore_ascii_case("bearer").then(|| token.trim())
}

/// Constant time in the content (only a length mismatch returns early).
pub(super) fn same_token(presented: &str, token: &str) -> bool {
    presented.as_bytes().ct_eq(token.as_bytes()).into()
}

impl SharedState {
    /// Whether `token` may read: the API token or the read token.
    pub(super) fn reads_with(&self, token: &str) -> bool {
        let matches = |t: &Option<Arc<str>>| t.as_deref().is_some_and(|t| same_token(token, t));
        self.api_token.is_none() || matches(&self.api_token) || matches(&self.read_token)
    }
}

/// Bearer tokens guard every route but /healthz and the sign-in page. Pages and other reads
/// also take the session cookie the sign-in page sets; writes never do, so a page of another
/// site cannot make a signed-in browser submit or cancel.
pub(super) async fn authorize(State(state): State<AppState>, request: Request, next: Next) -> Response {
    let Some(api_token) = &state.api_token else {
        return next.run(request).await;
    };
    let path = request.uri().path();
    if path == "/healthz" || pages::is_public_page(path) {
        return next.run(request).await;
    }
    let reading = matches!(*request.method(), HttpMethod::GET | HttpMethod::HEAD);
    if reading && pages::cookie_session(request.headers()).is_some_and(|s| same_token(s, &state.session)) {
        return next.run(request).await;
    }
    let presented = bearer(&request).unwrap_or("");
    if same_token(presented, api_token) {
        return next.run(request).await;
    }
    if let Some(read_token) = &state.read_token {
        if same_token(presented, read_token) {
            if reading {
                return next.run(request).await;
            }
            return ApiError::forbidden("the read token can only read; submitting and cancelling need PEGQ_API_TOKEN")
                .into_response();
        }
    }
    if reading && pages::is_page(path) {
        let here = request.uri().path_and_query().map_or(path, |p| p.as_str());
        let target = format!("/ui/login?next={}", percent_encode(here));
        return axum::response::Redirect::to(&target).into_response();
    }
    ApiError::unauthorized().into_response()
}

/// A URL query value: everything but unreserved characters percent-encoded.
pub(super) fn percent_encode(text: &str) -> String {
    text.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' | b'/' => (b as char).to_string(),
            _ => format!("%{b:02X}"),
        })
        .collect()
}
