//! Cross-crate and command-line integration tests of `qexplore` (one test binary).

mod cli_compose;
mod cli_explore;
mod cli_map;
mod cli_mrclam;
mod cli_plan;
mod cli_planner;
mod cli_qmap;
mod cli_worlds;
mod common;
mod one_core;
mod qmap_testing;
