//! Two-player zero-sum matrix games: value and equilibrium mixed strategies.
//!
//! Convention (the paper's): the row player minimizes, the column player maximizes, and the
//! entries are payoffs to the column player (the evader). The value v satisfies
//! `min_x max_y x^T M y = v = max_y min_x x^T M y`.
//!
//! Three paths behind one entry point, [`GameSolver`] (or [`solve`]): an exact,
//! allocation-free method for games with two rows or two columns ([`exact`], the hot path of
//! M-1 and M-3); a dense simplex for other small games ([`simplex`], M-2), whose answer is
//! accepted only if it is verified to be an equilibrium; and the interior-point LP of clarabel
//! ([`lp`]), the general, always-available path.

pub mod exact;
pub mod lp;
pub mod simplex;

use serde::{Deserialize, Serialize};

/// Why a matrix cannot be solved.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SolveError {
    #[error("the payoff matrix is empty")]
    Empty,
    #[error("row {row} has {len} entries but row 0 has {expected} (the matrix is ragged)")]
    Ragged { row: usize, len: usize, expected: usize },
    #[error("entry ({row}, {col}) is not a finite number")]
    NonFinite { row: usize, col: usize },
    #[error("the linear program was not solved: {0}")]
    Lp(String),
}

/// A checked, non-empty, finite payoff matrix stored row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct PayoffMatrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl PayoffMatrix {
    /// A matrix from row-major `data` with `rows` rows and `cols` columns.
    pub fn new(rows: usize, cols: usize, data: Vec<f64>) -> Result<Self, SolveError> {
        if rows == 0 || cols == 0 {
            return Err(SolveError::Empty);
        }
        assert_eq!(data.len(), rows * cols, "PayoffMatrix::new: data length must be rows * cols");
        if let Some(k) = data.iter().position(|v| !v.is_finite()) {
            return Err(SolveError::NonFinite { row: k / cols, col: k % cols });
        }
        Ok(Self { rows, cols, data })
    }

    /// A matrix from a list of rows (as parsed from JSON); rejects empty and ragged input.
    pub fn from_rows(rows: &[Vec<f64>]) -> Result<Self, SolveError> {
        let cols = rows.first().map_or(0, Vec::len);
        if cols == 0 {
            return Err(SolveError::Empty);
        }
        if let Some((row, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != cols) {
            return Err(SolveError::Ragged { row, len: r.len(), expected: cols });
        }
        Self::new(rows.len(), cols, rows.concat())
    }

    pub fn rows(&self) -> usize {
        self.rows
    }
    pub fn cols(&self) -> usize {
        self.cols
    }
    #[inline]
    pub fn get(&self, row: usize, col: usize) -> f64 {
        self.data[row * self.cols + col]
    }
    pub fn row(&self, row: usize) -> &[f64] {
        &self.data[row * self.cols..(row + 1) * self.cols]
    }
    /// The least and the largest entry.
    pub fn bounds(&self) -> (f64, f64) {
        self.data.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)))
    }

    /// Give back the row-major buffer (to reuse its allocation).
    pub fn into_data(self) -> Vec<f64> {
        self.data
    }
    pub fn to_rows(&self) -> Vec<Vec<f64>> {
        self.data.chunks(self.cols).map(<[f64]>::to_vec).collect()
    }

    /// The game seen from the other side: rows become columns and payoffs change sign, so the
    /// old column player is the new (minimizing) row player.
    pub fn negated_transpose(&self) -> Self {
        let mut data = Vec::with_capacity(self.data.len());
        for c in 0..self.cols {
            data.extend((0..self.rows).map(|r| -self.get(r, c)));
        }
        Self { rows: self.cols, cols: self.rows, data }
    }

    /// `x^T M`: the payoff of each column against the row mixture `x`.
    pub fn column_payoffs(&self, x: &[f64]) -> Vec<f64> {
        (0..self.cols).map(|c| (0..self.rows).map(|r| x[r] * self.get(r, c)).sum()).collect()
    }

    /// `M y`: the payoff of each row against the column mixture `y`.
    pub fn row_payoffs(&self, y: &[f64]) -> Vec<f64> {
        (0..self.rows).map(|r| self.row(r).iter().zip(y).map(|(m, p)| m * p).sum()).collect()
    }
}

/// Value and one equilibrium pair of mixed strategies.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Solution {
    pub value: f64,
    /// The minimizing row player's mixed strategy.
    pub row_strategy: Vec<f64>,
    /// The maximizing column player's mixed strategy.
    pub col_strategy: Vec<f64>,
}

impl Solution {
    /// How much either player gains by a best response against the other's strategy, measured
    /// from the reported value (0 for an exact equilibrium).
    pub fn exploitability(&self, m: &PayoffMatrix) -> f64 {
        let best_col = m.column_payoffs(&self.row_strategy).into_iter().fold(f64::NEG_INFINITY, f64::max);
        let best_row = m.row_payoffs(&self.col_strategy).into_iter().fold(f64::INFINITY, f64::min);
        (best_col - self.value).max(self.value - best_row)
    }
}

/// Games with at most this many entries try the dense simplex before clarabel.
pub const SIMPLEX_MAX_ENTRIES: usize = 128 * 129;

/// A simplex answer is accepted when neither player gains more than this (relative to the
/// matrix's range) by deviating; otherwise clarabel solves the game.
pub const SIMPLEX_ACCEPT_GAIN: f64 = 1e-9;

/// Solves games, keeping scratch space between calls (one per thread).
#[derive(Clone, Debug, Default)]
pub struct GameSolver {
    simplex: simplex::Simplex,
}

impl GameSolver {
    /// Solve `m` into `out` (reusing its buffers).
    pub fn solve_into(&mut self, m: &PayoffMatrix, out: &mut Solution) -> Result<(), SolveError> {
        match (m.rows(), m.cols()) {
            (1, _) | (_, 1) | (2, _) | (_, 2) => {
                *out = exact::solve_small_side(m);
                return Ok(());
            }
            (rows, cols) if rows * cols <= SIMPLEX_MAX_ENTRIES => {
                if let Some(value) = self.simplex.solve(m, &mut out.row_strategy, &mut out.col_strategy) {
                    out.value = value;
                    let (lo, hi) = m.bounds();
                    let range = (hi - lo).max(f64::MIN_POSITIVE);
                    if out.exploitability(m) <= SIMPLEX_ACCEPT_GAIN * range {
                        return Ok(());
                    }
                }
            }
            _ => {}
        }
        *out = lp::solve_lp(m)?;
        Ok(())
    }

    pub fn solve(&mut self, m: &PayoffMatrix) -> Result<Solution, SolveError> {
        let mut out = Solution { value: 0.0, row_strategy: Vec::new(), col_strategy: Vec::new() };
        self.solve_into(m, &mut out)?;
        Ok(out)
    }
}

/// Entries beyond this magnitude (or below its inverse) are rescaled before solving.
const RESCALE_ABOVE: f64 = 18_446_744_073_709_551_616.0; // 2^64

/// Solve any finite game: exact with two rows or columns, simplex (verified) for other small
/// games, clarabel otherwise. A matrix with huge or tiny entries is first scaled by a power of
/// two (exact) so that its largest entry is about 1, and the value scaled back, so no
/// intermediate sum overflows: every finite matrix is solved.
pub fn solve(m: &PayoffMatrix) -> Result<Solution, SolveError> {
    let largest = m.data.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
    if largest == 0.0 || (1.0 / RESCALE_ABOVE..=RESCALE_ABOVE).contains(&largest) {
        return GameSolver::default().solve(m);
    }
    // 2^-e in two normal factors (2^-1023 alone would be subnormal); each product is exact.
    let e = largest.log2().floor() as i32;
    let (first, second) = (2f64.powi(-(e / 2)), 2f64.powi(-(e - e / 2)));
    let scaled = PayoffMatrix { data: m.data.iter().map(|v| v * first * second).collect(), ..m.clone() };
    let mut solution = GameSolver::default().solve(&scaled)?;
    solution.value = solution.value / second / first;
    Ok(solution)
}

/// The pure strategy `at` as a probability vector of length `len`.
pub(crate) fn pure_strategy(len: usize, at: usize) -> Vec<f64> {
    let mut v = vec![0.0; len];
    v[at] = 1.0;
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_matrices_are_errors() {
        assert_eq!(PayoffMatrix::from_rows(&[]), Err(SolveError::Empty));
        assert_eq!(PayoffMatrix::from_rows(&[vec![]]), Err(SolveError::Empty));
        assert_eq!(
            PayoffMatrix::from_rows(&[vec![1.0, 2.0], vec![3.0]]),
            Err(SolveError::Ragged { row: 1, len: 1, expected: 2 })
        );
        assert_eq!(
            PayoffMatrix::from_rows(&[vec![1.0, 2.0], vec![3.0, f64::NAN]]),
            Err(SolveError::NonFinite { row: 1, col: 1 })
        );
        assert!(PayoffMatrix::from_rows(&[vec![f64::INFINITY]]).is_err());
    }

    #[test]
    fn classic_two_by_two() {
        // [[3,1],[0,2]]: rows minimize. Row mix p on row 0: 3p = p + 2(1-p) -> p = 1/2,
        // value 3/2; column mix q on col 0: 3q + (1-q) = 2(1-q) -> q = 1/4.
        let m = PayoffMatrix::from_rows(&[vec![3.0, 1.0], vec![0.0, 2.0]]).unwrap();
        for sol in [solve(&m).unwrap(), lp::solve_lp(&m).unwrap()] {
            assert!((sol.value - 1.5).abs() < 1e-8, "{sol:?}");
            assert!((sol.row_strategy[0] - 0.5).abs() < 1e-7, "{sol:?}");
            assert!((sol.col_strategy[0] - 0.25).abs() < 1e-7, "{sol:?}");
        }
    }

    #[test]
    fn rock_paper_scissors_is_uniform() {
        let m = PayoffMatrix::from_rows(&[vec![0.0, 1.0, -1.0], vec![-1.0, 0.0, 1.0], vec![1.0, -1.0, 0.0]]).unwrap();
        let sol = solve(&m).unwrap();
        assert!(sol.value.abs() < 1e-8);
        for p in sol.row_strategy.iter().chain(&sol.col_strategy) {
            assert!((p - 1.0 / 3.0).abs() < 1e-6, "{sol:?}");
        }
    }

    #[test]
    fn single_row_and_single_column() {
        let m = PayoffMatrix::from_rows(&[vec![1.0, 5.0, 2.0]]).unwrap();
        let sol = solve(&m).unwrap();
        assert_eq!(sol.value, 5.0);
        assert_eq!(sol.col_strategy, vec![0.0, 1.0, 0.0]);
        let m = PayoffMatrix::from_rows(&[vec![4.0], vec![-1.0], vec![2.0]]).unwrap();
        let sol = solve(&m).unwrap();
        assert_eq!(sol.value, -1.0);
        assert_eq!(sol.row_strategy, vec![0.0, 1.0, 0.0]);
    }

    #[test]
    fn exploitability_detects_a_non_equilibrium() {
        let m = PayoffMatrix::from_rows(&[vec![3.0, 1.0], vec![0.0, 2.0]]).unwrap();
        let wrong = Solution { value: 1.5, row_strategy: vec![1.0, 0.0], col_strategy: vec![0.25, 0.75] };
        assert!((wrong.exploitability(&m) - 1.5).abs() < 1e-12);
    }

    #[test]
    fn huge_and_tiny_entries_are_solved_right() {
        let m = PayoffMatrix::from_rows(&[vec![1e308, -1e308], vec![-1e308, 1e308]]).unwrap();
        let sol = solve(&m).unwrap();
        assert_eq!(sol.value, 0.0);
        assert_eq!((sol.row_strategy.clone(), sol.col_strategy.clone()), (vec![0.5, 0.5], vec![0.5, 0.5]));
        let m = PayoffMatrix::from_rows(&[vec![1e308, 0.0], vec![0.0, 1e308]]).unwrap();
        let sol = solve(&m).unwrap();
        assert!((sol.value / 5e307 - 1.0).abs() < 1e-12, "{sol:?}");
        assert!((sol.row_strategy[0] - 0.5).abs() < 1e-12, "{sol:?}");
        // The same through the simplex and LP paths (3 x 3 games).
        let big = 1e300;
        let rps = PayoffMatrix::from_rows(&[vec![0.0, big, -big], vec![-big, 0.0, big], vec![big, -big, 0.0]]).unwrap();
        let sol = solve(&rps).unwrap();
        assert!(sol.value.abs() < 1e-8 * big && sol.value.is_finite(), "{sol:?}");
        for p in sol.row_strategy.iter().chain(&sol.col_strategy) {
            assert!((p - 1.0 / 3.0).abs() < 1e-6, "{sol:?}");
        }
        let tiny = PayoffMatrix::from_rows(&[vec![3e-300, 1e-300], vec![0.0, 2e-300]]).unwrap();
        let sol = solve(&tiny).unwrap();
        assert!((sol.value / 1.5e-300 - 1.0).abs() < 1e-9, "{sol:?}");
    }

    #[test]
    fn constant_matrix() {
        let m = PayoffMatrix::new(3, 4, vec![2.5; 12]).unwrap();
        let sol = solve(&m).unwrap();
        assert_eq!(sol.value, 2.5);
        assert!(sol.exploitability(&m) <= 1e-12);
    }
}

#[cfg(test)]
mod proptests;
