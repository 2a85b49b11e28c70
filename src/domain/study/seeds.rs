//! A cell's tests over training seeds: each learner's per-seed counts against another
//! learner's of the same seeds, and against each method without seeds (M-2, M-3, seek, a
//! policy), on the same games. The per-game McNemar tests say whether two sets of trained
//! weights differ; these say whether two learners do, with as many observations as seeds.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::cell_evaluation::CellEvaluation;
use crate::engine::dynamics::Outcome;
use crate::engine::policy::Method;
use crate::engine::seed_comparison::SeedComparison;
use crate::engine::stats::MethodStats;
use crate::engine::study::PAIRED_OUTCOMES;

/// One test over training seeds; `a` is a learner (`m1` or `m1:NAME`), `b` another learner or
/// a method without seeds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SeedTest {
    pub a: String,
    pub b: String,
    pub outcome: Outcome,
    #[serde(flatten)]
    pub comparison: SeedComparison,
    /// The training seeds compared, in order.
    pub train_seeds: Vec<u64>,
    /// `sign_p` and `wilcoxon_p` adjusted by Holm's method over the study's tests over seeds,
    /// each test apart: set when the study's cells are read, never stored.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub sign_p_holm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub wilcoxon_p_holm: Option<f64>,
}

/// A learner's runs in a cell: (training seed, statistics), by seed.
type Runs<'a> = Vec<(u64, &'a MethodStats)>;

/// The tests over seeds of a cell's evaluations: for every learner with at least two seeds,
/// against every method without seeds and every other learner sharing two or more seeds, for
/// captures and arrivals. None while the evaluations' games differ in number (a running cell).
pub fn seed_tests(evaluations: &[CellEvaluation]) -> Vec<SeedTest> {
    let mut learners: BTreeMap<String, Runs> = BTreeMap::new();
    let mut fixed: Vec<(String, &MethodStats)> = Vec::new();
    for e in evaluations {
        for (method, stats) in &e.stats {
            match (method, e.train_seed) {
                (Method::M1, Some(seed)) => learners.entry(e.label(*method)).or_default().push((seed, stats)),
                (Method::M1, None) => {}
                _ => fixed.push((e.label(*method), stats)),
            }
        }
    }
    let all_stats = learners.values().flatten().map(|(_, s)| *s).chain(fixed.iter().map(|(_, s)| *s));
    let episodes: Vec<u64> = all_stats.map(|s| s.episodes).collect();
    if episodes.is_empty() || episodes.iter().any(|e| *e != episodes[0]) || episodes[0] == 0 {
        return Vec::new();
    }
    let games = episodes[0];
    let mut tests = Vec::new();
    for runs in learners.values_mut() {
        runs.sort_by_key(|(seed, _)| *seed);
    }
    for (i, (a, runs)) in learners.iter().enumerate() {
        if runs.len() < 2 {
            continue;
        }
        let seeds: Vec<u64> = runs.iter().map(|(s, _)| *s).collect();
        for (b, stats) in &fixed {
            let others = vec![*stats; runs.len()];
            tests.extend(compare(a, b, &seeds, &runs.iter().map(|(_, s)| *s).collect::<Vec<_>>(), &others, games));
        }
        for (b, other_runs) in learners.iter().skip(i + 1) {
            let shared: Vec<(u64, &MethodStats, &MethodStats)> = runs
                .iter()
                .filter_map(|(seed, s)| other_runs.iter().find(|(o, _)| o == seed).map(|(_, o)| (*seed, *s, *o)))
                .collect();
            if shared.len() < 2 {
                continue;
            }
            let seeds: Vec<u64> = shared.iter().map(|(s, _, _)| *s).collect();
            let ours: Vec<&MethodStats> = shared.iter().map(|(_, s, _)| *s).collect();
            let theirs: Vec<&MethodStats> = shared.iter().map(|(_, _, o)| *o).collect();
            tests.extend(compare(a, b, &seeds, &ours, &theirs, games));
        }
    }
    tests
}

/// The tests of `a`'s per-seed statistics against `b`'s, seed by seed, for each outcome.
fn compare(
    a: &str,
    b: &str,
    seeds: &[u64],
    ours: &[&MethodStats],
    theirs: &[&MethodStats],
    games: u64,
) -> Vec<SeedTest> {
    PAIRED_OUTCOMES
        .into_iter()
        .map(|outcome| {
            let count = |s: &&MethodStats| s.count(outcome);
            let (x, y): (Vec<u64>, Vec<u64>) = (ours.iter().map(count).collect(), theirs.iter().map(count).collect());
            SeedTest {
                a: a.to_string(),
                b: b.to_string(),
                outcome,
                comparison: SeedComparison::of(&x, &y, games),
                train_seeds: seeds.to_vec(),
                sign_p_holm: None,
                wilcoxon_p_holm: None,
            }
        })
        .collect()
}

/// Holm's adjustment of the sign and the signed-rank p-values, each over every test of `tests`.
pub fn adjust_seed_tests<'a>(tests: impl Iterator<Item = &'a mut SeedTest>) {
    let tests: Vec<&mut SeedTest> = tests.collect();
    let sign: Vec<f64> = tests.iter().map(|t| t.comparison.sign_p).collect();
    let wilcoxon: Vec<f64> = tests.iter().map(|t| t.comparison.wilcoxon_p).collect();
    let (sign, wilcoxon) = (crate::engine::stats::holm_adjusted(&sign), crate::engine::stats::holm_adjusted(&wilcoxon));
    for ((test, s), w) in tests.into_iter().zip(sign).zip(wilcoxon) {
        test.sign_p_holm = Some(s);
        test.wilcoxon_p_holm = Some(w);
    }
}
