//! The native part of the Python module `qexplore` (`qexplore._qexplore`).
//!
//! Every function here is a thin layer over the Rust crates: arguments are checked and
//! converted (numpy arrays where the data are arrays, dicts deserialised with serde
//! where the command-line tool reads JSON), the Rust call is made — without the GIL when
//! it can take long — and the result converted back. Bad input raises `ValueError` with
//! the command-line tool's message (its `error: ` line without the prefix, the flag
//! `--name` written as the argument `name`); nothing panics across the boundary.
//!
//! - `edc`: `classify`, `compose`, `composition_table`;
//! - `triplet`: `estimate_triplet`;
//! - `graph`: `propagate`;
//! - `world`: `World`, `load_world`, `generate_world`;
//! - `sim`: `Sim`, the simulated robot;
//! - `explorer`: `Explorer`, the per-cycle exploration core;
//! - `explore`: `explore`, one simulated closed-loop run.

use pyo3::prelude::*;

mod convert;
mod edc;
mod explore;
mod explorer;
mod graph;
mod sim;
mod triplet;
mod world;

/// The native module; `qexplore/__init__.py` re-exports its names.
#[pymodule]
fn _qexplore(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(edc::classify, m)?)?;
    m.add_function(wrap_pyfunction!(edc::compose, m)?)?;
    m.add_function(wrap_pyfunction!(edc::composition_table, m)?)?;
    m.add_function(wrap_pyfunction!(edc::bench_classify, m)?)?;
    m.add_function(wrap_pyfunction!(triplet::estimate_triplet, m)?)?;
    m.add_function(wrap_pyfunction!(graph::propagate, m)?)?;
    m.add_function(wrap_pyfunction!(world::load_world, m)?)?;
    m.add_function(wrap_pyfunction!(world::generate_world, m)?)?;
    m.add_function(wrap_pyfunction!(world::builtin_worlds, m)?)?;
    m.add_function(wrap_pyfunction!(explore::explore, m)?)?;
    m.add_function(wrap_pyfunction!(explore::default_params, m)?)?;
    m.add_class::<world::World>()?;
    m.add_class::<sim::Sim>()?;
    m.add_class::<explorer::Explorer>()?;
    m.add(
        "STOP_REASONS",
        planner::explorer::StopReason::CODES.to_vec(),
    )?;
    Ok(())
}
