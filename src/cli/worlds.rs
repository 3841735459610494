//! `qexplore worlds generate`: write a generated world (`eval::worldgen`) as a world
//! file and print `{"world", "kind", "seed", "size", "bounds", "landmarks", "obstacles",
//! "reachable_landmarks", "out"}` on stdout. `reachable_landmarks` counts the landmarks
//! that the robot can drive to see (`eval::reach::reachable_landmarks` on a 0.1 m grid);
//! for a generated world it equals `landmarks`. Optional pictures of the world (`--svg`,
//! `--png`) use the map renderer with the start marked. Bad input (unknown kind, size
//! outside 8–60 m, bad parameters, an unwritable output) exits 2 with one line.

use std::path::{Path, PathBuf};

use eval::plot::{MapPlot, map_png, map_svg};
use eval::world::World;
use eval::worldgen::{GRID_CELL, GenParams, MAX_SIZE, MIN_SIZE, WorldKind, generate_with};
use serde::Serialize;

use super::{CliError, CliResult, emit_json, parse_json, read_file};

/// Subcommands of `qexplore worlds`.
#[derive(Debug, clap::Subcommand)]
pub enum Cmd {
    /// Generate a world file of a given kind from a seed.
    Generate(GenerateArgs),
}

/// Arguments of `qexplore worlds generate`.
#[derive(Debug, clap::Args)]
pub struct GenerateArgs {
    /// Layout kind: maze, rooms, loop, corridor, clutter or open.
    #[arg(long)]
    pub kind: String,
    /// Seed of the generator (same seed, same world).
    #[arg(long)]
    pub seed: u64,
    /// Longer side of the world in metres (8 to 60). Default: per kind (maze 16,
    /// rooms 20, loop 20, corridor 24, clutter 16, open 12).
    #[arg(long, allow_hyphen_values = true)]
    pub size: Option<f64>,
    /// JSON file of generator parameters (`eval::worldgen::GenParams`: min_passage,
    /// landmark_area, ...; missing fields keep their defaults; --kind, --seed and --size
    /// override it).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Output world file (JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// Also draw the world as SVG to this file.
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Also draw the world as PNG (no text) to this file.
    #[arg(long)]
    pub png: Option<PathBuf>,
}

#[derive(Serialize)]
struct Summary<'a> {
    world: &'a str,
    kind: WorldKind,
    seed: u64,
    size: f64,
    bounds: [f64; 4],
    landmarks: usize,
    obstacles: usize,
    reachable_landmarks: usize,
    out: String,
}

/// Run a `qexplore worlds` subcommand.
pub fn run(cmd: Cmd) -> CliResult {
    match cmd {
        Cmd::Generate(a) => generate(a),
    }
}

fn write(path: &Path, bytes: &[u8], opt: &str) -> CliResult {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| CliError::bad(format!("--{opt} {}: {e}", path.display())))?;
    }
    std::fs::write(path, bytes)
        .map_err(|e| CliError::bad(format!("--{opt} {}: cannot write: {e}", path.display())))
}

fn generate(a: GenerateArgs) -> CliResult {
    let mut params: GenParams = match &a.params {
        Some(p) => parse_json(&read_file(p)?, &p.display().to_string())?,
        None => GenParams::default(),
    };
    params.kind = a
        .kind
        .parse::<WorldKind>()
        .map_err(|e| CliError::bad(format!("--kind: {e}")))?;
    params.seed = a.seed;
    if let Some(s) = a.size {
        if !(s.is_finite() && (MIN_SIZE..=MAX_SIZE).contains(&s)) {
            return Err(CliError::bad(format!(
                "--size: must be between {MIN_SIZE} and {MAX_SIZE} metres, got {s}"
            )));
        }
        params.size = Some(s);
    }
    params.validate().map_err(CliError::from)?;
    let world = generate_with(&params).map_err(CliError::from)?;
    let reachable = eval::reach::reachable_landmarks(&world, world.robot.radius, GRID_CELL)
        .map_err(|e| CliError::Internal(e.into()))?;
    let text = serde_json::to_string_pretty(&world).map_err(|e| CliError::Internal(e.into()))?;
    write(&a.out, format!("{text}\n").as_bytes(), "out")?;
    if a.svg.is_some() || a.png.is_some() {
        draw(&world, a.svg.as_deref(), a.png.as_deref())?;
    }
    emit_json(&Summary {
        world: &world.name,
        kind: params.kind,
        seed: params.seed,
        size: params.size(),
        bounds: world.bounds,
        landmarks: world.landmarks.len(),
        obstacles: world.obstacles.len(),
        reachable_landmarks: reachable.len(),
        out: a.out.display().to_string(),
    })
}

/// The world picture: obstacles, landmarks (hollow: nothing observed) and the start.
fn draw(world: &World, svg: Option<&Path>, png: Option<&Path>) -> CliResult {
    let start = [[world.start.x, world.start.y, world.start.theta]];
    let plot = MapPlot {
        world,
        trajectory: &start,
        tfg_edges: &[],
        landmark_knowledge: Default::default(),
        observed: &[],
        title: format!(
            "{}: {} landmarks, {} obstacles",
            world.name,
            world.landmarks.len(),
            world.obstacles.len()
        ),
    };
    if let Some(path) = svg {
        let text = map_svg(&plot).map_err(|e| CliError::Internal(e.into()))?;
        write(path, text.as_bytes(), "svg")?;
    }
    if let Some(path) = png {
        // Check writability first so that an unwritable path is bad input, not a
        // renderer fault.
        write(path, b"", "png")?;
        map_png(&plot, path).map_err(|e| CliError::Internal(e.into()))?;
    }
    Ok(())
}
