//! Joint refinement when the host knows the camera poses: bearings plus pose priors.
//!
//! A navigation stack localises its camera metrically (odometry fused with whatever else
//! it senses) and can say how well: each keyframe pose comes with a 3 × 3 covariance.
//! The seed's motion model is the heading of the move only, because a monocular camera
//! has no scale; a metric pose estimate carries the whole relative motion. This solver
//! uses it. In the host's frame the unknowns are every camera pose (xᵢ, yᵢ, θᵢ) and the
//! three landmarks A, B, C (k = 3n + 6 numbers). The measurements are the azimuths
//! φA, φB, φC of each view (noise σφ; rows `wrap(φ − atan2(X − Pᵢ) + θᵢ)/σφ`) and one
//! prior per pose (rows `L⁻¹ (poseᵢ − priorᵢ)`, Σᵢ = L Lᵀ): m = 6n rows. Headings are
//! not used — the relative motion they describe is inside the pose priors. Where the
//! views also measured the distance to each landmark (a depth camera), each adds a row
//! `(r − |X − Pᵢ|)/σr` (m = 9n). Levenberg–
//! Marquardt starts from the prior poses and the landmarks triangulated from them.
//!
//! **Posterior.** The Laplace approximation gives the joint 6 × 6 covariance of
//! (A, B, C), inflated by max(1, χ²/(m − k)) when the problem is over-determined; the
//! state distribution is the fraction of `samples` joint draws of (A, B, C) whose C falls
//! in each EDC state of its AB frame. Landmark uncertainty in A and B counts: the state is
//! a property of all three points, and a poorly placed A moves every boundary.
//!
//! Complexity: O(iterations · m · k² + samples) with k = 3n + 6, m = 6n or 9n.

// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::{
    LeastSquares, RefineParams, Refined, bearing, check_views, inflation, solve, start_point,
};
use crate::dist::Dist;
use crate::edc::{Frame, NUM_STATES, try_classify_frame};
use crate::error::QmapError;
use crate::estimate::{Noise, View, wrap_angle};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Vector6};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;

/// A camera pose estimate `[x, y, θ]` in the host's metric frame and its covariance
/// (row-major 3 × 3, symmetric positive definite).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PosePrior {
    /// The pose estimate `[x, y, θ]` (metres, radians).
    pub pose: [f64; 3],
    /// Its covariance.
    pub cov: [[f64; 3]; 3],
}

struct Posed<'a> {
    views: &'a [View],
    priors: &'a [PosePrior],
    /// Ranges to A, B, C per view, when measured.
    ranges: Option<&'a [[f64; 3]]>,
    /// L⁻¹ of each prior's covariance.
    whiten: Vec<Matrix3<f64>>,
    sa: f64,
    sr: f64,
}

impl LeastSquares for Posed<'_> {
    fn rows(&self) -> usize {
        (if self.ranges.is_some() { 9 } else { 6 }) * self.views.len()
    }

    fn eval(&self, x: &DVector<f64>, jac: Option<&mut DMatrix<f64>>) -> Option<DVector<f64>> {
        let n = self.views.len();
        let li = 3 * n;
        let marks = [
            [x[li], x[li + 1]],
            [x[li + 2], x[li + 3]],
            [x[li + 4], x[li + 5]],
        ];
        let mut r = DVector::zeros(self.rows());
        let mut jm = jac;
        if let Some(j) = jm.as_deref_mut() {
            j.fill(0.0);
        }
        let mut row = 0;
        for (i, v) in self.views.iter().enumerate() {
            let p = [x[3 * i], x[3 * i + 1]];
            let th = x[3 * i + 2];
            for (l, z) in [v.a, v.b, v.c].into_iter().enumerate() {
                let (pred, dp, dx) = bearing(p, th, marks[l])?;
                r[row] = wrap_angle(z - pred) / self.sa;
                if let Some(j) = jm.as_deref_mut() {
                    j[(row, 3 * i)] = -dp[0] / self.sa;
                    j[(row, 3 * i + 1)] = -dp[1] / self.sa;
                    j[(row, 3 * i + 2)] = 1.0 / self.sa;
                    j[(row, li + 2 * l)] = -dx[0] / self.sa;
                    j[(row, li + 2 * l + 1)] = -dx[1] / self.sa;
                }
                row += 1;
            }
        }
        for (i, (prior, w)) in self.priors.iter().zip(&self.whiten).enumerate() {
            let e = nalgebra::Vector3::new(
                x[3 * i] - prior.pose[0],
                x[3 * i + 1] - prior.pose[1],
                wrap_angle(x[3 * i + 2] - prior.pose[2]),
            );
            let we = w * e;
            for a in 0..3 {
                r[row + a] = we[a];
                if let Some(j) = jm.as_deref_mut() {
                    for b in 0..3 {
                        j[(row + a, 3 * i + b)] = w[(a, b)];
                    }
                }
            }
            row += 3;
        }
        if let Some(ranges) = self.ranges {
            for (i, z) in ranges.iter().enumerate() {
                let p = [x[3 * i], x[3 * i + 1]];
                for (l, &zl) in z.iter().enumerate() {
                    let (dx, dy) = (marks[l][0] - p[0], marks[l][1] - p[1]);
                    let d = dx.hypot(dy);
                    if !(d > 1e-12) {
                        return None;
                    }
                    r[row] = (zl - d) / self.sr;
                    if let Some(j) = jm.as_deref_mut() {
                        // ∂d/∂X = (X − P)/d, ∂d/∂P = −that; r = (z − d)/σ.
                        j[(row, 3 * i)] = dx / d / self.sr;
                        j[(row, 3 * i + 1)] = dy / d / self.sr;
                        j[(row, li + 2 * l)] = -dx / d / self.sr;
                        j[(row, li + 2 * l + 1)] = -dy / d / self.sr;
                    }
                    row += 1;
                }
            }
        }
        Some(r)
    }
}

/// Refine one triplet whose camera poses the host knows with a stated covariance, and
/// return the Laplace posterior of C's state (see the module documentation).
///
/// `views` are the azimuths (headings are ignored), `priors` one pose estimate per view in
/// a common metric frame, `ranges` (optional) the measured distances from each view to A,
/// B and C with noise `range_sigma` (metres) — a depth camera or a range sensor's returns
/// from the landmarks. `seed` seeds the posterior draws. The returned `c`, `c_cov` and
/// `poses` are in the AB frame of the optimum, like [`super::refine_triplet`]'s.
///
/// Errors: fewer than 3 views or a length mismatch, non-finite input, a covariance that is
/// not positive definite, rays that cannot triangulate A, B or C, a camera on a landmark,
/// a singular information matrix, or χ²/dof above `max_chi2_per_dof`. Never panics.
///
/// Complexity: O(iterations · n³ + samples) for n views (k = 3n + 6 unknowns, 6n rows).
pub fn refine_triplet_posed(
    views: &[View],
    priors: &[PosePrior],
    ranges: Option<&[[f64; 3]]>,
    noise: Noise,
    range_sigma: f64,
    params: &RefineParams,
    seed: u64,
) -> Result<Refined, QmapError> {
    params.validate()?;
    let n = views.len();
    check_views(views, priors.len(), "pose priors (one per view)", false)?;
    if let Some(rg) = ranges {
        if rg.len() != n {
            return Err(QmapError::WrongLength {
                what: "ranges (one triple per view)".into(),
                expected: n,
                got: rg.len(),
            });
        }
        if !rg.iter().flatten().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(QmapError::NonFinite {
                field: "ranges (finite, non-negative)".into(),
            });
        }
        if !(range_sigma > 0.0 && range_sigma.is_finite()) {
            return Err(QmapError::InvalidParam {
                field: "range_sigma".into(),
                reason: "must be a finite number > 0".into(),
            });
        }
    }
    let mut whiten = Vec::with_capacity(n);
    for (i, p) in priors.iter().enumerate() {
        if !p
            .pose
            .iter()
            .chain(p.cov.iter().flatten())
            .all(|x| x.is_finite())
        {
            return Err(QmapError::NonFinite {
                field: format!("pose prior {i}"),
            });
        }
        let c = Matrix3::from_fn(|r, k| 0.5 * (p.cov[r][k] + p.cov[k][r]));
        let l = c.cholesky().ok_or_else(|| QmapError::InvalidParam {
            field: format!("pose prior {i}"),
            reason: "covariance is not positive definite".into(),
        })?;
        let linv = l.l().try_inverse().ok_or_else(|| QmapError::InvalidParam {
            field: format!("pose prior {i}"),
            reason: "covariance is singular".into(),
        })?;
        whiten.push(linv);
    }
    if !(noise.azimuth >= 0.0 && noise.azimuth.is_finite()) {
        return Err(QmapError::InvalidParam {
            field: "noise".into(),
            reason: "σφ must be a finite number >= 0".into(),
        });
    }
    let sa = noise.azimuth.max(params.min_sigma_deg.to_radians());

    // Start: the prior poses and the landmarks triangulated from them.
    let min_angle = params.min_ray_angle_deg.to_radians();
    let mut x = DVector::zeros(3 * n + 6);
    for (i, p) in priors.iter().enumerate() {
        x[3 * i] = p.pose[0];
        x[3 * i + 1] = p.pose[1];
        x[3 * i + 2] = p.pose[2];
    }
    for l in 0..3 {
        let pt = start_point(views, priors.iter().map(|p| p.pose), l, min_angle)?;
        x[3 * n + 2 * l] = pt[0];
        x[3 * n + 2 * l + 1] = pt[1];
    }
    let prob = Posed {
        views,
        priors,
        ranges,
        whiten,
        sa,
        sr: range_sigma,
    };
    let (x, r, jac, iterations) = solve(&prob, x, params)?;

    let m = prob.rows();
    let k = 3 * n + 6;
    let cov = jac
        .tr_mul(&jac)
        .cholesky()
        .map(|ch| ch.inverse())
        .ok_or_else(|| {
            QmapError::Degenerate(
                "the views do not determine the landmarks (singular information matrix)".into(),
            )
        })?;
    let chi2 = r.norm_squared();
    let dof = m - k;
    let inflate = inflation(chi2, dof, params)?;
    let li = 3 * n;
    let mean = Vector6::from_iterator(x.rows(li, 6).iter().copied());
    let s6 = Matrix6::from_fn(|r, c| cov[(li + r, li + c)]) * inflate;
    if !mean.iter().chain(s6.iter()).all(|v| v.is_finite()) {
        return Err(QmapError::Degenerate(
            "the posterior of the landmarks is not finite".into(),
        ));
    }
    let chol = s6
        .cholesky()
        .map(|c| c.l())
        .or_else(|| {
            // Semi-definite: add a jitter of 1e-12 of the largest variance.
            let j = 1e-12 * s6.diagonal().max().max(1e-300);
            (s6 + Matrix6::identity() * j).cholesky().map(|c| c.l())
        })
        .ok_or_else(|| {
            QmapError::Degenerate("the landmarks' covariance is not positive definite".into())
        })?;
    let pt = |v: &Vector6<f64>, l: usize| [v[2 * l], v[2 * l + 1]];
    let frame = Frame::new(pt(&mean, 0), pt(&mean, 1))?;
    let cbar = frame.to_frame(pt(&mean, 2));

    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut w = [0.0; NUM_STATES];
    let (mut s00, mut s01, mut s11, mut used) = (0.0, 0.0, 0.0, 0.0_f64);
    for _ in 0..params.samples {
        let z = Vector6::from_fn(|_, _| rng.sample(StandardNormal));
        let d = mean + chol * z;
        // C in the draw's own AB frame: its state, and the reported covariance.
        let Ok(f) = Frame::new(pt(&d, 0), pt(&d, 1)) else {
            continue;
        };
        let q = f.to_frame(pt(&d, 2));
        let Ok(state) = try_classify_frame(q[0], q[1]) else {
            continue;
        };
        w[state.index()] += 1.0;
        let (dx, dy) = (q[0] - cbar[0], q[1] - cbar[1]);
        s00 += dx * dx;
        s01 += dx * dy;
        s11 += dy * dy;
        used += 1.0;
    }
    let distribution = Dist::from_weights(&w)?;
    let used = used.max(1.0);
    let poses = (0..n)
        .map(|i| {
            let q = frame.to_frame([x[3 * i], x[3 * i + 1]]);
            [q[0], q[1], wrap_angle(frame.angle_to_frame(x[3 * i + 2]))]
        })
        .collect();
    Ok(Refined {
        distribution,
        c: cbar,
        c_cov: [[s00 / used, s01 / used], [s01 / used, s11 / used]],
        poses,
        chi2,
        dof,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::super::tests::scene;
    use super::*;
    use crate::edc::classify;
    use crate::estimate::simulate_views;

    fn prior(p: [f64; 3], s: f64, sth: f64) -> PosePrior {
        PosePrior {
            pose: p,
            cov: [[s * s, 0.0, 0.0], [0.0, s * s, 0.0], [0.0, 0.0, sth * sth]],
        }
    }

    #[test]
    fn noiseless_views_with_exact_poses_recover_c() {
        let mut hits = 0;
        let mut tried = 0;
        for s in 0..40 {
            let (a, b, c, poses) = scene(s);
            let noise = Noise::from_deg(0.0, 0.0);
            let mut rng = ChaCha8Rng::seed_from_u64(s);
            let Ok(views) = simulate_views(a, b, c, &poses, noise, &mut rng) else {
                continue;
            };
            let pr: Vec<PosePrior> = poses.iter().map(|p| prior(*p, 1e-6, 1e-8)).collect();
            let Ok(res) =
                refine_triplet_posed(&views, &pr, None, noise, 0.0, &RefineParams::default(), 1)
            else {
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
    fn posterior_is_calibrated_with_noisy_poses() {
        // Poses perturbed by their stated covariance, bearings by theirs: mean confidence
        // close to accuracy.
        let noise = Noise::from_deg(1.0, 0.0);
        let (sp, sth) = (0.05, 1.0_f64.to_radians());
        let (mut acc, mut conf, mut n) = (0.0, 0.0, 0.0);
        for s in 0..80 {
            let (a, b, c, poses) = scene(300 + s);
            let mut rng = ChaCha8Rng::seed_from_u64(s);
            let Ok(views) = simulate_views(a, b, c, &poses, noise, &mut rng) else {
                continue;
            };
            let pr: Vec<PosePrior> = poses
                .iter()
                .map(|p| {
                    let e: [f64; 3] = [
                        rng.sample(StandardNormal),
                        rng.sample(StandardNormal),
                        rng.sample(StandardNormal),
                    ];
                    prior(
                        [p[0] + sp * e[0], p[1] + sp * e[1], p[2] + sth * e[2]],
                        sp,
                        sth,
                    )
                })
                .collect();
            let Ok(res) =
                refine_triplet_posed(&views, &pr, None, noise, 0.0, &RefineParams::default(), s)
            else {
                continue;
            };
            let truth = classify(a, b, c).unwrap();
            n += 1.0;
            acc += f64::from(u8::from(res.distribution.argmax() == truth));
            conf += res.distribution.p(res.distribution.argmax());
        }
        assert!(n >= 60.0, "{n}");
        let (acc, conf) = (acc / n, conf / n);
        assert!(acc >= 0.8, "accuracy {acc}");
        assert!(
            (acc - conf).abs() < 0.1,
            "accuracy {acc} vs confidence {conf}"
        );
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let (a, b, c, poses) = scene(3);
        let noise = Noise::from_deg(1.0, 0.0);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let views = simulate_views(a, b, c, &poses, noise, &mut rng).unwrap();
        let pr: Vec<PosePrior> = poses.iter().map(|p| prior(*p, 0.05, 0.02)).collect();
        let p = RefineParams::default();
        assert!(refine_triplet_posed(&views[..2], &pr[..2], None, noise, 0.0, &p, 0).is_err());
        assert!(refine_triplet_posed(&views, &pr[..3], None, noise, 0.0, &p, 0).is_err());
        let mut nan = views.clone();
        nan[1].c = f64::NAN;
        assert!(refine_triplet_posed(&nan, &pr, None, noise, 0.0, &p, 0).is_err());
        let mut singular = pr.clone();
        singular[0].cov = [[0.0; 3]; 3];
        assert!(refine_triplet_posed(&views, &singular, None, noise, 0.0, &p, 0).is_err());
        let mut nan_cov = pr.clone();
        nan_cov[2].cov[1][1] = f64::NAN;
        assert!(refine_triplet_posed(&views, &nan_cov, None, noise, 0.0, &p, 0).is_err());
        // All cameras at one point: the rays cannot triangulate.
        let same: Vec<PosePrior> = (0..views.len())
            .map(|_| prior([0.5, 0.5, 0.0], 0.05, 0.02))
            .collect();
        let r = refine_triplet_posed(&views, &same, None, noise, 0.0, &p, 0);
        assert!(
            r.is_err()
                || r.unwrap()
                    .distribution
                    .probs()
                    .iter()
                    .all(|v| v.is_finite())
        );
    }
    #[test]
    fn ranges_sharpen_the_posterior_and_stay_calibrated() {
        let noise = Noise::from_deg(1.0, 0.0);
        let sr = 0.02;
        let (mut acc, mut conf, mut p_with, mut p_without, mut n) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for s in 0..80 {
            let (a, b, c, poses) = scene(500 + s);
            let mut rng = ChaCha8Rng::seed_from_u64(s);
            let Ok(views) = simulate_views(a, b, c, &poses, noise, &mut rng) else {
                continue;
            };
            let ranges: Vec<[f64; 3]> = poses
                .iter()
                .map(|p| {
                    [a, b, c].map(|l| {
                        let z: f64 = rng.sample(StandardNormal);
                        ((l[0] - p[0]).hypot(l[1] - p[1]) + sr * z).max(0.0)
                    })
                })
                .collect();
            let pr: Vec<PosePrior> = poses.iter().map(|p| prior(*p, 0.01, 0.005)).collect();
            let rp = RefineParams::default();
            let (Ok(with), Ok(without)) = (
                refine_triplet_posed(&views, &pr, Some(&ranges), noise, sr, &rp, s),
                refine_triplet_posed(&views, &pr, None, noise, sr, &rp, s),
            ) else {
                continue;
            };
            let truth = classify(a, b, c).unwrap();
            n += 1.0;
            acc += f64::from(u8::from(with.distribution.argmax() == truth));
            conf += with.distribution.p(with.distribution.argmax());
            p_with += with.distribution.p(truth);
            p_without += without.distribution.p(truth);
        }
        assert!(n >= 60.0, "{n}");
        let (acc, conf) = (acc / n, conf / n);
        assert!(acc >= 0.95, "accuracy {acc}");
        assert!(
            (acc - conf).abs() < 0.05,
            "accuracy {acc} vs confidence {conf}"
        );
        assert!(
            p_with > p_without,
            "mean P(truth) {} vs {}",
            p_with / n,
            p_without / n
        );
        // Wrong-length ranges are an error.
        let (a, b, c, poses) = scene(9);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let views = simulate_views(a, b, c, &poses, noise, &mut rng).unwrap();
        let pr: Vec<PosePrior> = poses.iter().map(|p| prior(*p, 0.01, 0.005)).collect();
        let short = vec![[1.0; 3]; 2];
        let rp = RefineParams::default();
        assert!(refine_triplet_posed(&views, &pr, Some(&short), noise, sr, &rp, 0).is_err());
        let full = vec![[1.0; 3]; views.len()];
        assert!(refine_triplet_posed(&views, &pr, Some(&full), noise, 0.0, &rp, 0).is_err());
    }
}
