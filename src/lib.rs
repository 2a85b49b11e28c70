//! pegq: multi-player pursuit-evasion games solved as sequences of zero-sum matrix games
//! (Selvakumar and Bakolas, "Min-Max Q-Learning for Multi-Player Pursuit-Evasion Games").
//!
//! See ARCHITECTURE.md for the code map.

pub mod bench;
pub mod charts;
pub mod domain;
pub use pegq_engine as engine;
pub mod experiments;
pub mod files;
pub mod jobs;
pub mod metrics;
pub mod report;
pub mod server;
pub mod store;
