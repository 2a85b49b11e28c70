//! The general path: the row player's linear program (paper eq. LP1), solved by clarabel, with
//! the column player's strategy read from the dual.
//!
//! ```text
//! minimize v  over (x, v)   s.t.  M^T x <= v 1,   1^T x = 1,   x >= 0
//! ```
//!
//! The multipliers of `M^T x <= v 1` are a maximin strategy of the column player (stationarity
//! in v makes them sum to one), so one solve gives both strategies.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultInfo, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

use super::{pure_strategy, PayoffMatrix, Solution, SolveError};

/// Interior-point tolerances, tight enough that the value agrees with the exact path to 1e-7
/// on matrices scaled to [0, 1].
const LP_TOLERANCE: f64 = 1e-10;

/// Solve any game by linear program.
pub fn solve_lp(m: &PayoffMatrix) -> Result<Solution, SolveError> {
    let (rows, cols) = (m.rows(), m.cols());
    let (lo, hi) = m.bounds();
    let range = hi - lo;
    if range == 0.0 {
        // Every strategy is optimal in a constant game.
        return Ok(Solution { value: lo, row_strategy: pure_strategy(rows, 0), col_strategy: pure_strategy(cols, 0) });
    }
    // Affine scaling to [0, 1] keeps the interior-point method well conditioned; the value
    // scales back, the strategies are unchanged.
    let scaled = |r: usize, c: usize| (m.get(r, c) - lo) / range;

    // Variables z = [x_0 .. x_{rows-1}, v]. Constraint rows: 0 is 1^T x = 1 (zero cone);
    // 1..=cols are (M^T x)_c - v <= 0; cols+1.. are -x_r <= 0.
    let n_vars = rows + 1;
    let n_cons = 1 + cols + rows;
    let mut colptr = Vec::with_capacity(n_vars + 1);
    let mut rowval = Vec::with_capacity(rows * (cols + 2) + cols);
    let mut nzval = Vec::with_capacity(rowval.capacity());
    for r in 0..rows {
        colptr.push(rowval.len());
        rowval.push(0);
        nzval.push(1.0);
        for c in 0..cols {
            rowval.push(1 + c);
            nzval.push(scaled(r, c));
        }
        rowval.push(1 + cols + r);
        nzval.push(-1.0);
    }
    colptr.push(rowval.len());
    for c in 0..cols {
        rowval.push(1 + c);
        nzval.push(-1.0);
    }
    colptr.push(rowval.len());
    let a = CscMatrix::new(n_cons, n_vars, colptr, rowval, nzval);
    let p = CscMatrix::<f64>::zeros((n_vars, n_vars));
    let mut q = vec![0.0; n_vars];
    q[rows] = 1.0;
    let mut b = vec![0.0; n_cons];
    b[0] = 1.0;
    let cones = [SupportedConeT::ZeroConeT(1), SupportedConeT::NonnegativeConeT(cols + rows)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(LP_TOLERANCE)
        .tol_gap_rel(LP_TOLERANCE)
        .tol_feas(LP_TOLERANCE)
        .tol_ktratio(1e-8)
        .max_iter(200)
        .build()
        .map_err(|e| SolveError::Lp(format!("bad solver settings: {e:?}")))?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
        .map_err(|e| SolveError::Lp(format!("could not set up the LP: {e:?}")))?;
    // A large game takes seconds: a job's stop is heard between iterations.
    solver.set_termination_callback(|_: &DefaultInfo<f64>| crate::interrupt::requested());
    solver.solve();
    let solution = &solver.solution;
    match solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        status => {
            let iterations = solver.info.iterations;
            return Err(SolveError::Lp(format!(
                "clarabel stopped with status {status:?} after {iterations} iterations"
            )));
        }
    }
    let row_strategy = normalised(&solution.x[..rows]);
    let col_strategy = normalised(&solution.z[1..1 + cols]);
    Ok(Solution { value: lo + range * solution.x[rows], row_strategy, col_strategy })
}

/// Clip the solver's tiny negative round-off and renormalise to a probability vector.
fn normalised(weights: &[f64]) -> Vec<f64> {
    let clipped: Vec<f64> = weights.iter().map(|&w| w.max(0.0)).collect();
    let total: f64 = clipped.iter().sum();
    if total > 0.0 {
        clipped.into_iter().map(|w| w / total).collect()
    } else {
        vec![1.0 / weights.len() as f64; weights.len()]
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::AtomicBool;

    use super::*;

    /// A game that needs many interior-point iterations: 60 x 61 pseudo-random payoffs.
    fn large_game() -> PayoffMatrix {
        let data = (0..60 * 61).map(|k| ((k * 7919 % 1009) as f64 / 1009.0).sin()).collect();
        PayoffMatrix::new(60, 61, data).unwrap()
    }

    #[test]
    fn a_stop_is_heard_between_the_solvers_iterations() {
        let game = large_game();
        // Unwatched, the LP runs to its solution in many iterations ...
        let solved = solve_lp(&game).expect("the game solves");
        assert!(solved.exploitability(&game) < 1e-6);
        // ... and with the stop set, the solver itself ends at its first check, before any of
        // them: the stage's LP is cut from inside, not after it.
        let stop = AtomicBool::new(true);
        let stopped = crate::interrupt::watched(&stop, || solve_lp(&game));
        let message = match stopped {
            Err(SolveError::Lp(message)) => message,
            other => panic!("the solve was not interrupted: {other:?}"),
        };
        assert!(message.contains("CallbackTerminated after 0 iterations"), "{message}");
        let running = AtomicBool::new(false);
        let kept = crate::interrupt::watched(&running, || solve_lp(&game)).expect("a clear flag stops nothing");
        assert_eq!(kept.value.to_bits(), solved.value.to_bits());
    }
}
