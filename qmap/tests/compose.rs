//! Composition and permutation tables: invariants of the shipped default table.

use proptest::prelude::*;
use qmap::compose::{CompositionTable, DEFAULT_BOX, TableParams, bc_to_ab, default_table};
use qmap::dist::Dist;
use qmap::edc::{NUM_STATES, State, classify, classify_frame};
use qmap::geometry::area;
use qmap::perm::{Perm, default_perm_tables};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

const N: usize = NUM_STATES;

fn st(i: usize) -> State {
    State::from_index(i).unwrap()
}

#[test]
fn rows_sum_to_one() {
    let t = default_table();
    for i in 0..N {
        for j in 0..N {
            let s: f64 = (0..N).map(|k| t.get(i, j, k)).sum();
            assert!((s - 1.0).abs() < 1e-12, "row ({i}, {j}) sums to {s}");
        }
    }
}

#[test]
fn mirror_symmetry_is_exact() {
    let t = default_table();
    for i in 0..N {
        for j in 0..N {
            for k in 0..N {
                let (mi, mj, mk) = (st(i).mirror(), st(j).mirror(), st(k).mirror());
                assert_eq!(t.get(i, j, k), t.get(mi.index(), mj.index(), mk.index()));
            }
        }
    }
}

#[test]
fn nonzero_count_is_near_the_seed_figure() {
    let nnz = default_table().nnz();
    assert!((2000..=2400).contains(&nnz), "nnz = {nnz}");
}

#[test]
fn composition_with_box_mixture_matches_direct_sampling() {
    // C uniform in the whole box is the area-weighted mixture of the states; composing
    // that mixture with BC:D = j must match sampling C in the box directly.
    let t = default_table();
    let w: Vec<f64> = (0..N).map(|i| area(st(i))).collect();
    let p1 = Dist::from_weights(&w).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for j in [0usize, 6, 13, 18] {
        let composed = t.compose(&p1, &Dist::one_hot(st(j)));
        let mut hist = [0.0; N];
        let m = 30_000;
        let mut got = 0;
        while got < m {
            let c = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..3.0)];
            // the geometry module's own sampler: an independent check of the table's
            let d = qmap::geometry::sample_in_state(st(j), &mut rng);
            let p = bc_to_ab(c, d);
            hist[classify_frame(p[0], p[1]).index()] += 1.0 / m as f64;
            got += 1;
        }
        let tv: f64 = 0.5
            * (0..N)
                .map(|k| (hist[k] - composed.probs()[k]).abs())
                .sum::<f64>();
        assert!(tv < 0.015, "BC:D = {}: TV {tv}", j + 1);
    }
}

#[test]
fn small_generation_is_close_to_default_and_cli_params_are_checked() {
    let small = CompositionTable::generate(&TableParams {
        samples: 2000,
        seed: 5,
        bbox: DEFAULT_BOX,
    })
    .unwrap();
    assert!(small.mean_tv(default_table()) < 0.03);
    assert!(
        CompositionTable::generate(&TableParams {
            samples: 10,
            seed: 0,
            bbox: [1.0, -1.0, 0.0, 1.0]
        })
        .is_err()
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn support_holds_for_concrete_points(
        cx in -2.0..2.0f64, cy in -2.0..3.0f64, dx in -2.0..2.0f64, dy in -2.0..3.0f64
    ) {
        let t = default_table();
        let i = classify_frame(cx, cy);
        let j = classify_frame(dx, dy);
        let p = bc_to_ab([cx, cy], [dx, dy]);
        let k = classify_frame(p[0], p[1]);
        prop_assert!(t.get(i.index(), j.index(), k.index()) > 0.0,
            "T[{i}][{j}][{k}] = 0 for C=({cx},{cy}) D'=({dx},{dy})");
    }

    #[test]
    fn support_holds_for_world_points(
        pts in proptest::collection::vec(-5.0..5.0f64, 8)
    ) {
        let [a, b, c, d] = [[pts[0], pts[1]], [pts[2], pts[3]], [pts[4], pts[5]], [pts[6], pts[7]]];
        let fab = qmap::edc::Frame::new(a, b);
        let fbc = qmap::edc::Frame::new(b, c);
        prop_assume!(fab.is_ok() && fbc.is_ok());
        let (cab, dbc) = (fab.unwrap().to_frame(c), fbc.unwrap().to_frame(d));
        let inside = |p: [f64; 2]| p[0] > -2.0 && p[0] < 2.0 && p[1] > -2.0 && p[1] < 3.0;
        prop_assume!(inside(cab) && inside(dbc));
        let i = classify(a, b, c).unwrap();
        let j = classify(b, c, d).unwrap();
        let k = classify(a, b, d).unwrap();
        prop_assert!(default_table().get(i.index(), j.index(), k.index()) > 0.0);
    }

    #[test]
    fn one_hot_composition_is_the_row(i in 0usize..N, j in 0usize..N) {
        let t = default_table();
        let c = t.compose(&Dist::one_hot(st(i)), &Dist::one_hot(st(j)));
        let row = t.row(st(i), st(j));
        for k in 0..N {
            prop_assert!((c.probs()[k] - row.probs()[k]).abs() < 1e-15);
            prop_assert!((c.probs()[k] - t.get(i, j, k)).abs() < 1e-15);
        }
    }

    #[test]
    fn composition_is_bilinear(w1 in proptest::collection::vec(0.01..1.0f64, N),
                               w2 in proptest::collection::vec(0.01..1.0f64, N)) {
        let t = default_table();
        let (p1, p2) = (Dist::from_weights(&w1).unwrap(), Dist::from_weights(&w2).unwrap());
        let c = t.compose(&p1, &p2);
        for k in 0..N {
            let mut want = 0.0;
            for i in 0..N { for j in 0..N { want += p1.probs()[i] * p2.probs()[j] * t.get(i, j, k); } }
            prop_assert!((c.probs()[k] - want).abs() < 1e-12);
        }
    }

    #[test]
    fn permutation_tables_cover_concrete_points(cx in -2.0..2.0f64, cy in -2.0..3.0f64) {
        let (a, b, c) = ([0.0, 0.0], [0.0, 1.0], [cx, cy]);
        prop_assume!(cx.hypot(cy) > 1e-6);
        let i = classify_frame(cx, cy).index();
        let pt = default_perm_tables();
        for (p, pts) in [
            (Perm::AcB, (a, c, b)), (Perm::CaB, (c, a, b)),
            (Perm::BcA, (b, c, a)), (Perm::CbA, (c, b, a)), (Perm::BaC, (b, a, c)),
        ] {
            let s = classify(pts.0, pts.1, pts.2).unwrap();
            prop_assert!(pt.get(p).get(i, s.index()) > 0.0, "{p:?}");
        }
        // exact swap relations hold pointwise
        prop_assert_eq!(classify(c, a, b).unwrap(), classify(a, c, b).unwrap().swap());
        prop_assert_eq!(classify(b, a, c).unwrap(), classify(a, b, c).unwrap().swap());
    }
}

#[test]
fn permutation_maps_are_involutions_where_they_must_be() {
    let pt = default_perm_tables();
    // BA:C applied twice is the identity on distributions
    let ba = pt.get(Perm::BaC);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for _ in 0..20 {
        let w: Vec<f64> = (0..N).map(|_| rng.random::<f64>()).collect();
        let d = Dist::from_weights(&w).unwrap();
        let back = ba.forward(&ba.forward(&d));
        for k in 0..N {
            assert!((back.probs()[k] - d.probs()[k]).abs() < 1e-15);
        }
    }
    // the swap inside a permuted frame is an involution: (CA:B ∘ swap) = AC:B
    for i in 0..N {
        for s in 0..N {
            let ac = pt.get(Perm::AcB).get(i, s);
            let ca = pt.get(Perm::CaB).get(i, N - 1 - s);
            assert_eq!(ac, ca);
        }
    }
    for p in Perm::ALL {
        let id = [7, 8, 9];
        assert_eq!(p.inverse().apply(p.apply(id)), id);
    }
}
