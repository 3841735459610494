//! How well the view-geometry surrogate of `gain` ranks viewpoints against the real
//! single-triplet estimator (qmap, fast method): Spearman rank correlation between the
//! surrogate's expected posterior ISC and the estimator's ISC after the same views.

use planner::gain::{GainContext, GainParams, LandmarkGauss, TripletMap};
use qmap::estimate::{EstimatorParams, Method, Noise, estimate, simulate_views};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use std::collections::BTreeMap;

fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    for (k, &i) in idx.iter().enumerate() {
        r[i] = k as f64;
    }
    r
}

fn spearman(x: &[f64], y: &[f64]) -> f64 {
    let (rx, ry) = (ranks(x), ranks(y));
    let n = x.len() as f64;
    let mx = rx.iter().sum::<f64>() / n;
    let my = ry.iter().sum::<f64>() / n;
    let cov: f64 = rx.iter().zip(&ry).map(|(a, b)| (a - mx) * (b - my)).sum();
    let vx: f64 = rx.iter().map(|a| (a - mx).powi(2)).sum();
    let vy: f64 = ry.iter().map(|b| (b - my).powi(2)).sum();
    cov / (vx * vy).sqrt().max(1e-12)
}

#[test]
fn surrogate_ranks_viewpoints_like_the_estimator() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let noise = Noise::from_deg(1.0, 3.0);
    let est_params = EstimatorParams::default();
    let gp = GainParams::default();
    let mut sur = Vec::new();
    let mut real = Vec::new();
    for scen in 0..12 {
        let mut p = || [rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)];
        let (a, b, c) = (p(), p(), p());
        if planner::geom::dist(a, b) < 1.0 {
            continue;
        }
        let centroid = [(a[0] + b[0] + c[0]) / 3.0, (a[1] + b[1] + c[1]) / 3.0];
        let pose = |q: [f64; 2]| [q[0], q[1], (centroid[1] - q[1]).atan2(centroid[0] - q[0])];
        // Two earlier views close together (little parallax), then one candidate view.
        let v0 = [rng.random_range(-5.0..5.0), -5.0];
        let v1 = [v0[0] + 0.5, v0[1] + 0.3];
        let mut map = TripletMap::new(0.1);
        map.record_view(v0, &[1, 2, 3]);
        map.record_view(v1, &[1, 2, 3]);
        let cov = [[0.01, 0.0], [0.0, 0.01]];
        let lms: BTreeMap<u32, LandmarkGauss> = [(1, a), (2, b), (3, c)]
            .into_iter()
            .map(|(id, m)| (id, LandmarkGauss::new(m, cov)))
            .collect();
        let ctx = GainContext::new(&lms, &map, &gp, 20.0);
        for k in 0..6 {
            let ang = k as f64 * std::f64::consts::TAU / 6.0;
            let q = [centroid[0] + 5.0 * ang.cos(), centroid[1] + 5.0 * ang.sin()];
            let (_, post) = ctx.triplet_posterior(&[1, 2, 3], q).unwrap();
            let poses = [pose(v0), pose(v1), pose(q)];
            let mut isc = 0.0;
            let reps = 3;
            for r in 0..reps {
                let views = simulate_views(a, b, c, &poses, noise, &mut rng).unwrap();
                if let Ok(e) = estimate(
                    &views,
                    Method::Fast,
                    noise,
                    &est_params,
                    (scen * 100 + k * 10 + r) as u64,
                ) {
                    isc += e.distribution.isc();
                }
            }
            sur.push(post);
            real.push(isc / reps as f64);
        }
    }
    let rho = spearman(&sur, &real);
    eprintln!(
        "surrogate vs fast estimator: Spearman rho = {rho:.3} over {} viewpoints",
        sur.len()
    );
    assert!(rho > 0.2, "rho {rho}");
}
