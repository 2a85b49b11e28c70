//! Uploaded ONNX evaders: the name a policy is known by, and the upload (`POST /v1/policies`)
//! parsed into what the engine checks. No I/O.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::engine::params::ParamError;
use crate::engine::policy::onnx::Decode;

/// The default largest ONNX model the server stores and the command line reads (16 MiB).
pub const DEFAULT_MAX_POLICY_BYTES: usize = 16 << 20;

/// A policy's name: 1 to [`PolicyName::MAX_CHARS`] letters, digits, `_`, `-` or `.`. Stricter
/// than a job's free-text name because it labels results: the method `policy:NAME` of every
/// rate, CSV column, legend and URL query, as a learner's name labels `m1:NAME`.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct PolicyName(String);

impl PolicyName {
    pub const MAX_CHARS: usize = 40;

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl FromStr for PolicyName {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let valid = !s.is_empty()
            && s.len() <= Self::MAX_CHARS
            && s.chars().all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c));
        if valid {
            Ok(Self(s.to_string()))
        } else {
            Err(format!(
                "a policy's name is 1 to {} letters, digits, '_', '-' or '.' (it names method policy:NAME)",
                Self::MAX_CHARS
            ))
        }
    }
}

impl TryFrom<String> for PolicyName {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<PolicyName> for String {
    fn from(n: PolicyName) -> String {
        n.0
    }
}

impl fmt::Display for PolicyName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// What an upload names besides the model: how its output is read and, where its input size
/// is symbolic, the game's pursuers.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PolicyTerms {
    pub name: PolicyName,
    pub decode: Decode,
    pub pursuers: Option<usize>,
}

/// Most ONNX evaders one evaluation or study plays beside its methods.
pub const MAX_EVALUATION_POLICIES: usize = 16;

/// A decision time at which a policy's game counts as two games in the work cap
/// (`--max-job-work`): about a stage's whole cost in an M-2 game at N = 5 (the dynamics and
/// the matrix game's solution; see docs/performance.md).
pub const GAME_COST_DECISION_US: f64 = 2.0;

/// Decisions a policy's decision time is measured over (on varied observations) when it is
/// uploaded or read by `pegq study --policy`.
pub const TIMED_DECISIONS: usize = 200;

/// What one game of a policy counts as in the work cap: 1 plus its measured decision time
/// over [`GAME_COST_DECISION_US`], so a large network counts for what it costs.
pub fn game_cost(decision_us: f64) -> u64 {
    let extra = (decision_us / GAME_COST_DECISION_US).floor();
    if extra.is_finite() && extra > 0.0 {
        1 + (extra as u64).min(u64::MAX / 2)
    } else {
        1
    }
}

/// A stored policy an evaluation plays (resolved at submission): it plays as method
/// `policy:NAME` on the evaluation's games.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlayedPolicy {
    pub id: crate::domain::PolicyId,
    pub name: PolicyName,
    /// What one of its games counts as in the work cap ([`game_cost`]).
    pub game_cost: u64,
    /// The number of pursuers of the games it plays (its input size states it).
    pub pursuers: usize,
}

/// A list of policies to play: at most `limit`, none twice.
pub fn check_policy_list(policies: &[PlayedPolicy], limit: usize) -> Result<(), ParamError> {
    if policies.len() > limit {
        return Err(ParamError::new("policies", format!("at most {limit} policies")));
    }
    for (i, policy) in policies.iter().enumerate() {
        if policies[..i].iter().any(|p| p.id == policy.id) {
            return Err(ParamError::new("policies", format!("policy {} is listed more than once", policy.id)));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{game_cost, PolicyName, GAME_COST_DECISION_US};

    #[test]
    fn a_policys_game_costs_what_its_decisions_take() {
        assert_eq!(game_cost(0.5), 1);
        assert_eq!(game_cost(GAME_COST_DECISION_US), 2);
        assert_eq!(game_cost(100.0 * GAME_COST_DECISION_US + 0.1), 101);
        assert_eq!(game_cost(f64::NAN), 1);
        assert!(game_cost(1e300) > 1 << 40);
    }

    #[test]
    fn names_are_labels() {
        for good in ["ppo", "ppo-v2.1", "A_b", &"x".repeat(40)] {
            assert_eq!(good.parse::<PolicyName>().unwrap().as_str(), good);
        }
        for bad in ["", "has space", "policy:x", "é", &"x".repeat(41), "tab\t"] {
            let why = bad.parse::<PolicyName>().unwrap_err();
            assert!(why.contains("policy:NAME"), "{why}");
        }
    }
}
