//! Statistics over training seeds: a learner's rate is a mean over the weights its seeds
//! trained, so its precision is that of the seeds, not of the games pooled. Here: the
//! t-interval of a mean over seeds, and exact paired tests over per-seed differences (the sign
//! test and the Wilcoxon signed-rank test), each with the smallest p-value it can reach.

use serde::{Deserialize, Serialize};

use super::stats::{mcnemar_exact, t_interval95};

/// The exact two-sided sign test of paired differences: zeros dropped, the positive ones
/// against the negative ones under Binomial(n, 1/2). The same tail as McNemar's.
pub fn sign_test(differences: &[i64]) -> f64 {
    let positive = differences.iter().filter(|d| **d > 0).count() as u64;
    let negative = differences.iter().filter(|d| **d < 0).count() as u64;
    mcnemar_exact(positive, negative)
}

/// The exact two-sided Wilcoxon signed-rank test of paired differences: zeros dropped (Wilcoxon's
/// convention), tied magnitudes given their mid-rank, and the p-value from the exact null
/// distribution of the positive ranks' sum given those ranks (every sign equally likely
/// either way): min(1, 2 min(P(W <= w), P(W >= w))).
pub fn wilcoxon_signed_rank(differences: &[i64]) -> f64 {
    let mut magnitudes: Vec<(u64, bool)> =
        differences.iter().filter(|d| **d != 0).map(|d| (d.unsigned_abs(), *d > 0)).collect();
    if magnitudes.is_empty() {
        return 1.0;
    }
    magnitudes.sort_unstable();
    // Doubled mid-ranks are whole: a run of ties over ranks i+1..=j has mid-rank (i+1+j)/2.
    let mut doubled_ranks = vec![0usize; magnitudes.len()];
    let mut i = 0;
    while i < magnitudes.len() {
        let mut j = i;
        while j < magnitudes.len() && magnitudes[j].0 == magnitudes[i].0 {
            j += 1;
        }
        doubled_ranks[i..j].fill(i + 1 + j);
        i = j;
    }
    let observed: usize = doubled_ranks.iter().zip(&magnitudes).filter(|(_, (_, up))| *up).map(|(r, _)| r).sum();
    // The null distribution of the doubled sum, built one rank at a time.
    let total: usize = doubled_ranks.iter().sum();
    let mut probability = vec![0.0f64; total + 1];
    probability[0] = 1.0;
    let mut reach = 0;
    for &rank in &doubled_ranks {
        for sum in (0..=reach).rev() {
            let p = probability[sum] / 2.0;
            probability[sum] = p;
            probability[sum + rank] += p;
        }
        reach += rank;
    }
    let lower: f64 = probability[..=observed].iter().sum();
    let upper: f64 = probability[observed..].iter().sum();
    (2.0 * lower.min(upper)).min(1.0)
}

/// The smallest two-sided p-value the sign and signed-rank tests can give with `nonzero`
/// non-zero differences: every difference one way, 2 / 2^n (capped at 1). With 5 seeds it is
/// 0.0625, so no difference over 5 seeds is significant at 0.05 however large.
pub fn smallest_attainable_p(nonzero: usize) -> f64 {
    (2.0 * 0.5f64.powi(nonzero.min(2000) as i32)).min(1.0)
}

/// A paired comparison over training seeds: per seed, the difference of two counts of an
/// outcome on the same games (a learner against another with the same seed, or against a
/// method without seeds).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SeedComparison {
    /// Seeds compared.
    pub seeds: usize,
    /// Seeds on which a's count was higher, lower, the same.
    pub a_higher: usize,
    pub b_higher: usize,
    pub ties: usize,
    /// The mean per-seed difference of the rates (a minus b).
    pub mean_difference: f64,
    /// Its 95% t-interval over the seeds (None for one seed).
    pub difference_ci95: Option<[f64; 2]>,
    pub sign_p: f64,
    pub wilcoxon_p: f64,
    /// The smallest p-value either test can reach with this many untied seeds.
    pub smallest_p: f64,
}

impl SeedComparison {
    /// The comparison of per-seed counts `a[s]` against `b[s]`, each out of `episodes` games.
    pub fn of(a: &[u64], b: &[u64], episodes: u64) -> Self {
        let differences: Vec<i64> = a.iter().zip(b).map(|(x, y)| *x as i64 - *y as i64).collect();
        let rates: Vec<f64> = differences.iter().map(|d| *d as f64 / episodes.max(1) as f64).collect();
        let a_higher = differences.iter().filter(|d| **d > 0).count();
        let b_higher = differences.iter().filter(|d| **d < 0).count();
        Self {
            seeds: differences.len(),
            a_higher,
            b_higher,
            ties: differences.len() - a_higher - b_higher,
            mean_difference: if rates.is_empty() { 0.0 } else { rates.iter().sum::<f64>() / rates.len() as f64 },
            difference_ci95: t_interval95(&rates),
            sign_p: sign_test(&differences),
            wilcoxon_p: wilcoxon_signed_rank(&differences),
            smallest_p: smallest_attainable_p(a_higher + b_higher),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_t_interval_matches_tables() {
        // t(0.975, 4) = 2.776445105; values 1..5: mean 3, sd sqrt(2.5).
        let [lo, hi] = t_interval95(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        let half = 2.776_445_105_197_793 * (2.5f64 / 5.0).sqrt();
        assert!((lo - (3.0 - half)).abs() < 1e-9 && (hi - (3.0 + half)).abs() < 1e-9, "{lo} {hi}");
        assert_eq!(t_interval95(&[0.3]), None);
        assert_eq!(t_interval95(&[0.2, 0.2]), Some([0.2, 0.2]));
    }

    #[test]
    fn the_signed_rank_test_matches_worked_examples() {
        // All five one way: 2 / 32, the smallest 5 seeds can give.
        assert_eq!(wilcoxon_signed_rank(&[1, 2, 3, 4, 5]), 0.0625);
        assert_eq!(smallest_attainable_p(5), 0.0625);
        // Ranks 1..4 with W+ = 1 + 2 = 3 of 10: P(W <= 3) = 5/16 (sums 0, 1, 2, 3, 3) -> 10/16.
        assert!((wilcoxon_signed_rank(&[1, 2, -3, -4]) - 0.625).abs() < 1e-15);
        // Zeros are dropped; ties share a mid-rank (1.5, 1.5, 3): W+ = 1.5 + 3 of 6, and of the
        // eight sums 0, 1.5, 1.5, 3, 3, 4.5, 4.5, 6 three are at least 4.5: 2 * 3/8.
        assert!((wilcoxon_signed_rank(&[0, 2, -2, 5]) - 0.75).abs() < 1e-15);
        assert_eq!(wilcoxon_signed_rank(&[0, 0]), 1.0);
        // Ten seeds all one way.
        assert!((wilcoxon_signed_rank(&[3; 10]) - 2.0 / 1024.0).abs() < 1e-15);
    }

    #[test]
    fn the_sign_test_counts_directions() {
        assert_eq!(sign_test(&[1, 5, 9, 2, 7]), 0.0625);
        assert!((sign_test(&[1, 2, 3, 4, 5, 6, 7, 8, 9, -1]) - 22.0 / 1024.0).abs() < 1e-15);
        let c = SeedComparison::of(&[10, 20, 30], &[12, 20, 25], 100);
        assert_eq!((c.seeds, c.a_higher, c.b_higher, c.ties), (3, 1, 1, 1));
        assert!((c.mean_difference - 0.01).abs() < 1e-15);
        assert_eq!(c.smallest_p, 0.5);
    }
}
