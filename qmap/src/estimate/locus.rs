//! Locus geometry of the chain estimators: camera poses on the inscribed-angle arcs, the
//! motion ray meeting the next arc, triangulation of C, and the scene prior.

// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::wrap_angle;
use crate::edc::{NUM_STATES, classify_frame};
use std::f64::consts::PI;

/// Cap on |∂t/∂γ|/(1 + t) in the area prior of a chained pose (near-tangent intersections
/// would otherwise give unbounded, spiky importance weights).
pub(super) const JAC_CAP: f64 = 10.0;

#[derive(Clone, Copy, Debug)]
pub(super) struct Pose {
    pub(super) p: [f64; 2],
    pub(super) th: f64,
    /// Log of the area Jacobian of this pose's step (uniform prior on positions).
    pub(super) lj: f64,
    /// Log-likelihood penalty of a soft step (the heading residual of a pose reached by
    /// the nearest approach instead of an exact intersection); 0 otherwise.
    pub(super) pen: f64,
}

/// Possibly perturbed measurements of one view used by one chain.
#[derive(Clone, Copy, Debug)]
pub(super) struct Meas {
    pub(super) a: f64,
    pub(super) b: f64,
    pub(super) c: f64,
    /// Heading to the next view (NaN until used).
    pub(super) psi: f64,
}

/// Signed, clamped inscribed angle of a view.
pub(super) fn gamma_of(m: &Meas, min_gamma: f64) -> f64 {
    let g = wrap_angle(m.b - m.a);
    let s = if g < 0.0 { -1.0 } else { 1.0 };
    s * g.abs().clamp(min_gamma, PI - min_gamma)
}

/// Pose on the first locus at α = u·(π − |γ|).
pub(super) fn first_pose(m: &Meas, u: f64, min_gamma: f64) -> Option<Pose> {
    let g = gamma_of(m, min_gamma);
    let ag = g.abs();
    let alpha = u * (PI - ag);
    let r = (PI - ag - alpha).sin() / ag.sin();
    let s = g.signum();
    let p = [-s * r * alpha.sin(), r * alpha.cos()];
    let th = (-p[1]).atan2(-p[0]) - m.a;
    // |∂P/∂(α, γ)| = r·sin α / sin²|γ| (polar coordinates around A).
    let lj = (r * alpha.sin() / (ag.sin() * ag.sin())).ln();
    (p[0].is_finite() && p[1].is_finite() && r > 0.0 && lj.is_finite()).then_some(Pose {
        p,
        th,
        lj,
        pen: 0.0,
    })
}

pub(super) fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

pub(super) fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// Poses on the locus of `m` along the ray from `prev` at heading `psi` (camera frame),
/// sorted by distance. Returns the number found (0..=2).
///
/// With `soft` > 0 a ray that misses the locus still continues: to the point of the arc
/// whose direction from `prev` is nearest the ray's (a tangent point of the locus circle),
/// with the penalty −e²·`soft` for the heading residual e (`soft` = 1/2σψ²). The chain
/// then passes folds continuously (two intersections merge into the tangent point).
pub(super) fn next_poses(
    prev: &Pose,
    psi: f64,
    m: &Meas,
    min_gamma: f64,
    soft: f64,
    out: &mut [Pose; 2],
) -> usize {
    let g = gamma_of(m, min_gamma);
    let (sg, cg) = g.sin_cos();
    let dir = prev.th + psi;
    let d = [dir.cos(), dir.sin()];
    let a0 = [-prev.p[0], -prev.p[1]];
    let b0 = [-prev.p[0], 1.0 - prev.p[1]];
    let c0 = cross(a0, b0);
    let c1 = cross([a0[0] - b0[0], a0[1] - b0[1]], d);
    let e0 = dot(a0, b0);
    let e1 = dot([a0[0] + b0[0], a0[1] + b0[1]], d);
    let qa = -sg;
    let qb = sg * e1 - cg * c1;
    let qc = cg * c0 - sg * e0;
    let disc = qb * qb - 4.0 * qa * qc;
    if !(disc >= 0.0) {
        return 0;
    }
    let q = -0.5 * (qb + qb.signum() * disc.sqrt());
    let mut roots = [f64::NAN; 2];
    if q != 0.0 {
        roots[0] = qc / q;
    }
    if qa != 0.0 {
        roots[1] = q / qa;
    }
    if roots[1] < roots[0] {
        roots.swap(0, 1);
    }
    let scale = 1.0 + prev.p[0].abs() + prev.p[1].abs();
    let mut n = 0;
    for t in roots {
        if !(t.is_finite() && t > 1e-9 * scale) {
            continue;
        }
        let p = [prev.p[0] + t * d[0], prev.p[1] + t * d[1]];
        let side = cross([-p[0], -p[1]], [-p[0], 1.0 - p[1]]);
        if side * sg <= 0.0 {
            continue;
        }
        let th = (-p[1]).atan2(-p[0]) - m.a;
        // |∂P/∂(ψ, γ)| = t·|∂t/∂γ|, with ∂t/∂γ = −F_γ/F_t for
        // F = cos γ·cross − sin γ·dot.
        let cr = c0 - t * c1;
        let dt = e0 - t * e1 + t * t;
        let f_g = -sg * cr - cg * dt;
        let f_t = -cg * c1 - sg * (2.0 * t - e1);
        let dtdg = (f_g / f_t).abs().min(JAC_CAP * (1.0 + t));
        let lj = (t * dtdg).max(1e-300).ln();
        if p[0].is_finite() && p[1].is_finite() && th.is_finite() && lj.is_finite() {
            out[n] = Pose {
                p,
                th,
                lj,
                pen: 0.0,
            };
            n += 1;
        }
    }
    if n == 0
        && soft > 0.0
        && let Some(p) = nearest_on_locus(prev, dir, g, m, soft)
    {
        out[0] = p;
        n = 1;
    }
    n
}

/// The soft step of [`next_poses`]: the tangent point T of the locus circle of inscribed
/// angle `g` seen from `prev` whose direction is nearest `dir`, on the arc (the side of
/// AB given by the sign of `g`) and less than 90° off the ray. O(1).
fn nearest_on_locus(prev: &Pose, dir: f64, g: f64, m: &Meas, soft: f64) -> Option<Pose> {
    let (sg, ag) = (g.signum(), g.abs());
    let r = 0.5 / ag.sin();
    let c = [-sg * ag.cos() * r, 0.5];
    let v = [prev.p[0] - c[0], prev.p[1] - c[1]];
    let dist = v[0].hypot(v[1]);
    if !(dist > r) {
        return None;
    }
    let beta = v[1].atan2(v[0]);
    let delta = (r / dist).acos();
    let mut best: Option<(f64, [f64; 2])> = None;
    for a in [beta + delta, beta - delta] {
        let t = [c[0] + r * a.cos(), c[1] + r * a.sin()];
        let side = cross([-t[0], -t[1]], [-t[0], 1.0 - t[1]]);
        if side * sg <= 0.0 {
            continue;
        }
        let e = wrap_angle((t[1] - prev.p[1]).atan2(t[0] - prev.p[0]) - dir);
        if e.abs() < 0.5 * PI && best.is_none_or(|(b, _)| e.abs() < b.abs()) {
            best = Some((e, t));
        }
    }
    let (e, p) = best?;
    let t = (p[0] - prev.p[0]).hypot(p[1] - prev.p[1]);
    let th = (-p[1]).atan2(-p[0]) - m.a;
    // the area Jacobian at a tangency is the cap of the exact steps
    let lj = (t * JAC_CAP * (1.0 + t)).max(1e-300).ln();
    (p[0].is_finite() && p[1].is_finite() && th.is_finite() && lj.is_finite()).then_some(Pose {
        p,
        th,
        lj,
        pen: -e * e * soft,
    })
}

/// Least-squares C from the rays of `poses` (bearings in `meas`).
#[derive(Clone, Copy, Debug)]
pub(super) struct CFit {
    pub(super) c: [f64; 2],
    /// Cholesky factor (l11, l21, l22) of the C covariance / σ²; unused in ray mode.
    pub(super) chol: [f64; 3],
    /// C is only known to lie on the first ray.
    pub(super) ray: bool,
    /// Log-likelihood of the C bearings.
    pub(super) logl: f64,
}

pub(super) struct Geo {
    pub(super) min_gamma: f64,
    pub(super) min_sin2: f64,
    pub(super) c_prior_radius: f64,
    pub(super) ray_samples: usize,
    pub(super) area_prior: bool,
    /// Scale R of the proper position prior of cameras and C (0: off, improper uniform).
    pub(super) pos_r: f64,
    /// Weight a triangulated C by its Laplace evidence (volume and prior) rather than by
    /// the peak likelihood.
    pub(super) c_laplace: bool,
    /// 1/2σψ² of the soft chain steps of [`next_poses`] (0: exact intersections only).
    pub(super) soft: f64,
    /// Iterations of the range-reweighted least-squares fit of C (≥ 1).
    pub(super) c_fit_iterations: usize,
}

impl Geo {
    /// Log prior of a chain of poses: the area Jacobians (when the area prior is on) plus
    /// the position prior of every camera (when `pos_r` > 0).
    pub(super) fn lprior(&self, poses: &[Pose]) -> f64 {
        let mut l = 0.0;
        if self.area_prior {
            l += poses.iter().map(|p| p.lj).sum::<f64>();
        }
        l += poses.iter().map(|p| p.pen).sum::<f64>();
        if self.pos_r > 0.0 {
            l += poses.iter().map(|p| self.lpos(p.p)).sum::<f64>();
        }
        l
    }

    /// Log density of the position prior at `x` (normalised; 0 when off): the 2-D
    /// heavy-tailed density (1 + d²/R²)⁻² / (πR²), d = distance from the AB midpoint.
    pub(super) fn lpos(&self, x: [f64; 2]) -> f64 {
        if self.pos_r > 0.0 {
            let r2 = self.pos_r * self.pos_r;
            let d2 = x[0] * x[0] + (x[1] - 0.5) * (x[1] - 0.5);
            -2.0 * (d2 / r2).ln_1p() - (PI * r2).ln()
        } else {
            0.0
        }
    }
}

pub(super) fn ray_ssr(c: [f64; 2], poses: &[Pose], meas: &[Meas]) -> f64 {
    poses
        .iter()
        .zip(meas)
        .map(|(q, m)| {
            let e = wrap_angle((c[1] - q.p[1]).atan2(c[0] - q.p[0]) - (q.th + m.c));
            e * e
        })
        .sum()
}

/// The chord `[t0, t1]` of the ray from `p` with direction `d` inside the prior disc of
/// radius `r` around the AB midpoint (0, 0.5); `None` if the ray misses it.
pub(super) fn prior_chord(p: [f64; 2], d: [f64; 2], r: f64) -> Option<(f64, f64)> {
    let q = [p[0], p[1] - 0.5];
    let b = dot(q, d);
    let c = dot(q, q) - r * r;
    let disc = b * b - c;
    if !(disc > 0.0) {
        return None;
    }
    let s = disc.sqrt();
    let t1 = -b + s;
    let t0 = (-b - s).max(0.0);
    (t1 > t0).then_some((t0, t1))
}

/// Points along the first ray for ray mode: C uniform (area) in the prior disc, i.e.
/// density ∝ t on the chord inside it. Calls `f(C, logw)` with the log-likelihood of the
/// other rays; returns the log prior mass of the chord, ln((t1² − t0²)/(2πr²)), or −∞.
pub(super) fn ray_points(
    poses: &[Pose],
    meas: &[Meas],
    geo: &Geo,
    inv2s2: f64,
    mut f: impl FnMut([f64; 2], f64),
) -> f64 {
    let p = poses[0].p;
    let w = poses[0].th + meas[0].c;
    let d = [w.cos(), w.sin()];
    let r = geo.c_prior_radius;
    let Some((t0, t1)) = prior_chord(p, d, r) else {
        return f64::NEG_INFINITY;
    };
    let k = geo.ray_samples;
    for i in 0..k {
        let v = (i as f64 + 0.5) / k as f64;
        let t = (t0 * t0 + v * (t1 * t1 - t0 * t0)).sqrt();
        let c = [p[0] + t * d[0], p[1] + t * d[1]];
        let lw = if poses.len() > 1 {
            -ray_ssr(c, poses, meas) * inv2s2
        } else {
            0.0
        };
        f(c, lw);
    }
    ((t1 * t1 - t0 * t0) / (2.0 * PI * r * r)).ln()
}

pub(super) fn fit_c(poses: &[Pose], meas: &[Meas], geo: &Geo, inv2s2: f64) -> CFit {
    let ray_fit = || {
        let mut lse = LogSumExp::new();
        let prior = ray_points(poses, meas, geo, inv2s2, |_, lw| lse.add(lw));
        CFit {
            c: poses[0].p,
            chol: [0.0; 3],
            ray: true,
            logl: prior + lse.value() - (geo.ray_samples as f64).ln(),
        }
    };
    if poses.len() < 2 {
        return ray_fit();
    }
    // the rays' normals, once (at most MAX_VIEWS poses)
    let mut normals = [[0.0; 2]; super::MAX_VIEWS];
    for ((q, me), nr) in poses.iter().zip(meas).zip(normals.iter_mut()) {
        let w = q.th + me.c;
        *nr = [-w.sin(), w.cos()];
    }
    let mut c = [0.0; 2];
    let mut m = [0.0; 3];
    for iter in 0..geo.c_fit_iterations {
        m = [0.0; 3];
        let mut v = [0.0; 2];
        let mut mu = [0.0; 3];
        for (q, &n) in poses.iter().zip(&normals) {
            let wt = if iter == 0 {
                1.0
            } else {
                let r2 = (c[0] - q.p[0]).powi(2) + (c[1] - q.p[1]).powi(2);
                1.0 / r2.max(1e-18)
            };
            mu[0] += n[0] * n[0];
            mu[1] += n[0] * n[1];
            mu[2] += n[1] * n[1];
            m[0] += wt * n[0] * n[0];
            m[1] += wt * n[0] * n[1];
            m[2] += wt * n[1] * n[1];
            let np = n[0] * q.p[0] + n[1] * q.p[1];
            v[0] += wt * n[0] * np;
            v[1] += wt * n[1] * np;
        }
        if iter == 0 {
            let det_u = mu[0] * mu[2] - mu[1] * mu[1];
            let tr = 0.5 * (mu[0] + mu[2]);
            if !(det_u >= geo.min_sin2 * tr * tr) {
                return ray_fit();
            }
        }
        let det = m[0] * m[2] - m[1] * m[1];
        if !(det > 0.0 && det.is_finite()) {
            return ray_fit();
        }
        c = [
            (m[2] * v[0] - m[1] * v[1]) / det,
            (m[0] * v[1] - m[1] * v[0]) / det,
        ];
        if !(c[0].is_finite() && c[1].is_finite()) {
            return ray_fit();
        }
    }
    // covariance / σ² = M⁻¹
    let det = m[0] * m[2] - m[1] * m[1];
    let inv = [m[2] / det, -m[1] / det, m[0] / det];
    let l11 = inv[0].max(0.0).sqrt();
    let l21 = if l11 > 0.0 { inv[1] / l11 } else { 0.0 };
    let l22 = (inv[2] - l21 * l21).max(0.0).sqrt();
    // No Laplace volume factor (√det M⁻¹) for C: with an unbounded uniform prior it
    // favours far-away solutions, and measured on the bench it lowers accuracy; C's
    // prior is uniform in its bearings.
    let mut logl = -ray_ssr(c, poses, meas) * inv2s2;
    if geo.c_laplace {
        // ∫ L(C) p(C) dC ≈ L(Ĉ)·2πσ²·√det(M⁻¹)·p(Ĉ), σ² = 1/(2·inv2s2).
        let det_inv = inv[0] * inv[2] - inv[1] * inv[1];
        logl += (PI / inv2s2).ln() + 0.5 * det_inv.max(1e-300).ln() + geo.lpos(c);
    } else {
        logl += geo.lpos(c);
    }
    CFit {
        c,
        chol: [l11, l21, l22],
        ray: false,
        logl,
    }
}

#[derive(Clone, Copy, Debug)]
pub(super) struct LogSumExp {
    pub(super) max: f64,
    pub(super) sum: f64,
}

impl LogSumExp {
    pub(super) fn new() -> Self {
        LogSumExp {
            max: f64::NEG_INFINITY,
            sum: 0.0,
        }
    }
    pub(super) fn add(&mut self, x: f64) {
        if x == f64::NEG_INFINITY || x.is_nan() {
            return;
        }
        if x > self.max {
            self.sum = self.sum * (self.max - x).exp() + 1.0;
            self.max = x;
        } else {
            self.sum += (x - self.max).exp();
        }
    }
    pub(super) fn value(&self) -> f64 {
        if self.sum > 0.0 {
            self.max + self.sum.ln()
        } else {
            f64::NEG_INFINITY
        }
    }
}

/// Log-mass cut of [`TripletEstimator::weighted_estimate`] below the best hypothesis.
pub(super) const SCENE_CUT: f64 = 25.0;

/// Width of the importance proposal of C relative to its Laplace (Gaussian)
/// approximation ([`FullParams::c_importance`]): heavier than the target's core.
pub(super) const C_IS_INFLATE: f64 = 1.5;

/// (sin ρ, cos ρ) at the `k` midpoints of [0, π) (the scene prior's quadrature).
pub(super) fn scene_rotations(k: usize) -> Vec<(f64, f64)> {
    (0..k)
        .map(|j| ((j as f64 + 0.5) / k as f64 * PI).sin_cos())
        .collect()
}

/// Log density (up to a constant) of the scene prior of frame points `pts` (every point
/// but A = (0,0) and B = (0,1)): A, B and `pts` uniform and independent in a box of
/// aspect `wh` at unknown position, orientation and scale (see
/// [`FullParams::scene_box`]). Midpoint rule in the orientation ρ over [0, π) (the
/// integrand is π-periodic); `rot` holds (sin ρ, cos ρ) of the midpoints
/// ([`scene_rotations`]). O(rot.len()·pts.len()).
/// O(k·pts.len()).
pub(super) fn log_scene_prior(pts: &[[f64; 2]], wh: [f64; 2], rot: &[(f64, f64)]) -> f64 {
    let [w, h] = wh;
    let e = (1 + 2 * pts.len()) as i32;
    let mut tot = 0.0;
    for &(sn, cs) in rot {
        // A = (0,0) and B = (0,1) rotated
        let (mut x0, mut x1) = ((-sn).min(0.0), (-sn).max(0.0));
        let (mut y0, mut y1) = (cs.min(0.0), cs.max(0.0));
        for p in pts {
            let (u, v) = (cs * p[0] - sn * p[1], sn * p[0] + cs * p[1]);
            x0 = x0.min(u);
            x1 = x1.max(u);
            y0 = y0.min(v);
            y1 = y1.max(v);
        }
        let (a, b) = (x1 - x0, y1 - y0);
        let m = (w / a).min(h / b);
        if !(m.is_finite() && m > 0.0) {
            continue;
        }
        // ∫₀ᵐ sᵉ (w − a s)(h − b s) ds
        let ef = e as f64;
        tot += m.powi(e + 1)
            * (w * h / (ef + 1.0) - (w * b + h * a) * m / (ef + 2.0) + a * b * m * m / (ef + 3.0));
    }
    if tot > 0.0 {
        tot.ln()
    } else {
        f64::NEG_INFINITY
    }
}

/// Prior state distribution of C uniform (by area) in the disc of radius `r` baselines
/// around the AB midpoint (0, 0.5): the prior implied by the baseline's per-view
/// sampling. Midpoint rule on a 300×300 grid over the disc's bounding square, computed
/// once per radius. O(9·10⁴).
pub(super) fn c_disc_prior(r: f64) -> [f64; NUM_STATES] {
    const N: usize = 300;
    let mut w = [0.0; NUM_STATES];
    let h = 2.0 * r / N as f64;
    for i in 0..N {
        let x = -r + (i as f64 + 0.5) * h;
        for j in 0..N {
            let y = -r + (j as f64 + 0.5) * h;
            if x * x + y * y <= r * r {
                w[classify_frame(x, y + 0.5).index()] += 1.0;
            }
        }
    }
    let tot: f64 = w.iter().sum();
    w.iter_mut().for_each(|x| *x /= tot);
    w
}
