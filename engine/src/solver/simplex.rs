//! A dense primal simplex for small games: the fast path of M-2's N x (N+1) games.
//!
//! After an affine shift to entries in [1, 2] the row player's problem becomes
//!
//! ```text
//! maximize 1^T u   s.t.   A^T u <= 1,  u >= 0      (x = u / 1^T u,  value = 1 / 1^T u)
//! ```
//!
//! whose slack basis is feasible at u = 0, so no phase 1 is needed, and whose optimal dual
//! (the reduced costs of the slacks) is the column player's strategy. Pivots follow Dantzig's
//! rule, switching to Bland's rule after a degenerate pivot so that ties (common in games)
//! cannot cycle; an iteration cap returns `None` and the caller falls back to the LP.

use super::PayoffMatrix;

/// Pivot elements and reduced costs below this are treated as zero (entries are in [1, 2]).
const EPS: f64 = 1e-12;

/// Reusable tableau storage.
#[derive(Clone, Debug, Default)]
pub struct Simplex {
    tableau: Vec<f64>,
    objective: Vec<f64>,
    basis: Vec<usize>,
}

impl Simplex {
    /// The ratio test for entering column `k`: the constraint row that leaves, and its ratio;
    /// ties go to the lowest basic variable (Bland).
    fn leaving(&self, k: usize, cols: usize, width: usize) -> Option<(usize, f64)> {
        let rhs = width - 1;
        let mut leave: Option<(usize, f64)> = None;
        for j in 0..cols {
            let a = self.tableau[j * width + k];
            if a > EPS {
                let ratio = self.tableau[j * width + rhs] / a;
                let better = match leave {
                    None => true,
                    Some((best, best_ratio)) => {
                        ratio < best_ratio - EPS || (ratio <= best_ratio + EPS && self.basis[j] < self.basis[best])
                    }
                };
                if better {
                    leave = Some((j, ratio));
                }
            }
        }
        leave
    }

    /// Solve `m`; on success writes both strategies and returns the value.
    pub fn solve(&mut self, m: &PayoffMatrix, row_strategy: &mut Vec<f64>, col_strategy: &mut Vec<f64>) -> Option<f64> {
        let (rows, cols) = (m.rows(), m.cols());
        let (lo, hi) = m.bounds();
        let range = hi - lo;
        if range == 0.0 {
            fill_pure(row_strategy, rows);
            fill_pure(col_strategy, cols);
            return Some(lo);
        }
        // Tableau: one row per column of M (constraint), columns u_0..u_{rows-1}, s_0..s_{cols-1}, rhs.
        let width = rows + cols + 1;
        let rhs = width - 1;
        self.tableau.clear();
        self.tableau.resize(cols * width, 0.0);
        for j in 0..cols {
            let row = &mut self.tableau[j * width..(j + 1) * width];
            for (i, cell) in row[..rows].iter_mut().enumerate() {
                *cell = (m.get(i, j) - lo) / range + 1.0;
            }
            row[rows + j] = 1.0;
            row[rhs] = 1.0;
        }
        self.objective.clear();
        self.objective.resize(width, 0.0);
        self.objective[..rows].fill(-1.0);
        self.basis.clear();
        self.basis.extend(rows..rows + cols);

        let max_pivots = 20 * (rows + cols) + 50;
        let mut bland = false;
        let mut pivots = 0;
        loop {
            let entering = if bland {
                (0..rhs).find(|&k| self.objective[k] < -EPS)
            } else {
                let (k, &v) = self.objective[..rhs].iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
                (v < -EPS).then_some(k)
            };
            let Some(k) = entering else { break };
            pivots += 1;
            if pivots > max_pivots {
                return None;
            }
            // The feasible set is bounded (A > 0), so an entering column always has a pivot.
            let (r, ratio) = self.leaving(k, cols, width)?;
            bland = ratio <= EPS;
            self.pivot(r, k, width);
        }

        let total: f64 = self.objective[rhs];
        if !(total.is_finite() && total > 0.0) {
            return None;
        }
        row_strategy.clear();
        row_strategy.resize(rows, 0.0);
        for (j, &b) in self.basis.iter().enumerate() {
            if b < rows {
                row_strategy[b] = self.tableau[j * width + rhs].max(0.0);
            }
        }
        col_strategy.clear();
        col_strategy.extend(self.objective[rows..rows + cols].iter().map(|&y| y.max(0.0)));
        normalise(row_strategy)?;
        normalise(col_strategy)?;
        Some(lo + range * (1.0 / total - 1.0))
    }

    fn pivot(&mut self, r: usize, k: usize, width: usize) {
        let (before, rest) = self.tableau.split_at_mut(r * width);
        let (pivot_row, after) = rest.split_at_mut(width);
        let p = pivot_row[k];
        for v in pivot_row.iter_mut() {
            *v /= p;
        }
        let eliminate = |row: &mut [f64]| {
            let factor = row[k];
            if factor != 0.0 {
                for (v, &pv) in row.iter_mut().zip(pivot_row.iter()) {
                    *v -= factor * pv;
                }
            }
        };
        before.chunks_exact_mut(width).for_each(eliminate);
        after.chunks_exact_mut(width).for_each(eliminate);
        eliminate(&mut self.objective);
        self.basis[r] = k;
    }
}

fn fill_pure(strategy: &mut Vec<f64>, len: usize) {
    strategy.clear();
    strategy.resize(len, 0.0);
    strategy[0] = 1.0;
}

fn normalise(strategy: &mut [f64]) -> Option<()> {
    let total: f64 = strategy.iter().sum();
    if !(total.is_finite() && total > 0.0) {
        return None;
    }
    strategy.iter_mut().for_each(|v| *v /= total);
    Some(())
}
