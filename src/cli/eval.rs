//! `pegq eval`: evaluate evader methods on the same random games.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use clap::Args;
use pegq::charts::{trajectories_svg, TrajectoryPanel};
use pegq::domain::csv::EpisodesTable;
use pegq::domain::params::{EvaluateInput, GameInput};
use pegq::engine::episode::InitialConditions;
use pegq::engine::evaluation::{EpisodeRecord, Evaluator};
use pegq::engine::params::GameSpec;
use pegq::engine::policy::{ExternalEvader, Method};
use pegq::engine::pursuit::PursuitPolicy;
use pegq::jobs::Threads;
use pegq::lab::experiments::Scenario;
use pegq::lab::files::{read_initial_conditions, read_weights, write_json};
use pegq::lab::report;

use super::policy_args::PolicyArgs;
use super::{print_json, thread_pool, writable, write_file, Failure, Progress};

#[derive(Args)]
pub struct EvalArgs {
    /// Methods to compare, comma separated (m1, m2, m3, seek; policy, which --policy adds).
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
    /// --policy: an ONNX evader, played as method policy beside --methods on the same games.
    #[command(flatten)]
    policy: PolicyArgs,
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
    /// Write every game to this CSV file, one row per game with every method side by side
    /// (the columns of the server's episodes.csv: initial conditions, then each method's
    /// outcome, stages and final time).
    #[arg(long)]
    episodes_csv: Option<PathBuf>,
    /// Print the statistics as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// No progress bar (it shows only when stderr is a terminal anyway).
    #[arg(long)]
    quiet: bool,
}

/// The ONNX evader of --policy, read for the game's number of pursuers unless
/// --policy-pursuers names another.
fn external_evader(
    args: &EvalArgs,
    initial_conditions: Option<&InitialConditions>,
) -> Result<Option<Arc<dyn ExternalEvader>>, Failure> {
    let pursuers = args
        .game
        .pursuers
        .or(initial_conditions.map(|i| i.pursuers.len()))
        .unwrap_or(GameSpec::paper_table1().pursuers);
    Ok(args.policy.read(Some(pursuers))?.map(|model| Arc::new(model) as Arc<dyn ExternalEvader>))
}

/// The positions of --scenario or --initial-conditions, checked against --pursuers.
fn initial_conditions(args: &EvalArgs) -> Result<Option<InitialConditions>, Failure> {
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
    Ok(initial_conditions)
}

pub fn run(args: EvalArgs) -> Result<(), Failure> {
    let initial_conditions = initial_conditions(&args)?;
    let weights = args.weights.as_deref().map(read_weights).transpose()?;
    let mut methods = args.methods.clone();
    let external = external_evader(&args, initial_conditions.as_ref())?;
    if external.is_some() {
        methods.push(Method::Policy);
    }
    let input = EvaluateInput {
        methods: Some(methods),
        weights_id: None,
        policies: None,
        game: args.game.clone(),
        episodes: args.episodes,
        seed: Some(args.seed),
        pursuit: Some(args.pursuit),
        initial_conditions,
    };
    let params = input.resolve_with(weights, external, u64::MAX).map_err(|e| match e.field.as_ref() {
        "weights_id" => Failure::Usage("--weights: required when --methods include m1".into()),
        "methods" if e.message.contains("ONNX") => Failure::Usage("--methods: policy plays --policy FILE.onnx".into()),
        _ => Failure::from(e),
    })?;
    let evaluator = params.evaluator()?.clone();
    for (path, flag) in
        [(&args.trajectory, "--trajectory"), (&args.svg, "--svg"), (&args.episodes_csv, "--episodes-csv")]
    {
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
    let mut csv = args.episodes_csv.as_deref().map(|path| EpisodesCsv::create(path, &evaluator)).transpose()?;
    let report = pool.install(|| {
        evaluator.run(|batch| {
            done += batch.len() as u64 / per_episode;
            progress.set(done, evaluator.episodes(), "eval");
            csv.as_mut().map_or(ControlFlow::Continue(()), |csv| csv.write(batch, &evaluator))
        })
    });
    progress.finish();
    if let Some(csv) = csv {
        csv.finish()?;
    }
    if let Some(path) = &args.trajectory {
        write_trajectories(&evaluator, args.trajectory_episode, path, args.svg.as_deref())?;
    }
    if args.json {
        // The statistics with the setting they come from (every default resolved).
        let mut json = serde_json::to_value(&report).map_err(Failure::runtime)?;
        json["params"] = serde_json::to_value(&params).map_err(Failure::runtime)?;
        print_json(&json)
    } else {
        print!(
            "{}",
            report::evaluation_table(
                evaluator.game(),
                evaluator.episodes(),
                params.spec().seed,
                params.spec().pursuit,
                &report
            )
        );
        Ok(())
    }
}

/// Record episode `index` of every method to `path` (JSON), and draw them side by side to `svg`.
fn write_trajectories(evaluator: &Evaluator, index: u64, path: &Path, svg: Option<&Path>) -> Result<(), Failure> {
    let trajectories: BTreeMap<Method, _> =
        evaluator.methods().iter().map(|&m| (m, evaluator.play(m, index, true))).collect();
    write_json(path, &trajectories)?;
    if let Some(svg) = svg {
        let panels: Vec<TrajectoryPanel<'_>> = trajectories
            .iter()
            .map(|(method, episode)| TrajectoryPanel::of_play(evaluator, *method, episode))
            .collect();
        write_file(svg, trajectories_svg(&panels).map_err(Failure::runtime)?)?;
    }
    Ok(())
}

/// Every game of a run, written batch by batch (so memory stays one batch whatever the
/// number of games) in the columns of the server's episodes.csv.
struct EpisodesCsv {
    path: PathBuf,
    file: BufWriter<File>,
    table: EpisodesTable,
    rows: String,
    error: Option<std::io::Error>,
}

impl EpisodesCsv {
    fn create(path: &Path, evaluator: &Evaluator) -> Result<Self, Failure> {
        let cannot = |e: std::io::Error| Failure::Runtime(format!("cannot write {}: {e}", path.display()));
        let mut file = BufWriter::new(File::create(path).map_err(cannot)?);
        let table = EpisodesTable::new(evaluator.methods().to_vec(), evaluator.game().pursuers());
        file.write_all(table.header().as_bytes()).map_err(cannot)?;
        Ok(Self { path: path.to_owned(), file, table, rows: String::new(), error: None })
    }

    fn write(&mut self, batch: &[EpisodeRecord], evaluator: &Evaluator) -> ControlFlow<()> {
        self.rows.clear();
        self.table.write_rows(&mut self.rows, batch, None, |i| evaluator.initial_conditions(i));
        match self.file.write_all(self.rows.as_bytes()) {
            Ok(()) => ControlFlow::Continue(()),
            Err(e) => {
                self.error = Some(e);
                ControlFlow::Break(())
            }
        }
    }

    fn finish(mut self) -> Result<(), Failure> {
        let flushed = self.file.flush();
        match self.error.map_or(flushed, Err) {
            Ok(()) => Ok(()),
            Err(e) => Err(Failure::Runtime(format!("cannot write {}: {e}", self.path.display()))),
        }
    }
}
