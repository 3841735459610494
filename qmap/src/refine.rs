//! Joint refinement of one triplet's bearing-only problem, and its Laplace posterior.
//!
//! The chain estimators of [`crate::estimate`] parametrise every camera by the first
//! camera's locus angle and carry each measured heading forward exactly, so with many
//! views at short baselines the chained poses drift with the noise and extra views can
//! make the estimate worse. This module solves the same measurement model jointly.
//!
//! # Model
//!
//! In the AB frame (A = (0,0), B = (0,1)) the unknowns are every camera pose
//! (xᵢ, yᵢ, θᵢ) and C = (x, y): k = 3n + 2 numbers for n views. The measurements are the
//! views' azimuths φA, φB, φC (noise σφ) and headings ψ (noise σψ), m = 3n + h numbers for
//! h headings; each predicts `atan2(X − Pᵢ) − θᵢ` (for ψ: X = Pᵢ₊₁). The whitened
//! residuals rⱼ = wrap(zⱼ − predⱼ)/σⱼ are minimised by Levenberg–Marquardt on the normal
//! equations (JᵀJ + λ·diag JᵀJ) δ = −Jᵀr with analytic Jacobians.
//!
//! **Start.** The caller supplies rough camera poses in any common frame (a navigation
//! stack's odometry or filter poses). They are used only to start the solver: A, B and C
//! are triangulated from the rays θᵢ + φᵢ by linear least squares, everything is mapped
//! into the AB frame of the triangulated A and B, and from then on only the bearing and
//! heading measurements count — the rough poses are not measurements.
//!
//! **Posterior.** At the optimum, the Laplace approximation gives C's covariance as the
//! 2 × 2 block of (JᵀJ)⁻¹, inflated by the variance factor max(1, χ²/(m − k)) when the
//! problem is over-determined (a standard guard against under-stated noise). The state
//! distribution is the fraction of `samples` draws C ~ N(Ĉ, Σ_C) in each EDC state. Three
//! views with both headings determine C exactly (m = k = 11); every further view adds
//! four measurements and three unknowns, so the variance factor is estimated from there.
//! One Laplace mode is kept: the discrete two-solution ambiguities of the three-view
//! problem are the chain estimators' business; this module is for the over-determined
//! many-view case a moving robot produces.
//!
//! Complexity: O(iterations · m · k²) for the solve plus O(samples); k ≤ 3·64 + 2.

// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod posed;
pub use posed::{PosePrior, refine_triplet_posed};

use crate::dist::Dist;
use crate::edc::{Frame, NUM_STATES, classify_frame};
use crate::error::QmapError;
use crate::estimate::{Noise, View, wrap_angle};
use nalgebra::{DMatrix, DVector};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Parameters of [`refine_triplet`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RefineParams {
    /// Levenberg–Marquardt iterations at most.
    pub max_iterations: usize,
    /// Stop when the cost ½|r|² decreases by less than this fraction in an accepted step.
    pub tolerance: f64,
    /// Draws of C from its Laplace posterior (the resolution of the state probabilities).
    pub samples: usize,
    /// Inflate C's covariance by max(1, χ²/dof) when the problem is over-determined.
    pub variance_factor: bool,
    /// Refuse (error) a solution whose χ²/dof exceeds this: the views contradict each
    /// other (a wrong start, a mis-associated landmark) and the Gaussian is meaningless.
    pub max_chi2_per_dof: f64,
    /// Rays closer than this to parallel (degrees) cannot triangulate a start point.
    pub min_ray_angle_deg: f64,
    /// Floor on σφ and σψ (degrees), so noiseless input still has a finite width.
    pub min_sigma_deg: f64,
    /// Rounds of variance-component estimation (Förstner): after a solve, the azimuth and
    /// the heading group each get the factor σ̂² = Σ r²/Σ(1 − hᵢᵢ) over their rows (hᵢᵢ the
    /// leverages of J(JᵀJ)⁻¹Jᵀ), their σ is inflated by √max(1, σ̂²) and the problem is
    /// solved again. Headings derived from a filter's poses can be much worse than
    /// assumed; this lets the data say so. 0 (the default) turns it off: in `bench
    /// explore` (nbv, 3 seeds) 3 rounds changed observed accuracy by −0.01 (arena), +0.03
    /// (office) and −0.03 (field).
    pub variance_components: usize,
}

impl Default for RefineParams {
    fn default() -> Self {
        RefineParams {
            max_iterations: 60,
            tolerance: 1e-10,
            samples: 2000,
            variance_factor: true,
            max_chi2_per_dof: 25.0,
            min_ray_angle_deg: 1.0,
            min_sigma_deg: 0.01,
            variance_components: 0,
        }
    }
}

impl RefineParams {
    /// Check every parameter's range.
    pub fn validate(&self) -> Result<(), QmapError> {
        let bad = |name: &str, reason: &str| {
            Err(QmapError::InvalidParam {
                field: format!("refine.{name}"),
                reason: reason.into(),
            })
        };
        if self.max_iterations == 0 || self.max_iterations > 10_000 {
            return bad("max_iterations", "must be in 1..=10000");
        }
        if !(self.tolerance > 0.0 && self.tolerance < 1.0) {
            return bad("tolerance", "must be in (0, 1)");
        }
        if self.samples == 0 || self.samples > 10_000_000 {
            return bad("samples", "must be in 1..=10000000");
        }
        if !(self.max_chi2_per_dof > 0.0) {
            return bad("max_chi2_per_dof", "must be > 0");
        }
        if !(self.min_ray_angle_deg >= 0.0 && self.min_ray_angle_deg < 90.0) {
            return bad("min_ray_angle_deg", "must be in [0, 90)");
        }
        if !(self.min_sigma_deg > 0.0 && self.min_sigma_deg.is_finite()) {
            return bad("min_sigma_deg", "must be a finite number > 0");
        }
        if self.variance_components > 20 {
            return bad("variance_components", "must be in 0..=20");
        }
        Ok(())
    }
}

/// The refined solution of one triplet.
#[derive(Clone, Debug, PartialEq)]
pub struct Refined {
    /// P(state of C in the AB frame) from the Laplace posterior.
    pub distribution: Dist,
    /// C in the AB frame at the optimum.
    pub c: [f64; 2],
    /// C's (inflated) covariance in the AB frame.
    pub c_cov: [[f64; 2]; 2],
    /// Camera poses (x, y, θ) in the AB frame at the optimum.
    pub poses: Vec<[f64; 3]>,
    /// χ² = |r|² of the whitened residuals at the optimum.
    pub chi2: f64,
    /// Degrees of freedom m − k (0 when exactly determined).
    pub dof: usize,
    /// Levenberg–Marquardt iterations used.
    pub iterations: usize,
}

/// Least-squares intersection of rays (origin, direction angle): the point minimising the
/// summed squared perpendicular distances. `None` when the rays are (nearly) parallel.
fn triangulate(rays: &[([f64; 2], f64)], min_angle: f64) -> Option<[f64; 2]> {
    let (mut a, mut b, mut c, mut bx, mut by) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut spread = 0.0_f64;
    let d0 = rays.first()?.1;
    for &(p, ang) in rays {
        let (s, co) = ang.sin_cos();
        // I − d dᵀ
        let (m00, m01, m11) = (1.0 - co * co, -co * s, 1.0 - s * s);
        a += m00;
        b += m01;
        c += m11;
        bx += m00 * p[0] + m01 * p[1];
        by += m01 * p[0] + m11 * p[1];
        spread = spread.max(wrap_angle(ang - d0).sin().abs());
    }
    if spread < min_angle.sin() {
        return None;
    }
    let det = a * c - b * b;
    if !(det.abs() > 1e-12) {
        return None;
    }
    let x = [(c * bx - b * by) / det, (a * by - b * bx) / det];
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Start point of landmark `l` (0 = A, 1 = B, 2 = C): the least-squares intersection of
/// its rays `θᵢ + φᵢ` from the given camera poses (one per view). O(n).
fn start_point(
    views: &[View],
    poses: impl Iterator<Item = [f64; 3]>,
    l: usize,
    min_angle: f64,
) -> Result<[f64; 2], QmapError> {
    let rays: Vec<([f64; 2], f64)> = views
        .iter()
        .zip(poses)
        .map(|(v, p)| ([p[0], p[1]], p[2] + [v.a, v.b, v.c][l]))
        .collect();
    triangulate(&rays, min_angle).ok_or_else(|| {
        QmapError::Degenerate(format!(
            "the rays to landmark {} are nearly parallel: no start point",
            ["A", "B", "C"][l]
        ))
    })
}

/// One bearing prediction `atan2(X − P) − θ` and its partial derivatives with respect to
/// P (2), θ and X (2). `None` when X and P coincide.
fn bearing(p: [f64; 2], th: f64, x: [f64; 2]) -> Option<(f64, [f64; 2], [f64; 2])> {
    let (dx, dy) = (x[0] - p[0], x[1] - p[1]);
    let r2 = dx * dx + dy * dy;
    if !(r2 > 1e-24) {
        return None;
    }
    // ∂atan2/∂P = (dy, −dx)/r², ∂/∂X = −that.
    Some((dy.atan2(dx) - th, [dy / r2, -dx / r2], [-dy / r2, dx / r2]))
}

struct Problem<'a> {
    views: &'a [View],
    sa: f64,
    sh: f64,
    rows: usize,
}

/// A whitened least-squares problem for [`solve`].
trait LeastSquares {
    /// Number of residual rows.
    fn rows(&self) -> usize;
    /// Whitened residuals at `x`, and the Jacobian into `jac` when given; `None` when a
    /// camera sits on a landmark.
    fn eval(&self, x: &DVector<f64>, jac: Option<&mut DMatrix<f64>>) -> Option<DVector<f64>>;
}

impl LeastSquares for Problem<'_> {
    fn rows(&self) -> usize {
        self.rows
    }

    fn eval(&self, x: &DVector<f64>, jac: Option<&mut DMatrix<f64>>) -> Option<DVector<f64>> {
        Problem::eval(self, x, jac)
    }
}

impl Problem<'_> {
    /// Residuals and Jacobian at `x`; `None` when a camera sits on a landmark.
    fn eval(&self, x: &DVector<f64>, jac: Option<&mut DMatrix<f64>>) -> Option<DVector<f64>> {
        let n = self.views.len();
        let ci = 3 * n;
        let cpt = [x[ci], x[ci + 1]];
        let mut r = DVector::zeros(self.rows);
        let mut jm = jac;
        if let Some(j) = jm.as_deref_mut() {
            j.fill(0.0);
        }
        let mut row = 0;
        for (i, v) in self.views.iter().enumerate() {
            let p = [x[3 * i], x[3 * i + 1]];
            let th = x[3 * i + 2];
            for (target, z, free) in [
                ([0.0, 0.0], v.a, false),
                ([0.0, 1.0], v.b, false),
                (cpt, v.c, true),
            ] {
                let (pred, dp, dx) = bearing(p, th, target)?;
                r[row] = wrap_angle(z - pred) / self.sa;
                if let Some(j) = jm.as_deref_mut() {
                    // ∂r/∂· = −∂pred/∂· / σ
                    j[(row, 3 * i)] = -dp[0] / self.sa;
                    j[(row, 3 * i + 1)] = -dp[1] / self.sa;
                    j[(row, 3 * i + 2)] = 1.0 / self.sa;
                    if free {
                        j[(row, ci)] = -dx[0] / self.sa;
                        j[(row, ci + 1)] = -dx[1] / self.sa;
                    }
                }
                row += 1;
            }
            if let (Some(h), true) = (v.heading, i + 1 < n) {
                let q = [x[3 * i + 3], x[3 * i + 4]];
                let (pred, dp, dq) = bearing(p, th, q)?;
                r[row] = wrap_angle(h - pred) / self.sh;
                if let Some(j) = jm.as_deref_mut() {
                    j[(row, 3 * i)] = -dp[0] / self.sh;
                    j[(row, 3 * i + 1)] = -dp[1] / self.sh;
                    j[(row, 3 * i + 2)] = 1.0 / self.sh;
                    j[(row, 3 * i + 3)] = -dq[0] / self.sh;
                    j[(row, 3 * i + 4)] = -dq[1] / self.sh;
                }
                row += 1;
            }
        }
        debug_assert_eq!(row, self.rows);
        Some(r)
    }
}

/// A solution: the unknowns, their whitened residuals and Jacobian, the iterations used.
type Solution = (DVector<f64>, DVector<f64>, DMatrix<f64>, usize);

/// Levenberg–Marquardt from `x`: the optimum, its whitened residuals and Jacobian, and
/// the iterations used. O(iterations · m · k²).
fn solve(
    prob: &impl LeastSquares,
    mut x: DVector<f64>,
    params: &RefineParams,
) -> Result<Solution, QmapError> {
    let on_landmark = || QmapError::Degenerate("a camera coincides with a landmark".into());
    let k = x.len();
    let mut jac = DMatrix::zeros(prob.rows(), k);
    let mut r = prob.eval(&x, Some(&mut jac)).ok_or_else(on_landmark)?;
    let mut cost = 0.5 * r.norm_squared();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    for it in 0..params.max_iterations {
        iterations = it + 1;
        let h = jac.tr_mul(&jac);
        let g = jac.tr_mul(&r);
        let mut improved = false;
        for _ in 0..12 {
            let mut hl = h.clone();
            for d in 0..k {
                hl[(d, d)] += lambda * h[(d, d)].max(1e-12);
            }
            let Some(ch) = hl.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let step = ch.solve(&(-&g));
            let xn = &x + &step;
            match prob.eval(&xn, None) {
                Some(rn) if 0.5 * rn.norm_squared() < cost => {
                    let cn = 0.5 * rn.norm_squared();
                    let rel = (cost - cn) / cost.max(1e-300);
                    x = xn;
                    r = prob.eval(&x, Some(&mut jac)).ok_or_else(on_landmark)?;
                    cost = cn;
                    lambda = (lambda / 10.0).max(1e-12);
                    // An accepted step with a negligible decrease means convergence.
                    improved = rel > params.tolerance;
                    break;
                }
                _ => lambda *= 10.0,
            }
        }
        if !improved || cost < 1e-20 {
            break;
        }
    }
    Ok((x, r, jac, iterations))
}

/// Förstner's variance factors (azimuth group, heading group) at a solution: Σ r² over a
/// group's rows divided by its redundancy Σ(1 − hᵢᵢ). `None` when JᵀJ is singular or a
/// group has (almost) no redundancy. O(m · k²).
fn variance_factors(
    prob: &Problem<'_>,
    jac: &DMatrix<f64>,
    r: &DVector<f64>,
) -> Option<(f64, f64)> {
    let cov = jac.tr_mul(jac).cholesky()?.inverse();
    let (mut sa, mut ra, mut sh, mut rh) = (0.0, 0.0, 0.0, 0.0);
    let n = prob.views.len();
    let mut row = 0;
    for (i, v) in prob.views.iter().enumerate() {
        let groups = if v.heading.is_some() && i + 1 < n {
            4
        } else {
            3
        };
        for g in 0..groups {
            let j = jac.row(row);
            let lev = (j * &cov * j.transpose())[(0, 0)];
            let red = (1.0 - lev).clamp(0.0, 1.0);
            if g < 3 {
                sa += r[row] * r[row];
                ra += red;
            } else {
                sh += r[row] * r[row];
                rh += red;
            }
            row += 1;
        }
    }
    let fa = if ra > 0.5 { sa / ra } else { 1.0 };
    let fh = if rh > 0.5 { sh / rh } else { 1.0 };
    (ra > 0.5 || rh > 0.5).then_some((fa, fh))
}

/// The checks both refinements share: one pose per view (`poses` of them, named `what`),
/// 3 to `MAX_VIEWS` views, finite azimuths (and headings, when `headings`).
fn check_views(views: &[View], poses: usize, what: &str, headings: bool) -> Result<(), QmapError> {
    let n = views.len();
    if n != poses {
        return Err(QmapError::WrongLength {
            what: what.into(),
            expected: n,
            got: poses,
        });
    }
    if n < 3 {
        return Err(QmapError::WrongLength {
            what: "views for a joint refinement (at least)".into(),
            expected: 3,
            got: n,
        });
    }
    if n > crate::estimate::MAX_VIEWS {
        return Err(QmapError::InvalidParam {
            field: "views".into(),
            reason: format!("at most {} views", crate::estimate::MAX_VIEWS),
        });
    }
    for (i, v) in views.iter().enumerate() {
        let h = if headings {
            v.heading.unwrap_or(0.0)
        } else {
            0.0
        };
        if ![v.a, v.b, v.c, h].iter().all(|x| x.is_finite()) {
            return Err(QmapError::NonFinite {
                field: format!("view {i}"),
            });
        }
    }
    Ok(())
}

/// The variance factor max(1, χ²/dof) (1 when `variance_factor` is off or the problem is
/// exactly determined); an error when χ²/dof exceeds `max_chi2_per_dof`.
fn inflation(chi2: f64, dof: usize, params: &RefineParams) -> Result<f64, QmapError> {
    if dof > 0 && chi2 / dof as f64 > params.max_chi2_per_dof {
        return Err(QmapError::Inconsistent(format!(
            "the views contradict each other: chi2/dof = {:.1} > {}",
            chi2 / dof as f64,
            params.max_chi2_per_dof
        )));
    }
    Ok(if params.variance_factor && dof > 0 {
        (chi2 / dof as f64).max(1.0)
    } else {
        1.0
    })
}

/// Refine one triplet's views jointly and return the Laplace posterior of C's state.
///
/// `views` are the measurements (a heading on every view but the last links it to the
/// next one; a missing heading simply drops that constraint); `rough_poses` are camera
/// poses `[x, y, θ]` in any common metric frame, one per view, used only to start the
/// solver (see the module documentation). `seed` seeds the posterior draws.
///
/// Errors: fewer than 3 views or a length mismatch ([`QmapError::WrongLength`]), non-finite
/// input, rays that cannot triangulate A, B or C, a camera on a landmark, a singular
/// information matrix (the views do not determine C), or χ²/dof above
/// `max_chi2_per_dof` ([`QmapError::Inconsistent`]). Never panics.
///
/// Complexity: O(iterations · m · k² + samples) with k = 3n + 2 unknowns and m ≤ 4n − 1
/// measurements for n views.
pub fn refine_triplet(
    views: &[View],
    rough_poses: &[[f64; 3]],
    noise: Noise,
    params: &RefineParams,
    seed: u64,
) -> Result<Refined, QmapError> {
    params.validate()?;
    let n = views.len();
    check_views(views, rough_poses.len(), "rough poses (one per view)", true)?;
    for (i, p) in rough_poses.iter().enumerate() {
        if !p.iter().all(|x| x.is_finite()) {
            return Err(QmapError::NonFinite {
                field: format!("rough pose {i}"),
            });
        }
    }
    let ok = |v: f64| v >= 0.0 && v.is_finite();
    if !ok(noise.azimuth) || !ok(noise.heading) {
        return Err(QmapError::InvalidParam {
            field: "noise".into(),
            reason: "σφ and σψ must be finite numbers >= 0".into(),
        });
    }
    let floor = params.min_sigma_deg.to_radians();
    let (sa, sh) = (noise.azimuth.max(floor), noise.heading.max(floor));

    // Start: triangulate A, B, C from the rough poses, map into the AB frame.
    let min_angle = params.min_ray_angle_deg.to_radians();
    let tri = |l: usize| start_point(views, rough_poses.iter().copied(), l, min_angle);
    let (a, b, c) = (tri(0)?, tri(1)?, tri(2)?);
    let frame = Frame::new(a, b)?;
    let k = 3 * n + 2;
    let headings = views[..n - 1]
        .iter()
        .filter(|v| v.heading.is_some())
        .count();
    let m = 3 * n + headings;
    let mut x = DVector::zeros(k);
    for (i, p) in rough_poses.iter().enumerate() {
        let q = frame.to_frame([p[0], p[1]]);
        x[3 * i] = q[0];
        x[3 * i + 1] = q[1];
        x[3 * i + 2] = frame.angle_to_frame(p[2]);
    }
    let cq = frame.to_frame(c);
    x[3 * n] = cq[0];
    x[3 * n + 1] = cq[1];
    if !x.iter().all(|v| v.is_finite()) {
        return Err(QmapError::Degenerate(
            "the start point is not finite (landmarks A and B nearly coincide)".into(),
        ));
    }
    let prob = Problem {
        views,
        sa,
        sh,
        rows: m,
    };
    let mut prob = prob;
    let (mut x, mut r, mut jac, mut iterations) = solve(&prob, x, params)?;
    for _ in 0..params.variance_components {
        let Some((fa, fh)) = variance_factors(&prob, &jac, &r) else {
            break;
        };
        if fa <= 1.0 + 1e-3 && fh <= 1.0 + 1e-3 {
            break;
        }
        prob.sa *= fa.max(1.0).sqrt();
        prob.sh *= fh.max(1.0).sqrt();
        let (x2, r2, j2, it2) = solve(&prob, x, params)?;
        (x, r, jac) = (x2, r2, j2);
        iterations += it2;
    }

    // Laplace posterior of C.
    let h = jac.tr_mul(&jac);
    let cov = h.cholesky().map(|ch| ch.inverse()).ok_or_else(|| {
        QmapError::Degenerate("the views do not determine C (singular information matrix)".into())
    })?;
    let chi2 = r.norm_squared();
    let dof = m.saturating_sub(k);
    let inflate = inflation(chi2, dof, params)?;
    let ci = 3 * n;
    let s00 = cov[(ci, ci)] * inflate;
    let s01 = cov[(ci, ci + 1)] * inflate;
    let s11 = cov[(ci + 1, ci + 1)] * inflate;
    let cbar = [x[ci], x[ci + 1]];
    if ![s00, s01, s11, cbar[0], cbar[1]]
        .iter()
        .all(|v| v.is_finite())
        || s00 < 0.0
    {
        return Err(QmapError::Degenerate(
            "the posterior of C is not finite".into(),
        ));
    }
    // 2×2 Cholesky (semi-definite safe).
    let l00 = s00.max(0.0).sqrt();
    let l10 = if l00 > 0.0 { s01 / l00 } else { 0.0 };
    let l11 = (s11 - l10 * l10).max(0.0).sqrt();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut w = [0.0; NUM_STATES];
    for _ in 0..params.samples {
        let z0: f64 = rng.sample(StandardNormal);
        let z1: f64 = rng.sample(StandardNormal);
        let px = cbar[0] + l00 * z0;
        let py = cbar[1] + l10 * z0 + l11 * z1;
        w[classify_frame(px, py).index()] += 1.0;
    }
    let distribution = Dist::from_weights(&w)?;
    let poses = (0..n)
        .map(|i| [x[3 * i], x[3 * i + 1], wrap_angle(x[3 * i + 2])])
        .collect();
    Ok(Refined {
        distribution,
        c: cbar,
        c_cov: [[s00, s01], [s01, s11]],
        poses,
        chi2,
        dof,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edc::classify;
    use crate::estimate::simulate_views;

    /// A scene: world landmarks, camera poses along a path.
    pub(super) fn scene(seed: u64) -> ([f64; 2], [f64; 2], [f64; 2], Vec<[f64; 3]>) {
        let mut r = ChaCha8Rng::seed_from_u64(seed);
        let mut pt = || [r.random_range(-3.0..3.0), r.random_range(-3.0..4.0)];
        let (a, b, c) = (pt(), pt(), pt());
        let mut poses = Vec::new();
        for _ in 0..6 {
            let p = pt();
            poses.push([p[0], p[1], 0.3 * poses.len() as f64]);
        }
        (a, b, c, poses)
    }

    #[test]
    fn noiseless_views_recover_c_exactly() {
        let mut hits = 0;
        let mut tried = 0;
        for s in 0..40 {
            let (a, b, c, poses) = scene(s);
            let noise = Noise::from_deg(0.0, 0.0);
            let mut rng = ChaCha8Rng::seed_from_u64(s);
            let Ok(views) = simulate_views(a, b, c, &poses, noise, &mut rng) else {
                continue;
            };
            // Rough poses: the truth shifted and rotated a little.
            let rough: Vec<[f64; 3]> = poses
                .iter()
                .map(|p| [p[0] + 0.1, p[1] - 0.05, p[2] + 0.02])
                .collect();
            let Ok(res) = refine_triplet(&views, &rough, noise, &RefineParams::default(), 1) else {
                continue;
            };
            tried += 1;
            let truth = Frame::new(a, b).unwrap().to_frame(c);
            if (res.c[0] - truth[0]).hypot(res.c[1] - truth[1]) < 1e-4 {
                hits += 1;
            }
        }
        assert!(tried >= 30, "only {tried} scenes refined");
        assert!(hits as f64 >= 0.95 * tried as f64, "{hits} of {tried}");
    }

    #[test]
    fn posterior_is_calibrated_on_noisy_views() {
        // Mean P(truth) close to the frequency of argmax = truth, and high accuracy.
        let noise = Noise::from_deg(1.0, 2.0);
        let (mut acc, mut conf, mut n) = (0.0, 0.0, 0.0);
        for s in 0..60 {
            let (a, b, c, poses) = scene(100 + s);
            let mut rng = ChaCha8Rng::seed_from_u64(s);
            let Ok(views) = simulate_views(a, b, c, &poses, noise, &mut rng) else {
                continue;
            };
            let Ok(res) = refine_triplet(&views, &poses, noise, &RefineParams::default(), s) else {
                continue;
            };
            let truth = classify(a, b, c).unwrap();
            n += 1.0;
            acc += f64::from(u8::from(res.distribution.argmax() == truth));
            conf += res.distribution.p(res.distribution.argmax());
        }
        assert!(n >= 45.0, "{n}");
        let (acc, conf) = (acc / n, conf / n);
        assert!(acc >= 0.8, "accuracy {acc}");
        assert!(
            (acc - conf).abs() < 0.12,
            "accuracy {acc} vs confidence {conf}"
        );
    }

    #[test]
    fn variance_components_find_understated_heading_noise() {
        // Headings 10× noisier than assumed: the re-weighted solution's χ²/dof is close
        // to 1, the plain one's is not.
        let (a, b, c, _) = scene(7);
        let poses: Vec<[f64; 3]> = (0..10)
            .map(|k| {
                let t = k as f64 * 0.5;
                [4.0 * t.cos(), 4.0 * t.sin(), t + 1.6]
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let truth_noise = Noise::from_deg(0.5, 5.0);
        let views = simulate_views(a, b, c, &poses, truth_noise, &mut rng).unwrap();
        let assumed = Noise::from_deg(0.5, 0.5);
        let plain = refine_triplet(&views, &poses, assumed, &RefineParams::default(), 1).unwrap();
        let vce = RefineParams {
            variance_components: 4,
            ..RefineParams::default()
        };
        let rew = refine_triplet(&views, &poses, assumed, &vce, 1).unwrap();
        let per = |r: &Refined| r.chi2 / r.dof as f64;
        assert!(per(&plain) > 1.8, "plain chi2/dof {}", per(&plain));
        assert!(
            per(&rew) < 0.5 * per(&plain),
            "{} vs {}",
            per(&rew),
            per(&plain)
        );
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let (a, b, c, poses) = scene(3);
        let noise = Noise::from_deg(1.0, 2.0);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let views = simulate_views(a, b, c, &poses, noise, &mut rng).unwrap();
        let p = RefineParams::default();
        assert!(refine_triplet(&views[..2], &poses[..2], noise, &p, 0).is_err());
        assert!(refine_triplet(&views, &poses[..3], noise, &p, 0).is_err());
        let mut nan = views.clone();
        nan[1].c = f64::NAN;
        assert!(refine_triplet(&nan, &poses, noise, &p, 0).is_err());
        // All cameras at one point: every ray pair is parallel or coincident.
        let same = vec![[0.5, 0.5, 0.0]; views.len()];
        let r = refine_triplet(&views, &same, noise, &p, 0);
        assert!(
            r.is_err()
                || r.unwrap()
                    .distribution
                    .probs()
                    .iter()
                    .all(|v| v.is_finite())
        );
        let bad = RefineParams {
            samples: 0,
            ..RefineParams::default()
        };
        assert!(refine_triplet(&views, &poses, noise, &bad, 0).is_err());
    }
}
