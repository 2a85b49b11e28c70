//! `pegq._core`, the compiled half of the Python package: the engine's games stepped from
//! Python (`EvaderCore`, `VectorCore`), its methods as policies (`BuiltinPolicy`), and its
//! evaluation and statistics. The pure-Python half (`python/pegq/`) holds the Gymnasium and
//! PettingZoo classes over it. Nothing here reads a clock or a global random generator: every
//! game is a function of its parameters, its (seed, episode) and the actions it is given.

mod evader;
mod evaluate;
mod game;
mod policy;
mod sim;
mod vector;

use pyo3::prelude::*;

/// The observation's field names for `pursuers` pursuers (the engine's layout).
#[pyfunction]
fn observation_fields(pursuers: usize) -> Vec<String> {
    pegq_engine::observation::observation_fields(pursuers)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<evader::EvaderCore>()?;
    m.add_class::<vector::VectorCore>()?;
    m.add_class::<policy::BuiltinPolicy>()?;
    m.add_function(wrap_pyfunction!(evaluate::evaluate_builtin, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate::summarize, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate::mcnemar, m)?)?;
    m.add_function(wrap_pyfunction!(observation_fields, m)?)?;
    // The game's own outcomes: a game here never ends invalid (that takes an ONNX evader,
    // which the server and the command line play).
    let outcomes: Vec<&str> = pegq_engine::dynamics::Outcome::OF_THE_GAME.iter().map(|o| o.as_str()).collect();
    m.add("OUTCOMES", outcomes)?;
    m.add("GAME_PARAMETERS", game::GAME_PARAMETERS.to_vec())?;
    Ok(())
}
