//! M-1 end to end: trained weights drive legal, finite games for any number of pursuers.

use std::ops::ControlFlow;

use pegq::engine::evaluation::{EvaluationSpec, Evaluator};
use pegq::engine::params::GameSpec;
use pegq::engine::policy::Method;
use pegq::engine::pursuit::PursuitPolicy;
use pegq::engine::training::{train, TrainingSpec};

#[test]
fn trained_weights_play_legal_finite_games_for_1_to_10_pursuers() {
    let trained = train(&TrainingSpec { episodes: 300, seed: 2, ..TrainingSpec::paper() }, |_| {}).unwrap();
    assert!(trained.w.0.iter().all(|w| w.is_finite()));
    for pursuers in 1..=10 {
        let spec = EvaluationSpec {
            game: GameSpec { pursuers, grid: 10.0, ..GameSpec::paper_training() },
            methods: vec![Method::M1],
            episodes: 8,
            seed: 100 + pursuers as u64,
            pursuit: PursuitPolicy::Relay,
            weights: Some(trained.w.into()),
            initial_conditions: None,
        };
        let evaluator = Evaluator::new(&spec).unwrap();
        let report = evaluator.run(|_| ControlFlow::Continue(()));
        let stats = &report.methods[&Method::M1];
        assert_eq!(stats.captured.count + stats.reached.count + stats.timeout.count, 8);
        for index in 0..8 {
            let episode = evaluator.play(Method::M1, index, true);
            let t = episode.trajectory.unwrap();
            assert!(episode.stages <= evaluator.game().max_stages());
            assert_eq!(t.evader.len(), episode.stages as usize + 1);
            assert!(t.actions.iter().all(|&a| a < 4), "M-1 plays one of e1..e4");
            for frame in t.pursuers.iter() {
                assert_eq!(frame.len(), pursuers);
                assert!(frame.iter().flatten().all(|c| c.is_finite()));
            }
            // The evader moves at full speed every stage but the last, which ends where the
            // capture or arrival happened.
            let steps = t.evader.len() - 1;
            for (k, w) in t.evader.windows(2).enumerate() {
                let step = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
                if k + 1 < steps || episode.outcome == pegq::engine::dynamics::Outcome::Timeout {
                    assert!((step - 0.01).abs() < 1e-12, "the evader moves at full speed every stage");
                } else {
                    assert!(step <= 0.01 + 1e-12);
                }
            }
        }
    }
}

#[test]
fn m1_shares_the_episodes_of_the_other_methods() {
    let trained = train(&TrainingSpec { episodes: 50, seed: 4, ..TrainingSpec::paper() }, |_| {}).unwrap();
    let spec = EvaluationSpec {
        game: GameSpec { grid: 3.0, ..GameSpec::paper_table2() },
        methods: vec![Method::M1, Method::M2, Method::M3],
        episodes: 20,
        seed: 8,
        pursuit: PursuitPolicy::Relay,
        weights: Some(trained.w.into()),
        initial_conditions: None,
    };
    let evaluator = Evaluator::new(&spec).unwrap();
    let records = evaluator.run_batch(0..20);
    assert_eq!(records.len(), 60);
    for chunk in records.chunks(3) {
        assert!(chunk.iter().all(|r| r.index == chunk[0].index));
        assert_eq!(chunk.iter().map(|r| r.method).collect::<Vec<_>>(), vec![Method::M1, Method::M2, Method::M3]);
    }
}
