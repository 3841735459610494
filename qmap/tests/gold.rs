//! Gold check of the 3-view single-triplet posterior.
//!
//! An independent reference posterior that shares no code with `qmap::estimate`'s chain
//! (only the bench scenarios, the simulated views and the EDC classification are reused).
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
//! | fast | 0.196 | 0.033 | 0.582 | −2.586 | 0.647 |
//!
//! TV(full, reference B): median 0.040, mean 0.067 (before: 0.077, 0.122; 256 draws:
//! 0.026, 0.048). The exact posterior's median DMSE is 0.40: the seed's 0.16 is not a
//! property of a calibrated posterior on these scenarios.

// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use qmap::dist::Dist;
use qmap::edc::classify_frame;
use qmap::estimate::{
    BenchConfig, EstimatorParams, Method, Noise, View, bench_scenario, estimate, simulate_views,
};
use qmap::metrics::scores;
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::PI;

const A: [f64; 2] = [0.0, 0.0];
const B: [f64; 2] = [0.0, 1.0];

fn wrap(x: f64) -> f64 {
    let mut y = x.rem_euclid(2.0 * PI);
    if y > PI {
        y -= 2.0 * PI;
    }
    y
}

fn brg(from: [f64; 2], to: [f64; 2]) -> f64 {
    (to[1] - from[1]).atan2(to[0] - from[0])
}

/// Measurement vector: [φA₁, φB₁, φC₁, φA₂, φB₂, φC₂, φA₃, φB₃, φC₃, ψ₁, ψ₂].
type Z = [f64; 11];
/// Unknowns: [P₁x, P₁y, θ₁, P₂x, P₂y, θ₂, P₃x, P₃y, θ₃, Cx, Cy].
type X = [f64; 11];

fn z_of(views: &[View]) -> Z {
    let mut z = [0.0; 11];
    for (i, v) in views.iter().enumerate() {
        z[3 * i] = v.a;
        z[3 * i + 1] = v.b;
        z[3 * i + 2] = v.c;
    }
    z[9] = views[0].heading.expect("heading 1");
    z[10] = views[1].heading.expect("heading 2");
    z
}

fn pt(x: &X, i: usize) -> [f64; 2] {
    [x[3 * i], x[3 * i + 1]]
}

/// The forward model h(x), wrapped to (−π, π].
fn forward(x: &X) -> Z {
    let c = [x[9], x[10]];
    let mut z = [0.0; 11];
    for i in 0..3 {
        let p = pt(x, i);
        let th = x[3 * i + 2];
        z[3 * i] = wrap(brg(p, A) - th);
        z[3 * i + 1] = wrap(brg(p, B) - th);
        z[3 * i + 2] = wrap(brg(p, c) - th);
    }
    for i in 0..2 {
        z[9 + i] = wrap(brg(pt(x, i), pt(x, i + 1)) - x[3 * i + 2]);
    }
    z
}

/// ∂β/∂(from, to) of the bearing β from `p` to `q`: (∂p, ∂q).
fn dbrg(p: [f64; 2], q: [f64; 2]) -> ([f64; 2], [f64; 2]) {
    let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
    let r2 = dx * dx + dy * dy;
    ([dy / r2, -dx / r2], [-dy / r2, dx / r2])
}

/// |det ∂h/∂x| from the analytic Jacobian (Gaussian elimination, partial pivoting).
fn abs_det_jacobian(x: &X) -> f64 {
    let mut j = [[0.0; 11]; 11];
    let c = [x[9], x[10]];
    for i in 0..3 {
        let p = pt(x, i);
        for (row, l) in [(3 * i, A), (3 * i + 1, B)] {
            let (dp, _) = dbrg(p, l);
            j[row][3 * i] = dp[0];
            j[row][3 * i + 1] = dp[1];
            j[row][3 * i + 2] = -1.0;
        }
        let (dp, dc) = dbrg(p, c);
        let row = 3 * i + 2;
        j[row][3 * i] = dp[0];
        j[row][3 * i + 1] = dp[1];
        j[row][3 * i + 2] = -1.0;
        j[row][9] = dc[0];
        j[row][10] = dc[1];
    }
    for i in 0..2 {
        let (dp, dq) = dbrg(pt(x, i), pt(x, i + 1));
        let row = 9 + i;
        j[row][3 * i] = dp[0];
        j[row][3 * i + 1] = dp[1];
        j[row][3 * i + 2] = -1.0;
        j[row][3 * i + 3] = dq[0];
        j[row][3 * i + 4] = dq[1];
    }
    let mut det = 1.0;
    for k in 0..11 {
        let piv = (k..11)
            .max_by(|&a, &b| j[a][k].abs().total_cmp(&j[b][k].abs()))
            .expect("non-empty");
        if j[piv][k] == 0.0 {
            return 0.0;
        }
        if piv != k {
            j.swap(piv, k);
            det = -det;
        }
        det *= j[k][k];
        let pivot_row = j[k];
        for row in j.iter_mut().skip(k + 1) {
            let f = row[k] / pivot_row[k];
            for (x, p) in row.iter_mut().zip(&pivot_row).skip(k) {
                *x -= f * p;
            }
        }
    }
    det.abs()
}

/// Locus of the inscribed angle γ (directed angle from P→A to P→B): an arc of a circle
/// through A and B, parametrised by u ∈ (0, 1).
struct Arc {
    c: [f64; 2],
    r: f64,
    t0: f64,
    dt: f64,
    gamma: f64,
}

fn on_arc(p: [f64; 2], gamma: f64) -> bool {
    wrap(brg(p, B) - brg(p, A) - gamma).abs() < 1e-6
}

impl Arc {
    fn new(gamma: f64) -> Option<Arc> {
        let s = gamma.sin();
        if s.abs() < 1e-9 {
            return None;
        }
        // P on the left of A→B (x < 0) for γ > 0; the centre is on the arc's side when
        // |γ| < π/2 (major arc) and on the other side otherwise.
        let side = -gamma.signum();
        let c = [side * gamma.abs().cos() / (2.0 * gamma.abs().sin()), 0.5];
        let r = 1.0 / (2.0 * s.abs());
        let ta = brg(c, A);
        let tb = brg(c, B);
        let ccw = (tb - ta).rem_euclid(2.0 * PI);
        for (t0, dt) in [(ta, ccw), (tb, 2.0 * PI - ccw)] {
            let m = t0 + 0.5 * dt;
            let p = [c[0] + r * m.cos(), c[1] + r * m.sin()];
            if on_arc(p, gamma) {
                return Some(Arc {
                    c,
                    r,
                    t0,
                    dt,
                    gamma,
                });
            }
        }
        None
    }

    fn point(&self, u: f64) -> [f64; 2] {
        let t = self.t0 + u * self.dt;
        [self.c[0] + self.r * t.cos(), self.c[1] + self.r * t.sin()]
    }

    /// Intersection of the ray p + t·d (t > 0) with the arc, branch `sign` (∓√D).
    fn meet(&self, p: [f64; 2], d: [f64; 2], sign: f64) -> Option<[f64; 2]> {
        let q = [p[0] - self.c[0], p[1] - self.c[1]];
        let b = d[0] * q[0] + d[1] * q[1];
        let cc = q[0] * q[0] + q[1] * q[1] - self.r * self.r;
        let disc = b * b - cc;
        if !(disc >= 0.0) {
            return None;
        }
        let t = -b + sign * disc.sqrt();
        if !(t > 1e-12) {
            return None;
        }
        let x = [p[0] + t * d[0], p[1] + t * d[1]];
        on_arc(x, self.gamma).then_some(x)
    }
}

/// The one-parameter family solving every equation but φC₃, at arc parameter u and
/// branches (s₂, s₃): returns (residual of φC₃, x).
fn family(z: &Z, arcs: &[Arc; 3], u: f64, s2: f64, s3: f64) -> Option<(f64, X)> {
    let mut x = [0.0; 11];
    let p1 = arcs[0].point(u);
    let th1 = brg(p1, A) - z[0];
    let d1 = th1 + z[9];
    let p2 = arcs[1].meet(p1, [d1.cos(), d1.sin()], s2)?;
    let th2 = brg(p2, A) - z[3];
    let d2 = th2 + z[10];
    let p3 = arcs[2].meet(p2, [d2.cos(), d2.sin()], s3)?;
    let th3 = brg(p3, A) - z[6];
    // C = P₁ + λ e₁ = P₂ + μ e₂ with λ, μ > 0
    let (w1, w2) = (th1 + z[2], th2 + z[5]);
    let (e1, e2) = ([w1.cos(), w1.sin()], [w2.cos(), w2.sin()]);
    let den = e1[0] * e2[1] - e1[1] * e2[0];
    let g = [p2[0] - p1[0], p2[1] - p1[1]];
    let lam = (g[0] * e2[1] - g[1] * e2[0]) / den;
    let mu = (g[0] * e1[1] - g[1] * e1[0]) / den;
    if !(lam > 0.0 && mu > 0.0 && lam.is_finite() && mu.is_finite()) {
        return None;
    }
    let c = [p1[0] + lam * e1[0], p1[1] + lam * e1[1]];
    let r = wrap(brg(p3, c) - th3 - z[8]);
    x[..2].copy_from_slice(&p1);
    x[2] = th1;
    x[3..5].copy_from_slice(&p2);
    x[5] = th2;
    x[6..8].copy_from_slice(&p3);
    x[8] = th3;
    x[9..].copy_from_slice(&c);
    r.is_finite().then_some((r, x))
}

/// Every exact solution of h(x) = z (dense grid of `m` points on the first arc × 4
/// branches, sign changes refined by 60 bisections, each root verified on h).
fn solve(z: &Z, m: usize) -> Vec<X> {
    let g = |k: usize| wrap(z[3 * k + 1] - z[3 * k]);
    let (Some(a1), Some(a2), Some(a3)) = (Arc::new(g(0)), Arc::new(g(1)), Arc::new(g(2))) else {
        return Vec::new();
    };
    let arcs = [a1, a2, a3];
    let mut out = Vec::new();
    for s2 in [-1.0, 1.0] {
        for s3 in [-1.0, 1.0] {
            let f = |u: f64| family(z, &arcs, u, s2, s3);
            let mut prev: Option<(f64, f64)> = None;
            for k in 0..m {
                let u = (k as f64 + 0.5) / m as f64;
                let cur = f(u).map(|(r, _)| (u, r));
                if let (Some((ul, rl)), Some((ur, rr))) = (prev, cur)
                    && rl.signum() != rr.signum()
                    && rl.abs() < 1.0
                    && rr.abs() < 1.0
                {
                    let (mut lo, mut hi, mut flo) = (ul, ur, rl);
                    let mut ok = true;
                    for _ in 0..60 {
                        let mid = 0.5 * (lo + hi);
                        match f(mid) {
                            Some((rm, _)) => {
                                if rm.signum() == flo.signum() {
                                    lo = mid;
                                    flo = rm;
                                } else {
                                    hi = mid;
                                }
                            }
                            None => {
                                ok = false;
                                break;
                            }
                        }
                    }
                    if ok && let Some((_, x)) = f(0.5 * (lo + hi)) {
                        let h = forward(&x);
                        if h.iter().zip(z).all(|(a, b)| wrap(a - b).abs() < 1e-6) {
                            out.push(x);
                        }
                    }
                }
                prev = cur;
            }
        }
    }
    out
}

/// Log of full's intended prior (up to a constant): heavy-tailed density of radius `r`
/// on every camera position and on C.
fn log_prior_full(x: &X, r: f64) -> f64 {
    [pt(x, 0), pt(x, 1), pt(x, 2), [x[9], x[10]]]
        .iter()
        .map(|p| {
            let d2 = p[0] * p[0] + (p[1] - 0.5) * (p[1] - 0.5);
            -2.0 * (d2 / (r * r)).ln_1p()
        })
        .sum()
}

/// Log of the bench's induced prior (up to a constant), box of size w × h.
fn log_prior_bench(x: &X, w: f64, h: f64) -> f64 {
    let pts = [A, B, pt(x, 0), pt(x, 1), pt(x, 2), [x[9], x[10]]];
    const K: usize = 360;
    let mut tot = 0.0;
    for k in 0..K {
        let rho = (k as f64 + 0.5) / K as f64 * 2.0 * PI;
        let (sn, cs) = rho.sin_cos();
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in &pts {
            let (u, v) = (cs * p[0] - sn * p[1], sn * p[0] + cs * p[1]);
            x0 = x0.min(u);
            x1 = x1.max(u);
            y0 = y0.min(v);
            y1 = y1.max(v);
        }
        let (a, b) = (x1 - x0, y1 - y0);
        let m = (w / a).min(h / b);
        // ∫₀ᵐ s⁹ (w − a s)(h − b s) ds
        tot += w * h * m.powi(10) / 10.0 - (w * b + h * a) * m.powi(11) / 11.0
            + a * b * m.powi(12) / 12.0;
    }
    tot.max(1e-300).ln()
}

/// Reference posteriors (prior A, prior B) from `draws` pushforward draws, plus the
/// effective sample sizes and the split-half total-variation distances (MC error).
#[derive(Clone, serde::Serialize, serde::Deserialize)]
struct Gold {
    full_prior: [f64; 20],
    bench_prior: [f64; 20],
    ess: [f64; 2],
    split_tv: [f64; 2],
}

fn normalise(w: &[f64; 20]) -> [f64; 20] {
    let s: f64 = w.iter().sum();
    let mut o = *w;
    if s > 0.0 {
        o.iter_mut().for_each(|x| *x /= s);
    }
    o
}

fn tv(p: &[f64; 20], q: &[f64; 20]) -> f64 {
    0.5 * p.iter().zip(q).map(|(a, b)| (a - b).abs()).sum::<f64>()
}

fn gold(z: &Z, noise: Noise, draws: usize, grid: usize, region: [f64; 4], seed: u64) -> Gold {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // per prior: [all, even, odd] weights by state; Σw, Σw²
    let mut acc = [[[0.0; 20]; 3]; 2];
    let mut sw = [[0.0; 2]; 2];
    let (bw, bh) = (region[1] - region[0], region[3] - region[2]);
    let mut sols = Vec::new();
    for k in 0..draws {
        let mut zp = *z;
        for (i, v) in zp.iter_mut().enumerate() {
            let s = if i < 9 { noise.azimuth } else { noise.heading };
            let e: f64 = StandardNormal.sample(&mut rng);
            *v = wrap(*v - s * e);
        }
        sols.clear();
        sols.extend(solve(&zp, grid));
        for x in &sols {
            let dj = abs_det_jacobian(x);
            if !(dj > 0.0) {
                continue;
            }
            let s = classify_frame(x[9], x[10]).index();
            for (pi, lp) in [log_prior_full(x, 2.0), log_prior_bench(x, bw, bh)]
                .into_iter()
                .enumerate()
            {
                let w = (lp - dj.ln()).exp();
                if !w.is_finite() {
                    continue;
                }
                acc[pi][0][s] += w;
                acc[pi][1 + k % 2][s] += w;
                sw[pi][0] += w;
                sw[pi][1] += w * w;
            }
        }
    }
    let ess = |i: usize| sw[i][0] * sw[i][0] / sw[i][1].max(1e-300);
    Gold {
        full_prior: normalise(&acc[0][0]),
        bench_prior: normalise(&acc[1][0]),
        ess: [ess(0), ess(1)],
        split_tv: [
            tv(&normalise(&acc[0][1]), &normalise(&acc[0][2])),
            tv(&normalise(&acc[1][1]), &normalise(&acc[1][2])),
        ],
    }
}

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
        let z = z_of(&views);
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
type Row = (usize, usize, Gold, [f64; 20], [f64; 20]);

fn median(v: &[f64]) -> f64 {
    qmap::estimate::quartiles(v)[1]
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
    let q = qmap::estimate::quartiles(&dm);
    let qe = qmap::estimate::quartiles(&en);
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
    let cached: Option<Vec<Gold>> = cache_file.as_ref().and_then(|f| {
        let s = std::fs::read_to_string(f).ok()?;
        let (k, g): (String, Vec<Gold>) = serde_json::from_str(&s).ok()?;
        (k == key).then_some(g)
    });
    let rows: Vec<_> = (0..trials)
        .into_par_iter()
        .map(|t| {
            let (views, truth) = bench_z(&cfg, t);
            let z = z_of(&views);
            let g = match &cached {
                Some(c) => c[t].clone(),
                None => gold(&z, noise, draws, 1500, cfg.region, 77 + t as u64),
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
        let g: Vec<&Gold> = rows.iter().map(|r| &r.2).collect();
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
        let (a, b) = (tv(full, &g.full_prior), tv(full, &g.bench_prior));
        eprintln!(
            "trial {t:3} truth {:2}: TV(full, gold_A) {a:.3}  TV(full, gold_B) {b:.3}  TV(A, B) {:.3}  \
             P_truth full {:.3} gold_A {:.3} gold_B {:.3}  ess {:.0}/{:.0}  split-TV {:.3}/{:.3}",
            truth + 1,
            tv(&g.full_prior, &g.bench_prior),
            full[*truth],
            g.full_prior[*truth],
            g.bench_prior[*truth],
            g.ess[0],
            g.ess[1],
            g.split_tv[0],
            g.split_tv[1],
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
                top(&g.full_prior),
                top(&g.bench_prior),
                top(fast)
            );
        }
        tv_fa.push(a);
        tv_fb.push(b);
        tv_ab.push(tv(&g.full_prior, &g.bench_prior));
        tv_fast_b.push(tv(fast, &g.bench_prior));
    }
    let st: Vec<f64> = rows.iter().map(|r| r.2.split_tv[1]).collect();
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
    summary("gold A (full's prior)", &pick(&|r| r.2.full_prior));
    summary("gold B (bench prior)", &pick(&|r| r.2.bench_prior));
    summary("full", &pick(&|r| r.3));
    summary("fast", &pick(&|r| r.4));
}
