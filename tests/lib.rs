//! Cross-crate and command-line integration tests of `qexplore` (one test binary).

mod cli_compose;
mod cli_explore;
mod cli_plan;
mod cli_planner;
mod cli_qmap;
mod common;
mod qmap_testing;
