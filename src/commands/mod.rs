//! The pure part of the command-line tool's commands: their input documents, the
//! validation that names each fault, and their output documents. The `qexplore` binary
//! and the Python module (`python/`) both call these functions, so the same input gives
//! the same output and the same error text in both.
//!
//! - [`triplet`]: single-triplet estimation (`qexplore triplet estimate`);
//! - [`propagate`]: triplet-graph files and their propagation (`qexplore propagate`),
//!   and the distribution check shared with composition.

pub mod propagate;
pub mod triplet;

/// Why a command failed: bad input (the command-line tool exits with status 2) or an
/// internal fault (status 1). The message names the field at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CommandError {
    /// Bad input: non-finite numbers, wrong lengths, degenerate triplets, bad options.
    #[error("{0}")]
    BadInput(String),
    /// Anything else (a fault of a layer below on well-formed input).
    #[error("{0}")]
    Internal(String),
}

impl CommandError {
    /// Shorthand for [`CommandError::BadInput`].
    pub fn bad(msg: impl Into<String>) -> Self {
        CommandError::BadInput(msg.into())
    }
}

impl From<qmap::error::QmapError> for CommandError {
    /// A `qmap` fault: bad input (each names the number, view or parameter at fault).
    fn from(e: qmap::error::QmapError) -> Self {
        CommandError::BadInput(e.to_string())
    }
}

/// Check that every number is finite, naming `field[i]` if not.
///
/// # Errors
/// [`CommandError::BadInput`] naming the first non-finite entry.
pub fn check_finite(field: &str, values: &[f64]) -> Result<(), CommandError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(CommandError::bad(format!(
            "{field}[{i}] is not a finite number"
        ))),
    }
}
