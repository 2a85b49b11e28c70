//! The core of `EvaderVectorEnv`: many games stepped in one call, in parallel on rayon with the
//! GIL released. Every game is a function of its own (seed, episode) alone and is stepped by
//! one thread at a time, so the results are bit-identical for any number of threads.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1};
use pegq_engine::dynamics::Outcome;
use pegq_engine::observation::observation_len;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use rayon::prelude::*;

use crate::evader::{action_mode, as_f32, reward_mode};
use crate::game::{resolved, setup, Setup};
use crate::sim::{Action, ActionMode, Sim, StepReport};

/// Most games one vector env may step (a guard against a typo allocating gigabytes).
pub const MAX_ENVS: usize = 1 << 20;
/// Games a rayon task steps at least: a step is a microsecond or so, a task's hand-off more.
const MIN_GAMES_PER_TASK: usize = 16;

/// One game of the vector and where it is in its sequence.
#[derive(Clone, Debug)]
struct Slot {
    sim: Sim,
    /// The game ended at the last step: the next step starts the next game (NEXT_STEP).
    ended: bool,
    /// Games this slot has started since the reset.
    started: u64,
}

/// What one game reports of a step.
#[derive(Clone, Copy, Debug, Default)]
struct Out {
    reward: f64,
    terminated: bool,
    truncated: bool,
    /// -1 while the game goes on, else the index of its outcome in `OUTCOMES`.
    outcome: i8,
}

#[pyclass(module = "pegq._core", name = "VectorCore")]
pub struct VectorCore {
    setup: Setup,
    slots: Vec<Slot>,
    seed: u64,
    observation: Vec<f64>,
    pool: Option<rayon::ThreadPool>,
}

/// A game's outcome as an index of [`Outcome::ALL`] (-1 while it goes on).
pub fn outcome_code(outcome: Option<Outcome>) -> i8 {
    outcome.map_or(-1, |o| Outcome::ALL.iter().position(|&x| x == o).unwrap_or(0) as i8)
}

impl VectorCore {
    fn width(&self) -> usize {
        self.observation.len() / self.slots.len()
    }

    /// Step every game by its action (`None`: each ended game starts its next one).
    fn step_all(&mut self, actions: &[Action]) -> Vec<Out> {
        let (n, width, seed) = (self.slots.len() as u64, self.width(), self.seed);
        let mut outs = vec![Out::default(); self.slots.len()];
        let (slots, observation) = (&mut self.slots, &mut self.observation);
        let pool = self.pool.as_ref();
        let work = move || {
            slots
                .par_iter_mut()
                .zip(outs.par_iter_mut())
                .zip(observation.par_chunks_mut(width))
                .zip(actions.par_iter())
                .enumerate()
                .with_min_len(MIN_GAMES_PER_TASK)
                .for_each(|(k, (((slot, out), observation), &action))| {
                    *out = step_slot(slot, seed, k as u64, n, action);
                    observation.copy_from_slice(slot.sim.observation());
                });
            outs
        };
        in_pool(pool, work)
    }

    fn arrays<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        PyArray1::from_vec(py, as_f32(&self.observation)).reshape([self.slots.len(), self.width()])
    }
}

/// Run `work` on the env's own pool, or on rayon's global one.
fn in_pool<R: Send>(pool: Option<&rayon::ThreadPool>, work: impl FnOnce() -> R + Send) -> R {
    match pool {
        Some(pool) => pool.install(work),
        None => work(),
    }
}

/// One step of slot `k` of `n`; an ended game starts the slot's next game instead
/// (NEXT_STEP): game k + n m of the seed, for the slot's m-th.
fn step_slot(slot: &mut Slot, seed: u64, k: u64, n: u64, action: Action) -> Out {
    if slot.ended {
        slot.started += 1;
        slot.sim.start(seed, k + n * slot.started);
        slot.ended = false;
        return Out { outcome: -1, ..Out::default() };
    }
    let direction = slot.sim.direction(action);
    let StepReport { reward, terminated, truncated } = slot.sim.step(direction, None);
    slot.ended = terminated || truncated;
    Out { reward, terminated, truncated, outcome: outcome_code(slot.sim.play().outcome()) }
}

#[pymethods]
impl VectorCore {
    #[new]
    #[pyo3(signature = (num_envs, action="paper", reward="outcome", threads=None, **game))]
    fn new(
        num_envs: usize,
        action: &str,
        reward: &str,
        threads: Option<usize>,
        game: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        if num_envs == 0 || num_envs > MAX_ENVS {
            return Err(PyValueError::new_err(format!("num_envs: must be between 1 and {MAX_ENVS}, got {num_envs}")));
        }
        let setup = setup(game)?;
        let sim = Sim::new(setup.game.clone(), setup.pursuit, action_mode(action)?, reward_mode(reward)?);
        let pool = match threads {
            Some(0) => return Err(PyValueError::new_err("threads: must be at least 1")),
            Some(t) => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .map_err(|e| PyValueError::new_err(format!("threads: {e}")))?,
            ),
            None => None,
        };
        let width = observation_len(setup.game.pursuers());
        let slots = vec![Slot { sim, ended: false, started: 0 }; num_envs];
        let mut core = VectorCore { setup, slots, seed: 0, observation: vec![0.0; num_envs * width], pool };
        core.start(0);
        Ok(core)
    }

    /// Start game k of `seed` in slot k; each slot then plays games k, k + n, k + 2n, ...
    fn start(&mut self, seed: u64) {
        let width = self.width();
        self.seed = seed;
        let (slots, observation) = (&mut self.slots, &mut self.observation);
        let work = move || {
            slots
                .par_iter_mut()
                .zip(observation.par_chunks_mut(width))
                .enumerate()
                .with_min_len(MIN_GAMES_PER_TASK)
                .for_each(|(k, (slot, observation))| {
                    slot.sim.start(seed, k as u64);
                    (slot.ended, slot.started) = (false, 0);
                    observation.copy_from_slice(slot.sim.observation());
                });
        };
        in_pool(self.pool.as_ref(), work)
    }

    fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> PyResult<Bound<'py, PyArray2<f32>>> {
        py.detach(|| self.start(seed));
        self.arrays(py)
    }

    /// One step of every game: `actions` are indices 0..3 (paper) or headings (radians), one
    /// per game. Returns (observations, rewards, terminated, truncated, outcome codes,
    /// episodes, times).
    fn step<'py>(&mut self, py: Python<'py>, actions: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyTuple>> {
        let n = self.slots.len();
        let actions: Vec<Action> = match self.slots[0].sim.action {
            ActionMode::Paper => {
                let a: PyReadonlyArray1<'py, i64> = actions.extract()?;
                let a = a.as_slice()?;
                check_len(a.len(), n)?;
                if let Some(bad) = a.iter().find(|&&j| !(0..4).contains(&j)) {
                    return Err(PyValueError::new_err(format!("actions: must be 0, 1, 2 or 3 (e1..e4), got {bad}")));
                }
                a.iter().map(|&j| Action::Paper(j as usize)).collect()
            }
            ActionMode::Heading => {
                let a: PyReadonlyArray1<'py, f64> = actions.extract()?;
                let a = a.as_slice()?;
                check_len(a.len(), n)?;
                if let Some(bad) = a.iter().find(|h| !h.is_finite()) {
                    return Err(PyValueError::new_err(format!("actions: every heading must be finite, got {bad}")));
                }
                a.iter().map(|&h| Action::Heading(h)).collect()
            }
        };
        let outs = py.detach(|| self.step_all(&actions));
        let field = |f: fn(&Out) -> f64| outs.iter().map(f).collect::<Vec<f64>>();
        let flags = |f: fn(&Out) -> bool| outs.iter().map(f).collect::<Vec<bool>>();
        let items = [
            self.arrays(py)?.into_any(),
            PyArray1::from_vec(py, field(|o| o.reward)).into_any(),
            PyArray1::from_vec(py, flags(|o| o.terminated)).into_any(),
            PyArray1::from_vec(py, flags(|o| o.truncated)).into_any(),
            PyArray1::from_vec(py, outs.iter().map(|o| o.outcome).collect::<Vec<i8>>()).into_any(),
            PyArray1::from_vec(py, self.slots.iter().map(|s| s.sim.episode()).collect::<Vec<u64>>()).into_any(),
            PyArray1::from_vec(py, self.slots.iter().map(|s| s.sim.final_time()).collect::<Vec<f64>>()).into_any(),
        ];
        PyTuple::new(py, items)
    }

    /// The game's parameters with every default resolved.
    #[getter]
    fn game<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        resolved(py, &self.setup)
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.slots.len()
    }

    #[getter]
    fn observation_len(&self) -> usize {
        self.width()
    }
}

fn check_len(got: usize, n: usize) -> PyResult<()> {
    if got == n {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!("actions: {got} actions for {n} games")))
    }
}
