//! `pegq train`: learn M-1's weights by min-max Q-learning (Algorithm 2).

use std::path::PathBuf;

use clap::Args;
use pegq::domain::params::TrainInput;
use pegq::engine::training::{train, TrainingSummary};
use pegq::lab::files::write_json;
use pegq::lab::report;

use super::{print_json, writable, Failure, Progress};

#[derive(Args)]
pub struct TrainArgs {
    #[command(flatten)]
    training: TrainInput,
    /// Write the weights, parameters and per-episode log to this JSON file.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// No progress bar (it shows only when stderr is a terminal anyway).
    #[arg(long)]
    quiet: bool,
}

pub fn run(args: TrainArgs) -> Result<(), Failure> {
    let spec = args.training.resolve(u64::MAX)?.spec().clone();
    // The check below creates the file; a run that fails must not leave it behind, empty.
    let created = args.out.as_ref().filter(|path| !path.exists());
    if let Some(path) = &args.out {
        writable(path, "--out")?;
    }
    let progress = Progress::new(args.quiet);
    let result = train(&spec, |log| {
        if log.episode % 50 == 0 {
            let total = spec.episodes.max(log.episode + 1);
            progress.set_with(log.episode + 1, total, "train", Some(format!("|delta w| {:.1e}", log.delta_w)));
        }
    })
    .inspect_err(|_| {
        if let Some(path) = created {
            let _ = std::fs::remove_file(path);
        }
    })?;
    progress.finish();
    // As the API serves weights: `w` for a linear Q-function, `q` for every learner but the
    // paper's.
    let linear = result.linear_weights();
    let without_zeros = |mut value: serde_json::Value| {
        if linear.is_none() {
            value.as_object_mut().expect("an object").remove("w");
        }
        value
    };
    if let Some(path) = &args.out {
        write_json(path, &without_zeros(serde_json::to_value(&result).expect("results serialize")))?;
    }
    let summary = TrainingSummary::of(&result.log);
    if args.json {
        print_json(&without_zeros(serde_json::json!({
            "w": linear,
            "q": result.q,
            "converged": result.converged,
            "step_size_vanished_at": result.step_size_vanished_at,
            "episodes": result.episodes,
            "last_delta_w": result.last_delta_w,
            "summary": summary,
        })))
    } else {
        print!("{}", report::training_summary(&result, &summary));
        if let Some(path) = &args.out {
            println!("wrote {}", path.display());
        }
        Ok(())
    }
}
