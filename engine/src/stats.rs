//! Outcome statistics: counts, rates with 95% Wilson score intervals, means.

use serde::{Deserialize, Serialize};

use super::dynamics::Outcome;

/// z for a two-sided 95% interval.
pub const Z_95: f64 = 1.959_963_984_540_054;

/// Wilson score interval for `successes` out of `trials` (`[0, 1]` when there are no trials).
pub fn wilson_interval(successes: u64, trials: u64, z: f64) -> [f64; 2] {
    if trials == 0 {
        return [0.0, 1.0];
    }
    let n = trials as f64;
    let p = successes as f64 / n;
    let z2 = z * z;
    let denom = 1.0 + z2 / n;
    let center = (p + z2 / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / denom;
    // The exact bounds at the extremes are 0 and 1; do not let round-off move them.
    let lo = if successes == 0 { 0.0 } else { (center - half).max(0.0) };
    let hi = if successes == trials { 1.0 } else { (center + half).min(1.0) };
    [lo, hi]
}

/// A count with its share of the episodes and the share's 95% interval.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rate {
    pub count: u64,
    pub rate: f64,
    pub ci95: [f64; 2],
}

impl Rate {
    pub fn of(count: u64, trials: u64) -> Self {
        let rate = if trials == 0 { 0.0 } else { count as f64 / trials as f64 };
        Self { count, rate, ci95: wilson_interval(count, trials, Z_95) }
    }
}

/// Statistics of one method over an evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MethodStats {
    pub episodes: u64,
    pub captured: Rate,
    pub reached: Rate,
    pub timeout: Rate,
    /// Games its policy ended without a decision (an ONNX evader's non-finite output); present
    /// only where there were some.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub invalid: Option<Rate>,
    /// Mean stages per episode, over all episodes.
    pub mean_stages: f64,
    /// Mean final time of the episodes in which the evader reached the target (`null` if none).
    pub mean_time_to_target: Option<f64>,
}

impl MethodStats {
    /// The games that ended with `outcome`.
    pub fn count(&self, outcome: Outcome) -> u64 {
        match outcome {
            Outcome::Captured => self.captured.count,
            Outcome::Reached => self.reached.count,
            Outcome::Timeout => self.timeout.count,
            Outcome::Invalid => self.invalid.as_ref().map_or(0, |r| r.count),
        }
    }
}

/// Running totals; adding episodes in a fixed order gives bit-identical statistics.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StatsAccumulator {
    pub episodes: u64,
    pub captured: u64,
    pub reached: u64,
    pub timeout: u64,
    pub invalid: u64,
    pub stage_sum: u64,
    pub success_time_sum: f64,
    /// Measured decision time; kept apart from the deterministic statistics.
    pub decision_ns_sum: u64,
}

impl StatsAccumulator {
    pub fn add_decision_time(&mut self, nanos: u64) {
        self.decision_ns_sum += nanos;
    }

    /// Mean decision time per stage in microseconds (0 when no stage was played).
    pub fn mean_decision_us(&self) -> f64 {
        if self.stage_sum == 0 {
            0.0
        } else {
            self.decision_ns_sum as f64 / self.stage_sum as f64 / 1e3
        }
    }

    pub fn add(&mut self, outcome: Outcome, stages: u32, final_time: f64) {
        self.episodes += 1;
        self.stage_sum += u64::from(stages);
        match outcome {
            Outcome::Captured => self.captured += 1,
            Outcome::Reached => {
                self.reached += 1;
                self.success_time_sum += final_time;
            }
            Outcome::Timeout => self.timeout += 1,
            Outcome::Invalid => self.invalid += 1,
        }
    }

    pub fn stats(&self) -> MethodStats {
        let n = self.episodes;
        MethodStats {
            episodes: n,
            captured: Rate::of(self.captured, n),
            reached: Rate::of(self.reached, n),
            timeout: Rate::of(self.timeout, n),
            invalid: (self.invalid > 0).then(|| Rate::of(self.invalid, n)),
            mean_stages: if n == 0 { 0.0 } else { self.stage_sum as f64 / n as f64 },
            mean_time_to_target: (self.reached > 0).then(|| self.success_time_sum / self.reached as f64),
        }
    }
}

/// Two-sided 95% t-interval of the mean of `values`: mean +- t(0.975, n - 1) sd / sqrt(n).
/// None for fewer than two values (no spread to learn from).
pub fn t_interval95(values: &[f64]) -> Option<[f64; 2]> {
    use statrs::distribution::{ContinuousCDF, StudentsT};
    let n = values.len();
    if n < 2 {
        return None;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let t = StudentsT::new(0.0, 1.0, (n - 1) as f64).ok()?.inverse_cdf(0.975);
    let half = t * (var / n as f64).sqrt();
    Some([mean - half, mean + half])
}

/// Mean and spread of one rate across training seeds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    pub mean: f64,
    /// Sample standard deviation (0 for one value).
    pub sd: f64,
    pub min: f64,
    pub max: f64,
    /// The 95% t-interval of the mean over the values (absent for one value).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ci95: Option<[f64; 2]>,
}

impl Spread {
    /// The spread of `values` (at least one).
    pub fn of(values: &[f64]) -> Self {
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var =
            if values.len() > 1 { values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
        Self {
            mean,
            sd: var.sqrt(),
            min: values.iter().copied().fold(f64::INFINITY, f64::min),
            max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            ci95: t_interval95(values),
        }
    }
}

/// The exact two-sided McNemar test: the p-value of `a_only` against `b_only` discordant
/// pairs under H0 (each discordant pair goes either way with probability 1/2), that is
/// min(1, 2 P(X <= min(a_only, b_only))) for X ~ Binomial(a_only + b_only, 1/2).
///
/// Computed in log space, summing the lower tail from its largest term down until the terms
/// no longer change the sum, so it is exact to rounding for any counts (millions included)
/// and costs O(sqrt(n)) terms.
pub fn mcnemar_exact(a_only: u64, b_only: u64) -> f64 {
    let n = a_only + b_only;
    let k = a_only.min(b_only);
    if n == 0 || 2 * k >= n {
        return 1.0;
    }
    // ln C(n, k) by the log-gamma-free recurrence ln C(n, j) = sum ln((n - i) / (i + 1)).
    let ln_choose_k = ln_binomial(n, k);
    let ln_half_n = -(n as f64) * std::f64::consts::LN_2;
    // Terms t_j = C(n, j) / 2^n for j = k, k-1, ..., 0, relative to t_k: t_{j-1}/t_j = j/(n-j+1).
    let mut relative_sum = 0.0f64;
    let mut term = 1.0f64;
    let mut j = k;
    loop {
        relative_sum += term;
        if j == 0 || term < relative_sum * 1e-17 {
            break;
        }
        term *= j as f64 / (n - j + 1) as f64;
        j -= 1;
    }
    let ln_tail = ln_choose_k + ln_half_n + relative_sum.ln();
    (2.0 * ln_tail.exp()).min(1.0)
}

/// ln C(n, k), by summing logarithms (exact to rounding; O(min(k, n - k)) terms, which the
/// caller keeps to the smaller side).
fn ln_binomial(n: u64, k: u64) -> f64 {
    let k = k.min(n - k);
    // Pairwise accumulation keeps the rounding error of long sums small.
    let mut total = 0.0f64;
    let mut compensation = 0.0f64;
    for i in 0..k {
        let term = ((n - i) as f64).ln() - ((i + 1) as f64).ln() - compensation;
        let next = total + term;
        compensation = (next - total) - term;
        total = next;
    }
    total
}

/// Holm's step-down adjustment of a family of p-values (controls the family-wise error rate
/// under any dependence): with the p-values sorted, p_(i) becomes
/// max over j <= i of min(1, (m - j + 1) p_(j)). Returned in the input's order; a test is
/// significant at level a after adjustment when its adjusted value is at most a.
pub fn holm_adjusted(p_values: &[f64]) -> Vec<f64> {
    let m = p_values.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p_values[a].total_cmp(&p_values[b]));
    let mut adjusted = vec![0.0; m];
    let mut running = 0.0f64;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((m - rank) as f64 * p_values[i]).min(1.0));
        adjusted[i] = running;
    }
    adjusted
}

#[cfg(test)]
mod tests {
    #[test]
    fn holm_steps_down_and_stays_monotone() {
        // Sorted: 0.005 x4 = 0.02, 0.01 x3 = 0.03, 0.03 x2 = 0.06, 0.04 x1 = 0.04 -> 0.06.
        let adjusted = super::holm_adjusted(&[0.01, 0.04, 0.03, 0.005]);
        let expected = [0.03, 0.06, 0.06, 0.02];
        assert!(adjusted.iter().zip(expected).all(|(a, e)| (a - e).abs() < 1e-15), "{adjusted:?}");
        assert_eq!(super::holm_adjusted(&[0.5, 0.9]), vec![1.0, 1.0], "capped at 1");
        assert!(super::holm_adjusted(&[]).is_empty());
    }

    use super::*;

    #[test]
    fn mcnemar_matches_values_worked_by_hand() {
        // No discordant pairs, or as many each way: no evidence at all.
        assert_eq!(mcnemar_exact(0, 0), 1.0);
        assert_eq!(mcnemar_exact(7, 7), 1.0);
        // 0 against 5: 2 (1/2)^5.
        assert_eq!(mcnemar_exact(0, 5), 0.0625);
        assert_eq!(mcnemar_exact(5, 0), 0.0625);
        // 1 against 9: 2 (1 + 10) / 1024.
        assert!((mcnemar_exact(1, 9) - 22.0 / 1024.0).abs() < 1e-15);
        // 10 against 20: 2 sum_{j<=10} C(30, j) / 2^30 = 2 * 53009102 / 1073741824.
        assert!((mcnemar_exact(10, 20) / (2.0 * 53_009_102.0 / 1_073_741_824.0) - 1.0).abs() < 1e-12);
        // 4 against 5 sums past the half-way term: min(1, 2 * 256/512) = 1.
        assert_eq!(mcnemar_exact(4, 5), 1.0);
    }

    #[test]
    fn mcnemar_is_right_for_large_counts() {
        // 995,000 against 1,005,000: 1.5451541255082e-12, worked independently from
        // log-gamma sums of the same tail.
        let p = mcnemar_exact(995_000, 1_005_000);
        assert!((p / 1.545_154_125_508_2e-12 - 1.0).abs() < 1e-6, "{p}");
        // A tiny imbalance on huge counts is not significant.
        let p = mcnemar_exact(50_000_000, 50_001_000);
        assert!(p > 0.9 && p <= 1.0, "{p}");
        // Overwhelming evidence underflows to 0, never NaN.
        assert_eq!(mcnemar_exact(0, 5_000), 0.0);
    }

    #[test]
    fn spread_of_rates() {
        let s = Spread::of(&[0.1, 0.2, 0.3]);
        assert!((s.mean - 0.2).abs() < 1e-12);
        assert!((s.sd - 0.1).abs() < 1e-12);
        assert_eq!((s.min, s.max), (0.1, 0.3));
        assert_eq!(Spread::of(&[0.4]).sd, 0.0);
    }

    #[test]
    fn wilson_matches_a_worked_example() {
        // 895 of 1000: centre (p + z^2/2n)/(1 + z^2/n), half-width as in Wilson (1927).
        let [lo, hi] = wilson_interval(895, 1000, Z_95);
        assert!((lo - 0.8745).abs() < 5e-4 && (hi - 0.9125).abs() < 5e-4, "{lo} {hi}");
        // The interval stays inside [0, 1] and is not degenerate at the extremes.
        let [lo, hi] = wilson_interval(0, 50, Z_95);
        assert_eq!(lo, 0.0);
        assert!(hi > 0.05 && hi < 0.1);
        let [lo, hi] = wilson_interval(50, 50, Z_95);
        assert!(lo > 0.9 && lo < 0.95);
        assert_eq!(hi, 1.0);
    }

    #[test]
    fn accumulator_counts_and_averages() {
        let mut acc = StatsAccumulator::default();
        acc.add(Outcome::Reached, 100, 1.0);
        acc.add(Outcome::Reached, 300, 3.0);
        acc.add(Outcome::Captured, 50, 0.5);
        acc.add(Outcome::Timeout, 1000, 10.0);
        let s = acc.stats();
        assert_eq!((s.captured.count, s.reached.count, s.timeout.count), (1, 2, 1));
        assert_eq!(s.reached.rate, 0.5);
        assert_eq!(s.mean_stages, 362.5);
        assert_eq!(s.mean_time_to_target, Some(2.0));
        assert_eq!(StatsAccumulator::default().stats().mean_time_to_target, None);
    }
}
