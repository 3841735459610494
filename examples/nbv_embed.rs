//! Embedding the next-best-view planner in a host loop, without the `eval` simulator.
//!
//! The "host" here is a hand-written robot: exact unicycle kinematics, noisy odometry of
//! the same form as the planner's model, and an omnidirectional range–bearing sensor with
//! line-of-sight through the known obstacles. Each cycle the host hands the planner its
//! odometry and detections and executes the velocity command it gets back.
//!
//! Run: `cargo run --release --example nbv_embed`

use nalgebra::Matrix3;
use planner::belief::{Observation, Odometry};
use planner::candidates::Frontier;
use planner::geom::wrap_angle;
use planner::nbv::{CycleInput, NbvPlanner, PlannerParams};
use planner::pursuit::unicycle_step;
use planner::{PlannerError, Pose2};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use topo_graph::{ObstacleSet, Point, Vector};

fn main() -> Result<(), PlannerError> {
    let bounds = [0.0, 0.0, 12.0, 10.0];
    let landmarks: Vec<(u32, [f64; 2])> = vec![
        (1, [2.0, 2.0]),
        (2, [5.0, 1.5]),
        (3, [9.5, 2.5]),
        (4, [10.0, 7.5]),
        (5, [6.5, 8.5]),
        (6, [2.5, 8.0]),
        (7, [4.0, 5.0]),
        (8, [8.0, 5.0]),
    ];
    let mut obstacles = ObstacleSet::new();
    let wall = [[5.5, 3.5], [6.5, 3.5], [6.5, 6.5], [5.5, 6.5]].map(|p| Point::new(p[0], p[1]));
    obstacles
        .add_polygon(&wall)
        .map_err(|e| PlannerError::Topo(e.to_string()))?;

    let start = Pose2::new(1.0, 5.0, 0.0);
    let params = PlannerParams::default();
    let sensor = params.belief.sensor;
    let odo_noise = params.belief.odometry;
    let mut planner = NbvPlanner::new(
        start,
        Matrix3::from_diagonal(&nalgebra::Vector3::new(1e-4, 1e-4, 1e-5)),
        bounds,
        params,
    )?;
    planner.set_obstacles(obstacles.clone())?;
    // The host's frontier list (a TFG would supply it); visited frontiers are dropped.
    let mut frontiers = vec![Frontier {
        position: [10.5, 9.0],
        size: 2.0,
    }];
    planner.set_frontiers(frontiers.clone())?;

    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut truth = start;
    let mut odo = None;
    let dt = 0.1;
    let mut decisions = 0;
    for tick in 0..2000 {
        // Sense: every landmark within range with a clear line of sight.
        let mut obs = Vec::new();
        for &(id, l) in &landmarks {
            let (dx, dy) = (l[0] - truth.x, l[1] - truth.y);
            let r = dx.hypot(dy);
            if r > sensor.max_range {
                continue;
            }
            let hit =
                obstacles.ray_cast(Point::new(truth.x, truth.y), Vector::new(dx, dy), r - 0.1);
            if hit.is_some() {
                continue;
            }
            let nb: f64 = StandardNormal.sample(&mut rng);
            let nr: f64 = StandardNormal.sample(&mut rng);
            obs.push(Observation {
                id,
                bearing: wrap_angle(dy.atan2(dx) - truth.theta + sensor.bearing_sigma * nb),
                range: Some(r + sensor.range_sigma * nr),
            });
        }
        let out = planner.cycle(CycleInput {
            odometry: odo,
            observations: &obs,
            host_pose: None,
            dt,
        })?;
        if out.replanned {
            decisions += 1;
            if let Some(best) = out.ranked.first() {
                eprintln!(
                    "t={:5.1}s goal ({:5.2}, {:5.2}) score {:6.3} = info {:.3} (seen {} triplets, composed {:.3}, explore {:.3}) − collision {:?} − path {:.2} m",
                    tick as f64 * dt,
                    best.pose.x,
                    best.pose.y,
                    best.score,
                    best.gain.observed,
                    best.gain.triplets_seen,
                    best.gain.composed,
                    best.gain.explore,
                    best.collision,
                    best.path_cost
                );
            }
        }
        if out.done {
            eprintln!("exploration complete at t={:.1}s", tick as f64 * dt);
            break;
        }
        if let Some(e) = planner.last_failure() {
            eprintln!("planning stopped: {e}");
            break;
        }
        let before = frontiers.len();
        frontiers.retain(|f| (f.position[0] - truth.x).hypot(f.position[1] - truth.y) > 1.0);
        if frontiers.len() != before {
            planner.set_frontiers(frontiers.clone())?;
        }
        // Act: execute the command, measure odometry.
        let next = unicycle_step(truth, out.command.v, out.command.omega, dt);
        let ds = (next.x - truth.x).hypot(next.y - truth.y);
        let dth = wrap_angle(next.theta - truth.theta);
        let q = odo_noise.covariance(Odometry { ds, dtheta: dth });
        let a: f64 = StandardNormal.sample(&mut rng);
        let b: f64 = StandardNormal.sample(&mut rng);
        odo = Some(Odometry {
            ds: ds + q[(0, 0)].sqrt() * a,
            dtheta: dth + q[(1, 1)].sqrt() * b,
        });
        truth = next;
    }
    let est = planner.belief().pose();
    println!(
        "{} decisions; {} triplets with views; true pose ({:.2}, {:.2}), estimate ({:.2}, {:.2}); {} landmarks mapped",
        decisions,
        planner.triplets().records.len(),
        truth.x,
        truth.y,
        est.x,
        est.y,
        planner.belief().landmark_count()
    );
    Ok(())
}
