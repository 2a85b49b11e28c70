//! `pegq bench`: the per-stage decision cost of M-1, M-2 and M-3 (and of an ONNX evader), and
//! episode throughput.

use std::path::PathBuf;

use clap::Args;
use pegq::engine::training::{train, TrainingSpec};
use pegq::lab::bench::{policy_timing, render, BenchSpec};
use pegq::lab::files::read_weights;

use super::policy_args::PolicyArgs;
use super::{print_json, writable, write_file, Failure};

#[derive(Args)]
pub struct BenchArgs {
    /// Decisions timed per method and number of pursuers.
    #[arg(long, default_value_t = 2000, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    decisions: usize,
    /// Episodes per throughput measurement.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..))]
    episodes: u64,
    /// Numbers of pursuers (comma separated).
    #[arg(long, value_delimiter = ',', default_value = "1,2,3,5,10,20,50")]
    pursuers: Vec<usize>,
    /// M-1's weights or network (as `pegq train --out` writes them) [trained with the
    /// paper's defaults, seed 0].
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Training episodes of each learner compared (linear, [32, 32] relu and tanh networks);
    /// 0 skips the comparison.
    #[arg(long, default_value_t = 2000)]
    learner_episodes: u64,
    /// --policy: an ONNX evader to time beside M-2 at its number of pursuers.
    #[command(flatten)]
    policy: PolicyArgs,
    /// Print the results as JSON.
    #[arg(long)]
    json: bool,
    /// Draw the per-stage cost against N for every method (log scale) to this SVG file.
    #[arg(long)]
    svg: Option<PathBuf>,
}

pub fn run(args: BenchArgs) -> Result<(), Failure> {
    let weights = match &args.weights {
        Some(path) => read_weights(path)?,
        None => train(&TrainingSpec::paper(), |_| {})?.w.into(),
    };
    let spec = BenchSpec {
        pursuers: args.pursuers,
        decisions: args.decisions,
        episodes: args.episodes,
        learner_training_episodes: args.learner_episodes,
        ..BenchSpec::standard(weights)
    };
    if let Some(path) = &args.svg {
        writable(path, "--svg")?;
    }
    // Read before the long run, so that a bad model fails at once.
    let policy = args.policy.read(None)?;
    let mut report = pegq::lab::bench::run(&spec)?;
    if let (Some(model), Some(path)) = (policy, &args.policy.policy) {
        report.policies.push(policy_timing(&path.display().to_string(), &model, spec.decisions, spec.seed)?);
    }
    if let Some(path) = &args.svg {
        write_file(path, pegq::charts::cost_svg(&report.decision).map_err(Failure::runtime)?)?;
    }
    if args.json {
        print_json(&report)
    } else {
        print!("{}", render(&report));
        Ok(())
    }
}
