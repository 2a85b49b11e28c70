//! `pegq worker`: runs jobs from a shared database until stopped.

use clap::Args;
use pegq::jobs::{JobSlots, SubmissionLimits, Threads};

use super::runner::RunnerArgs;
use super::Failure;

#[derive(Args)]
pub struct WorkerArgs {
    /// The shared database, postgres://USER@HOST[:PORT]/DB (a sqlite:// file works for workers
    /// on one machine).
    #[arg(long, env = "DATABASE_URL")]
    database: String,
    /// Simulation threads [all cores; at most 1024].
    #[arg(long)]
    threads: Option<Threads>,
    /// Jobs this worker runs at once.
    #[arg(long, default_value = "1")]
    max_concurrent_jobs: JobSlots,
    #[command(flatten)]
    runner: RunnerArgs,
}

pub fn run(args: WorkerArgs) -> Result<(), Failure> {
    super::init_logging();
    let database_url = super::database_url(&args.database)?;
    // Submissions go through the API, which checks them; a worker only runs jobs.
    let config = args.runner.config(true, args.threads, args.max_concurrent_jobs, SubmissionLimits::NONE);
    super::async_runtime()?.block_on(async {
        let store =
            pegq::store::Store::open(&database_url, None).await.map_err(|e| Failure::opening(&database_url, e))?;
        pegq::jobs::run_worker(store, config, pegq::server::shutdown_signal()).await.map_err(Failure::runtime)
    })
}
