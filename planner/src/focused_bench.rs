//! Instance generators and the Monte Carlo calibration used by `qexplore bench focused`
//! (public so the host CLI, the tests and the benches share them).

use crate::belief::{Odometry, OdometryNoise, SensorNoise};
use crate::error::PlannerError;
use crate::focused::{
    CollisionModel, SelectionProblem, collision_probability, predict_path_covariance,
};
use crate::geom::{Pose2, wrap_angle};
use nalgebra::{DMatrix, Matrix3};
use rand::RngExt;
use rand::rngs::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// A random measurement-selection instance: `landmarks` landmarks uniform in a 10 m square
/// with an isotropic prior of `prior_sigma` m each, and `m` candidate bearing measurements,
/// each of a random landmark from a random known pose in the square (bearing noise
/// `bearing_sigma` rad). The information factor of a bearing of landmark j from p is
/// `(1/σ)·(−Δy, Δx)/‖Δ‖²` in landmark j's coordinates. Budget `k`.
pub fn random_bearing_instance(
    rng: &mut ChaCha8Rng,
    landmarks: usize,
    m: usize,
    k: usize,
    prior_sigma: f64,
    bearing_sigma: f64,
) -> SelectionProblem {
    let d = 2 * landmarks;
    let lm: Vec<[f64; 2]> = (0..landmarks)
        .map(|_| [rng.random_range(0.0..10.0), rng.random_range(0.0..10.0)])
        .collect();
    let mut factors = Vec::with_capacity(m);
    while factors.len() < m {
        let j = rng.random_range(0..landmarks);
        let p = [rng.random_range(0.0..10.0), rng.random_range(0.0..10.0)];
        let dx = lm[j][0] - p[0];
        let dy = lm[j][1] - p[1];
        let q = dx * dx + dy * dy;
        if q < 0.25 {
            continue;
        }
        let mut a = DMatrix::zeros(d, 1);
        a[(2 * j, 0)] = -dy / q / bearing_sigma;
        a[(2 * j + 1, 0)] = dx / q / bearing_sigma;
        factors.push(a);
    }
    SelectionProblem {
        prior: DMatrix::identity(d, d) / (prior_sigma * prior_sigma),
        factors,
        k,
    }
}

/// One bin of the reliability table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReliabilityBin {
    /// Lower edge of the predicted-probability bin.
    pub p_lo: f64,
    /// Upper edge.
    pub p_hi: f64,
    /// Path points in the bin.
    pub count: usize,
    /// Mean predicted probability in the bin.
    pub mean_predicted: f64,
    /// Mean Monte Carlo collision frequency of those points.
    pub mc_frequency: f64,
}

/// Reliability tables of both collision models.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Scenarios (paths) simulated.
    pub scenarios: usize,
    /// Monte Carlo trajectories per scenario.
    pub samples: usize,
    /// The seed's exp(−δᵀΣ⁻¹δ).
    pub seed_exp: Vec<ReliabilityBin>,
    /// The half-plane Gaussian tail.
    pub half_plane: Vec<ReliabilityBin>,
}

/// Monte Carlo calibration of the collision probability along dead-reckoned paths.
///
/// Each scenario: a robot (radius 0.2 m) drives 40 odometry steps of 0.1 m with a random
/// gentle turn rate from a known start (initial σ = 2 cm, 0.5°) alongside a wall (the
/// half-plane y < y_w, y_w random so that the clearance at the end is 0–0.4 m) and a
/// cylinder (radius 0.15 m) placed near the path. The planner predicts the pose covariance
/// along the nominal path with [`predict_path_covariance`] (odometry noise `odometry`, no
/// landmarks) and the collision probability at each point from the nearest obstacle
/// point; `samples` trajectories are drawn by sampling every odometry reading's noise
/// from the same model, and a point counts as colliding in a sample when the sampled
/// position's disc overlaps the wall or the cylinder. O(scenarios·samples·T).
pub fn collision_calibration(
    rng: &mut ChaCha8Rng,
    scenarios: usize,
    samples: usize,
    odometry: &OdometryNoise,
) -> Result<Calibration, PlannerError> {
    let edges = [0.0, 0.01, 0.05, 0.1, 0.2, 0.4, 0.7, 1.0 + 1e-12];
    let nb = edges.len() - 1;
    let mut acc = [
        vec![(0usize, 0.0f64, 0.0f64); nb],
        vec![(0usize, 0.0f64, 0.0f64); nb],
    ];
    let radius = 0.2;
    let sensor = SensorNoise::default();
    let steps = 40;
    for _ in 0..scenarios {
        let turn: f64 = rng.random_range(-0.02..0.02);
        let start = Pose2::new(0.0, 0.0, 0.0);
        let odos: Vec<Odometry> = (0..steps)
            .map(|_| Odometry {
                ds: 0.1,
                dtheta: turn,
            })
            .collect();
        let mut path = vec![start];
        for o in &odos {
            let last = *path.last().unwrap_or(&start);
            path.push(crate::belief::motion_model(last, *o).0);
        }
        let yend = path.last().map(|p| p.y).unwrap_or(0.0);
        let wall_y = yend.min(0.0) - radius - rng.random_range(0.0..0.4);
        let ci = rng.random_range(10..steps);
        let side = if rng.random::<bool>() { 1.0 } else { -1.0 };
        let cyl_r = 0.15;
        let cyl = [
            path[ci].x,
            path[ci].y + side * (radius + cyl_r + rng.random_range(0.02..0.4)),
        ];
        let p0 = Matrix3::from_diagonal(&nalgebra::Vector3::new(
            4e-4,
            4e-4,
            (0.5f64.to_radians()).powi(2),
        ));
        let p0d = DMatrix::from_column_slice(3, 3, p0.as_slice());
        let covs = predict_path_covariance(&p0d, &[], &path, odometry, &sensor)?;
        let nearest = |p: [f64; 2]| -> [f64; 2] {
            let w = [p[0], wall_y];
            let v = [p[0] - cyl[0], p[1] - cyl[1]];
            let dv = v[0].hypot(v[1]).max(1e-12);
            let c = [cyl[0] + v[0] * cyl_r / dv, cyl[1] + v[1] * cyl_r / dv];
            if (p[1] - wall_y) <= dv - cyl_r { w } else { c }
        };
        let collides = |p: [f64; 2]| -> bool {
            p[1] - wall_y < radius || (p[0] - cyl[0]).hypot(p[1] - cyl[1]) < radius + cyl_r
        };
        let mut hits = vec![0usize; path.len()];
        let sd0 = [p0[(0, 0)].sqrt(), p0[(1, 1)].sqrt(), p0[(2, 2)].sqrt()];
        for _ in 0..samples {
            let n0: [f64; 3] = [
                StandardNormal.sample(rng),
                StandardNormal.sample(rng),
                StandardNormal.sample(rng),
            ];
            let mut pose = Pose2::new(sd0[0] * n0[0], sd0[1] * n0[1], wrap_angle(sd0[2] * n0[2]));
            if collides(pose.xy()) {
                hits[0] += 1;
            }
            for (t, o) in odos.iter().enumerate() {
                let q = odometry.covariance(*o);
                let a: f64 = StandardNormal.sample(rng);
                let b: f64 = StandardNormal.sample(rng);
                let noisy = Odometry {
                    ds: o.ds + q[(0, 0)].sqrt() * a,
                    dtheta: o.dtheta + q[(1, 1)].sqrt() * b,
                };
                pose = crate::belief::motion_model(pose, noisy).0;
                if collides(pose.xy()) {
                    hits[t + 1] += 1;
                }
            }
        }
        for (t, p) in path.iter().enumerate() {
            let c2 = covs[t].fixed_view::<2, 2>(0, 0).into_owned();
            let freq = hits[t] as f64 / samples as f64;
            for (mi, model) in [CollisionModel::SeedExp, CollisionModel::HalfPlane]
                .iter()
                .enumerate()
            {
                let pr = collision_probability(p.xy(), &c2, nearest(p.xy()), radius, *model);
                let bi = edges
                    .windows(2)
                    .position(|w| pr >= w[0] && pr < w[1])
                    .unwrap_or(nb - 1);
                let e = &mut acc[mi][bi];
                e.0 += 1;
                e.1 += pr;
                e.2 += freq;
            }
        }
    }
    let table = |a: &Vec<(usize, f64, f64)>| -> Vec<ReliabilityBin> {
        a.iter()
            .enumerate()
            .map(|(i, &(n, sp, sf))| ReliabilityBin {
                p_lo: edges[i],
                p_hi: edges[i + 1].min(1.0),
                count: n,
                mean_predicted: if n > 0 { sp / n as f64 } else { 0.0 },
                mc_frequency: if n > 0 { sf / n as f64 } else { 0.0 },
            })
            .collect()
    };
    Ok(Calibration {
        scenarios,
        samples,
        seed_exp: table(&acc[0]),
        half_plane: table(&acc[1]),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::focused::{
        RelaxationSettings, brute_force_select, relaxation_bound, solve_relaxation,
    };
    use rand::rngs::ChaCha8Rng;

    #[test]
    fn block_split_matches_dense_log_det() {
        let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
        let mut p = random_bearing_instance(&mut rng, 3, 12, 4, 0.5, 0.02);
        let w: Vec<f64> = (0..12).map(|i| (i as f64 * 0.37).fract()).collect();
        let r = solve_relaxation(&p, &RelaxationSettings::default(), Some(&w)).unwrap();
        assert!(
            (r.solver_value - p.log_det(&w)).abs() < 1e-4,
            "{} vs {} ({})",
            r.solver_value,
            p.log_det(&w),
            r.status
        );
        // Couple everything through the prior: one block.
        p.prior[(0, 5)] = 0.1;
        p.prior[(5, 0)] = 0.1;
        let r = solve_relaxation(&p, &RelaxationSettings::default(), Some(&w)).unwrap();
        assert!(
            (r.solver_value - p.log_det(&w)).abs() < 1e-4,
            "{} vs {} ({})",
            r.solver_value,
            p.log_det(&w),
            r.status
        );
        let rb = relaxation_bound(&p, &RelaxationSettings::default()).unwrap();
        let bf = brute_force_select(&p, 10_000).unwrap().unwrap();
        assert!(bf.log_det <= rb.bound + 1e-9);
    }
}
