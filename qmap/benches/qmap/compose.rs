//! Composition table, triplet graph and propagation benchmarks.

use std::hint::black_box;

use criterion::{Criterion, criterion_group};
use qmap::compose::{CompositionTable, DEFAULT_BOX, TableParams, decode_default, default_table};
use qmap::dist::Dist;
use qmap::edc::{NUM_STATES, classify};
use qmap::graph::{GraphParams, Method, TripletGraph, TripletId};
use qmap::propagate::{BpParams, ExactParams};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

/// `nodes` random ordered triplets of landmarks `1..=l`, each observed with probability
/// `p_obs` by a noisy estimate peaked at the true state of random landmark positions.
fn random_graph(seed: u64, l: u32, nodes: usize, p_obs: f64) -> TripletGraph {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let pos: Vec<[f64; 2]> = (0..l)
        .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
        .collect();
    let mut ids: Vec<TripletId> = Vec::new();
    for a in 1..=l {
        for b in 1..=l {
            for c in 1..=l {
                if a != b && a != c && b != c {
                    ids.push([a, b, c]);
                }
            }
        }
    }
    for i in (1..ids.len()).rev() {
        let j = rng.random_range(0..=i);
        ids.swap(i, j);
    }
    ids.truncate(nodes);
    let mut g = TripletGraph::new(GraphParams::default());
    for &id in &ids {
        g.add_node(id).unwrap();
    }
    for &id in &ids {
        if rng.random::<f64>() < p_obs {
            let p = |x: u32| pos[x as usize - 1];
            let s = classify(p(id[0]), p(id[1]), p(id[2])).unwrap();
            let w: Vec<f64> = (0..NUM_STATES)
                .map(|k| rng.random::<f64>() * 0.3 + if k == s.index() { 1.5 } else { 0.0 })
                .collect();
            g.observe(id, Some(Dist::from_weights(&w).unwrap()))
                .unwrap();
        }
    }
    g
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
