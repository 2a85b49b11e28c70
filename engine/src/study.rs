//! One cell of a study: several evaluations of the same games (the same game, seed and
//! episodes; different methods or M-1 weights), run batch by batch together so that every
//! pair of methods can be compared on the same games (paired tests).

use std::collections::BTreeMap;
use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicU64};

use serde::{Deserialize, Serialize};

use super::dynamics::Outcome;
use super::evaluation::{fold, report, EpisodeRecord, EvaluationReport, EvaluationSpec, Evaluator};
use super::params::ParamError;
use super::policy::Method;
use super::stats::{mcnemar_exact, Rate, StatsAccumulator};

/// One method of one of the cell's evaluations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Variant {
    /// Index of the evaluation within the cell.
    pub evaluation: usize,
    pub method: Method,
}

/// The outcomes a paired test compares.
pub const PAIRED_OUTCOMES: [Outcome; 2] = [Outcome::Captured, Outcome::Reached];

/// Discordant counts of two variants on the same games: `a_only` games where `a` had the
/// outcome and `b` did not, `b_only` the reverse.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairedCount {
    pub a: Variant,
    pub b: Variant,
    pub outcome: Outcome,
    pub a_only: u64,
    pub b_only: u64,
}

impl PairedCount {
    /// The exact two-sided McNemar p-value of the counts.
    pub fn p_value(&self) -> f64 {
        mcnemar_exact(self.a_only, self.b_only)
    }
}

/// A cell's evaluations, their running statistics and paired counts.
#[derive(Debug)]
pub struct CellRunner {
    evaluators: Vec<Evaluator>,
    variants: Vec<Variant>,
    accumulators: Vec<BTreeMap<Method, StatsAccumulator>>,
    /// Counts for every compared pair and outcome.
    paired: Vec<PairedCount>,
    /// Positions in `variants` of each count's `a` and `b`, found once rather than per game.
    pair_slots: Vec<(usize, usize)>,
}

impl CellRunner {
    /// Check the specs describe the same games and make the runner. Every pair of variants is
    /// compared, except two M-1 variants of different weights (each training seed is compared
    /// with the other methods on its own).
    pub fn new(specs: &[EvaluationSpec]) -> Result<Self, ParamError> {
        Self::comparing(specs, &[])
    }

    /// [`Self::new`], also comparing the M-1 variants of the evaluations in each of `m1_pairs`
    /// (indices into `specs`, the lower first): two learners trained with the same seed.
    pub fn comparing(specs: &[EvaluationSpec], m1_pairs: &[(usize, usize)]) -> Result<Self, ParamError> {
        let evaluators = specs.iter().map(Evaluator::new).collect::<Result<Vec<_>, _>>()?;
        Self::of_evaluators(evaluators, m1_pairs)
    }

    /// [`Self::comparing`] over evaluators already made (each built its game once).
    pub fn of_evaluators(evaluators: Vec<Evaluator>, m1_pairs: &[(usize, usize)]) -> Result<Self, ParamError> {
        let Some(first) = evaluators.first() else {
            return Err(ParamError::new("methods", "a cell needs at least one evaluation"));
        };
        for e in &evaluators {
            if !e.plays_the_games_of(first) {
                return Err(ParamError::new("cells", "the evaluations of a cell must play the same games"));
            }
        }
        let variants: Vec<Variant> = evaluators
            .iter()
            .enumerate()
            .flat_map(|(evaluation, e)| e.methods().iter().map(move |&method| Variant { evaluation, method }))
            .collect();
        let mut paired = Vec::new();
        let mut pair_slots = Vec::new();
        for (i, &a) in variants.iter().enumerate() {
            for (j, &b) in variants.iter().enumerate().skip(i + 1) {
                if a.method == Method::M1 && b.method == Method::M1 && !m1_pairs.contains(&(a.evaluation, b.evaluation))
                {
                    continue;
                }
                for outcome in PAIRED_OUTCOMES {
                    paired.push(PairedCount { a, b, outcome, a_only: 0, b_only: 0 });
                    pair_slots.push((i, j));
                }
            }
        }
        let accumulators = evaluators.iter().map(Evaluator::empty_accumulators).collect();
        Ok(Self { evaluators, variants, accumulators, paired, pair_slots })
    }

    pub fn evaluators(&self) -> &[Evaluator] {
        &self.evaluators
    }

    pub fn episodes(&self) -> u64 {
        self.evaluators[0].episodes()
    }

    /// Every evaluation on episodes `range`; `None` once `stop` is set. `progress` counts
    /// finished (episode, evaluation) pairs.
    pub fn run_batch_unless(
        &self,
        range: Range<u64>,
        stop: &AtomicBool,
        progress: &AtomicU64,
    ) -> Option<Vec<Vec<EpisodeRecord>>> {
        let batch = self.run_batch_finished(range.clone(), stop, progress);
        self.is_whole(&batch, &range).then_some(batch)
    }

    /// Every evaluation on the episodes of `range` that finish before `stop` is set.
    pub fn run_batch_finished(
        &self,
        range: Range<u64>,
        stop: &AtomicBool,
        progress: &AtomicU64,
    ) -> Vec<Vec<EpisodeRecord>> {
        self.evaluators.iter().map(|e| e.run_batch_finished(range.clone(), stop, progress)).collect()
    }

    /// Whether `batch` holds every episode of `range` for every evaluation.
    pub fn is_whole(&self, batch: &[Vec<EpisodeRecord>], range: &Range<u64>) -> bool {
        let episodes = (range.end - range.start) as usize;
        self.evaluators.iter().zip(batch).all(|(e, records)| records.len() == episodes * e.methods().len())
    }

    /// Add a batch (records of each evaluation, ordered by (index, method), covering the
    /// same episodes) to the statistics and the paired counts.
    pub fn fold(&mut self, batch: &[Vec<EpisodeRecord>]) {
        for (acc, records) in self.accumulators.iter_mut().zip(batch) {
            fold(acc, records);
        }
        // Outcome of every variant per episode, by position in the batch.
        let mut outcomes: BTreeMap<u64, Vec<Option<Outcome>>> = BTreeMap::new();
        for (evaluation, records) in batch.iter().enumerate() {
            for r in records {
                let slot = self.variants.iter().position(|v| *v == Variant { evaluation, method: r.method });
                if let Some(slot) = slot {
                    outcomes.entry(r.index).or_insert_with(|| vec![None; self.variants.len()])[slot] = Some(r.outcome);
                }
            }
        }
        for episode in outcomes.values() {
            for (count, &(i, j)) in self.paired.iter_mut().zip(&self.pair_slots) {
                if let (Some(a), Some(b)) = (episode[i], episode[j]) {
                    match (a == count.outcome, b == count.outcome) {
                        (true, false) => count.a_only += 1,
                        (false, true) => count.b_only += 1,
                        _ => {}
                    }
                }
            }
        }
    }

    /// Episodes folded so far (the same for every evaluation).
    pub fn episodes_done(&self) -> u64 {
        self.accumulators[0].values().next().map_or(0, |a| a.episodes)
    }

    /// The statistics of every evaluation, each exactly what a standalone run of it gives;
    /// `target_dominated` is the (shared) [`Evaluator::target_dominated`] of the games.
    pub fn reports(&self, target_dominated: &Rate) -> Vec<EvaluationReport> {
        self.accumulators.iter().map(|acc| report(acc, target_dominated.clone())).collect()
    }

    pub fn paired(&self) -> &[PairedCount] {
        &self.paired
    }
}

#[cfg(test)]
mod tests {
    use std::ops::ControlFlow;

    use super::*;
    use crate::params::GameSpec;
    use crate::pursuit::PursuitPolicy;
    use crate::q::QWeights;

    fn spec(methods: Vec<Method>, weights: Option<QWeights>) -> EvaluationSpec {
        let weights = weights.map(Into::into);
        EvaluationSpec {
            game: GameSpec { pursuers: 3, grid: 3.0, ..GameSpec::paper_table1() },
            methods,
            episodes: 1500,
            seed: 4,
            pursuit: PursuitPolicy::Relay,
            weights,
            initial_conditions: None,
        }
    }

    #[test]
    fn a_cell_reports_what_standalone_evaluations_report_and_counts_discordant_games() {
        let specs = [
            spec(vec![Method::M2, Method::Seek], None),
            spec(vec![Method::M1], Some(QWeights([1.0, 4.0, 3.0, 1.5]))),
            spec(vec![Method::M1], Some(QWeights([1.0, 0.5, 0.5, 0.5]))),
        ];
        let mut cell = CellRunner::new(&specs).unwrap();
        // Pairs: m2-seek, m2-m1a, m2-m1b, seek-m1a, seek-m1b (not m1a-m1b), two outcomes each.
        assert_eq!(cell.paired().len(), 10);
        let never = AtomicBool::new(false);
        let progress = AtomicU64::new(0);
        for start in (0..1500).step_by(1024) {
            let batch = cell.run_batch_unless(start..(start + 1024).min(1500), &never, &progress).unwrap();
            cell.fold(&batch);
        }
        assert_eq!(progress.into_inner(), 3 * 1500);
        assert_eq!(cell.episodes_done(), 1500);
        let reports = cell.reports(&cell.evaluators()[0].target_dominated());
        for (spec, got) in specs.iter().zip(&reports) {
            let alone = Evaluator::new(spec).unwrap().run(|_| ControlFlow::Continue(()));
            assert_eq!(serde_json::to_string(&got.methods).unwrap(), serde_json::to_string(&alone.methods).unwrap());
            assert_eq!(got.target_dominated, alone.target_dominated);
        }
        // The discordant counts, worked from replays of every game.
        let e = Evaluator::new(&specs[0]).unwrap();
        let mut by_hand = (0, 0);
        for i in 0..1500 {
            let m2 = e.play(Method::M2, i, false).outcome == Outcome::Captured;
            let seek = e.play(Method::Seek, i, false).outcome == Outcome::Captured;
            match (m2, seek) {
                (true, false) => by_hand.0 += 1,
                (false, true) => by_hand.1 += 1,
                _ => {}
            }
        }
        let count = &cell.paired()[0];
        assert_eq!((count.a.method, count.b.method, count.outcome), (Method::M2, Method::Seek, Outcome::Captured));
        assert_eq!((count.a_only, count.b_only), by_hand);
        assert!(by_hand.0 + by_hand.1 > 0, "the methods differ on some games");
        assert_eq!(count.p_value(), mcnemar_exact(by_hand.0, by_hand.1));
    }

    #[test]
    fn named_m1_pairs_are_compared_game_by_game() {
        let specs = [
            spec(vec![Method::M1], Some(QWeights([1.0, 4.0, 3.0, 1.5]))),
            spec(vec![Method::M1], Some(QWeights([1.0, 0.5, 0.5, 0.5]))),
        ];
        assert!(CellRunner::new(&specs).unwrap().paired().is_empty());
        let mut cell = CellRunner::comparing(&specs, &[(0, 1)]).unwrap();
        assert_eq!(cell.paired().len(), 2);
        let (never, progress) = (AtomicBool::new(false), AtomicU64::new(0));
        let batch = cell.run_batch_unless(0..600, &never, &progress).unwrap();
        cell.fold(&batch);
        let (a, b) = (Evaluator::new(&specs[0]).unwrap(), Evaluator::new(&specs[1]).unwrap());
        let mut by_hand = (0, 0);
        for i in 0..600 {
            let hit = |e: &Evaluator| e.play(Method::M1, i, false).outcome == Outcome::Reached;
            match (hit(&a), hit(&b)) {
                (true, false) => by_hand.0 += 1,
                (false, true) => by_hand.1 += 1,
                _ => {}
            }
        }
        let count = &cell.paired()[1];
        assert_eq!((count.a.evaluation, count.b.evaluation, count.outcome), (0, 1, Outcome::Reached));
        assert_eq!((count.a_only, count.b_only), by_hand);
        assert!(by_hand.0 + by_hand.1 > 0, "the two weight vectors differ on some games");
    }

    #[test]
    fn evaluations_of_different_games_are_refused() {
        let mut other = spec(vec![Method::M3], None);
        other.seed = 5;
        let err = CellRunner::new(&[spec(vec![Method::M2], None), other]).unwrap_err();
        assert_eq!(err.field, "cells");
    }
}
