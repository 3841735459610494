//! Single-triplet estimation: accuracy on noiseless scenarios, degenerate geometry,
//! incrementality and determinism.

use qmap::dist::Dist;
use qmap::edc::classify;
use qmap::error::QmapError;
use qmap::estimate::FullSampler;
use qmap::estimate::{
    EstimatorParams, Fallback, Method, MoveLength, Noise, TripletEstimator, View, estimate,
    simulate_views,
};
use qmap::triplet_bench::{BenchConfig, bench_scenario};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;

fn valid(d: &Dist) {
    let s: f64 = d.probs().iter().sum();
    assert!((s - 1.0).abs() < 1e-9, "sum {s}");
    assert!(d.probs().iter().all(|p| p.is_finite() && *p >= 0.0));
}

/// Noiseless random 3-view scenarios (landmarks and cameras uniform in the bench region):
/// the fast method's most probable state must be the true one.
#[test]
fn fast_noiseless_argmax_is_truth() {
    let cfg = BenchConfig::default();
    let noise = Noise::from_deg(0.0, 0.0);
    let params = EstimatorParams::default();
    let trials = 400;
    let mut ok = 0;
    for t in 0..trials {
        let (a, b, c, poses) = bench_scenario(&cfg, t);
        let mut rng = ChaCha8Rng::seed_from_u64(t as u64);
        let views = simulate_views(a, b, c, &poses, noise, &mut rng).unwrap();
        if let Ok(e) = estimate(&views, Method::Fast, noise, &params, 5) {
            valid(&e.distribution);
            if e.map_state == classify(a, b, c).unwrap() {
                ok += 1;
            }
        }
    }
    let rate = ok as f64 / trials as f64;
    eprintln!("fast noiseless argmax accuracy: {rate}");
    // The remaining cases are genuine multiple solutions of the 3-view system.
    assert!(rate >= 0.95, "accuracy {rate}");
}

fn degenerate_cases() -> Vec<Vec<View>> {
    let v = |a: f64, b: f64, c: f64, h: Option<f64>| View {
        a,
        b,
        c,
        heading: h,
        move_length: None,
        heading_sd: None,
    };
    vec![
        // camera on the line AB (A and B in the same direction), every view
        vec![
            v(0.2, 0.2, 1.0, Some(0.3)),
            v(-0.1, -0.1, 0.8, Some(0.3)),
            v(0.4, 0.4, 0.9, None),
        ],
        // camera between A and B (A and B opposite)
        vec![
            v(0.0, std::f64::consts::PI, 1.0, Some(1.0)),
            v(0.1, 2.0, 1.2, None),
        ],
        // parallel C rays / identical views
        vec![
            v(0.3, 0.9, 0.5, Some(0.0)),
            v(0.3, 0.9, 0.5, Some(0.0)),
            v(0.3, 0.9, 0.5, None),
        ],
        // all bearings zero
        vec![v(0.0, 0.0, 0.0, Some(0.0)), v(0.0, 0.0, 0.0, None)],
        // A and B 0.5° apart in every view (a camera almost on the line AB)
        vec![
            v(0.30, 0.30 + 0.5f64.to_radians(), 0.9, Some(1.2)),
            v(-0.40, -0.40 - 0.5f64.to_radians(), 0.1, Some(-0.7)),
            v(1.10, 1.10 + 0.5f64.to_radians(), -0.6, None),
        ],
        // contradictory: the headings point away from every locus, C on both sides
        vec![
            v(0.2, 1.0, 3.0, Some(3.1)),
            v(-2.9, 2.9, -3.0, Some(-3.1)),
            v(0.5, -0.5, 0.0, Some(1.5)),
            v(2.0, 2.2, -2.2, None),
        ],
        // A and B opposite (the camera between them) in every view
        vec![
            v(0.0, std::f64::consts::PI, 0.5, Some(0.2)),
            v(1.0, 1.0 - std::f64::consts::PI, 1.5, Some(0.2)),
            v(-1.0, -1.0 + std::f64::consts::PI, -0.5, None),
        ],
    ]
}

/// Every valid view set (finite azimuths, headings where needed) gets a distribution from
/// every method: degenerate or contradictory views are answered by a fallback that says
/// so, never by an error.
#[test]
fn degenerate_views_give_a_distribution_that_says_so() {
    let mut fell_back = 0;
    for noise in [Noise::from_deg(0.0, 0.0), Noise::from_deg(2.0, 5.0)] {
        for views in degenerate_cases() {
            for m in Method::ALL {
                let mut est =
                    TripletEstimator::new(m, noise, EstimatorParams::default(), 3).unwrap();
                for (i, v) in views.iter().enumerate() {
                    let e = est
                        .add_view(*v)
                        .unwrap_or_else(|e| panic!("{m:?} {views:?} view {i}: {e}"));
                    valid(&e.distribution);
                    assert_eq!(e.camera_states.len(), i + 1);
                    e.camera_states.iter().for_each(valid);
                    assert!(e.views_used.iter().all(|&k| k <= i));
                    match e.fallback {
                        None => assert_eq!(e.views_used, (0..=i).collect::<Vec<_>>()),
                        Some(Fallback::Widened) => {
                            assert!(e.widened);
                            assert_eq!(e.views_used.len(), i + 1);
                        }
                        Some(Fallback::FewerViews) => assert!(e.views_used.len() <= i),
                        Some(Fallback::Prior) => assert!(e.views_used.is_empty()),
                    }
                    if e.fallback.is_some() {
                        fell_back += 1;
                    }
                }
                valid(est.distribution());
            }
        }
    }
    // the contradictory sets do need fallbacks
    assert!(fell_back > 0);
}

/// World positions of A, B, C and camera poses.
type Scenario = ([f64; 2], [f64; 2], [f64; 2], Vec<[f64; 3]>);

#[test]
fn degenerate_worlds_give_a_distribution() {
    let noise = Noise::from_deg(2.0, 5.0);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let poses = [[1.0, -2.0, 0.3], [2.5, 0.5, 1.0], [0.5, 3.0, -2.0]];
    let cases: Vec<Scenario> = vec![
        // landmarks 1e-9 apart
        ([0.0, 0.0], [0.0, 1e-9], [0.5, 0.5], poses.to_vec()),
        // a camera on the line AB
        (
            [0.0, 0.0],
            [0.0, 1.0],
            [0.5, 0.5],
            vec![[0.0, -1.0, 0.2], [1.0, -1.0, 0.0], [2.0, 2.0, 1.0]],
        ),
        // huge coordinates
        (
            [1e12, 1e12],
            [1e12 + 1.0, 1e12],
            [1e12 + 0.5, 1e12 + 0.4],
            poses
                .iter()
                .map(|p| [p[0] + 1e12, p[1] + 1e12, p[2]])
                .collect(),
        ),
        (
            [0.0, 0.0],
            [1e150, 0.0],
            [5e149, 1e149],
            vec![[1e149, -1e150, 0.0], [0.0, 1e150, 1.0]],
        ),
    ];
    for (a, b, c, poses) in cases {
        match simulate_views(a, b, c, &poses, noise, &mut rng) {
            // views that could be simulated are valid input: always a distribution
            Ok(views) => {
                for m in Method::ALL {
                    let e = estimate(&views, m, noise, &EstimatorParams::default(), 9)
                        .unwrap_or_else(|e| panic!("{m:?}: {e}"));
                    valid(&e.distribution);
                }
            }
            Err(e) => assert!(!e.to_string().is_empty()),
        }
    }
    // coincident landmarks are an error, not a panic
    assert!(simulate_views([1.0, 1.0], [1.0, 1.0], [0.0, 0.0], &poses, noise, &mut rng).is_err());
}

#[test]
fn incremental_and_deterministic() {
    let cfg = BenchConfig::default();
    let noise = Noise::from_deg(2.0, 5.0);
    let (a, b, c, poses) = bench_scenario(&cfg, 4);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let views = simulate_views(a, b, c, &poses, noise, &mut rng).unwrap();
    for m in Method::ALL {
        let mut est = TripletEstimator::new(m, noise, EstimatorParams::default(), 42).unwrap();
        valid(est.distribution());
        let mut prev_entropy = f64::INFINITY;
        for (i, v) in views.iter().enumerate() {
            let e = est.add_view(*v).unwrap().clone();
            valid(&e.distribution);
            assert_eq!(e.camera_states.len(), i + 1);
            assert!(est.camera_state(i).is_ok() && est.camera_state(i + 1).is_err());
            prev_entropy = prev_entropy.min(e.distribution.entropy());
        }
        assert!(prev_entropy < 20f64.ln());
        let again = estimate(&views, m, noise, &EstimatorParams::default(), 42).unwrap();
        assert_eq!(
            &again.distribution,
            est.distribution(),
            "{m:?} not deterministic"
        );
    }
}

#[test]
fn bad_views_are_errors_and_leave_estimator_unchanged() {
    let noise = Noise::from_deg(2.0, 5.0);
    let mut est =
        TripletEstimator::new(Method::Fast, noise, EstimatorParams::default(), 0).unwrap();
    let bad = View {
        a: f64::NAN,
        b: 0.0,
        c: 0.0,
        heading: None,
        move_length: None,
        heading_sd: None,
    };
    assert!(est.add_view(bad).is_err());
    assert_eq!(est.views().len(), 0);
    let (a, b, c, poses) = bench_scenario(&BenchConfig::default(), 2);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let views = simulate_views(a, b, c, &poses, noise, &mut rng).unwrap();
    let first = View {
        heading: None,
        move_length: None,
        heading_sd: None,
        ..views[0]
    };
    est.add_view(first).unwrap();
    // the previous view has no heading: cannot chain
    assert!(est.add_view(views[1]).is_err());
    assert_eq!(est.views().len(), 1);
    est.set_last_heading(views[0].heading.unwrap()).unwrap();
    est.add_view(views[1]).unwrap();
    assert_eq!(est.views().len(), 2);
    assert!(
        TripletEstimator::new(
            Method::Full,
            Noise::from_deg(-1.0, 0.0),
            EstimatorParams::default(),
            0
        )
        .is_err()
    );
    let mut p = EstimatorParams::default();
    p.full.draws = 0;
    assert!(TripletEstimator::new(Method::Full, noise, p, 0).is_err());
}

#[test]
fn params_round_trip_through_serde() {
    let p = EstimatorParams::default();
    let s = serde_json::to_string(&p).unwrap();
    let back: EstimatorParams = serde_json::from_str(&s).unwrap();
    assert_eq!(back, p);
    let partial: EstimatorParams = serde_json::from_str(r#"{"full": {"draws": 8}}"#).unwrap();
    assert_eq!(partial.full.draws, 8);
    assert_eq!(partial.fast, p.fast);
}

/// Noiseless random 3-view scenarios: the full method is near one-hot on the truth
/// (P(truth) ≥ 0.9) in at least 90% of cases (95% measured on 200 release-build trials;
/// the rest are genuine multiple solutions of the 3-view system).
#[test]
fn full_noiseless_is_near_one_hot_on_truth() {
    let cfg = BenchConfig::default();
    let noise = Noise::from_deg(0.0, 0.0);
    let params = EstimatorParams::default();
    let trials = 60;
    let mut ok = 0;
    for t in 0..trials {
        let (a, b, c, poses) = bench_scenario(&cfg, t);
        let mut rng = ChaCha8Rng::seed_from_u64(t as u64);
        let views = simulate_views(a, b, c, &poses, noise, &mut rng).unwrap();
        if let Ok(e) = estimate(&views, Method::Full, noise, &params, 5) {
            valid(&e.distribution);
            if e.distribution.p(classify(a, b, c).unwrap()) >= 0.9 {
                ok += 1;
            }
        }
    }
    let rate = ok as f64 / trials as f64;
    eprintln!("full noiseless P(truth) >= 0.9 rate: {rate}");
    assert!(rate >= 0.9, "rate {rate}");
}

/// With noise the full method and the fast one are calibrated posteriors, and the seed's
/// fast method (measured azimuths and headings taken as exact: point masses) is not: its
/// mean log score (ln P(truth)) is far lower. When full or fast says p ≥ 0.6 it is right
/// about as often as it says.
#[test]
fn full_and_fast_are_calibrated_seed_fast_is_not() {
    let cfg = BenchConfig {
        trials: 80,
        methods: vec![Method::Full, Method::Fast],
        ..BenchConfig::default()
    };
    let rows = qmap::triplet_bench::run_bench(&cfg).unwrap();
    let (full, fast) = (&rows[0].1, &rows[1].1);
    let mut seed = cfg.clone();
    seed.methods = vec![Method::Fast];
    seed.params.fast = qmap::estimate::FastParams::seed();
    let old = &qmap::triplet_bench::run_bench(&seed).unwrap()[0].1;
    eprintln!(
        "log score full {} fast {} seed fast {}; brier full {} fast {} seed fast {}",
        full.log_score, fast.log_score, old.log_score, full.brier, fast.brier, old.brier
    );
    assert!(full.log_score > fast.log_score);
    assert!(fast.log_score > old.log_score + 0.5);
    assert!(fast.brier < old.brier);
    for (name, m) in [("full", full), ("fast", fast)] {
        // pooled reliability of the bins from 0.6 up
        let (mut p, mut f, mut n) = (0.0, 0.0, 0.0);
        for r in &m.reliability[3..] {
            if r[2] > 0.0 {
                p += r[0] * r[2];
                f += r[1] * r[2];
                n += r[2];
            }
        }
        assert!(n >= 20.0, "{name}: too few confident pairs: {n}");
        let (p, f) = (p / n, f / n);
        eprintln!("{name} confident bins: mean p {p}, frequency {f}");
        assert!((p - f).abs() < 0.15, "{name}: mean p {p} vs frequency {f}");
    }
}

#[test]
fn seed_tree_is_valid_reproducible_and_informative() {
    let cfg = BenchConfig::default();
    let noise = Noise::from_deg(2.0, 5.0);
    let mut params = EstimatorParams::default();
    params.full.sampler = FullSampler::SeedTree;
    params.full.tree.samples_per_view = 100;
    let mut p_truth = 0.0;
    let n = 16;
    for t in 0..n {
        let (a, b, c, poses) = bench_scenario(&cfg, t);
        let mut rng = ChaCha8Rng::seed_from_u64(t as u64);
        let views = simulate_views(a, b, c, &poses, noise, &mut rng).unwrap();
        let mut est = TripletEstimator::new(Method::Full, noise, params, 3).unwrap();
        let mut ok = true;
        for v in &views {
            let r = est.add_view(*v).cloned();
            match r {
                Ok(e) => {
                    let s: f64 = e.distribution.probs().iter().sum();
                    assert!((s - 1.0).abs() < 1e-9);
                    assert_eq!(e.camera_states.len(), est.views().len());
                }
                Err(QmapError::Degenerate(_)) => {
                    ok = false;
                    break;
                }
                Err(e) => panic!("{e}"),
            }
        }
        if !ok {
            continue;
        }
        let again = estimate(&views, Method::Full, noise, &params, 3).unwrap();
        assert_eq!(&again.distribution, est.distribution());
        p_truth += est.distribution().p(classify(a, b, c).unwrap());
    }
    let mean = p_truth / n as f64;
    // uniform would give 0.05; the chain sampler gives about 0.6 on these scenarios
    assert!(mean > 0.4, "mean P(truth) {mean}");
}

/// The views of `poses` with the true length of every move (relative error `rel_sd`).
fn with_move_lengths(views: &[View], poses: &[[f64; 3]], rel_sd: f64) -> Vec<View> {
    views
        .iter()
        .enumerate()
        .map(|(i, v)| View {
            move_length: poses.get(i + 1).map(|q| MoveLength {
                length: (q[0] - poses[i][0]).hypot(q[1] - poses[i][1]),
                rel_sd,
            }),
            ..*v
        })
        .collect()
}

/// Mean Brier score Σᵢ (Pᵢ − [i = truth])² of `d` against `truth`.
fn brier(d: &Dist, truth: qmap::edc::State) -> f64 {
    (1..=20u8)
        .map(|k| {
            let s = qmap::edc::State::new(k).unwrap();
            (d.p(s) - if s == truth { 1.0 } else { 0.0 }).powi(2)
        })
        .sum()
}

/// Measured move lengths (exact here, told 2%) make the fast method sharper and better:
/// over 100 of the bench's noisy scenarios (2°/5°) the mean entropy falls and the mean
/// Brier score improves (0.353 → 0.317 measured). On 1000 scenarios (release build) the
/// Brier score went 0.431 → 0.381 and the log score −1.11 → −1.00; the log score is
/// too heavy-tailed to test on 100.
#[test]
fn move_lengths_sharpen_fast() {
    let noise = Noise::from_deg(2.0, 5.0);
    let mut refined = EstimatorParams::default();
    refined.fast.chain.first_samples = 512;
    refined.fast.mass_refine_top = 8;
    let (mut b0, mut b1, mut h0, mut h1) = (0.0, 0.0, 0.0, 0.0);
    let trials = 100;
    for t in 0..trials {
        let (a, b, c, poses) = bench_scenario(&BenchConfig::default(), t);
        let mut rng = ChaCha8Rng::seed_from_u64(t as u64);
        let views = simulate_views(a, b, c, &poses, noise, &mut rng).unwrap();
        let lv = with_move_lengths(&views, &poses, 0.02);
        let truth = classify(a, b, c).unwrap();
        let e0 = estimate(&views, Method::Fast, noise, &refined, 1).unwrap();
        let e1 = estimate(&lv, Method::Fast, noise, &refined, 1).unwrap();
        b0 += brier(&e0.distribution, truth);
        b1 += brier(&e1.distribution, truth);
        h0 += e0.distribution.entropy();
        h1 += e1.distribution.entropy();
    }
    let n = trials as f64;
    assert!(b1 / n < b0 / n - 0.01, "Brier {} vs {}", b1 / n, b0 / n);
    assert!(h1 < h0, "entropy {h1} vs {h0}");
}

#[test]
fn bad_move_lengths_are_errors() {
    let noise = Noise::from_deg(2.0, 5.0);
    let mut est =
        TripletEstimator::new(Method::Fast, noise, EstimatorParams::default(), 0).unwrap();
    for (length, rel_sd) in [
        (0.0, 0.1),
        (1.0, 0.0),
        (f64::NAN, 0.1),
        (1.0, f64::INFINITY),
    ] {
        let v = View {
            a: 0.1,
            b: -0.1,
            c: 0.0,
            heading: Some(0.0),
            move_length: Some(MoveLength { length, rel_sd }),
            heading_sd: None,
        };
        let e = est.add_view(v).unwrap_err();
        assert!(e.to_string().contains("move_length"), "{e}");
        assert_eq!(est.views().len(), 0);
    }
    let mut p = EstimatorParams::default();
    p.fast.mass_refine_top = 4;
    p.fast.mass_refine_factor = 1;
    assert!(TripletEstimator::new(Method::Fast, noise, p, 0).is_err());
}

/// `views` with every move's own heading standard deviation set to `sd` (radians).
fn with_heading_sds(views: &[View], sd: f64) -> Vec<View> {
    let n = views.len();
    views
        .iter()
        .enumerate()
        .map(|(i, v)| View {
            heading_sd: (i + 1 < n).then_some(sd),
            ..*v
        })
        .collect()
}

/// A per-move heading sd equal to the heading noise is the same model: the estimate is
/// the same, number for number.
#[test]
fn heading_sds_equal_to_the_noise_change_nothing() {
    let noise = Noise::from_deg(2.0, 5.0);
    let cfg = BenchConfig {
        views: 5,
        ..BenchConfig::default()
    };
    let p = EstimatorParams::default();
    for t in 0..6 {
        let (a, b, c, poses) = bench_scenario(&cfg, t);
        let mut rng = ChaCha8Rng::seed_from_u64(t as u64);
        let views = simulate_views(a, b, c, &poses, noise, &mut rng).unwrap();
        let same = with_heading_sds(&views, noise.heading);
        let e0 = estimate(&views, Method::Fast, noise, &p, 3).unwrap();
        let e1 = estimate(&same, Method::Fast, noise, &p, 3).unwrap();
        assert_eq!(e0.distribution, e1.distribution, "trial {t}");
        // and a wider sd on every move widens the posterior
        let wide = with_heading_sds(&views, 3.0 * noise.heading);
        let e2 = estimate(&wide, Method::Fast, noise, &p, 3).unwrap();
        assert_ne!(e0.distribution, e2.distribution, "trial {t}");
    }
}

#[test]
fn bad_heading_sds_are_errors() {
    let noise = Noise::from_deg(2.0, 5.0);
    let mut est =
        TripletEstimator::new(Method::Fast, noise, EstimatorParams::default(), 0).unwrap();
    for sd in [0.0, -0.1, f64::NAN, f64::INFINITY] {
        let v = View {
            a: 0.1,
            b: -0.1,
            c: 0.0,
            heading: Some(0.0),
            move_length: None,
            heading_sd: Some(sd),
        };
        let e = est.add_view(v).unwrap_err();
        assert!(e.to_string().contains("heading_sd"), "{sd}: {e}");
        assert_eq!(est.views().len(), 0);
    }
}

/// The fit's degrees of freedom are m − k: 4n − 1 measurements against 3n + 2
/// unknowns, and with move lengths n − 1 more measurements and one more unknown.
#[test]
fn the_fit_counts_degrees_of_freedom() {
    let noise = Noise::from_deg(2.0, 5.0);
    let p = EstimatorParams::default();
    for n in [3usize, 5, 8] {
        let cfg = BenchConfig {
            views: n,
            ..BenchConfig::default()
        };
        let (a, b, c, poses) = bench_scenario(&cfg, 1);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let views = simulate_views(a, b, c, &poses, noise, &mut rng).unwrap();
        let e = estimate(&views, Method::Fast, noise, &p, 1).unwrap();
        let fit = e.fit.expect("fast reports its fit");
        assert_eq!(fit.dof, n - 3);
        assert!(fit.chi2.is_finite() && fit.chi2 >= 0.0 && fit.temper >= 1.0);
        let lv = with_move_lengths(&views, &poses, 0.02);
        let e = estimate(&lv, Method::Fast, noise, &p, 1).unwrap();
        assert_eq!(e.fit.unwrap().dof, 2 * n - 5);
        let b = estimate(&views, Method::Baseline, noise, &p, 1).unwrap();
        assert!(b.fit.is_none());
    }
}

/// Views noisier than the estimator is told (4°/10° against 2°/5°): tempering by the fit
/// (`fast.temper`, the default) improves the mean Brier and log scores over 60 bench
/// scenarios of 6 views.
#[test]
fn tempering_helps_when_the_noise_is_understated() {
    let told = Noise::from_deg(2.0, 5.0);
    let actual = Noise::from_deg(4.0, 10.0);
    let cfg = BenchConfig {
        views: 6,
        ..BenchConfig::default()
    };
    let on = EstimatorParams::default();
    assert!(on.fast.temper);
    let mut off = on;
    off.fast.temper = false;
    let (mut b0, mut b1, mut l0, mut l1) = (0.0, 0.0, 0.0, 0.0);
    let mut tempered = 0;
    let trials = 60;
    for t in 0..trials {
        let (a, b, c, poses) = bench_scenario(&cfg, t);
        let mut rng = ChaCha8Rng::seed_from_u64(100 + t as u64);
        let views = simulate_views(a, b, c, &poses, actual, &mut rng).unwrap();
        let truth = classify(a, b, c).unwrap();
        let e0 = estimate(&views, Method::Fast, told, &off, 1).unwrap();
        let e1 = estimate(&views, Method::Fast, told, &on, 1).unwrap();
        assert_eq!(e0.fit.unwrap().temper, 1.0);
        if e1.fit.unwrap().temper > 1.0 {
            tempered += 1;
        }
        b0 += brier(&e0.distribution, truth);
        b1 += brier(&e1.distribution, truth);
        l0 += qmap::metrics::log_score(&e0.distribution, truth);
        l1 += qmap::metrics::log_score(&e1.distribution, truth);
    }
    let n = trials as f64;
    eprintln!(
        "tempered {tempered}/{trials}: Brier {:.3} -> {:.3}, log score {:.3} -> {:.3}",
        b0 / n,
        b1 / n,
        l0 / n,
        l1 / n
    );
    assert!(tempered > trials / 3, "tempered {tempered} of {trials}");
    // measured 0.652 -> 0.546 and -2.29 -> -1.18
    assert!(b1 / n < b0 / n - 0.03, "Brier {} vs {}", b1 / n, b0 / n);
    assert!(l1 / n > l0 / n + 0.3, "log score {} vs {}", l1 / n, l0 / n);
}
