//! `qexplore compose-table`: print the default composition table, or regenerate one.

use std::path::PathBuf;

use qmap::compose::{CompositionTable, DEFAULT_BOX, TableParams, default_table};
use serde::Serialize;

use super::{CliError, CliResult, emit_json};

/// Arguments of `qexplore compose-table`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Samples per (AB:C, BC:D) state pair; without it (and without --box) the library's
    /// default table is printed.
    #[arg(long)]
    pub samples: Option<u32>,
    /// Seed of the per-pair random streams (used when regenerating).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Sampling box XMIN,XMAX,YMIN,YMAX in baselines (default -2,2,-2,3).
    #[arg(
        long = "box",
        value_name = "XMIN,XMAX,YMIN,YMAX",
        allow_hyphen_values = true
    )]
    pub bbox: Option<String>,
    /// Also write the compact binary form (the format of qmap/data/compose_table.bin).
    #[arg(long, value_name = "FILE")]
    pub write_bin: Option<PathBuf>,
    /// Also estimate an independent reference table with this many samples per pair (seed
    /// + 1) and report the mean total-variation distance per row to it (`tv_check`).
    #[arg(long, value_name = "N")]
    pub tv_against_samples: Option<u32>,
}

#[derive(Serialize)]
struct TvCheck {
    samples: u32,
    seed: u64,
    mean_tv: f64,
    max_tv: f64,
}

#[derive(Serialize)]
struct Out {
    #[serde(rename = "box")]
    bbox: [f64; 4],
    samples: u32,
    seed: u64,
    nonzeros: usize,
    elapsed_ms: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    tv_check: Option<TvCheck>,
    table: Vec<Vec<Vec<f64>>>,
}

fn parse_box(s: &str) -> Result<[f64; 4], CliError> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 4 {
        return Err(CliError::bad(format!(
            "--box needs four comma-separated numbers XMIN,XMAX,YMIN,YMAX, got `{s}`"
        )));
    }
    let mut b = [0.0; 4];
    for (i, p) in parts.iter().enumerate() {
        b[i] = p
            .trim()
            .parse::<f64>()
            .map_err(|_| CliError::bad(format!("--box value {} (`{p}`) is not a number", i + 1)))?;
    }
    super::check_finite("--box", &b)?;
    if !(b[0] < b[1] && b[2] < b[3]) {
        return Err(CliError::bad(format!(
            "--box must have XMIN < XMAX and YMIN < YMAX, got {b:?}"
        )));
    }
    Ok(b)
}

/// Run the subcommand.
pub fn run(args: Args) -> CliResult {
    let t0 = std::time::Instant::now();
    let bbox = match &args.bbox {
        Some(s) => Some(parse_box(s)?),
        None => None,
    };
    let generated;
    let table: &CompositionTable = if args.samples.is_none() && bbox.is_none() {
        default_table()
    } else {
        let samples = args.samples.unwrap_or(TableParams::default().samples);
        if samples == 0 {
            return Err(CliError::bad("--samples must be at least 1"));
        }
        let params = TableParams {
            samples,
            seed: args.seed,
            bbox: bbox.unwrap_or(DEFAULT_BOX),
        };
        generated = CompositionTable::generate(&params).map_err(CliError::from)?;
        &generated
    };
    let elapsed_ms = t0.elapsed().as_secs_f64() * 1e3;
    if let Some(path) = &args.write_bin {
        std::fs::write(path, table.to_bytes())
            .map_err(|e| CliError::bad(format!("cannot write {}: {e}", path.display())))?;
    }
    let tv_check = match args.tv_against_samples {
        None => None,
        Some(0) => return Err(CliError::bad("--tv-against-samples must be at least 1")),
        Some(n) => {
            let seed = table.seed().wrapping_add(1);
            let reference = CompositionTable::generate(&TableParams {
                samples: n,
                seed,
                bbox: table.bbox(),
            })
            .map_err(CliError::from)?;
            Some(TvCheck {
                samples: n,
                seed,
                mean_tv: table.mean_tv(&reference),
                max_tv: table.max_tv(&reference),
            })
        }
    };
    emit_json(&Out {
        bbox: table.bbox(),
        samples: table.samples(),
        seed: table.seed(),
        nonzeros: table.nnz(),
        elapsed_ms,
        tv_check,
        table: table.nested(),
    })
}
