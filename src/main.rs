//! The `pegq` command line: parses arguments and calls the library.

use std::io::{IsTerminal, Write};
use std::ops::ControlFlow;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use pegq::engine::evaluation::{EvaluationSpec, Evaluator};
use pegq::engine::params::{GameSpec, ParamError};
use pegq::engine::policy::Method;
use pegq::engine::pursuit::PursuitPolicy;
use pegq::engine::solver::{solve, PayoffMatrix};

#[derive(Parser)]
#[command(name = "pegq", version, about = "Multi-player pursuit-evasion games solved as zero-sum matrix games")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Evaluate evader methods on the same random games and print their outcome rates.
    Eval(EvalArgs),
    /// Solve a zero-sum matrix game (rows minimize, columns maximize) and print JSON.
    SolveGame {
        /// The payoff matrix as JSON rows, e.g. '[[3,1],[0,2]]'.
        #[arg(long)]
        matrix: String,
    },
}

/// Flags of the physical game; defaults are the paper's Table I evaluation setting.
#[derive(Args, Clone)]
struct GameArgs {
    /// Number of pursuers N.
    #[arg(long, allow_negative_numbers = true, default_value_t = 5)]
    pursuers: usize,
    /// Speed of every pursuer.
    #[arg(long, allow_negative_numbers = true, default_value_t = 1.0)]
    pursuer_speed: f64,
    /// Per-pursuer speeds (comma separated), overriding --pursuer-speed.
    #[arg(long, allow_negative_numbers = true, value_delimiter = ',')]
    pursuer_speeds: Option<Vec<f64>>,
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.9)]
    evader_speed: f64,
    /// Side of the square arena in which initial conditions are drawn.
    #[arg(long, allow_negative_numbers = true, default_value_t = 10.0)]
    grid: f64,
    /// Sampling period.
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.01)]
    dt: f64,
    /// Capture radius ell.
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.01)]
    capture_radius: f64,
    /// Target radius epsilon.
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.01)]
    target_radius: f64,
    /// Time bound T_f [default: twice the evader's time to cross the arena diagonal].
    #[arg(long, allow_negative_numbers = true)]
    max_time: Option<f64>,
}

impl GameArgs {
    fn spec(&self) -> GameSpec {
        GameSpec {
            pursuers: self.pursuers,
            pursuer_speed: self.pursuer_speed,
            pursuer_speeds: self.pursuer_speeds.clone(),
            evader_speed: self.evader_speed,
            grid: self.grid,
            dt: self.dt,
            capture_radius: self.capture_radius,
            target_radius: self.target_radius,
            max_time: self.max_time,
        }
    }
}

#[derive(Args)]
struct EvalArgs {
    /// Methods to compare, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "m2,m3")]
    methods: Vec<Method>,
    #[command(flatten)]
    game: GameArgs,
    #[arg(long, default_value_t = 1000)]
    episodes: u64,
    /// Episode i's initial conditions depend on (seed, i) only.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The pursuers' strategy: relay (the paper's) or all_pursue.
    #[arg(long, default_value = "relay")]
    pursuit: PursuitPolicy,
    /// Worker threads [default: all cores].
    #[arg(long)]
    threads: Option<usize>,
    /// Print the statistics as JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// A failure, reported as `error: ...` with exit code 2 for bad input and 1 otherwise.
enum Failure {
    Usage(String),
    Runtime(String),
}

impl From<ParamError> for Failure {
    fn from(e: ParamError) -> Self {
        Failure::Usage(format!("--{}: {}", e.field.replace('_', "-"), e.message))
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Eval(args) => eval(args),
        Command::SolveGame { matrix } => solve_game(&matrix),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Usage(message)) => {
            eprintln!("error: {message}");
            ExitCode::from(2)
        }
        Err(Failure::Runtime(message)) => {
            eprintln!("error: {message}");
            ExitCode::from(1)
        }
    }
}

fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, Failure> {
    if threads == Some(0) {
        return Err(Failure::Usage("--threads: must be at least 1".into()));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| Failure::Runtime(format!("cannot start the worker pool: {e}")))
}

fn eval(args: EvalArgs) -> Result<(), Failure> {
    let spec = EvaluationSpec {
        game: args.game.spec(),
        methods: args.methods,
        episodes: args.episodes,
        seed: args.seed,
        pursuit: args.pursuit,
        weights: None,
        initial_conditions: None,
    };
    let evaluator = Evaluator::new(&spec)?;
    let pool = thread_pool(args.threads)?;
    let show_progress = std::io::stderr().is_terminal();
    let per_episode = evaluator.methods().len() as u64;
    let mut done = 0u64;
    let report = pool.install(|| {
        evaluator.run(|batch| {
            done += batch.len() as u64 / per_episode;
            if show_progress {
                eprint!("\r  {done}/{} episodes", evaluator.episodes());
                let _ = std::io::stderr().flush();
            }
            ControlFlow::Continue(())
        })
    });
    if show_progress {
        eprintln!();
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report).map_err(|e| Failure::Runtime(e.to_string()))?);
    } else {
        print!(
            "{}",
            pegq::report::evaluation_table(evaluator.game(), evaluator.episodes(), spec.seed, spec.pursuit, &report)
        );
    }
    Ok(())
}

fn solve_game(matrix: &str) -> Result<(), Failure> {
    let rows: Vec<Vec<f64>> = serde_json::from_str(matrix)
        .map_err(|e| Failure::Usage(format!("--matrix: not a JSON array of rows of numbers: {e}")))?;
    let matrix = PayoffMatrix::from_rows(&rows).map_err(|e| Failure::Usage(format!("--matrix: {e}")))?;
    let solution = solve(&matrix).map_err(|e| Failure::Runtime(e.to_string()))?;
    println!("{}", serde_json::to_string(&solution).map_err(|e| Failure::Runtime(e.to_string()))?);
    Ok(())
}
