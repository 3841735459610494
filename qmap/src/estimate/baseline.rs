//! The Padgett-style baseline: each view alone, fused by product.

// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::locus::*;
use super::{Core, Estimate, View};
use crate::dist::Dist;
use crate::edc::{NUM_STATES, classify_frame};
use crate::error::QmapError;
use rand::RngExt;
use rand::rngs::ChaCha8Rng;
use rand_distr::StandardNormal;

impl Core {
    /// One view alone (baseline): (C distribution, camera distribution).
    pub(super) fn baseline_view(&self, v: &View, rng: &mut ChaCha8Rng) -> (Dist, Dist) {
        let geo = self.geo();
        let sa = self.sig_az();
        let mut w = [0.0; NUM_STATES];
        let mut cw = [0.0; NUM_STATES];
        for _ in 0..self.params.baseline.samples {
            let m = Meas {
                a: v.a + sa * rng.sample::<f64, _>(StandardNormal),
                b: v.b + sa * rng.sample::<f64, _>(StandardNormal),
                c: v.c + sa * rng.sample::<f64, _>(StandardNormal),
                psi: f64::NAN,
            };
            let u: f64 = rng.random();
            let Some(p) = first_pose(&m, u, geo.min_gamma) else {
                continue;
            };
            let dir = p.th + m.c;
            let d = [dir.cos(), dir.sin()];
            // C uniform in the prior disc: density ∝ t along the chord; the pose is
            // weighted by the chord's prior mass.
            let Some((t0, t1)) = prior_chord(p.p, d, geo.c_prior_radius) else {
                continue;
            };
            let mass = t1 * t1 - t0 * t0;
            let t = (t0 * t0 + rng.random::<f64>() * mass).sqrt();
            let c = [p.p[0] + t * d[0], p.p[1] + t * d[1]];
            if c[0].is_finite() && c[1].is_finite() && mass.is_finite() {
                w[classify_frame(c[0], c[1]).index()] += mass;
                cw[classify_frame(p.p[0], p.p[1]).index()] += mass;
            }
        }
        let floor = self.params.baseline.floor;
        let u = Dist::uniform();
        let d = Dist::from_weights(&w)
            .unwrap_or_else(|_| u.clone())
            .mix(&u, floor);
        let cd = Dist::from_weights(&cw).unwrap_or_else(|_| u.clone());
        (d, cd)
    }

    pub(super) fn baseline_estimate(&self, bv: &[(Dist, Dist)]) -> Result<Estimate, QmapError> {
        // Every per-view posterior P(s | zᵢ) already contains C's prior π(s) (uniform in the
        // prior disc). Independent views fuse as P(s | z₁..zₙ) ∝ π(s)·Πᵢ P(s | zᵢ)/π(s):
        // the product of per-view likelihoods times the prior once.
        let prior = self.c_prior;
        let mut w = prior;
        for (v, _) in bv {
            for (k, x) in w.iter_mut().enumerate() {
                *x = if prior[k] > 0.0 {
                    *x * v.probs()[k] / prior[k]
                } else {
                    0.0
                };
            }
            let tot: f64 = w.iter().sum();
            if !(tot > 0.0 && tot.is_finite()) {
                return Err(QmapError::Degenerate(
                    "baseline: the product of the per-view likelihoods is zero".into(),
                ));
            }
            w.iter_mut().for_each(|x| *x /= tot);
        }
        let d = Dist::from_weights(&w)?;
        Ok(Estimate {
            map_state: d.argmax(),
            distribution: d,
            camera_states: bv.iter().map(|(_, c)| c.clone()).collect(),
            hypotheses: bv.len() * self.params.baseline.samples,
            views_used: (0..bv.len()).collect(),
            widened: false,
            fallback: None,
            fit: None,
        })
    }
}
