//! `qexplore mrclam`: the seed's MRCLAM table on a data set folder in the MRCLAM layout
//! (the UTIAS multi-robot data set, or one written by `qexplore export mrclam`).
//!
//! Reads `Barcodes.dat`, `Landmark_Groundtruth.dat` and robot N's odometry, measurement
//! and ground-truth files, integrates the odometry, takes every camera frame with at least
//! three landmarks as a view, estimates every triplet seen together and composes the rest
//! (`eval::mrclam::evaluate`), and prints one JSON document: `triplets`, `dmse`, `gmd`,
//! `entropy`, `gt_rating` (each `[p25, p50, p75]`), `brier`, `ece`, `log_score`,
//! `accuracy`, `failures`, a `uniform` row and a `composed` row with the same fields, and
//! the counts of dropped measurement rows. A malformed line exits 2 naming `FILE:LINE`.

use std::path::{Path, PathBuf};

use eval::mrclam::{Dataset, MrclamParams, evaluate};
use serde::Serialize;

use super::{CliError, CliResult, emit_json, parse_json, read_file};

/// Arguments of `qexplore mrclam`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The data set folder (holding Barcodes.dat, Landmark_Groundtruth.dat, RobotN_*.dat).
    #[arg(long)]
    pub dir: PathBuf,
    /// The robot (1–5).
    #[arg(long, default_value_t = 1)]
    pub robot: u32,
    /// Single-triplet estimator: posed (the default: the explorer's joint refinement with
    /// the dead-reckoned poses as priors, the best calibrated), fast (the seed's chain,
    /// geometry only), full (the chain with noise draws).
    #[arg(long)]
    pub method: Option<String>,
    /// Measurements used: bearing, or range-bearing (posed only).
    #[arg(long)]
    pub sensor: Option<String>,
    /// View poses: odometry (default) or groundtruth (isolates the estimator from drift).
    #[arg(long)]
    pub poses: Option<String>,
    /// JSON file of parameters (`eval::mrclam::MrclamParams`; missing fields keep their
    /// defaults; the flags override it).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Seed of the estimators' random draws.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Also print every estimated triplet (`per_triplet`).
    #[arg(long)]
    pub triplets: bool,
}

#[derive(Serialize)]
struct Output<'a> {
    dir: String,
    #[serde(flatten)]
    report: &'a eval::mrclam::MrclamReport,
    elapsed_ms: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    per_triplet: Option<&'a [eval::mrclam::TripletResult]>,
}

fn load_params(path: Option<&Path>) -> Result<MrclamParams, CliError> {
    let Some(p) = path else {
        return Ok(MrclamParams::default());
    };
    let text = read_file(p)?;
    parse_json(&text, &format!("--params {}", p.display()))
}

/// Run `qexplore mrclam`.
pub fn run(args: Args) -> CliResult {
    let mut params = load_params(args.params.as_deref())?;
    let bad = |opt: &str, e: eval::error::EvalError| CliError::bad(format!("--{opt}: {e}"));
    if let Some(m) = &args.method {
        params.method = m.parse().map_err(|e| bad("method", e))?;
    }
    if let Some(s) = &args.sensor {
        params.sensor = s.parse().map_err(|e| bad("sensor", e))?;
    }
    if let Some(p) = &args.poses {
        params.poses = match p.as_str() {
            "odometry" => eval::mrclam::PoseSource::Odometry,
            "groundtruth" => eval::mrclam::PoseSource::Groundtruth,
            _ => {
                return Err(CliError::bad(format!(
                    "--poses: `{p}` is not one of odometry, groundtruth"
                )));
            }
        };
    }
    if let Some(s) = args.seed {
        params.seed = s;
    }
    params.validate().map_err(CliError::from)?;
    let t0 = std::time::Instant::now();
    let ds = Dataset::open(&args.dir).map_err(CliError::from)?;
    let log = ds.robot(args.robot).map_err(CliError::from)?;
    let report = evaluate(&ds, &log, &params).map_err(CliError::from)?;
    emit_json(&Output {
        dir: args.dir.display().to_string(),
        report: &report,
        elapsed_ms: t0.elapsed().as_secs_f64() * 1e3,
        per_triplet: args.triplets.then_some(&report.per_triplet[..]),
    })
}
