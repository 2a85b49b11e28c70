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

macro_rules! bounded_count {
    ($(#[$doc:meta])* $name:ident, $expected:literal) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub struct $name(usize);

        impl $name {
            pub fn new(n: usize) -> Result<Self, ConfigError> {
                if (1..=MAX_THREADS).contains(&n) {
                    Ok(Self(n))
                } else {
                    Err(ConfigError::new($expected, n))
                }
            }

            pub fn get(self) -> usize {
                self.0
            }
        }

        impl FromStr for $name {
            type Err = ConfigError;
            fn from_str(s: &str) -> Result<Self, ConfigError> {
                s.trim().parse::<usize>().map_err(|_| ConfigError::new($expected, s)).and_then(Self::new)
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                self.0.fmt(f)
            }
        }
    };
}

bounded_count!(
    /// Threads of a simulation pool: 1 to [`MAX_THREADS`].
    Threads,
    "a whole number from 1 to 1024"
);

bounded_count!(
    /// Jobs (or units) a process runs at once: 1 to [`MAX_THREADS`].
    JobSlots,
    "a whole number from 1 to 1024"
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

/// How long a claimed job stays its holder's without a heartbeat: 0.1 s to a day. Shorter
/// would expire between the heartbeats of a busy process.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LeaseSeconds(f64);

impl LeaseSeconds {
    pub const DEFAULT: LeaseSeconds = LeaseSeconds(10.0);
    const EXPECTED: &'static str = "a number of seconds from 0.1 to 86400";

    pub fn new(seconds: f64) -> Result<Self, ConfigError> {
        if (0.1..=86_400.0).contains(&seconds) {
            Ok(Self(seconds))
        } else {
            Err(ConfigError::new(Self::EXPECTED, seconds))
        }
    }

    pub fn get(self) -> f64 {
        self.0
    }
}

impl FromStr for LeaseSeconds {
    type Err = ConfigError;
    fn from_str(s: &str) -> Result<Self, ConfigError> {
        s.trim().parse::<f64>().map_err(|_| ConfigError::new(Self::EXPECTED, s)).and_then(Self::new)
    }
}

impl fmt::Display for LeaseSeconds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

/// Nice value of the simulation threads, 0 to 19 (Linux): raised so that the API answers
/// promptly while simulations keep every core busy; 0 leaves them at the process's priority.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Nice(i32);

impl Nice {
    pub const DEFAULT: Nice = Nice(10);
    const EXPECTED: &'static str = "a whole number from 0 to 19";

    pub fn new(value: i32) -> Result<Self, ConfigError> {
        if (0..=19).contains(&value) {
            Ok(Self(value))
        } else {
            Err(ConfigError::new(Self::EXPECTED, value))
        }
    }

    pub fn get(self) -> i32 {
        self.0
    }
}

impl FromStr for Nice {
    type Err = ConfigError;
    fn from_str(s: &str) -> Result<Self, ConfigError> {
        s.trim().parse::<i32>().map_err(|_| ConfigError::new(Self::EXPECTED, s)).and_then(Self::new)
    }
}

impl fmt::Display for Nice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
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
}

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
