//! The runner's settings. Each bounded value is a type that checks itself once, where it is
//! parsed (the command line parses these types directly), so a config cannot hold a value
//! the runner would trip over.

use std::fmt;
use std::str::FromStr;

/// A setting outside its range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("must be {expected}, got '{given}'")]
pub struct ConfigError {
    expected: &'static str,
    given: String,
}

impl ConfigError {
    fn new(expected: &'static str, given: impl fmt::Display) -> Self {
        Self { expected, given: given.to_string() }
    }
}

/// Most threads a pool may have, and most jobs a process may run at once: far beyond any
/// machine this runs on, so a typo cannot hang start-up spawning a hundred thousand threads.
pub const MAX_THREADS: usize = 1024;

/// A setting of type `$inner` that holds only values in `$range`: checked once where it is
/// made (`new`) or parsed (`FromStr`, the command line's parser), printed as the number.
macro_rules! bounded {
    ($(#[$doc:meta])* $name:ident($inner:ty) in $range:expr, $expected:literal) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct $name($inner);

        impl $name {
            pub fn new(value: $inner) -> Result<Self, ConfigError> {
                if ($range).contains(&value) {
                    Ok(Self(value))
                } else {
                    Err(ConfigError::new($expected, value))
                }
            }

            pub fn get(self) -> $inner {
                self.0
            }
        }

        impl FromStr for $name {
            type Err = ConfigError;
            fn from_str(s: &str) -> Result<Self, ConfigError> {
                s.trim().parse::<$inner>().map_err(|_| ConfigError::new($expected, s)).and_then(Self::new)
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                self.0.fmt(f)
            }
        }
    };
}

bounded!(
    /// Threads of a simulation pool: 1 to [`MAX_THREADS`].
    Threads(usize) in 1..=MAX_THREADS,
    "a whole number from 1 to 1024"
);

bounded!(
    /// Jobs (or units) a process runs at once: 1 to [`MAX_THREADS`].
    JobSlots(usize) in 1..=MAX_THREADS,
    "a whole number from 1 to 1024"
);

bounded!(
    /// How long a claimed job stays its holder's without a heartbeat: 0.1 s to a day. Shorter
    /// would expire between the heartbeats of a busy process.
    LeaseSeconds(f64) in 0.1..=86_400.0,
    "a number of seconds from 0.1 to 86400"
);

bounded!(
    /// Nice value of the simulation threads, 0 to 19 (Linux): raised so that the API answers
    /// promptly while simulations keep every core busy; 0 leaves them at the process's priority.
    Nice(i32) in 0..=19,
    "a whole number from 0 to 19"
);

impl Threads {
    /// One per core of this machine.
    pub fn all_cores() -> Self {
        Self(std::thread::available_parallelism().map_or(1, |n| n.get()).min(MAX_THREADS))
    }
}

impl JobSlots {
    pub const DEFAULT: JobSlots = JobSlots(2);
}

impl LeaseSeconds {
    pub const DEFAULT: LeaseSeconds = LeaseSeconds(10.0);
}

impl Nice {
    pub const DEFAULT: Nice = Nice(10);
}

/// What a submission may ask for. A process that only runs jobs (`pegq worker`) takes
/// [`SubmissionLimits::NONE`]: submissions reach it through an API server that checked them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SubmissionLimits {
    /// Jobs that may wait in the queue; beyond, submissions are refused (429).
    pub max_queued_jobs: u64,
    /// Most episodes one evaluation (or training, as max_episodes) may ask for.
    pub max_episodes: u64,
    /// Most games one job may play in all (see [`crate::domain::JobSpec::work`]).
    pub max_job_work: u64,
}

impl SubmissionLimits {
    pub const NONE: SubmissionLimits =
        SubmissionLimits { max_queued_jobs: u64::MAX, max_episodes: u64::MAX, max_job_work: u64::MAX };
}

impl Default for SubmissionLimits {
    /// The server's defaults.
    fn default() -> Self {
        SubmissionLimits {
            max_queued_jobs: 10_000,
            max_episodes: 10_000_000,
            max_job_work: crate::domain::DEFAULT_MAX_JOB_WORK,
        }
    }
}

#[derive(Clone, Debug)]
pub struct RunnerConfig {
    /// Whether this process runs jobs (a worker) or only takes and answers them (`--api-only`).
    pub runs_jobs: bool,
    /// The name this process registers under as a worker (default: host and process id).
    pub worker_name: Option<String>,
    /// How long a claimed job stays this process's without a heartbeat; a job whose lease
    /// expired is taken over by another worker from what it stored.
    pub lease: LeaseSeconds,
    /// Threads of the rayon pool that runs the engine.
    pub threads: Threads,
    /// Nice value of the simulation threads.
    pub worker_nice: Nice,
    /// Jobs running at once; the rest wait in the queue, in order.
    pub max_concurrent_jobs: JobSlots,
    pub limits: SubmissionLimits,
    /// Replay memory the trainings of this process may hold at once; a training that would
    /// exceed it waits for others to finish, and one larger than all of it is refused.
    pub max_replay_bytes: u64,
}

/// Default of [`RunnerConfig::max_replay_bytes`]: 1 GiB, three buffers of a million
/// transitions.
pub const DEFAULT_MAX_REPLAY_MIB: u64 = 1024;
pub const MIB: u64 = 1 << 20;

impl Default for RunnerConfig {
    /// A process that runs jobs on every core, with the server's defaults.
    fn default() -> Self {
        RunnerConfig {
            runs_jobs: true,
            worker_name: None,
            lease: LeaseSeconds::DEFAULT,
            threads: Threads::all_cores(),
            worker_nice: Nice::DEFAULT,
            max_concurrent_jobs: JobSlots::DEFAULT,
            limits: SubmissionLimits::default(),
            max_replay_bytes: DEFAULT_MAX_REPLAY_MIB * MIB,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_parse_within_their_ranges_and_name_the_range_otherwise() {
        assert_eq!("1024".parse::<Threads>().unwrap().get(), 1024);
        for bad in ["0", "1025", "-1", "x", ""] {
            let e = bad.parse::<Threads>().unwrap_err().to_string();
            assert!(e.contains("from 1 to 1024") && e.contains(&format!("'{bad}'")), "{e}");
        }
        assert_eq!("0.1".parse::<LeaseSeconds>().unwrap().get(), 0.1);
        assert!("0.05".parse::<LeaseSeconds>().is_err() && "NaN".parse::<LeaseSeconds>().is_err());
        assert!("86401".parse::<LeaseSeconds>().is_err());
        assert_eq!("19".parse::<Nice>().unwrap().get(), 19);
        assert!("20".parse::<Nice>().is_err() && "-1".parse::<Nice>().is_err());
        assert!("0".parse::<JobSlots>().is_err());
        // Defaults print as the command line shows them and parse back.
        assert_eq!(LeaseSeconds::DEFAULT.to_string().parse::<LeaseSeconds>().unwrap(), LeaseSeconds::DEFAULT);
        assert_eq!(Nice::DEFAULT.to_string(), "10");
    }
}
