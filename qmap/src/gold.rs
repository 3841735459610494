//! The exact ("gold") posterior of a three-view triplet, by pushforward importance
//! sampling; an independent reference for the estimators of [`crate::estimate`] (it shares
//! no code with their chain, only the EDC classification).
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
//! * **scene box** ([`GoldPosterior::distribution`]): the density in the AB frame induced
//!   by A, B, C and the three cameras uniform and independent in a W × H box. For frame
//!   points X_j (with A = (0,0), B = (0,1)) the world points are t + s·R(ρ)·X_j; the
//!   Jacobian of (t, s, ρ, C, P₁..₃) ↦ world is s⁹, and for fixed (s, ρ) the admissible
//!   translations form a box of size (W − s·a(ρ))₊ × (H − s·b(ρ))₊ with a, b the extents
//!   of the rotated points. So p(x) ∝ ∫dρ ∫ds s⁹ (W − s·a)₊ (H − s·b)₊, the s-integral in
//!   closed form, the ρ-integral by a midpoint rule. With the bench's region this is the
//!   Bayes posterior of `qexplore bench triplet`: no estimator has a lower expected Brier
//!   score on it.
//! * **heavy-tailed** ([`GoldPosterior::heavy_tailed`]): cameras and C independent with
//!   the density (1 + d²/R²)⁻² around the AB midpoint, R = 2 (the full method's former
//!   position prior).
//!
//! Complexity: O(draws · grid) forward evaluations (each O(1)) plus O(roots · 11³).

// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::dist::Dist;
use crate::edc::classify_frame;
use crate::error::QmapError;
use crate::estimate::{Noise, View, wrap_angle as wrap};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

const A: [f64; 2] = [0.0, 0.0];
const B: [f64; 2] = [0.0, 1.0];

fn brg(from: [f64; 2], to: [f64; 2]) -> f64 {
    (to[1] - from[1]).atan2(to[0] - from[0])
}

/// Measurement vector: [φA₁, φB₁, φC₁, φA₂, φB₂, φC₂, φA₃, φB₃, φC₃, ψ₁, ψ₂].
pub type Z = [f64; 11];
/// Unknowns: [P₁x, P₁y, θ₁, P₂x, P₂y, θ₂, P₃x, P₃y, θ₃, Cx, Cy].
pub type X = [f64; 11];

/// The measurement vector of three views. Errors: not exactly three views, a missing
/// heading on view 0 or 1, or a non-finite value.
pub fn z_of(views: &[View]) -> Result<Z, QmapError> {
    if views.len() != 3 {
        return Err(QmapError::WrongLength {
            what: "views of the gold posterior".into(),
            expected: 3,
            got: views.len(),
        });
    }
    let mut z = [0.0; 11];
    for (i, v) in views.iter().enumerate() {
        z[3 * i] = v.a;
        z[3 * i + 1] = v.b;
        z[3 * i + 2] = v.c;
    }
    for i in 0..2 {
        z[9 + i] = views[i].heading.ok_or_else(|| QmapError::InvalidView {
            index: i,
            reason: "the gold posterior needs the headings of views 0 and 1".into(),
        })?;
    }
    if let Some(k) = z.iter().position(|v| !v.is_finite()) {
        return Err(QmapError::NonFinite {
            field: format!("measurement {k} of the gold posterior"),
        });
    }
    Ok(z)
}

fn pt(x: &X, i: usize) -> [f64; 2] {
    [x[3 * i], x[3 * i + 1]]
}

/// The forward model h(x), wrapped to (−π, π]. O(1).
pub fn forward(x: &X) -> Z {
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

/// |det ∂h/∂x| from the analytic Jacobian (Gaussian elimination, partial pivoting). O(11³).
pub fn abs_det_jacobian(x: &X) -> f64 {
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
            .unwrap_or(k);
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
/// branches, sign changes refined by 60 bisections, each root verified on h). O(m).
pub fn solve(z: &Z, m: usize) -> Vec<X> {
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
fn log_prior_bench(x: &X, w: f64, h: f64, angles: usize) -> f64 {
    let pts = [A, B, pt(x, 0), pt(x, 1), pt(x, 2), [x[9], x[10]]];
    let mut tot = 0.0;
    for k in 0..angles {
        let rho = (k as f64 + 0.5) / angles as f64 * 2.0 * PI;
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

/// Parameters of [`gold_posterior`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GoldParams {
    /// Pushforward noise draws (each solved exactly).
    pub draws: usize,
    /// Grid points on the first locus of the root search (× 4 branches).
    pub grid: usize,
    /// `[W, H]` of the scene box of the prior (the bench's region is 6 × 7).
    pub scene_box: [f64; 2],
    /// Midpoints of the orientation integral of the scene prior over [0, 2π).
    pub prior_angles: usize,
}

impl Default for GoldParams {
    fn default() -> Self {
        GoldParams {
            draws: 500,
            grid: 1000,
            scene_box: [6.0, 7.0],
            prior_angles: 360,
        }
    }
}

impl GoldParams {
    /// Check every field's range.
    pub fn validate(&self) -> Result<(), QmapError> {
        let bad = |name: &str, reason: &str| {
            Err(QmapError::InvalidParam {
                field: format!("gold.{name}"),
                reason: reason.into(),
            })
        };
        if self.draws == 0 || self.draws > 10_000_000 {
            return bad("draws", "must be in 1..=10000000");
        }
        if self.grid < 2 || self.grid > 10_000_000 {
            return bad("grid", "must be in 2..=10000000");
        }
        let [w, h] = self.scene_box;
        if !(w > 0.0 && h > 0.0 && w.is_finite() && h.is_finite()) {
            return bad("scene_box", "both sides must be finite numbers > 0");
        }
        if self.prior_angles < 4 || self.prior_angles > 100_000 {
            return bad("prior_angles", "must be in 4..=100000");
        }
        Ok(())
    }
}

/// The reference posteriors of one view set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GoldPosterior {
    /// P(state of C) under the scene-box prior; uniform when no draw had a root.
    pub distribution: Dist,
    /// P(state of C) under the heavy-tailed prior; uniform when no draw had a root.
    pub heavy_tailed: Dist,
    /// Effective sample sizes (Σw)²/Σw² of the two importance samples (scene box, heavy).
    pub ess: [f64; 2],
    /// Total-variation distance between the estimates of the even and the odd draws
    /// (scene box, heavy-tailed): the Monte-Carlo error.
    pub split_tv: [f64; 2],
    /// Whether any draw had an exact solution (otherwise both posteriors are uniform).
    pub found: bool,
}

fn normalise(w: &[f64; 20]) -> Option<Dist> {
    Dist::from_weights(w).ok()
}

/// Total-variation distance ½Σ|pᵢ − qᵢ|.
pub fn tv(p: &Dist, q: &Dist) -> f64 {
    p.total_variation(q)
}

/// The gold posterior of three views (see the module docs). Noise widths are floored at
/// 10⁻⁹ rad (a noiseless view set then has the exact roots' point masses).
///
/// Errors: not exactly three views, missing headings on views 0 and 1, non-finite values,
/// invalid noise or parameters. O(draws · grid).
pub fn gold_posterior(
    views: &[View],
    noise: Noise,
    params: &GoldParams,
    seed: u64,
) -> Result<GoldPosterior, QmapError> {
    params.validate()?;
    for (name, v) in [
        ("azimuth noise", noise.azimuth),
        ("heading noise", noise.heading),
    ] {
        if !(v >= 0.0 && v.is_finite()) {
            return Err(QmapError::InvalidParam {
                field: name.into(),
                reason: format!("must be a finite number >= 0, got {v}"),
            });
        }
    }
    let z = z_of(views)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // per prior: [all, even, odd] weights by state; Σw, Σw²
    let mut acc = [[[0.0; 20]; 3]; 2];
    let mut sw = [[0.0; 2]; 2];
    let [bw, bh] = params.scene_box;
    let mut sols = Vec::new();
    for k in 0..params.draws {
        let mut zp = z;
        for (i, v) in zp.iter_mut().enumerate() {
            let s = if i < 9 { noise.azimuth } else { noise.heading };
            let e: f64 = StandardNormal.sample(&mut rng);
            *v = wrap(*v - s * e);
        }
        sols.clear();
        sols.extend(solve(&zp, params.grid));
        for x in &sols {
            let dj = abs_det_jacobian(x);
            if !(dj > 0.0) {
                continue;
            }
            let s = classify_frame(x[9], x[10]).index();
            for (pi, lp) in [
                log_prior_bench(x, bw, bh, params.prior_angles),
                log_prior_full(x, 2.0),
            ]
            .into_iter()
            .enumerate()
            {
                let w = (lp - dj.ln()).exp();
                if !(w.is_finite() && w > 0.0) {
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
    let u = Dist::uniform();
    let d = |i: usize, j: usize| normalise(&acc[i][j]);
    let split = |i: usize| match (d(i, 1), d(i, 2)) {
        (Some(p), Some(q)) => tv(&p, &q),
        _ => 1.0,
    };
    Ok(GoldPosterior {
        found: d(0, 0).is_some(),
        distribution: d(0, 0).unwrap_or_else(|| u.clone()),
        heavy_tailed: d(1, 0).unwrap_or(u),
        ess: [ess(0), ess(1)],
        split_tv: [split(0), split(1)],
    })
}
