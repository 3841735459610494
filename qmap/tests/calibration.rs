//! Calibration and no-refusal checks on simulated data the estimators were not tuned on:
//! random 3-view scenarios (landmarks and cameras uniform in the bench region, random
//! headings) from a fresh master seed. A calibrated estimator's expected calibration
//! error (10 bins of the top probability) over many draws is itself the test; with 2000
//! draws the sampling error of the ECE of a perfectly calibrated estimator is about 0.02.
//!
//! Slow in debug builds (ignored there); run with
//! `cargo test --release -p qmap --test lib calibration`.

use qmap::estimate::Method;
use qmap::triplet_bench::{BenchConfig, MethodSummary, run_bench};

/// A master seed used by no tuning run (the bench defaults use 0, the tuning runs 101).
const FRESH_SEED: u64 = 0x00CA_11B8;

fn run(method: Method, noise: (f64, f64), trials: usize) -> MethodSummary {
    let cfg = BenchConfig {
        trials,
        noise_deg: noise.0,
        heading_noise_deg: noise.1,
        seed: FRESH_SEED,
        methods: vec![method],
        ..BenchConfig::default()
    };
    let s = run_bench(&cfg).unwrap().remove(0).1;
    eprintln!(
        "{} at {}°/{}°: {trials} trials, accuracy {:.3}, Brier {:.3}, log {:.3}, ECE {:.3}, refusals {}, fallbacks {}",
        method.name(),
        noise.0,
        noise.1,
        s.accuracy,
        s.brier,
        s.log_score,
        s.ece,
        s.failures,
        s.fallbacks
    );
    s
}

/// The fast method: no refusal at any noise level, ECE ≤ 0.10 at 2°/5°.
#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug: run in release")]
fn fast_is_calibrated_and_never_refuses() {
    for noise in [(0.0, 0.0), (2.0, 5.0), (3.0, 7.0)] {
        let s = run(Method::Fast, noise, 2000);
        assert_eq!(s.failures, 0, "refusals at {noise:?}");
        if noise == (2.0, 5.0) {
            assert!(s.ece <= 0.10, "ECE {}", s.ece);
        }
    }
}

/// The full method: no refusal at any noise level, ECE ≤ 0.05 at 2°/5°.
#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug: run in release")]
fn full_is_calibrated_and_never_refuses() {
    for (noise, trials) in [((0.0, 0.0), 1000), ((2.0, 5.0), 2000), ((3.0, 7.0), 1000)] {
        let s = run(Method::Full, noise, trials);
        assert_eq!(s.failures, 0, "refusals at {noise:?}");
        if noise == (2.0, 5.0) {
            assert!(s.ece <= 0.05, "ECE {}", s.ece);
        }
    }
}

/// The seed's fast method (exact intersections, point masses) on the same data is far
/// from calibrated: the bound above is not vacuous.
#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug: run in release")]
fn seed_fast_method_fails_the_bound() {
    let mut cfg = BenchConfig {
        trials: 2000,
        seed: FRESH_SEED,
        methods: vec![Method::Fast],
        ..BenchConfig::default()
    };
    cfg.params.fast = qmap::estimate::FastParams::seed();
    let s = run_bench(&cfg).unwrap().remove(0).1;
    eprintln!("seed fast at 2°/5°: ECE {:.3}, Brier {:.3}", s.ece, s.brier);
    assert!(s.ece > 0.15, "ECE {}", s.ece);
}
