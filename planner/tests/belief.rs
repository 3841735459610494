//! Consistency of the EKF belief: the pose NEES averaged over Monte Carlo runs stays within
//! its 95% χ² band for range–bearing sensing; bearing-only (delayed init) maps accurately.

use nalgebra::Matrix3;
use planner::Pose2;
use planner::belief::{Belief, BeliefParams, Observation, Odometry};
use planner::geom::wrap_angle;
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// χ² quantile by the Wilson–Hilferty approximation (accurate to <1% for dof ≥ 30).
fn chi2_quantile(dof: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * dof);
    dof * (1.0 - a + z * a.sqrt()).powi(3)
}

fn run_nees(runs: usize, steps: usize, with_range: bool) -> (f64, Vec<f64>, f64) {
    let params = BeliefParams::default();
    let landmarks: Vec<[f64; 2]> = (0..8)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 8.0;
            [4.0 * a.cos(), 4.0 * a.sin()]
        })
        .collect();
    let mut sum = vec![0.0; steps];
    let mut lm_err = 0.0;
    let mut lm_n = 0usize;
    for run in 0..runs {
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + run as u64);
        let mut truth = Pose2::new(2.0, 0.0, std::f64::consts::FRAC_PI_2);
        let p0 = Matrix3::from_diagonal(&nalgebra::Vector3::new(1e-6, 1e-6, 1e-8));
        let mut b = Belief::new(truth, p0, params.clone()).unwrap();
        for s in sum.iter_mut() {
            // Drive a circle of radius 2: ds = 0.05 m, dθ = 0.025 rad per tick.
            let (ds, dth) = (0.05, 0.025);
            let mid = truth.theta + dth / 2.0;
            truth = Pose2::new(
                truth.x + ds * mid.cos(),
                truth.y + ds * mid.sin(),
                wrap_angle(truth.theta + dth),
            );
            let q = params.odometry.covariance(Odometry { ds, dtheta: dth });
            let n1: f64 = StandardNormal.sample(&mut rng);
            let n2: f64 = StandardNormal.sample(&mut rng);
            b.predict(Odometry {
                ds: ds + q[(0, 0)].sqrt() * n1,
                dtheta: dth + q[(1, 1)].sqrt() * n2,
            })
            .unwrap();
            let mut obs = Vec::new();
            for (id, l) in landmarks.iter().enumerate() {
                let dx = l[0] - truth.x;
                let dy = l[1] - truth.y;
                let r = dx.hypot(dy);
                if r > params.sensor.max_range {
                    continue;
                }
                let nb: f64 = StandardNormal.sample(&mut rng);
                let nr: f64 = StandardNormal.sample(&mut rng);
                obs.push(Observation {
                    id: id as u32,
                    bearing: wrap_angle(
                        dy.atan2(dx) - truth.theta
                            + params.sensor.azimuth_noise_deg.to_radians() * nb,
                    ),
                    range: with_range.then_some(r + params.sensor.range_noise * nr),
                });
            }
            b.update(&obs).unwrap();
            *s += b.pose_nees(truth).unwrap();
        }
        for (id, m) in b.landmarks() {
            lm_err += planner::geom::dist(m, landmarks[id as usize]);
            lm_n += 1;
        }
    }
    let mean: Vec<f64> = sum.iter().map(|s| s / runs as f64).collect();
    let inside = {
        let dof = 3.0 * runs as f64;
        let lo = chi2_quantile(dof, -1.959964) / runs as f64;
        let hi = chi2_quantile(dof, 1.959964) / runs as f64;
        mean.iter().filter(|&&m| m >= lo && m <= hi).count() as f64 / steps as f64
    };
    (inside, mean, lm_err / lm_n.max(1) as f64)
}

#[test]
fn nees_within_band_range_bearing() {
    let (inside, mean, _) = run_nees(30, 250, true);
    let avg = mean.iter().sum::<f64>() / mean.len() as f64;
    eprintln!(
        "range-bearing: fraction of steps inside the 95% band {inside:.3}, mean NEES {avg:.3}"
    );
    assert!(inside >= 0.85, "inside {inside}, mean NEES {avg}");
}

#[test]
fn bearing_only_delayed_init_maps_landmarks() {
    // Bearing-only EKF SLAM with delayed initialisation is NOT consistent here (mean pose
    // NEES ≈ 16 against 3 expected; see the crate report): this test checks that the map it
    // builds is accurate and prints the NEES figures.
    let (inside, mean, lm_err) = run_nees(10, 250, false);
    let avg = mean.iter().sum::<f64>() / mean.len() as f64;
    eprintln!(
        "bearing-only: fraction of steps inside the 95% band {inside:.3}, mean NEES {avg:.3}, mean landmark error {lm_err:.3} m"
    );
    assert!(lm_err < 0.3, "mean landmark error {lm_err}");
}

#[test]
fn host_pose_entry_replaces_the_pose() {
    let mut b = Belief::new(
        Pose2::default(),
        Matrix3::identity() * 0.01,
        BeliefParams::default(),
    )
    .unwrap();
    b.update(&[Observation {
        id: 3,
        bearing: 0.0,
        range: Some(2.0),
    }])
    .unwrap();
    let cov = Matrix3::identity() * 0.04;
    b.set_host_pose(Pose2::new(1.0, 1.0, 0.5), cov).unwrap();
    assert_eq!(b.pose(), Pose2::new(1.0, 1.0, 0.5));
    assert_eq!(b.pose_covariance(), cov);
    assert_eq!(b.pose_source(), planner::belief::PoseSource::Host);
    let j = b.joint_covariance(&[3]).unwrap();
    assert_eq!(j[(0, 3)], 0.0);
}
