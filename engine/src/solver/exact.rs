//! Exact solution of games in which one player has at most two pure strategies.
//!
//! With rows (p, 1 - p) the column player's payoffs are lines in p; the row player minimizes
//! their upper envelope, whose minimum lies at p = 0, p = 1, or where a rising line crosses a
//! falling one. The column player's optimum is supported on at most two columns: a single
//! column, or a rising and a falling column mixed so that both rows pay the same. Each player's
//! strategy is computed from its own candidates, so each is an equilibrium strategy on its own
//! (up to rounding), with no tolerance to tune.

use super::{pure_strategy, PayoffMatrix, Solution};

/// The row player's optimal p (weight of row 0) and the envelope value there.
#[inline]
fn row_optimum(row0: &[f64], row1: &[f64]) -> (f64, f64) {
    let envelope = |p: f64| row0.iter().zip(row1).map(|(&a, &b)| b + p * (a - b)).fold(f64::NEG_INFINITY, f64::max);
    let (mut best_p, mut best_v) = (0.0, envelope(0.0));
    let v1 = envelope(1.0);
    if v1 < best_v {
        (best_p, best_v) = (1.0, v1);
    }
    for (&aj, &bj) in row0.iter().zip(row1) {
        let sj = aj - bj;
        if sj <= 0.0 {
            continue;
        }
        for (&ak, &bk) in row0.iter().zip(row1) {
            let sk = ak - bk;
            if sk >= 0.0 {
                continue;
            }
            // Where rising line j meets falling line k.
            let p = (bk - bj) / (sj - sk);
            if p > 0.0 && p < 1.0 {
                let v = envelope(p);
                if v < best_v {
                    (best_p, best_v) = (p, v);
                }
            }
        }
    }
    (best_p, best_v)
}

/// The column player's optimal mixture (written into `y`) and the value it guarantees.
#[inline]
fn col_optimum(row0: &[f64], row1: &[f64], y: &mut [f64]) -> f64 {
    let n = row0.len();
    let mut best = (f64::NEG_INFINITY, 0usize, 0usize, 1.0f64);
    for j in 0..n {
        let v = row0[j].min(row1[j]);
        if v > best.0 {
            best = (v, j, j, 1.0);
        }
    }
    for j in 0..n {
        let sj = row0[j] - row1[j];
        if sj <= 0.0 {
            continue;
        }
        for k in 0..n {
            let sk = row0[k] - row1[k];
            if sk >= 0.0 {
                continue;
            }
            // Weight on j that makes the mixture flat in p: wj sj + (1 - wj) sk = 0.
            let wj = -sk / (sj - sk);
            let v = wj * row1[j] + (1.0 - wj) * row1[k];
            if v > best.0 {
                best = (v, j, k, wj);
            }
        }
    }
    let (value, j, k, wj) = best;
    y.fill(0.0);
    y[j] += wj;
    y[k] += 1.0 - wj;
    value
}

/// Solve a game with two rows in place: returns (value, weight of row 0) and writes the column
/// strategy into `y` (`y.len() == row0.len() == row1.len()`). Allocation-free.
#[inline]
pub fn solve_two_rows(row0: &[f64], row1: &[f64], y: &mut [f64]) -> (f64, f64) {
    debug_assert!(row0.len() == row1.len() && y.len() == row0.len() && !row0.is_empty());
    let (p, value) = row_optimum(row0, row1);
    col_optimum(row0, row1, y);
    (value, p)
}

/// Equilibrium of a 2 x N game with fixed-size arrays, for the per-stage games of M-1 and M-3.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SmallSolution<const N: usize> {
    pub value: f64,
    pub row_strategy: [f64; 2],
    pub col_strategy: [f64; N],
}

/// Solve a 2 x N game held in arrays.
#[inline]
pub fn solve_2xn<const N: usize>(m: &[[f64; N]; 2]) -> SmallSolution<N> {
    let mut col_strategy = [0.0; N];
    let (value, p) = solve_two_rows(&m[0], &m[1], &mut col_strategy);
    SmallSolution { value, row_strategy: [p, 1.0 - p], col_strategy }
}

/// Solve a game with one or two rows or columns exactly.
pub fn solve_small_side(m: &PayoffMatrix) -> Solution {
    let (rows, cols) = (m.rows(), m.cols());
    if rows == 1 {
        let (j, value) = argmax(m.row(0));
        return Solution { value, row_strategy: vec![1.0], col_strategy: pure_strategy(cols, j) };
    }
    if cols == 1 {
        let column: Vec<f64> = (0..rows).map(|r| m.get(r, 0)).collect();
        let (i, value) = argmin(&column);
        return Solution { value, row_strategy: pure_strategy(rows, i), col_strategy: vec![1.0] };
    }
    if rows == 2 {
        let mut y = vec![0.0; cols];
        let (value, p) = solve_two_rows(m.row(0), m.row(1), &mut y);
        return Solution { value, row_strategy: vec![p, 1.0 - p], col_strategy: y };
    }
    debug_assert_eq!(cols, 2);
    let flipped = solve_small_side(&m.negated_transpose());
    Solution { value: -flipped.value, row_strategy: flipped.col_strategy, col_strategy: flipped.row_strategy }
}

fn argmax(values: &[f64]) -> (usize, f64) {
    values.iter().copied().enumerate().fold(
        (0, f64::NEG_INFINITY),
        |best, (i, v)| {
            if v > best.1 {
                (i, v)
            } else {
                best
            }
        },
    )
}

fn argmin(values: &[f64]) -> (usize, f64) {
    values.iter().copied().enumerate().fold((0, f64::INFINITY), |best, (i, v)| if v < best.1 { (i, v) } else { best })
}
