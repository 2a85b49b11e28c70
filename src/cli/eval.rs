//! `pegq eval`: evaluate evader methods on the same random games.

use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::PathBuf;

use clap::Args;
use pegq::charts::{trajectories_svg, TrajectoryPanel};
use pegq::domain::params::{EvaluateInput, GameInput};
use pegq::engine::episode::InitialConditions;
use pegq::engine::evaluation::Evaluator;
use pegq::engine::policy::Method;
use pegq::engine::pursuit::PursuitPolicy;
use pegq::jobs::Threads;
use pegq::lab::experiments::Scenario;
use pegq::lab::files::{read_initial_conditions, read_weights, write_json};
use pegq::lab::report;

use super::{print_json, thread_pool, writable, write_file, Failure, Progress};

#[derive(Args)]
pub struct EvalArgs {
    /// Methods to compare, comma separated (m1, m2, m3, seek).
    #[arg(long, value_delimiter = ',', default_value = "m2,m3")]
    methods: Vec<Method>,
    #[command(flatten)]
    game: GameInput,
    /// Episodes [1000; 1 with --scenario or --initial-conditions].
    #[arg(long)]
    episodes: Option<u64>,
    /// Episode i's initial conditions depend on (seed, i) only.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The pursuers' strategy: relay (the paper's), all_pursue, relay_intercept or
    /// all_intercept.
    #[arg(long, default_value = "relay")]
    pursuit: PursuitPolicy,
    /// M-1's weights: a file written by `pegq train --out`.
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Play every episode from a named configuration of the paper (fig3).
    #[arg(long, conflicts_with = "initial_conditions")]
    scenario: Option<Scenario>,
    /// Play every episode from the positions in this JSON file
    /// ({"evader":[x,y],"pursuers":[[x,y],...],"target":[x,y]}).
    #[arg(long)]
    initial_conditions: Option<PathBuf>,
    /// Write the trajectory of episode --trajectory-episode of every method to this JSON file.
    #[arg(long)]
    trajectory: Option<PathBuf>,
    /// Which episode --trajectory records [0].
    #[arg(long, default_value_t = 0, requires = "trajectory")]
    trajectory_episode: u64,
    /// Draw the recorded game of every method side by side to this SVG file.
    #[arg(long, requires = "trajectory")]
    svg: Option<PathBuf>,
    /// Worker threads [all cores; at most 1024].
    #[arg(long)]
    threads: Option<Threads>,
    /// Print the statistics as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// No progress bar (it shows only when stderr is a terminal anyway).
    #[arg(long)]
    quiet: bool,
}

pub fn run(args: EvalArgs) -> Result<(), Failure> {
    let initial_conditions: Option<InitialConditions> = match (&args.scenario, &args.initial_conditions) {
        (Some(scenario), _) => Some(scenario.initial_conditions()),
        (None, Some(path)) => Some(read_initial_conditions(path)?),
        (None, None) => None,
    };
    if let (Some(init), Some(n)) = (&initial_conditions, args.game.pursuers) {
        if n != init.pursuers.len() {
            return Err(Failure::Usage(format!(
                "--pursuers: {n} given but the initial conditions place {} pursuers",
                init.pursuers.len()
            )));
        }
    }
    let weights = args.weights.as_deref().map(read_weights).transpose()?;
    let input = EvaluateInput {
        methods: Some(args.methods.clone()),
        weights_id: None,
        game: args.game.clone(),
        episodes: args.episodes,
        seed: Some(args.seed),
        pursuit: Some(args.pursuit),
        initial_conditions,
    };
    let params = input.resolve(weights, u64::MAX).map_err(|e| match e.field.as_ref() {
        "weights_id" => Failure::Usage("--weights: required when --methods include m1".into()),
        _ => Failure::from(e),
    })?;
    let spec = params.spec().clone();
    let evaluator = Evaluator::new(&spec)?;
    for (path, flag) in [(&args.trajectory, "--trajectory"), (&args.svg, "--svg")] {
        if let Some(path) = path {
            writable(path, flag)?;
        }
    }
    if args.trajectory.is_some() && args.trajectory_episode >= evaluator.episodes() {
        return Err(Failure::Usage(format!(
            "--trajectory-episode: {} is not among the {} episodes",
            args.trajectory_episode,
            evaluator.episodes()
        )));
    }
    let pool = thread_pool(args.threads)?;
    let progress = Progress::new(args.quiet);
    let per_episode = evaluator.methods().len() as u64;
    let mut done = 0u64;
    progress.set(0, evaluator.episodes(), "eval");
    let report = pool.install(|| {
        evaluator.run(|batch| {
            done += batch.len() as u64 / per_episode;
            progress.set(done, evaluator.episodes(), "eval");
            ControlFlow::Continue(())
        })
    });
    progress.finish();
    if let Some(path) = &args.trajectory {
        let trajectories: BTreeMap<Method, _> =
            evaluator.methods().iter().map(|&m| (m, evaluator.play(m, args.trajectory_episode, true))).collect();
        write_json(path, &trajectories)?;
        if let Some(svg) = &args.svg {
            let panels: Vec<TrajectoryPanel<'_>> = trajectories
                .iter()
                .map(|(method, episode)| TrajectoryPanel::of_play(&evaluator, *method, episode))
                .collect();
            write_file(svg, trajectories_svg(&panels).map_err(Failure::runtime)?)?;
        }
    }
    if args.json {
        // The statistics with the setting they come from (every default resolved).
        let mut json = serde_json::to_value(&report).map_err(Failure::runtime)?;
        json["params"] = serde_json::to_value(&params).map_err(Failure::runtime)?;
        print_json(&json)
    } else {
        print!(
            "{}",
            report::evaluation_table(evaluator.game(), evaluator.episodes(), spec.seed, spec.pursuit, &report)
        );
        Ok(())
    }
}
