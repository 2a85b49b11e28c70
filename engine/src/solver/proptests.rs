//! The exact and LP paths cross-checked on random and degenerate games.

use proptest::prelude::*;

use super::{exact, lp, simplex::Simplex, solve, PayoffMatrix};

const VALUE_AGREEMENT: f64 = 1e-7;
const EQUILIBRIUM_GAIN: f64 = 1e-6;

/// Entries that make ties, saddle points and duplicates likely: small integers and halves.
fn coarse_entry() -> impl Strategy<Value = f64> {
    (-4i32..=4).prop_map(|k| k as f64 * 0.5)
}

fn fine_entry() -> impl Strategy<Value = f64> {
    -10.0f64..10.0
}

/// A game with two rows or two columns, of one of several degenerate families.
fn small_side_game() -> impl Strategy<Value = PayoffMatrix> {
    let shape = (1usize..=8, any::<bool>());
    let family = 0u8..6;
    (shape, family, proptest::collection::vec(fine_entry(), 16), proptest::collection::vec(coarse_entry(), 16))
        .prop_map(|((other, two_rows), family, fine, coarse)| {
            let (rows, cols) = if two_rows { (2, other) } else { (other, 2) };
            let len = rows * cols;
            let mut data: Vec<f64> = match family {
                0 | 1 => fine[..len].to_vec(),
                2 => coarse[..len].to_vec(),
                // Constant matrix.
                3 => vec![coarse[0]; len],
                // Duplicate the first row or column everywhere it fits.
                4 => {
                    let mut d = fine[..len].to_vec();
                    for r in 0..rows {
                        d[r * cols + cols - 1] = d[r * cols];
                    }
                    for c in 0..cols {
                        d[(rows - 1) * cols + c] = d[c];
                    }
                    d
                }
                // A strictly dominated last row (higher everywhere is worse for the minimizer).
                _ => {
                    let mut d = fine[..len].to_vec();
                    for c in 0..cols {
                        d[(rows - 1) * cols + c] = d[c] + 1.0;
                    }
                    d
                }
            };
            if family == 1 {
                // Tiny differences on a large offset.
                for v in &mut data {
                    *v = 1e3 + *v * 1e-3;
                }
            }
            PayoffMatrix::new(rows, cols, data).unwrap()
        })
}

fn general_game() -> impl Strategy<Value = PayoffMatrix> {
    (3usize..=7, 3usize..=7, proptest::collection::vec(fine_entry(), 49), any::<bool>()).prop_map(
        |(rows, cols, fine, coarse)| {
            let data = fine[..rows * cols].iter().map(|&v| if coarse { (v / 3.0).round() } else { v }).collect();
            PayoffMatrix::new(rows, cols, data).unwrap()
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 10_000, ..ProptestConfig::default() })]

    #[test]
    fn exact_and_lp_agree_and_both_are_equilibria(m in small_side_game()) {
        let fast = exact::solve_small_side(&m);
        let slow = lp::solve_lp(&m).unwrap();
        let scale = 1.0 + fast.value.abs();
        prop_assert!((fast.value - slow.value).abs() <= VALUE_AGREEMENT * scale, "{} vs {} on {:?}", fast.value, slow.value, m);
        prop_assert!(fast.exploitability(&m) <= EQUILIBRIUM_GAIN * scale, "exact: {:?} on {:?}", fast, m);
        prop_assert!(slow.exploitability(&m) <= EQUILIBRIUM_GAIN * scale, "lp: {:?} on {:?}", slow, m);
        for s in [&fast.row_strategy, &fast.col_strategy] {
            prop_assert!(s.iter().all(|&p| p >= 0.0));
            prop_assert!((s.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 500, ..ProptestConfig::default() })]

    #[test]
    fn lp_solutions_of_general_games_are_equilibria(m in general_game()) {
        let sol = solve(&m).unwrap();
        prop_assert!(sol.exploitability(&m) <= EQUILIBRIUM_GAIN * (1.0 + sol.value.abs()), "{:?} on {:?}", sol, m);
    }

    #[test]
    fn fixed_size_2x4_matches_the_slice_path(entries in proptest::collection::vec(fine_entry(), 8)) {
        let arr = [[entries[0], entries[1], entries[2], entries[3]], [entries[4], entries[5], entries[6], entries[7]]];
        let small = exact::solve_2xn(&arr);
        let general = exact::solve_small_side(&PayoffMatrix::new(2, 4, entries).unwrap());
        prop_assert_eq!(small.value, general.value);
        prop_assert_eq!(small.col_strategy.to_vec(), general.col_strategy);
        prop_assert_eq!(small.row_strategy.to_vec(), general.row_strategy);
    }
}

/// Games up to 50 x 51, random or built to be degenerate.
fn larger_game() -> impl Strategy<Value = PayoffMatrix> {
    (3usize..=50, 3usize..=51, 0u8..4, proptest::collection::vec(fine_entry(), 50 * 51)).prop_map(
        |(rows, cols, family, fine)| {
            let mut data: Vec<f64> = fine[..rows * cols].to_vec();
            match family {
                // Coarse values: ties and multiple optima.
                1 => data.iter_mut().for_each(|v| *v = (*v / 4.0).round()),
                // Duplicate columns and rows.
                2 => {
                    for r in 0..rows {
                        data[r * cols + cols - 1] = data[r * cols];
                    }
                    let first: Vec<f64> = data[..cols].to_vec();
                    data[(rows - 1) * cols..].copy_from_slice(&first);
                }
                // A pure saddle point: row 0 is all low, column 0 all high, entry (0, 0) between.
                3 => {
                    for v in &mut data[..cols] {
                        *v = -20.0 + *v * 0.1;
                    }
                    for r in 1..rows {
                        data[r * cols] = 20.0 + data[r * cols] * 0.1;
                    }
                    data[0] = 0.0;
                }
                _ => {}
            }
            PayoffMatrix::new(rows, cols, data).unwrap()
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn simplex_agrees_with_clarabel_up_to_50_by_51(m in larger_game()) {
        let lp = lp::solve_lp(&m).unwrap();
        let (mut x, mut y) = (Vec::new(), Vec::new());
        let value = Simplex::default().solve(&m, &mut x, &mut y).expect("the simplex solves small games");
        let fast = super::Solution { value, row_strategy: x, col_strategy: y };
        let scale = 1.0 + lp.value.abs();
        prop_assert!((fast.value - lp.value).abs() <= VALUE_AGREEMENT * scale, "{} vs {}", fast.value, lp.value);
        prop_assert!(fast.exploitability(&m) <= EQUILIBRIUM_GAIN * scale);
        // And the entry point returns an equilibrium whichever path it took.
        let sol = solve(&m).unwrap();
        prop_assert!(sol.exploitability(&m) <= EQUILIBRIUM_GAIN * scale);
    }
}
