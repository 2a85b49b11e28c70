//! Golden values: every outcome's count pinned for fixed seeds and sizes, in both of the paper's
//! tables, for every method, linear and network M-1, under relay pursuit and under
//! `relay_intercept`. Every other bit-identical check compares the server with the command line
//! of the same build, which a change that shifts every result passes; this one fails on it.
//! Change a number here only with a note in the commit saying why the games changed.

use std::ops::ControlFlow;

use pegq_engine::dynamics::Outcome;
use pegq_engine::evaluation::{EvaluationSpec, Evaluator};
use pegq_engine::params::GameSpec;
use pegq_engine::policy::Method;
use pegq_engine::pursuit::PursuitPolicy;
use pegq_engine::q::QModel;
use pegq_engine::stats::MethodStats;
use pegq_engine::training::{train, QFamily, TrainingSpec};

/// Games per evaluation.
const GAMES: u64 = 2000;

/// (captured, reached, timeout) of 2000 games (seed 0).
type Counts = [u64; 3];

fn counts(stats: &MethodStats) -> Counts {
    [stats.captured.count, stats.reached.count, stats.timeout.count]
}

/// The outcomes per method: M-1 linear, M-1 network, M-2, M-3, seek.
fn outcomes(game: GameSpec, pursuit: PursuitPolicy) -> [Counts; 5] {
    let linear = train(&TrainingSpec { seed: 0, ..TrainingSpec::paper() }, |_| {}).unwrap();
    let network = TrainingSpec {
        q: QFamily::Mlp,
        alpha: 0.001,
        alpha_decay: 1.0,
        episodes: 200,
        max_episodes: Some(200),
        ..TrainingSpec::paper()
    };
    let network = train(&network, |_| {}).unwrap();
    let play = |methods: Vec<Method>, weights: Option<QModel>| {
        let spec = EvaluationSpec {
            game: game.clone(),
            methods,
            episodes: GAMES,
            seed: 0,
            pursuit,
            weights,
            initial_conditions: None,
        };
        Evaluator::new(&spec).unwrap().run(|_| ControlFlow::Continue(())).methods
    };
    let m1_linear = play(vec![Method::M1], Some(linear.w.into()));
    let m1_network = play(vec![Method::M1], network.q);
    let others = play(vec![Method::M2, Method::M3, Method::Seek], None);
    let found = [
        counts(&m1_linear[&Method::M1]),
        counts(&m1_network[&Method::M1]),
        counts(&others[&Method::M2]),
        counts(&others[&Method::M3]),
        counts(&others[&Method::Seek]),
    ];
    for c in found {
        assert_eq!(c.iter().sum::<u64>(), GAMES, "every game ends in one of {:?}", Outcome::ALL);
    }
    found
}

#[test]
fn table_one_outcomes_are_pinned() {
    assert_eq!(outcomes(GameSpec::paper_table1(), PursuitPolicy::Relay), TABLE_ONE_RELAY);
}

#[test]
fn table_two_outcomes_are_pinned() {
    assert_eq!(outcomes(GameSpec::paper_table2(), PursuitPolicy::Relay), TABLE_TWO_RELAY);
}

#[test]
fn table_one_outcomes_under_relay_intercept_are_pinned() {
    assert_eq!(outcomes(GameSpec::paper_table1(), PursuitPolicy::RelayIntercept), TABLE_ONE_RELAY_INTERCEPT);
}

#[test]
fn table_two_outcomes_under_relay_intercept_are_pinned() {
    assert_eq!(outcomes(GameSpec::paper_table2(), PursuitPolicy::RelayIntercept), TABLE_TWO_RELAY_INTERCEPT);
}

// The captured counts under relay pursuit are those pinned since the golden values began; the
// rest were added from the same build (4d815d2), every game accounted for.
const TABLE_ONE_RELAY: [Counts; 5] = [[1087, 913, 0], [1086, 914, 0], [1074, 926, 0], [1076, 924, 0], [1075, 925, 0]];
const TABLE_TWO_RELAY: [Counts; 5] = [[21, 1606, 373], [159, 1841, 0], [258, 1742, 0], [131, 1869, 0], [132, 1868, 0]];
const TABLE_ONE_RELAY_INTERCEPT: [Counts; 5] =
    [[1721, 279, 0], [1720, 280, 0], [1714, 286, 0], [1720, 280, 0], [1720, 280, 0]];
const TABLE_TWO_RELAY_INTERCEPT: [Counts; 5] =
    [[947, 595, 458], [1499, 501, 0], [1397, 603, 0], [1591, 409, 0], [1591, 409, 0]];
