//! Single-triplet estimation speed: one 3-view triplet (2° azimuth, 5° heading noise),
//! single thread, for each method. Targets: fast ≤ 0.2 ms, full ≤ 20 ms. Plus the speed of
//! uniform sampling in a state's region.

use criterion::{BenchmarkId, Criterion, criterion_group};
use qmap::estimate::{EstimatorParams, Method, Noise, estimate, simulate_views};
use qmap::triplet_bench::{BenchConfig, bench_scenario};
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
    // the full method without the exact C integral and the scene prior (the weights of
    // the chain alone, the default before they were added)
    let mut scene = EstimatorParams::default();
    scene.full.c_importance = false;
    scene.full.scene_box = None;
    group.sample_size(20);
    let mut k = 0usize;
    group.bench_function(BenchmarkId::from_parameter("full_chain_weights"), |b| {
        b.iter(|| {
            k = (k + 1) % pool.len();
            black_box(estimate(&pool[k], Method::Full, noise, &scene, k as u64).ok())
        })
    });
    // the seed's fast method: exact intersections, tolerance weights, point masses
    let seed_fast = EstimatorParams {
        fast: qmap::estimate::FastParams::seed(),
        ..EstimatorParams::default()
    };
    group.sample_size(50);
    let mut k = 0usize;
    group.bench_function(BenchmarkId::from_parameter("fast_seed"), |b| {
        b.iter(|| {
            k = (k + 1) % pool.len();
            black_box(estimate(&pool[k], Method::Fast, noise, &seed_fast, k as u64).ok())
        })
    });
    group.finish();
}

/// Uniform sampling inside a state's region (used to build the composition table):
/// 20 000 draws, 1 000 from each state.
fn sampling(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    c.bench_function("sample_in_state_20k", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for s in qmap::edc::State::all() {
                for _ in 0..1000 {
                    acc += qmap::geometry::sample_in_state(s, &mut rng)[0];
                }
            }
            black_box(acc)
        })
    });
}

criterion_group!(benches, triplets, sampling);
