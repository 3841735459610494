//! # qexplore
//!
//! Active exploration with a probabilistic qualitative map. This facade re-exports
//! the workspace members:
//!
//! - [`qmap`]: Extended Double Cross states, distributions and metrics, single-triplet
//!   estimation, the composition table, the triplet graph and its propagation;
//! - [`topo_graph`]: the topological feature graph, exact collision checking, the PRM;
//! - [`planner`]: metric belief, expected-ISC-gain viewpoint scoring, focused mapping,
//!   regulated pure pursuit and the exploration core a host embeds
//!   (`planner::explorer::Explorer`);
//! - [`eval`]: the 2D simulator, worlds, exploration runs, baselines and reports.
//!
//! [`commands`] holds the pure part of the command-line tool's commands (input and
//! output documents, validation), shared by the `qexplore` binary — a thin
//! command-line layer over the crates — and the Python module.
//!
//! The repository's `docs/` hold the command-line and file contract (`docs/cli.md`), the
//! architecture and the mathematics (`docs/design.md`) and the exploration core's
//! per-cycle API (`docs/core.md`).

pub mod commands;

pub use eval;
pub use planner;
pub use qmap;
pub use topo_graph;
