//! Gold check of the 3-view single-triplet posterior ([`qmap::gold`]): the root search
//! itself, and the report comparing the estimators with it.
//!
//! The reference posterior shares no code with `qmap::estimate`'s chain (only the bench
//! scenarios, the simulated views and the EDC classification are reused).
//!
//! With three views the problem is exactly determined: 11 unknowns in the AB frame
//! x = (P₁, θ₁, P₂, θ₂, P₃, θ₃, C) and 11 measurements z = h(x) + ε (9 azimuths with
//! σφ, 2 headings with σψ). The posterior is p(x | z) ∝ p(x)·N(z − h(x); Σ).
//!
//! **Pushforward importance sampling.** Draw ε ~ N(0, Σ), set z′ = z − ε and find *every*
//! exact solution of h(x) = z′ (a 1-D root search: P₁ runs along the locus circle of view
//! 1, each next pose is the intersection of the motion ray with the next locus circle —
//! both intersection branches —, C is the intersection of the C rays of views 1 and 2, and
//! the root condition is the C bearing of view 3). The density of such a root under the
//! proposal is N(z − h(x); Σ)·|det ∂h/∂x|, so weighting every root by p(x)/|det ∂h/∂x|
//! gives an unbiased estimate of any posterior expectation. Every root is checked against
//! the forward model (|h(x) − z′| < 1e-6 component-wise); the determinant is computed from
//! the analytic Jacobian by Gaussian elimination.
//!
//! Two priors on x (headings always uniform):
//! * **A — full's prior**: cameras and C independent with the heavy-tailed density
//!   (1 + d²/R²)⁻² around the AB midpoint, R = 2 (what [`qmap::estimate::Method::Full`]
//!   intends: a uniform area prior times its position prior).
//! * **B — the bench's own prior**: the density in the AB frame induced by A, B, C and the
//!   three cameras uniform and independent in the bench box. For frame points X_j (with
//!   A = (0,0), B = (0,1)) the world points are t + s·R(ρ)·X_j; the Jacobian of
//!   (t, s, ρ, C, P₁..₃) ↦ world is s⁹, and for fixed (s, ρ) the admissible translations
//!   form a box of size (W − s·a(ρ))₊ × (H − s·b(ρ))₊ with a, b the extents of the rotated
//!   points. So p_B(x) ∝ ∫dρ ∫ds s⁹ (W − s·a)₊ (H − s·b)₊, the s-integral in closed form,
//!   the ρ-integral by a 360-point midpoint rule. This is the Bayes posterior of the bench:
//!   no estimator has a lower expected Brier score on it.
//!
//! Measured (300 trials, 2°/5°, 2500 draws; the reference's split-half TV 0.031):
//!
//! | posterior | median DMSE | median entropy | Brier | log score | accuracy |
//! |---|---|---|---|---|---|
//! | reference, prior B (bench) | 0.402 | 0.686 | 0.370 | −0.676 | 0.720 |
//! | reference, prior A (full's former prior) | 0.478 | 0.680 | 0.439 | −0.819 | 0.660 |
//! | full (default) | 0.368 | 0.642 | 0.383 | −0.741 | 0.717 |
//! | full, 256 draws | 0.391 | 0.673 | 0.371 | −0.689 | 0.727 |
//! | full before the exact C integral and scene prior | 0.399 | 0.644 | 0.414 | −0.838 | 0.690 |
//! | fast (the seed's method, `FastParams::seed()`) | 0.196 | 0.033 | 0.582 | −2.586 | 0.647 |
//!
//! TV(full, reference B): median 0.040, mean 0.067 (before: 0.077, 0.122; 256 draws:
//! 0.026, 0.048). The exact posterior's median DMSE is 0.40: the seed's 0.16 is not a
//! property of a calibrated posterior on these scenarios.

use qmap::dist::Dist;
use qmap::estimate::{
    EstimatorParams, Method, Noise, View, estimate, simulate_views, wrap_angle as wrap,
};
use qmap::gold::{
    GoldParams, GoldPosterior, abs_det_jacobian, forward, gold_posterior, solve, z_of,
};
use qmap::metrics::scores;
use qmap::triplet_bench::{BenchConfig, bench_scenario};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;

/// Scenario t of the default bench at noise (σφ, σψ) in degrees: (z, truth index, views).
fn bench_z(cfg: &BenchConfig, t: usize) -> (Vec<View>, usize) {
    let noise = Noise::from_deg(cfg.noise_deg, cfg.heading_noise_deg);
    let (a, b, c, poses) = bench_scenario(cfg, t);
    // The same view noise stream as `run_bench`.
    let mut rng = ChaCha8Rng::seed_from_u64(qmap::estimate::mix_seed(cfg.seed ^ 0xB1E5, t as u64));
    let views = simulate_views(a, b, c, &poses, noise, &mut rng).expect("views");
    let truth = qmap::edc::classify(a, b, c).expect("truth").index();
    (views, truth)
}

/// The root search finds the true configuration of noiseless views, and every root it
/// returns reproduces the measurements (cheap; runs in debug).
#[test]
fn gold_solver_finds_the_truth_of_noiseless_views() {
    let cfg = BenchConfig::default();
    let noise = Noise::from_deg(0.0, 0.0);
    let mut found = 0;
    let n = 12;
    for t in 0..n {
        let (a, b, c, poses) = bench_scenario(&cfg, t);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let views = simulate_views(a, b, c, &poses, noise, &mut rng).unwrap();
        let f = qmap::edc::Frame::new(a, b).unwrap();
        let mut truth = [0.0; 11];
        for (i, p) in poses.iter().enumerate() {
            let q = f.to_frame([p[0], p[1]]);
            truth[3 * i] = q[0];
            truth[3 * i + 1] = q[1];
            truth[3 * i + 2] = f.angle_to_frame(p[2]);
        }
        let cf = f.to_frame(c);
        truth[9] = cf[0];
        truth[10] = cf[1];
        let z = z_of(&views).unwrap();
        let h = forward(&truth);
        assert!(h.iter().zip(&z).all(|(a, b)| wrap(a - b).abs() < 1e-9));
        let roots = solve(&z, 2000);
        for x in &roots {
            let h = forward(x);
            assert!(h.iter().zip(&z).all(|(a, b)| wrap(a - b).abs() < 1e-6));
            assert!(abs_det_jacobian(x).is_finite());
        }
        let close = roots.iter().any(|x| {
            (0..11).all(|i| {
                let d = x[i] - truth[i];
                let d = if i % 3 == 2 && i < 9 { wrap(d) } else { d };
                d.abs() < 1e-5 * (1.0 + truth[i].abs())
            })
        });
        if close {
            found += 1;
        }
    }
    // Exact solutions at a cell edge or on a tangent can be missed by the grid; almost
    // every true configuration must be found.
    assert!(found >= n - 1, "truth found in {found}/{n}");
}

/// One trial of the report: (trial, truth index, references, full, fast).
type Row = (usize, usize, GoldPosterior, [f64; 20], [f64; 20]);

fn tva(p: &[f64; 20], q: &[f64; 20]) -> f64 {
    0.5 * p.iter().zip(q).map(|(a, b)| (a - b).abs()).sum::<f64>()
}

fn median(v: &[f64]) -> f64 {
    qmap::triplet_bench::quartiles(v)[1]
}

fn summary(name: &str, rows: &[([f64; 20], usize)]) {
    let mut dm = Vec::new();
    let mut en = Vec::new();
    let mut br = 0.0;
    let mut ls = 0.0;
    let mut acc = 0;
    for (p, g) in rows {
        let d = Dist::from_weights(p).unwrap_or_else(|_| Dist::uniform());
        let s = scores(&d, qmap::edc::State::from_index(*g).unwrap());
        dm.push(s.dmse);
        en.push(s.entropy);
        br += s.dmse * s.dmse;
        ls += s.gt_likelihood.max(1e-6).ln();
        if d.argmax().index() == *g {
            acc += 1;
        }
    }
    let n = rows.len() as f64;
    let q = qmap::triplet_bench::quartiles(&dm);
    let qe = qmap::triplet_bench::quartiles(&en);
    eprintln!(
        "{name:>22}: dmse [{:.3}, {:.3}, {:.3}]  entropy [{:.3}, {:.3}, {:.3}]  brier {:.3}  log {:.3}  acc {:.3}",
        q[0],
        q[1],
        q[2],
        qe[0],
        qe[1],
        qe[2],
        br / n,
        ls / n,
        acc as f64 / n
    );
}

/// The gold comparison on the first `GOLD_TRIALS` (env, default 40) trials of the bench at
/// `GOLD_NOISE` = "az,heading" degrees (default 2,5), `GOLD_DRAWS` draws (default 1500).
/// Prints per-trial TV distances and the scores of the references against full and fast.
/// Run: `cargo test --release -p qmap --test lib -- --ignored --nocapture gold_posterior`.
#[test]
#[ignore = "heavy: minutes in release"]
fn gold_posterior_report() {
    use rayon::prelude::*;
    let env = |k: &str, d: &str| std::env::var(k).unwrap_or_else(|_| d.to_string());
    let trials: usize = env("GOLD_TRIALS", "40").parse().unwrap();
    let draws: usize = env("GOLD_DRAWS", "1500").parse().unwrap();
    let nz: Vec<f64> = env("GOLD_NOISE", "2,5")
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    let params: EstimatorParams = match std::env::var("GOLD_PARAMS") {
        Ok(f) => serde_json::from_str(&std::fs::read_to_string(f).unwrap()).unwrap(),
        Err(_) => EstimatorParams::default(),
    };
    let cfg = BenchConfig {
        noise_deg: nz[0],
        heading_noise_deg: nz[1],
        ..BenchConfig::default()
    };
    let noise = Noise::from_deg(cfg.noise_deg, cfg.heading_noise_deg);
    // GOLD_CACHE=file: reuse the references of an earlier run with the same settings
    // (written when the file does not exist), so estimator variants compare quickly.
    let key = format!("{trials}/{draws}/{}/{}", nz[0], nz[1]);
    let cache_file = std::env::var("GOLD_CACHE").ok();
    let cached: Option<Vec<GoldPosterior>> = cache_file.as_ref().and_then(|f| {
        let s = std::fs::read_to_string(f).ok()?;
        let (k, g): (String, Vec<GoldPosterior>) = serde_json::from_str(&s).ok()?;
        (k == key).then_some(g)
    });
    let rows: Vec<_> = (0..trials)
        .into_par_iter()
        .map(|t| {
            let (views, truth) = bench_z(&cfg, t);
            let g = match &cached {
                Some(c) => c[t].clone(),
                None => {
                    let gp = GoldParams {
                        draws,
                        grid: 1500,
                        ..GoldParams::default()
                    };
                    gold_posterior(&views, noise, &gp, 77 + t as u64).unwrap()
                }
            };
            let seed = qmap::estimate::mix_seed(qmap::estimate::mix_seed(cfg.seed, t as u64), 1000);
            let fe = |m| {
                estimate(&views, m, noise, &params, seed)
                    .map(|e| *e.distribution.probs())
                    .unwrap_or([0.05; 20])
            };
            (t, truth, g, fe(Method::Full), fe(Method::Fast))
        })
        .collect();
    if let (Some(f), None) = (&cache_file, &cached) {
        let g: Vec<&GoldPosterior> = rows.iter().map(|r| &r.2).collect();
        std::fs::write(f, serde_json::to_string(&(&key, g)).unwrap()).unwrap();
    }
    // GOLD_SHOW=2,86: print the most probable states of these trials
    let show: Vec<usize> = env("GOLD_SHOW", "")
        .split(',')
        .filter_map(|x| x.parse().ok())
        .collect();
    let mut tv_fa = Vec::new();
    let mut tv_fb = Vec::new();
    let mut tv_ab = Vec::new();
    let mut tv_fast_b = Vec::new();
    for (t, truth, g, full, fast) in &rows {
        let (ga, gb) = (*g.heavy_tailed.probs(), *g.distribution.probs());
        let (a, b) = (tva(full, &ga), tva(full, &gb));
        eprintln!(
            "trial {t:3} truth {:2}: TV(full, gold_A) {a:.3}  TV(full, gold_B) {b:.3}  TV(A, B) {:.3}  \
             P_truth full {:.3} gold_A {:.3} gold_B {:.3}  ess {:.0}/{:.0}  split-TV {:.3}/{:.3}",
            truth + 1,
            tva(&ga, &gb),
            full[*truth],
            ga[*truth],
            gb[*truth],
            g.ess[1],
            g.ess[0],
            g.split_tv[1],
            g.split_tv[0],
        );
        if show.contains(t) {
            let top = |p: &[f64; 20]| {
                let mut i: Vec<usize> = (0..20).collect();
                i.sort_by(|&a, &b| p[b].total_cmp(&p[a]));
                i.iter()
                    .take(4)
                    .map(|&k| format!("{}:{:.3}", k + 1, p[k]))
                    .collect::<Vec<_>>()
                    .join(" ")
            };
            eprintln!(
                "    full [{}]  gold_A [{}]  gold_B [{}]  fast [{}]",
                top(full),
                top(&ga),
                top(&gb),
                top(fast)
            );
        }
        tv_fa.push(a);
        tv_fb.push(b);
        tv_ab.push(tva(&ga, &gb));
        tv_fast_b.push(tva(fast, &gb));
    }
    let st: Vec<f64> = rows.iter().map(|r| r.2.split_tv[0]).collect();
    eprintln!(
        "median TV: full-goldA {:.3}  full-goldB {:.3}  goldA-goldB {:.3}  fast-goldB {:.3}  (gold split-half TV, prior B: {:.3})",
        median(&tv_fa),
        median(&tv_fb),
        median(&tv_ab),
        median(&tv_fast_b),
        median(&st)
    );
    eprintln!(
        "mean TV: full-goldA {:.3}  full-goldB {:.3}  goldA-goldB {:.3}",
        tv_fa.iter().sum::<f64>() / tv_fa.len() as f64,
        tv_fb.iter().sum::<f64>() / tv_fb.len() as f64,
        tv_ab.iter().sum::<f64>() / tv_ab.len() as f64,
    );
    let pick = |f: &dyn Fn(&Row) -> [f64; 20]| rows.iter().map(|r| (f(r), r.1)).collect::<Vec<_>>();
    summary(
        "gold A (full's prior)",
        &pick(&|r| *r.2.heavy_tailed.probs()),
    );
    summary(
        "gold B (bench prior)",
        &pick(&|r| *r.2.distribution.probs()),
    );
    summary("full", &pick(&|r| r.3));
    summary("fast", &pick(&|r| r.4));
}
