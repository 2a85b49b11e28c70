//! `pegq solve-game`: solve one zero-sum matrix game and print JSON.

use clap::Args;
use pegq::engine::solver::{solve, PayoffMatrix};

use super::Failure;

#[derive(Args)]
pub struct SolveGameArgs {
    /// The payoff matrix as JSON rows, e.g. '[[3,1],[0,2]]'.
    #[arg(long)]
    matrix: String,
}

pub fn run(args: SolveGameArgs) -> Result<(), Failure> {
    let rows: Vec<Vec<f64>> = serde_json::from_str(&args.matrix)
        .map_err(|e| Failure::Usage(format!("--matrix: not a JSON array of rows of numbers: {e}")))?;
    let matrix = PayoffMatrix::from_rows(&rows).map_err(|e| Failure::Usage(format!("--matrix: {e}")))?;
    let solution = solve(&matrix).map_err(Failure::runtime)?;
    println!("{}", serde_json::to_string(&solution).map_err(Failure::runtime)?);
    Ok(())
}
