//! Unit tests of the gain model.

use super::composition::{Tri, sort3, sparse_composition_levels, tri_pairs};
use super::estimator::thin_views;
use crate::error::PlannerError;
use qmap::estimate::EstimatorParams;
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rustc_hash::FxHashMap;
use std::collections::BTreeMap;
#[test]
fn sparse_composition_levels_equal_the_dense_reference() {
    use rand::RngExt;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let ids: Vec<u32> = (10..18).collect();
    for _ in 0..20 {
        let mut known: BTreeMap<TripletKey, f64> = BTreeMap::new();
        for i in 0..ids.len() {
            for j in i + 1..ids.len() {
                for k in j + 1..ids.len() {
                    if rng.random_range(0.0..1.0) < 0.3 {
                        known.insert([ids[i], ids[j], ids[k]], rng.random_range(0.05..1.0));
                    }
                }
            }
        }
        let dense = composition_levels(&ids, &known, 0.5);
        let ix = |id: u32| (id - 10) as usize;
        let levels: FxHashMap<Tri, f64> = known
            .iter()
            .map(|(k, v)| (sort3(ix(k[0]), ix(k[1]), ix(k[2])), *v))
            .collect();
        let mut pairs: FxHashMap<[usize; 2], Vec<(usize, f64)>> = FxHashMap::default();
        for (&t, &v) in &levels {
            for (p, third) in tri_pairs(t) {
                pairs.entry(p).or_default().push((third, v));
            }
        }
        for list in pairs.values_mut() {
            list.sort_by_key(|e| e.0);
        }
        let sparse = sparse_composition_levels(&pairs, 0.5);
        assert_eq!(sparse.len(), dense.len());
        for (k, v) in &dense {
            let s = sparse[&sort3(ix(k[0]), ix(k[1]), ix(k[2]))];
            assert!((s - v).abs() < 1e-12, "{k:?}: {s} vs {v}");
        }
    }
}

use super::*;

#[test]
fn params_validate_accepts_defaults_and_names_bad_fields() {
    assert!(GainParams::default().validate().is_ok());
    let field_of = |p: GainParams| match p.validate() {
        Err(PlannerError::InvalidParam { field, .. }) | Err(PlannerError::NonFinite { field }) => {
            field
        }
        other => panic!("expected a parameter error, got {other:?}"),
    };
    let d = GainParams::default;
    let mut est = EstimatorParams::default();
    est.fast.sigma_scale = -1.0;
    let cases: Vec<(GainParams, &str)> = vec![
        (
            GainParams {
                azimuth_noise_deg: 0.0,
                ..d()
            },
            "azimuth_noise_deg",
        ),
        (
            GainParams {
                azimuth_noise_deg: 200.0,
                ..d()
            },
            "azimuth_noise_deg",
        ),
        (
            GainParams {
                prior_sigma: f64::NAN,
                ..d()
            },
            "prior_sigma",
        ),
        (
            GainParams {
                few_view_inflation: [100.0, 0.5],
                ..d()
            },
            "few_view_inflation[1]",
        ),
        (
            GainParams {
                outer_samples: 0,
                ..d()
            },
            "outer_samples",
        ),
        (
            GainParams {
                inner_samples: 1_000_000_000,
                ..d()
            },
            "inner_samples",
        ),
        (GainParams { alpha: 1.5, ..d() }, "alpha"),
        (
            GainParams {
                composition_weight: -0.5,
                ..d()
            },
            "composition_weight",
        ),
        (
            GainParams {
                rescore_top: usize::MAX,
                ..d()
            },
            "rescore_top",
        ),
        (
            GainParams {
                rescore_samples: 0,
                ..d()
            },
            "rescore_samples",
        ),
        (
            GainParams {
                rescore_max_views: 0,
                ..d()
            },
            "rescore_max_views",
        ),
        (
            GainParams {
                heading_noise_deg: -0.1,
                ..d()
            },
            "heading_noise_deg",
        ),
        (
            GainParams {
                min_view_gain: 2.0,
                ..d()
            },
            "min_view_gain",
        ),
        (
            GainParams {
                saturation: f64::NEG_INFINITY,
                ..d()
            },
            "saturation",
        ),
        (
            GainParams {
                scored_triplets: usize::MAX,
                ..d()
            },
            "scored_triplets",
        ),
        (
            GainParams {
                estimator: est,
                ..d()
            },
            "estimator.fast.sigma_scale",
        ),
    ];
    for (p, want) in cases {
        assert_eq!(field_of(p), want);
    }
    // Stage B off and a single triplet per candidate are valid.
    assert!(
        GainParams {
            rescore_top: 0,
            rescore_triplets: 0,
            ..d()
        }
        .validate()
        .is_ok()
    );
}

fn lms() -> BTreeMap<u32, LandmarkGauss> {
    let c = [[0.01, 0.0], [0.0, 0.01]];
    [
        (1, [0.0, 0.0]),
        (2, [0.0, 2.0]),
        (3, [1.5, 1.0]),
        (4, [-1.5, 3.0]),
    ]
    .into_iter()
    .map(|(id, m)| (id, LandmarkGauss::new(m, c)))
    .collect()
}

#[test]
fn more_views_raise_the_surrogate_isc() {
    let p = GainParams::default();
    let bank = NoiseBank::new(&p);
    let l = lms();
    let key = [1, 2, 3];
    let mut rec = TripletRecord::default();
    let (_, post1) =
        expected_triplet_posterior(&key, Some(&rec), &l, [3.0, -1.0], &p, &bank).unwrap();
    rec.views = vec![[3.0, -1.0], [3.5, 0.5]];
    let (pre3, post3) =
        expected_triplet_posterior(&key, Some(&rec), &l, [3.0, 3.0], &p, &bank).unwrap();
    assert!(post3 >= pre3);
    assert!(post3 > post1, "{post3} vs {post1}");
}

#[test]
fn host_isc_caps_the_gain() {
    let p = GainParams::default();
    let bank = NoiseBank::new(&p);
    let l = lms();
    let mut map = TripletMap::new(0.2);
    map.record_view([3.0, -1.0], &[1, 2, 3]);
    map.set_isc([3, 1, 2], 0.99).unwrap();
    let (present, post) = expected_triplet_posterior(
        &[1, 2, 3],
        map.records.get(&[1, 2, 3]),
        &l,
        [3.0, 3.0],
        &p,
        &bank,
    )
    .unwrap();
    assert_eq!(present, 0.99);
    assert!(post - present <= 0.01 + 1e-12);
    assert!(map.set_isc([1, 1, 2], 0.5).is_err());
    assert!(map.set_isc([1, 2, 3], f64::NAN).is_err());
}

#[test]
fn a_view_next_to_a_recorded_one_gains_nothing() {
    let p = GainParams::default();
    let l = lms();
    let mut map = TripletMap::new(0.6);
    map.record_view([3.0, -1.0], &[1, 2, 3]);
    map.record_view([3.0, 3.0], &[1, 2, 3]);
    // Closer than the spacing to a recorded view (not only the last): not recorded.
    map.record_view([3.2, -1.1], &[1, 2, 3]);
    assert_eq!(map.records[&[1, 2, 3]].views.len(), 2);
    map.set_isc([1, 2, 3], 0.3).unwrap();
    let ctx = GainContext::new(&l, &map, &p, 6.0);
    let near = ctx.gain([3.2, -1.1], &[1, 2, 3]);
    assert_eq!(near.triplets_seen, 0);
    assert_eq!(near.observed, 0.0);
    let far = ctx.gain([0.5, 4.0], &[1, 2, 3]);
    assert_eq!(far.triplets_seen, 1);
    assert!(far.observed > 0.0, "{far:?}");
    let b = ctx.rescore(&[([3.2, -1.1, 0.0], &[1, 2, 3][..])]);
    assert_eq!(b[0].observed, 0.0);
    // A new place removes at least `min_view_gain` of the remaining uncertainty in
    // stage A, however sure the metric surrogate already is.
    assert!(
        far.observed >= p.min_view_gain * (1.0 - 0.3) - 1e-12,
        "{far:?}"
    );
    let off = GainParams {
        min_view_gain: 0.0,
        ..GainParams::default()
    };
    let ctx0 = GainContext::new(&l, &map, &off, 6.0);
    assert!(ctx0.gain([0.5, 4.0], &[1, 2, 3]).observed <= far.observed + 1e-12);
}

#[test]
fn composition_reaches_unseen_triplets() {
    let mut known = BTreeMap::new();
    known.insert([1, 2, 3], 0.8);
    known.insert([2, 3, 4], 0.6);
    let lv = composition_levels(&[1, 2, 3, 4], &known, 0.5);
    // {1,2,4} and {1,3,4} get (1−α²)(0.8+0.6)/2 = 0.525
    assert!((lv[&[1, 2, 4]] - 0.525).abs() < 1e-12);
    assert!((lv[&[1, 3, 4]] - 0.525).abs() < 1e-12);
    assert!(!lv.contains_key(&[1, 2, 3]));
}

#[test]
fn context_gain_counts_observed_and_composed() {
    let p = GainParams::default();
    let l = lms();
    let mut map = TripletMap::new(0.2);
    map.record_view([3.0, -1.0], &[1, 2, 3]);
    map.set_isc([1, 2, 3], 0.5).unwrap();
    map.set_isc([2, 3, 4], 0.6).unwrap();
    let ctx = GainContext::new(&l, &map, &p, 6.0);
    let g = ctx.gain([3.0, 3.0], &[1, 2, 3]);
    assert_eq!(g.triplets_seen, 1);
    assert!(g.observed > 0.0);
    // {1,2,3} rises: {1,2,4}/{1,3,4} compose from it and {2,3,4}.
    assert!(g.composed > 0.0, "{g:?}");
    let none = ctx.gain([3.0, 3.0], &[1, 2]);
    assert_eq!(none.total(), 0.0);
}

#[test]
fn sort3_sorts_every_order() {
    for t in [[1, 2, 3], [1, 1, 2], [1, 2, 2], [4, 4, 4], [0, 7, 3]] {
        let mut want = t;
        want.sort_unstable();
        for [i, j, k] in [
            [0, 1, 2],
            [0, 2, 1],
            [1, 0, 2],
            [1, 2, 0],
            [2, 0, 1],
            [2, 1, 0],
        ] {
            assert_eq!(sort3(t[i], t[j], t[k]), want, "{t:?}");
        }
    }
}

#[test]
fn fast_state_agrees_with_qmap_classify() {
    let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(9);
    use rand::RngExt;
    for _ in 0..2000 {
        let mut p = || [rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)];
        let (a, b, c) = (p(), p(), p());
        let want = qmap::edc::classify(a, b, c).unwrap().index();
        assert_eq!(fast_state(a, b, c), Some(want), "{a:?} {b:?} {c:?}");
    }
    assert_eq!(fast_state([1.0, 1.0], [1.0, 1.0], [0.0, 0.0]), None);
}

#[test]
fn thin_views_keeps_first_and_last_in_order() {
    let v: Vec<[f64; 2]> = (0..10).map(|i| [i as f64, 0.0]).collect();
    assert_eq!(thin_views(&v, 20), v);
    let t = thin_views(&v, 4);
    assert_eq!(t.len(), 4);
    assert_eq!(t[0], v[0]);
    assert_eq!(t[3], v[9]);
    assert!(t.windows(2).all(|w| w[0][0] < w[1][0]));
    assert_eq!(thin_views(&v, 1), vec![v[9]]);
}

#[test]
fn stage_b_gain_is_the_estimator_posterior_minus_present() {
    let p = GainParams {
        composition_weight: 0.0,
        ..GainParams::default()
    };
    let l = lms();
    let mut map = TripletMap::new(0.2);
    map.record_view([3.0, -1.0], &[1, 2, 3]);
    map.record_view([3.5, 0.5], &[1, 2, 3]);
    map.set_isc([1, 2, 3], 0.3).unwrap();
    let ctx = GainContext::new(&l, &map, &p, 6.0);
    let q = [-2.0, 1.0, 0.0];
    let t = ctx.rescore(&[(q, &[1, 2, 3])]);
    let (present, post, _) = ctx.estimator_posterior(&[1, 2, 3], q).unwrap();
    assert_eq!(present, 0.3);
    assert_eq!(t[0].stage, GainStage::Estimator);
    assert_eq!(t[0].triplets_estimated, 1);
    assert!((t[0].observed - (post - present).max(0.0)).abs() < 1e-12);
    assert!(ctx.estimator_posterior(&[1, 2, 9], q).is_err());
    // Cap of zero triplets: the stage-A posteriors are kept.
    let p0 = GainParams {
        rescore_triplets: 0,
        ..p.clone()
    };
    let ctx0 = GainContext::new(&l, &map, &p0, 6.0);
    let t0 = ctx0.rescore(&[(q, &[1, 2, 3])]);
    let a = ctx0.gain([q[0], q[1]], &[1, 2, 3]);
    assert_eq!(t0[0].triplets_estimated, 0);
    assert!((t0[0].observed - a.observed).abs() < 1e-12);
}

#[test]
fn unknown_landmark_is_an_error() {
    let p = GainParams::default();
    let bank = NoiseBank::new(&p);
    assert!(expected_triplet_posterior(&[1, 2, 9], None, &lms(), [0.0, 0.0], &p, &bank).is_err());
}

#[test]
fn stage_a_scores_the_least_known_triplets_up_to_the_cap() {
    let l = lms();
    let mut map = TripletMap::new(0.2);
    map.record_view([3.0, -1.0], &[1, 2, 3, 4]);
    // Four triplets in view: one saturated, three below in level 0.1 < 0.3 < 0.5.
    map.set_isc([1, 2, 3], 0.9).unwrap();
    map.set_isc([1, 2, 4], 0.5).unwrap();
    map.set_isc([1, 3, 4], 0.1).unwrap();
    map.set_isc([2, 3, 4], 0.3).unwrap();
    let q = [0.5, 4.0];
    let all = GainParams {
        scored_triplets: 0,
        ..GainParams::default()
    };
    let ctx = GainContext::new(&l, &map, &all, 6.0);
    let (in_view, seen) = ctx.visible_posteriors(q, &[1, 2, 3, 4]);
    assert_eq!(in_view, 4);
    assert_eq!(seen.len(), 3, "the saturated one is not scored");
    let two = GainParams {
        scored_triplets: 2,
        ..GainParams::default()
    };
    let ctx2 = GainContext::new(&l, &map, &two, 6.0);
    let (in_view2, seen2) = ctx2.visible_posteriors(q, &[1, 2, 3, 4]);
    assert_eq!(in_view2, 4);
    let keys: Vec<Tri> = seen2.iter().map(|s| s.t).collect();
    // Dense indices of ids 1..=4 are 0..=3; {1,3,4} and {2,3,4} are the least known.
    assert_eq!(keys, vec![[0, 2, 3], [1, 2, 3]]);
    let g = ctx2.gain(q, &[1, 2, 3, 4]);
    assert_eq!(g.triplets_seen, 4);
    assert!(g.observed <= ctx.gain(q, &[1, 2, 3, 4]).observed + 1e-12);
}
