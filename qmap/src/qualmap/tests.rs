//! Unit tests of the qualitative map.

use super::*;
use crate::refine::RefineParams;

fn pooled(x: f64, y: f64) -> Pooled {
    Pooled {
        pose: [x, y, 0.0],
        cov: [[0.0; 3]; 3],
        az: [0.0; 3],
        range: None,
    }
}

#[test]
fn farthest_points_spread_and_keep_order() {
    let pool: Vec<Pooled> = (0..21).map(|i| pooled(i as f64 * 0.5, 0.0)).collect();
    let c = farthest_points(&pool, 3);
    // First, last, then the middle one.
    assert_eq!(c, vec![0, 10, 20]);
    assert_eq!(farthest_points(&pool, 50).len(), 21);
    assert!(farthest_points(&[], 4).is_empty());
}

/// Azimuths of every landmark from a pose (noiseless).
fn azimuths(pose: [f64; 3], lms: &[(u32, [f64; 2])]) -> BTreeMap<u32, f64> {
    lms.iter()
        .map(|(id, p)| {
            let a = (p[1] - pose[1]).atan2(p[0] - pose[0]) - pose[2];
            (*id, wrap_angle(a))
        })
        .collect()
}

#[test]
fn a_loop_of_keyframes_finds_the_true_state_deterministically() {
    let lms = [(1, [0.0, 0.0]), (2, [0.0, 2.0]), (3, [-1.2, 2.9])];
    let truth = crate::edc::classify(lms[0].1, lms[1].1, lms[2].1).unwrap();
    let run = || {
        let mut m = QualMap::new(QualMapParams::default(), 5).unwrap();
        for k in 0..16 {
            let t = k as f64 * 0.4;
            let pose = [2.5 * t.cos() + 0.5, 2.5 * t.sin() + 1.0, t + 1.6];
            m.add_keyframe(pose, &azimuths(pose, &lms)).unwrap();
        }
        m
    };
    let m = run();
    let (d, src) = m.get([1, 2, 3]).expect("observed");
    assert_eq!(src, Source::Observed);
    assert_eq!(d.argmax(), truth);
    assert!(d.p(truth) > 0.9, "{:?}", d.probs());
    assert!(m.chosen_views([1, 2, 3]) >= 4);
    assert!(m.views([1, 2, 3]) >= m.chosen_views([1, 2, 3]));
    let again = run();
    assert_eq!(again.get([1, 2, 3]).unwrap().0.probs(), d.probs());
}

#[test]
fn refinement_off_uses_the_chain_method() {
    let lms = [(1, [0.0, 0.0]), (2, [0.0, 2.0]), (3, [-1.2, 2.9])];
    let p = QualMapParams {
        refine: false,
        ..QualMapParams::default()
    };
    let mut m = QualMap::new(p, 5).unwrap();
    for k in 0..16 {
        let t = k as f64 * 0.4;
        let pose = [2.5 * t.cos() + 0.5, 2.5 * t.sin() + 1.0, t + 1.6];
        m.add_keyframe(pose, &azimuths(pose, &lms)).unwrap();
    }
    assert!(m.get([1, 2, 3]).is_some());
    let bad = QualMapParams {
        refine_params: RefineParams {
            samples: 0,
            ..RefineParams::default()
        },
        ..QualMapParams::default()
    };
    assert!(QualMap::new(bad, 0).is_err());
}
#[test]
fn ranges_and_pose_priors_pin_a_triplet_near_a_boundary() {
    // C is 3% of |AB| inside B's circle (state 9); views from a short arc 6–8 m away,
    // 1° azimuth and 2 cm range noise, poses known to 1 cm.
    use rand::rngs::ChaCha8Rng;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;
    let b = [0.0, 4.0];
    let c = [
        b[0] + 3.88 * (-20f64).to_radians().cos(),
        b[1] + 3.88 * (-20f64).to_radians().sin(),
    ];
    let lms = [(1, [0.0, 0.0]), (2, b), (3, c)];
    let truth = crate::edc::classify(lms[0].1, lms[1].1, lms[2].1).unwrap();
    assert_eq!(truth.number(), 9);
    let run = |params: QualMapParams| {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut m = QualMap::new(params, 1).unwrap();
        let cov = [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1e-5]];
        for k in 0..8 {
            let t = -0.9 + 0.08 * k as f64;
            let pose = [1.5 + 7.0 * t.cos(), 2.0 + 7.0 * t.sin(), 0.3 * k as f64];
            let mut az = azimuths(pose, &lms);
            let mut ranges = BTreeMap::new();
            for (id, p) in lms {
                let n: f64 = rng.sample(StandardNormal);
                *az.get_mut(&id).unwrap() += 1f64.to_radians() * n;
                let nr: f64 = rng.sample(StandardNormal);
                ranges.insert(id, (p[0] - pose[0]).hypot(p[1] - pose[1]) + 0.02 * nr);
            }
            m.add_keyframe_with_covariance(pose, cov, &az, &ranges)
                .unwrap();
        }
        m.get([1, 2, 3]).map(|(d, _)| d.p(truth)).unwrap_or(0.0)
    };
    let with_ranges = run(QualMapParams::default());
    let camera_only = run(QualMapParams {
        ranges: false,
        ..QualMapParams::default()
    });
    assert!(with_ranges > 0.9, "P(truth) with ranges {with_ranges}");
    assert!(
        with_ranges > camera_only,
        "ranges {with_ranges} vs camera only {camera_only}"
    );
}

#[test]
fn a_bad_keyframe_is_an_error() {
    let mut m = QualMap::new(QualMapParams::default(), 0).unwrap();
    let az: BTreeMap<u32, f64> = [(1, 0.1), (2, 0.2), (3, 0.3)].into_iter().collect();
    let mut cov = [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1e-5]];
    let neg: BTreeMap<u32, f64> = [(2, -1.0)].into_iter().collect();
    assert!(
        m.add_keyframe_with_covariance([0.0; 3], cov, &az, &neg)
            .is_err()
    );
    cov[1][1] = f64::NAN;
    assert!(
        m.add_keyframe_with_covariance([0.0; 3], cov, &az, &BTreeMap::new())
            .is_err()
    );
    let bad = QualMapParams {
        range_noise: 0.0,
        ..QualMapParams::default()
    };
    assert!(QualMap::new(bad, 0).is_err());
}

/// The corridor drive's `k`-th pose (0.25 m steps along x with a small wobble) and the
/// landmarks of `lms` within `range` of it.
fn corridor_view(lms: &[(u32, [f64; 2])], k: u32, range: f64) -> ([f64; 3], Vec<(u32, [f64; 2])>) {
    let x = 0.25 * k as f64;
    let pose = [x, 0.1 * (k as f64 * 0.7).sin(), 0.05 * (k as f64).cos()];
    let seen = lms
        .iter()
        .copied()
        .filter(|(_, p)| (p[0] - pose[0]).hypot(p[1] - pose[1]) <= range)
        .collect();
    (pose, seen)
}

/// A row of landmarks 1.5 m apart and a robot driving along it that sees those within
/// `range` of each pose (azimuths exact).
fn corridor_map(params: QualMapParams, landmarks: u32, range: f64) -> QualMap {
    let lms: Vec<(u32, [f64; 2])> = (1..=landmarks)
        .map(|i| (i, [1.5 * i as f64, if i % 2 == 0 { 1.0 } else { -1.2 }]))
        .collect();
    let mut m = QualMap::new(params, 3).unwrap();
    for k in 0..(landmarks * 6) {
        let (pose, seen) = corridor_view(&lms, k, range);
        m.add_keyframe(pose, &azimuths(pose, &seen)).unwrap();
    }
    m
}

#[test]
fn the_local_graph_keeps_fewer_triplets_than_the_dense_one_and_answers_the_rest() {
    let local = corridor_map(QualMapParams::default(), 12, 4.0);
    let dense = corridor_map(
        QualMapParams {
            dense: true,
            incremental: false,
            ..QualMapParams::default()
        },
        12,
        4.0,
    );
    assert_eq!(dense.graph().num_nodes(), 220);
    assert!(
        local.graph().num_nodes() < 220,
        "{}",
        local.graph().num_nodes()
    );
    assert!(local.kept_pairs() > 0);
    // The same views give the same observed estimates.
    assert_eq!(local.observed(), dense.observed());
    let mut local = local;
    local.propagate(&PropMethod::Greedy).unwrap();
    // A kept triplet is answered from the map; a far one on demand.
    let (&kept, d) = local.observed().iter().next().unwrap();
    assert_eq!(local.query(kept).unwrap().unwrap().0, *d);
    let far = [1, 6, 12];
    assert!(local.get(far).is_none());
    let (d, src) = local.query(far).unwrap().expect("composed on demand");
    assert_eq!(src, Source::Composed);
    assert!((d.probs().iter().sum::<f64>() - 1.0).abs() < 1e-9);
    // The cache gives the same answer; a non-canonical id is an error.
    assert_eq!(local.query(far).unwrap().unwrap().0, d);
    assert!(local.query([6, 1, 12]).is_err());
    assert!(local.query([1, 1, 12]).is_err());
    // A landmark never seen has no answer.
    assert!(local.query([1, 2, 99]).unwrap().is_none());
}

#[test]
fn incremental_propagation_over_the_whole_graph_equals_a_full_pass() {
    let params = QualMapParams {
        repropagate_hops: 16,
        repropagate_tolerance: 0.0,
        ..QualMapParams::default()
    };
    let lms: Vec<(u32, [f64; 2])> = (1..=9)
        .map(|i| (i, [1.5 * i as f64, if i % 2 == 0 { 1.0 } else { -1.2 }]))
        .collect();
    let mut inc = QualMap::new(params, 3).unwrap();
    let mut full = QualMap::new(
        QualMapParams {
            incremental: false,
            ..params
        },
        3,
    )
    .unwrap();
    for k in 0..54 {
        let (pose, seen) = corridor_view(&lms, k, 4.0);
        for m in [&mut inc, &mut full] {
            m.add_keyframe(pose, &azimuths(pose, &seen)).unwrap();
            if k % 9 == 8 {
                m.propagate(&PropMethod::Greedy).unwrap();
            }
        }
    }
    assert!(!full.composed().is_empty());
    // Every node is within 16 factor steps of a change here, so the incremental pass
    // pins nothing and must agree with the full one.
    assert_eq!(inc.composed(), full.composed());
}

#[test]
fn a_reestimate_within_the_tolerance_is_not_handed_to_the_graph() {
    // Noisy azimuths, so that most triplets are re-estimated with each new view.
    let lms: Vec<(u32, [f64; 2])> = (1..=9)
        .map(|i| (i, [1.5 * i as f64, if i % 2 == 0 { 1.0 } else { -1.2 }]))
        .collect();
    let tol = 0.05;
    let mut lazy = QualMap::new(
        QualMapParams {
            repropagate_tolerance: tol,
            ..QualMapParams::default()
        },
        3,
    )
    .unwrap();
    let mut exact = QualMap::new(
        QualMapParams {
            repropagate_tolerance: 0.0,
            ..QualMapParams::default()
        },
        3,
    )
    .unwrap();
    let mut held_back = 0;
    for k in 0..54 {
        let (pose, seen) = corridor_view(&lms, k, 4.0);
        let mut az = azimuths(pose, &seen);
        for (i, a) in az.values_mut().enumerate() {
            *a += 0.02 * ((k as f64) * 1.3 + i as f64 * 2.1).sin();
        }
        for m in [&mut lazy, &mut exact] {
            m.add_keyframe(pose, &az).unwrap();
            if k % 9 == 8 {
                m.propagate(&PropMethod::Greedy).unwrap();
            }
        }
        if k % 9 == 8 {
            // The graph's copy is always within the tolerance of the map's answer; with
            // 0 it is the answer itself.
            for (id, d) in lazy.observed() {
                let g = lazy.graph().estimate(*id).unwrap().unwrap();
                assert!(g.total_variation(d) <= tol, "{id:?}");
                held_back += usize::from(g != d);
            }
            for (id, d) in exact.observed() {
                assert_eq!(exact.graph().estimate(*id).unwrap().unwrap(), d, "{id:?}");
            }
        }
    }
    assert!(held_back > 0, "no re-estimate was held back");
    // Both answer with the same observed estimates.
    assert_eq!(lazy.observed(), exact.observed());
}

#[test]
fn neighbourhood_parameters_are_checked() {
    for p in [
        QualMapParams {
            neighbours: 1,
            ..QualMapParams::default()
        },
        QualMapParams {
            query_landmarks: 2,
            ..QualMapParams::default()
        },
        QualMapParams {
            repropagate_hops: 17,
            ..QualMapParams::default()
        },
        QualMapParams {
            repropagate_tolerance: 0.6,
            ..QualMapParams::default()
        },
        QualMapParams {
            repropagate_tolerance: f64::NAN,
            ..QualMapParams::default()
        },
    ] {
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("qualmap."), "{e}");
    }
}

/// Reliability of [`classify_gaussian`] on simulated data: true positions of A, B, C,
/// a Gaussian measurement of them with a random covariance, the classification of the
/// posterior (the measurement's Gaussian, flat prior) scored against the true state.
/// Returns the ECE over `draws` (10 bins of the top probability).
fn simulated_ece(draws: usize, shrink: f64) -> f64 {
    use nalgebra::{Matrix6, Vector6};
    use rand::rngs::ChaCha8Rng;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let mut rel = crate::metrics::Reliability::new();
    let mut n = 0;
    while n < draws {
        let x: [f64; 6] = std::array::from_fn(|_| rng.random_range(0.0..4.0));
        let Ok(truth) = crate::edc::classify([x[0], x[1]], [x[2], x[3]], [x[4], x[5]]) else {
            continue;
        };
        // A random covariance: σ from 2 cm to 0.6 m, random correlations.
        let sigma = 0.02 * 30f64.powf(rng.random_range(0.0..1.0));
        let g = Matrix6::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal));
        let cov = (g * g.transpose() / 6.0 + Matrix6::identity() * 0.2) * sigma * sigma;
        let l = cov.cholesky().unwrap().l();
        let z = Vector6::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal));
        let y = Vector6::from_column_slice(&x) + l * z;
        let mean: [f64; 6] = std::array::from_fn(|i| y[i]);
        let c: [[f64; 6]; 6] =
            std::array::from_fn(|r| std::array::from_fn(|k| cov[(r, k)] * shrink));
        let d = classify_gaussian(&mean, &c, 400, 0.05, n as u64).unwrap();
        rel.add(&d, truth);
        n += 1;
    }
    rel.ece()
}

#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug: run with --release")]
fn the_metric_classifier_is_calibrated_on_simulated_gaussian_data() {
    let ece = simulated_ece(4000, 1.0);
    assert!(ece < 0.03, "ECE {ece}");
    // The check can fail: a filter four times too confident is caught.
    let over = simulated_ece(4000, 0.25);
    assert!(over > 0.03, "over-confident ECE {over}");
}

#[test]
fn the_metric_classifier_is_deterministic_and_answers_a_clear_triplet() {
    let mean = [0.0, 0.0, 0.0, 2.0, -1.2, 2.9];
    let mut cov = [[0.0; 6]; 6];
    for (i, row) in cov.iter_mut().enumerate() {
        row[i] = 1e-4;
    }
    let truth = crate::edc::classify([0.0, 0.0], [0.0, 2.0], [-1.2, 2.9]).unwrap();
    let d = classify_gaussian(&mean, &cov, 200, 0.05, 3).unwrap();
    assert!(d.p(truth) > 0.95, "{:?}", d.probs());
    assert_eq!(classify_gaussian(&mean, &cov, 200, 0.05, 3).unwrap(), d);
    // A singular covariance gets a jitter; a non-finite input no answer.
    assert!(classify_gaussian(&mean, &[[0.0; 6]; 6], 50, 0.05, 1).is_some());
    cov[2][2] = f64::NAN;
    assert!(classify_gaussian(&mean, &cov, 50, 0.05, 1).is_none());
}

/// A metric belief that knows the true positions to `sigma`.
struct Known(Vec<(u32, [f64; 2])>, f64);
impl MetricBelief for Known {
    fn landmarks_gaussian(&self, ids: [u32; 3]) -> Option<([f64; 6], [[f64; 6]; 6])> {
        let mut mean = [0.0; 6];
        for (k, id) in ids.iter().enumerate() {
            let p = self.0.iter().find(|(i, _)| i == id)?.1;
            mean[2 * k] = p[0];
            mean[2 * k + 1] = p[1];
        }
        let mut cov = [[0.0; 6]; 6];
        for (i, row) in cov.iter_mut().enumerate() {
            row[i] = self.1 * self.1;
        }
        Some((mean, cov))
    }
}

#[test]
fn the_metric_belief_predicts_the_kept_triplets_and_composition_stays_apart() {
    let lms: Vec<(u32, [f64; 2])> = (1..=9)
        .map(|i| (i, [1.5 * i as f64, if i % 2 == 0 { 1.0 } else { -1.2 }]))
        .collect();
    let belief = Known(lms.clone(), 0.01);
    let mut m = corridor_map(QualMapParams::default(), 9, 4.0);
    m.propagate_with_metric(&PropMethod::Greedy, Some(&belief))
        .unwrap();
    assert!(!m.predicted().is_empty());
    assert!(!m.metric().is_empty());
    for (id, (d, src)) in m.predicted() {
        assert!(!m.observed().contains_key(id));
        let p = |l: u32| lms[(l - 1) as usize].1;
        assert_eq!(m.get(*id).unwrap().1, *src);
        if id.iter().all(|&l| l % 2 == id[0] % 2) {
            // Three on one line: C sits on the boundary of AB's line, the mass is
            // split among the states that meet there.
            continue;
        }
        let truth = crate::edc::classify(p(id[0]), p(id[1]), p(id[2])).unwrap();
        assert!(d.p(truth) > 0.5, "{id:?} {src:?} {:?}", d.probs());
    }
    // The estimates list every triplet once; the anchors come from copies.
    let est = m.estimates();
    let ids: BTreeSet<TripletId> = est.iter().map(|e| e.id).collect();
    assert_eq!(ids.len(), est.len());
    let metric_only = m.estimates_with(Prediction::Metric, &belief).unwrap();
    assert!(
        metric_only
            .iter()
            .all(|e| matches!(e.source, Source::Observed | Source::Metric))
    );
    let seed = m.estimates_with(Prediction::Composition, &belief).unwrap();
    assert!(
        seed.iter()
            .all(|e| matches!(e.source, Source::Observed | Source::Composed))
    );
    assert_eq!(m.estimates(), est);
    // A second propagation with the same belief reuses every classification.
    let before = m
        .metric()
        .into_iter()
        .map(|(k, d)| (k, d.clone()))
        .collect::<Vec<_>>();
    m.propagate_with_metric(&PropMethod::Greedy, Some(&belief))
        .unwrap();
    let after = m
        .metric()
        .into_iter()
        .map(|(k, d)| (k, d.clone()))
        .collect::<Vec<_>>();
    assert_eq!(before, after);
    // Without a belief the map is the seed's.
    m.propagate(&PropMethod::Greedy).unwrap();
    assert!(m.predicted().is_empty());
    let bad = QualMapParams {
        metric_inflation: 0.5,
        ..QualMapParams::default()
    };
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("qualmap.metric_inflation")
    );
}
