//! The seed-tree sampler of the full method ([`super::FullSampler::SeedTree`]).

// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::locus::*;
use super::{Core, Estimate, View, wrap_angle};
use crate::edc::{NUM_STATES, classify_frame};
use crate::error::QmapError;
use rand::RngExt;
use rand::rngs::ChaCha8Rng;
use rand_distr::StandardNormal;

/// One survivor of the seed-tree sampler: a sampled camera path and its C fit.
#[derive(Clone, Debug)]
pub(super) struct TreeHyp {
    pub(super) poses: Vec<Pose>,
    /// Σ of the heading log-likelihoods along the path.
    pub(super) lw_motion: f64,
    /// Triangulated C and the log-likelihood of the C bearings.
    pub(super) fit: CFit,
}

impl TreeHyp {
    pub(super) fn lw(&self) -> f64 {
        self.lw_motion + self.fit.logl
    }
}

impl Core {
    /// Seed-tree sampler: add one view to the survivors (see [`FullSampler::SeedTree`]).
    /// O(survivors · samples_per_view · n) for the n-th view.
    pub(super) fn extend_tree(
        &self,
        v: &View,
        prev_heading: Option<f64>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<TreeHyp>, QmapError> {
        let tp = self.params.full.tree;
        let mut geo = self.geo();
        geo.pos_r = 0.0;
        geo.c_laplace = false;
        let (sa, sh) = (self.sig_az(), self.sig_hd());
        let inv2s2 = 0.5 / (sa * sa);
        let gate_c = tp.gate_sigmas * sa;
        let gate_h = tp.gate_sigmas * sh;
        // New camera poses on this view's locus: A/B azimuths perturbed, α uniform.
        let mut fresh = Vec::with_capacity(tp.samples_per_view);
        for _ in 0..tp.samples_per_view {
            let m = Meas {
                a: v.a + sa * rng.sample::<f64, _>(StandardNormal),
                b: v.b + sa * rng.sample::<f64, _>(StandardNormal),
                c: v.c,
                psi: f64::NAN,
            };
            let u: f64 = rng.random();
            if let Some(p) = first_pose(&m, u, geo.min_gamma) {
                fresh.push(p);
            }
        }
        let n = self.views.len() + 1;
        let meas = self.tree_meas(v);
        let mut out: Vec<TreeHyp> = Vec::new();
        let consistent = |poses: &[Pose], fit: &CFit| {
            fit.ray
                || poses.iter().zip(&meas).all(|(q, m)| {
                    let e = (fit.c[1] - q.p[1]).atan2(fit.c[0] - q.p[0]) - (q.th + m.c);
                    wrap_angle(e).abs() <= gate_c
                })
        };
        if n == 1 {
            for p in fresh {
                let fit = fit_c(&[p], &meas, &geo, inv2s2);
                out.push(TreeHyp {
                    poses: vec![p],
                    lw_motion: 0.0,
                    fit,
                });
            }
        } else {
            let psi = prev_heading.unwrap_or(f64::NAN);
            let mut row: Vec<Pose> = Vec::with_capacity(n);
            for h in &self.tree {
                let last = h.poses[n - 2];
                for p in &fresh {
                    let dir = (p.p[1] - last.p[1]).atan2(p.p[0] - last.p[0]);
                    let e = wrap_angle(dir - last.th - psi);
                    if !(e.abs() <= gate_h) {
                        continue;
                    }
                    row.clear();
                    row.extend_from_slice(&h.poses);
                    row.push(*p);
                    let fit = fit_c(&row, &meas, &geo, inv2s2);
                    if !consistent(&row, &fit) {
                        continue;
                    }
                    out.push(TreeHyp {
                        poses: row.clone(),
                        lw_motion: h.lw_motion - 0.5 * e * e / (sh * sh),
                        fit,
                    });
                }
            }
        }
        if out.is_empty() {
            return Err(QmapError::Degenerate(format!(
                "seed tree: no sampled camera path passes the consistency tests of views 0..={}",
                n - 1
            )));
        }
        if out.len() > tp.max_survivors {
            out.sort_by(|x, y| y.lw().total_cmp(&x.lw()));
            out.truncate(tp.max_survivors);
        }
        Ok(out)
    }

    /// The seed tree's measurements of the views so far and `v`: azimuths only (its
    /// headings enter through the motion gate, not the C fit).
    pub(super) fn tree_meas(&self, v: &View) -> Vec<Meas> {
        self.views
            .iter()
            .chain(std::iter::once(v))
            .map(|w| Meas {
                a: w.a,
                b: w.b,
                c: w.c,
                psi: f64::NAN,
            })
            .collect()
    }

    /// Seed-tree sampler: survivors' weights summed per state of their triangulated C
    /// (spread along the first ray when C is only known to lie on it). O(survivors · n).
    pub(super) fn tree_estimate(&self, tree: &[TreeHyp], v: &View) -> Result<Estimate, QmapError> {
        let n = self.views.len() + 1;
        let mut geo = self.geo();
        geo.pos_r = 0.0;
        let sa = self.sig_az();
        let inv2s2 = 0.5 / (sa * sa);
        let meas = self.tree_meas(v);
        let best = tree
            .iter()
            .map(TreeHyp::lw)
            .fold(f64::NEG_INFINITY, f64::max);
        let mut w = [0.0; NUM_STATES];
        let mut cams = vec![[0.0; NUM_STATES]; n];
        for h in tree {
            let wt = (h.lw() - best).exp();
            if !(wt > 0.0) {
                continue;
            }
            for (k, q) in h.poses.iter().enumerate() {
                cams[k][classify_frame(q.p[0], q.p[1]).index()] += wt;
            }
            if h.fit.ray {
                let mut pts: Vec<([f64; 2], f64)> = Vec::with_capacity(geo.ray_samples);
                ray_points(&h.poses, &meas, &geo, inv2s2, |c, lw| pts.push((c, lw)));
                let mut lse = LogSumExp::new();
                pts.iter().for_each(|p| lse.add(p.1));
                let tot = lse.value();
                for (c, lw) in pts {
                    w[classify_frame(c[0], c[1]).index()] += wt * (lw - tot).exp();
                }
            } else {
                w[classify_frame(h.fit.c[0], h.fit.c[1]).index()] += wt;
            }
        }
        Estimate::from_weights(&w, &cams, tree.len(), "survivor")
    }
}
