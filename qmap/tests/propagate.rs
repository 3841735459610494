//! Propagation over triplet graphs with the default composition table.

use proptest::prelude::*;
use qmap::compose::default_table;
use qmap::dist::Dist;
use qmap::edc::{NUM_STATES, State, classify};
use qmap::graph::{GraphParams, Method, TripletGraph, TripletId};
use qmap::propagate::{ExactParams, brute_force, exact, greedy};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

/// A graph over landmarks 1..=4 whose observed priors are noisy versions of the states
/// of random concrete landmark positions (so the joint is consistent).
fn random_graph(rng: &mut ChaCha8Rng, max_nodes: usize, p_obs: f64) -> TripletGraph {
    loop {
        let pos: Vec<[f64; 2]> = (0..4)
            .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
            .collect();
        let mut all: Vec<TripletId> = Vec::new();
        for a in 1..=4u32 {
            for b in 1..=4u32 {
                for c in 1..=4u32 {
                    if a != b && a != c && b != c {
                        all.push([a, b, c]);
                    }
                }
            }
        }
        // random subset of nodes
        for i in (1..all.len()).rev() {
            let j = rng.random_range(0..=i);
            all.swap(i, j);
        }
        all.truncate(max_nodes);
        let mut g = TripletGraph::new(GraphParams::default());
        for &id in &all {
            g.add_node(id).unwrap();
        }
        if g.num_factors() == 0 {
            continue;
        }
        for &id in &all {
            if rng.random::<f64>() < p_obs {
                let p = |l: u32| pos[l as usize - 1];
                let s = classify(p(id[0]), p(id[1]), p(id[2])).unwrap();
                let w: Vec<f64> = (0..NUM_STATES)
                    .map(|k| rng.random::<f64>() * 0.2 + if k == s.index() { 1.0 } else { 0.0 })
                    .collect();
                g.observe(id, Some(Dist::from_weights(&w).unwrap()))
                    .unwrap();
            }
        }
        return g;
    }
}

#[test]
fn exact_equals_brute_force_on_small_graphs() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut checked = 0;
    for _ in 0..12 {
        let nodes = rng.random_range(3..=4);
        let g = random_graph(&mut rng, nodes, 0.5);
        let m = g.model().unwrap();
        let b = brute_force(&m, 200_000).unwrap();
        let e = exact(&m, &ExactParams::default()).unwrap();
        for v in 0..m.num_vars() {
            for k in 0..NUM_STATES {
                assert!((b.marginals[v][k] - e.marginals[v][k]).abs() < 1e-9);
            }
        }
        checked += 1;
    }
    assert_eq!(checked, 12);
}

#[test]
#[ignore = "5-node brute force takes a few seconds in debug; run with --release --ignored"]
fn exact_equals_brute_force_on_five_node_graphs() {
    let mut rng = ChaCha8Rng::seed_from_u64(43);
    for _ in 0..3 {
        let g = random_graph(&mut rng, 5, 0.5);
        let m = g.model().unwrap();
        let b = brute_force(&m, 4_000_000).unwrap();
        let e = exact(&m, &ExactParams::default()).unwrap();
        for v in 0..m.num_vars() {
            for k in 0..NUM_STATES {
                assert!((b.marginals[v][k] - e.marginals[v][k]).abs() < 1e-9);
            }
        }
    }
}

#[test]
fn exact_refuses_beyond_the_limit_without_allocating() {
    let mut g = TripletGraph::default();
    g.add_all_triplets(&[1, 2, 3, 4, 5, 6]).unwrap();
    let r = g.propagate(&Method::Exact(ExactParams {
        max_factor_entries: 1 << 20,
        ..ExactParams::default()
    }));
    assert!(
        matches!(r, Err(qmap::error::QmapError::TooLarge { .. })),
        "{r:?}"
    );
}

#[test]
fn greedy_reaches_unobserved_nodes_and_keeps_observed() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let g = random_graph(&mut rng, 12, 0.4);
    let out = g.propagate(&Method::Greedy).unwrap();
    for (v, id) in out.ids.iter().enumerate() {
        if let Some(e) = g.estimate(*id).unwrap() {
            for k in 0..NUM_STATES {
                assert!((out.dists[v].probs()[k] - e.probs()[k]).abs() < 1e-15);
            }
        }
    }
    // every committed node is unobserved and appears once
    let mut seen = std::collections::HashSet::new();
    for id in &out.order {
        assert!(g.estimate(*id).unwrap().is_none());
        assert!(seen.insert(*id));
    }
}

#[test]
fn decay_levels_follow_the_seed_rules() {
    let mut g = TripletGraph::default();
    g.observe([1, 2, 3], Some(Dist::one_hot(State::new(3).unwrap())))
        .unwrap();
    g.observe([2, 3, 4], Some(Dist::one_hot(State::new(5).unwrap())))
        .unwrap();
    g.add_node([1, 2, 4]).unwrap();
    let l = g.decay(0.5, &[]).unwrap();
    assert_eq!(l, vec![1.0, 1.0, 0.75]);
    let l2 = g.decay(0.5, &[([1, 2, 3], 0.0)]).unwrap();
    // [1,2,3] at level 0 still counts as observed: (1 - 0.25)·(0 + 1)/2
    assert_eq!(l2[2], 0.375);
    assert!(g.decay(0.5, &[([9, 8, 7], 0.5)]).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn greedy_one_factor_equals_the_composition(
        w1 in proptest::collection::vec(0.0..1.0f64, NUM_STATES),
        w2 in proptest::collection::vec(0.0..1.0f64, NUM_STATES),
        hot in 0usize..NUM_STATES,
    ) {
        let mut w1 = w1;
        w1[hot] += 0.5;
        let mut w2 = w2;
        w2[NUM_STATES - 1 - hot] += 0.5;
        let (p1, p2) = (Dist::from_weights(&w1).unwrap(), Dist::from_weights(&w2).unwrap());
        let mut g = TripletGraph::default();
        g.observe([10, 20, 30], Some(p1.clone())).unwrap();
        g.observe([20, 30, 40], Some(p2.clone())).unwrap();
        g.add_node([10, 20, 40]).unwrap();
        let out = g.propagate(&Method::Greedy).unwrap();
        let t = default_table();
        let got = out.get([10, 20, 40]).unwrap();
        for k in 0..NUM_STATES {
            let mut want = 0.0;
            for i in 0..NUM_STATES {
                for j in 0..NUM_STATES {
                    want += p1.probs()[i] * p2.probs()[j] * t.get(i, j, k);
                }
            }
            prop_assert!((got.probs()[k] - want).abs() < 1e-12);
        }
        // the generic core gives the same
        let m = g.model().unwrap();
        let gm = greedy(&m).unwrap();
        prop_assert!((gm.marginals[2][0] - got.probs()[0]).abs() < 1e-15);
    }
}
