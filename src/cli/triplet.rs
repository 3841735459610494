//! `qexplore triplet ...` (being written; see INTERFACE.md).

use super::{CliError, CliResult};

/// Subcommands of `qexplore triplet`.
#[derive(Debug, clap::Subcommand)]
pub enum Cmd {
    /// (being written)
    Placeholder,
}

/// Run the subcommand.
pub fn run(_cmd: Cmd) -> CliResult {
    Err(CliError::Internal(anyhow::anyhow!(
        "`triplet` is not available in this build yet"
    )))
}
