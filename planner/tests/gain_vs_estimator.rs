//! How well the two stages of `gain` rank viewpoints against a direct computation with the
//! real single-triplet estimator (qmap, fast method): Spearman rank correlation between
//! each stage's expected posterior ISC and the estimator's ISC after the same views
//! (simulated with independent noise and seeds). Stage A is the view-geometry surrogate;
//! stage B runs the estimator itself, so it must agree much better.

use planner::gain::{GainContext, GainParams, LandmarkGauss, TripletMap};
use qmap::estimate::{
    EstimatorParams, Method, Noise, TripletEstimator, simulate_views, wrap_angle,
};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use std::collections::BTreeMap;

/// ISC a host map reaches after views from `poses` (fast method): each move's heading
/// (noisy) is attached to the last accepted view; a view the estimator rejects is skipped.
fn host_isc(
    lm: [[f64; 2]; 3],
    poses: &[[f64; 3]],
    noise: Noise,
    rng: &mut ChaCha8Rng,
    seed: u64,
) -> f64 {
    let mut est =
        TripletEstimator::new(Method::Fast, noise, EstimatorParams::default(), seed).unwrap();
    let mut last: Option<[f64; 3]> = None;
    for p in poses {
        let v = simulate_views(lm[0], lm[1], lm[2], &[*p], noise, rng).unwrap()[0];
        let z: f64 = StandardNormal.sample(rng);
        let mut trial = est.clone();
        if let Some(l) = last {
            let h = (p[1] - l[1]).atan2(p[0] - l[0]) - l[2] + noise.heading * z;
            trial.set_last_heading(wrap_angle(h)).unwrap();
        }
        if trial.add_view(v).is_ok() {
            est = trial;
            last = Some(*p);
        }
    }
    if last.is_some() {
        est.distribution().isc()
    } else {
        0.0
    }
}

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
fn stage_b_ranks_viewpoints_like_the_estimator_and_better_than_stage_a() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let noise = Noise::from_deg(1.0, 3.0);
    let gp = GainParams::default();
    let mut sur = Vec::new();
    let mut stage_b = Vec::new();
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
            let qp = pose(q);
            let (_, post_b, _) = ctx.estimator_posterior(&[1, 2, 3], qp).unwrap();
            let poses = [pose(v0), pose(v1), qp];
            let reps = 4;
            let isc: f64 = (0..reps)
                .map(|r| {
                    host_isc(
                        [a, b, c],
                        &poses,
                        noise,
                        &mut rng,
                        (scen * 100 + k * 10 + r) as u64,
                    )
                })
                .sum();
            sur.push(post);
            stage_b.push(post_b);
            real.push(isc / reps as f64);
        }
    }
    let rho = spearman(&sur, &real);
    let rho_b = spearman(&stage_b, &real);
    eprintln!(
        "vs fast estimator over {} viewpoints: stage A (surrogate) Spearman rho = {rho:.3}, \
         stage B (estimator) rho = {rho_b:.3}",
        sur.len()
    );
    // Stage A (the surrogate) barely ranks like the estimator once rejected views are
    // skipped as a host does (measured rho ≈ 0); stage B runs the estimator and must.
    assert!(rho_b > 0.45, "stage B rho {rho_b}");
    assert!(
        rho_b > rho + 0.2,
        "stage B {rho_b} not clearly above stage A {rho}"
    );
}

/// Stage B of `rescore` on a map: each candidate's observed gain is the sum over the
/// triplets it estimates of max(0, posterior − present), the posteriors are exactly those
/// of `estimator_posterior`, the result is deterministic, and its ranking of candidates
/// agrees with a direct, independently seeded computation with many more samples.
#[test]
fn stage_b_ranks_candidates_like_a_direct_estimator_computation() {
    let a = [0.0, 0.0];
    let b = [0.0, 2.0];
    let c = [1.5, 1.2];
    let cov = [[0.0025, 0.0], [0.0, 0.0025]];
    let lms: BTreeMap<u32, LandmarkGauss> = [(1, a), (2, b), (3, c)]
        .into_iter()
        .map(|(id, m)| (id, LandmarkGauss::new(m, cov)))
        .collect();
    let v0 = [4.0, -3.0];
    let v1 = [4.4, -2.8];
    let mut map = TripletMap::new(0.1);
    map.record_view(v0, &[1, 2, 3]);
    map.record_view(v1, &[1, 2, 3]);
    let gp = GainParams {
        composition_weight: 0.0,
        rescore_samples: 8,
        ..GainParams::default()
    };
    let ctx = GainContext::new(&lms, &map, &gp, 20.0);
    let centroid = [0.5, 1.0];
    let pose = |q: [f64; 2]| [q[0], q[1], (centroid[1] - q[1]).atan2(centroid[0] - q[0])];
    // Viewpoints all round the triplet, on the line AB, and next to the recorded views.
    let cands: Vec<[f64; 3]> = [
        [-4.0, 1.0],
        [-3.0, 4.5],
        [3.0, 5.0],
        [5.5, 2.5],
        [0.0, -4.0],
        [0.0, 6.0],
        [4.6, -2.7],
        [4.2, -3.1],
        [-2.0, -3.0],
        [6.0, -0.5],
        [1.5, 7.0],
        [-5.0, -1.0],
    ]
    .into_iter()
    .map(pose)
    .collect();
    let ids = [1u32, 2, 3];
    let req: Vec<([f64; 3], &[u32])> = cands.iter().map(|q| (*q, &ids[..])).collect();
    let terms = ctx.rescore(&req);
    assert_eq!(terms, ctx.rescore(&req), "deterministic");
    let noise = Noise {
        azimuth: gp.azimuth_noise_deg.to_radians(),
        heading: gp.heading_noise_deg.to_radians(),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut got = Vec::new();
    let mut direct = Vec::new();
    for (i, (q, t)) in cands.iter().zip(&terms).enumerate() {
        assert_eq!(t.stage, planner::gain::GainStage::Estimator);
        assert_eq!((t.triplets_seen, t.triplets_estimated), (1, 1));
        let (present, post, _) = ctx.estimator_posterior(&[1, 2, 3], *q).unwrap();
        assert!((t.observed - (post - present).max(0.0)).abs() < 1e-12);
        got.push(post);
        // Direct: landmarks drawn from the belief (independent draws and seeds), 32 runs.
        let reps = 32;
        let sd = cov[0][0].sqrt();
        let mut acc = 0.0;
        for r in 0..reps {
            let mut jit = |p: [f64; 2]| {
                let z: [f64; 2] = [
                    StandardNormal.sample(&mut rng),
                    StandardNormal.sample(&mut rng),
                ];
                [p[0] + sd * z[0], p[1] + sd * z[1]]
            };
            let lm = [jit(a), jit(b), jit(c)];
            acc += host_isc(
                lm,
                &[pose(v0), pose(v1), *q],
                noise,
                &mut rng,
                1000 + (i * 100 + r) as u64,
            );
        }
        direct.push(acc / reps as f64);
    }
    let rho = spearman(&got, &direct);
    eprintln!(
        "stage B vs direct estimator over {} candidates: rho = {rho:.3}; {got:?} vs {direct:?}",
        got.len()
    );
    assert!(rho > 0.6, "rho {rho}: {got:?} vs {direct:?}");
    // Both estimate the same expectation: they must agree in value, not only in order.
    let mad = got
        .iter()
        .zip(&direct)
        .map(|(g, d)| (g - d).abs())
        .sum::<f64>()
        / got.len() as f64;
    eprintln!("mean |stage B - direct| = {mad:.4}");
    assert!(mad < 0.08, "mean abs difference {mad}");
}
