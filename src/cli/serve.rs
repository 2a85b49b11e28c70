//! `pegq serve`: the HTTP experiment server.

use std::io::Write;

use clap::Args;
use pegq::jobs::{JobSlots, SubmissionLimits, Threads};
use pegq::server::{Server, ServerConfig};

use super::runner::RunnerArgs;
use super::Failure;

#[derive(Args)]
#[command(after_help = "Environment:
  PEGQ_API_TOKEN   when set, every route but /healthz needs `Authorization: Bearer <token>`
                   (set but empty is refused; unset, the server is open: keep it on loopback)
  PEGQ_READ_TOKEN  with PEGQ_API_TOKEN: a second token that can only read (pages, GETs)
  DATABASE_URL     the database when --database is not given
  RUST_LOG         log filter (default info)")]
pub struct ServeArgs {
    /// Address to listen on, HOST:PORT (a name such as localhost is resolved; port 0 picks a
    /// free port).
    #[arg(long, default_value = "127.0.0.1:8080")]
    addr: String,
    /// The database: sqlite://PATH (or a path), created if missing, or
    /// postgres://USER@HOST[:PORT]/DB, shared with `pegq worker` processes.
    #[arg(long, env = "DATABASE_URL", default_value = "sqlite://pegq.db")]
    database: String,
    /// Serve the API without running jobs (`pegq worker` processes run them).
    #[arg(long)]
    api_only: bool,
    #[command(flatten)]
    runner: RunnerArgs,
    /// Episodes per unit (shard) of the evaluations and study cells submitted here, which idle
    /// workers compute ahead of a job's holder: a multiple of 8192. Raise it for many workers
    /// (docs/scaling.md).
    #[arg(long, default_value = "8192")]
    unit_episodes: pegq::store::UnitEpisodes,
    /// Threads of the simulation pool [all cores; at most 1024].
    #[arg(long)]
    workers: Option<Threads>,
    /// Jobs running at once; the others wait in the queue in order.
    #[arg(long, default_value_t = JobSlots::DEFAULT)]
    max_concurrent_jobs: JobSlots,
    /// Jobs that may wait in the queue; a submission beyond gets 429 with Retry-After.
    #[arg(long, default_value_t = SubmissionLimits::default().max_queued_jobs, value_parser = at_least_one())]
    max_queued_jobs: u64,
    /// Most episodes one evaluation (or training, as max_episodes) may request.
    #[arg(long, default_value_t = SubmissionLimits::default().max_episodes, value_parser = at_least_one())]
    max_episodes: u64,
    /// Most games one job may play in all (episodes x methods over every cell and M-1 run of
    /// a study, plus training episodes); a larger job gets 422.
    #[arg(long, default_value_t = SubmissionLimits::default().max_job_work, value_parser = at_least_one())]
    max_job_work: u64,
    /// Largest size, in MiB, the database may grow to; a job that would grow it further fails
    /// with a clear error, and the server and every earlier result stay [no limit].
    #[arg(long, value_parser = at_least_one())]
    max_database_mib: Option<u64>,
    /// Event streams (/v1/events, /v1/jobs/{id}/events) open at once; beyond, 503.
    #[arg(long, default_value_t = pegq::server::DEFAULT_MAX_STREAMS,
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=1_000_000))]
    max_streams: usize,
    /// Host names (or IP addresses) the server answers to besides the loopback ones and the
    /// address it listens on, comma-separated; `*` for any Host. Others get 421 (a guard
    /// against DNS rebinding); name the host users reach the server by.
    #[arg(long, env = "PEGQ_ALLOWED_HOSTS", default_value = "")]
    allowed_hosts: pegq::server::hosts::AllowedHosts,
    /// CSV downloads (episodes.csv, log.csv) streaming at once; one more gets 503 before its
    /// first byte, so a download that starts is not starved of the database halfway.
    #[arg(long, default_value_t = pegq::server::DEFAULT_MAX_DOWNLOADS,
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=1024))]
    max_downloads: usize,
    /// Largest ONNX model (bytes) a policy upload may hold; larger ones get 422.
    #[arg(long, default_value_t = pegq::domain::policy::DEFAULT_MAX_POLICY_BYTES,
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=1 << 30))]
    max_policy_bytes: usize,
}

fn at_least_one() -> clap::builder::RangedU64ValueParser<u64> {
    clap::value_parser!(u64).range(1..)
}

/// A token from the environment: unset is `None`; set but empty is refused, never read as
/// "no token" (that would run the server open by accident).
fn token(name: &str) -> Result<Option<String>, Failure> {
    match std::env::var(name) {
        Err(_) => Ok(None),
        Ok(t) if t.trim().is_empty() => {
            Err(Failure::Usage(format!("{name} is set but empty; unset it to run without a token")))
        }
        Ok(t) => Ok(Some(t)),
    }
}

pub fn run(args: ServeArgs) -> Result<(), Failure> {
    super::init_logging();
    let database_url = super::database_url(&args.database)?;
    let api_token = token("PEGQ_API_TOKEN")?;
    let read_token = token("PEGQ_READ_TOKEN")?;
    if read_token.is_some() && api_token.is_none() {
        return Err(Failure::Usage(
            "PEGQ_READ_TOKEN is set without PEGQ_API_TOKEN: writes would be open while reads are not".into(),
        ));
    }
    let limits = SubmissionLimits {
        max_queued_jobs: args.max_queued_jobs,
        max_episodes: args.max_episodes,
        max_job_work: args.max_job_work,
    };
    let runner = args.runner.config(!args.api_only, args.workers, args.max_concurrent_jobs, limits);
    super::async_runtime()?.block_on(async {
        let addr = tokio::net::lookup_host(&args.addr)
            .await
            .ok()
            .and_then(|mut addrs| addrs.next())
            .ok_or_else(|| Failure::Usage(format!("--addr: '{}' is not HOST:PORT of this machine", args.addr)))?;
        let config = ServerConfig {
            runner,
            unit_episodes: args.unit_episodes,
            max_database_bytes: args.max_database_mib.map(|m| m.saturating_mul(1 << 20)),
            api_token,
            read_token,
            max_streams: args.max_streams,
            allowed_hosts: args.allowed_hosts,
            max_downloads: args.max_downloads,
            max_policy_bytes: args.max_policy_bytes,
            ..ServerConfig::new(addr, database_url)
        };
        let server = Server::start(&config).await?;
        println!("pegq listening on http://{}", server.addr);
        let _ = std::io::stdout().flush();
        server.run(pegq::server::shutdown_signal()).await.map_err(Failure::runtime)
    })
}
