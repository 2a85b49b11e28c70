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

/// The field a refusal of `spec` must name, worked out from the documented bounds (README,
/// `engine::params`): each field in its own range, then `dt` within `max_time`, then the stage
/// cap on `max_time / dt`. None for a spec that builds.
fn field_at_fault(spec: &GameSpec) -> Option<&'static str> {
    use pegq::engine::params::{
        default_max_time, Bounds, LENGTH_BOUNDS, MAX_PURSUERS, MAX_STAGES, SPEED_BOUNDS, TIME_BOUNDS,
    };
    let out = |v: f64, b: Bounds| !(b.min..=b.max).contains(&v);
    if spec.pursuers == 0 || spec.pursuers > MAX_PURSUERS {
        return Some("pursuers");
    }
    match &spec.pursuer_speeds {
        Some(s) if s.len() != spec.pursuers || s.iter().any(|&v| out(v, SPEED_BOUNDS)) => {
            return Some("pursuer_speeds")
        }
        None if out(spec.pursuer_speed, SPEED_BOUNDS) => return Some("pursuer_speed"),
        _ => {}
    }
    let each = [
        ("evader_speed", spec.evader_speed, SPEED_BOUNDS),
        ("grid", spec.grid, LENGTH_BOUNDS),
        ("dt", spec.dt, TIME_BOUNDS),
        ("capture_radius", spec.capture_radius, LENGTH_BOUNDS),
        ("target_radius", spec.target_radius, LENGTH_BOUNDS),
    ];
    if let Some((field, _, _)) = each.iter().find(|(_, v, b)| out(*v, *b)) {
        return Some(field);
    }
    let max_time = spec.max_time.unwrap_or_else(|| default_max_time(spec.grid, spec.evader_speed));
    if out(max_time, TIME_BOUNDS) {
        return Some("max_time");
    }
    if spec.dt > max_time {
        return Some("dt");
    }
    ((max_time / spec.dt).ceil() > MAX_STAGES as f64).then_some("max_time")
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
                // Refused, naming the field at fault: the first one the documented bounds and
                // relations find wrong, in the order the fields are listed.
                prop_assert_eq!(Some(e.field.as_ref()), field_at_fault(&spec), "{:?}: {}", spec, e);
                prop_assert!(!e.message.is_empty());
                return Ok(());
            }
        };
        prop_assert_eq!(field_at_fault(&spec), None, "{:?} builds", spec);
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
