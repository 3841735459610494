//! # planner — next-best-view planning over a qualitative map
//!
//! (Crate documentation with the math and a runnable example is written with the modules.)

pub mod belief;
pub mod candidates;
pub mod error;
pub mod focused;
pub mod focused_bench;
pub mod gain;
pub mod geom;
pub mod nbv;
pub mod pursuit;
pub mod scenario;

pub use error::PlannerError;
pub use geom::Pose2;
