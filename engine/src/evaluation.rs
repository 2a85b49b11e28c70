//! Evaluation of evader methods over many episodes on the rayon pool.
//!
//! Episode i's initial conditions and random stream depend on (seed, i) alone; batches are
//! computed in parallel but folded into the statistics in index order, so results are
//! bit-identical for any number of threads and for a run resumed at any batch boundary.

use std::collections::BTreeMap;
use std::ops::{ControlFlow, Range};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::dynamics::Outcome;
use super::episode::{run_episode, EpisodeResult, InitialConditions};
use super::params::{Game, GameSpec, ParamError};
use super::policy::{EvaderPolicy, ExternalEvader, Method};
use super::pursuit::{target_dominated, PursuitPolicy};
use super::q::QModel;
use super::rng::{stream, Stream};
use super::stats::{MethodStats, Rate, StatsAccumulator};

/// Most episodes one evaluation may ask for.
pub const MAX_EPISODES: u64 = 100_000_000;
/// Episodes per batch: the unit of parallel work, progress and (in the server) storage.
pub const BATCH_EPISODES: u64 = 1_024;

/// An evaluation as a user specifies it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvaluationSpec {
    pub game: GameSpec,
    pub methods: Vec<Method>,
    pub episodes: u64,
    pub seed: u64,
    /// The pursuers' strategy during evaluation; the paper uses relay pursuit throughout.
    #[serde(default)]
    pub pursuit: PursuitPolicy,
    /// M-1's learned weights (required when `methods` contains m1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<QModel>,
    /// Play every episode from these positions instead of random draws (the episodes then
    /// differ only in the mixed strategies' random samples).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_conditions: Option<InitialConditions>,
}

/// The outcome of one (episode, method).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    pub index: u64,
    pub method: Method,
    pub outcome: Outcome,
    pub stages: u32,
    pub final_time: f64,
    /// Time spent deciding, summed over the episode's stages (measured, not deterministic).
    pub decision_ns: u64,
}

/// Statistics per method, keyed by method name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvaluationReport {
    /// Deterministic: bit-identical for any thread count and after a resume.
    pub methods: BTreeMap<Method, MethodStats>,
    /// Measured mean time of one decision (build the stage game and solve it), in
    /// microseconds per stage.
    pub decision_time_us: BTreeMap<Method, f64>,
    /// Games that start target-dominated (some pursuer reaches the target no later than the
    /// evader): a lower bound on capture against pursuers that play well. Depends only on
    /// the initial conditions, so it is the same for every method.
    pub target_dominated: Rate,
}

/// A checked evaluation, ready to run any range of episodes.
#[derive(Clone, Debug)]
pub struct Evaluator {
    game: Game,
    methods: Vec<Method>,
    episodes: u64,
    seed: u64,
    pursuit: PursuitPolicy,
    weights: Option<QModel>,
    initial_conditions: Option<InitialConditions>,
    /// What [`Method::Policy`] plays.
    external: Option<Arc<dyn ExternalEvader>>,
}

impl Evaluator {
    pub fn new(spec: &EvaluationSpec) -> Result<Self, ParamError> {
        Self::with_external(spec, None)
    }

    /// An evaluation whose method `policy` plays `external` (an evader trained elsewhere,
    /// for the game's number of pursuers).
    pub fn with_external(spec: &EvaluationSpec, external: Option<Arc<dyn ExternalEvader>>) -> Result<Self, ParamError> {
        let game = spec.game.build()?;
        if spec.methods.is_empty() {
            return Err(ParamError::new("methods", "name at least one method"));
        }
        let mut methods = spec.methods.clone();
        methods.sort();
        methods.dedup();
        if spec.episodes == 0 || spec.episodes > MAX_EPISODES {
            return Err(ParamError::new(
                "episodes",
                format!("must be between 1 and {MAX_EPISODES}, got {}", spec.episodes),
            ));
        }
        for &method in &methods {
            // Method policy's own row refuses to play without an evader.
            if method.is_built_in() || external.is_none() {
                method.policy(spec.weights.as_ref())?;
            }
        }
        match (&external, methods.contains(&Method::Policy)) {
            (Some(e), true) if e.pursuers() != game.pursuers() => {
                return Err(ParamError::new(
                    "policy",
                    format!("the policy plays games of {} pursuers, not {}", e.pursuers(), game.pursuers()),
                ))
            }
            (Some(_), false) => {
                return Err(ParamError::new("methods", "a policy is given but method policy is not among the methods"))
            }
            _ => {}
        }
        if let Some(init) = &spec.initial_conditions {
            init.validate(&game)?;
        }
        Ok(Self {
            game,
            methods,
            episodes: spec.episodes,
            seed: spec.seed,
            pursuit: spec.pursuit,
            weights: spec.weights.clone(),
            initial_conditions: spec.initial_conditions.clone(),
            external,
        })
    }

    /// A fresh policy of one of this evaluation's methods.
    fn policy(&self, method: Method) -> Box<dyn EvaderPolicy> {
        match (&self.external, method) {
            (Some(external), Method::Policy) => external.policy(),
            _ => method.policy(self.weights.as_ref()).expect("policies were checked when the evaluator was made"),
        }
    }

    pub fn game(&self) -> &Game {
        &self.game
    }
    pub fn methods(&self) -> &[Method] {
        &self.methods
    }
    pub fn pursuit(&self) -> PursuitPolicy {
        self.pursuit
    }
    pub fn episodes(&self) -> u64 {
        self.episodes
    }

    /// Whether this evaluation plays exactly the games of `other`: the same episodes, seed,
    /// initial conditions, game and pursuit law (its methods may differ).
    pub fn plays_the_games_of(&self, other: &Evaluator) -> bool {
        (self.episodes, self.seed, &self.initial_conditions, &self.game, self.pursuit)
            == (other.episodes, other.seed, &other.initial_conditions, &other.game, other.pursuit)
    }

    /// Initial conditions of episode `index`.
    pub fn initial_conditions(&self, index: u64) -> InitialConditions {
        match &self.initial_conditions {
            Some(fixed) => fixed.clone(),
            None => InitialConditions::draw(&self.game, self.seed, index),
        }
    }

    /// How many of episodes `range` start target-dominated (see
    /// [`EvaluationReport::target_dominated`]), counted in parallel.
    pub fn count_target_dominated(&self, range: Range<u64>) -> u64 {
        self.count_target_dominated_unless(range, &AtomicBool::new(false)).expect("never stopped")
    }

    /// Like [`Evaluator::count_target_dominated`], but None once `stop` is set (a large game
    /// of many episodes takes long).
    pub fn count_target_dominated_unless(&self, range: Range<u64>, stop: &AtomicBool) -> Option<u64> {
        let count = range
            .into_par_iter()
            .filter(|&index| {
                if stop.load(Ordering::Relaxed) {
                    return false;
                }
                let state = self.initial_conditions(index).to_state();
                target_dominated(&self.game, state.evader, &state.pursuers, state.target)
            })
            .count() as u64;
        (!stop.load(Ordering::Relaxed)).then_some(count)
    }

    /// The target-dominated share of the whole evaluation.
    pub fn target_dominated(&self) -> Rate {
        Rate::of(self.count_target_dominated(0..self.episodes), self.episodes)
    }

    /// The target-dominated share of the whole evaluation; None once `stop` is set.
    pub fn target_dominated_unless(&self, stop: &AtomicBool) -> Option<Rate> {
        Some(Rate::of(self.count_target_dominated_unless(0..self.episodes, stop)?, self.episodes))
    }

    /// Replay episode `index` under `method`, optionally recording the trajectory.
    pub fn play(&self, method: Method, index: u64, record_trajectory: bool) -> EpisodeResult {
        self.play_recording_every(method, index, u32::from(record_trajectory))
    }

    /// Replay episode `index` under `method`, recording every `stride`-th stage and the last
    /// (0: nothing). The game is the same whatever is recorded.
    pub fn play_recording_every(&self, method: Method, index: u64, stride: u32) -> EpisodeResult {
        let init = self.initial_conditions(index);
        self.play_from(method, index, &init, self.policy(method).as_mut(), stride)
    }

    fn play_from(
        &self,
        method: Method,
        index: u64,
        init: &InitialConditions,
        policy: &mut dyn EvaderPolicy,
        record_every: u32,
    ) -> EpisodeResult {
        debug_assert_eq!(policy.method(), method);
        // Every method draws its actions from the same stream: common random numbers.
        let mut rng = stream(self.seed, index, Stream::Actions);
        run_episode(&self.game, init, policy, self.pursuit, &mut rng, record_every)
    }

    /// All methods on episodes `range`, in parallel; records ordered by (index, method).
    pub fn run_batch(&self, range: Range<u64>) -> Vec<EpisodeRecord> {
        self.run_batch_unless(range, &AtomicBool::new(false), &AtomicU64::new(0)).expect("never stopped")
    }

    /// Like [`Evaluator::run_batch`], but gives up (returning `None`) once `stop` is set, so a
    /// cancellation takes effect within one episode rather than one batch, and counts finished
    /// episodes in `progress` as they complete (for live progress of long batches).
    pub fn run_batch_unless(
        &self,
        range: Range<u64>,
        stop: &AtomicBool,
        progress: &AtomicU64,
    ) -> Option<Vec<EpisodeRecord>> {
        let expected = (range.end - range.start) as usize * self.methods.len();
        Some(self.run_batch_finished(range, stop, progress)).filter(|records| records.len() == expected)
    }

    /// The episodes of `range` that finish before `stop` is set (all of them if it never is),
    /// ordered by (index, method); each finished episode has every method. Those finished
    /// after a stop need not be a prefix of the range.
    pub fn run_batch_finished(&self, range: Range<u64>, stop: &AtomicBool, progress: &AtomicU64) -> Vec<EpisodeRecord> {
        let per_episode: Vec<Option<Vec<EpisodeRecord>>> = range
            .into_par_iter()
            .map_init(
                || self.methods.iter().map(|&m| self.policy(m)).collect::<Vec<_>>(),
                |policies, index| {
                    if stop.load(Ordering::Relaxed) {
                        return None;
                    }
                    // Watched inside its stages too: one episode of a large game takes minutes.
                    let records = crate::interrupt::unless_stopped(stop, || {
                        let init = self.initial_conditions(index);
                        self.methods
                            .iter()
                            .zip(policies.iter_mut())
                            .map(|(&method, policy)| {
                                let r = self.play_from(method, index, &init, policy.as_mut(), 0);
                                EpisodeRecord {
                                    index,
                                    method,
                                    outcome: r.outcome,
                                    stages: r.stages,
                                    final_time: r.final_time,
                                    decision_ns: r.decision_ns,
                                }
                            })
                            .collect::<Vec<_>>()
                    })?;
                    progress.fetch_add(1, Ordering::Relaxed);
                    Some(records)
                },
            )
            .collect();
        per_episode.into_iter().flatten().flatten().collect()
    }

    /// Run episodes `start..episodes` batch by batch, folding them into `accumulators` and
    /// handing every batch to `on_batch` (which may stop the run). A batch interrupted by
    /// `stop` is dropped whole, so what was handed on is always a prefix of whole batches.
    pub fn run_from(
        &self,
        start: u64,
        accumulators: &mut BTreeMap<Method, StatsAccumulator>,
        stop: &AtomicBool,
        mut on_batch: impl FnMut(&[EpisodeRecord]) -> ControlFlow<()>,
    ) -> ControlFlow<()> {
        let mut next = start;
        while next < self.episodes {
            let end = (next + BATCH_EPISODES).min(self.episodes);
            let Some(records) = self.run_batch_unless(next..end, stop, &AtomicU64::new(0)) else {
                return ControlFlow::Break(());
            };
            fold(accumulators, &records);
            on_batch(&records)?;
            next = end;
        }
        ControlFlow::Continue(())
    }

    /// Run the whole evaluation.
    pub fn run(&self, on_batch: impl FnMut(&[EpisodeRecord]) -> ControlFlow<()>) -> EvaluationReport {
        let mut accumulators = self.empty_accumulators();
        let _ = self.run_from(0, &mut accumulators, &AtomicBool::new(false), on_batch);
        report(&accumulators, self.target_dominated())
    }

    /// One empty accumulator per method.
    pub fn empty_accumulators(&self) -> BTreeMap<Method, StatsAccumulator> {
        self.methods.iter().map(|&m| (m, StatsAccumulator::default())).collect()
    }
}

/// Add a batch's records, in order, to the per-method totals.
pub fn fold(accumulators: &mut BTreeMap<Method, StatsAccumulator>, records: &[EpisodeRecord]) {
    for r in records {
        let acc = accumulators.entry(r.method).or_default();
        acc.add(r.outcome, r.stages, r.final_time);
        acc.add_decision_time(r.decision_ns);
    }
}

/// Statistics from accumulated totals.
pub fn report(accumulators: &BTreeMap<Method, StatsAccumulator>, target_dominated: Rate) -> EvaluationReport {
    EvaluationReport {
        methods: accumulators.iter().map(|(&m, a)| (m, a.stats())).collect(),
        decision_time_us: accumulators.iter().map(|(&m, a)| (m, a.mean_decision_us())).collect(),
        target_dominated,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::q::QWeights;

    fn spec(episodes: u64) -> EvaluationSpec {
        EvaluationSpec {
            game: GameSpec { pursuers: 3, grid: 2.0, ..GameSpec::paper_table1() },
            methods: vec![Method::M3, Method::M2],
            episodes,
            seed: 11,
            pursuit: PursuitPolicy::Relay,
            weights: None,
            initial_conditions: None,
        }
    }

    #[test]
    fn bit_identical_for_one_and_two_threads() {
        let evaluator = Evaluator::new(&spec(60)).unwrap();
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut records = Vec::new();
                let report = evaluator.run(|batch| {
                    records.extend_from_slice(batch);
                    ControlFlow::Continue(())
                });
                (report, records)
            })
        };
        let (one, one_records) = run(1);
        let (two, two_records) = run(2);
        let strip = |records: &[EpisodeRecord]| -> Vec<EpisodeRecord> {
            records.iter().map(|r| EpisodeRecord { decision_ns: 0, ..r.clone() }).collect()
        };
        assert_eq!(strip(&one_records), strip(&two_records));
        assert_eq!(serde_json::to_string(&one.methods).unwrap(), serde_json::to_string(&two.methods).unwrap());
        assert!(one.decision_time_us.values().all(|&t| t > 0.0));
        assert_eq!(one.methods.len(), 2);
        assert_eq!(one.methods[&Method::M2].episodes, 60);
    }

    #[test]
    fn resuming_from_a_batch_boundary_gives_the_same_statistics() {
        let evaluator = Evaluator::new(&spec(BATCH_EPISODES + 40)).unwrap();
        let whole = evaluator.run(|_| ControlFlow::Continue(()));
        let mut acc = BTreeMap::new();
        let mut batches = 0;
        let never = AtomicBool::new(false);
        let stopped = evaluator.run_from(0, &mut acc, &never, |_| {
            batches += 1;
            ControlFlow::Break(())
        });
        assert!(stopped.is_break());
        assert_eq!(batches, 1);
        let _ = evaluator.run_from(BATCH_EPISODES, &mut acc, &never, |_| ControlFlow::Continue(()));
        assert_eq!(report(&acc, whole.target_dominated.clone()).methods, whole.methods);
    }

    #[test]
    fn a_set_stop_flag_drops_the_batch() {
        let evaluator = Evaluator::new(&spec(10)).unwrap();
        let stop = AtomicBool::new(true);
        assert_eq!(evaluator.run_batch_unless(0..10, &stop, &AtomicU64::new(0)), None);
        let counted = AtomicU64::new(0);
        let records = evaluator.run_batch_unless(0..10, &AtomicBool::new(false), &counted).unwrap();
        assert_eq!((records.len(), counted.load(Ordering::Relaxed)), (20, 10));
        let mut acc = evaluator.empty_accumulators();
        let mut called = false;
        let flow = evaluator.run_from(0, &mut acc, &stop, |_| {
            called = true;
            ControlFlow::Continue(())
        });
        assert!(flow.is_break() && !called);
        assert_eq!(acc[&Method::M2].episodes, 0);
    }

    #[test]
    fn a_stopped_batch_keeps_the_episodes_that_finished() {
        // Enough games that the stop lands well inside the batch, however the threads run.
        const GAMES: u64 = 4 * BATCH_EPISODES;
        let evaluator = Evaluator::new(&spec(GAMES)).unwrap();
        let whole = evaluator.run_batch(0..GAMES);
        let stop = AtomicBool::new(true);
        assert!(evaluator.run_batch_finished(0..GAMES, &stop, &AtomicU64::new(0)).is_empty());
        // Stopped from another thread part of the way through: what finished is kept whole.
        let stop = AtomicBool::new(false);
        let counted = AtomicU64::new(0);
        let finished = std::thread::scope(|scope| {
            scope.spawn(|| {
                while counted.load(Ordering::Relaxed) < 8 {
                    std::hint::spin_loop();
                }
                stop.store(true, Ordering::Relaxed);
            });
            evaluator.run_batch_finished(0..GAMES, &stop, &counted)
        });
        assert_eq!(finished.len() as u64, 2 * counted.load(Ordering::Relaxed));
        // The stop landed mid-batch: some games were never played, and some were kept.
        assert!(finished.len() >= 16 && finished.len() < whole.len(), "{} of {}", finished.len(), whole.len());
        for pair in finished.chunks(2) {
            assert_eq!(pair[0].index, pair[1].index);
            let at = whole.iter().position(|r| r.index == pair[0].index).unwrap();
            let strip = |r: &EpisodeRecord| (r.index, r.method, r.outcome, r.stages, r.final_time);
            assert_eq!((strip(&pair[0]), strip(&pair[1])), (strip(&whole[at]), strip(&whole[at + 1])));
        }
    }

    #[test]
    fn replay_matches_the_batch_record() {
        let evaluator = Evaluator::new(&spec(8)).unwrap();
        let records = evaluator.run_batch(0..8);
        for r in records {
            let replay = evaluator.play(r.method, r.index, true);
            assert_eq!((replay.outcome, replay.stages, replay.final_time), (r.outcome, r.stages, r.final_time));
            assert!(r.decision_ns > 0 || r.stages == 0);
        }
    }

    #[test]
    fn target_domination_is_counted_from_the_initial_conditions() {
        let evaluator = Evaluator::new(&spec(300)).unwrap();
        let by_hand = (0..300)
            .filter(|&i| {
                let init = evaluator.initial_conditions(i);
                let d = |p: &[f64; 2]| (p[0] - init.target[0]).hypot(p[1] - init.target[1]);
                init.pursuers.iter().any(|p| d(p) / 1.0 <= d(&init.evader) / 0.9)
            })
            .count() as u64;
        let rate = evaluator.target_dominated();
        assert_eq!(rate.count, by_hand);
        assert!(by_hand > 0 && by_hand < 300, "{by_hand}");
        assert_eq!(evaluator.count_target_dominated(0..100) + evaluator.count_target_dominated(100..300), by_hand);
    }

    #[test]
    fn checks_methods_and_episodes() {
        assert_eq!(Evaluator::new(&EvaluationSpec { methods: vec![], ..spec(1) }).unwrap_err().field, "methods");
        assert_eq!(Evaluator::new(&spec(0)).unwrap_err().field, "episodes");
        let m1 = EvaluationSpec { methods: vec![Method::M1], ..spec(1) };
        assert_eq!(Evaluator::new(&m1).unwrap_err().field, "weights");
        let nan = EvaluationSpec { weights: Some(QWeights([f64::NAN, 0.0, 0.0, 0.0]).into()), ..m1.clone() };
        assert_eq!(Evaluator::new(&nan).unwrap_err().field, "weights");
        assert!(Evaluator::new(&EvaluationSpec { weights: Some(QWeights([1.0; 4]).into()), ..m1 }).is_ok());
        let dup = Evaluator::new(&EvaluationSpec { methods: vec![Method::M2, Method::M2], ..spec(1) }).unwrap();
        assert_eq!(dup.methods(), &[Method::M2]);
    }
}
