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
    /// Mean stages per episode, over all episodes.
    pub mean_stages: f64,
    /// Mean final time of the episodes in which the evader reached the target (`null` if none).
    pub mean_time_to_target: Option<f64>,
}

/// Running totals; adding episodes in a fixed order gives bit-identical statistics.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StatsAccumulator {
    pub episodes: u64,
    pub captured: u64,
    pub reached: u64,
    pub timeout: u64,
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
        }
    }

    pub fn stats(&self) -> MethodStats {
        let n = self.episodes;
        MethodStats {
            episodes: n,
            captured: Rate::of(self.captured, n),
            reached: Rate::of(self.reached, n),
            timeout: Rate::of(self.timeout, n),
            mean_stages: if n == 0 { 0.0 } else { self.stage_sum as f64 / n as f64 },
            mean_time_to_target: (self.reached > 0).then(|| self.success_time_sum / self.reached as f64),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
