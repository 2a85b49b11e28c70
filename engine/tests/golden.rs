//! Golden values: outcome counts pinned for fixed seeds and sizes, in both of the paper's
//! tables, for every method, linear and network M-1. Every other bit-identical check compares
//! the server with the command line of the same build, which a change that shifts every
//! result passes; this one fails on it. Change a number here only with a note in the commit
//! saying why the games changed.

use std::ops::ControlFlow;

use pegq_engine::evaluation::{EvaluationSpec, Evaluator};
use pegq_engine::params::GameSpec;
use pegq_engine::policy::Method;
use pegq_engine::pursuit::PursuitPolicy;
use pegq_engine::q::QModel;
use pegq_engine::training::{train, QFamily, TrainingSpec};

/// Captured games of 2000 (seed 0) per method: M-1 linear, M-1 network, M-2, M-3, seek.
fn captured(game: GameSpec) -> [u64; 5] {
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
            episodes: 2000,
            seed: 0,
            pursuit: PursuitPolicy::Relay,
            weights,
            initial_conditions: None,
        };
        Evaluator::new(&spec).unwrap().run(|_| ControlFlow::Continue(())).methods
    };
    let m1_linear = play(vec![Method::M1], Some(linear.w.into()))[&Method::M1].captured.count;
    let m1_network = play(vec![Method::M1], network.q)[&Method::M1].captured.count;
    let others = play(vec![Method::M2, Method::M3, Method::Seek], None);
    [
        m1_linear,
        m1_network,
        others[&Method::M2].captured.count,
        others[&Method::M3].captured.count,
        others[&Method::Seek].captured.count,
    ]
}

#[test]
fn table_one_outcomes_are_pinned() {
    assert_eq!(captured(GameSpec::paper_table1()), [1087, 1086, 1074, 1076, 1075]);
}

#[test]
fn table_two_outcomes_are_pinned() {
    assert_eq!(captured(GameSpec::paper_table2()), [21, 159, 258, 131, 132]);
}
