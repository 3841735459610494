//! # qmap — the probabilistic qualitative map
//!
//! (Crate documentation with the math and a runnable example is written with the modules.)

pub mod compose;
pub mod dist;
pub mod edc;
pub mod error;
pub mod estimate;
pub mod geometry;
pub mod graph;
pub mod metrics;
pub mod perm;
pub mod propagate;
