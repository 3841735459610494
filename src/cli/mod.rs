//! Command-line layer: one module per subcommand, each with its clap `Args` and a
//! `run` function. Every command prints exactly one JSON document (or JSON lines) on
//! stdout; faults map to exit codes through [`CliError`].

use std::io::Write;
use std::path::Path;

pub mod bench_explore;
pub mod bench_focused;
pub mod bench_nbv;
pub mod bench_propagation;
pub mod bench_pursuit;
pub mod bench_scale;
pub mod bench_triplet;
pub mod compose;
pub mod edc;
pub mod explore;
pub mod export;
pub mod mrclam;
pub mod plan;
pub mod propagate;
pub mod triplet;
pub mod world_arg;
pub mod worlds;

/// A command's failure, carrying the exit status the contract gives it.
#[derive(Debug)]
#[non_exhaustive]
pub enum CliError {
    /// Bad input: malformed JSON, non-finite numbers, wrong lengths, unknown ids,
    /// missing files, invalid worlds or options. Exit status 2.
    BadInput(String),
    /// The query is well formed but has no answer (for `plan`: no path). Exit status 3.
    NoSolution(String),
    /// Anything else (an I/O failure while writing results, an internal fault). Exit 1.
    Internal(anyhow::Error),
}

impl CliError {
    /// Shorthand for a [`CliError::BadInput`].
    pub fn bad(msg: impl Into<String>) -> Self {
        CliError::BadInput(msg.into())
    }

    /// The process exit status for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::BadInput(_) => 2,
            CliError::NoSolution(_) => 3,
            CliError::Internal(_) => 1,
        }
    }

    /// The one line printed on stderr.
    pub fn message(&self) -> String {
        match self {
            CliError::BadInput(m) => format!("error: {m}"),
            CliError::NoSolution(m) => format!("no solution: {m}"),
            CliError::Internal(e) => format!("internal error: {e:#}"),
        }
    }
}

impl From<qexplore::commands::CommandError> for CliError {
    fn from(e: qexplore::commands::CommandError) -> Self {
        match e {
            qexplore::commands::CommandError::BadInput(m) => CliError::BadInput(m),
            qexplore::commands::CommandError::Internal(m) => CliError::Internal(anyhow::anyhow!(m)),
            other => CliError::Internal(other.into()),
        }
    }
}

/// Is a `qmap` fault one of the input (exit 2)? All are: each names a bad number,
/// length, geometry, model, parameter or table (a table fault comes from the box, the
/// samples or the bytes given).
fn qmap_input(_: &qmap::error::QmapError) -> bool {
    true
}

/// Is a `topo_graph` fault one of the input (exit 2)? All are: each names a bad
/// geometry, parameter, query or id.
fn topo_input(_: &topo_graph::TopoError) -> bool {
    true
}

/// Is a planner fault one of the input (exit 2)? Bad numbers, parameters and ids are,
/// and so are the faults of the layers below that are; a solver failure is internal.
fn planner_input(e: &planner::PlannerError) -> bool {
    use planner::PlannerError as P;
    match e {
        P::NonFinite { .. } | P::InvalidParam { .. } | P::UnknownLandmark(_) => true,
        P::Topo(t) => topo_input(t),
        P::Qmap(q) => qmap_input(q),
        _ => false,
    }
}

impl From<eval::error::EvalError> for CliError {
    /// Input faults (a bad world, file, line or parameter, and the input faults of the
    /// crates below) exit 2; everything else, 1.
    fn from(e: eval::error::EvalError) -> Self {
        use eval::error::EvalError as E;
        let input = match &e {
            E::InvalidWorld { .. }
            | E::Parse(_)
            | E::Io { .. }
            | E::UnknownWorld { .. }
            | E::InvalidParam { .. }
            | E::NonFinite { .. }
            | E::File { .. }
            | E::Line { .. } => true,
            E::QmapAt { source, .. } => qmap_input(source),
            E::Planner(p) => planner_input(p),
            E::Qmap(q) => qmap_input(q),
            E::Topo(t) => topo_input(t),
            _ => false,
        };
        if input {
            CliError::BadInput(e.to_string())
        } else {
            CliError::Internal(e.into())
        }
    }
}

impl From<qmap::error::QmapError> for CliError {
    /// Input faults exit 2 (every `qmap` fault is one), others 1.
    fn from(e: qmap::error::QmapError) -> Self {
        if qmap_input(&e) {
            CliError::BadInput(e.to_string())
        } else {
            CliError::Internal(e.into())
        }
    }
}

impl From<anyhow::Error> for CliError {
    fn from(e: anyhow::Error) -> Self {
        CliError::Internal(e)
    }
}

/// Result of a command.
pub type CliResult = Result<(), CliError>;

/// Print one JSON document on stdout (pretty when stdout is a terminal), newline-terminated.
pub fn emit_json<T: serde::Serialize>(value: &T) -> CliResult {
    use std::io::IsTerminal;
    let stdout = std::io::stdout();
    let text = if stdout.is_terminal() {
        serde_json::to_string_pretty(value)
    } else {
        serde_json::to_string(value)
    }
    .map_err(|e| CliError::Internal(e.into()))?;
    let mut lock = stdout.lock();
    writeln!(lock, "{text}").map_err(|e| CliError::Internal(e.into()))?;
    lock.flush().map_err(|e| CliError::Internal(e.into()))
}

/// Read a file that must exist, naming it on failure (exit 2).
pub fn read_file(path: &Path) -> Result<String, CliError> {
    std::fs::read_to_string(path)
        .map_err(|e| CliError::bad(format!("cannot read {}: {e}", path.display())))
}

/// Parse JSON text into `T`, naming the source and the full path of the faulty field (or
/// serde's line/column for malformed JSON) on failure (exit 2).
pub fn parse_json<T: serde::de::DeserializeOwned>(text: &str, source: &str) -> Result<T, CliError> {
    eval::params::from_json_str(text).map_err(|e| CliError::bad(format!("{source}: {e}")))
}

/// Check that every number is finite, naming `field` if not (exit 2).
pub fn check_finite(field: &str, values: &[f64]) -> CliResult {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(CliError::bad(format!(
            "{field}[{i}] is not a finite number"
        ))),
    }
}
