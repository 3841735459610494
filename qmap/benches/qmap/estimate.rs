//! Single-triplet estimation speed: one 3-view triplet (2° azimuth, 5° heading noise),
//! single thread, for each method. Targets: fast ≤ 0.2 ms, full ≤ 20 ms.

use criterion::{BenchmarkId, Criterion, criterion_group};
use qmap::estimate::{
    BenchConfig, EstimatorParams, Method, Noise, bench_scenario, estimate, simulate_views,
};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use std::hint::black_box;

fn triplets(c: &mut Criterion) {
    let cfg = BenchConfig::default();
    let noise = Noise::from_deg(2.0, 5.0);
    let params = EstimatorParams::default();
    // A fixed pool of random triplets, cycled, so the figure is an average over geometry.
    let pool: Vec<_> = (0..32)
        .map(|t| {
            let (a, b, cc, poses) = bench_scenario(&cfg, t);
            let mut rng = ChaCha8Rng::seed_from_u64(t as u64);
            simulate_views(a, b, cc, &poses, noise, &mut rng).expect("views")
        })
        .collect();
    let mut group = c.benchmark_group("triplet_3views");
    for m in Method::ALL {
        if m == Method::Full {
            group.sample_size(20);
        } else {
            group.sample_size(50);
        }
        let mut k = 0usize;
        group.bench_function(BenchmarkId::from_parameter(m.name()), |b| {
            b.iter(|| {
                k = (k + 1) % pool.len();
                black_box(estimate(&pool[k], m, noise, &params, k as u64).ok())
            })
        });
    }
    group.finish();
}

criterion_group!(benches, triplets);
