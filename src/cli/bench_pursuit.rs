//! `qexplore bench pursuit`: the regulated pure-pursuit controller on the reference paths
//! (straight, L-turn, S-curve, hairpin) at 0.5 m/s.

use super::{CliError, CliResult, emit_json};
use eval::sim::{Command, Sim, SimParams};
use eval::world::{Pose, RobotSpec, SensorSpec, World};
use planner::Pose2;
use planner::pursuit::{NoObstacles, PursuitParams, reference_paths, track_path};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;

/// Arguments of this subcommand.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Seed of the actuation noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Relative standard deviation of the executed forward speed (actuation noise).
    #[arg(long, default_value_t = 0.02)]
    pub speed_noise: f64,
    /// Standard deviation of the executed yaw rate (rad/s).
    #[arg(long, default_value_t = 0.02)]
    pub yaw_noise: f64,
    /// Simulator tick (s).
    #[arg(long, default_value_t = 0.1)]
    pub dt: f64,
}

#[derive(Serialize)]
struct Row {
    name: String,
    rms_cross_track: f64,
    max_cross_track: f64,
    time_to_goal: Option<f64>,
    goal_oscillations: usize,
    final_goal_distance: f64,
    completed: bool,
}

#[derive(Serialize)]
struct Out {
    paths: Vec<Row>,
    speed: f64,
    dt: f64,
    plant: &'static str,
    seed: u64,
}

/// Run the subcommand.
pub fn run(args: Args) -> CliResult {
    super::check_finite(
        "--speed-noise/--yaw-noise/--dt",
        &[args.speed_noise, args.yaw_noise, args.dt],
    )?;
    if args.dt <= 0.0 || args.speed_noise < 0.0 || args.yaw_noise < 0.0 {
        return Err(CliError::bad("--dt must be > 0 and the noise levels >= 0"));
    }
    let params = PursuitParams::default();
    let sv = Normal::new(0.0, args.speed_noise)
        .map_err(|e| CliError::bad(format!("--speed-noise: {e}")))?;
    let sw =
        Normal::new(0.0, args.yaw_noise).map_err(|e| CliError::bad(format!("--yaw-noise: {e}")))?;
    let mut rows = Vec::new();
    for (i, rp) in reference_paths().into_iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(args.seed.wrapping_mul(31).wrapping_add(i as u64));
        let p0 = rp.points[0];
        let p1 = rp.points[1];
        let start = Pose2::new(p0[0], p0[1], (p1[1] - p0[1]).atan2(p1[0] - p0[0]));
        let world = World {
            name: format!("pursuit-{}", rp.name),
            bounds: [-10.0, -10.0, 20.0, 20.0],
            landmarks: Vec::new(),
            obstacles: Vec::new(),
            start: Pose {
                x: start.x,
                y: start.y,
                theta: start.theta,
            },
            robot: RobotSpec::default(),
            sensor: SensorSpec::default(),
        };
        let sim_params = SimParams {
            dt: args.dt,
            ..SimParams::default()
        };
        let mut sim = Sim::new(&world, sim_params, args.seed)
            .map_err(|e| CliError::Internal(anyhow::anyhow!("simulator: {e}")))?;
        let mut plant = |_p: Pose2, v: f64, w: f64, _dt: f64| {
            let (v, w) = if v == 0.0 && w == 0.0 {
                (0.0, 0.0)
            } else {
                (v * (1.0 + sv.sample(&mut rng)), w + sw.sample(&mut rng))
            };
            sim.step(Command { v, omega: w });
            let q = sim.pose();
            Pose2::new(q.x, q.y, q.theta)
        };
        let r = track_path(
            &rp,
            &params,
            start,
            args.dt,
            120.0,
            &mut plant,
            &NoObstacles,
        )
        .map_err(|e| CliError::Internal(anyhow::anyhow!("{e}")))?;
        rows.push(Row {
            completed: r.time_to_goal.is_some(),
            name: r.name,
            rms_cross_track: r.rms_cross_track,
            max_cross_track: r.max_cross_track,
            time_to_goal: r.time_to_goal,
            goal_oscillations: r.goal_oscillations,
            final_goal_distance: r.final_goal_distance,
        });
    }
    emit_json(&Out {
        paths: rows,
        speed: params.max_speed,
        dt: args.dt,
        plant: "eval::sim unicycle (exact arc integration) with actuation noise",
        seed: args.seed,
    })
}
