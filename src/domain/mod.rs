//! The domain model shared by the store, the job runner, the server and the command line:
//! typed ids, job kinds and statuses, and job specs with their parameters (what users write,
//! and the resolved form that is stored and rerun). No I/O.

pub mod csv;
pub mod game;
pub mod json;
pub mod params;
pub mod policy;
pub mod study;

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use params::{EvaluateInput, EvaluateParams, TrainInput, TrainParams};
use study::{StudyInput, StudyParams};

macro_rules! id_type {
    ($(#[$doc:meta])* $name:ident, $what:literal) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
        #[serde(transparent)]
        pub struct $name(pub i64);

        impl $name {
            /// What this id names, for messages ("no job with id 3").
            pub const WHAT: &'static str = $what;
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                self.0.fmt(f)
            }
        }

        impl FromStr for $name {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                s.parse::<i64>()
                    .ok()
                    .filter(|&id| id > 0)
                    .map($name)
                    .ok_or_else(|| format!("'{s}' is not a {} id (a positive integer)", $what))
            }
        }
    };
}

id_type!(
    /// A job's id.
    JobId,
    "job"
);
id_type!(
    /// A stored weight vector's id.
    WeightsId,
    "weights"
);
id_type!(
    /// An evaluation's id.
    EvaluationId,
    "evaluation"
);
id_type!(
    /// A study's id.
    StudyId,
    "study"
);
id_type!(
    /// A unit's id: one shard of a job's episodes, or one of a study's training runs.
    UnitId,
    "unit"
);
id_type!(
    /// A registered worker process's id.
    WorkerId,
    "worker"
);
id_type!(
    /// An uploaded ONNX evader's id.
    PolicyId,
    "policy"
);

/// What a job computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum JobKind {
    Train,
    Evaluate,
    Study,
}

crate::engine::named_enum!(JobKind, "job kind", { Train => "train", Evaluate => "evaluate", Study => "study" });

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum JobStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

crate::engine::named_enum!(JobStatus, "status", { Queued => "queued", Running => "running", Succeeded => "succeeded", Failed => "failed", Cancelled => "cancelled" });

impl JobStatus {
    pub fn is_finished(self) -> bool {
        matches!(self, JobStatus::Succeeded | JobStatus::Failed | JobStatus::Cancelled)
    }
}

/// A name a user gives a job (`"name"` of `POST /v1/jobs`): its text trimmed, 1 to
/// [`JobName::MAX_CHARS`] characters, no control characters.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct JobName(String);

impl JobName {
    pub const MAX_CHARS: usize = 200;

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl FromStr for JobName {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let name = s.trim();
        if name.is_empty() {
            return Err("must not be empty (leave it out for no name)".into());
        }
        if name.chars().count() > Self::MAX_CHARS {
            return Err(format!("must be at most {} characters", Self::MAX_CHARS));
        }
        if name.chars().any(char::is_control) {
            return Err("must not hold control characters".into());
        }
        Ok(Self(name.to_string()))
    }
}

/// A job's resolved parameters, tagged by kind: a kind can never be paired with another
/// kind's parameters. Stored as `{"kind": ..., "params": {...}}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", content = "params", rename_all = "snake_case")]
pub enum JobSpec {
    Train(TrainParams),
    Evaluate(EvaluateParams),
    Study(StudyParams),
}

impl JobSpec {
    pub fn kind(&self) -> JobKind {
        match self {
            JobSpec::Train(_) => JobKind::Train,
            JobSpec::Evaluate(_) => JobKind::Evaluate,
            JobSpec::Study(_) => JobKind::Study,
        }
    }

    /// The units of work the job's progress counts (episodes played).
    pub fn progress_total(&self) -> u64 {
        match self {
            JobSpec::Train(p) => p.episodes,
            JobSpec::Evaluate(p) => p.episodes.saturating_mul(p.evaluations()),
            JobSpec::Study(p) => p.progress_total(),
        }
    }

    /// Games the job plays at most (an episode of one method, or a training episode, is
    /// one): what a server's `--max-job-work` bounds.
    pub fn work(&self) -> u64 {
        match self {
            JobSpec::Train(p) => p.max_work(),
            JobSpec::Evaluate(p) => p.work(),
            JobSpec::Study(p) => p.work(),
        }
    }

    /// Check what a server bounds in a job besides its parameters' own ranges: its work (at
    /// most `max_work` games) and the size of its resolved parameters, which every listing
    /// and event repeats (at most [`MAX_RESOLVED_PARAMS_BYTES`]).
    pub fn check_bounds(&self, max_work: u64) -> Result<(), crate::engine::params::ParamError> {
        use crate::engine::params::ParamError;
        let work = self.work();
        if work > max_work {
            return Err(ParamError::new(
                "params",
                format!(
                    "the job would play {work} games (episodes x methods over every cell and M-1 run, plus \
                     training episodes at their learner's cost: a network's episode counts as many games \
                     as its size and batch make it, and an ONNX policy's game as many as its decision \
                     time makes it), more than this server's --max-job-work of {max_work}"
                ),
            ));
        }
        let bytes = serde_json::to_vec(self).map(|v| v.len()).unwrap_or(usize::MAX);
        if bytes > MAX_RESOLVED_PARAMS_BYTES {
            return Err(ParamError::new(
                "params",
                format!(
                    "the resolved parameters take {bytes} bytes, more than {MAX_RESOLVED_PARAMS_BYTES}: a study \
                     repeats its game for every M-1 run (training seed x evader speed); use fewer of them"
                ),
            ));
        }
        Ok(())
    }

    /// Check that the replay buffer of each of the job's trainings fits in `max_bytes`, the
    /// replay memory of this server's runner (`--max-replay-mib`).
    pub fn check_replay(&self, max_bytes: u64) -> Result<(), crate::engine::params::ParamError> {
        let runs: Vec<&params::TrainParams> = match self {
            JobSpec::Train(p) => vec![p],
            JobSpec::Evaluate(_) => vec![],
            JobSpec::Study(p) => p.trained_runs().collect(),
        };
        let largest = runs.iter().filter_map(|p| p.replay).max_by_key(|r| r.capacity);
        match largest {
            Some(replay) if replay.bytes() > max_bytes => Err(crate::engine::params::ParamError::new(
                "replay",
                format!(
                    "a buffer of {} transitions takes {} MiB ({} bytes each), more than this server's \
                     --max-replay-mib of {}",
                    replay.capacity,
                    replay.bytes().div_ceil(1 << 20),
                    crate::engine::training::TRANSITION_BYTES,
                    max_bytes >> 20
                ),
            )),
            _ => Ok(()),
        }
    }

    /// The parameters alone, as the API shows them under `params`.
    pub fn params_json(&self) -> serde_json::Value {
        let mut tagged = serde_json::to_value(self).expect("job specs serialize");
        tagged.get_mut("params").map(serde_json::Value::take).unwrap_or_default()
    }
}

/// Largest resolved job parameters a server stores (JSON bytes): listings and events repeat
/// them, so one request cannot make every listing huge.
pub const MAX_RESOLVED_PARAMS_BYTES: usize = 256 * 1024;

/// Default of a server's `--max-job-work`: the games one job may play.
pub const DEFAULT_MAX_JOB_WORK: u64 = 1_000_000_000;

/// A job as a user submits it: the kind's input, every field optional. The runner resolves it
/// into a [`JobSpec`] (looking up stored weights it names).
#[derive(Clone, Debug)]
pub enum JobInput {
    Train(TrainInput),
    Evaluate(EvaluateInput),
    Study(StudyInput),
}

impl JobInput {
    /// Parse the `params` object of a job of kind `kind`.
    pub fn from_json(
        kind: JobKind,
        params: serde_json::Map<String, serde_json::Value>,
    ) -> Result<Self, crate::engine::params::ParamError> {
        Ok(match kind {
            JobKind::Train => JobInput::Train(TrainInput::from_json(params)?),
            JobKind::Evaluate => JobInput::Evaluate(EvaluateInput::from_json(params)?),
            JobKind::Study => JobInput::Study(StudyInput::from_json(params)?),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use params::TrainInput;

    #[test]
    fn specs_are_tagged_by_kind_and_round_trip() {
        let spec = JobSpec::Train(TrainInput::default().resolve(u64::MAX).unwrap());
        let json = serde_json::to_value(&spec).unwrap();
        assert_eq!(json["kind"], "train");
        assert_eq!(json["params"]["episodes"], 2000);
        assert_eq!(serde_json::from_value::<JobSpec>(json.clone()).unwrap(), spec);
        assert_eq!(spec.params_json(), json["params"]);
        // Training parameters under the evaluate tag do not parse.
        let mut wrong = json;
        wrong["kind"] = "evaluate".into();
        assert!(serde_json::from_value::<JobSpec>(wrong).is_err());
    }

    #[test]
    fn ids_parse_strictly() {
        assert_eq!("7".parse::<JobId>().unwrap(), JobId(7));
        assert!("0".parse::<JobId>().is_err());
        assert!("-5".parse::<StudyId>().is_err());
        assert!("x".parse::<WeightsId>().unwrap_err().contains("weights"));
        for kind in JobKind::ALL {
            assert_eq!(kind.as_str().parse::<JobKind>().unwrap(), kind);
        }
    }
}
