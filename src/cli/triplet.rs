//! `qexplore triplet ...`: single-triplet estimation (contract: `docs/cli.md`).

use super::{CliError, CliResult, emit_json, parse_json, read_file};
use qexplore::commands::triplet::{TripletInput, estimate_triplet};
use qmap::estimate::Method;
use std::path::PathBuf;

/// Estimation method on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum MethodArg {
    /// Sample-based with the motion model.
    Full,
    /// Geometry-only fast approximation.
    Fast,
    /// Each view alone, product fusion (Padgett-style).
    Baseline,
}

impl From<MethodArg> for Method {
    fn from(m: MethodArg) -> Method {
        match m {
            MethodArg::Full => Method::Full,
            MethodArg::Fast => Method::Fast,
            MethodArg::Baseline => Method::Baseline,
        }
    }
}

/// Subcommands of `qexplore triplet`.
#[derive(Debug, clap::Subcommand)]
pub enum Cmd {
    /// Estimate P(state of C in the AB frame) from views of A, B, C.
    Estimate {
        /// Input JSON: `{"views": [{"a", "b", "c", "heading"}], "azimuth_noise_deg",
        /// "heading_noise_deg"}` (noise defaults 2 and 5; optional `params`).
        #[arg(long)]
        input: PathBuf,
        /// Estimation method.
        #[arg(long, value_enum, default_value = "full")]
        method: MethodArg,
        /// Seed of every random draw.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

/// Run the subcommand.
pub fn run(cmd: Cmd) -> CliResult {
    let Cmd::Estimate {
        input,
        method,
        seed,
    } = cmd;
    let text = read_file(&input)?;
    let inp: TripletInput = parse_json(&text, &input.display().to_string())?;
    let out = estimate_triplet(&inp, method.into(), seed).map_err(CliError::from)?;
    emit_json(&out)
}
