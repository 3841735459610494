//! Expected ISC gain of a viewpoint.
//!
//! **Triplet record.** For every canonical triplet (a < b < c, read AB:C) the planner keeps
//! the camera positions from which all three landmarks were seen together (the views the
//! single-triplet estimator has), and the triplet's present ISC from the qualitative map
//! (when the host supplies it).
//!
//! **View-geometry model of the estimator.** The single-triplet estimator triangulates the
//! three landmarks from bearing views linked by the motion (DESIGN.md); its certainty grows
//! with the number of views and their parallax. The planner predicts it with a metric
//! surrogate: each landmark's position gets the bearing-only Fisher information of the
//! views, `Λ = Λ_prior + Σᵥ nᵥnᵥᵀ / (σφ² rᵥ²)` (nᵥ ⟂ the ray, rᵥ its length), with the
//! covariance inflated by `few_view_inflation` while fewer than three views exist (the
//! estimator needs three to fix the scale-free geometry). The state distribution is the
//! histogram of EDC states of `inner_samples` draws of (A, B, C) from those Gaussians, and
//! the surrogate ISC is 1 − H/ln 20 of it.
//!
//! **Expected posterior.** The landmark means themselves are uncertain: the expectation is
//! taken over `outer_samples` draws of (A, B, C) from the metric belief (not only at its
//! mean); for each draw the views (past + the candidate's) give the posterior surrogate
//! ISC. The residual uncertainty 1 − ISC that the surrogate predicts the view removes is
//! applied to the map's present ISC: `post = 1 − (1 − present)·(1 − s_post)/(1 − s_pre)`,
//! gain = post − present (≥ 0).
//!
//! **Composition.** One step of the decay model (α = 0.5) over unordered triplets: an
//! unseen triplet {x, y, z} receives from every fourth landmark w and every choice of the
//! shared landmark b ∈ {x, y, z} (sources {a, b, w} and {b, w, d}, {a, d} = the other two)
//! the level `(1 − α²)·(ISC₁ + ISC₂)/2`, and keeps the best. The composed gain of a
//! candidate is the increase of these levels (over unseen triplets) that its predicted
//! posteriors cause.
//!
//! Cost per candidate: O(T_v·S_o·S_i) classifications for T_v triplets in view, plus
//! O(T_v·n) for composition; candidates are scored in parallel (rayon).

use crate::belief::Belief;
use crate::error::PlannerError;
use crate::geom::dist;
use qmap::dist::max_entropy;
use qmap::edc::NUM_STATES;
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Canonical triplet id `[a, b, c]` with a < b < c (AB:C).
pub type TripletKey = [u32; 3];

/// Sort three ids into a canonical key (`None` if two are equal).
pub fn canonical(a: u32, b: u32, c: u32) -> Option<TripletKey> {
    let mut k = [a, b, c];
    k.sort_unstable();
    (k[0] != k[1] && k[1] != k[2]).then_some(k)
}

/// What the planner knows about one triplet.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TripletRecord {
    /// Camera positions of the views that saw all three landmarks.
    pub views: Vec<[f64; 2]>,
    /// Present ISC from the qualitative map (host-supplied), if any.
    pub isc: Option<f64>,
}

/// The planner's triplet bookkeeping (deterministic order).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TripletMap {
    /// Records by canonical key.
    pub records: BTreeMap<TripletKey, TripletRecord>,
    /// Minimum spacing between two recorded views of a triplet (m).
    pub min_view_spacing: f64,
}

impl TripletMap {
    /// An empty map recording views at least `min_view_spacing` apart.
    pub fn new(min_view_spacing: f64) -> Self {
        TripletMap {
            records: BTreeMap::new(),
            min_view_spacing,
        }
    }

    /// Record a view from `position` of every triplet among `seen` (landmark ids). Views
    /// closer than the spacing to the last recorded one are skipped. O(s³).
    pub fn record_view(&mut self, position: [f64; 2], seen: &[u32]) {
        let mut ids: Vec<u32> = seen.to_vec();
        ids.sort_unstable();
        ids.dedup();
        for i in 0..ids.len() {
            for j in i + 1..ids.len() {
                for k in j + 1..ids.len() {
                    let r = self.records.entry([ids[i], ids[j], ids[k]]).or_default();
                    if r.views
                        .last()
                        .is_none_or(|v| dist(*v, position) >= self.min_view_spacing)
                    {
                        r.views.push(position);
                    }
                }
            }
        }
    }

    /// Set the present ISC of a triplet (from the host's qualitative map). Any order of the
    /// three ids is accepted.
    pub fn set_isc(&mut self, id: [u32; 3], isc: f64) -> Result<(), PlannerError> {
        if !(isc.is_finite() && (0.0..=1.0 + 1e-9).contains(&isc)) {
            return Err(PlannerError::invalid(
                format!("isc of {id:?}"),
                "must be in [0, 1]",
            ));
        }
        let key = canonical(id[0], id[1], id[2]).ok_or_else(|| {
            PlannerError::invalid(format!("triplet {id:?}"), "two equal landmarks")
        })?;
        self.records.entry(key).or_default().isc = Some(isc.min(1.0));
        Ok(())
    }

    /// Present ISC of a triplet (0 when unknown).
    pub fn isc(&self, key: &TripletKey) -> f64 {
        self.records.get(key).and_then(|r| r.isc).unwrap_or(0.0)
    }
}

/// Parameters of the gain model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GainParams {
    /// Bearing noise σφ of the camera (rad).
    pub azimuth_sigma: f64,
    /// Prior standard deviation of a landmark in the surrogate (m).
    pub prior_sigma: f64,
    /// Covariance inflation while a triplet has fewer than three views (1 and 2 views).
    pub few_view_inflation: [f64; 2],
    /// Draws of landmark positions from the belief (outer expectation).
    pub outer_samples: usize,
    /// Draws per outer sample for the state histogram.
    pub inner_samples: usize,
    /// Decay factor α of the composition model.
    pub alpha: f64,
    /// Weight of the composed (unseen-triplet) gain.
    pub composition_weight: f64,
    /// Seed of the sampling (common random numbers across candidates).
    pub seed: u64,
}

impl Default for GainParams {
    fn default() -> Self {
        GainParams {
            azimuth_sigma: 1f64.to_radians(),
            prior_sigma: 2.0,
            few_view_inflation: [100.0, 9.0],
            outer_samples: 3,
            inner_samples: 12,
            alpha: 0.5,
            composition_weight: 0.5,
            seed: 0,
        }
    }
}

/// Precomputed standard-normal draws shared by all candidates (common random numbers make
/// candidate comparisons low-variance and deterministic).
#[derive(Debug, Clone)]
pub struct NoiseBank {
    outer: Vec<[f64; 6]>,
    inner: Vec<[f64; 6]>,
}

impl NoiseBank {
    /// Draw the bank from `params.seed`.
    pub fn new(params: &GainParams) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
        let mut draw = |n: usize| -> Vec<[f64; 6]> {
            (0..n)
                .map(|_| {
                    let mut v = [0.0; 6];
                    for x in &mut v {
                        *x = StandardNormal.sample(&mut rng);
                    }
                    v
                })
                .collect()
        };
        let outer = draw(params.outer_samples.max(1));
        let inner = draw(params.inner_samples.max(1));
        NoiseBank { outer, inner }
    }
}

/// Mean and 2×2 Cholesky factor (lower, row-major [l00, l10, l11]) of a landmark.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandmarkGauss {
    /// Mean position.
    pub mean: [f64; 2],
    /// Lower Cholesky factor entries [l00, l10, l11].
    pub chol: [f64; 3],
}

impl LandmarkGauss {
    /// From a mean and covariance (regularised if not positive definite).
    pub fn new(mean: [f64; 2], cov: [[f64; 2]; 2]) -> Self {
        LandmarkGauss {
            mean,
            chol: chol2(cov),
        }
    }

    /// A draw from the Gaussian given two standard-normal numbers.
    pub fn sample(&self, z0: f64, z1: f64) -> [f64; 2] {
        [
            self.mean[0] + self.chol[0] * z0,
            self.mean[1] + self.chol[1] * z0 + self.chol[2] * z1,
        ]
    }
}

fn chol2(c: [[f64; 2]; 2]) -> [f64; 3] {
    let a = c[0][0].max(1e-12);
    let l00 = a.sqrt();
    let l10 = c[1][0] / l00;
    let l11 = (c[1][1] - l10 * l10).max(1e-12).sqrt();
    [l00, l10, l11]
}

/// Landmark means and covariances from the belief, by id.
pub fn belief_landmarks(belief: &Belief) -> BTreeMap<u32, LandmarkGauss> {
    belief
        .landmark_ids()
        .into_iter()
        .filter_map(|id| {
            let (m, c) = belief.landmark(id)?;
            Some((
                id,
                LandmarkGauss::new(m, [[c[(0, 0)], c[(0, 1)]], [c[(1, 0)], c[(1, 1)]]]),
            ))
        })
        .collect()
}

/// Surrogate covariance of landmark `l` triangulated from `views` (plus `extra`).
fn view_covariance(
    l: [f64; 2],
    views: &[[f64; 2]],
    extra: Option<[f64; 2]>,
    p: &GainParams,
) -> [[f64; 2]; 2] {
    let lp = 1.0 / (p.prior_sigma * p.prior_sigma);
    let mut m = [[lp, 0.0], [0.0, lp]];
    let s2 = p.azimuth_sigma * p.azimuth_sigma;
    let mut n = 0;
    for v in views.iter().chain(extra.iter()) {
        let dx = l[0] - v[0];
        let dy = l[1] - v[1];
        let r2 = (dx * dx + dy * dy).max(1e-6);
        // n = (−dy, dx)/r ; n nᵀ / (σ² r²) = [dy², −dxdy; −dxdy, dx²] / (σ² r⁴)
        let w = 1.0 / (s2 * r2 * r2);
        m[0][0] += dy * dy * w;
        m[0][1] -= dx * dy * w;
        m[1][1] += dx * dx * w;
        n += 1;
    }
    m[1][0] = m[0][1];
    let det = (m[0][0] * m[1][1] - m[0][1] * m[1][0]).max(1e-300);
    let mut c = [
        [m[1][1] / det, -m[0][1] / det],
        [-m[1][0] / det, m[0][0] / det],
    ];
    let infl = match n {
        0 | 1 => p.few_view_inflation[0],
        2 => p.few_view_inflation[1],
        _ => 1.0,
    };
    for row in &mut c {
        for x in row.iter_mut() {
            *x *= infl;
        }
    }
    c
}

/// Surrogate ISC of a triplet at landmark positions `pos` with views (+ `extra`). O(S_i).
fn surrogate_isc(
    pos: [[f64; 2]; 3],
    views: &[[f64; 2]],
    extra: Option<[f64; 2]>,
    p: &GainParams,
    bank: &NoiseBank,
) -> f64 {
    if views.is_empty() && extra.is_none() {
        return 0.0;
    }
    let g: [LandmarkGauss; 3] =
        pos.map(|l| LandmarkGauss::new(l, view_covariance(l, views, extra, p)));
    let mut hist = [0u32; NUM_STATES];
    let mut total = 0u32;
    for z in &bank.inner {
        let a = g[0].sample(z[0], z[1]);
        let b = g[1].sample(z[2], z[3]);
        let c = g[2].sample(z[4], z[5]);
        if let Some(s) = fast_state(a, b, c) {
            hist[s] += 1;
            total += 1;
        }
    }
    if total == 0 {
        return 0.0;
    }
    let t = total as f64;
    let h: f64 = hist
        .iter()
        .filter(|&&k| k > 0)
        .map(|&k| {
            let p = k as f64 / t;
            -p * p.ln()
        })
        .sum();
    (1.0 - h / max_entropy()).clamp(0.0, 1.0)
}

/// EDC state index (0-based) of C in the AB frame, computing the frame coordinates
/// directly (A = (0,0), B = (0,1), left of A→B is x < 0) and classifying them with
/// [`qmap::edc::classify_frame`]. `None` when A and B coincide. O(1).
pub fn fast_state(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> Option<usize> {
    let v = [b[0] - a[0], b[1] - a[1]];
    let l2 = v[0] * v[0] + v[1] * v[1];
    if l2.is_nan() || l2 <= 1e-18 {
        return None;
    }
    let u = [c[0] - a[0], c[1] - a[1]];
    let y = (u[0] * v[0] + u[1] * v[1]) / l2;
    let x = (u[0] * v[1] - u[1] * v[0]) / l2;
    Some(qmap::edc::classify_frame(x, y).index())
}

/// Expected posterior of one triplet if a view is taken from `q`: returns
/// (present ISC, expected posterior ISC). O(S_o·S_i).
pub fn expected_triplet_posterior(
    key: &TripletKey,
    record: Option<&TripletRecord>,
    landmarks: &BTreeMap<u32, LandmarkGauss>,
    q: [f64; 2],
    p: &GainParams,
    bank: &NoiseBank,
) -> Result<(f64, f64), PlannerError> {
    let lm = |id: u32| {
        landmarks
            .get(&id)
            .copied()
            .ok_or(PlannerError::UnknownLandmark(id))
    };
    let g = [lm(key[0])?, lm(key[1])?, lm(key[2])?];
    let empty: Vec<[f64; 2]> = Vec::new();
    let views = record.map(|r| &r.views).unwrap_or(&empty);
    let mut pre = 0.0;
    let mut post = 0.0;
    for z in &bank.outer {
        let pos = [
            g[0].sample(z[0], z[1]),
            g[1].sample(z[2], z[3]),
            g[2].sample(z[4], z[5]),
        ];
        pre += surrogate_isc(pos, views, None, p, bank);
        post += surrogate_isc(pos, views, Some(q), p, bank);
    }
    let n = bank.outer.len() as f64;
    let (s_pre, s_post) = (pre / n, (post / n).max(pre / n));
    let present = record.and_then(|r| r.isc).unwrap_or(s_pre);
    let resid = if s_pre < 1.0 - 1e-9 {
        ((1.0 - s_post) / (1.0 - s_pre)).clamp(0.0, 1.0)
    } else {
        1.0
    };
    Ok((present, 1.0 - (1.0 - present) * resid))
}

/// One-step decay-model composition level of every unseen triplet among `ids`, given
/// ISC levels of the known ones (`known`, canonical keys). O(U·n).
pub fn composition_levels(
    ids: &[u32],
    known: &BTreeMap<TripletKey, f64>,
    alpha: f64,
) -> BTreeMap<TripletKey, f64> {
    let mut out = BTreeMap::new();
    let n = ids.len();
    let get = |a: u32, b: u32, c: u32| {
        canonical(a, b, c)
            .and_then(|k| known.get(&k).copied())
            .unwrap_or(0.0)
    };
    for i in 0..n {
        for j in i + 1..n {
            for k in j + 1..n {
                let key = [ids[i], ids[j], ids[k]];
                if known.get(&key).is_some_and(|v| *v > 0.0) {
                    continue;
                }
                let t = [ids[i], ids[j], ids[k]];
                let mut best: f64 = 0.0;
                for &w in ids {
                    if t.contains(&w) {
                        continue;
                    }
                    for bi in 0..3 {
                        let b = t[bi];
                        let a = t[(bi + 1) % 3];
                        let d = t[(bi + 2) % 3];
                        let l1 = get(a, b, w);
                        let l2 = get(b, w, d);
                        if l1 > 0.0 && l2 > 0.0 {
                            best = best.max((1.0 - alpha * alpha) * (l1 + l2) / 2.0);
                        }
                    }
                }
                if best > 0.0 {
                    out.insert(key, best);
                }
            }
        }
    }
    out
}

/// The gain terms of one candidate.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GainTerms {
    /// Triplets in view of the candidate.
    pub triplets_seen: usize,
    /// Σ over seen triplets of expected posterior ISC − present ISC (exploit).
    pub observed: f64,
    /// Weighted increase of the composition levels of unseen triplets.
    pub composed: f64,
    /// Exploration value (frontiers).
    pub explore: f64,
}

impl GainTerms {
    /// Total information gain.
    pub fn total(&self) -> f64 {
        self.observed + self.composed + self.explore
    }
}

/// Per-decision precomputation shared by all candidates: landmark samples from the belief
/// (common random numbers), each triplet's present surrogate ISC, dense present and
/// composed ISC levels. Build O(n³ + T·S_o·S_i) once; then [`GainContext::gain`] per
/// candidate.
pub struct GainContext<'a> {
    params: &'a GainParams,
    bank: NoiseBank,
    index: BTreeMap<u32, usize>,
    n: usize,
    /// outer[i][s]: landmark i's position in outer sample s.
    outer: Vec<Vec<[f64; 2]>>,
    /// Present ISC level per triplet (host ISC, else the surrogate's for recorded ones), n³.
    levels: Vec<f64>,
    /// Composition level of unseen triplets now, dense n³.
    composed: Vec<f64>,
    /// Present surrogate ISC per outer sample, for triplets that can be seen together.
    pre: Vec<f64>,
    /// Record of each triplet (dense n³), if any.
    rec: Vec<Option<&'a TripletRecord>>,
    /// Dense indices of the triplets with a present level > 0.
    known: Vec<usize>,
    /// Triplets whose present ISC is at least this are not re-evaluated.
    pub saturation: f64,
}

impl<'a> GainContext<'a> {
    /// Precompute for a decision. `max_range` bounds which triplets can be seen together
    /// (pairwise distances ≤ 2·max_range).
    pub fn new(
        landmarks: &BTreeMap<u32, LandmarkGauss>,
        map: &'a TripletMap,
        params: &'a GainParams,
        max_range: f64,
    ) -> Self {
        let bank = NoiseBank::new(params);
        let ids: Vec<u32> = landmarks.keys().copied().collect();
        let n = ids.len();
        let index: BTreeMap<u32, usize> = ids.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        let outer: Vec<Vec<[f64; 2]>> = ids
            .iter()
            .enumerate()
            .map(|(i, id)| {
                let g = landmarks[id];
                bank.outer
                    .iter()
                    .map(|z| {
                        // Different landmarks use different components of the draw.
                        let (a, b) = match i % 3 {
                            0 => (z[0], z[1]),
                            1 => (z[2], z[3]),
                            _ => (z[4], z[5]),
                        };
                        let rot = (i / 3) as f64 * 0.7;
                        let (sr, cr) = rot.sin_cos();
                        g.sample(cr * a - sr * b, sr * a + cr * b)
                    })
                    .collect()
            })
            .collect();
        let mut keys: Vec<TripletKey> = Vec::new();
        let reach = 2.0 * max_range;
        for i in 0..n {
            for j in i + 1..n {
                if dist(landmarks[&ids[i]].mean, landmarks[&ids[j]].mean) > reach {
                    continue;
                }
                for k in j + 1..n {
                    let mk = landmarks[&ids[k]].mean;
                    if dist(landmarks[&ids[i]].mean, mk) <= reach
                        && dist(landmarks[&ids[j]].mean, mk) <= reach
                    {
                        keys.push([ids[i], ids[j], ids[k]]);
                    }
                }
            }
        }
        let mut ctx = GainContext {
            known: Vec::new(),
            params,
            bank,
            index,
            n,
            outer,
            levels: Vec::new(),
            composed: Vec::new(),
            pre: Vec::new(),
            rec: Vec::new(),
            saturation: 0.98,
        };
        let mut rec: Vec<Option<&'a TripletRecord>> = vec![None; n * n * n];
        for (k, r) in &map.records {
            if let (Some(&i), Some(&j), Some(&l)) = (
                ctx.index.get(&k[0]),
                ctx.index.get(&k[1]),
                ctx.index.get(&k[2]),
            ) {
                rec[tri(n, i, j, l)] = Some(r);
            }
        }
        ctx.rec = rec;
        use rayon::prelude::*;
        let pre: Vec<(usize, f64)> = keys
            .par_iter()
            .map(|k| {
                let ix = [ctx.index[&k[0]], ctx.index[&k[1]], ctx.index[&k[2]]];
                (tri(n, ix[0], ix[1], ix[2]), ctx.surrogate_idx(ix, None))
            })
            .collect();
        let mut dense = vec![f64::NAN; n * n * n];
        for (t, v) in pre {
            dense[t] = v;
        }
        ctx.pre = dense;
        let index_of = |id: u32| ctx.index.get(&id).copied();
        // Present levels: the host's ISC where given, else the surrogate's present ISC of a
        // recorded triplet (so composition works without a host qualitative map).
        let mut levels = vec![0.0; n * n * n];
        let mut level_map: BTreeMap<TripletKey, f64> = BTreeMap::new();
        for (k, r) in &map.records {
            if let (Some(i), Some(j), Some(l)) = (index_of(k[0]), index_of(k[1]), index_of(k[2])) {
                let t = tri(n, i, j, l);
                let v = match r.isc {
                    Some(v) => v,
                    None if r.views.is_empty() => 0.0,
                    None if ctx.pre[t].is_finite() => ctx.pre[t],
                    None => ctx.surrogate_idx([i, j, l], None),
                };
                levels[t] = v;
                if v > 0.0 {
                    level_map.insert(*k, v);
                }
            }
        }
        let mut composed = vec![0.0; n * n * n];
        for (k, v) in composition_levels(&ids, &level_map, params.alpha) {
            composed[tri(n, ctx.index[&k[0]], ctx.index[&k[1]], ctx.index[&k[2]])] = v;
        }
        ctx.known = (0..levels.len()).filter(|&t| levels[t] > 0.0).collect();
        ctx.levels = levels;
        ctx.composed = composed;
        ctx
    }

    fn surrogate_idx(&self, ix: [usize; 3], extra: Option<[f64; 2]>) -> f64 {
        let empty: Vec<[f64; 2]> = Vec::new();
        let t = tri(self.n, ix[0], ix[1], ix[2]);
        let views = self.rec[t].map(|r| &r.views).unwrap_or(&empty);
        let ns = self.bank.outer.len();
        let mut acc = 0.0;
        for s in 0..ns {
            let pos = [
                self.outer[ix[0]][s],
                self.outer[ix[1]][s],
                self.outer[ix[2]][s],
            ];
            acc += surrogate_isc(pos, views, extra, self.params, &self.bank);
        }
        acc / ns as f64
    }

    fn posterior_idx(&self, ix: [usize; 3], q: [f64; 2]) -> (f64, f64) {
        let t = tri(self.n, ix[0], ix[1], ix[2]);
        let s_pre = if self.pre[t].is_nan() {
            self.surrogate_idx(ix, None)
        } else {
            self.pre[t]
        };
        let present = self.rec[t].and_then(|r| r.isc).unwrap_or(s_pre);
        if present >= self.saturation {
            return (present, present);
        }
        let s_post = self.surrogate_idx(ix, Some(q)).max(s_pre);
        let resid = if s_pre < 1.0 - 1e-9 {
            ((1.0 - s_post) / (1.0 - s_pre)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        (present, 1.0 - (1.0 - present) * resid)
    }

    /// (present ISC, expected posterior ISC) of a triplet for a view from `q`.
    pub fn triplet_posterior(
        &self,
        key: &TripletKey,
        q: [f64; 2],
    ) -> Result<(f64, f64), PlannerError> {
        let g = |id: u32| {
            self.index
                .get(&id)
                .copied()
                .ok_or(PlannerError::UnknownLandmark(id))
        };
        Ok(self.posterior_idx([g(key[0])?, g(key[1])?, g(key[2])?], q))
    }

    /// Gain terms of a viewpoint `q` that sees `visible` (ids, ascending): the exploit term
    /// over the triplets among them and the one-step composed gain on unseen triplets.
    /// O(T_v·S_o·S_i + T_v·n·log T_v).
    pub fn gain(&self, q: [f64; 2], visible: &[u32]) -> GainTerms {
        let mut terms = GainTerms::default();
        let n = self.n;
        let vi: Vec<usize> = visible
            .iter()
            .filter_map(|id| self.index.get(id).copied())
            .collect();
        let mut changed: Vec<(usize, f64)> = Vec::new();
        for a in 0..vi.len() {
            for b in a + 1..vi.len() {
                for c in b + 1..vi.len() {
                    let (present, post) = self.posterior_idx([vi[a], vi[b], vi[c]], q);
                    terms.triplets_seen += 1;
                    terms.observed += (post - present).max(0.0);
                    let t = tri(n, vi[a], vi[b], vi[c]);
                    if post > self.levels[t] + 1e-12 {
                        changed.push((t, post));
                    }
                }
            }
        }
        if self.params.composition_weight <= 0.0 || changed.is_empty() {
            return terms;
        }
        // Sources: every triplet with a level (known, or raised by this view), indexed by
        // its three pairs; targets are composed from two sources sharing a pair.
        changed.sort_by_key(|c| c.0);
        let is_changed = |t: usize| changed.binary_search_by_key(&t, |c| c.0).is_ok();
        let observed = |t: usize| self.levels[t] > 0.0 || is_changed(t);
        let mut entries: Vec<(usize, usize, f64)> =
            Vec::with_capacity(3 * (changed.len() + self.known.len()));
        let add = |t: usize, l: f64, entries: &mut Vec<(usize, usize, f64)>| {
            let [i, j, k] = untri(n, t);
            entries.push((i * n + j, k, l));
            entries.push((i * n + k, j, l));
            entries.push((j * n + k, i, l));
        };
        for &t in &self.known {
            if !is_changed(t) {
                add(t, self.levels[t], &mut entries);
            }
        }
        for &(t, l) in &changed {
            add(t, l, &mut entries);
        }
        entries.sort_by(|x, y| x.0.cmp(&y.0).then(x.1.cmp(&y.1)));
        let f = 1.0 - self.params.alpha * self.params.alpha;
        let mut raised: Vec<(usize, f64)> = Vec::new();
        for &(t, l1) in &changed {
            let tr = untri(n, t);
            for (b, w, a) in [
                (tr[0], tr[1], tr[2]),
                (tr[0], tr[2], tr[1]),
                (tr[1], tr[2], tr[0]),
            ] {
                let key = b.min(w) * n + b.max(w);
                let lo = entries.partition_point(|e| e.0 < key);
                for &(_, d, l2) in entries[lo..].iter().take_while(|e| e.0 == key) {
                    if d == a {
                        continue;
                    }
                    let v = f * (l1 + l2) / 2.0;
                    for target in [tri(n, a, b, d), tri(n, a, w, d)] {
                        if v > self.composed[target] && !observed(target) {
                            raised.push((target, v));
                        }
                    }
                }
            }
        }
        raised.sort_by(|x, y| x.0.cmp(&y.0).then(y.1.total_cmp(&x.1)));
        raised.dedup_by_key(|x| x.0);
        let inc: f64 = raised.iter().map(|&(t, v)| v - self.composed[t]).sum();
        terms.composed = self.params.composition_weight * inc;
        terms
    }
}

/// Dense index of the unordered triple {i, j, k} (sorted) in an n³ array.
fn tri(n: usize, i: usize, j: usize, k: usize) -> usize {
    let mut v = [i, j, k];
    v.sort_unstable();
    (v[0] * n + v[1]) * n + v[2]
}

fn untri(n: usize, t: usize) -> [usize; 3] {
    [t / (n * n), (t / n) % n, t % n]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lms() -> BTreeMap<u32, LandmarkGauss> {
        let c = [[0.01, 0.0], [0.0, 0.01]];
        [
            (1, [0.0, 0.0]),
            (2, [0.0, 2.0]),
            (3, [1.5, 1.0]),
            (4, [-1.5, 3.0]),
        ]
        .into_iter()
        .map(|(id, m)| (id, LandmarkGauss::new(m, c)))
        .collect()
    }

    #[test]
    fn more_views_raise_the_surrogate_isc() {
        let p = GainParams::default();
        let bank = NoiseBank::new(&p);
        let l = lms();
        let key = [1, 2, 3];
        let mut rec = TripletRecord::default();
        let (_, post1) =
            expected_triplet_posterior(&key, Some(&rec), &l, [3.0, -1.0], &p, &bank).unwrap();
        rec.views = vec![[3.0, -1.0], [3.5, 0.5]];
        let (pre3, post3) =
            expected_triplet_posterior(&key, Some(&rec), &l, [3.0, 3.0], &p, &bank).unwrap();
        assert!(post3 >= pre3);
        assert!(post3 > post1, "{post3} vs {post1}");
    }

    #[test]
    fn host_isc_caps_the_gain() {
        let p = GainParams::default();
        let bank = NoiseBank::new(&p);
        let l = lms();
        let mut map = TripletMap::new(0.2);
        map.record_view([3.0, -1.0], &[1, 2, 3]);
        map.set_isc([3, 1, 2], 0.99).unwrap();
        let (present, post) = expected_triplet_posterior(
            &[1, 2, 3],
            map.records.get(&[1, 2, 3]),
            &l,
            [3.0, 3.0],
            &p,
            &bank,
        )
        .unwrap();
        assert_eq!(present, 0.99);
        assert!(post - present <= 0.01 + 1e-12);
        assert!(map.set_isc([1, 1, 2], 0.5).is_err());
        assert!(map.set_isc([1, 2, 3], f64::NAN).is_err());
    }

    #[test]
    fn composition_reaches_unseen_triplets() {
        let mut known = BTreeMap::new();
        known.insert([1, 2, 3], 0.8);
        known.insert([2, 3, 4], 0.6);
        let lv = composition_levels(&[1, 2, 3, 4], &known, 0.5);
        // {1,2,4} and {1,3,4} get (1−α²)(0.8+0.6)/2 = 0.525
        assert!((lv[&[1, 2, 4]] - 0.525).abs() < 1e-12);
        assert!((lv[&[1, 3, 4]] - 0.525).abs() < 1e-12);
        assert!(!lv.contains_key(&[1, 2, 3]));
    }

    #[test]
    fn context_gain_counts_observed_and_composed() {
        let p = GainParams::default();
        let l = lms();
        let mut map = TripletMap::new(0.2);
        map.record_view([3.0, -1.0], &[1, 2, 3]);
        map.set_isc([1, 2, 3], 0.5).unwrap();
        map.set_isc([2, 3, 4], 0.6).unwrap();
        let ctx = GainContext::new(&l, &map, &p, 6.0);
        let g = ctx.gain([3.0, 3.0], &[1, 2, 3]);
        assert_eq!(g.triplets_seen, 1);
        assert!(g.observed > 0.0);
        // {1,2,3} rises: {1,2,4}/{1,3,4} compose from it and {2,3,4}.
        assert!(g.composed > 0.0, "{g:?}");
        let none = ctx.gain([3.0, 3.0], &[1, 2]);
        assert_eq!(none.total(), 0.0);
    }

    #[test]
    fn fast_state_agrees_with_qmap_classify() {
        let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(9);
        use rand::RngExt;
        for _ in 0..2000 {
            let mut p = || [rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)];
            let (a, b, c) = (p(), p(), p());
            let want = qmap::edc::classify(a, b, c).unwrap().index();
            assert_eq!(fast_state(a, b, c), Some(want), "{a:?} {b:?} {c:?}");
        }
        assert_eq!(fast_state([1.0, 1.0], [1.0, 1.0], [0.0, 0.0]), None);
    }

    #[test]
    fn unknown_landmark_is_an_error() {
        let p = GainParams::default();
        let bank = NoiseBank::new(&p);
        assert!(
            expected_triplet_posterior(&[1, 2, 9], None, &lms(), [0.0, 0.0], &p, &bank).is_err()
        );
    }
}
