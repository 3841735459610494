//! The fast method's posterior from the third view on: the chain's α-quadrature with
//! every measurement's noise propagated, by a Laplace approximation across the chain.
//!
//! The chain parametrises the camera path by the first locus angle α and holds every
//! A/B azimuth and heading at its measured value: each hypothesis is one point x*(α) of a
//! curve in the space of all unknowns x = (P₁, θ₁, …, Pₙ, θₙ, C) (k = 3n + 2 numbers in the
//! AB frame), with C fitted to its bearings. Weighting those points by the C bearings
//! alone, at a tuned tolerance, and counting each as a point mass on C (the seed's fast
//! method) treats the measured azimuths and headings as exact: the probabilities come out
//! far too sharp.
//!
//! The posterior of the joint model is p(x | z) ∝ p(x)·e^(−χ²(x)/2) with χ² = |r(x)|² the
//! whitened residual of all m = 4n − 1 measurements (azimuths with σφ, headings with σψ).
//! Write x = x*(α) + η with η orthogonal to the curve's tangent t = dx*/dα; then
//! dx = |t|·dα·dη, and in η the posterior is nearly Gaussian. Linearising r at x* (Jacobian
//! J, information H = JᵀJ, gradient g = Jᵀr) and minimising over the slice tᵀη = 0:
//!
//! * η̂ = H⁻¹t·(tᵀH⁻¹g)/(tᵀH⁻¹t) − H⁻¹g and χ²⊥ = |r|² + gᵀη̂;
//! * the slice's mass per unit α is e^(−χ²⊥/2)·|t|·det(H⊥)^(−½) with
//!   det H⊥ = det H·(tᵀH⁻¹t)/|t|² (the information restricted to the slice);
//! * C on the slice is Gaussian with mean Ĉ + η̂_C and covariance the C block of
//!   H⁻¹ − H⁻¹t tᵀH⁻¹/(tᵀH⁻¹t).
//!
//! The chain holds every A/B azimuth and heading at its measured value, so x*(α) can lie
//! far from the mode of its slice: with nearly collinear A and B (a narrow camera sees
//! them a few degrees apart), views close together or a heading noise of several
//! degrees, one Gauss–Newton step from x* predicts a decrease of χ² by hundreds of units
//! and lands anywhere. So the step is iterated (`laplace_iterations`, damped: a step is
//! taken only if it lowers |r|², else halved, at most three times) until the predicted
//! decrease is below 0.01, and the Laplace approximation is taken at that slice mode
//! (the linearised step above from the last iterate). The residuals are then those of
//! every measurement, not only the C bearings the chain leaves free.
//!
//! Every chain cell gets mass p(x* + η̂)·e^(−χ²⊥/2)·|t|·det(H⊥)^(−½)·Δα, with p the scene
//! prior of [`super::FastParams::scene_box`] (cameras and C uniform in a box of unknown
//! pose and scale), and contributes `c_samples` draws from its C Gaussian. The α
//! quadrature integrates the curve itself exactly (folds, long valleys where the prior
//! decides, near-solutions that noise turns into solutions), the slice Laplace the noise
//! across it. A small ridge δ·I (`laplace_ridge`) keeps H invertible on degenerate
//! geometry. The tangent t is exact: P₁ moves along its locus, every next pose follows
//! from the linearised heading and A/B azimuth equations (a 3 × 3 solve per view), C
//! follows its least-squares fit. A chain with a soft step (the motion ray misses the next
//! locus and continues to its tangent point) gets its tangent by central differences of
//! the chain instead: the intersection formula is singular where the ray touches the
//! locus, and near there it can give such cells a spuriously large factor |t|.
//!
//! **Per-move heading noise.** A move's heading ψᵢ is whitened by its own σψ,ᵢ when
//! every move has one ([`super::View::heading_sd`]: dead reckoning knows how uncertain
//! each move is); the chain's tolerance still uses the one σψ of [`super::Noise`].
//!
//! **Tempering by the fit** ([`super::FastParams::temper`]). The best cell's χ² (the
//! smallest χ²⊥ over the cells: the joint model's best explanation of all m measurements
//! by its k unknowns) should be about m − k if the noise model holds. When it is larger,
//! the views are noisier than the model says (drift, a wrong noise figure) or the chain
//! missed the joint mode; the posterior is then tempered by the Birge ratio
//! τ = max(1, χ²/(m − k)), i.e. every noise variance is multiplied by τ. The slice modes
//! do not move, χ²⊥ becomes χ²⊥/τ, C's covariance τ times larger, and the determinants
//! change by a factor common to all cells (up to the small ridge δ·I, which is not
//! rescaled); the scene prior is not tempered. The fit and τ are reported as
//! [`super::Fit`]. Without tempering, views the model cannot explain sharpen a wrong
//! mode: on synthetic MRCLAM logs the confidently wrong estimates had χ²/(m − k) of
//! 14–290 against a median of 0.55 for the confidently right ones.
//!
//! Complexity: O(H·(1 + I)·(m·25 + k³)) for H cells and I iterations taken (the Jacobian
//! has at most 5 entries per row), plus O(H·c_samples).

// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::chain::{Draw, Hyp, chain};
use super::locus::*;
use super::{Core, Estimate, wrap_angle};
use crate::edc::{NUM_STATES, classify_frame};
use crate::error::QmapError;
use rand::RngExt;
use rand::rngs::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::f64::consts::PI;

/// atan2(X − P) and its derivative with respect to P (the derivative with respect to X is
/// its negative); `None` when X and P coincide.
fn bearing(p: [f64; 2], x: [f64; 2]) -> Option<(f64, [f64; 2])> {
    let (dx, dy) = (x[0] - p[0], x[1] - p[1]);
    let r2 = dx * dx + dy * dy;
    (r2 > 1e-24).then(|| (dy.atan2(dx), [dy / r2, -dx / r2]))
}

/// One sparse row of the whitened Jacobian: up to 5 (column, value) pairs, how many are
/// used, and the whitened residual.
type Row = ([(usize, f64); 5], usize, f64);

/// Reusable buffers of [`Slicer::slice`] for k unknowns and m measurements.
struct Slicer {
    k: usize,
    /// Per move with a measured length: (ln ℓ, 1/σ); empty when the lengths are not
    /// used. With lengths, the unknown ln s is at index 3n (before C).
    lens: Vec<(f64, f64)>,
    /// Per move the standard deviation of its heading, where every move has its own
    /// ([`super::View::heading_sd`]); empty: the heading noise of every move.
    hsd: Vec<f64>,
    /// Sparse Jacobian rows.
    rows: Vec<Row>,
    /// k × k information, then its Cholesky factor (lower, row-major).
    h: Vec<f64>,
    g: Vec<f64>,
    t: Vec<f64>,
    /// Solves H⁻¹g, H⁻¹t.
    sol: [Vec<f64>; 2],
    /// The unknowns shifted by the slice's Gauss–Newton step.
    xs: Vec<f64>,
    /// A trial iterate.
    xt: Vec<f64>,
    /// The constrained Gauss–Newton step.
    eta: Vec<f64>,
}

/// One cell's slice: log mass per unit α (without the prior) and the Cholesky factor
/// (l11, l21, l22) of C's covariance; the shifted unknowns are in [`Slicer::xs`].
struct Slice {
    logd: f64,
    chol: [f64; 3],
    /// χ²⊥ at the slice's mode.
    chi2: f64,
}

/// Cholesky factor of the k × k matrix `h` + ridge·I in place (row-major lower
/// triangle); returns ln det, `None` when not positive definite. O(k³).
#[inline(always)]
fn cholesky(h: &mut [f64], k: usize, ridge: f64) -> Option<f64> {
    // ln det = 2·Σ ln Lᵢᵢ, the product taken in blocks of 8 (no overflow, few logs)
    let (mut logdet, mut prod) = (0.0, 1.0);
    for i in 0..k {
        let (done, rest) = h.split_at_mut(i * k);
        let row = &mut rest[..k];
        for j in 0..=i {
            let rj = if j < i {
                &done[j * k..j * k + j]
            } else {
                &row[..0]
            };
            let dot: f64 = if j < i {
                row[..j].iter().zip(rj).map(|(a, b)| a * b).sum()
            } else {
                row[..j].iter().map(|a| a * a).sum()
            };
            let s = row[j] + if i == j { ridge } else { 0.0 } - dot;
            if i == j {
                if !(s > 0.0) {
                    return None;
                }
                let d = s.sqrt();
                row[i] = d;
                prod *= d;
                if i % 8 == 7 {
                    logdet += 2.0 * prod.ln();
                    prod = 1.0;
                }
            } else {
                row[j] = s / done[j * k + j];
            }
        }
    }
    Some(logdet + 2.0 * prod.ln())
}

/// [`cholesky`] of the K × K matrix `h` (row-major) + ridge·I followed by the solves
/// H⁻¹a and H⁻¹b in place, with rows of a length known at compile time; ln det H, `None`
/// when not positive definite. O(K³).
fn factor_solve_fixed<const K: usize>(
    h: &mut [f64],
    ridge: f64,
    a: &mut [f64],
    b: &mut [f64],
) -> Option<f64> {
    let (rows, _) = h.as_chunks_mut::<K>();
    let rows = rows.get_mut(..K)?;
    let (a, b): (&mut [f64; K], &mut [f64; K]) = (a.try_into().ok()?, b.try_into().ok()?);
    let (mut logdet, mut prod) = (0.0, 1.0);
    for i in 0..K {
        let (done, rest) = rows.split_at_mut(i);
        let row = &mut rest[0];
        for j in 0..i {
            let rj = &done[j];
            let mut s = row[j];
            for q in 0..j {
                s -= row[q] * rj[q];
            }
            row[j] = s / rj[j];
        }
        let s = row[i] + ridge - row[..i].iter().map(|v| v * v).sum::<f64>();
        if !(s > 0.0) {
            return None;
        }
        let d = s.sqrt();
        row[i] = d;
        prod *= d;
        if i % 8 == 7 {
            logdet += 2.0 * prod.ln();
            prod = 1.0;
        }
    }
    for v in [&mut *a, &mut *b] {
        for i in 0..K {
            let mut s = v[i];
            for q in 0..i {
                s -= rows[i][q] * v[q];
            }
            v[i] = s / rows[i][i];
        }
        for i in (0..K).rev() {
            let mut s = v[i];
            for (j, row) in rows.iter().enumerate().skip(i + 1) {
                s -= row[i] * v[j];
            }
            v[i] = s / rows[i][i];
        }
    }
    Some(logdet + 2.0 * prod.ln())
}

impl Slicer {
    /// Buffers for `n` views; `lens` holds (ln ℓ, 1/σ) for each of the n − 1 moves, or
    /// nothing (the lengths unused).
    fn new(n: usize, lens: &[(f64, f64)], hsd: &[f64]) -> Slicer {
        let lens = if n >= 3 && lens.len() + 1 == n {
            lens.to_vec()
        } else {
            Vec::new()
        };
        let hsd = if hsd.len() + 1 == n {
            hsd.to_vec()
        } else {
            Vec::new()
        };
        let k = 3 * n + 2 + usize::from(!lens.is_empty());
        Slicer {
            k,
            lens,
            hsd,
            rows: Vec::with_capacity(5 * n),
            h: vec![0.0; k * k],
            g: vec![0.0; k],
            t: vec![0.0; k],
            sol: [vec![0.0; k], vec![0.0; k]],
            xs: vec![0.0; k],
            xt: vec![0.0; k],
            eta: vec![0.0; k],
        }
    }

    /// Whitened residuals and sparse Jacobian rows of the joint model at any point `x`
    /// of the unknowns: every A/B/C azimuth (σφ), every heading (σψ) and, where used,
    /// every move length. On a chain point the A/B azimuths and the exact heading steps
    /// have a zero residual; away from it (the slice's Gauss–Newton iterates) they do
    /// not. Returns |r|². O(m).
    fn jacobian(&mut self, x: &[f64], meas: &[Meas], sa: f64, sh: f64) -> Option<f64> {
        let n = meas.len();
        let ci = self.k - 2;
        let c = [x[ci], x[ci + 1]];
        self.rows.clear();
        let mut r2 = 0.0;
        for (i, m) in meas.iter().enumerate() {
            let p = [x[3 * i], x[3 * i + 1]];
            let th = x[3 * i + 2];
            for (tg, z) in [([0.0, 0.0], m.a), ([0.0, 1.0], m.b)] {
                let (b, dp) = bearing(p, tg)?;
                let res = wrap_angle(z - b + th) / sa;
                r2 += res * res;
                let e = [
                    (3 * i, -dp[0] / sa),
                    (3 * i + 1, -dp[1] / sa),
                    (3 * i + 2, 1.0 / sa),
                    (0, 0.0),
                    (0, 0.0),
                ];
                self.rows.push((e, 3, res));
            }
            let (b, dp) = bearing(p, c)?;
            let res = wrap_angle(m.c - b + th) / sa;
            r2 += res * res;
            let e = [
                (3 * i, -dp[0] / sa),
                (3 * i + 1, -dp[1] / sa),
                (3 * i + 2, 1.0 / sa),
                (ci, dp[0] / sa),
                (ci + 1, dp[1] / sa),
            ];
            self.rows.push((e, 5, res));
            if i + 1 < n {
                let sh = self.hsd.get(i).copied().unwrap_or(sh);
                let q = [x[3 * i + 3], x[3 * i + 4]];
                let (b, dp) = bearing(p, q)?;
                let res = wrap_angle(m.psi - b + th) / sh;
                r2 += res * res;
                let e = [
                    (3 * i, -dp[0] / sh),
                    (3 * i + 1, -dp[1] / sh),
                    (3 * i + 2, 1.0 / sh),
                    (3 * i + 3, dp[0] / sh),
                    (3 * i + 4, dp[1] / sh),
                ];
                self.rows.push((e, 5, res));
            }
        }
        // move lengths: (ln|Pᵢ₊₁ − Pᵢ| + ln s − ln ℓᵢ)/σᵢ
        let si = 3 * n;
        for (i, &(ll, w)) in self.lens.iter().enumerate() {
            let d = [x[3 * i + 3] - x[3 * i], x[3 * i + 4] - x[3 * i + 1]];
            let d2 = d[0] * d[0] + d[1] * d[1];
            if !(d2 > 1e-24) {
                return None;
            }
            let res = (0.5 * d2.ln() + x[si] - ll) * w;
            r2 += res * res;
            let (gx, gy) = (d[0] / d2 * w, d[1] / d2 * w);
            let e = [
                (3 * i, -gx),
                (3 * i + 1, -gy),
                (3 * i + 3, gx),
                (3 * i + 4, gy),
                (si, w),
            ];
            self.rows.push((e, 5, res));
        }
        r2.is_finite().then_some(r2)
    }

    /// Solve L Lᵀ v = rhs in place with the Cholesky factor (row-major lower triangle)
    /// in `h`. O(k²).
    #[inline(always)]
    fn solve(h: &[f64], k: usize, v: &mut [f64]) {
        for i in 0..k {
            let row = &h[i * k..i * k + i];
            let s: f64 = row.iter().zip(&v[..i]).map(|(a, b)| a * b).sum();
            v[i] = (v[i] - s) / h[i * k + i];
        }
        for i in (0..k).rev() {
            let mut s = v[i];
            for (j, vj) in v.iter().enumerate().skip(i + 1) {
                s -= h[j * k + i] * vj;
            }
            v[i] = s / h[i * k + i];
        }
    }

    /// [`Slicer::jacobian`] at the current iterate `self.xs`. O(m).
    fn jacobian_at_iterate(&mut self, meas: &[Meas], sa: f64, sh: f64) -> Option<f64> {
        let xs = std::mem::take(&mut self.xs);
        let r = self.jacobian(&xs, meas, sa, sh);
        self.xs = xs;
        r
    }

    /// H = JᵀJ, g = Jᵀr from the rows of [`Slicer::jacobian`], the Cholesky factor of
    /// H + ridge·I in `h`, and the solves H⁻¹g, H⁻¹n (n = `self.t`) in `self.sol`;
    /// returns ln det. O(m·25 + k³).
    fn linearise(&mut self, ridge: f64) -> Option<f64> {
        let k = self.k;
        self.h.iter_mut().for_each(|v| *v = 0.0);
        self.g.iter_mut().for_each(|v| *v = 0.0);
        for (e, len, r) in &self.rows {
            for a in 0..*len {
                let (ca, va) = e[a];
                self.g[ca] += va * r;
                for &(cb, vb) in &e[..*len] {
                    if cb <= ca {
                        self.h[ca * k + cb] += va * vb;
                    }
                }
            }
        }
        let [a, b] = &mut self.sol;
        a.copy_from_slice(&self.g);
        b.copy_from_slice(&self.t);
        // Cholesky (lower triangle, in place) and the two solves; specialised for three
        // views (k = 11: fixed-size rows the compiler unrolls)
        if k == 11 {
            factor_solve_fixed::<11>(&mut self.h, ridge, a, b)
        } else if k == 12 {
            factor_solve_fixed::<12>(&mut self.h, ridge, a, b)
        } else {
            let ld = cholesky(&mut self.h, k, ridge)?;
            Slicer::solve(&self.h, k, a);
            Slicer::solve(&self.h, k, b);
            Some(ld)
        }
    }

    /// The constrained Gauss–Newton step η = H⁻¹n·(nᵀH⁻¹g)/(nᵀH⁻¹n) − H⁻¹g into `step`
    /// (after [`Slicer::linearise`]); returns (nᵀH⁻¹n, gᵀη). O(k).
    fn step(&mut self) -> Option<(f64, f64)> {
        let dot = |p: &[f64], q: &[f64]| p.iter().zip(q).map(|(x, y)| x * y).sum::<f64>();
        let [a, b] = &self.sol;
        let s = dot(&self.t, b);
        if !(s > 0.0 && s.is_finite()) {
            return None;
        }
        let ta = dot(&self.t, a) / s;
        let mut gde = 0.0;
        for j in 0..self.k {
            let eta = b[j] * ta - a[j];
            gde += self.g[j] * eta;
            self.eta[j] = eta;
        }
        gde.is_finite().then_some((s, gde))
    }

    /// The slice through the chain point `x` orthogonal to the chain tangent t =
    /// `self.t` (see the module docs): up to `iterations` damped Gauss–Newton steps on
    /// the slice toward its mode (each accepted only if it lowers |r|², else halved up to
    /// three times; stopped once the predicted decrease of |r|² is below 0.01), then the
    /// Laplace approximation at the last iterate, with the linearised step from there
    /// (`iterations` = 0: at the chain point itself). O((1 + iterations)·(m·25 + k³)).
    #[allow(clippy::too_many_arguments)]
    fn slice(
        &mut self,
        x: &[f64],
        meas: &[Meas],
        sa: f64,
        sh: f64,
        ridge: f64,
        iterations: usize,
    ) -> Option<Slice> {
        let k = self.k;
        let ci = k - 2;
        self.xs.copy_from_slice(x);
        let mut r2 = self.jacobian_at_iterate(meas, sa, sh)?;
        let mut logdet = self.linearise(ridge)?;
        let (mut s, mut gde) = self.step()?;
        for _ in 0..iterations {
            // predicted decrease −gᵀη below 0.01 (χ² units): converged
            if !(-gde > 0.01) {
                break;
            }
            let mut lam = 1.0;
            let mut accepted = false;
            for _ in 0..4 {
                for j in 0..k {
                    self.xt[j] = self.xs[j] + lam * self.eta[j];
                }
                let xt = std::mem::take(&mut self.xt);
                let r = self.jacobian(&xt, meas, sa, sh);
                self.xt = xt;
                if let Some(rn) = r
                    && rn < r2
                {
                    r2 = rn;
                    std::mem::swap(&mut self.xs, &mut self.xt);
                    accepted = true;
                    break;
                }
                lam *= 0.5;
            }
            if !accepted {
                // restore the rows of the current iterate
                self.jacobian_at_iterate(meas, sa, sh)?;
                logdet = self.linearise(ridge)?;
                (s, gde) = self.step()?;
                break;
            }
            logdet = self.linearise(ridge)?;
            (s, gde) = self.step()?;
        }
        let h = &self.h;
        let b = &self.sol[1];
        // C is ordered last, so its block of H⁻¹ is (L_CC L_CCᵀ)⁻¹ (the inverse Schur
        // complement) with L_CC the factor's last 2 × 2 block
        let (p, q, r) = (
            h[ci * k + ci],
            h[(ci + 1) * k + ci],
            h[(ci + 1) * k + ci + 1],
        );
        let (m00, m01, m11) = (p * p, p * q, q * q + r * r);
        let det = m00 * m11 - m01 * m01;
        let (y00, y01, y11) = (m11 / det, -m01 / det, m00 / det);
        let chi2 = (r2 + gde).max(0.0);
        for (x, e) in self.xs.iter_mut().zip(&self.eta) {
            *x += e;
        }
        let t2 = self.t.iter().map(|v| v * v).sum::<f64>();
        let logd = -0.5 * chi2 + t2.ln() - 0.5 * (logdet + s.ln());
        let s00 = y00 - b[ci] * b[ci] / s;
        let s01 = y01 - b[ci] * b[ci + 1] / s;
        let s11 = y11 - b[ci + 1] * b[ci + 1] / s;
        let l11 = s00.max(0.0).sqrt();
        let l21 = if l11 > 0.0 { s01 / l11 } else { 0.0 };
        let l22 = (s11 - l21 * l21).max(0.0).sqrt();
        (logd.is_finite() && self.xs.iter().all(|v| v.is_finite())).then_some(Slice {
            logd,
            chol: [l11, l21, l22],
            chi2,
        })
    }

    /// The chain point of cell `h` (its `poses`) into `x` and its tangent into `self.t`:
    /// [`Slicer::tangent`], and for a chain with a soft step (the tangent point of a locus
    /// the motion ray misses) [`Slicer::difference_tangent`] instead. Such a step moves
    /// with the chain at a finite rate, but the tangent formula assumes an exact
    /// intersection and is singular where the ray touches the locus. `None` when the cell
    /// has no tangent. O(n).
    #[allow(clippy::too_many_arguments)]
    fn cell_tangent(
        &mut self,
        x: &mut [f64],
        poses: &[Pose],
        h: &Hyp,
        meas: &[Meas],
        geo: &Geo,
        alen: f64,
        buf: &mut Vec<Pose>,
    ) -> Option<()> {
        self.tangent(x, poses, &h.fit, meas, h.u, geo.min_gamma)?;
        if poses.iter().any(|q| q.pen != 0.0) {
            self.difference_tangent(meas, h.u, h.width, h.branch, geo, alen, buf)?;
        }
        Some(())
    }

    /// The chain's tangent dx/dα into `self.t` by central differences of the chain
    /// (re-chained at u ± 10⁻⁵·`width`, C refitted): for chains with a soft step, whose
    /// tangent point moves with the previous pose in a way [`Slicer::tangent`]'s
    /// intersection formula does not describe. `alen` is the length of the α interval.
    /// `None` when either chain does not exist. O(n).
    #[allow(clippy::too_many_arguments)]
    fn difference_tangent(
        &mut self,
        meas: &[Meas],
        u: f64,
        width: f64,
        branch: u64,
        geo: &Geo,
        alen: f64,
        buf: &mut Vec<Pose>,
    ) -> Option<()> {
        let k = self.k;
        let du = 1e-5 * width;
        let scale = 1.0 / (2.0 * du * alen);
        for (sg, first) in [(1.0, true), (-1.0, false)] {
            if !chain(meas, u + sg * du, branch, geo, buf) {
                return None;
            }
            let c = fit_c(buf, meas, geo, 1.0).c;
            let ls = if self.lens.is_empty() {
                None
            } else {
                Some(log_scale_fit(&self.lens, buf)?)
            };
            let mut put = |j: usize, v: f64| {
                if first {
                    self.xt[j] = v;
                } else {
                    self.t[j] = (self.xt[j] - v) * scale;
                }
            };
            for (q, p) in buf.iter().enumerate() {
                put(3 * q, p.p[0]);
                put(3 * q + 1, p.p[1]);
                put(3 * q + 2, p.th);
            }
            if let Some(ls) = ls {
                put(3 * buf.len(), ls);
            }
            put(k - 2, c[0]);
            put(k - 1, c[1]);
        }
        self.t.iter().all(|v| v.is_finite()).then_some(())
    }

    /// The unknowns of a chain hypothesis into `x`, and the chain's tangent dx/dα into
    /// `self.t` (exact to first order: P₁ along its locus, each next pose from the
    /// linearised heading and A/B azimuth equations, C from its least-squares fit).
    /// In ray mode C starts at the first ray's point nearest the AB midpoint and does not
    /// move with α. `None` on a singular step. O(n).
    fn tangent(
        &mut self,
        x: &mut [f64],
        poses: &[Pose],
        fit: &CFit,
        meas: &[Meas],
        u: f64,
        min_gamma: f64,
    ) -> Option<()> {
        let n = poses.len();
        for (q, p) in poses.iter().enumerate() {
            x[3 * q] = p.p[0];
            x[3 * q + 1] = p.p[1];
            x[3 * q + 2] = p.th;
        }
        let c = if fit.ray {
            let w = poses[0].th + meas[0].c;
            let dir = [w.cos(), w.sin()];
            let t = (-poses[0].p[0] * dir[0] + (0.5 - poses[0].p[1]) * dir[1]).max(0.1);
            [poses[0].p[0] + t * dir[0], poses[0].p[1] + t * dir[1]]
        } else {
            fit.c
        };
        let ci = self.k - 2;
        x[ci] = c[0];
        x[ci + 1] = c[1];
        if !self.lens.is_empty() {
            x[3 * n] = log_scale_fit(&self.lens, poses)?;
        }
        let t = &mut self.t;
        // P₁(α) = r(α)·(−s·sin α, cos α) with r = sin(π − |γ| − α)/sin|γ|
        let g = gamma_of(&meas[0], min_gamma);
        let ag = g.abs();
        let al = u * (PI - ag);
        let r = (PI - ag - al).sin() / ag.sin();
        let dr = -(PI - ag - al).cos() / ag.sin();
        let sg = g.signum();
        t[0] = -sg * (dr * al.sin() + r * al.cos());
        t[1] = dr * al.cos() - r * al.sin();
        // θ₁ = atan2(A − P₁) − φA
        let (_, dpa) = bearing(poses[0].p, [0.0, 0.0])?;
        t[2] = dpa[0] * t[0] + dpa[1] * t[1];
        for i in 1..n {
            // unknowns (x, y, θ) of pose i; equations ψ_{i−1}, φA_i, φB_i:
            //   β(P_{i−1} → P_i) − θ_{i−1} = ψ, β(P_i → A) − θ_i = φA, β(P_i → B) − θ_i = φB
            let (pp, pi) = (poses[i - 1].p, poses[i].p);
            let (_, dpsi) = bearing(pp, pi)?; // ∂/∂P_{i−1}; ∂/∂P_i is its negative
            let (_, da) = bearing(pi, [0.0, 0.0])?;
            let (_, db) = bearing(pi, [0.0, 1.0])?;
            let prev = [t[3 * i - 3], t[3 * i - 2], t[3 * i - 1]];
            // ψ row: −dpsi·δP_i + dpsi·δP_{i−1} − δθ_{i−1} = 0
            let rhs0 = dpsi[0] * prev[0] + dpsi[1] * prev[1] - prev[2];
            // φA − φB rows eliminate θ_i: (da − db)·δP_i = 0; ψ: dpsi·δP_i = rhs0
            let m = [[dpsi[0], dpsi[1]], [da[0] - db[0], da[1] - db[1]]];
            let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
            if !(det.abs() > 1e-300) {
                return None;
            }
            let dx = rhs0 * m[1][1] / det;
            let dy = -rhs0 * m[1][0] / det;
            t[3 * i] = dx;
            t[3 * i + 1] = dy;
            t[3 * i + 2] = da[0] * dx + da[1] * dy;
        }
        // C: least squares in its bearings, Σᵢ (β(Pᵢ → C) − θᵢ − φCᵢ)² minimal
        if fit.ray {
            t[ci] = 0.0;
            t[ci + 1] = 0.0;
        } else {
            let (mut a00, mut a01, mut a11, mut b0, mut b1) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for (i, q) in poses.iter().enumerate() {
                let (_, dp) = bearing(q.p, c)?;
                // residual change: −dp·δC + dp·δP_i − δθ_i (∂β/∂C = −dp)
                let dres = dp[0] * t[3 * i] + dp[1] * t[3 * i + 1] - t[3 * i + 2];
                a00 += dp[0] * dp[0];
                a01 += dp[0] * dp[1];
                a11 += dp[1] * dp[1];
                b0 += dp[0] * dres;
                b1 += dp[1] * dres;
            }
            let det = a00 * a11 - a01 * a01;
            if !(det > 0.0) {
                return None;
            }
            t[ci] = (a11 * b0 - a01 * b1) / det;
            t[ci + 1] = (a00 * b1 - a01 * b0) / det;
        }
        // ln s: its weighted least-squares fit moves as −Σwᵢ² d ln|ΔPᵢ| / Σwᵢ²
        if !self.lens.is_empty() {
            let (mut num, mut den) = (0.0, 0.0);
            for (i, &(_, w)) in self.lens.iter().enumerate() {
                let d = [
                    poses[i + 1].p[0] - poses[i].p[0],
                    poses[i + 1].p[1] - poses[i].p[1],
                ];
                let dt = [t[3 * i + 3] - t[3 * i], t[3 * i + 4] - t[3 * i + 1]];
                let d2 = d[0] * d[0] + d[1] * d[1];
                num += w * w * (d[0] * dt[0] + d[1] * dt[1]) / d2;
                den += w * w;
            }
            t[3 * n] = -num / den;
        }
        t.iter().all(|v| v.is_finite()).then_some(())
    }
}

/// The weighted least-squares ln s of the move lengths `lens` ((ln ℓ, 1/σ) per move)
/// given the poses: Σwᵢ²(ln ℓᵢ − ln|ΔPᵢ|)/Σwᵢ². `None` when two poses coincide. O(n).
fn log_scale_fit(lens: &[(f64, f64)], poses: &[Pose]) -> Option<f64> {
    let (mut num, mut den) = (0.0, 0.0);
    for (i, &(ll, w)) in lens.iter().enumerate() {
        let (p, q) = (poses.get(i)?.p, poses.get(i + 1)?.p);
        let d2 = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
        if !(d2 > 1e-24) {
            return None;
        }
        num += w * w * (ll - 0.5 * d2.ln());
        den += w * w;
    }
    (den > 0.0).then(|| num / den)
}

/// A weighted cell of the α quadrature: log mass, C's mean and Cholesky factor, the
/// cell (centre, width, branch) and where its chain's poses are: `at` < H (the chain's
/// hypotheses) is hypothesis `at` of the draw, beyond that sub-cell `at` − H of the
/// refinement.
struct LCell {
    lm: f64,
    chi2: f64,
    c: [f64; 2],
    chol: [f64; 3],
    u: f64,
    width: f64,
    branch: u64,
    at: usize,
}

impl LCell {
    /// The cell under every noise width inflated by √τ: χ² scales by 1/τ (the slice's
    /// mode is the same, the determinants change by a factor common to all cells) and
    /// C's covariance by τ. O(1).
    fn temper(&mut self, tau: f64) {
        self.lm += 0.5 * self.chi2 * (1.0 - 1.0 / tau);
        self.chi2 /= tau;
        let r = tau.sqrt();
        self.chol.iter_mut().for_each(|v| *v *= r);
    }
}

/// The tempering factor of [`super::FastParams::temper`] from the joint model's best
/// fit χ² (the smallest over the cells) on `dof` = m − k degrees of freedom: the Birge
/// ratio max(1, χ²/dof); 1 without a degree of freedom. O(1).
fn temper_factor(chi2: f64, dof: usize) -> f64 {
    if dof == 0 || !chi2.is_finite() {
        return 1.0;
    }
    (chi2 / dof as f64).max(1.0)
}

impl Core {
    /// (ln ℓ, 1/σ) of the moves between the first `n` views when every one of them has a
    /// measured length ([`super::View::move_length`]; σ widened with the noise), else
    /// nothing ([`Slicer::new`] decides whether they are enough). O(n).
    fn move_lengths(&self, n: usize) -> Vec<(f64, f64)> {
        self.views
            .iter()
            .take(n.saturating_sub(1))
            .map(|v| {
                v.move_length
                    .map(|m| (m.length.ln(), 1.0 / (m.rel_sd * self.widen)))
            })
            .collect::<Option<Vec<_>>>()
            .unwrap_or_default()
    }

    /// The heading standard deviation of each move between the first `n` views when
    /// every one of them has its own ([`super::View::heading_sd`], floored and widened as
    /// the heading noise), else nothing. O(n).
    fn heading_sds(&self, n: usize) -> Vec<f64> {
        let floor = self.params.geometry.min_sigma_deg.to_radians();
        self.views
            .iter()
            .take(n.saturating_sub(1))
            .map(|v| v.heading_sd.map(|sd| self.widen * sd.max(floor)))
            .collect::<Option<Vec<_>>>()
            .unwrap_or_default()
    }

    /// The fast method's estimate from the third view on (see the module docs). `draws`
    /// holds the single chain of the measured values. Errors only when no cell has a
    /// finite mass (the caller then uses the chain's own weights).
    /// O(H·(1 + I)·(m·25 + k³) + H·c_samples) for H cells and at most I =
    /// `laplace_iterations` slice steps each.
    pub(super) fn laplace_estimate(
        &self,
        draws: &[Draw],
        n: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Estimate, QmapError> {
        let fp = &self.params.fast;
        let (sa, sh) = (self.sig_az(), self.sig_hd());
        let geo = self.geo();
        let Some(d) = draws.iter().find(|d| !d.hyps.is_empty()) else {
            return Err(QmapError::Degenerate("no chain to start from".into()));
        };
        let meas = &d.meas;
        let rot = scene_rotations(self.params.full.scene_angles);
        let alen = d.alpha_len(geo.min_gamma);
        let mut sl = Slicer::new(n, &self.move_lengths(n), &self.heading_sds(n));
        let k = sl.k;
        // whitened residuals: 3 azimuths per view, a heading per move, the move lengths
        let m = 4 * n - 1 + sl.lens.len();
        let mut x = vec![0.0; k];
        let mut pts: Vec<[f64; 2]> = Vec::with_capacity(n + 1);
        let mut buf: Vec<Pose> = Vec::with_capacity(n);
        // One cell's log mass, C mean and Cholesky factor (`None`: no finite mass); `at`
        // says where its poses are (see `LCell::at`).
        let mut weigh = |h: &Hyp, poses: &[Pose], at: usize, buf: &mut Vec<Pose>| {
            sl.cell_tangent(&mut x, poses, h, meas, &geo, alen, buf)?;
            let s = sl.slice(&x, meas, sa, sh, fp.laplace_ridge, fp.laplace_iterations)?;
            pts.clear();
            let xs = &sl.xs;
            pts.extend((0..n).map(|q| [xs[3 * q], xs[3 * q + 1]]));
            pts.push([xs[k - 2], xs[k - 1]]);
            let lprior = match fp.scene_box {
                Some(wh) => log_scene_prior(&pts, wh, &rot),
                None => 0.0,
            };
            let lm = d.lw + s.logd + lprior + (h.width * alen).ln();
            lm.is_finite().then(|| LCell {
                lm,
                chi2: s.chi2,
                c: [xs[k - 2], xs[k - 1]],
                chol: s.chol,
                u: h.u,
                width: h.width,
                branch: h.branch,
                at,
            })
        };
        let mut cells: Vec<LCell> = Vec::with_capacity(d.hyps.len());
        for (i, h) in d.hyps.iter().enumerate() {
            if let Some(c) = weigh(h, &d.poses[i * n..(i + 1) * n], i, &mut buf) {
                cells.push(c);
            }
        }
        // Tempering: when the best cell's χ² exceeds its degrees of freedom, the noise
        // model is too narrow for these views; every noise width is inflated by √τ.
        let best_chi2 = cells.iter().map(|c| c.chi2).fold(f64::INFINITY, f64::min);
        let dof = m.saturating_sub(k);
        let tau = if fp.temper {
            temper_factor(best_chi2, dof)
        } else {
            1.0
        };
        if tau > 1.0 {
            cells.iter_mut().for_each(|c| c.temper(tau));
        }
        // Refinement on the masses: the heaviest cells split into sub-cells, each
        // re-chained at its centre (a sub-cell whose chain does not exist has no mass).
        let f = fp.mass_refine_factor.max(2);
        let nh = d.hyps.len();
        let mut sub: Vec<Pose> = Vec::with_capacity(n);
        // The sub-cells' poses, n per sub-cell, in the order `at` − nh.
        let mut extra: Vec<Pose> = Vec::new();
        for _ in 0..fp.mass_refine_levels {
            if fp.mass_refine_top == 0 || cells.is_empty() {
                break;
            }
            cells.sort_by(|a, b| b.lm.total_cmp(&a.lm));
            let top = fp.mass_refine_top.min(cells.len());
            let split: Vec<LCell> = cells.drain(..top).collect();
            for c in &split {
                let w = c.width / f as f64;
                for j in 0..f {
                    let u = c.u - 0.5 * c.width + (j as f64 + 0.5) * w;
                    if !chain(meas, u, c.branch, &geo, &mut sub) {
                        continue;
                    }
                    let h = Hyp {
                        u,
                        width: w,
                        branch: c.branch,
                        fit: fit_c(&sub, meas, &geo, 1.0),
                        lprior: 0.0,
                    };
                    let start = extra.len();
                    extra.extend_from_slice(&sub);
                    match weigh(&h, &extra[start..], nh + start / n, &mut buf) {
                        Some(mut cell) => {
                            if tau > 1.0 {
                                cell.temper(tau);
                            }
                            cells.push(cell)
                        }
                        None => extra.truncate(start),
                    }
                }
            }
        }
        if cells.is_empty() {
            return Err(QmapError::Degenerate(
                "no cell of the chain has a finite mass".into(),
            ));
        }
        let best = cells.iter().map(|c| c.lm).fold(f64::NEG_INFINITY, f64::max);
        let mut w = [0.0; NUM_STATES];
        let mut cams = vec![[0.0; NUM_STATES]; n];
        let cs = fp.c_samples.max(1);
        let mut count = 0;
        for cell in &cells {
            let wt = (cell.lm - best).exp();
            if !(wt > 1e-12) {
                continue;
            }
            count += 1;
            let poses = if cell.at < nh {
                &d.poses[cell.at * n..(cell.at + 1) * n]
            } else {
                &extra[(cell.at - nh) * n..(cell.at - nh + 1) * n]
            };
            for (q, cam) in poses.iter().zip(cams.iter_mut()) {
                cam[classify_frame(q.p[0], q.p[1]).index()] += wt;
            }
            let (c, [l11, l21, l22]) = (cell.c, cell.chol);
            let per = wt / cs as f64;
            for _ in 0..cs {
                let z1: f64 = rng.sample(StandardNormal);
                let z2: f64 = rng.sample(StandardNormal);
                let p = [c[0] + l11 * z1, c[1] + l21 * z1 + l22 * z2];
                w[classify_frame(p[0], p[1]).index()] += per;
            }
        }
        let mut e = Estimate::from_weights(&w, &cams, count, "cell")?;
        e.fit = Some(super::Fit {
            chi2: best_chi2,
            dof,
            temper: tau,
        });
        Ok(e)
    }
}

#[cfg(test)]
mod tests {
    use super::super::{EstimatorParams, Method, Noise, simulate_views};
    use super::*;
    use rand::SeedableRng;

    /// Every cell's slice after [`Slicer::slice`]: the predicted decrease −gᵀη of |r|²
    /// of the last linearisation's step, for `iterations` Gauss–Newton steps.
    fn predicted_decreases(core: &Core, iterations: usize) -> Vec<f64> {
        let d = &core.draws[0];
        let n = d.meas.len();
        let geo = core.geo();
        let (sa, sh) = (core.sig_az(), core.sig_hd());
        let alen = d.alpha_len(geo.min_gamma);
        let mut sl = Slicer::new(n, &[], &[]);
        let mut x = vec![0.0; 3 * n + 2];
        let mut buf = Vec::new();
        let mut out = Vec::new();
        for (i, h) in d.hyps.iter().enumerate() {
            let poses = &d.poses[i * n..(i + 1) * n];
            if sl
                .cell_tangent(&mut x, poses, h, &d.meas, &geo, alen, &mut buf)
                .is_none()
            {
                continue;
            }
            if sl.slice(&x, &d.meas, sa, sh, 0.01, iterations).is_some() {
                let gde: f64 = sl.g.iter().zip(&sl.eta).map(|(a, b)| a * b).sum();
                out.push(-gde);
            }
        }
        out
    }

    #[test]
    fn the_temper_factor_is_the_birge_ratio_at_least_one() {
        assert_eq!(temper_factor(5.0, 0), 1.0);
        assert_eq!(temper_factor(2.0, 4), 1.0);
        assert_eq!(temper_factor(12.0, 4), 3.0);
        assert_eq!(temper_factor(f64::INFINITY, 4), 1.0);
        assert_eq!(temper_factor(f64::NAN, 4), 1.0);
    }

    /// Tempering by τ is the Gaussian cell with every variance times τ: χ² over τ, the
    /// C factor times √τ, and the log mass moved by χ²(1 − 1/τ)/2 (the determinants'
    /// change is the same for every cell and cancels in the normalisation).
    #[test]
    fn tempering_a_cell_inflates_its_noise() {
        let mut c = LCell {
            lm: -3.0,
            chi2: 8.0,
            c: [0.1, 0.2],
            chol: [0.2, 0.05, 0.1],
            u: 0.5,
            width: 0.1,
            branch: 0,
            at: 0,
        };
        c.temper(4.0);
        assert!((c.chi2 - 2.0).abs() < 1e-12);
        assert!((c.lm - (-3.0 + 3.0)).abs() < 1e-12);
        for (v, w) in c.chol.iter().zip([0.4, 0.1, 0.2]) {
            assert!((v - w).abs() < 1e-12);
        }
        // two cells keep the mass ratio of the tempered Gaussians: exp(-(χ²₁ − χ²₂)/(2τ))
        let mut d = LCell {
            lm: -3.0,
            chi2: 2.0,
            ..c
        };
        let mut e = LCell {
            lm: -6.0,
            chi2: 8.0,
            ..c
        };
        d.temper(2.0);
        e.temper(2.0);
        // before: Δlm = −3 = −(8 − 2)/2; after: −(8 − 2)/4 = −1.5
        assert!(((e.lm - d.lm) + 1.5).abs() < 1e-12);
    }

    #[test]
    fn slice_iterations_reach_the_slice_mode() {
        // narrow geometry: three views 1 m apart, landmarks 3–5 m ahead, large heading
        // noise (the chain of measured values lies far from the slice's mode)
        let (a, b, c) = ([4.0, 0.3], [5.0, 1.2], [3.5, -0.8]);
        let poses = [[0.0, 0.0, 0.1], [0.9, 0.3, 0.0], [1.8, 0.1, -0.1]];
        let noise = Noise::from_deg(1.5, 8.0);
        let (mut worst0, mut worst) = (0.0f64, 0.0f64);
        let mut cells = 0;
        for seed in 0..6 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let views = simulate_views(a, b, c, &poses, noise, &mut rng).unwrap();
            let mut core = Core::new(Method::Fast, noise, EstimatorParams::default(), seed, 1.0);
            if views.iter().any(|v| core.add_view(*v).is_err()) {
                continue;
            }
            let p0 = predicted_decreases(&core, 0);
            let p = predicted_decreases(&core, 50);
            cells += p.len();
            worst0 = p0.iter().copied().fold(worst0, f64::max);
            // a converged slice: the last step predicts (almost) no further decrease
            let unconverged = p.iter().filter(|&&v| v > 0.01).count();
            assert!(unconverged * 5 <= p.len(), "{unconverged} of {}", p.len());
            worst = p.iter().copied().fold(worst, f64::max);
        }
        assert!(cells > 50, "{cells}");
        // at the chain points themselves the slice is far from its mode (hundreds of χ²
        // units to gain)
        assert!(worst0 > 100.0, "{worst0}");
        assert!(worst < 0.1 * worst0, "{worst} vs {worst0}");
    }

    #[test]
    fn difference_tangent_matches_the_intersection_tangent_on_exact_steps() {
        let (a, b, c) = ([0.0, 0.0], [2.0, 0.0], [0.7, 0.5]);
        let poses = [[1.0, -3.0, 1.5], [3.0, -2.0, 2.0], [4.0, 1.0, 3.0]];
        let noise = Noise::from_deg(1.0, 2.0);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let views = simulate_views(a, b, c, &poses, noise, &mut rng).unwrap();
        let mut core = Core::new(Method::Fast, noise, EstimatorParams::default(), 1, 1.0);
        for v in &views {
            core.add_view(*v).unwrap();
        }
        let d = &core.draws[0];
        let n = d.meas.len();
        let geo = core.geo();
        let alen = d.alpha_len(geo.min_gamma);
        let mut sl = Slicer::new(n, &[], &[]);
        let mut x = vec![0.0; 3 * n + 2];
        let mut buf = Vec::new();
        let mut checked = 0;
        for (i, h) in d.hyps.iter().enumerate() {
            let poses = &d.poses[i * n..(i + 1) * n];
            if poses.iter().any(|q| q.pen != 0.0) || h.fit.ray {
                continue;
            }
            if sl
                .tangent(&mut x, poses, &h.fit, &d.meas, h.u, geo.min_gamma)
                .is_none()
            {
                continue;
            }
            let t = sl.t.clone();
            if sl
                .difference_tangent(&d.meas, h.u, h.width, h.branch, &geo, alen, &mut buf)
                .is_none()
            {
                continue;
            }
            let norm = t.iter().map(|v| v * v).sum::<f64>().sqrt();
            let err = t
                .iter()
                .zip(&sl.t)
                .map(|(p, q)| (p - q).powi(2))
                .sum::<f64>()
                .sqrt();
            // C's analytic tangent is that of the last reweighting step only
            let err_poses = t[..3 * n]
                .iter()
                .zip(&sl.t[..3 * n])
                .map(|(p, q)| (p - q).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(
                err_poses < 1e-3 * norm.max(1.0),
                "{err_poses} vs |t| {norm}"
            );
            assert!(err.is_finite());
            checked += 1;
        }
        assert!(checked > 10, "{checked}");
    }
}
