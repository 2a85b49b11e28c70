//! The paper's methods as policies Python can hold: each is the engine's own policy, so its
//! decisions are, bit for bit, those the server makes on the same state and random stream.

use std::sync::Mutex;

use pegq_engine::policy::{EvaderPolicy, Method};
use pegq_engine::q::{QModel, WeightsDocument};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::game::value_error;

/// A built-in method (`m1` with its learned Q-function, `m2`, `m3`, `seek`).
#[pyclass(module = "pegq._core", name = "BuiltinPolicy", frozen)]
pub struct BuiltinPolicy {
    pub method: Method,
    pub model: Option<QModel>,
    /// The policy's scratch buffers; one game at a time decides with it.
    pub policy: Mutex<Box<dyn EvaderPolicy>>,
}

/// A weights document (the JSON text of a `pegq train --out` file, of a weights resource of
/// the server, a bare model or four numbers) as the model M-1 plays.
pub fn parse_weights(text: &str) -> PyResult<QModel> {
    let document: WeightsDocument = serde_json::from_str(text)
        .map_err(|e| PyValueError::new_err(format!("weights: {} ({e})", WeightsDocument::EXPECTED)))?;
    document.into_model().map_err(value_error)
}

impl BuiltinPolicy {
    pub fn make(method: Method, model: Option<QModel>) -> PyResult<Self> {
        let policy = method.policy(model.as_ref()).map_err(value_error)?;
        Ok(Self { method, model, policy: Mutex::new(policy) })
    }
}

#[pymethods]
impl BuiltinPolicy {
    /// `method` by its name or label; `weights` the JSON text of what M-1 plays.
    #[new]
    #[pyo3(signature = (method, weights=None))]
    fn new(method: &str, weights: Option<&str>) -> PyResult<Self> {
        let method = method.parse::<Method>().map_err(|e| PyValueError::new_err(format!("method: {e}")))?;
        let model = match (method.needs_weights(), weights) {
            (true, Some(text)) => Some(parse_weights(text)?),
            (true, None) => {
                return Err(PyValueError::new_err(format!("weights: method {method} needs learned weights")))
            }
            (false, Some(_)) => return Err(PyValueError::new_err(format!("weights: method {method} takes none"))),
            (false, None) => None,
        };
        Self::make(method, model)
    }

    /// The API's name (`m1`, `m2`, ...).
    #[getter]
    fn name(&self) -> &'static str {
        self.method.as_str()
    }

    /// The paper's label (`M-1`, ...).
    #[getter]
    fn label(&self) -> &'static str {
        self.method.label()
    }

    /// The model in one line, for M-1.
    #[getter]
    fn model(&self) -> Option<String> {
        self.model.as_ref().map(QModel::describe)
    }

    fn __repr__(&self) -> String {
        match &self.model {
            Some(model) => format!("<pegq policy {} ({})>", self.method.label(), model.describe()),
            None => format!("<pegq policy {}>", self.method.label()),
        }
    }
}
