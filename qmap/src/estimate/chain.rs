//! The α-quadrature chain of the full and fast methods: hypotheses (cells of the first
//! locus with a branch label), their extension by one view, refinement and pruning, and
//! the estimates read off them.

// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::locus::*;
use super::params::ChainParams;
use super::{Core, Estimate, Method, View};
use crate::edc::{NUM_STATES, classify_frame};
use crate::error::QmapError;
use rand::RngExt;
use rand::rngs::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::f64::consts::PI;

/// Grid refinement factor of the fallback replay when every hypothesis died.
pub(super) const REBUILD_FACTOR: usize = 8;

/// One hypothesis: a cell of the first locus' α axis with a branch label.
#[derive(Clone, Copy, Debug)]
pub(super) struct Hyp {
    pub(super) u: f64,
    pub(super) width: f64,
    pub(super) branch: u64,
    pub(super) fit: CFit,
    /// Σ of the poses' log area Jacobians (0 when the area prior is off).
    pub(super) lprior: f64,
}

impl Hyp {
    /// Log posterior density at this cell (likelihood × prior Jacobian).
    pub(super) fn lpost(&self) -> f64 {
        self.fit.logl + self.lprior
    }
}

/// One chain of (possibly perturbed) measurements and its hypotheses.
#[derive(Clone, Debug)]
pub(super) struct Draw {
    pub(super) meas: Vec<Meas>,
    pub(super) hyps: Vec<Hyp>,
    /// Poses of every hypothesis, `hyps.len() × meas.len()`, row-major.
    pub(super) poses: Vec<Pose>,
    /// Log weight of the draw itself (heading-tolerance fallback of the fast method).
    pub(super) lw: f64,
}

impl Draw {
    /// Length of the α interval of the first view.
    pub(super) fn alpha_len(&self, min_gamma: f64) -> f64 {
        PI - gamma_of(&self.meas[0], min_gamma).abs()
    }

    pub(super) fn log_mass(&self, h: &Hyp, min_gamma: f64) -> f64 {
        self.lw + h.lpost() + (h.width * self.alpha_len(min_gamma)).ln()
    }
}

/// Re-chain one hypothesis from the first view; writes `meas.len()` poses to `out`.
pub(super) fn chain(meas: &[Meas], u: f64, branch: u64, geo: &Geo, out: &mut Vec<Pose>) -> bool {
    out.clear();
    let min_gamma = geo.min_gamma;
    let Some(mut pose) = first_pose(&meas[0], u, min_gamma) else {
        return false;
    };
    out.push(pose);
    let mut buf = [pose; 2];
    for i in 1..meas.len() {
        let n = next_poses(
            &pose,
            meas[i - 1].psi,
            &meas[i],
            min_gamma,
            geo.soft,
            &mut buf,
        );
        let k = ((branch >> (i - 1)) & 1) as usize;
        if k >= n {
            return false;
        }
        pose = buf[k];
        out.push(pose);
    }
    true
}

pub(super) struct ChainCfg {
    pub(super) params: ChainParams,
    pub(super) inv2s2: f64,
}

/// Subdivide the most likely cells and prune (from the third view on).
pub(super) fn refine_and_prune(d: &mut Draw, cfg: &ChainCfg, geo: &Geo) {
    let n = d.meas.len();
    let p = &cfg.params;
    let mut buf = Vec::with_capacity(n);
    if n >= 3 && p.refine_factor > 1 {
        for _ in 0..p.refine_levels {
            let mut order: Vec<usize> = (0..d.hyps.len()).collect();
            order.sort_by(|&i, &j| {
                d.hyps[j]
                    .lpost()
                    .total_cmp(&d.hyps[i].lpost())
                    .then(i.cmp(&j))
            });
            let chosen: Vec<usize> = order.into_iter().take(p.refine_top).collect();
            if chosen.is_empty() {
                break;
            }
            let mut split = vec![false; d.hyps.len()];
            chosen.iter().for_each(|&i| split[i] = true);
            let mut hyps = Vec::with_capacity(d.hyps.len() + chosen.len() * p.refine_factor);
            let mut poses = Vec::with_capacity(hyps.capacity() * n);
            for (i, h) in d.hyps.iter().enumerate() {
                if !split[i] {
                    hyps.push(*h);
                    poses.extend_from_slice(&d.poses[i * n..(i + 1) * n]);
                    continue;
                }
                let w = h.width / p.refine_factor as f64;
                for j in 0..p.refine_factor {
                    let u = h.u - 0.5 * h.width + (j as f64 + 0.5) * w;
                    if chain(&d.meas, u, h.branch, geo, &mut buf) {
                        let fit = fit_c(&buf, &d.meas, geo, cfg.inv2s2);
                        hyps.push(Hyp {
                            u,
                            width: w,
                            branch: h.branch,
                            fit,
                            lprior: geo.lprior(&buf),
                        });
                        poses.extend_from_slice(&buf);
                    }
                }
            }
            d.hyps = hyps;
            d.poses = poses;
        }
    }
    // prune
    let keep: Vec<usize> = if n >= 3 {
        let best = d
            .hyps
            .iter()
            .map(|h| h.lpost())
            .fold(f64::NEG_INFINITY, f64::max);
        let mut keep: Vec<usize> = (0..d.hyps.len())
            .filter(|&i| {
                let l = d.hyps[i].lpost();
                l.is_finite() && l >= best - p.prune_log_drop
            })
            .collect();
        if keep.len() > p.max_hypotheses {
            let lm: Vec<f64> = keep
                .iter()
                .map(|&i| d.log_mass(&d.hyps[i], geo.min_gamma))
                .collect();
            let mut idx: Vec<usize> = (0..keep.len()).collect();
            idx.sort_by(|&i, &j| lm[j].total_cmp(&lm[i]).then(i.cmp(&j)));
            idx.truncate(p.max_hypotheses);
            idx.sort_unstable();
            keep = idx.into_iter().map(|i| keep[i]).collect();
        }
        keep
    } else {
        // Before the third view the C bearings barely constrain the poses: drop only
        // chains whose rays meet behind a camera, and thin evenly if over the cap.
        let keep: Vec<usize> = (0..d.hyps.len())
            .filter(|&i| {
                let f = &d.hyps[i].fit;
                f.ray || f.logl >= -p.prune_log_drop
            })
            .collect();
        if keep.len() > p.max_hypotheses {
            let step = keep.len() as f64 / p.max_hypotheses as f64;
            (0..p.max_hypotheses)
                .map(|k| keep[((k as f64 + 0.5) * step) as usize])
                .collect()
        } else {
            keep
        }
    };
    if keep.len() != d.hyps.len() {
        let hyps: Vec<Hyp> = keep.iter().map(|&i| d.hyps[i]).collect();
        let mut poses = Vec::with_capacity(hyps.len() * n);
        for &i in &keep {
            poses.extend_from_slice(&d.poses[i * n..(i + 1) * n]);
        }
        d.hyps = hyps;
        d.poses = poses;
    }
}

/// Add one view (measurements `m`, the previous view's heading already in `meas`).
pub(super) fn extend_draw(d: &mut Draw, m: Meas, cfg: &ChainCfg, geo: &Geo, offset: f64) {
    let n0 = d.meas.len();
    d.meas.push(m);
    let n = n0 + 1;
    let mut hyps = Vec::new();
    let mut poses = Vec::new();
    if n0 == 0 {
        let g = cfg.params.first_samples;
        let w = 1.0 / g as f64;
        for j in 0..g {
            let u = (j as f64 + offset) * w;
            if let Some(p) = first_pose(&m, u, geo.min_gamma) {
                let fit = fit_c(&[p], &d.meas, geo, cfg.inv2s2);
                hyps.push(Hyp {
                    u,
                    width: w,
                    branch: 0,
                    fit,
                    lprior: geo.lprior(&[p]),
                });
                poses.push(p);
            }
        }
    } else {
        let psi = d.meas[n0 - 1].psi;
        let mut buf = [Pose {
            p: [0.0; 2],
            th: 0.0,
            lj: 0.0,
            pen: 0.0,
        }; 2];
        let mut row: Vec<Pose> = Vec::with_capacity(n);
        for (i, h) in d.hyps.iter().enumerate() {
            let prev = &d.poses[i * n0..(i + 1) * n0];
            let k = next_poses(&prev[n0 - 1], psi, &m, geo.min_gamma, geo.soft, &mut buf);
            for (r, np) in buf.iter().take(k).enumerate() {
                row.clear();
                row.extend_from_slice(prev);
                row.push(*np);
                let fit = fit_c(&row, &d.meas, geo, cfg.inv2s2);
                hyps.push(Hyp {
                    u: h.u,
                    width: h.width,
                    branch: h.branch | ((r as u64) << (n0 - 1)),
                    fit,
                    lprior: geo.lprior(&row),
                });
                poses.extend_from_slice(&row);
            }
        }
    }
    d.hyps = hyps;
    d.poses = poses;
    refine_and_prune(d, cfg, geo);
}

impl Core {
    pub(super) fn extend_chains(
        &self,
        v: &View,
        prev_heading: Option<f64>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<Draw>, QmapError> {
        let geo = self.geo();
        let (sa, sh) = (self.sig_az(), self.sig_hd());
        let (cfg, ndraws, perturb) = match self.method {
            Method::Full => (
                ChainCfg {
                    params: self.params.full.chain,
                    inv2s2: 0.5 / (sa * sa),
                },
                self.params.full.draws,
                true,
            ),
            _ => {
                let s = self.params.fast.sigma_scale * sa.hypot(sh);
                (
                    ChainCfg {
                        params: self.params.fast.chain,
                        inv2s2: 0.5 / (s * s),
                    },
                    1,
                    false,
                )
            }
        };
        let mut draws = if self.draws.is_empty() {
            vec![
                Draw {
                    meas: Vec::new(),
                    hyps: Vec::new(),
                    poses: Vec::new(),
                    lw: 0.0,
                };
                ndraws
            ]
        } else {
            self.draws.clone()
        };
        let mut total = 0;
        for d in draws.iter_mut() {
            let mut nz = || -> f64 {
                if perturb {
                    rng.sample::<f64, _>(StandardNormal)
                } else {
                    0.0
                }
            };
            if let Some(h) = prev_heading {
                let n0 = d.meas.len();
                d.meas[n0 - 1].psi = h + sh * nz();
            }
            let m = Meas {
                a: v.a + sa * nz(),
                b: v.b + sa * nz(),
                c: v.c,
                psi: f64::NAN,
            };
            let offset = if perturb { rng.random::<f64>() } else { 0.5 };
            if d.meas.is_empty() || !d.hyps.is_empty() {
                extend_draw(d, m, &cfg, &geo, offset);
            } else {
                d.meas.push(m);
            }
            total += d.hyps.len();
        }
        if total < cfg.params.rebuild_below {
            // (Almost) every hypothesis died (a chain that exists only in a window of α narrower
            // than the grid): replay all views on a grid `REBUILD_FACTOR` times finer.
            let mut fine = cfg.params;
            fine.first_samples = fine.first_samples.saturating_mul(REBUILD_FACTOR);
            fine.max_hypotheses = fine.max_hypotheses.saturating_mul(REBUILD_FACTOR);
            let fine_cfg = ChainCfg {
                params: fine,
                inv2s2: cfg.inv2s2,
            };
            total = 0;
            for d in draws.iter_mut() {
                let meas = std::mem::take(&mut d.meas);
                *d = Draw {
                    meas: Vec::new(),
                    hyps: Vec::new(),
                    poses: Vec::new(),
                    lw: d.lw,
                };
                for m in meas {
                    let offset = if perturb { rng.random::<f64>() } else { 0.5 };
                    if d.meas.is_empty() || !d.hyps.is_empty() {
                        extend_draw(d, m, &fine_cfg, &geo, offset);
                    } else {
                        d.meas.push(m);
                    }
                }
                total += d.hyps.len();
            }
        }
        if total == 0
            && !perturb
            && let Some(h) = prev_heading
        {
            // Heading tolerance test of the fast method: the ray at the measured heading
            // meets no locus; retry the last move at ψ ± k·σψ (k = 1, 2, 3), each retry
            // weighted by its Gaussian prior exp(−k²/2).
            let m = Meas {
                a: v.a,
                b: v.b,
                c: v.c,
                psi: f64::NAN,
            };
            let mut retry = Vec::new();
            for k in [-1.0, 1.0, -2.0, 2.0, -3.0, 3.0] {
                for base in &self.draws {
                    let mut d = base.clone();
                    let n0 = d.meas.len();
                    d.meas[n0 - 1].psi = h + k * sh;
                    d.lw += -0.5 * k * k;
                    if !d.hyps.is_empty() {
                        extend_draw(&mut d, m, &cfg, &geo, 0.5);
                    }
                    total += d.hyps.len();
                    if !d.hyps.is_empty() {
                        retry.push(d);
                    }
                }
            }
            if total > 0 {
                draws = retry;
            }
        }
        if total == 0 {
            return Err(QmapError::Degenerate(format!(
                "no camera path is consistent with views 0..={}",
                self.views.len()
            )));
        }
        Ok(draws)
    }

    /// The full method's estimate with [`FullParams::scene_box`] and/or
    /// [`FullParams::c_importance`]: every hypothesis' C samples are weighted by the prior
    /// in use (the scene prior of C and the cameras in place of the heavy-tailed position
    /// prior, or the heavy-tailed prior of C) and, with `c_importance`, by the exact
    /// C-bearing likelihood over the proposal density, so the C integral
    /// ∫ L(C)·p(C | poses) dC is an importance-sampling estimate rather than the peak
    /// likelihood (or its Laplace approximation) at the least-squares C.
    /// O(H·c_samples·(n + scene_angles·n)) for H hypotheses.
    pub(super) fn weighted_estimate(
        &self,
        draws: &[Draw],
        n: usize,
        scene: Option<[f64; 2]>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Estimate, QmapError> {
        let geo = self.geo();
        let sa = self.sig_az();
        let inv2s2 = 0.5 / (sa * sa);
        let cs = self.params.full.c_samples.max(1);
        let is = self.params.full.c_importance;
        let rot = scene_rotations(self.params.full.scene_angles);
        let gmin = geo.min_gamma;
        let gmax = draws
            .iter()
            .flat_map(|d| d.hyps.iter().map(move |h| d.log_mass(h, gmin)))
            .fold(f64::NEG_INFINITY, f64::max);
        // (log weight, state of C, draw, hypothesis)
        let mut items: Vec<(f64, usize, usize, usize)> = Vec::new();
        let mut pts: Vec<[f64; 2]> = Vec::with_capacity(n + 1);
        let ln_disc = (PI * geo.c_prior_radius * geo.c_prior_radius).ln();
        let ln_ridge = ((2.0 * PI).sqrt() * sa).ln();
        for (di, d) in draws.iter().enumerate() {
            for (i, h) in d.hyps.iter().enumerate() {
                let lm = d.log_mass(h, gmin);
                // Hypotheses this far below the best cannot gain it back from the prior
                // ratio of any plausible configuration.
                if !(lm > gmax - SCENE_CUT) {
                    continue;
                }
                let poses = &d.poses[i * n..(i + 1) * n];
                let cam_lpos: f64 = poses.iter().map(|q| geo.lpos(q.p)).sum();
                // log prior of C (and, for the scene prior, of the whole configuration
                // in place of the cameras' heavy-tailed prior)
                let mut lprior_c = |c: [f64; 2]| match scene {
                    Some(wh) => {
                        pts.clear();
                        pts.extend(poses.iter().map(|q| q.p));
                        pts.push(c);
                        log_scene_prior(&pts, wh, &rot) - cam_lpos
                    }
                    None => geo.lpos(c),
                };
                let mut push = |lw: f64, c: [f64; 2]| {
                    if lw.is_finite() {
                        items.push((lw, classify_frame(c[0], c[1]).index(), di, i));
                    }
                };
                if h.fit.ray {
                    let mut cp: Vec<([f64; 2], f64)> = Vec::with_capacity(geo.ray_samples);
                    let lchord = ray_points(poses, &d.meas, &geo, inv2s2, |c, lw| cp.push((c, lw)));
                    if is {
                        // ∫ L p dC = √(2π)σ·∫ t·L_other(t)·p(C(t)) dt over the chord,
                        // points area-uniform on it
                        let b =
                            lm - h.fit.logl + ln_ridge + lchord + ln_disc - (cp.len() as f64).ln();
                        for (c, lw) in cp {
                            let lp = lprior_c(c);
                            push(b + lw + lp, c);
                        }
                    } else {
                        let mut lse = LogSumExp::new();
                        cp.iter().for_each(|p| lse.add(p.1));
                        let tot = lse.value();
                        // the chain's C prior here is uniform in the prior disc: divide it out
                        for (c, lw) in cp {
                            let lp = lprior_c(c);
                            push(lm + lw - tot + ln_disc + lp, c);
                        }
                    }
                } else {
                    let [l11, l21, l22] = h.fit.chol;
                    let kappa = if is { C_IS_INFLATE } else { 1.0 };
                    // proposal N(Ĉ, (κσ)²·M⁻¹): log density normaliser
                    let ln_q0 = -(2.0 * PI * (kappa * sa).powi(2) * l11 * l22).ln();
                    let b = if is {
                        lm - h.fit.logl - (cs as f64).ln()
                    } else {
                        lm - geo.lpos(h.fit.c) - (cs as f64).ln()
                    };
                    for _ in 0..cs {
                        let z1: f64 = rng.sample(StandardNormal);
                        let z2: f64 = rng.sample(StandardNormal);
                        let c = [
                            h.fit.c[0] + kappa * sa * l11 * z1,
                            h.fit.c[1] + kappa * sa * (l21 * z1 + l22 * z2),
                        ];
                        let lp = lprior_c(c);
                        if is {
                            let ll = -ray_ssr(c, poses, &d.meas) * inv2s2;
                            let lq = ln_q0 - 0.5 * (z1 * z1 + z2 * z2);
                            push(b + ll + lp - lq, c);
                        } else {
                            push(b + lp, c);
                        }
                    }
                }
            }
        }
        let best = items.iter().map(|x| x.0).fold(f64::NEG_INFINITY, f64::max);
        let mut w = [0.0; NUM_STATES];
        let mut cams = vec![[0.0; NUM_STATES]; n];
        let mut count = 0;
        for &(lw, s, di, i) in &items {
            let wt = (lw - best).exp();
            if !(wt > 0.0) {
                continue;
            }
            count += 1;
            w[s] += wt;
            for (kk, q) in draws[di].poses[i * n..(i + 1) * n].iter().enumerate() {
                cams[kk][classify_frame(q.p[0], q.p[1]).index()] += wt;
            }
        }
        Estimate::from_weights(&w, &cams, count, "hypothesis")
    }

    pub(super) fn chain_estimate(
        &self,
        draws: &[Draw],
        n: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Estimate, QmapError> {
        let geo = self.geo();
        let sa = self.sig_az();
        let (inv2s2, c_samples) = match self.method {
            Method::Full => (0.5 / (sa * sa), self.params.full.c_samples),
            _ => {
                let s = self.params.fast.sigma_scale * sa.hypot(self.sig_hd());
                (0.5 / (s * s), 0)
            }
        };
        let gmin = geo.min_gamma;
        let gmax = draws
            .iter()
            .flat_map(|d| d.hyps.iter().map(move |h| d.log_mass(h, gmin)))
            .fold(f64::NEG_INFINITY, f64::max);
        let mut w = [0.0; NUM_STATES];
        let mut cams = vec![[0.0; NUM_STATES]; n];
        let mut count = 0;
        for d in draws {
            for (i, h) in d.hyps.iter().enumerate() {
                let wt = (d.log_mass(h, gmin) - gmax).exp();
                if !(wt > 0.0) {
                    continue;
                }
                count += 1;
                let poses = &d.poses[i * n..(i + 1) * n];
                for (k, q) in poses.iter().enumerate() {
                    cams[k][classify_frame(q.p[0], q.p[1]).index()] += wt;
                }
                if h.fit.ray {
                    let mut pts: Vec<([f64; 2], f64)> = Vec::with_capacity(geo.ray_samples);
                    ray_points(poses, &d.meas, &geo, inv2s2, |c, lw| pts.push((c, lw)));
                    let mut lse = LogSumExp::new();
                    pts.iter().for_each(|p| lse.add(p.1));
                    let tot = lse.value();
                    for (c, lw) in pts {
                        w[classify_frame(c[0], c[1]).index()] += wt * (lw - tot).exp();
                    }
                } else if c_samples == 0 {
                    w[classify_frame(h.fit.c[0], h.fit.c[1]).index()] += wt;
                } else {
                    let [l11, l21, l22] = h.fit.chol;
                    let per = wt / c_samples as f64;
                    for _ in 0..c_samples {
                        let z1: f64 = rng.sample(StandardNormal);
                        let z2: f64 = rng.sample(StandardNormal);
                        let x = h.fit.c[0] + sa * l11 * z1;
                        let y = h.fit.c[1] + sa * (l21 * z1 + l22 * z2);
                        w[classify_frame(x, y).index()] += per;
                    }
                }
            }
        }
        Estimate::from_weights(&w, &cams, count, "hypothesis")
    }
}
