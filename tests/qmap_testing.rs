//! `qmap`'s property-testing support (feature `testing`) used from outside the crate: the
//! composition laws on the shipped table, the strategies, and the symmetry laws of the
//! estimators.

use proptest::prelude::*;
use qmap::compose::default_table;
use qmap::estimate::{EstimatorParams, Method, Noise, estimate, simulate_views};
use qmap::graph::Method as Propagation;
use qmap::testing::{
    arb_dist, arb_scene, arb_state, arb_triplet_graph, boundary_distance, check_estimator_symmetry,
    check_mirror_symmetry, check_one_hot_row, check_row_sums, check_support,
};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;

#[test]
fn shipped_table_rows_and_mirror_symmetry() {
    check_row_sums(default_table(), 1e-12).unwrap();
    // the table pools mirrored cells: the symmetry is exact
    check_mirror_symmetry(default_table(), 0.0).unwrap();
}

/// The laws catch a broken table: one row moved off its mirror image.
#[test]
fn the_checks_fail_on_a_broken_table() {
    struct Skewed;
    impl qmap::testing::ComposeTable for Skewed {
        fn entry(&self, i: usize, j: usize, k: usize) -> f64 {
            let t = default_table();
            if (i, j) == (0, 5) {
                // row (1, 6) replaced by the one-hot of state 1: sums to 1, not mirrored
                if k == 0 { 1.0 } else { 0.0 }
            } else {
                t.get(i, j, k)
            }
        }
        fn compose(&self, p1: &qmap::dist::Dist, p2: &qmap::dist::Dist) -> qmap::dist::Dist {
            default_table().compose(p1, p2)
        }
    }
    assert!(check_row_sums(&Skewed, 1e-12).is_ok());
    assert!(check_mirror_symmetry(&Skewed, 1e-12).is_err());
    let s = |k| qmap::edc::State::new(k).unwrap();
    assert!(check_one_hot_row(&Skewed, s(1), s(6), 1e-12).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn shipped_table_one_hot_rows(i in arb_state(), j in arb_state()) {
        prop_assert!(check_one_hot_row(default_table(), i, j, 1e-15).is_ok());
    }

    #[test]
    fn shipped_table_support(cx in -2.0..2.0f64, cy in -2.0..3.0f64, dx in -2.0..2.0f64, dy in -2.0..3.0f64) {
        prop_assume!(boundary_distance(cx, cy) > 1e-9 && boundary_distance(dx, dy) > 1e-9);
        let r = check_support(default_table(), [cx, cy], [dx, dy]);
        prop_assert!(r.is_ok(), "{:?}", r);
    }

    #[test]
    fn composing_arbitrary_distributions_gives_a_distribution(p1 in arb_dist(), p2 in arb_dist()) {
        let c = default_table().compose(&p1, &p2);
        let s: f64 = c.probs().iter().sum();
        prop_assert!((s - 1.0).abs() < 1e-9 && c.probs().iter().all(|p| *p >= 0.0));
    }

    #[test]
    fn greedy_propagation_of_arbitrary_graphs_is_valid(g in arb_triplet_graph(5)) {
        let m = g.propagate(&Propagation::Greedy).unwrap();
        for id in g.node_ids() {
            let d = m.get(id).unwrap();
            let s: f64 = d.probs().iter().sum();
            prop_assert!((s - 1.0).abs() < 1e-9);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Mirroring the world and exchanging the labels of A and B map the fast method's
    /// distribution by the mirror and the swap of the states (noiseless views). The
    /// chain's grid is laid out from A and its C draws are random, so the laws hold up to
    /// quadrature: over 400 noiseless bench triplets the TV distance has median 0, 90th
    /// percentile 10⁻¹⁴ and maximum 0.32 (a state boundary within the grid's resolution);
    /// an estimator that ignored the symmetry would be near 1.
    #[test]
    fn fast_estimator_is_mirror_and_swap_symmetric((l, poses) in arb_scene(3.0, 3), seed in 0u64..1000) {
        let noise = Noise::from_deg(0.0, 0.0);
        let views = simulate_views(l[0], l[1], l[2], &poses, noise, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        let params = EstimatorParams::default();
        let f = |v: &[qmap::estimate::View]| estimate(v, Method::Fast, noise, &params, seed).map(|e| e.distribution);
        let r = check_estimator_symmetry(f, &views, 0.5);
        prop_assert!(r.is_ok(), "{:?}", r);
    }
}
