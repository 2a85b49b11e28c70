//! The commands of the `pegq` binary, one file each, over the library. What they share: how a
//! failure is reported, output files, thread pools, logging and the progress bar.

pub mod bench;
pub mod eval;
pub mod healthcheck;
mod policy_args;
mod progress;
pub mod reproduce;
mod runner;
pub mod serve;
pub mod solve_game;
pub mod study;
pub mod train;
pub mod worker;

use std::io::IsTerminal;
use std::path::Path;

use pegq::engine::params::ParamError;
use pegq::engine::training::TrainingError;
use pegq::jobs::Threads;
use pegq::lab::files::FileError;

pub use progress::Progress;

/// A failure, reported as `error: ...` with exit code 2 for bad input and 1 otherwise.
pub enum Failure {
    Usage(String),
    Runtime(String),
}

impl From<ParamError> for Failure {
    fn from(e: ParamError) -> Self {
        Failure::Usage(format!("--{}: {}", e.field.replace('_', "-"), e.message))
    }
}

/// A diverged run is not bad input (its parameters were valid): a runtime failure, exit 1.
impl From<TrainingError> for Failure {
    fn from(e: TrainingError) -> Self {
        match e {
            TrainingError::Params(e) => e.into(),
            other => Failure::Runtime(other.to_string()),
        }
    }
}

impl From<FileError> for Failure {
    fn from(e: FileError) -> Self {
        match e {
            FileError::Write { .. } => Failure::Runtime(e.to_string()),
            _ => Failure::Usage(e.to_string()),
        }
    }
}

impl Failure {
    /// A runtime failure from anything that displays.
    pub fn runtime(e: impl std::fmt::Display) -> Self {
        Failure::Runtime(e.to_string())
    }

    /// A database that cannot be opened: bad input (exit 2) when the URL or a flag cannot go
    /// with it (a scheme that is neither backend's, a size cap on PostgreSQL), else a failure.
    pub fn opening(url: &str, e: pegq::store::StoreError) -> Self {
        let message = format!("cannot open the database {}: {e}", pegq::store::redacted(url));
        match e {
            pegq::store::StoreError::Unsupported(_) => Failure::Usage(message),
            _ => Failure::Runtime(message),
        }
    }
}

impl From<pegq::server::ServerError> for Failure {
    fn from(e: pegq::server::ServerError) -> Self {
        match e {
            pegq::server::ServerError::Store { url, source } => Failure::opening(&url, source),
            other => Failure::runtime(other),
        }
    }
}

/// Logs on stderr (info unless RUST_LOG says otherwise), coloured only on a terminal.
pub fn init_logging() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .init();
}

/// The async runtime of the long-running commands (serve, worker).
pub fn async_runtime() -> Result<tokio::runtime::Runtime, Failure> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| Failure::Runtime(format!("cannot start the async runtime: {e}")))
}

/// The database URL of `--database`, or a usage error naming the flag.
pub fn database_url(given: &str) -> Result<String, Failure> {
    pegq::server::database_url(given).map_err(|e| Failure::Usage(format!("--database: {e}")))
}

/// The pool of a one-shot command: `--threads`, or every core.
pub fn thread_pool(threads: Option<Threads>) -> Result<rayon::ThreadPool, Failure> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.map_or(0, Threads::get))
        .build()
        .map_err(|e| Failure::Runtime(format!("cannot start the worker pool: {e}")))
}

/// Whether two paths name the same existing file (through links and relative parts).
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// Refuse an output path before spending a run on it: it must be creatable and writable.
/// (The file is created empty now and written when the run ends.)
pub fn writable(path: &Path, flag: &str) -> Result<(), Failure> {
    if path.is_dir() {
        return Err(Failure::Usage(format!("{flag}: {} is a directory", path.display())));
    }
    std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(path)
        .map(drop)
        .map_err(|e| Failure::Usage(format!("{flag}: cannot write {}: {e}", path.display())))
}

/// Write a finished output file (text or SVG).
pub fn write_file(path: &Path, contents: impl AsRef<[u8]>) -> Result<(), Failure> {
    std::fs::write(path, contents).map_err(|e| Failure::Runtime(format!("cannot write {}: {e}", path.display())))
}

pub fn print_json(value: &impl serde::Serialize) -> Result<(), Failure> {
    println!("{}", serde_json::to_string_pretty(value).map_err(Failure::runtime)?);
    Ok(())
}
