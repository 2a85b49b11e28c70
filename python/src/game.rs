//! Game parameters from Python keyword arguments: the server's names and defaults (those of
//! an evaluation, `pegq eval`), checked by the engine's own `GameSpec::build`, so a bad value
//! is the server's error, raised as `ValueError` naming the parameter.

use pegq_engine::params::{Arena, CaptureCheck, Game, GameSpec, ParamError};
use pegq_engine::pursuit::PursuitPolicy;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyString};

/// Every game parameter the package takes, in the server's spelling.
pub const GAME_PARAMETERS: [&str; 12] = [
    "pursuers",
    "pursuer_speed",
    "pursuer_speeds",
    "evader_speed",
    "grid",
    "dt",
    "capture_radius",
    "target_radius",
    "max_time",
    "capture_check",
    "arena",
    "pursuit",
];

/// A checked game and the pursuers' law.
#[derive(Clone, Debug)]
pub struct Setup {
    pub game: Game,
    pub pursuit: PursuitPolicy,
}

pub fn value_error(e: ParamError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn bad(field: &'static str, message: impl Into<String>) -> PyErr {
    value_error(ParamError::new(field, message))
}

fn shown(value: &Bound<'_, PyAny>) -> String {
    value.repr().map(|r| r.to_string()).unwrap_or_else(|_| "an unprintable value".into())
}

/// The NumPy kind of a NumPy scalar (`'f'`, `'i'`, `'u'`, `'b'`, ...); `None` for anything else.
fn numpy_kind(value: &Bound<'_, PyAny>) -> Option<char> {
    let kind = value.getattr("dtype").and_then(|d| d.getattr("kind")).ok()?;
    kind.extract::<String>().ok()?.chars().next()
}

/// A real number: a Python or NumPy int or float (not a bool, which Python counts as an int).
pub fn number(field: &'static str, value: &Bound<'_, PyAny>) -> PyResult<f64> {
    let python =
        (value.is_instance_of::<PyFloat>() || value.is_instance_of::<PyInt>()) && !value.is_instance_of::<PyBool>();
    if !python && !matches!(numpy_kind(value), Some('f' | 'i' | 'u')) {
        return Err(bad(field, format!("must be a number, got {}", shown(value))));
    }
    value.extract::<f64>().map_err(|_| bad(field, format!("must be a number of double range, got {}", shown(value))))
}

/// A non-negative integer below 2^64: a Python or NumPy int (not a bool).
pub fn whole(field: &'static str, value: &Bound<'_, PyAny>) -> PyResult<u64> {
    let python = value.is_instance_of::<PyInt>() && !value.is_instance_of::<PyBool>();
    if !python && !matches!(numpy_kind(value), Some('i' | 'u')) {
        return Err(bad(field, format!("must be a non-negative integer, got {}", shown(value))));
    }
    let index = value.call_method0("__index__")?;
    index
        .extract::<u64>()
        .map_err(|_| bad(field, format!("must be a non-negative integer below 2^64, got {}", shown(value))))
}

fn text(field: &'static str, value: &Bound<'_, PyAny>) -> PyResult<String> {
    match value.cast::<PyString>() {
        Ok(s) => Ok(s.to_string()),
        Err(_) => Err(bad(field, format!("must be a string, got {}", shown(value)))),
    }
}

fn speeds(value: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    let field = "pursuer_speeds";
    if value.is_instance_of::<PyString>() {
        return Err(bad(field, format!("must be a list of numbers, got {}", shown(value))));
    }
    let items = value.try_iter().map_err(|_| bad(field, format!("must be a list of numbers, got {}", shown(value))))?;
    items.map(|item| number(field, &item?)).collect()
}

/// The game of `kwargs` (every one optional), each unset parameter at the evaluation default:
/// the paper's Table I setting (5 pursuers, evader speed 0.9, arena 10), relay pursuit.
pub fn setup(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Setup> {
    let mut spec = GameSpec::paper_table1();
    let mut pursuit = PursuitPolicy::Relay;
    for (key, value) in kwargs.into_iter().flat_map(|d| d.iter()) {
        let key: String = key.extract()?;
        let Some(&field) = GAME_PARAMETERS.iter().find(|&&f| f == key) else {
            return Err(PyValueError::new_err(format!(
                "unknown game parameter '{key}' (expected one of: {})",
                GAME_PARAMETERS.join(", ")
            )));
        };
        let optional = value.is_none();
        match field {
            "pursuers" => {
                let n = whole(field, &value)?;
                spec.pursuers = usize::try_from(n).unwrap_or(usize::MAX);
            }
            "pursuer_speed" => spec.pursuer_speed = number(field, &value)?,
            "pursuer_speeds" => spec.pursuer_speeds = if optional { None } else { Some(speeds(&value)?) },
            "evader_speed" => spec.evader_speed = number(field, &value)?,
            "grid" => spec.grid = number(field, &value)?,
            "dt" => spec.dt = number(field, &value)?,
            "capture_radius" => spec.capture_radius = number(field, &value)?,
            "target_radius" => spec.target_radius = number(field, &value)?,
            "max_time" => spec.max_time = if optional { None } else { Some(number(field, &value)?) },
            "capture_check" => {
                spec.capture_check = text(field, &value)?.parse::<CaptureCheck>().map_err(|e| bad(field, e))?
            }
            "arena" => spec.arena = text(field, &value)?.parse::<Arena>().map_err(|e| bad(field, e))?,
            _ => pursuit = text(field, &value)?.parse::<PursuitPolicy>().map_err(|e| bad("pursuit", e))?,
        }
    }
    Ok(Setup { game: spec.build().map_err(value_error)?, pursuit })
}

/// The checked game's parameters, every default resolved, in the server's names.
pub fn resolved<'py>(py: Python<'py>, setup: &Setup) -> PyResult<Bound<'py, PyDict>> {
    let game = &setup.game;
    let d = PyDict::new(py);
    d.set_item("pursuers", game.pursuers())?;
    d.set_item("pursuer_speeds", game.pursuer_speeds().to_vec())?;
    d.set_item("evader_speed", game.evader_speed())?;
    d.set_item("grid", game.grid())?;
    d.set_item("dt", game.dt())?;
    d.set_item("capture_radius", game.capture_radius())?;
    d.set_item("target_radius", game.target_radius())?;
    d.set_item("max_time", game.max_time())?;
    d.set_item("capture_check", game.capture_check().as_str())?;
    d.set_item("arena", game.arena().as_str())?;
    d.set_item("pursuit", setup.pursuit.as_str())?;
    Ok(d)
}
