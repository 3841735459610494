//! `qexplore plan`: a collision-free path on a world's true obstacles (contract:
//! `docs/cli.md`).
//! The world may be a ROS map_server map (`--world map.yaml`, see [`super::world_arg`]).
//!
//! Builds a PRM (`topo_graph::prm`) over the world's bounds, with the polygons, the
//! landmark cylinders and the walls as obstacles and the robot disc's radius checked
//! exactly along every segment, and prints `{"path", "length", "elapsed_ms", ...}`.
//! A start or goal where the robot disc collides is bad input (exit 2); no path exit 3.

use std::time::Instant;

use serde::Serialize;
use topo_graph::collision::{DiscChecker, Point, ValidityChecker};
use topo_graph::error::TopoError;
use topo_graph::prm::{Prm, PrmParams};

use super::world_arg::WorldArgs;
use super::{CliError, CliResult, emit_json};

/// Arguments of `qexplore plan`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// `--world` (JSON world, built-in name or map_server YAML), `--landmarks`, `--start`
    /// (with a map_server map and no `--start`, the start is `--from`).
    #[command(flatten)]
    pub world: WorldArgs,
    /// Start position `X,Y` (metres).
    #[arg(long, allow_hyphen_values = true)]
    pub from: String,
    /// Goal position `X,Y` (metres).
    #[arg(long, allow_hyphen_values = true)]
    pub to: String,
    /// Seed of the roadmap sampler.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Roadmap size (valid samples).
    #[arg(long)]
    pub samples: Option<usize>,
}

#[derive(Serialize)]
struct Output {
    path: Vec<[f64; 2]>,
    length: f64,
    elapsed_ms: f64,
    world: String,
    seed: u64,
    robot_radius: f64,
    roadmap_nodes: usize,
    motion_checks: usize,
}

/// Parse `X,Y` into a finite point, naming the option on failure.
fn parse_xy(opt: &str, text: &str) -> Result<Point, CliError> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 2 {
        return Err(CliError::bad(format!(
            "--{opt}: expected X,Y (two numbers separated by a comma), got `{text}`"
        )));
    }
    let mut v = [0.0; 2];
    for (i, p) in parts.iter().enumerate() {
        v[i] = p
            .parse::<f64>()
            .map_err(|_| CliError::bad(format!("--{opt}: `{p}` is not a number")))?;
        if !v[i].is_finite() {
            return Err(CliError::bad(format!(
                "--{opt}: `{p}` is not a finite number"
            )));
        }
    }
    Ok(Point::new(v[0], v[1]))
}

/// Run `qexplore plan`.
pub fn run(args: Args) -> CliResult {
    let from = parse_xy("from", &args.from)?;
    let to = parse_xy("to", &args.to)?;
    let world = args.world.load_with_default_start(Some(eval::world::Pose {
        x: from.x,
        y: from.y,
        theta: 0.0,
    }))?;
    let obstacles = world
        .obstacle_set(true)
        .map_err(|e| CliError::bad(format!("--world: {e}")))?;
    let radius = world.robot.radius;
    let checker = DiscChecker::new(&obstacles, radius)
        .map_err(|e| CliError::bad(format!("robot.radius: {e}")))?;
    for (opt, p) in [("from", from), ("to", to)] {
        if !checker.is_valid(p) {
            let b = world.bounds;
            let why = if p.x < b[0] || p.x > b[2] || p.y < b[1] || p.y > b[3] {
                "is outside the world bounds".to_string()
            } else {
                format!(
                    "is in collision: the robot disc (radius {radius}) overlaps an obstacle, a landmark or a wall"
                )
            };
            return Err(CliError::bad(format!("--{opt} ({}, {}) {why}", p.x, p.y)));
        }
    }
    let mut params = PrmParams {
        seed: args.seed,
        ..PrmParams::default()
    };
    if let Some(n) = args.samples {
        if n == 0 {
            return Err(CliError::bad("--samples: must be at least 1"));
        }
        params.samples = n;
    }
    // Checked before any work (the only fields set from the command line).
    params
        .validate()
        .map_err(|e| CliError::bad(format!("--samples / --seed: {e}")))?;
    let t0 = Instant::now();
    let b = world.bounds;
    let mut prm = Prm::build(
        &checker,
        Point::new(b[0], b[1]),
        Point::new(b[2], b[3]),
        params,
    )
    .map_err(|e| CliError::bad(format!("roadmap: {e}")))?;
    let result = prm.plan(&checker, from, to);
    let elapsed_ms = t0.elapsed().as_secs_f64() * 1e3;
    let path = match result {
        Ok(p) => p,
        Err(TopoError::NoPath { reason }) => {
            return Err(CliError::NoSolution(format!(
                "no collision-free path from ({}, {}) to ({}, {}) in world `{}`: {reason}",
                from.x, from.y, to.x, to.y, world.name
            )));
        }
        Err(e @ (TopoError::StartInvalid { .. } | TopoError::GoalInvalid { .. })) => {
            return Err(CliError::bad(e.to_string()));
        }
        Err(e) => return Err(CliError::Internal(e.into())),
    };
    emit_json(&Output {
        path: path.points.iter().map(|p| [p.x, p.y]).collect(),
        length: path.length,
        elapsed_ms,
        world: world.name.clone(),
        seed: args.seed,
        robot_radius: radius,
        roadmap_nodes: prm.node_count(),
        motion_checks: prm.stats().motion_checks,
    })
}
