//! `qexplore export`: write files in other tools' formats.
//!
//! - `export map`: a world's true obstacles as a ROS map_server map (`DIR/map.yaml`,
//!   `DIR/map.pgm`, see `eval::mapserver`) and its landmarks as `DIR/landmarks.json`, the
//!   three inputs of `--world DIR/map.yaml --landmarks DIR/landmarks.json --start ...`.
//! - `export mrclam`: a synthetic data set in the MRCLAM layout from the simulator
//!   (`eval::mrclam::export_synthetic`), readable by `qexplore mrclam`.
//!
//! Each prints one JSON summary; bad input exits 2.

use std::path::{Path, PathBuf};

use eval::mapserver::{OccupancyRaster, landmarks_json, write_map_server};
use eval::mrclam::{ExportParams, export_synthetic};
use serde::Serialize;

use super::explore::prepare_out_dir;
use super::world_arg::WorldArgs;
use super::{CliError, CliResult, emit_json, parse_json, read_file};

/// `qexplore export` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Cmd {
    /// A world's obstacles as a ROS map_server map plus its landmark list.
    Map(MapArgs),
    /// A synthetic data set in the MRCLAM layout, driven in the simulator.
    Mrclam(MrclamArgs),
}

/// Arguments of `qexplore export map`.
#[derive(Debug, clap::Args)]
pub struct MapArgs {
    /// The world to rasterise.
    #[command(flatten)]
    pub world: WorldArgs,
    /// Cell size (metres).
    #[arg(long, default_value_t = 0.05)]
    pub resolution: f64,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
}

/// Arguments of `qexplore export mrclam`.
#[derive(Debug, clap::Args)]
pub struct MrclamArgs {
    /// The world to drive in (at most 15 landmarks).
    #[command(flatten)]
    pub world: WorldArgs,
    /// Output directory (the data set folder).
    #[arg(long)]
    pub out: PathBuf,
    /// JSON file of export parameters (`eval::mrclam::ExportParams`; missing fields keep
    /// their defaults; the flags below override it).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Seed of the walk and of every noise draw.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Length of the log (simulated seconds).
    #[arg(long)]
    pub duration: Option<f64>,
}

/// Run `qexplore export`.
pub fn run(cmd: Cmd) -> CliResult {
    match cmd {
        Cmd::Map(a) => run_map(a),
        Cmd::Mrclam(a) => run_mrclam(a),
    }
}

#[derive(Serialize)]
struct MapOut {
    yaml: String,
    image: String,
    landmarks: String,
    width: usize,
    height: usize,
    resolution: f64,
    free_cells: usize,
    occupied_cells: usize,
    start: String,
}

fn run_map(a: MapArgs) -> CliResult {
    let world = a.world.load()?;
    let raster = OccupancyRaster::from_world(&world, a.resolution)
        .map_err(|e| CliError::bad(format!("--resolution: {e}")))?;
    prepare_out_dir(&a.out)?;
    let yaml = a.out.join("map.yaml");
    write_map_server(&yaml, &raster).map_err(|e| CliError::Internal(e.into()))?;
    let lm = a.out.join("landmarks.json");
    std::fs::write(&lm, landmarks_json(&world))
        .map_err(|e| CliError::Internal(anyhow::anyhow!("writing {}: {e}", lm.display())))?;
    let counts = raster.counts();
    let s = world.start;
    emit_json(&MapOut {
        yaml: yaml.display().to_string(),
        image: a.out.join("map.pgm").display().to_string(),
        landmarks: lm.display().to_string(),
        width: raster.width,
        height: raster.height,
        resolution: raster.resolution,
        free_cells: counts[0],
        occupied_cells: counts[1],
        start: format!("{},{},{}", s.x, s.y, s.theta),
    })
}

fn load_export_params(path: Option<&Path>) -> Result<ExportParams, CliError> {
    let Some(p) = path else {
        return Ok(ExportParams::default());
    };
    let text = read_file(p)?;
    parse_json(&text, &format!("--params {}", p.display()))
}

fn run_mrclam(a: MrclamArgs) -> CliResult {
    let world = a.world.load()?;
    let mut params = load_export_params(a.params.as_deref())?;
    if let Some(s) = a.seed {
        params.seed = s;
    }
    if let Some(d) = a.duration {
        params.duration_s = d;
    }
    params
        .validate()
        .map_err(|e| CliError::bad(format!("export parameters: {e}")))?;
    prepare_out_dir(&a.out)?;
    let summary = export_synthetic(&world, &params, &a.out).map_err(|e| match e {
        eval::error::EvalError::File { .. } => CliError::Internal(e.into()),
        other => CliError::bad(format!("--world: {other}")),
    })?;
    emit_json(&summary)
}
