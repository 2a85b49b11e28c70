//! The flags that name an ONNX evader, shared by `pegq eval` and `pegq bench`.

use std::path::PathBuf;

use clap::Args;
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
