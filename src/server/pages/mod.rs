//! The dashboard: server-rendered HTML pages over the same store and pictures as the API.
//!
//! Every page has a permanent URL and works without JavaScript; `live.js` only adds the live
//! progress (from `/v1/events`). Templates are askama's (checked at compile time, output
//! escaped); the only unescaped output is SVG drawn by [`crate::charts`] from our own data.
//! Assets are embedded in the binary and every page is sent with a strict
//! Content-Security-Policy: nothing but this server's own scripts, styles and connections.

mod common;
mod compare;
mod episode;
mod evaluation;
mod jobs;
mod study;
mod weights;

pub use compare::{compare_page, rerun_page};
pub use episode::episode_page;
pub use evaluation::evaluation_page;
pub use jobs::index_page;
pub use study::study_page;
pub use weights::weights_page;

use askama::Template;
use axum::extract::{Form, Path, Query};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Redirect, Response};
use serde::Deserialize;

use super::error::ApiError;
use super::query::QueryParams;

/// Pages may load only this server's own scripts, styles and pictures, open event streams to
/// it, and be framed by nobody.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'none'; script-src 'self'; style-src 'self'; \
     img-src 'self'; connect-src 'self'; form-action 'self'; base-uri 'none'; frame-ancestors 'none'";

/// The cookie that lets a signed-in browser read (never write; see `server::authorize`). It
/// holds this server process's session value, never a token: the cookie jar cannot leak the
/// write token, and a restart signs every browser out.
pub const SESSION_COOKIE: &str = "pegq_session";

/// A new random session value (256 bits from the operating system's generator, as hex).
pub(in crate::server) fn new_session() -> std::sync::Arc<str> {
    hex(&rand::random::<[u8; 32]>()).into()
}

/// A rendered page with its status; errors render as pages too.
pub struct Page(StatusCode, Result<String, askama::Error>);

impl Page {
    pub fn ok(template: &impl Template) -> Self {
        Page(StatusCode::OK, template.render())
    }
}

impl IntoResponse for Page {
    fn into_response(self) -> Response {
        match self.1 {
            Ok(html) => {
                with_policy((self.0, [(header::CONTENT_TYPE, "text/html; charset=utf-8")], html).into_response())
            }
            Err(e) => {
                tracing::error!(error = %e, "a page did not render");
                (StatusCode::INTERNAL_SERVER_ERROR, "the page did not render").into_response()
            }
        }
    }
}

fn with_policy(mut response: Response) -> Response {
    let headers = response.headers_mut();
    headers.insert(header::CONTENT_SECURITY_POLICY, HeaderValue::from_static(CONTENT_SECURITY_POLICY));
    headers.insert(header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff"));
    headers.insert(header::REFERRER_POLICY, HeaderValue::from_static("same-origin"));
    // For browsers that predate CSP's frame-ancestors.
    headers.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    response
}

#[derive(Template)]
#[template(path = "error.html", config = "src/server/pages/askama.toml")]
struct ErrorPage {
    status: String,
    message: String,
}

/// What a page handler returns: a page, or the API's error drawn as a page.
pub type PageResult = Result<Page, PageError>;

pub struct PageError(ApiError);

impl<E: Into<ApiError>> From<E> for PageError {
    fn from(e: E) -> Self {
        PageError(e.into())
    }
}

/// A page's query parameters: refused with a page, like every other failure of a page.
pub struct PageQuery(pub QueryParams);

impl<S: Send + Sync> axum::extract::FromRequestParts<S> for PageQuery {
    type Rejection = PageError;

    async fn from_request_parts(parts: &mut axum::http::request::Parts, _: &S) -> Result<Self, Self::Rejection> {
        Ok(PageQuery(QueryParams::parse(parts.uri.query().unwrap_or(""))?))
    }
}

impl IntoResponse for PageError {
    fn into_response(self) -> Response {
        let status = self.0.status;
        let page = ErrorPage {
            status: format!("{} {}", status.as_u16(), status.canonical_reason().unwrap_or("")),
            message: self.0.message,
        };
        Page(status, page.render()).into_response()
    }
}

/// The dashboard's embedded assets, (name under /ui/assets/, content type, body): the one
/// list the route serves and the spec's enumeration of names is checked against.
pub const ASSETS: &[(&str, &str, &str)] = &[
    ("pegq.css", "text/css; charset=utf-8", include_str!("assets/pegq.css")),
    ("live.js", "text/javascript; charset=utf-8", include_str!("assets/live.js")),
    ("actions.js", "text/javascript; charset=utf-8", include_str!("assets/actions.js")),
    ("favicon.svg", "image/svg+xml", FAVICON),
];

const FAVICON: &str = include_str!("assets/favicon.svg");

/// An embedded asset.
pub async fn asset(Path(name): Path<String>) -> Response {
    match ASSETS.iter().find(|(known, ..)| *known == name) {
        Some(&(_, content_type, body)) => asset_response(content_type, body),
        None => PageError(ApiError::not_found(format!("no asset '{name}'"))).into_response(),
    }
}

/// `/favicon.ico`: the icon, for what names none (a picture or a file opened on its own),
/// where a browser asks the site's root for it.
pub async fn favicon() -> Response {
    asset_response("image/svg+xml", FAVICON)
}

fn asset_response(content_type: &'static str, body: &'static str) -> Response {
    let headers = [(header::CONTENT_TYPE, content_type), (header::CACHE_CONTROL, "public, max-age=3600")];
    with_policy((headers, body).into_response())
}

#[derive(Template)]
#[template(path = "login.html", config = "src/server/pages/askama.toml")]
struct LoginPage {
    next: String,
    error: Option<String>,
}

#[derive(Deserialize)]
pub struct LoginQuery {
    next: Option<String>,
}

/// Where to go after signing in: a path on this server, never another site; anything else
/// goes to `/`.
fn local_path(next: Option<String>) -> String {
    next.filter(|n| is_local_path(n)).unwrap_or_else(|| "/".into())
}

/// Whether `target` is a path of this origin and nothing a browser could read as another
/// origin: it starts with one `/`, holds no backslash (read as `/`), no control character or
/// space (browsers drop tabs and newlines, so `/\t/evil.example` becomes `//evil.example`), and
/// parses as a path with an optional query.
fn is_local_path(target: &str) -> bool {
    let mut chars = target.chars();
    chars.next() == Some('/')
        && !matches!(chars.next(), Some('/' | '\\'))
        && !target.chars().any(|c| c == '\\' || c.is_control() || c.is_whitespace())
        && target.parse::<axum::http::uri::PathAndQuery>().is_ok_and(|p| p.as_str() == target)
}

pub async fn login_page(Query(q): Query<LoginQuery>) -> Page {
    Page::ok(&LoginPage { next: local_path(q.next), error: None })
}

#[derive(Deserialize)]
pub struct LoginForm {
    token: String,
    next: Option<String>,
}

/// Check the token and keep the server's session value (not the token) in an HttpOnly,
/// same-site cookie.
pub async fn login(
    axum::extract::State(state): axum::extract::State<super::AppState>,
    Form(form): Form<LoginForm>,
) -> Response {
    let next = local_path(form.next);
    if !state.reads_with(form.token.trim()) {
        let page = LoginPage { next, error: Some("That is neither the API token nor the read token.".into()) };
        return Page(StatusCode::UNAUTHORIZED, page.render()).into_response();
    }
    let cookie = format!("{SESSION_COOKIE}={}; Path=/; HttpOnly; SameSite=Strict", state.session);
    let mut response = Redirect::to(&next).into_response();
    if let Ok(value) = HeaderValue::from_str(&cookie) {
        response.headers_mut().insert(header::SET_COOKIE, value);
    }
    with_policy(response)
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The session value in a request's cookie, if any.
pub fn cookie_session(headers: &axum::http::HeaderMap) -> Option<&str> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .find_map(|pair| pair.trim().strip_prefix(SESSION_COOKIE)?.strip_prefix('='))
}

/// Whether a path is a page (HTML), as opposed to the JSON API.
pub fn is_page(path: &str) -> bool {
    path == "/" || path.starts_with("/ui/")
}

/// Pages and assets anyone may load: the sign-in page and what it needs.
pub fn is_public_page(path: &str) -> bool {
    path == "/ui/login" || path == "/favicon.ico" || path.starts_with("/ui/assets/")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_session_is_found_among_cookies_and_is_random() {
        let session = new_session();
        assert_eq!(session.len(), 64);
        assert_ne!(session, new_session());
        let mut headers = axum::http::HeaderMap::new();
        let cookie = format!("other=1; {SESSION_COOKIE}={session}; last=2");
        headers.insert(header::COOKIE, HeaderValue::from_str(&cookie).unwrap());
        assert_eq!(cookie_session(&headers), Some(&*session));
        headers.insert(header::COOKIE, HeaderValue::from_static("pegq_token=zz"));
        assert_eq!(cookie_session(&headers), None);
    }

    #[test]
    fn sign_in_only_returns_to_this_server() {
        assert_eq!(local_path(Some("/ui/weights/3".into())), "/ui/weights/3");
        for elsewhere in ["//evil.example/", "https://evil.example/", "/\\evil.example", "ui"] {
            assert_eq!(local_path(Some(elsewhere.into())), "/", "{elsewhere}");
        }
        assert_eq!(local_path(None), "/");
    }

    #[test]
    fn only_paths_of_this_origin_are_followed_after_sign_in() {
        for good in ["/", "/ui/studies/3", "/ui/evaluations/1?method=m1&outcome=captured"] {
            assert_eq!(local_path(Some(good.into())), good);
        }
        for bad in [
            "//evil.example/",
            "/\t/evil.example/",
            "/\n/evil.example/",
            "/\\evil.example",
            "\\/evil.example",
            "/ /evil.example",
            "https://evil.example/",
            "evil.example",
            "/\u{7f}/evil.example",
            "",
        ] {
            assert_eq!(local_path(Some(bad.into())), "/", "{bad:?}");
        }
        assert_eq!(local_path(None), "/");
    }
}
