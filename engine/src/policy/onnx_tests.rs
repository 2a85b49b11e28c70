//! ONNX models built here with the runtime's own protobuf types (no Python, no files), checked
//! against the contract and played.

use prost::Message;
use tract_onnx::pb::ModelProto;

use super::*;
use crate::params::GameSpec;
use crate::policy::onnx_build::{feed_forward, feed_forward_with_input, random_network, value_info, Dense};
use crate::rng::{stream, Stream};

/// The bytes of `layers` over `input` (possibly outside the contract).
fn model(input: tract_onnx::pb::ValueInfoProto, layers: &[Dense]) -> Vec<u8> {
    feed_forward_with_input(input, layers).encode_to_vec()
}

fn dense(inputs: usize, outputs: usize, weights: Vec<f32>, bias: Vec<f32>) -> Dense {
    Dense { inputs, outputs, weights, bias }
}

fn obs_input(size: Option<i64>) -> tract_onnx::pb::ValueInfoProto {
    value_info("obs", DataType::Float, &[None, size])
}

/// A linear model of `outputs` numbers that reads only observation number `reads` (weight 1
/// on output `to`), plus `bias`.
fn linear(pursuers: usize, outputs: usize, reads: usize, to: usize, bias: Vec<f32>) -> Vec<u8> {
    let size = observation_len(pursuers);
    let mut w = vec![0.0; size * outputs];
    w[reads * outputs + to] = 1.0;
    feed_forward(Some(size), &[dense(size, outputs, w, bias)])
}

/// A [hidden, hidden] ReLU network with fixed pseudo-random weights, of symbolic input size.
fn mlp(pursuers: usize, hidden: usize, outputs: usize) -> Vec<u8> {
    random_network(&[observation_len(pursuers), hidden, hidden, outputs], 7, true)
}

fn game(pursuers: usize) -> (Game, GameState) {
    let game = GameSpec { pursuers, ..GameSpec::paper_table1() }.build().unwrap();
    // A state of the paper's arena, the pursuers spread around the evader (drawn states need
    // the episode module, which depends on this one).
    let pursuers = (0..pursuers).map(|i| Vec2::new(2.0 + 1.5 * i as f64, 7.0 - 2.0 * i as f64)).collect();
    let state = GameState { evader: Vec2::new(4.0, 3.0), pursuers, target: Vec2::new(8.5, 9.0), stage: 12 };
    (game, state)
}

fn error(bytes: &[u8], decode: Decode, pursuers: Option<usize>) -> String {
    OnnxModel::from_bytes(bytes, decode, pursuers).unwrap_err().to_string()
}

#[test]
fn argmax_picks_the_highest_score_as_the_papers_action() {
    let (game, state) = game(3);
    let mut scratch = GapScratch::default();
    let directions = crate::actions::action_directions(state.evader, &state.pursuers, state.target, &mut scratch);
    for action in 0..4 {
        // A bias above the other scores makes `action` the highest, whatever the input.
        let mut bias = vec![-1e6; 4];
        bias[action] = 1e6;
        let model = OnnxModel::from_bytes(&linear(3, 4, 0, 0, bias), Decode::Argmax, None).unwrap();
        assert_eq!((model.pursuers(), model.parameters()), (3, 17 * 4 + 4));
        let decision = OnnxPolicy::new(model).try_decide(&game, &state, &mut stream(1, 0, Stream::Actions)).unwrap();
        assert_eq!((decision.action, decision.direction), (action, directions[action]));
    }
}

#[test]
fn heading_reads_radians_and_the_input_is_the_observation() {
    let (game, state) = game(2);
    // Output = target_dx: the heading in radians is the observation's first number.
    let model = OnnxModel::from_bytes(&linear(2, 1, 0, 0, vec![0.0]), Decode::Heading, Some(2)).unwrap();
    let decision = OnnxPolicy::new(model).try_decide(&game, &state, &mut stream(1, 0, Stream::Actions)).unwrap();
    let angle = f64::from((state.target.x - state.evader.x) as f32);
    assert_eq!(decision.direction, Vec2::new(angle.cos(), angle.sin()));
}

#[test]
fn sampling_follows_the_softmax_from_the_action_stream() {
    let (game, state) = game(3);
    let bias = vec![0.0, 1.0, 2.0, 0.5];
    let model = OnnxModel::from_bytes(&linear(3, 4, 0, 0, vec![0.0; 4]), Decode::Sample, None).unwrap();
    let scores = model.outputs(&[0.0; 17]).unwrap();
    assert_eq!(scores, vec![0.0; 4]);
    let model = OnnxModel::from_bytes(&model_with_bias(bias.clone()), Decode::Sample, None).unwrap();
    let mut policy = OnnxPolicy::new(model);
    let mut counts = [0u32; 4];
    for i in 0..4000 {
        let first = policy.try_decide(&game, &state, &mut stream(9, i, Stream::Actions)).unwrap();
        let again = policy.try_decide(&game, &state, &mut stream(9, i, Stream::Actions)).unwrap();
        assert_eq!(first, again, "the same stream, the same draw");
        counts[first.action] += 1;
    }
    let total: f64 = bias.iter().map(|b| f64::from(*b).exp()).sum();
    for (k, &count) in counts.iter().enumerate() {
        let expected = 4000.0 * f64::from(bias[k]).exp() / total;
        assert!((f64::from(count) - expected).abs() < 5.0 * expected.sqrt(), "{counts:?} against {expected}");
    }
}

/// A model that ignores its input and outputs `bias`.
fn model_with_bias(bias: Vec<f32>) -> Vec<u8> {
    let size = observation_len(3);
    feed_forward(Some(size), &[dense(size, bias.len(), vec![0.0; size * bias.len()], bias)])
}

#[test]
fn a_non_finite_output_is_no_decision() {
    let (game, state) = game(3);
    for bad in [f32::NAN, f32::INFINITY] {
        let model = OnnxModel::from_bytes(&model_with_bias(vec![0.0, bad, 0.0, 0.0]), Decode::Argmax, None).unwrap();
        assert_eq!(OnnxPolicy::new(model).try_decide(&game, &state, &mut stream(1, 0, Stream::Actions)), None);
    }
}

#[test]
fn a_network_decides_the_same_on_every_thread() {
    let (game, state) = game(5);
    let model = OnnxModel::from_bytes(&mlp(5, 64, 4), Decode::Argmax, Some(5)).unwrap();
    assert_eq!(model.parameters(), (23 * 64 + 64) + (64 * 64 + 64) + (64 * 4 + 4));
    let here = OnnxPolicy::new(model.clone()).try_decide(&game, &state, &mut stream(1, 0, Stream::Actions));
    let there = std::thread::spawn(move || {
        OnnxPolicy::new(model).try_decide(&game, &state, &mut stream(1, 0, Stream::Actions))
    })
    .join()
    .unwrap();
    assert!(here.is_some());
    assert_eq!(here, there);
}

#[test]
fn models_outside_the_contract_are_refused_with_what_is_wrong() {
    let good = linear(3, 4, 0, 0, vec![0.0; 4]);
    assert!(error(b"certainly not protobuf \xff\xff", Decode::Argmax, None).starts_with("not an ONNX model"));
    assert!(error(&good[..good.len() / 2], Decode::Argmax, None).starts_with("not an ONNX model"));
    assert!(error(&[], Decode::Argmax, None).contains("no graph"));
    let wrong_output = error(&good, Decode::Heading, None);
    assert!(wrong_output.starts_with("output:") && wrong_output.contains("[batch, 1]"), "{wrong_output}");
    let size = error(&linear(3, 4, 0, 0, vec![0.0; 4]), Decode::Argmax, Some(4));
    assert!(size.contains("for 3 pursuers, not 4"), "{size}");
    let symbolic = error(&mlp(2, 8, 4), Decode::Argmax, None);
    assert!(symbolic.contains("symbolic") && symbolic.contains("pursuers"), "{symbolic}");
    let odd = feed_forward(Some(12), &[dense(12, 4, vec![0.0; 48], vec![0.0; 4])]);
    assert!(error(&odd, Decode::Argmax, None).contains("3N + 8 for no N"));
    let ints = model(value_info("obs", DataType::Int64, &[None, Some(17)]), &[]);
    assert!(error(&ints, Decode::Argmax, None).contains("not float32"));
    let rank3 = model(value_info("obs", DataType::Float, &[None, Some(1), Some(17)]), &[]);
    assert!(error(&rank3, Decode::Argmax, None).contains("rank 3"));
    let batch8 = model(value_info("obs", DataType::Float, &[Some(8), Some(17)]), &[]);
    assert!(error(&batch8, Decode::Argmax, None).contains("fixed at 8"));
    let mut unknown = ModelProto::decode(good.as_slice()).unwrap();
    unknown.graph.as_mut().unwrap().node[0].op_type = "NoSuchOperator".into();
    let unsupported = error(&unknown.encode_to_vec(), Decode::Argmax, None);
    assert!(
        unsupported.starts_with("the runtime cannot run this model") && unsupported.contains("NoSuchOperator"),
        "{unsupported}"
    );
    let mut two = ModelProto::decode(good.as_slice()).unwrap();
    two.graph.as_mut().unwrap().input.push(obs_input(Some(17)));
    assert!(error(&two.encode_to_vec(), Decode::Argmax, None).contains("2 inputs"));
    assert!(error(&mlp(2, 8, 4), Decode::Argmax, Some(0)).contains("between 1 and"));
}
