//! `qexplore bench triplet`: the seed's single-triplet experiment (contract:
//! `docs/cli.md`).

use super::{CliError, CliResult, emit_json, parse_json, read_file};
use qmap::estimate::{EstimatorParams, Method};
use qmap::gold::GoldParams;
use qmap::triplet_bench::{BenchConfig, GoldSummary, MethodSummary, run_bench_report};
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
    /// Also score the exact posterior (`qmap::gold`) on the first N trials (3 views only;
    /// about 1 s per trial and thread at the default draws). 0: no `gold` row.
    #[arg(long, default_value_t = 0)]
    gold_trials: usize,
    /// Pushforward draws per trial of the exact posterior.
    #[arg(long, default_value_t = GoldParams::default().draws)]
    gold_draws: usize,
    /// Grid points on the first locus of the exact posterior's root search.
    #[arg(long, default_value_t = GoldParams::default().grid)]
    gold_grid: usize,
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
    /// The exact posterior on the first `gold.trials` trials.
    #[serde(skip_serializing_if = "Option::is_none")]
    gold: Option<GoldSummary>,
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
    if args.gold_trials > args.trials {
        return Err(CliError::bad(format!(
            "--gold-trials ({}) must be at most --trials ({})",
            args.gold_trials, args.trials
        )));
    }
    if args.gold_trials > 0 && args.views != 3 {
        return Err(CliError::bad("--gold-trials needs --views 3"));
    }
    let region = BenchConfig::default().region;
    let gold = GoldParams {
        draws: args.gold_draws,
        grid: args.gold_grid,
        scene_box: [region[1] - region[0], region[3] - region[2]],
        ..GoldParams::default()
    };
    gold.validate()
        .map_err(|e| CliError::bad(format!("--gold-draws / --gold-grid: {e}")))?;
    let cfg = BenchConfig {
        gold_trials: args.gold_trials,
        gold,
        params,
        trials: args.trials,
        views: args.views,
        noise_deg: args.noise_deg,
        heading_noise_deg: args.heading_noise_deg,
        seed: args.seed,
        methods,
        ..BenchConfig::default()
    };
    let report = run_bench_report(&cfg)?;
    emit_json(&Output {
        trials: cfg.trials,
        views: cfg.views,
        noise_deg: cfg.noise_deg,
        heading_noise_deg: cfg.heading_noise_deg,
        seed: cfg.seed,
        methods: report
            .methods
            .into_iter()
            .map(|(m, s)| (m.name(), s))
            .collect(),
        gold: report.gold,
    })
}
