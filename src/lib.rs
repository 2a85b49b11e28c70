//! pegq: multi-player pursuit-evasion games solved as sequences of zero-sum matrix games
//! (Selvakumar and Bakolas, "Min-Max Q-Learning for Multi-Player Pursuit-Evasion Games").
//!
//! See ARCHITECTURE.md for the code map.

pub mod charts;
pub mod domain;
pub use pegq_engine as engine;
pub mod jobs;
pub mod lab;
pub mod server;
pub mod store;
