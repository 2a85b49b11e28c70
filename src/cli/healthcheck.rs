//! `pegq healthcheck`: exit 0 when a server answers `GET /healthz` with 200, or (with
//! `--database`) when the database of a worker answers. Container images have no curl, so
//! compose's healthchecks run this.

use std::io::{Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::Duration;

use clap::Args;

use super::Failure;

#[derive(Args)]
pub struct HealthcheckArgs {
    /// The server to ask, as http://HOST:PORT.
    #[arg(long, default_value = "http://127.0.0.1:8080", conflicts_with = "database")]
    url: String,
    /// Check instead that the database answers (a worker has no HTTP port): the URL of
    /// DATABASE_URL, or this one.
    #[arg(long, num_args = 0..=1, default_missing_value = "", value_name = "URL")]
    database: Option<String>,
    /// Seconds to wait for an answer.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..=60))]
    timeout: u64,
}

pub fn run(args: HealthcheckArgs) -> Result<(), Failure> {
    let timeout = Duration::from_secs(args.timeout);
    match args.database {
        Some(url) => {
            let url = match url.is_empty() {
                true => std::env::var("DATABASE_URL")
                    .map_err(|_| Failure::Usage("--database: give its URL or set DATABASE_URL".into()))?,
                false => url,
            };
            let url = super::database_url(&url)?;
            let ping = async {
                tokio::time::timeout(timeout, pegq::store::Store::ping_url(&url))
                    .await
                    .map_err(|_| Failure::Runtime(format!("the database did not answer within {}s", args.timeout)))?
                    .map_err(|e| Failure::Runtime(format!("{}: {e}", pegq::store::redacted(&url))))
            };
            super::async_runtime()?.block_on(ping)?;
            println!("database ok");
            Ok(())
        }
        None => {
            let status = healthz_status(&args.url, timeout)?;
            if status == 200 {
                println!("ok");
                Ok(())
            } else {
                Err(Failure::Runtime(format!("{}/healthz answered {status}", args.url.trim_end_matches('/'))))
            }
        }
    }
}

/// The status code of `GET /healthz` on `url` (plain HTTP/1.1: the server listens without TLS).
fn healthz_status(url: &str, timeout: Duration) -> Result<u16, Failure> {
    let authority = url
        .strip_prefix("http://")
        .map(|rest| rest.trim_end_matches('/'))
        .filter(|a| !a.is_empty() && !a.contains('/'))
        .ok_or_else(|| Failure::Usage(format!("--url: expected http://HOST:PORT, got '{url}'")))?;
    let unreachable = |e: std::io::Error| Failure::Runtime(format!("{url}: {e}"));
    let addr = authority
        .to_socket_addrs()
        .map_err(|e| Failure::Usage(format!("--url: '{authority}' is not HOST:PORT ({e})")))?
        .next()
        .ok_or_else(|| Failure::Usage(format!("--url: '{authority}' resolves to no address")))?;
    let mut stream = TcpStream::connect_timeout(&addr, timeout).map_err(unreachable)?;
    stream.set_read_timeout(Some(timeout)).map_err(unreachable)?;
    stream.set_write_timeout(Some(timeout)).map_err(unreachable)?;
    write!(stream, "GET /healthz HTTP/1.1\r\nHost: {authority}\r\nConnection: close\r\n\r\n").map_err(unreachable)?;
    let mut head = [0u8; 64];
    let read = stream.read(&mut head).map_err(unreachable)?;
    let line = String::from_utf8_lossy(&head[..read]);
    // "HTTP/1.1 200 OK"
    line.split_whitespace()
        .nth(1)
        .and_then(|code| code.parse().ok())
        .ok_or_else(|| Failure::Runtime(format!("{url} did not answer HTTP: '{}'", line.trim())))
}
