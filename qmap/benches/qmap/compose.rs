//! Composition table, triplet graph and propagation benchmarks.

use std::hint::black_box;

use criterion::{Criterion, criterion_group};
use qmap::compose::{CompositionTable, DEFAULT_BOX, TableParams, decode_default, default_table};
use qmap::dist::Dist;
use qmap::graph::{Method, TripletGraph};
use qmap::graph_bench::{self, Peak, RandomGraph};
use qmap::propagate::{BpParams, ExactParams};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;

/// `nodes` random ordered triplets of landmarks `1..=l`, each observed with probability
/// `p_obs` (noise 0.3, peak 1.5; [`qmap::graph_bench`]).
fn random_graph(seed: u64, l: u32, nodes: usize, p_obs: f64) -> TripletGraph {
    graph_bench::random_graph(
        &mut ChaCha8Rng::seed_from_u64(seed),
        &RandomGraph {
            landmarks: l,
            nodes,
            p_obs,
            noise: 0.3,
            peak: Peak::Fixed(1.5),
        },
    )
}

fn bench_table(c: &mut Criterion) {
    let mut g = c.benchmark_group("compose_table");
    g.sample_size(10);
    g.bench_function("generate_20000_per_pair", |b| {
        b.iter(|| {
            CompositionTable::generate(&TableParams {
                samples: 20_000,
                seed: 1,
                bbox: DEFAULT_BOX,
            })
            .unwrap()
        })
    });
    g.finish();
    c.bench_function("compose_table/decode_default", |b| {
        b.iter(|| decode_default().unwrap())
    });
    let t = default_table();
    let p1 = Dist::from_weights(&(1..=20).map(|x| x as f64).collect::<Vec<_>>()).unwrap();
    let p2 = Dist::from_weights(&(1..=20).map(|x| (21 - x) as f64).collect::<Vec<_>>()).unwrap();
    c.bench_function("compose_table/compose_dense_dists", |b| {
        b.iter(|| t.compose(black_box(&p1), black_box(&p2)))
    });
}

fn bench_propagation(c: &mut Criterion) {
    let big = random_graph(7, 15, 2730, 0.3);
    assert_eq!(big.num_factors(), 32760);
    let mut g = c.benchmark_group("propagation");
    g.sample_size(10);
    g.bench_function("greedy_15_landmarks_2730_nodes_30pct_observed", |b| {
        b.iter(|| big.propagate(&Method::Greedy).unwrap())
    });
    g.bench_function("decay_15_landmarks", |b| {
        b.iter(|| big.decay(0.5, &[]).unwrap())
    });
    g.bench_function("build_graph_15_landmarks_all_triplets", |b| {
        b.iter(|| {
            let mut t = TripletGraph::default();
            t.add_all_triplets(&(1..=15).collect::<Vec<u32>>()).unwrap();
            t
        })
    });
    // the GTSAM comparison: 4 landmarks, 20 ordered triplets
    for seed in [1u64, 2, 3] {
        let small = random_graph(100 + seed, 4, 20, 0.4);
        let name = format!(
            "exact_4_landmarks_20_nodes_{}_factors_seed{seed}",
            small.num_factors()
        );
        g.bench_function(name, |b| {
            b.iter(|| {
                small
                    .propagate(&Method::Exact(ExactParams::default()))
                    .unwrap()
            })
        });
    }
    let mid = random_graph(9, 4, 14, 0.4);
    g.bench_function("bp_4_landmarks_14_nodes", |b| {
        b.iter(|| {
            mid.propagate(&Method::LoopyBp(BpParams::default()))
                .unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, bench_table, bench_propagation);
