//! The topological feature graph after a scripted drive through the built-in office world
//! (the simulator's range scanner, 180 beams, 2 cm range noise): its size against a 0.05 m
//! occupancy grid, and whether paths a PRM plans on the TFG alone are collision-free in
//! the true world.

use eval::sim::{Command, Sim, SimParams, wrap_angle};
use eval::world::World;
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use topo_graph::collision::{DiscChecker, Point, ValidityChecker};
use topo_graph::prm::{Prm, PrmParams};
use topo_graph::tfg::{Tfg, TfgParams};

/// Rooms and corridor of the office, visited in this order.
const ROUTE: &[(f64, f64)] = &[
    (2.5, 5.0),
    (2.5, 2.0),
    (1.0, 1.0),
    (4.5, 1.5),
    (2.5, 5.0),
    (8.0, 5.0),
    (8.0, 2.0),
    (6.5, 1.0),
    (9.8, 1.5),
    (8.0, 5.0),
    (13.5, 5.0),
    (13.5, 2.0),
    (11.8, 1.0),
    (15.0, 1.5),
    (13.5, 5.0),
    (12.5, 5.0),
    (12.5, 8.0),
    (9.5, 8.5),
    (15.0, 8.8),
    (12.5, 5.0),
    (3.5, 5.0),
    (3.5, 8.0),
    (1.0, 8.8),
    (6.8, 8.5),
    (3.5, 5.0),
];

pub struct Drive {
    pub world: World,
    pub tfg: Tfg,
    pub visited: Vec<Point>,
    pub collisions: usize,
}

/// Drive the route (each leg planned by the PRM on the true world with a 0.1 m margin and
/// followed by a turn-then-go controller), scanning every 5 ticks. `odometry_pose`
/// chooses the pose estimate given to the TFG: dead reckoning or the true pose.
pub fn drive(odometry_pose: bool) -> Drive {
    let world = World::builtin("office").expect("office world");
    let truth = world.obstacle_set(true).unwrap();
    let r = world.robot.radius;
    let planning = DiscChecker::new(&truth, r + 0.1).unwrap();
    let b = world.bounds;
    let mut prm = Prm::build(
        &planning,
        Point::new(b[0], b[1]),
        Point::new(b[2], b[3]),
        PrmParams::default(),
    )
    .unwrap();
    let mut sim = Sim::new(&world, SimParams::default(), 11).unwrap();
    let mut tfg = Tfg::new(TfgParams::default()).unwrap();
    tfg.set_bounds(world.bounds).unwrap();
    for l in &world.landmarks {
        tfg.set_landmark(l.id as u64, l.position(), l.radius)
            .unwrap();
    }
    let mut visited = Vec::new();
    let mut tick = 0usize;
    for &(gx, gy) in ROUTE {
        let here = sim.pose();
        let path = prm
            .plan(&planning, Point::new(here.x, here.y), Point::new(gx, gy))
            .expect("route leg");
        for target in path.points.iter().skip(1) {
            for _ in 0..2000 {
                let pose = sim.pose();
                let d = Point::new(pose.x, pose.y) - target;
                if d.norm() < 0.05 {
                    break;
                }
                let err = wrap_angle((-d.y).atan2(-d.x) - pose.theta);
                let omega = (3.0 * err).clamp(-world.robot.max_yaw_rate, world.robot.max_yaw_rate);
                let v = if err.abs() < 0.05 {
                    world.robot.max_speed.min(d.norm() / 0.1 * 0.5)
                } else {
                    0.0
                };
                sim.step(Command { v, omega });
                tick += 1;
                if tick.is_multiple_of(5) {
                    let scan = sim.scan();
                    let est = if odometry_pose {
                        sim.odom_pose()
                    } else {
                        sim.pose()
                    };
                    tfg.integrate_scan(
                        Point::new(est.x, est.y),
                        est.theta,
                        &scan.angles,
                        &scan.ranges,
                        scan.max_range,
                    )
                    .unwrap();
                    let t = sim.pose();
                    visited.push(Point::new(t.x, t.y));
                }
            }
        }
    }
    eprintln!("drive: {tick} ticks, {} scans", tfg.scan_count());
    Drive {
        world,
        tfg,
        visited,
        collisions: sim.collisions(),
    }
}

/// Fraction of PRM-on-TFG paths between random visited places that the true world finds
/// collision-free, the number of queries answered, and the number asked.
pub fn tfg_query_success(d: &Drive, queries: usize, margin: f64) -> (f64, usize, usize) {
    let obstacles = d.tfg.to_obstacles().unwrap();
    let r = d.world.robot.radius;
    let on_tfg = DiscChecker::new(&obstacles, r + margin).unwrap();
    let truth_set = d.world.obstacle_set(true).unwrap();
    let truth = DiscChecker::new(&truth_set, r).unwrap();
    let b = d.world.bounds;
    let mut prm = Prm::build(
        &on_tfg,
        Point::new(b[0], b[1]),
        Point::new(b[2], b[3]),
        PrmParams {
            samples: 600,
            ..PrmParams::default()
        },
    )
    .unwrap();
    let places: Vec<Point> = d
        .visited
        .iter()
        .copied()
        .filter(|p| on_tfg.is_valid(*p))
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut ok, mut answered) = (0, 0);
    for _ in 0..queries {
        let s = places[rng.random_range(0..places.len())];
        let g = places[rng.random_range(0..places.len())];
        if let Ok(path) = prm.plan(&on_tfg, s, g) {
            answered += 1;
            if path.is_valid(&truth) {
                ok += 1;
            }
        }
    }
    (ok as f64 / answered.max(1) as f64, answered, queries)
}

#[test]
fn office_tfg_is_small_and_plans_safely() {
    let d = drive(false);
    assert_eq!(
        d.collisions, 0,
        "the scripted drive itself must not collide"
    );
    let rep = d.tfg.size_report(0.05, d.world.bounds).unwrap();
    assert!(rep.ratio < 0.02, "{rep:?}");
    assert!(rep.edges >= 10, "{rep:?}");
    let (frac, answered, asked) = tfg_query_success(&d, 60, 0.05);
    assert!(
        answered as f64 >= 0.9 * asked as f64,
        "{answered}/{asked} answered"
    );
    assert!(
        frac >= 0.95,
        "only {frac} of TFG paths collision-free in truth"
    );
}

/// Full figures (`cargo test --release -p eval --test lib tfg_office -- --ignored --nocapture`).
#[test]
#[ignore]
fn office_tfg_report() {
    for odo in [false, true] {
        let d = drive(odo);
        let rep = d.tfg.size_report(0.05, d.world.bounds).unwrap();
        let (frac, answered, asked) = tfg_query_success(&d, 500, 0.05);
        println!(
            "pose={} collisions={} scans={} vertices={} edges={} variables={} grid_cells={} ratio={:.5} frontiers={} tfg_paths_clear={:.4} answered={}/{}",
            if odo { "odometry" } else { "true" },
            d.collisions,
            d.tfg.scan_count(),
            rep.vertices,
            rep.edges,
            rep.variables,
            rep.grid_cells,
            rep.ratio,
            d.tfg.frontiers().len(),
            frac,
            answered,
            asked
        );
    }
}
