//! `propagate`: `qexplore propagate` from Python, through the same library functions
//! (`qexplore::commands::propagate`).

use std::path::PathBuf;
use std::sync::mpsc::{RecvTimeoutError, channel};
use std::time::Duration;

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use qexplore::commands::propagate::{GraphInput, build_graph, propagate as run};
use qmap::graph::Method;
use qmap::propagate::{BpParams, ExactParams};

use crate::convert::{bad, command_err, from_py, internal, repr, to_count, to_py, to_str};

/// Propagate a triplet graph — the input and output of ``qexplore propagate``.
///
/// ``graph`` is the graph document as a dict, ``{"nodes": [{"id": [a, b, c], "prior":
/// [20 floats] | None}], "factors": [{"p1": [a, b, c], "p2": [b, c, d], "t": [a, b,
/// d]}]}`` (without ``factors`` every composition factor among the nodes is used), or
/// the path of such a JSON file. ``method``: ``"exact"`` (variable elimination, refused
/// above ``max_factor_entries`` / ``max_cluster_entries``), ``"greedy"`` (the
/// ISC-ordered single pass) or ``"bp"`` (damped loopy belief propagation).
///
/// Returns the CLI's document as a dict: ``method``, ``marginals`` (``[{"id", "p"}]``),
/// ``order``, ``nodes``, ``factors``, (``iterations``, ``converged`` for bp),
/// ``elapsed_ms``. Runs without the GIL on a worker thread; Ctrl-C interrupts the wait
/// (``KeyboardInterrupt``; the worker's result is discarded).
#[pyfunction]
#[pyo3(
    signature = (graph, method=None, max_factor_entries=None, max_cluster_entries=None),
    text_signature = "(graph, method='exact', max_factor_entries=None, max_cluster_entries=None)"
)]
pub fn propagate<'py>(
    py: Python<'py>,
    graph: &Bound<'py, PyAny>,
    method: Option<&Bound<'py, PyAny>>,
    max_factor_entries: Option<&Bound<'py, PyAny>>,
    max_cluster_entries: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let (doc, source): (GraphInput, String) = if graph.is_instance_of::<PyDict>() {
        (from_py(graph, "graph")?, "graph".to_string())
    } else if graph.is_instance_of::<PyString>() || graph.hasattr("__fspath__")? {
        let path: PathBuf = graph
            .extract()
            .map_err(|_| bad(format!("graph: not a path: {}", repr(graph))))?;
        let text = std::fs::read_to_string(&path)
            .map_err(|e| bad(format!("cannot read {}: {e}", path.display())))?;
        let src = path.display().to_string();
        let doc = serde_json::from_str(&text).map_err(|e| bad(format!("{src}: {e}")))?;
        (doc, src)
    } else {
        return Err(bad(format!(
            "graph must be a dict {{nodes, factors}} or the path of a graph file, got {}",
            repr(graph)
        )));
    };
    let g = build_graph(&doc).map_err(command_err)?;
    let defaults = ExactParams::default();
    let mfe =
        to_count(max_factor_entries, "max_factor_entries")?.unwrap_or(defaults.max_factor_entries);
    let mce = to_count(max_cluster_entries, "max_cluster_entries")?
        .unwrap_or(defaults.max_cluster_entries);
    let method_name = match method.filter(|m| !m.is_none()) {
        Some(m) => to_str(m, "method")?,
        None => "exact".to_string(),
    };
    let (m, name) = match method_name.as_str() {
        "exact" => (
            Method::Exact(ExactParams {
                max_factor_entries: mfe,
                max_cluster_entries: mce,
            }),
            "exact",
        ),
        "greedy" => (Method::Greedy, "greedy"),
        "bp" => (Method::LoopyBp(BpParams::default()), "bp"),
        other => {
            return Err(bad(format!(
                "method: `{other}` is not one of exact, greedy, bp"
            )));
        }
    };
    let (tx, rx) = channel();
    std::thread::Builder::new()
        .name("qexplore-propagate".into())
        .spawn(move || {
            let _ = tx.send(run(&g, &m, name, &source));
        })
        .map_err(|e| internal(format!("cannot start the propagation thread: {e}")))?;
    let mut rx = rx;
    loop {
        let (got, back) = py.detach(move || (rx.recv_timeout(Duration::from_millis(50)), rx));
        rx = back;
        match got {
            Ok(r) => return to_py(py, &r.map_err(command_err)?),
            Err(RecvTimeoutError::Timeout) => py.check_signals()?,
            Err(RecvTimeoutError::Disconnected) => {
                return Err(internal("the propagation thread failed"));
            }
        }
    }
}
