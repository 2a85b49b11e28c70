//! Extreme parameter values: every spec is either refused with a named field, or it plays and
//! trains to finite numbers only. No NaN or infinity reaches a report.

use std::ops::ControlFlow;

use pegq::engine::evaluation::{EvaluationSpec, Evaluator};
use pegq::engine::params::{Arena, CaptureCheck, GameSpec};
use pegq::engine::policy::Method;
use pegq::engine::pursuit::PursuitPolicy;
use pegq::engine::q::QWeights;
use pegq::engine::training::{train, TrainingError, TrainingSpec};
use proptest::prelude::*;

/// Cases that got past validation and were played (the test checks it is most of them).
static PLAYED: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

fn extreme() -> impl Strategy<Value = f64> {
    prop_oneof![
        12 => (-3.0f64..3.0).prop_map(|e| 10f64.powf(e)),
        1 => Just(0.0),
        1 => Just(-1.0),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(1e308),
        1 => Just(1e-308),
        1 => Just(1e6),
        1 => Just(1e-6),
        1 => Just(1e9),
    ]
}

fn game() -> impl Strategy<Value = GameSpec> {
    (
        1usize..6,
        extreme(),
        extreme(),
        (-3.0f64..3.0).prop_map(|e| 10f64.powf(e)),
        (-2.0f64..0.0).prop_map(|e| 10f64.powf(e)),
        extreme(),
        extreme(),
        prop::option::of(extreme()),
        prop::bool::ANY,
        prop::bool::ANY,
    )
        .prop_map(
            |(
                pursuers,
                pursuer_speed,
                evader_speed,
                grid,
                dt,
                capture_radius,
                target_radius,
                max_time,
                sampled,
                walled,
            )| {
                GameSpec {
                    pursuers,
                    pursuer_speed,
                    pursuer_speeds: None,
                    evader_speed,
                    grid,
                    dt,
                    capture_radius,
                    target_radius,
                    max_time,
                    capture_check: if sampled { CaptureCheck::Sampled } else { CaptureCheck::Continuous },
                    arena: if walled { Arena::Walled } else { Arena::Open },
                }
            },
        )
}

fn assert_finite(json: &serde_json::Value, what: &str) {
    match json {
        serde_json::Value::Number(n) => assert!(n.as_f64().is_some_and(f64::is_finite), "{what}: {json}"),
        serde_json::Value::Array(items) => items.iter().for_each(|v| assert_finite(v, what)),
        serde_json::Value::Object(map) => {
            for (k, v) in map {
                assert!(!v.is_null() || k == "mean_time_to_target", "{what}: {k} is null");
                assert_finite(v, what);
            }
        }
        _ => {}
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2048, ..ProptestConfig::default() })]

    fn games_are_refused_or_play_to_finite_statistics(spec in game(), w in prop::array::uniform4(-1e6f64..1e6)) {
        let built = match spec.build() {
            Ok(built) => built,
            Err(e) => {
                // Refused, naming the field at fault.
                prop_assert!(pegq::domain::game::GAME_FIELDS.contains(&e.field.as_ref()), "{spec:?}: {e}");
                prop_assert!(!e.message.is_empty());
                return Ok(());
            }
        };
        prop_assume!(built.max_stages() <= 20_000);
        let evaluation = EvaluationSpec {
            game: spec.clone(),
            methods: vec![Method::M1, Method::M2, Method::M3, Method::Seek],
            episodes: 1,
            seed: 1,
            pursuit: PursuitPolicy::RelayIntercept,
            weights: Some(QWeights(w).into()),
            initial_conditions: None,
        };
        PLAYED.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let report = Evaluator::new(&evaluation).unwrap().run(|_| ControlFlow::Continue(()));
        assert_finite(&serde_json::to_value(&report.methods).unwrap(), "statistics");
        assert_finite(&serde_json::to_value(&report.target_dominated).unwrap(), "target_dominated");
        let training = TrainingSpec { game: spec.clone(), episodes: 2, ..TrainingSpec::paper() };
        // A game that plays also trains: to finite weights and logs, or it says it diverged.
        match train(&training, |_| {}) {
            Ok(result) => {
                prop_assert!(result.w.0.iter().all(|v| v.is_finite()), "{:?}", result.w);
                assert_finite(&serde_json::to_value(&result.log).unwrap(), "training log");
            }
            Err(TrainingError::Diverged(d)) => prop_assert!(d.episode < 2, "{d}"),
            Err(e) => prop_assert!(false, "a game that plays must train: {spec:?}: {e}"),
        }
    }
}

#[test]
fn extreme_games_are_refused_or_play_to_finite_numbers() {
    games_are_refused_or_play_to_finite_statistics();
    let played = PLAYED.load(std::sync::atomic::Ordering::Relaxed);
    assert!(played >= 120, "only {played} of the generated games passed validation");
}
