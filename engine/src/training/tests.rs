use std::ops::ControlFlow;

use super::*;
use crate::params::WEIGHT_LIMIT;

fn small(episodes: u64, seed: u64) -> TrainingSpec {
    TrainingSpec { episodes, seed, ..TrainingSpec::paper() }
}

#[test]
fn reward_signs() {
    assert_eq!(terminal_reward(Some(Outcome::Reached)), 1.0);
    assert_eq!(terminal_reward(Some(Outcome::Captured)), -1.0);
    assert_eq!(terminal_reward(Some(Outcome::Timeout)), 0.0);
    assert_eq!(terminal_reward(None), 0.0);
    // Heading toward the target and gaining safety are rewarded.
    assert!(reward(1.0, 0.6, 0.5, None) > reward(-1.0, 0.6, 0.5, None));
    assert!((reward(0.0, 0.6, 0.5, None) - 0.1).abs() < 1e-12);
    assert!(reward(0.0, 0.4, 0.5, None) < 0.0);
    assert_eq!(reward(0.5, 0.5, 0.5, Some(Outcome::Captured)), -0.5);
}

#[test]
fn training_is_reproducible_and_seed_dependent() {
    let a = train(&small(60, 3), |_| {}).unwrap();
    let b = train(&small(60, 3), |_| {}).unwrap();
    assert_eq!(a, b);
    let c = train(&small(60, 4), |_| {}).unwrap();
    assert_ne!(a.w, c.w);
    assert!(a.w.0.iter().all(|v| v.is_finite()));
    assert_eq!(a.log.len() as u64, a.episodes);
    assert!(a.episodes >= 60 && a.episodes <= 120);
}

#[test]
fn resuming_at_an_episode_boundary_is_exact() {
    let spec = small(40, 9);
    let whole = train(&spec, |_| {}).unwrap();
    let mut first = Trainer::new(&spec).unwrap();
    for _ in 0..17 {
        first.train_episode().unwrap();
    }
    let saved = serde_json::to_string(first.state()).unwrap();
    let mut second = Trainer::resume(&spec, serde_json::from_str(&saved).unwrap()).unwrap();
    let _ = second.run(|_, _| ControlFlow::Continue(())).unwrap();
    assert_eq!(second.state().weights, whole.w.0);
    assert_eq!(second.state().episodes_done, whole.episodes);
}

#[test]
fn stops_at_the_cap_when_it_cannot_converge() {
    // tol = 0 with a learning rate that never decays: |delta w| stays positive.
    let spec = TrainingSpec { tol: 0.0, alpha_decay: 1.0, max_episodes: Some(12), ..small(10, 1) };
    let r = train(&spec, |_| {}).unwrap();
    assert_eq!(r.episodes, 12);
    assert!(!r.converged);
    // A generous tolerance converges as soon as the configured episodes are done.
    let r = train(&TrainingSpec { tol: TOL_LIMIT, ..small(10, 1) }, |_| {}).unwrap();
    assert_eq!(r.episodes, 10);
    assert!(r.converged);
}

#[test]
fn exploration_falls_linearly_to_its_final_value() {
    let t = Trainer::new(&small(11, 0)).unwrap();
    assert_eq!(t.beta(0), 0.9);
    assert!((t.beta(5) - 0.455).abs() < 1e-12);
    assert!((t.beta(10) - 0.01).abs() < 1e-12);
    assert_eq!(t.beta(50), 0.01);
}

#[test]
fn initial_weights_are_in_the_open_unit_interval() {
    for seed in 0..50 {
        let t = Trainer::new(&small(1, seed)).unwrap();
        assert!(t.state().weights.iter().all(|&w| w > 0.0 && w < 1.0));
    }
}

#[test]
fn bad_parameters_name_their_field() {
    let cases = [
        (TrainingSpec { gamma: 1.5, ..TrainingSpec::paper() }, "gamma"),
        (TrainingSpec { alpha: -0.1, ..TrainingSpec::paper() }, "alpha"),
        (TrainingSpec { alpha_decay: f64::NAN, ..TrainingSpec::paper() }, "alpha_decay"),
        (TrainingSpec { beta: 2.0, ..TrainingSpec::paper() }, "beta"),
        (TrainingSpec { beta_final: 0.95, ..TrainingSpec::paper() }, "beta_final"),
        (TrainingSpec { tol: -1.0, ..TrainingSpec::paper() }, "tol"),
        (TrainingSpec { episodes: 0, ..TrainingSpec::paper() }, "episodes"),
        (TrainingSpec { max_episodes: Some(10), ..TrainingSpec::paper() }, "max_episodes"),
        (TrainingSpec { game: GameSpec { dt: 0.0, ..GameSpec::paper_training() }, ..TrainingSpec::paper() }, "dt"),
    ];
    for (spec, field) in cases {
        assert_eq!(Trainer::new(&spec).unwrap_err().field, field);
    }
}

fn mlp(episodes: u64, seed: u64) -> TrainingSpec {
    TrainingSpec { q: QFamily::Mlp, hidden: Some(vec![8, 8]), alpha: 0.01, alpha_decay: 0.99, ..small(episodes, seed) }
}

#[test]
fn a_network_trains_reproducibly_and_resumes_exactly() {
    let spec = mlp(12, 2);
    let a = train(&spec, |_| {}).unwrap();
    let b = train(&spec, |_| {}).unwrap();
    assert_eq!(a, b);
    let model = a.q.as_ref().expect("a network's result carries its model");
    assert!(matches!(model.q, crate::q::QFunction::Mlp(_)));
    assert!(a.log.iter().all(|e| e.weights.is_none() && e.loss.is_some_and(f64::is_finite)));
    assert!(a.log[0].delta_w > 0.0, "the first episode moves the parameters");
    assert_ne!(train(&mlp(12, 3), |_| {}).unwrap().q, a.q);
    // Stopped after 5 episodes, saved as JSON and resumed: the same network at the end.
    let mut first = Trainer::new(&spec).unwrap();
    for _ in 0..5 {
        first.train_episode().unwrap();
    }
    let saved = serde_json::to_string(first.state()).unwrap();
    let mut second = Trainer::resume(&spec, serde_json::from_str(&saved).unwrap()).unwrap();
    let _ = second.run(|_, _| ControlFlow::Continue(())).unwrap();
    assert_eq!(second.model(), a.q.as_ref());
    // The model round-trips through its stored form.
    let stored = serde_json::to_value(model).unwrap();
    assert_eq!(stored["kind"], "mlp");
    assert_eq!(stored["layers"].as_array().unwrap().len(), 3);
    assert_eq!(&serde_json::from_value::<crate::q::QModel>(stored).unwrap(), model);
}

#[test]
fn every_option_trains_and_resumes_exactly() {
    let variants = [
        TrainingSpec { optimizer: Optimizer::Adam, ..mlp(6, 1) },
        TrainingSpec { target_sync: 25, loss: Loss::Huber, ..mlp(6, 1) },
        TrainingSpec { replay: Some(Replay { capacity: 200, batch: 8 }), ..mlp(6, 1) },
        TrainingSpec { reward_clip: Some(0.5), input_scaling: InputScaling::Standardize, ..mlp(6, 1) },
        TrainingSpec { pursuers_in_env: true, ..mlp(6, 1) },
        TrainingSpec { pursuers_in_env: true, optimizer: Optimizer::Adam, ..small(6, 1) },
    ];
    let plain = train(&mlp(6, 1), |_| {}).unwrap();
    for spec in variants {
        let whole = train(&spec, |_| {}).unwrap();
        assert!(whole.log.iter().all(|e| e.delta_w.is_finite() && e.loss.is_some_and(f64::is_finite)), "{spec:?}");
        assert_ne!(whole.q, plain.q, "{spec:?} changed nothing");
        let mut first = Trainer::new(&spec).unwrap();
        for _ in 0..3 {
            first.train_episode().unwrap();
        }
        let saved = serde_json::to_string(first.state()).unwrap();
        let mut second = Trainer::resume(&spec, serde_json::from_str(&saved).unwrap()).unwrap();
        let _ = second.run(|_, _| ControlFlow::Continue(())).unwrap();
        assert_eq!(second.model(), whole.q.as_ref(), "{spec:?}");
        assert_eq!(second.state(), &Trainer::resume(&spec, second.state().clone()).unwrap().state().clone());
    }
}

#[test]
fn bad_learner_options_name_their_field() {
    let cases = [
        (TrainingSpec { hidden: Some(vec![8]), ..small(5, 0) }, "hidden"),
        (TrainingSpec { hidden: Some(vec![]), ..mlp(5, 0) }, "hidden"),
        (TrainingSpec { hidden: Some(vec![300]), ..mlp(5, 0) }, "hidden"),
        (TrainingSpec { activation: Some(crate::q::Activation::Relu), ..small(5, 0) }, "activation"),
        (TrainingSpec { replay: Some(Replay { capacity: 0, batch: 1 }), ..mlp(5, 0) }, "replay"),
        (TrainingSpec { replay: Some(Replay { capacity: 10, batch: 11 }), ..mlp(5, 0) }, "replay"),
        (TrainingSpec { reward_clip: Some(-1.0), ..mlp(5, 0) }, "reward_clip"),
        (TrainingSpec { reward_clip: Some(f64::NAN), ..mlp(5, 0) }, "reward_clip"),
        (TrainingSpec { target_sync: u64::MAX, ..mlp(5, 0) }, "target_sync"),
    ];
    for (spec, field) in cases {
        assert_eq!(spec.checked().unwrap_err().field, field, "{spec:?}");
    }
    // A network's resolved spec names its layers and activation.
    let checked = TrainingSpec { q: QFamily::Mlp, ..small(5, 0) }.checked().unwrap();
    let resolved = checked.spec();
    assert_eq!((resolved.hidden.clone(), resolved.activation), (Some(vec![32, 32]), Some(crate::q::Activation::Relu)));
    let shape = QShape::Mlp { hidden: vec![32, 32], activation: crate::q::Activation::Relu };
    assert_eq!((checked.shape(), checked.max_episodes()), (&shape, 10));
    // The paper's spec is stored without any of the options.
    let json = serde_json::to_value(TrainingSpec::paper()).unwrap();
    for option in [
        "q",
        "hidden",
        "activation",
        "optimizer",
        "target_sync",
        "replay",
        "loss",
        "reward_clip",
        "input_scaling",
        "pursuers_in_env",
    ] {
        assert!(json.get(option).is_none(), "{option} stored at its default");
    }
}

#[test]
fn the_episode_where_the_step_size_vanished_is_recorded() {
    // The paper's alpha 0.1 decays by 0.9 per episode: 0.1 * 0.9^109 >= 1e-6 > 0.1 * 0.9^110.
    let r = train(&small(300, 2), |_| {}).unwrap();
    assert!(0.1 * 0.9f64.powi(109) >= STEP_SIZE_FLOOR && 0.1 * 0.9f64.powi(110) < STEP_SIZE_FLOOR);
    assert_eq!(r.step_size_vanished_at, Some(110));
    // A run too short to get there, and a rate that never decays, have none.
    assert_eq!(train(&small(50, 2), |_| {}).unwrap().step_size_vanished_at, None);
    let steady = TrainingSpec { alpha_decay: 1.0, max_episodes: Some(300), ..small(300, 2) };
    assert_eq!(train(&steady, |_| {}).unwrap().step_size_vanished_at, None);
}

/// The diverging linear run: a unit learning rate that never decays, no discount, and
/// long episodes in a large arena with a coarse step.
fn diverging_linear() -> TrainingSpec {
    TrainingSpec {
        alpha: 1.0,
        alpha_decay: 1.0,
        gamma: 1.0,
        max_episodes: Some(50),
        game: GameSpec { grid: 1000.0, dt: 1.0, ..GameSpec::paper_training() },
        ..small(50, 0)
    }
}

fn diverging_mlp() -> TrainingSpec {
    TrainingSpec {
        q: QFamily::Mlp,
        hidden: Some(vec![64, 64]),
        alpha: 1.0,
        alpha_decay: 1.0,
        gamma: 1.0,
        max_episodes: Some(50),
        ..small(50, 3)
    }
}

#[test]
fn a_diverging_run_stops_at_the_episode_with_the_last_finite_state() {
    for spec in [diverging_linear(), diverging_mlp()] {
        let mut logged = Vec::new();
        let TrainingError::Diverged(diverged) = train(&spec, |log| logged.push(log.clone())).unwrap_err() else {
            panic!("{spec:?} must diverge");
        };
        assert_eq!(logged.len() as u64, diverged.episode, "every episode before the divergent one was logged");
        assert!(diverged.to_string().starts_with(&format!("diverged at episode {}: ", diverged.episode)));
        assert!(logged.iter().all(|e| e.delta_w.is_finite()
            && e.episode_return.is_finite()
            && e.loss.is_none_or(f64::is_finite)
            && e.weights.is_none_or(|w| w.iter().all(|x| x.abs() <= WEIGHT_LIMIT))));
        // The trainer stands as after its last finished episode, and says so again.
        let mut trainer = Trainer::new(&spec).unwrap();
        for _ in 0..diverged.episode {
            trainer.train_episode().unwrap();
        }
        let before = trainer.state().clone();
        assert_eq!(trainer.train_episode().unwrap_err(), EpisodeCut::Diverged(diverged.clone()));
        assert_eq!(trainer.state(), &before, "nothing of the diverged episode is kept");
        let numbers = before.learner.as_ref().map_or(before.weights.to_vec(), |l| l.online.clone());
        assert!(numbers.iter().all(|x| x.abs() <= WEIGHT_LIMIT));
        assert_eq!(trainer.train_episode().unwrap_err(), EpisodeCut::Diverged(diverged));
    }
}

/// Train `spec` with the stop flag raised from another thread after `delay`: whatever stage
/// the flag lands in, the cut episode leaves nothing behind, and the run continued without
/// the flag ends bit-identical to one never stopped.
fn stopped_and_continued(spec: &TrainingSpec, delay: std::time::Duration) -> (bool, Trainer) {
    use std::sync::atomic::{AtomicBool, Ordering};
    let mut trainer = Trainer::new(spec).unwrap();
    trainer.train_episode().unwrap();
    let stop = AtomicBool::new(false);
    let cut = std::thread::scope(|scope| {
        scope.spawn(|| {
            std::thread::sleep(delay);
            stop.store(true, Ordering::Relaxed);
        });
        crate::interrupt::watched(&stop, || loop {
            let before = trainer.state().clone();
            let model = trainer.model().cloned();
            match trainer.train_episode() {
                Ok(_) if trainer.is_done() => break false,
                Ok(_) => {}
                Err(cut) => {
                    assert_eq!(cut, EpisodeCut::Stopped);
                    assert_eq!(trainer.state(), &before, "a cut episode is rolled back");
                    assert_eq!(trainer.model().cloned(), model, "and so is the learner's model");
                    break true;
                }
            }
        })
    });
    let _ = trainer.run(|_, _| ControlFlow::Continue(())).unwrap();
    (cut, trainer)
}

#[test]
fn a_stop_inside_an_episode_rolls_it_back_exactly() {
    let long = GameSpec { grid: 30.0, ..GameSpec::paper_training() };
    let variants = [
        TrainingSpec { game: long.clone(), ..small(4, 5) },
        TrainingSpec { game: long.clone(), optimizer: Optimizer::Adam, target_sync: 7, ..mlp(4, 5) },
        // A ring smaller than an episode: slots pushed and overwritten in the cut episode.
        TrainingSpec { game: long.clone(), replay: Some(Replay { capacity: 16, batch: 4 }), ..mlp(4, 5) },
        TrainingSpec { game: long, input_scaling: InputScaling::Standardize, ..mlp(4, 5) },
    ];
    for spec in variants {
        let whole = train(&spec, |_| {}).unwrap();
        let mut cuts = 0;
        for delay_ms in [0, 2, 7] {
            let (cut, trainer) = stopped_and_continued(&spec, std::time::Duration::from_millis(delay_ms));
            cuts += usize::from(cut);
            assert_eq!(trainer.state().weights, whole.w.0, "{spec:?}");
            assert_eq!(trainer.model(), whole.q.as_ref(), "{spec:?}");
            assert_eq!(trainer.state().episodes_done, whole.episodes);
        }
        assert!(cuts > 0, "the flag cut no episode of {spec:?}");
    }
}

#[test]
fn a_stopped_flag_before_the_episode_cuts_it_at_once() {
    use std::sync::atomic::AtomicBool;
    let mut trainer = Trainer::new(&mlp(3, 1)).unwrap();
    let before = trainer.state().clone();
    let stop = AtomicBool::new(true);
    assert_eq!(crate::interrupt::watched(&stop, || trainer.train_episode()).unwrap_err(), EpisodeCut::Stopped);
    assert_eq!(trainer.state(), &before);
    let cut = crate::interrupt::watched(&stop, || train(&mlp(3, 1), |_| {}));
    assert_eq!(cut.unwrap_err(), TrainingError::Stopped);
}

#[test]
fn a_training_episode_costs_what_its_learner_computes() {
    let work = |spec: TrainingSpec| spec.checked().unwrap().episode_work();
    assert_eq!(work(small(10, 0)), 1, "the paper's learner: one game an episode");
    assert_eq!(QShape::Mlp { hidden: vec![32, 32], activation: crate::q::Activation::Relu }.parameters(), 1249);
    // The default [32, 32] network: about 6 times the paper's stage (docs/performance.md).
    assert_eq!(work(TrainingSpec { q: QFamily::Mlp, ..small(10, 0) }), 6);
    let huge = TrainingSpec {
        q: QFamily::Mlp,
        hidden: Some(vec![256; 4]),
        replay: Some(Replay { capacity: 1_000_000, batch: 1024 }),
        ..small(10, 0)
    };
    assert!(work(huge) > 100_000, "a large network learning from large batches costs as many games");
}
