//! `qexplore bench triplet`: the seed's single-triplet experiment (see INTERFACE.md).

use super::{CliError, CliResult, emit_json, parse_json, read_file};
use qmap::estimate::{BenchConfig, EstimatorParams, Method, MethodSummary, run_bench};
use std::collections::BTreeMap;

/// Arguments of `qexplore bench triplet`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Number of random triplets.
    #[arg(long, default_value_t = 300)]
    trials: usize,
    /// Camera poses (views) per triplet.
    #[arg(long, default_value_t = 3)]
    views: usize,
    /// Azimuth noise σφ in degrees.
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
    noise_deg: f64,
    /// Heading noise σψ in degrees.
    #[arg(long, default_value_t = 5.0, allow_negative_numbers = true)]
    heading_noise_deg: f64,
    /// Master seed (per-trial seeds are derived from it).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Comma-separated subset of methods (full, fast, baseline).
    #[arg(long, value_delimiter = ',', default_value = "full,fast,baseline")]
    methods: Vec<String>,
    /// JSON file of estimator parameters (`qmap::estimate::EstimatorParams`; missing
    /// fields keep their defaults).
    #[arg(long)]
    params: Option<std::path::PathBuf>,
}

#[derive(serde::Serialize)]
struct Output {
    trials: usize,
    views: usize,
    noise_deg: f64,
    heading_noise_deg: f64,
    seed: u64,
    #[serde(flatten)]
    methods: BTreeMap<&'static str, MethodSummary>,
}

/// Run the subcommand.
pub fn run(args: Args) -> CliResult {
    for (name, v) in [
        ("--noise-deg", args.noise_deg),
        ("--heading-noise-deg", args.heading_noise_deg),
    ] {
        if !v.is_finite() || v < 0.0 {
            return Err(CliError::bad(format!(
                "{name} must be a finite number >= 0, got {v}"
            )));
        }
    }
    if args.trials == 0 {
        return Err(CliError::bad("--trials must be >= 1"));
    }
    let methods = args
        .methods
        .iter()
        .map(|m| m.trim().parse::<Method>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| CliError::bad(format!("--methods: {e}")))?;
    let params: EstimatorParams = match &args.params {
        Some(path) => parse_json(&read_file(path)?, &path.display().to_string())?,
        None => EstimatorParams::default(),
    };
    params
        .validate()
        .map_err(|e| CliError::bad(format!("--params: {e}")))?;
    let cfg = BenchConfig {
        params,
        trials: args.trials,
        views: args.views,
        noise_deg: args.noise_deg,
        heading_noise_deg: args.heading_noise_deg,
        seed: args.seed,
        methods,
        ..BenchConfig::default()
    };
    let rows = run_bench(&cfg).map_err(|e| CliError::bad(e.to_string()))?;
    emit_json(&Output {
        trials: cfg.trials,
        views: cfg.views,
        noise_deg: cfg.noise_deg,
        heading_noise_deg: cfg.heading_noise_deg,
        seed: cfg.seed,
        methods: rows.into_iter().map(|(m, s)| (m.name(), s)).collect(),
    })
}
