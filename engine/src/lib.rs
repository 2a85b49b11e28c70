//! pegq-engine, the pure core of pegq: dynamics, time metrics, actions, payoff matrices, the
//! matrix-game solver, policies, learners, episodes and evaluation. No I/O, no async, no
//! database: every result is a function of its inputs and a seed. The server, the job runner,
//! the command line and the Python package are built over this crate; it uses nothing of theirs
//! (its manifest names only numerical crates and serde, so the compiler keeps the layering).

pub mod actions;
pub mod dynamics;
pub mod episode;
pub mod evaluation;
pub mod geometry;
pub mod interrupt;
pub mod learning_state;
pub mod names;
pub mod observation;
pub mod params;
pub mod play;
pub mod policy;
pub mod pursuit;
pub mod q;
#[cfg(test)]
pub(crate) mod reference;
pub mod rng;
pub mod seed_comparison;
pub mod solver;
pub mod stats;
pub mod study;
pub mod time_metrics;
pub mod training;
