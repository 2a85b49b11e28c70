//! `pegq train`: learn M-1's weights by min-max Q-learning (Algorithm 2).

use std::path::PathBuf;

use clap::Args;
use pegq::domain::params::TrainInput;
use pegq::engine::q::Activation;
use pegq::engine::training::{train, InputScaling, Loss, Optimizer, QFamily, Replay, TrainingSpec, TrainingSummary};
use pegq::files::write_json;
use pegq::report;

use super::{print_json, writable, Failure, Progress};

#[derive(Args)]
pub struct TrainArgs {
    #[command(flatten)]
    training: TrainInput,
    #[command(flatten)]
    learner: LearnerArgs,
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

/// How the Q-function is learned (docs/paper-notes.md, "Learners beyond the paper"); every
/// default is the paper's learner.
#[derive(Args)]
struct LearnerArgs {
    /// The Q-function: linear (the paper's) or mlp.
    #[arg(long, value_enum, default_value_t = QFamily::Linear)]
    q: QFamily,
    /// A network's hidden layer widths, 1 to 4 layers of 1 to 256 units [32,32].
    #[arg(long, value_delimiter = ',')]
    hidden: Option<Vec<usize>>,
    /// A network's hidden nonlinearity [relu].
    #[arg(long, value_enum)]
    activation: Option<Activation>,
    #[arg(long, value_enum, default_value_t = Optimizer::Sgd)]
    optimizer: Optimizer,
    /// Stages between copies into the target network that computes V(psi(k+1)); 0: none.
    #[arg(long, default_value_t = 0)]
    target_sync: u64,
    /// Experience replay as CAPACITY,BATCH (transitions kept, transitions per update).
    #[arg(long, value_parser = replay)]
    replay: Option<Replay>,
    #[arg(long, value_enum, default_value_t = Loss::Squared)]
    loss: Loss,
    /// Clip every reward to [-C, C].
    #[arg(long, allow_negative_numbers = true)]
    reward_clip: Option<f64>,
    #[arg(long, value_enum, default_value_t = InputScaling::None)]
    input_scaling: InputScaling,
    /// Learn against the relay pursuers as they move (a max over the evader's 4 actions)
    /// instead of the 2 x 4 matrix game.
    #[arg(long)]
    pursuers_in_env: bool,
}

fn replay(text: &str) -> Result<Replay, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    match parts[..] {
        [capacity, batch] => match (capacity.parse(), batch.parse()) {
            (Ok(capacity), Ok(batch)) => Ok(Replay { capacity, batch }),
            _ => Err(format!("expected CAPACITY,BATCH (two whole numbers), got '{text}'")),
        },
        _ => Err(format!("expected CAPACITY,BATCH, got '{text}'")),
    }
}

impl LearnerArgs {
    /// `spec` with these options.
    fn over(self, spec: TrainingSpec) -> TrainingSpec {
        TrainingSpec {
            q: self.q,
            hidden: self.hidden,
            activation: self.activation,
            optimizer: self.optimizer,
            target_sync: self.target_sync,
            replay: self.replay,
            loss: self.loss,
            reward_clip: self.reward_clip,
            input_scaling: self.input_scaling,
            pursuers_in_env: self.pursuers_in_env,
            ..spec
        }
    }
}

pub fn run(args: TrainArgs) -> Result<(), Failure> {
    let spec = args.learner.over(args.training.resolve(u64::MAX)?.spec().clone());
    // Check the learner's options now, before any output file is touched.
    let (spec, _) = spec.checked()?;
    if let Some(path) = &args.out {
        writable(path, "--out")?;
    }
    let progress = Progress::new(args.quiet);
    let result = train(&spec, |log| {
        if log.episode % 50 == 0 {
            let total = spec.episodes.max(log.episode + 1);
            progress.set(log.episode + 1, total, format!("train |delta w| {:.1e}", log.delta_w));
        }
    })?;
    progress.finish();
    if let Some(path) = &args.out {
        write_json(path, &result)?;
    }
    let summary = TrainingSummary::of(&result.log);
    if args.json {
        print_json(&serde_json::json!({
            "w": result.w,
            "q": result.q,
            "converged": result.converged,
            "step_size_vanished_at": result.step_size_vanished_at,
            "episodes": result.episodes,
            "last_delta_w": result.last_delta_w,
            "summary": summary,
        }))
    } else {
        print!("{}", report::training_summary(&result, &summary));
        if let Some(path) = &args.out {
            println!("wrote {}", path.display());
        }
        Ok(())
    }
}
