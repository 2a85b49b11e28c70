//! An ONNX evader in an evaluation, through the engine's public interface: it plays the same
//! games as the paper's methods, the same for any number of threads, and a network that
//! cannot decide makes its games invalid without touching the other methods' statistics.

#![cfg(feature = "onnx")]

use std::ops::ControlFlow;
use std::sync::Arc;

use pegq_engine::dynamics::Outcome;
use pegq_engine::evaluation::{EpisodeRecord, EvaluationReport, EvaluationSpec, Evaluator};
use pegq_engine::observation::observation_len;
use pegq_engine::params::GameSpec;
use pegq_engine::policy::onnx::{Decode, OnnxModel};
use pegq_engine::policy::onnx_build::{feed_forward, random_network, Dense};
use pegq_engine::policy::{ExternalEvader, Method};
use pegq_engine::pursuit::PursuitPolicy;

fn spec(pursuers: usize, methods: Vec<Method>) -> EvaluationSpec {
    EvaluationSpec {
        game: GameSpec { pursuers, ..GameSpec::paper_table1() },
        methods,
        episodes: 300,
        seed: 11,
        pursuit: PursuitPolicy::Relay,
        weights: None,
        initial_conditions: None,
    }
}

fn evader(bytes: &[u8], decode: Decode) -> Arc<dyn ExternalEvader> {
    Arc::new(OnnxModel::from_bytes(bytes, decode, Some(3)).unwrap())
}

/// Every record and the report, on a pool of `threads`.
fn run(evaluator: &Evaluator, threads: usize) -> (Vec<EpisodeRecord>, EvaluationReport) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let mut records = Vec::new();
    let report = pool.install(|| {
        evaluator.run(|batch| {
            records.extend_from_slice(batch);
            ControlFlow::Continue(())
        })
    });
    (records, report)
}

fn without_timing(records: &[EpisodeRecord]) -> Vec<EpisodeRecord> {
    records.iter().map(|r| EpisodeRecord { decision_ns: 0, ..r.clone() }).collect()
}

#[test]
fn a_network_plays_the_same_games_beside_m2_on_any_number_of_threads() {
    let network = evader(&random_network(&[observation_len(3), 32, 32, 4], 5, true), Decode::Sample);
    let with_policy = Evaluator::with_external(&spec(3, vec![Method::M2, Method::Policy]), Some(network)).unwrap();
    let (one, report) = run(&with_policy, 1);
    let (two, again) = run(&with_policy, 2);
    assert_eq!(without_timing(&one), without_timing(&two));
    assert_eq!(report.methods, again.methods);
    assert_eq!(one.len(), 600);
    let policy = &report.methods[&Method::Policy];
    assert_eq!(policy.episodes, 300);
    assert_eq!(policy.invalid, None, "a finite network decides every stage");
    assert_eq!(policy.captured.count + policy.reached.count + policy.timeout.count, 300);
    // Paired: M-2's games are those it plays alone.
    let (alone, m2_report) = run(&Evaluator::new(&spec(3, vec![Method::M2])).unwrap(), 2);
    let m2: Vec<_> = without_timing(&one).into_iter().filter(|r| r.method == Method::M2).collect();
    assert_eq!(m2, without_timing(&alone));
    assert_eq!(report.methods[&Method::M2], m2_report.methods[&Method::M2]);
}

#[test]
fn a_network_without_decisions_makes_its_games_invalid_and_no_one_elses() {
    let size = observation_len(3);
    let nan = feed_forward(
        Some(size),
        &[Dense { inputs: size, outputs: 4, weights: vec![0.0; size * 4], bias: vec![f32::NAN; 4] }],
    );
    let evaluator =
        Evaluator::with_external(&spec(3, vec![Method::Seek, Method::Policy]), Some(evader(&nan, Decode::Argmax)))
            .unwrap();
    let (records, report) = run(&evaluator, 2);
    let policy = &report.methods[&Method::Policy];
    assert_eq!(policy.invalid.as_ref().map(|r| (r.count, r.rate)), Some((300, 1.0)));
    assert_eq!(policy.captured.count + policy.reached.count + policy.timeout.count, 0);
    assert!(records
        .iter()
        .filter(|r| r.method == Method::Policy)
        .all(|r| r.outcome == Outcome::Invalid && r.stages == 0));
    assert!(report.methods[&Method::Seek].invalid.is_none());
    assert!(serde_json::to_string(&report).unwrap().contains("\"invalid\""));
    assert!(!serde_json::to_string(&report.methods[&Method::Seek]).unwrap().contains("invalid"));
}

#[test]
fn an_evaluation_refuses_a_policy_it_cannot_play() {
    let network = evader(&random_network(&[observation_len(3), 8, 4], 1, true), Decode::Argmax);
    let message = |spec: EvaluationSpec, external: Option<Arc<dyn ExternalEvader>>| {
        let e = Evaluator::with_external(&spec, external).unwrap_err();
        format!("{}: {}", e.field, e.message)
    };
    assert!(message(spec(4, vec![Method::Policy]), Some(network.clone())).contains("3 pursuers, not 4"));
    assert!(message(spec(3, vec![Method::Policy]), None).contains("ONNX"));
    assert!(message(spec(3, vec![Method::M2]), Some(network)).contains("method policy is not among the methods"));
}
