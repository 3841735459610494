//! The simulator: kinematics, limits, exact collisions (checked against an
//! independent audit), odometry noise growth, camera visibility and noise, scanner.

use eval::sim::{Command, OdomNoise, Sim, SimParams, audit_collisions, wrap_angle};
use eval::world::{Landmark, Obstacle, Pose, World};
use proptest::prelude::*;

fn world(landmarks: Vec<(u32, f64, f64)>, obstacles: Vec<Vec<[f64; 2]>>, start: Pose) -> World {
    let w = World {
        name: "test".into(),
        bounds: [0.0, 0.0, 10.0, 10.0],
        landmarks: landmarks
            .into_iter()
            .map(|(id, x, y)| Landmark {
                id,
                x,
                y,
                radius: 0.1,
            })
            .collect(),
        obstacles: obstacles
            .into_iter()
            .map(|polygon| Obstacle { polygon })
            .collect(),
        start,
        robot: Default::default(),
        sensor: Default::default(),
    };
    w.validate().unwrap();
    w
}

fn start(x: f64, y: f64, theta: f64) -> Pose {
    Pose { x, y, theta }
}

fn noiseless() -> SimParams {
    SimParams {
        odom: OdomNoise {
            trans_per_m: 0.0,
            trans_per_rad: 0.0,
            rot_per_rad: 0.0,
            rot_per_m: 0.0,
        },
        ..Default::default()
    }
}

#[test]
fn straight_drive_and_limits() {
    let w = world(vec![], vec![], start(1.0, 5.0, 0.0));
    let mut sim = Sim::new(&w, noiseless(), 0).unwrap();
    for _ in 0..20 {
        // 2 m/s is clamped to 0.5 m/s.
        let out = sim.step(Command { v: 2.0, omega: 0.0 });
        assert!(!out.collided);
    }
    let p = sim.pose();
    assert!(
        (p.x - 2.0).abs() < 1e-9 && (p.y - 5.0).abs() < 1e-9,
        "{p:?}"
    );
    assert!((sim.path_length() - 1.0).abs() < 1e-9);
    assert_eq!(sim.ticks(), 20);
    assert_eq!(sim.trajectory().len(), 21);
    assert!((sim.time() - 2.0).abs() < 1e-9);
    // Yaw rate clamped to 1.5 rad/s.
    sim.step(Command {
        v: 0.0,
        omega: 10.0,
    });
    assert!((sim.pose().theta - 0.15).abs() < 1e-12);
    // Noiseless odometry equals the truth.
    let o = sim.odom_pose();
    assert!((o.x - sim.pose().x).abs() < 1e-9 && (o.theta - sim.pose().theta).abs() < 1e-12);
}

#[test]
fn driving_into_a_wall_counts_collisions_without_blocking() {
    let w = world(
        vec![],
        vec![vec![[4.02, 0.5], [4.5, 0.5], [4.5, 9.5], [4.02, 9.5]]],
        start(3.0, 5.0, 0.0),
    );
    let mut sim = Sim::new(&w, noiseless(), 0).unwrap();
    let mut first = None;
    for k in 0..20 {
        if sim.step(Command { v: 0.5, omega: 0.0 }).collided && first.is_none() {
            first = Some(k);
        }
    }
    // The disc front (x + 0.2) reaches the wall at x = 4.02 after 0.82 m: the 16th
    // tick ends at x = 3.8 (clear), the 17th (index 16) sweeps into the wall.
    assert_eq!(first, Some(16));
    assert_eq!(sim.collisions(), 4);
    assert_eq!(audit_collisions(&w, sim.trajectory()).len(), 4);

    let blocking = SimParams {
        block_collisions: true,
        ..noiseless()
    };
    let mut sim = Sim::new(&w, blocking, 0).unwrap();
    for _ in 0..20 {
        sim.step(Command { v: 0.5, omega: 0.0 });
    }
    assert_eq!(sim.collisions(), 4);
    assert!((sim.pose().x - 3.8).abs() < 1e-9);
}

#[test]
fn landmarks_block_motion() {
    let w = world(vec![(1, 5.0, 5.0)], vec![], start(3.0, 5.0, 0.0));
    let mut sim = Sim::new(&w, noiseless(), 0).unwrap();
    for _ in 0..40 {
        sim.step(Command { v: 0.5, omega: 0.0 });
    }
    assert!(sim.collisions() > 0);
    assert_eq!(
        audit_collisions(&w, sim.trajectory()).len(),
        sim.collisions()
    );
}

#[test]
fn same_seed_same_run_and_streams_are_independent() {
    let w = World::builtin("arena").unwrap();
    let run = |seed: u64, scans: bool| {
        let mut sim = Sim::new(&w, SimParams::default(), seed).unwrap();
        let mut obs = Vec::new();
        for k in 0..30 {
            sim.step(Command {
                v: 0.4,
                omega: 0.3 * (k as f64 * 0.2).sin(),
            });
            if scans {
                sim.scan();
            }
            obs.push(sim.observe_landmarks());
        }
        (sim.odom_pose(), obs)
    };
    assert_eq!(run(3, false), run(3, false));
    assert_eq!(run(3, false).0, run(3, true).0);
    assert_ne!(run(3, false), run(4, false));
}

#[test]
fn odometry_error_grows_with_distance() {
    // Translation variance per metre k: after D metres straight the dead-reckoning
    // x error has variance k·D. Check at 1 m and 3 m over 300 seeds (±30%).
    let w = world(vec![], vec![], start(1.0, 5.0, 0.0));
    let params = SimParams {
        odom: OdomNoise {
            trans_per_m: 1e-3,
            trans_per_rad: 0.0,
            rot_per_rad: 0.0,
            rot_per_m: 0.0,
        },
        ..Default::default()
    };
    let var_after = |ticks: usize| {
        let n = 300;
        let mut s2 = 0.0;
        for seed in 0..n {
            let mut sim = Sim::new(&w, params, seed).unwrap();
            for _ in 0..ticks {
                sim.step(Command { v: 0.5, omega: 0.0 });
            }
            s2 += (sim.odom_pose().x - sim.pose().x).powi(2);
        }
        s2 / n as f64
    };
    let v1 = var_after(20);
    let v3 = var_after(60);
    assert!((v1 / 1e-3 - 1.0).abs() < 0.3, "{v1}");
    assert!((v3 / 3e-3 - 1.0).abs() < 0.3, "{v3}");
}

#[test]
fn camera_fov_range_and_occlusion() {
    // Robot at (1,5) facing +x. Landmark 1 in front, 2 behind a wall, 3 behind
    // landmark 1, 4 out of range, 5 behind the robot.
    let w = world(
        vec![
            (1, 3.0, 5.0),
            (2, 3.0, 8.0),
            (3, 5.0, 5.0),
            (4, 8.5, 3.0),
            (5, 0.5, 5.0),
        ],
        vec![vec![[1.5, 6.0], [2.5, 6.0], [2.5, 7.0], [1.5, 7.0]]],
        start(1.0, 5.0, 0.0),
    );
    let mut sim = Sim::new(&w, noiseless(), 1).unwrap();
    let ids: Vec<u32> = sim.observe_landmarks().iter().map(|o| o.id).collect();
    assert_eq!(ids, vec![1, 5]);
    let mut narrow = w.clone();
    narrow.sensor.fov_deg = 90.0;
    let mut sim = Sim::new(&narrow, noiseless(), 1).unwrap();
    let obs = sim.observe_landmarks();
    assert_eq!(obs.len(), 1);
    assert_eq!(obs[0].id, 1);
    assert!(obs[0].azimuth.abs() < 0.1);
    let r = obs[0].range.unwrap();
    assert!((r - 2.0).abs() < 0.1, "{r}");
}

#[test]
fn camera_noise_has_the_stated_spread() {
    let w = world(vec![(1, 4.0, 8.0)], vec![], start(1.0, 5.0, 0.3));
    let truth = wrap_angle((3.0f64).atan2(3.0) - 0.3);
    let mut sim = Sim::new(&w, noiseless(), 5).unwrap();
    let n = 2000;
    let mut s = 0.0;
    let mut s2 = 0.0;
    for _ in 0..n {
        let e = sim.observe_landmarks()[0].azimuth - truth;
        s += e;
        s2 += e * e;
    }
    let mean = s / n as f64;
    let sd = (s2 / n as f64 - mean * mean).sqrt();
    let want = 1.0f64.to_radians();
    assert!(mean.abs() < 0.1 * want, "{mean}");
    assert!((sd / want - 1.0).abs() < 0.08, "{sd}");
}

#[test]
fn scanner_measures_walls() {
    let mut w = world(vec![], vec![], start(2.0, 5.0, 0.0));
    w.sensor.range_noise = 0.0;
    let mut sim = Sim::new(&w, noiseless(), 0).unwrap();
    let scan = sim.scan();
    assert_eq!(scan.angles.len(), 180);
    // Beam 0 looks at +x: wall at x = 10 is 8 m away, beyond the 6 m range.
    assert_eq!(scan.ranges[0], None);
    // Beam 90 (π) looks at -x: wall at 2 m.
    assert!((scan.angles[90] - std::f64::consts::PI).abs() < 1e-9);
    assert!((scan.ranges[90].unwrap() - 2.0).abs() < 1e-9);
    // Beam 45 (π/2) looks at +y: wall at 5 m.
    assert!((scan.ranges[45].unwrap() - 5.0).abs() < 1e-9);
}

#[test]
fn invalid_params_are_rejected() {
    let w = World::default_world();
    let bad = SimParams {
        dt: 0.0,
        ..Default::default()
    };
    assert!(
        Sim::new(&w, bad, 0)
            .unwrap_err()
            .to_string()
            .contains("sim.dt")
    );
    let bad = SimParams {
        scan_beams: 1,
        ..Default::default()
    };
    assert!(Sim::new(&w, bad, 0).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// The simulator's collision count (parry) equals the independent audit of its
    /// trajectory (hand-written geometry), for random command sequences in the field.
    #[test]
    fn collision_count_matches_audit(seed in 0u64..1000, cmds in prop::collection::vec((-0.6f64..0.6, -2.0f64..2.0), 50..200)) {
        let w = World::builtin("field").unwrap();
        let mut sim = Sim::new(&w, SimParams::default(), seed).unwrap();
        for (v, omega) in cmds {
            sim.step(Command { v, omega });
        }
        let audit = audit_collisions(&w, sim.trajectory());
        prop_assert_eq!(audit.len(), sim.collisions());
        prop_assert_eq!(sim.trajectory().len(), sim.ticks() + 1);
    }
}
