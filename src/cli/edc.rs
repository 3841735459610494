//! `qexplore edc ...` (being written; see INTERFACE.md).

use super::{CliError, CliResult};

/// Subcommands of `qexplore edc`.
#[derive(Debug, clap::Subcommand)]
pub enum Cmd {
    /// (being written)
    Placeholder,
}

/// Run the subcommand.
pub fn run(_cmd: Cmd) -> CliResult {
    Err(CliError::Internal(anyhow::anyhow!(
        "`edc` is not available in this build yet"
    )))
}
