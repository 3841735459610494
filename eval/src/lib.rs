//! # eval — simulator, worlds, exploration runs, baselines and reports
//!
//! (Crate documentation with the math and a runnable example is written with the modules.)

pub mod error;
pub mod explore;
pub mod geom;
pub mod plot;
pub mod sim;
pub mod world;
