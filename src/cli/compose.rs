//! `qexplore compose` (being written; see INTERFACE.md).

use super::{CliError, CliResult};

/// Arguments of this subcommand.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run the subcommand.
pub fn run(_args: Args) -> CliResult {
    Err(CliError::Internal(anyhow::anyhow!(
        "`compose` is not available in this build yet"
    )))
}
