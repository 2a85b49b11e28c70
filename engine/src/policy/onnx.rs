//! Evaders trained outside the engine, as ONNX networks over the observation of
//! `observation.rs`, run by tract (pure Rust). A model is checked against the contract once,
//! when it is read: one float32 input `[batch, 3N + 8]`, one output of `[batch, 4]` scores
//! over the paper's e1..e4 (`argmax`, `sample`) or `[batch, 1]`, a heading in radians
//! (`heading`). It is then shared read-only; every policy of it holds its own run state.
//!
//! A decision whose output is not finite (or whose run fails) is none: the game it was taken
//! in is invalid, and `run_episode` ends it so, apart from the outcomes of the game itself.

use std::sync::Arc;

use tract_onnx::pb::tensor_proto::DataType;
use tract_onnx::pb::tensor_shape_proto::dimension::Value as Dim;
use tract_onnx::pb::type_proto::Value as TypeValue;
use tract_onnx::pb::{GraphProto, ModelProto};
use tract_onnx::prelude::*;

use super::{Decision, EvaderPolicy, ExternalEvader, Method};
use crate::actions::{action_directions_with_gap, GapScratch};
use crate::dynamics::GameState;
use crate::geometry::Vec2;
use crate::observation::{observation_len, write_observation};
use crate::params::Game;
use crate::rng::{sample_index, EngineRng};

/// How a model's output becomes the evader's input.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Decode {
    /// The highest of four scores picks e1..e4 (the first of equal ones).
    Argmax,
    /// Four scores are a softmax over e1..e4, sampled from the game's stream of actions.
    Sample,
    /// One number: the heading in radians.
    Heading,
}

crate::named_enum!(Decode, "decode", { Argmax => "argmax", Sample => "sample", Heading => "heading" });

impl Decode {
    /// The numbers of the model's output this decoding reads.
    pub fn outputs(self) -> usize {
        match self {
            Decode::Argmax | Decode::Sample => 4,
            Decode::Heading => 1,
        }
    }
}

/// What is wrong with a model, in words a user can act on.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OnnxError {
    #[error("not an ONNX model: {0}")]
    NotOnnx(String),
    #[error("input: {0}")]
    Input(String),
    #[error("output: {0}")]
    Output(String),
    #[error("pursuers: {0}")]
    Pursuers(String),
    #[error("the runtime cannot run this model: {0}")]
    Unsupported(String),
}

/// Most pursuers a model's input may stand for (its size is 3N + 8).
pub const MAX_MODEL_PURSUERS: usize = 1_000;

/// One dimension of a tensor as the model declares it: a size, or a symbol (`batch`).
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(untagged)]
pub enum DeclaredDim {
    Size(i64),
    Symbol(String),
}

/// A checked ONNX evader, ready to play games of [`OnnxModel::pursuers`] pursuers.
#[derive(Clone, Debug)]
pub struct OnnxModel {
    plan: Arc<TypedRunnableModel>,
    pursuers: usize,
    decode: Decode,
    parameters: u64,
    input_shape: Vec<DeclaredDim>,
    output_shape: Vec<DeclaredDim>,
}

impl OnnxModel {
    /// Read `bytes` and check them against the contract. `pursuers` fixes N where the model's
    /// input size is symbolic, and must agree with it where it is fixed.
    pub fn from_bytes(bytes: &[u8], decode: Decode, pursuers: Option<usize>) -> Result<Self, OnnxError> {
        let onnx = tract_onnx::onnx();
        let proto = onnx.proto_model_for_read(&mut &bytes[..]).map_err(|e| OnnxError::NotOnnx(chain(&e)))?;
        let graph = proto.graph.as_ref().ok_or_else(|| OnnxError::NotOnnx("the model holds no graph".into()))?;
        let pursuers = input_pursuers(graph, pursuers)?;
        if graph.output.len() != 1 {
            return Err(OnnxError::Output(format!(
                "the model has {} outputs; a policy has one, [batch, {}] for decode {decode}",
                graph.output.len(),
                decode.outputs()
            )));
        }
        let plan = optimized(&onnx, &proto, pursuers, decode)?;
        let parameters =
            graph.initializer.iter().map(|t| t.dims.iter().map(|&d| d.max(0) as u64).product::<u64>()).sum();
        let input = graph.input.iter().find(|i| !graph.initializer.iter().any(|init| init.name == i.name));
        let model = Self {
            plan,
            pursuers,
            decode,
            parameters,
            input_shape: input.map(declared_shape).unwrap_or_default(),
            output_shape: declared_shape(&graph.output[0]),
        };
        // One decision on zeros: a model that fails only when run fails here, not in a game.
        model.run(&mut model.state()?, &vec![0.0; observation_len(pursuers)])?;
        Ok(model)
    }

    pub fn decode(&self) -> Decode {
        self.decode
    }

    /// The pursuers of the games it plays (its input is 3N + 8 numbers).
    pub fn pursuers(&self) -> usize {
        self.pursuers
    }

    /// Numbers in its initializers (weights and biases).
    pub fn parameters(&self) -> u64 {
        self.parameters
    }

    /// Its input's shape as the model declares it (`[batch, 3N + 8]`).
    pub fn input_shape(&self) -> &[DeclaredDim] {
        &self.input_shape
    }

    /// Its output's shape as the model declares it (`[batch, 4]` or `[batch, 1]`).
    pub fn output_shape(&self) -> &[DeclaredDim] {
        &self.output_shape
    }

    /// The model's output for one observation.
    pub fn outputs(&self, observation: &[f32]) -> Result<Vec<f32>, OnnxError> {
        self.run(&mut self.state()?, observation)
    }

    /// Mean wall time of one decision in microseconds, over `decisions` runs on observations
    /// that differ from run to run (what a game costs per stage beside the dynamics).
    pub fn time_decisions(&self, decisions: usize) -> Result<f64, OnnxError> {
        let mut state = self.state()?;
        let mut observation = vec![0.0f32; observation_len(self.pursuers)];
        let started = std::time::Instant::now();
        for k in 0..decisions.max(1) {
            for (i, v) in observation.iter_mut().enumerate() {
                *v = ((k * 31 + i * 17) % 97) as f32 / 9.7 - 5.0;
            }
            self.run(&mut state, &observation)?;
        }
        Ok(started.elapsed().as_secs_f64() * 1e6 / decisions.max(1) as f64)
    }

    fn state(&self) -> Result<TypedSimpleState, OnnxError> {
        self.plan.spawn().map_err(|e| OnnxError::Unsupported(chain(&e)))
    }

    fn run(&self, state: &mut TypedSimpleState, observation: &[f32]) -> Result<Vec<f32>, OnnxError> {
        let mut run = || -> TractResult<Vec<f32>> {
            let input = Tensor::from_shape(&[1, observation.len()], observation)?;
            let outputs = state.run(tvec!(input.into()))?;
            Ok(outputs[0].try_as_plain_ram()?.as_slice::<f32>()?.to_vec())
        };
        let out = run().map_err(|e| OnnxError::Unsupported(chain(&e)))?;
        if out.len() != self.decode.outputs() {
            return Err(OnnxError::Output(format!(
                "the model gave {} numbers, not {}",
                out.len(),
                self.decode.outputs()
            )));
        }
        Ok(out)
    }
}

impl ExternalEvader for OnnxModel {
    fn pursuers(&self) -> usize {
        self.pursuers
    }

    fn policy(&self) -> Box<dyn EvaderPolicy> {
        Box::new(OnnxPolicy::new(self.clone()))
    }
}

/// The action `argmax` decodes from scores: the highest, the first of equal ones.
pub fn argmax(scores: &[f32]) -> usize {
    (1..scores.len()).fold(0, |best, k| if scores[k] > scores[best] { k } else { best })
}

/// A value's tensor shape as declared (empty where it declares none).
fn declared_shape(value: &tract_onnx::pb::ValueInfoProto) -> Vec<DeclaredDim> {
    let Some(TypeValue::TensorType(tensor)) = value.r#type.as_ref().and_then(|t| t.value.as_ref()) else {
        return Vec::new();
    };
    let dims = tensor.shape.as_ref().map(|s| s.dim.as_slice()).unwrap_or_default();
    dims.iter()
        .map(|d| match &d.value {
            Some(Dim::DimValue(n)) => DeclaredDim::Size(*n),
            Some(Dim::DimParam(name)) => DeclaredDim::Symbol(name.clone()),
            None => DeclaredDim::Symbol("?".into()),
        })
        .collect()
}

/// An error and its causes on one line.
fn chain(e: &TractError) -> String {
    e.chain().map(|c| c.to_string()).collect::<Vec<_>>().join(": ")
}

/// N from the model's one float32 input `[batch, 3N + 8]` (or from `named` where its size is
/// symbolic).
fn input_pursuers(graph: &GraphProto, named: Option<usize>) -> Result<usize, OnnxError> {
    // Older exporters list the initializers among the inputs too.
    let inputs: Vec<_> =
        graph.input.iter().filter(|i| !graph.initializer.iter().any(|init| init.name == i.name)).collect();
    let [input] = inputs.as_slice() else {
        return Err(OnnxError::Input(format!(
            "the model has {} inputs; a policy has one, the observation [batch, 3N + 8]",
            inputs.len()
        )));
    };
    let Some(TypeValue::TensorType(tensor)) = input.r#type.as_ref().and_then(|t| t.value.as_ref()) else {
        return Err(OnnxError::Input(format!("'{}' is not a tensor", input.name)));
    };
    if tensor.elem_type != DataType::Float as i32 {
        let name = DataType::try_from(tensor.elem_type).map_or("an unknown type".into(), |t| format!("{t:?}"));
        return Err(OnnxError::Input(format!("'{}' holds {name}, not float32", input.name)));
    }
    let dims = tensor.shape.as_ref().map(|s| s.dim.as_slice()).unwrap_or_default();
    let [batch, size] = dims else {
        return Err(OnnxError::Input(format!("'{}' has rank {}, not 2 ([batch, 3N + 8])", input.name, dims.len())));
    };
    if let Some(Dim::DimValue(b)) = batch.value {
        if b != 1 {
            return Err(OnnxError::Input(format!("its batch size is fixed at {b}; make it 1 or symbolic")));
        }
    }
    match (&size.value, named) {
        (Some(Dim::DimValue(n)), named) => {
            let from_size = pursuers_of_size(*n)?;
            match named {
                Some(p) if p != from_size => Err(OnnxError::Pursuers(format!(
                    "the model's input of {n} numbers is for {from_size} pursuers, not {p}"
                ))),
                _ => Ok(from_size),
            }
        }
        (_, Some(p)) if (1..=MAX_MODEL_PURSUERS).contains(&p) => Ok(p),
        (_, Some(p)) => Err(OnnxError::Pursuers(format!("must be between 1 and {MAX_MODEL_PURSUERS}, got {p}"))),
        (_, None) => {
            Err(OnnxError::Input("its size is symbolic; name the game's pursuers so that it is 3N + 8".into()))
        }
    }
}

/// The N of an observation of `size` numbers.
fn pursuers_of_size(size: i64) -> Result<usize, OnnxError> {
    let n = (size - 8) / 3;
    if size < 11 || (size - 8) % 3 != 0 || n as usize > MAX_MODEL_PURSUERS {
        return Err(OnnxError::Input(format!(
            "its size is {size}, which is 3N + 8 for no N between 1 and {MAX_MODEL_PURSUERS}"
        )));
    }
    Ok(n as usize)
}

/// The model typed for one observation of `pursuers` pursuers, optimized, with its output
/// checked to be `[1, decode.outputs()]` float32.
fn optimized(
    onnx: &tract_onnx::Onnx,
    proto: &ModelProto,
    pursuers: usize,
    decode: Decode,
) -> Result<Arc<TypedRunnableModel>, OnnxError> {
    let size = observation_len(pursuers);
    let unsupported =
        |e: TractError| OnnxError::Unsupported(format!("on {size} inputs (N = {pursuers}): {}", chain(&e)));
    let model = onnx
        .model_for_proto_model(proto)
        .and_then(|m| m.with_input_fact(0, f32::fact([1, size]).into()))
        .and_then(|m| m.into_typed())
        .map_err(unsupported)?;
    let fact = model.output_fact(0).map_err(unsupported)?;
    let shape = fact.shape.as_concrete().map(<[usize]>::to_vec);
    let wanted = [1, decode.outputs()];
    if fact.datum_type != f32::datum_type() || shape.as_deref() != Some(&wanted[..]) {
        return Err(OnnxError::Output(format!(
            "the model gives {:?} [{}], not float32 [batch, {}] for decode {decode}",
            fact.datum_type,
            fact.shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", "),
            decode.outputs()
        )));
    }
    model.into_optimized().and_then(|m| m.into_runnable()).map_err(unsupported)
}

/// One thread's player of an [`OnnxModel`].
pub struct OnnxPolicy {
    model: OnnxModel,
    state: Option<TypedSimpleState>,
    observation: Vec<f64>,
    input: Vec<f32>,
    scratch: GapScratch,
}

impl OnnxPolicy {
    pub fn new(model: OnnxModel) -> Self {
        let state = model.state().ok();
        Self { model, state, observation: Vec::new(), input: Vec::new(), scratch: GapScratch::default() }
    }

    /// The decision of the model's output `out` at `state` whose e2 is `gap`; none where
    /// the output is not finite.
    fn decode(&self, out: &[f32], state: &GameState, gap: Vec2, rng: &mut EngineRng) -> Option<Decision> {
        if !out.iter().all(|v| v.is_finite()) {
            return None;
        }
        let action = match self.model.decode {
            Decode::Heading => {
                let angle = f64::from(out[0]);
                return Some(Decision { direction: Vec2::new(angle.cos(), angle.sin()), action: 0 });
            }
            Decode::Argmax => argmax(out),
            Decode::Sample => {
                let top = out.iter().fold(f32::NEG_INFINITY, |a, &b| a.max(b));
                // Four scores (the contract, checked when the model was read): no allocation.
                let weights: [f64; 4] = std::array::from_fn(|k| f64::from(out[k] - top).exp());
                sample_index(&weights, rng)
            }
        };
        let directions = action_directions_with_gap(state.evader, &state.pursuers, state.target, gap);
        Some(Decision { direction: directions[action], action })
    }
}

impl OnnxPolicy {
    /// The evader's input at `state` (not terminal, of the model's pursuers); none where the
    /// model's output is not finite or its run failed. `rng` is the game's stream of actions,
    /// drawn from only by `sample`.
    pub fn try_decide(&mut self, game: &Game, state: &GameState, rng: &mut EngineRng) -> Option<Decision> {
        self.observation.resize(observation_len(state.pursuers.len()), 0.0);
        let observed = write_observation(game, state, &mut self.scratch, &mut self.observation);
        // The Python environments hand the same numbers to a network as float32.
        self.input.clear();
        self.input.extend(self.observation.iter().map(|&v| v as f32));
        let out = self.model.run(self.state.as_mut()?, &self.input).ok()?;
        self.decode(&out, state, observed.gap, rng)
    }
}

/// No decision, as the episode sees it: a direction that is not a number ends the game as
/// invalid (`run_episode`).
const NO_DECISION: Decision = Decision { direction: Vec2::new(f64::NAN, f64::NAN), action: 0 };

impl EvaderPolicy for OnnxPolicy {
    fn method(&self) -> Method {
        Method::Policy
    }

    fn decide(&mut self, game: &Game, state: &GameState, rng: &mut EngineRng) -> Decision {
        self.try_decide(game, state, rng).unwrap_or(NO_DECISION)
    }
}

#[cfg(test)]
#[path = "onnx_tests.rs"]
mod tests;
