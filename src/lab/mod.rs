//! The laboratory the command line runs in-process: the paper's experiments and the
//! reproduction of its tables (`experiments`), their plain-text reports (`report`), the CLI's
//! JSON files (`files`) and `pegq bench`'s timings (`bench`, the one place that reads clocks
//! around the engine). Over the engine and the domain model; the server never uses it.

pub mod bench;
pub mod experiments;
pub mod files;
pub mod report;

use crate::engine::params::ParamError;
use crate::engine::training::TrainingError;

/// A run the lab trains that fails is reported as its training's error (a divergence names
/// its episode).
pub(crate) fn training_failed(e: TrainingError) -> ParamError {
    match e {
        TrainingError::Params(e) => e,
        other => ParamError::new("train", other.to_string()),
    }
}
