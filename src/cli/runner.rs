//! Flags of a process that runs jobs, shared by `serve` and `worker`.

use clap::Args;
use pegq::jobs::{JobSlots, LeaseSeconds, Nice, RunnerConfig, SubmissionLimits, Threads};

#[derive(Args)]
pub struct RunnerArgs {
    /// The name this process lists under in GET /v1/workers [HOST-PID].
    #[arg(long)]
    pub name: Option<String>,
    /// Seconds a running job stays this process's without a heartbeat (0.1 to 86400); after a
    /// crash its jobs resume (here or in another worker) once their lease has expired.
    #[arg(long, default_value_t = LeaseSeconds::DEFAULT)]
    pub lease_seconds: LeaseSeconds,
    /// Nice value (0 to 19) of the simulation threads, so the API stays responsive while they
    /// keep every core busy; 0 runs them at the process's priority.
    #[arg(long, default_value_t = Nice::DEFAULT)]
    pub worker_nice: Nice,
    /// Replay memory, in MiB, this process's trainings may hold at once (a transition takes
    /// 304 bytes, so `replay.capacity` 1e6 is 290 MiB): a training that would exceed it waits
    /// for others to finish; one larger than all of it is refused.
    #[arg(long, default_value_t = pegq::jobs::DEFAULT_MAX_REPLAY_MIB, value_parser = clap::value_parser!(u64).range(1..=1 << 30))]
    pub max_replay_mib: u64,
}

impl RunnerArgs {
    /// The runner's config with `threads` (every core when unset) and `max_concurrent_jobs`.
    pub fn config(
        self,
        runs_jobs: bool,
        threads: Option<Threads>,
        max_concurrent_jobs: JobSlots,
        limits: SubmissionLimits,
    ) -> RunnerConfig {
        RunnerConfig {
            runs_jobs,
            worker_name: self.name,
            lease: self.lease_seconds,
            threads: threads.unwrap_or_else(Threads::all_cores),
            worker_nice: self.worker_nice,
            max_concurrent_jobs,
            limits,
            max_replay_bytes: self.max_replay_mib * pegq::jobs::MIB,
        }
    }
}
