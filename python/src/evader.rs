//! The core of `EvaderEnv` and `PursuitEvasionEnv`: one game stepped from Python. The Python
//! classes over it hold the spaces and the Gymnasium and PettingZoo conventions; this holds the
//! game, so a step is one call into Rust.

use numpy::{PyArray1, PyReadonlyArray1};
use pegq_engine::geometry::Vec2;
use pegq_engine::observation::observation_fields;
use pegq_engine::policy::Method;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::game::{number, resolved, setup, whole, Setup};
use crate::policy::BuiltinPolicy;
use crate::sim::{Action, ActionMode, RewardMode, Sim, StepReport};

#[pyclass(module = "pegq._core", name = "EvaderCore")]
pub struct EvaderCore {
    sim: Sim,
    setup: Setup,
    /// The evader's method when the evader is not an agent (the two-sided environment).
    evader: Option<Py<BuiltinPolicy>>,
}

pub fn action_mode(action: &str) -> PyResult<ActionMode> {
    match action {
        "paper" => Ok(ActionMode::Paper),
        "heading" => Ok(ActionMode::Heading),
        other => Err(PyValueError::new_err(format!("action: must be 'paper' or 'heading', got '{other}'"))),
    }
}

pub fn reward_mode(reward: &str) -> PyResult<RewardMode> {
    match reward {
        "outcome" => Ok(RewardMode::Outcome),
        "paper" => Ok(RewardMode::Paper),
        other => Err(PyValueError::new_err(format!("reward: must be 'outcome' or 'paper', got '{other}'"))),
    }
}

/// An evader action of `mode` from Python: an index 0..3, or an angle (a number or an array
/// of one).
pub fn parse_action(mode: ActionMode, value: &Bound<'_, PyAny>) -> PyResult<Action> {
    match mode {
        ActionMode::Paper => {
            let j = whole("action", value)?;
            if j < 4 {
                Ok(Action::Paper(j as usize))
            } else {
                Err(PyValueError::new_err(format!("action: must be one of 0, 1, 2, 3 (e1..e4), got {j}")))
            }
        }
        ActionMode::Heading => {
            let angle = match number("action", value) {
                Ok(angle) => angle,
                Err(_) => {
                    let items: Vec<Bound<'_, PyAny>> =
                        value.try_iter().map_err(|_| heading_error(value))?.collect::<PyResult<_>>()?;
                    match items.as_slice() {
                        [one] => number("action", one)?,
                        _ => return Err(heading_error(value)),
                    }
                }
            };
            if angle.is_finite() {
                Ok(Action::Heading(angle))
            } else {
                Err(PyValueError::new_err(format!("action: the heading must be finite, got {angle}")))
            }
        }
    }
}

fn heading_error(value: &Bound<'_, PyAny>) -> PyErr {
    let shown = value.repr().map(|r| r.to_string()).unwrap_or_default();
    PyValueError::new_err(format!("action: must be a heading in radians (a number or an array of one), got {shown}"))
}

/// Whether a method's directions are always among the paper's e1..e4 (so it plays in an env
/// of those actions). Exhaustive, so a new method must say.
fn chooses_among_e1_to_e4(method: Method) -> bool {
    match method {
        Method::M1 | Method::M3 | Method::Seek => true,
        // An ONNX evader may decode a heading; none plays here yet (the package has no ONNX runtime).
        Method::M2 | Method::Policy => false,
    }
}

/// The pursuers' unit inputs from their heading angles, one per pursuer.
pub fn pursuer_inputs(headings: &[f64], pursuers: usize) -> PyResult<Vec<Vec2>> {
    if headings.len() != pursuers {
        return Err(PyValueError::new_err(format!("pursuers: {} headings for {pursuers} pursuers", headings.len())));
    }
    if let Some(bad) = headings.iter().find(|h| !h.is_finite()) {
        return Err(PyValueError::new_err(format!("pursuers: every heading must be finite, got {bad}")));
    }
    Ok(headings.iter().map(|h| Vec2::new(h.cos(), h.sin())).collect())
}

pub fn as_f32(values: &[f64]) -> Vec<f32> {
    values.iter().map(|&v| v as f32).collect()
}

impl EvaderCore {
    fn observation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_vec(py, as_f32(self.sim.observation()))
    }

    fn report<'py>(&self, py: Python<'py>, report: StepReport) -> PyResult<Bound<'py, PyTuple>> {
        let observation = self.observation(py).into_any();
        let info = self.info(py)?.into_any();
        PyTuple::new(
            py,
            [
                observation,
                report.reward.into_pyobject(py)?.into_any(),
                pyo3::types::PyBool::new(py, report.terminated).to_owned().into_any(),
                pyo3::types::PyBool::new(py, report.truncated).to_owned().into_any(),
                info,
            ],
        )
    }
}

#[pymethods]
impl EvaderCore {
    #[new]
    #[pyo3(signature = (action="paper", reward="outcome", evader=None, **game))]
    fn new(
        action: &str,
        reward: &str,
        evader: Option<Py<BuiltinPolicy>>,
        game: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let setup = setup(game)?;
        let sim = Sim::new(setup.game.clone(), setup.pursuit, action_mode(action)?, reward_mode(reward)?);
        Ok(Self { sim, setup, evader })
    }

    /// Start game (seed, episode) and return its observation.
    fn reset<'py>(&mut self, py: Python<'py>, seed: u64, episode: u64) -> Bound<'py, PyArray1<f32>> {
        self.sim.start(seed, episode);
        self.observation(py)
    }

    /// One step of the evader's `action`: (observation, reward, terminated, truncated, info).
    fn step<'py>(&mut self, py: Python<'py>, action: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyTuple>> {
        let action = parse_action(self.sim.action, action)?;
        let direction = self.sim.direction(action);
        let report = self.sim.step(direction, None);
        self.report(py, report)
    }

    /// One step of both sides: the evader's `action` (or, with none, the env's built-in
    /// evader decides) and the pursuers' heading angles (or, with none, they play the law).
    #[pyo3(signature = (action=None, pursuers=None))]
    fn step_joint<'py>(
        &mut self,
        py: Python<'py>,
        action: Option<&Bound<'py, PyAny>>,
        pursuers: Option<PyReadonlyArray1<'py, f64>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let direction = match (action, &self.evader) {
            (Some(action), _) => {
                let action = parse_action(self.sim.action, action)?;
                self.sim.direction(action)
            }
            (None, Some(evader)) => {
                let evader = evader.get();
                let mut policy = evader.policy.lock().map_err(|_| PyValueError::new_err("policy poisoned"))?;
                self.sim.decide_direction(policy.as_mut())
            }
            (None, None) => return Err(PyValueError::new_err("action: the evader is an agent, give its action")),
        };
        let inputs = match pursuers {
            Some(headings) => Some(pursuer_inputs(headings.as_slice()?, self.setup.game.pursuers())?),
            None => None,
        };
        let report = self.sim.step(direction, inputs.as_deref());
        self.report(py, report)
    }

    /// The decision `policy` makes at the current state, drawn from this game's stream of
    /// actions, as an action of this env (an index, or a heading the env steps exactly).
    fn decide<'py>(&mut self, py: Python<'py>, policy: &BuiltinPolicy) -> PyResult<Bound<'py, PyAny>> {
        if self.sim.action == ActionMode::Paper && !chooses_among_e1_to_e4(policy.method) {
            return Err(PyValueError::new_err(format!(
                "{} chooses among N + 1 directions, not e1..e4; play it in an env with action='heading'",
                policy.method.label()
            )));
        }
        let mut guard = policy.policy.lock().map_err(|_| PyValueError::new_err("policy poisoned"))?;
        match self.sim.decide(guard.as_mut()) {
            Ok(Action::Paper(j)) => Ok(j.into_pyobject(py)?.into_any()),
            Ok(Action::Heading(angle)) => Ok(PyArray1::from_vec(py, vec![angle as f32]).into_any()),
            Err(_) => Err(PyValueError::new_err(format!(
                "{} decided a direction that is none of e1..e4; play it in an env with action='heading'",
                policy.method.label()
            ))),
        }
    }

    /// What the step functions report in `info`.
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("outcome", self.sim.play().outcome().map(|o| o.as_str()))?;
        d.set_item("time", self.sim.final_time())?;
        d.set_item("stage", self.sim.play().state().stage)?;
        d.set_item("active_pursuer", self.sim.active_pursuer())?;
        d.set_item("seed", self.sim.seed())?;
        d.set_item("episode", self.sim.episode())?;
        Ok(d)
    }

    /// The positions now: `evader`, `pursuers` (in the observation's order), `target`.
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let state = self.sim.play().state();
        let d = PyDict::new(py);
        d.set_item("evader", (state.evader.x, state.evader.y))?;
        d.set_item("pursuers", state.pursuers.iter().map(|p| (p.x, p.y)).collect::<Vec<_>>())?;
        d.set_item("target", (state.target.x, state.target.y))?;
        Ok(d)
    }

    #[getter]
    fn observation_fields(&self) -> Vec<String> {
        observation_fields(self.setup.game.pursuers())
    }

    /// The game's parameters with every default resolved.
    #[getter]
    fn game<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        resolved(py, &self.setup)
    }

    #[getter]
    fn max_stages(&self) -> u32 {
        self.setup.game.max_stages()
    }
}
