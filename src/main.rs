//! The `pegq` command line: parses the arguments and dispatches to the command (`cli/`).

mod cli;

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use cli::Failure;

#[derive(Parser)]
#[command(name = "pegq", version, about = "Multi-player pursuit-evasion games solved as zero-sum matrix games")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the HTTP experiment server.
    Serve(cli::serve::ServeArgs),
    /// Run jobs from a shared database (PostgreSQL) until stopped; SIGTERM checkpoints the
    /// running jobs and releases them to other workers.
    Worker(cli::worker::WorkerArgs),
    /// Evaluate evader methods on the same random games and print their outcome rates.
    Eval(cli::eval::EvalArgs),
    /// Learn M-1's weights by min-max Q-learning (Algorithm 2).
    Train(cli::train::TrainArgs),
    /// Train M-1 and evaluate M-1, M-2 and M-3 in the settings of the paper's Tables I and II.
    Reproduce(cli::reproduce::ReproduceArgs),
    /// Measure the per-stage decision cost of M-1, M-2 and M-3 for 1 to 50 pursuers, and
    /// whole-episode throughput.
    Bench(cli::bench::BenchArgs),
    /// Run a study (a grid of settings, M-1 over training seeds, paired tests) from a JSON spec,
    /// the same `params` that `POST /v1/jobs {"kind":"study"}` takes.
    Study(cli::study::StudyArgs),
    /// Solve a zero-sum matrix game (rows minimize, columns maximize) and print JSON.
    SolveGame(cli::solve_game::SolveGameArgs),
    /// Exit 0 when a server answers /healthz (or, with --database, when the database answers):
    /// the containers' healthcheck, as the images have no curl.
    Healthcheck(cli::healthcheck::HealthcheckArgs),
}

fn main() -> ExitCode {
    let result = match Cli::parse().command {
        Command::Serve(args) => cli::serve::run(args),
        Command::Worker(args) => cli::worker::run(args),
        Command::Eval(args) => cli::eval::run(args),
        Command::Train(args) => cli::train::run(args),
        Command::Reproduce(args) => cli::reproduce::run(args),
        Command::Bench(args) => cli::bench::run(args),
        Command::Study(args) => cli::study::run(args),
        Command::SolveGame(args) => cli::solve_game::run(args),
        Command::Healthcheck(args) => cli::healthcheck::run(args),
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
