//! The flags that name ONNX evaders: one for `pegq eval` and `pegq bench`, any number for
//! `pegq study`.

use std::path::PathBuf;
use std::str::FromStr;
use std::sync::Arc;

use clap::Args;
use pegq::domain::policy::{game_cost, PlayedPolicy, PolicyName, TIMED_DECISIONS};
use pegq::domain::study::PolicyModels;
use pegq::domain::PolicyId;
use pegq::engine::policy::onnx::{Decode, OnnxModel};
use pegq::lab::files::read_policy;

use super::Failure;

#[derive(Args)]
pub struct PolicyArgs {
    /// An ONNX evader (the contract: docs/policies.md).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// How the policy's output becomes the evader's input: argmax, sample or heading.
    #[arg(long, default_value = "argmax", requires = "policy")]
    pub decode: Decode,
    /// The policy's number of pursuers, where its input size is symbolic [eval: the game's].
    #[arg(long, requires = "policy")]
    pub policy_pursuers: Option<usize>,
}

impl PolicyArgs {
    /// The model of --policy, checked; `game_pursuers` stands in for --policy-pursuers.
    pub fn read(&self, game_pursuers: Option<usize>) -> Result<Option<OnnxModel>, Failure> {
        let Some(path) = &self.policy else { return Ok(None) };
        Ok(Some(read_policy(path, self.decode, self.policy_pursuers.or(game_pursuers))?))
    }
}

/// The ONNX evaders `pegq study` plays: each in every cell of its number of pursuers, as
/// method `policy:NAME`, as the server plays uploaded ones.
#[derive(Args)]
pub struct StudyPolicyArgs {
    /// An ONNX evader, played as method policy:NAME in every cell of its number of pursuers
    /// (NAME=FILE, or FILE alone, named by its stem); repeat it for more (the contract:
    /// docs/policies.md).
    #[arg(long = "policy", value_name = "[NAME=]FILE")]
    pub policies: Vec<NamedPolicyFile>,
    /// How a policy's output becomes the evader's input (argmax, sample or heading): once for
    /// every --policy, or once for each, in their order [argmax].
    #[arg(long, value_name = "DECODE")]
    pub decode: Vec<Decode>,
    /// The number of pursuers of a policy whose input size is symbolic: once for every
    /// --policy, or once for each, in their order.
    #[arg(long, value_name = "N")]
    pub policy_pursuers: Vec<usize>,
}

/// `--policy [NAME=]FILE`.
#[derive(Clone, Debug)]
pub struct NamedPolicyFile {
    name: PolicyName,
    path: PathBuf,
}

impl FromStr for NamedPolicyFile {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        // A path may hold '=' too (runs/lr=0.1/ppo.onnx): only a policy's name before it names.
        if let Some((name, path)) = s.split_once('=').filter(|(name, _)| name.parse::<PolicyName>().is_ok()) {
            return Ok(Self { name: name.parse()?, path: path.into() });
        }
        let path = PathBuf::from(s);
        let stem = path.file_stem().and_then(|stem| stem.to_str()).unwrap_or_default();
        let name =
            stem.parse().map_err(|e| format!("the file's stem '{stem}' cannot name it ({e}); write NAME=FILE"))?;
        Ok(Self { name, path })
    }
}

/// The value of a flag given once for every policy or once for each: the `k`th policy's.
fn nth<T: Copy>(values: &[T], k: usize) -> Option<T> {
    if values.len() == 1 {
        values.first().copied()
    } else {
        values.get(k).copied()
    }
}

impl StudyPolicyArgs {
    /// Every --policy read and checked, with the models the study's cells play, by ids
    /// numbered from 1 in the order of the flags.
    pub fn read(&self) -> Result<(Vec<PlayedPolicy>, PolicyModels), Failure> {
        let count = self.policies.len();
        if count == 0 && !(self.decode.is_empty() && self.policy_pursuers.is_empty()) {
            return Err(Failure::Usage("--decode and --policy-pursuers read --policy, which is not given".into()));
        }
        for (flag, given) in [("--decode", self.decode.len()), ("--policy-pursuers", self.policy_pursuers.len())] {
            if given > 1 && given != count {
                return Err(Failure::Usage(format!(
                    "{flag}: given {given} times for {count} --policy; give it once for all or once for each"
                )));
            }
        }
        let (mut played, mut models) = (Vec::with_capacity(count), PolicyModels::new());
        for (k, policy) in self.policies.iter().enumerate() {
            if self.policies[..k].iter().any(|p| p.name == policy.name) {
                return Err(Failure::Usage(format!(
                    "--policy: two policies are named '{}'; name them with NAME=FILE",
                    policy.name
                )));
            }
            let decode = nth(&self.decode, k).unwrap_or(Decode::Argmax);
            let model = read_policy(&policy.path, decode, nth(&self.policy_pursuers, k))
                .map_err(|e| Failure::Usage(format!("--policy: {e}")))?;
            let decision_us = model
                .time_decisions(TIMED_DECISIONS)
                .map_err(|e| Failure::Usage(format!("--policy: {}: {e}", policy.path.display())))?;
            let id = PolicyId(k as i64 + 1);
            let cost = game_cost(decision_us);
            played.push(PlayedPolicy { id, name: policy.name.clone(), game_cost: cost, pursuers: model.pursuers() });
            models.insert(id, Arc::new(model));
        }
        Ok((played, models))
    }
}
