//! Joint refinement speed: one triplet with 12 views along a path (1° azimuth, 3° heading
//! noise, rough poses = the truth shifted by a few centimetres), single thread — the size
//! the explorer's qualitative map solves, once per changed triplet and keyframe; and the
//! posed variant the explorer uses (pose priors of 3 cm / 0.6°, with and without 2 cm
//! ranges).

use criterion::{Criterion, criterion_group};
use qmap::estimate::{Noise, simulate_views};
use qmap::refine::{PosePrior, RefineParams, refine_triplet, refine_triplet_posed};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use std::hint::black_box;

fn refine(c: &mut Criterion) {
    let noise = Noise::from_deg(1.0, 3.0);
    let params = RefineParams::default();
    let mut r = ChaCha8Rng::seed_from_u64(9);
    let pool: Vec<_> = (0..16)
        .filter_map(|_| {
            let mut pt = || [r.random_range(-4.0..4.0), r.random_range(-4.0..4.0)];
            let (a, b, cc) = (pt(), pt(), pt());
            let poses: Vec<[f64; 3]> = (0..12)
                .map(|k| {
                    let t = k as f64 * 0.35;
                    [5.0 * t.cos(), 5.0 * t.sin(), t + 1.6]
                })
                .collect();
            let mut rng = ChaCha8Rng::seed_from_u64(1);
            let views = simulate_views(a, b, cc, &poses, noise, &mut rng).ok()?;
            let rough: Vec<[f64; 3]> = poses
                .iter()
                .map(|p| [p[0] + 0.03, p[1] - 0.02, p[2] + 0.01])
                .collect();
            let ranges: Vec<[f64; 3]> = poses
                .iter()
                .map(|p| [a, b, cc].map(|l| (l[0] - p[0]).hypot(l[1] - p[1]) + 0.01))
                .collect();
            Some((views, rough, ranges))
        })
        .collect();
    let cov = [[9e-4, 0.0, 0.0], [0.0, 9e-4, 0.0], [0.0, 0.0, 1e-4]];
    let priors: Vec<Vec<PosePrior>> = pool
        .iter()
        .map(|(_, rough, _)| rough.iter().map(|&pose| PosePrior { pose, cov }).collect())
        .collect();
    let mut k = 0usize;
    c.bench_function("refine_12_views", |b| {
        b.iter(|| {
            k = (k + 1) % pool.len();
            black_box(refine_triplet(&pool[k].0, &pool[k].1, noise, &params, k as u64).ok())
        })
    });
    c.bench_function("refine_posed_12_views", |b| {
        b.iter(|| {
            k = (k + 1) % pool.len();
            let (v, _, _) = &pool[k];
            black_box(
                refine_triplet_posed(v, &priors[k], None, noise, 0.02, &params, k as u64).ok(),
            )
        })
    });
    c.bench_function("refine_posed_ranges_12_views", |b| {
        b.iter(|| {
            k = (k + 1) % pool.len();
            let (v, _, rg) = &pool[k];
            let r = Some(rg.as_slice());
            black_box(refine_triplet_posed(v, &priors[k], r, noise, 0.02, &params, k as u64).ok())
        })
    });
}

criterion_group!(benches, refine);
