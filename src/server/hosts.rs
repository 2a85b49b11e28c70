//! The Host names this server answers to. A page of another site can make a browser send
//! requests to a loopback server under its own name (DNS rebinding: `attacker.example`
//! resolving to 127.0.0.1), and then reads them as same-origin; refusing every Host the server
//! was not bound to or configured with closes that door. `/healthz` answers any Host (load
//! balancers probe by address).

use std::net::{IpAddr, SocketAddr};

use axum::extract::{Request, State};
use axum::http::header;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::error::ApiError;
use super::AppState;

/// What `--allowed-hosts` lists: names (or IP addresses) besides the loopback ones, or `*`
/// for every Host.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AllowedHosts {
    any: bool,
    names: Vec<String>,
}

impl std::str::FromStr for AllowedHosts {
    type Err = String;

    /// A comma-separated list of host names or IP addresses (no ports), or `*`.
    fn from_str(list: &str) -> Result<Self, String> {
        let mut hosts = AllowedHosts::default();
        for name in list.split(',').map(str::trim).filter(|n| !n.is_empty()) {
            if name == "*" {
                hosts.any = true;
                continue;
            }
            let bare = name.trim_start_matches('[').trim_end_matches(']');
            // A colon belongs to an IPv6 address only: `name:port` is a mistake worth naming.
            let valid = bare.chars().all(|c| c.is_ascii_alphanumeric() || "-.:".contains(c))
                && (!bare.contains(':') || bare.parse::<std::net::Ipv6Addr>().is_ok());
            if !valid {
                return Err(format!("'{name}' is not a host name or IP address (give names without a scheme or port)"));
            }
            hosts.names.push(normalized(bare));
        }
        Ok(hosts)
    }
}

fn normalized(name: &str) -> String {
    name.trim_end_matches('.').to_ascii_lowercase()
}

/// The host of a `Host` header value (`name`, `name:port`, `[v6]` or `[v6]:port`), normalized.
fn host_name(value: &str) -> Option<String> {
    let name = if let Some(rest) = value.strip_prefix('[') {
        rest.split_once(']')?.0
    } else {
        match value.rsplit_once(':') {
            Some((name, port)) if port.bytes().all(|b| b.is_ascii_digit()) => name,
            _ => value,
        }
    };
    (!name.is_empty()).then(|| normalized(name))
}

impl AllowedHosts {
    /// Whether a request to `host` is meant for this server, bound to `bound`: a loopback
    /// name or address, the address it is bound to, or a configured name.
    pub fn allows(&self, host: &str, bound: SocketAddr) -> bool {
        if self.any {
            return true;
        }
        let Some(name) = host_name(host) else { return false };
        if name == "localhost" || name.ends_with(".localhost") || self.names.contains(&name) {
            return true;
        }
        match name.parse::<IpAddr>() {
            Ok(ip) => ip.is_loopback() || (!bound.ip().is_unspecified() && ip == bound.ip()),
            Err(_) => false,
        }
    }
}

/// Refuse (421) a request whose Host this server does not answer to.
pub(super) async fn allowed_host(State(state): State<AppState>, request: Request, next: Next) -> Response {
    if request.uri().path() == "/healthz" {
        return next.run(request).await;
    }
    let host = request.headers().get(header::HOST).and_then(|h| h.to_str().ok()).or(request.uri().host());
    match host {
        Some(host) if !state.allowed_hosts.allows(host, state.bound) => ApiError::misdirected(format!(
            "this server does not answer to the Host '{}'; start it with --allowed-hosts naming it",
            host.chars().take(100).collect::<String>()
        ))
        .into_response(),
        _ => next.run(request).await,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_the_bound_address_and_configured_names_are_allowed() {
        let loopback: SocketAddr = "127.0.0.1:8080".parse().unwrap();
        let none = AllowedHosts::default();
        for host in ["127.0.0.1:8080", "localhost:8080", "LOCALHOST", "[::1]:8080", "127.0.0.2", "app.localhost:1"] {
            assert!(none.allows(host, loopback), "{host}");
        }
        for host in ["rebind.attacker.example:8080", "10.0.0.5:8080", "", "[::1", "localhost.attacker.example"] {
            assert!(!none.allows(host, loopback), "{host}");
        }
        let bound: SocketAddr = "10.0.0.5:8080".parse().unwrap();
        assert!(none.allows("10.0.0.5:8080", bound));
        let any_interface: SocketAddr = "0.0.0.0:8080".parse().unwrap();
        assert!(!none.allows("0.0.0.0:8080", any_interface));
        let named: AllowedHosts = "pegq.lab.example, 192.168.1.7,[fe80::1]".parse().unwrap();
        for host in ["pegq.lab.example:8080", "PEGQ.lab.example.", "192.168.1.7", "[fe80::1]:80"] {
            assert!(named.allows(host, any_interface), "{host}");
        }
        assert!(!named.allows("other.example", any_interface));
        assert!("*".parse::<AllowedHosts>().unwrap().allows("anything.example", loopback));
        assert!("http://x.example".parse::<AllowedHosts>().unwrap_err().contains("without a scheme"));
        assert!("x.example:80".parse::<AllowedHosts>().unwrap_err().contains("without a scheme or port"));
    }
}
