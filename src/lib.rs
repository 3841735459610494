//! # qexplore
//!
//! Active exploration with a probabilistic qualitative map. This facade re-exports
//! the workspace members:
//!
//! - [`qmap`]: Extended Double Cross states, distributions and metrics, single-triplet
//!   estimation, the composition table, the triplet graph and its propagation;
//! - [`topo_graph`]: the topological feature graph, exact collision checking, the PRM;
//! - [`planner`]: metric belief, expected-ISC-gain viewpoint scoring, focused mapping,
//!   regulated pure pursuit and the embeddable next-best-view planner;
//! - [`eval`]: the 2D simulator, worlds, exploration runs, baselines and reports.
//!
//! The `qexplore` binary (see `INTERFACE.md`) is a thin command-line layer over them.

pub use eval;
pub use planner;
pub use qmap;
pub use topo_graph;
