//! Expected ISC gain of a viewpoint, by a two-stage scorer.
//!
//! **Two stages** (the usual cheap-surrogate-then-exact re-ranking of next-best-view
//! planners). Stage A ([`GainContext::gain`]) scores every candidate with the
//! view-geometry surrogate below (microseconds per triplet). Stage B
//! ([`GainContext::rescore`]) re-scores the `rescore_top` best candidates by stage A with
//! the real single-triplet estimator (qmap, fast method): for each such candidate, the
//! `rescore_triplets` least-known triplets it sees (lowest present ISC first) get
//!
//! `E[ISC_post] = (1/S) Σₛ ISC(estimator fed the recorded views + the candidate's view,
//! measurements simulated at landmark draw s from the belief)`,
//!
//! with S = `rescore_samples` draws of (A, B, C) from the metric belief (so the expectation
//! is over the belief, not at its mean), at most `rescore_max_views` recorded views (evenly
//! spaced), bearings and move headings simulated with their noise by
//! [`qmap::estimate::simulate_views`], and views the estimator rejects skipped, as a host
//! map skips them. The camera's direction at a recorded view is a gauge (every measurement
//! is relative to it): it faces the triplet. Gain = Σ max(0, E\[ISC_post\] − present ISC)
//! over those triplets (present = the host's ISC, else the estimator's after the recorded
//! views), plus the stage-A gain of the other triplets it sees, plus the composition term
//! recomputed from the new posteriors. Draws, simulated noise and estimator seeds depend
//! only on the decision seed and the triplet ids (common random numbers: candidates differ
//! only by their own view); the (candidate, triplet) jobs run in parallel with rayon and
//! are collected in order, so a decision is deterministic. [`GainTerms::stage`] tells
//! which stage scored a candidate. Stage A is a cheap shortlist filter: its composition,
//! frontier and path terms carry most of its ranking (the README quotes how the two
//! stages rank viewpoints against an independent run of the estimator).
//!
//! **Stage A: triplet record and surrogate.**
//! **Triplet record.** For every canonical triplet (a < b < c, read AB:C) the planner keeps
//! the camera positions from which all three landmarks were seen together (the views the
//! single-triplet estimator has), and the triplet's present ISC from the qualitative map
//! (when the host supplies it).
//!
//! **View-geometry model of the estimator.** The single-triplet estimator triangulates the
//! three landmarks from bearing views linked by the motion (`qmap::estimate`; docs/design.md); its certainty grows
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
//! **Storage.** Everything is kept per triplet that the map knows (hash maps keyed by the
//! sorted landmark indices, and the known triplets indexed by landmark pair), never as
//! dense n³ arrays: memory and the per-decision set-up grow with the known triplets, and
//! the composed gain of a candidate touches only the triplets that share a pair with one
//! it sees.
//!
//! Cost per candidate: stage A O(T_v·S_o·S_i) classifications for T_v triplets in view,
//! plus O(T_v·m) for composition (m known triplets per landmark pair); stage B O(M·S·V) estimator steps (fast method) for M
//! triplets, S draws and V views. Both stages run in parallel (rayon).

use crate::belief::Belief;
use crate::error::{PlannerError, check_count, check_positive, check_range};
use crate::geom::dist;
use qmap::dist::max_entropy;
use qmap::edc::NUM_STATES;
use qmap::estimate::{EstimatorParams, Method, Noise, TripletEstimator, mix_seed, simulate_views};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rustc_hash::FxHashMap;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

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
    /// closer than the spacing to any recorded one of the triplet are skipped (a covering
    /// of the places it was seen from, as a host that pools spread-out views keeps them).
    /// O(s³·v) for s landmarks seen and v views per triplet.
    pub fn record_view(&mut self, position: [f64; 2], seen: &[u32]) {
        let mut ids: Vec<u32> = seen.to_vec();
        ids.sort_unstable();
        ids.dedup();
        for i in 0..ids.len() {
            for j in i + 1..ids.len() {
                for k in j + 1..ids.len() {
                    let r = self.records.entry([ids[i], ids[j], ids[k]]).or_default();
                    if r.views
                        .iter()
                        .all(|v| dist(*v, position) >= self.min_view_spacing)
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
#[serde(default, deny_unknown_fields)]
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
    /// Stage B: candidates (best by stage A) re-scored with the single-triplet estimator
    /// (0 disables stage B).
    pub rescore_top: usize,
    /// Stage B: triplets per candidate run through the estimator (least known first).
    pub rescore_triplets: usize,
    /// Stage B: landmark draws from the belief per (candidate, triplet).
    pub rescore_samples: usize,
    /// Stage B: recorded views of a triplet used at most (evenly spaced, first and last
    /// kept), before the candidate's view.
    pub rescore_max_views: usize,
    /// Stage B: heading noise σψ of the simulated moves (rad).
    pub heading_sigma: f64,
    /// Stage B: parameters of the single-triplet estimator (fast method).
    pub estimator: EstimatorParams,
    /// Stage A: a view of a triplet from a new place (beyond the map's view spacing from
    /// its recorded views) is assumed to remove at least this fraction of the triplet's
    /// remaining uncertainty. The metric surrogate saturates once the landmarks are known
    /// metrically (range sensing) while the host's qualitative estimate can still be
    /// uncertain; without a floor such triplets never reach stage B, which re-scores with
    /// the estimator. 0 turns the floor off.
    pub min_view_gain: f64,
    /// Triplets whose present ISC is at least this are not re-evaluated (no gain). 0.8:
    /// with the host's calibrated (Laplace) estimates few triplets reach 0.98, and
    /// re-scoring all of them doubled the decision time in `explore` (median 64 → 34 ms,
    /// same observed accuracy).
    pub saturation: f64,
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
            rescore_top: 16,
            rescore_triplets: 4,
            rescore_samples: 3,
            rescore_max_views: 4,
            heading_sigma: 3f64.to_radians(),
            estimator: EstimatorParams::default(),
            min_view_gain: 0.2,
            saturation: 0.8,
        }
    }
}

impl GainParams {
    /// Check every field's range: `azimuth_sigma` in (0, π]; `prior_sigma` finite and > 0;
    /// `few_view_inflation[i]` finite and ≥ 1; `outer_samples` in 1..=1000;
    /// `inner_samples` in 1..=10 000; `alpha` in [0, 1]; `composition_weight` finite and
    /// ≥ 0; `rescore_top` ≤ 100 000; `rescore_triplets` ≤ 1000; `rescore_samples` and
    /// `rescore_max_views` in 1..=1000; `heading_sigma` in [0, π]; `min_view_gain` and
    /// `saturation` in [0, 1]; `estimator` by [`EstimatorParams::validate`] (its field
    /// named as `estimator.<field>`). `seed` is free. O(1).
    ///
    /// # Errors
    /// [`PlannerError::InvalidParam`] / [`PlannerError::NonFinite`] naming the first bad field.
    pub fn validate(&self) -> Result<(), PlannerError> {
        use std::f64::consts::PI;
        check_positive("azimuth_sigma", self.azimuth_sigma)?;
        check_range("azimuth_sigma", self.azimuth_sigma, 0.0, PI)?;
        check_positive("prior_sigma", self.prior_sigma)?;
        for (i, &f) in self.few_view_inflation.iter().enumerate() {
            check_range(&format!("few_view_inflation[{i}]"), f, 1.0, f64::INFINITY)?;
        }
        check_count("outer_samples", self.outer_samples, 1, 1000)?;
        check_count("inner_samples", self.inner_samples, 1, 10_000)?;
        check_range("alpha", self.alpha, 0.0, 1.0)?;
        check_range(
            "composition_weight",
            self.composition_weight,
            0.0,
            f64::INFINITY,
        )?;
        check_count("rescore_top", self.rescore_top, 0, 100_000)?;
        check_count("rescore_triplets", self.rescore_triplets, 0, 1000)?;
        check_count("rescore_samples", self.rescore_samples, 1, 1000)?;
        check_count("rescore_max_views", self.rescore_max_views, 1, 1000)?;
        check_range("heading_sigma", self.heading_sigma, 0.0, PI)?;
        check_range("min_view_gain", self.min_view_gain, 0.0, 1.0)?;
        check_range("saturation", self.saturation, 0.0, 1.0)?;
        self.estimator
            .validate()
            .map_err(|e| crate::error::qmap_within("estimator", e))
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

/// Bearing-only Fisher information of one landmark at `l`: the prior plus every view,
/// as `([m₀₀, m₀₁, m₁₁], views)`. O(V).
fn view_information(l: [f64; 2], views: &[[f64; 2]], p: &GainParams) -> ([f64; 3], usize) {
    let lp = 1.0 / (p.prior_sigma * p.prior_sigma);
    let mut m = ([lp, 0.0, lp], 0);
    for v in views {
        add_view_information(&mut m, l, *v, p);
    }
    m
}

/// Add the information of one view from `v` of the landmark at `l`. O(1).
fn add_view_information(m: &mut ([f64; 3], usize), l: [f64; 2], v: [f64; 2], p: &GainParams) {
    let s2 = p.azimuth_sigma * p.azimuth_sigma;
    let dx = l[0] - v[0];
    let dy = l[1] - v[1];
    let r2 = (dx * dx + dy * dy).max(1e-6);
    // n = (−dy, dx)/r ; n nᵀ / (σ² r²) = [dy², −dxdy; −dxdy, dx²] / (σ² r⁴)
    let w = 1.0 / (s2 * r2 * r2);
    m.0[0] += dy * dy * w;
    m.0[1] -= dx * dy * w;
    m.0[2] += dx * dx * w;
    m.1 += 1;
}

/// The position covariance of an information sum, inflated while fewer than three views
/// exist. O(1).
fn information_covariance(m: ([f64; 3], usize), p: &GainParams) -> [[f64; 2]; 2] {
    let [m00, m01, m11] = m.0;
    let det = (m00 * m11 - m01 * m01).max(1e-300);
    let mut c = [[m11 / det, -m01 / det], [-m01 / det, m00 / det]];
    let infl = match m.1 {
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

/// Surrogate ISC of a triplet at landmark positions `pos` with views (+ `extra`). O(V + S_i).
fn surrogate_isc(
    pos: [[f64; 2]; 3],
    views: &[[f64; 2]],
    extra: Option<[f64; 2]>,
    p: &GainParams,
    bank: &NoiseBank,
) -> f64 {
    let info = pos.map(|l| {
        let mut m = view_information(l, views, p);
        if let Some(v) = extra {
            add_view_information(&mut m, l, v, p);
        }
        m
    });
    surrogate_from_information(pos, info, p, bank)
}

/// Surrogate ISC of a triplet at landmark positions `pos` from the three landmarks'
/// information sums: the state histogram of the inner draws. O(S_i).
fn surrogate_from_information(
    pos: [[f64; 2]; 3],
    info: [([f64; 3], usize); 3],
    p: &GainParams,
    bank: &NoiseBank,
) -> f64 {
    if info[0].1 == 0 {
        return 0.0;
    }
    let g: [LandmarkGauss; 3] =
        [0, 1, 2].map(|j| LandmarkGauss::new(pos[j], information_covariance(info[j], p)));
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
    /// Which stage produced `observed` and `composed`.
    #[serde(default)]
    pub stage: GainStage,
    /// Stage B: triplets whose posterior came from the single-triplet estimator (the
    /// others seen, beyond `rescore_triplets`, keep their stage-A posterior).
    #[serde(default)]
    pub triplets_estimated: usize,
    /// Stage B: simulated views the estimator rejected (degenerate geometry or no
    /// consistent camera path), summed over triplets and draws; a rejected view is
    /// skipped, as a host map skips it.
    #[serde(default)]
    pub estimator_failures: usize,
}

/// Which stage of the two-stage scorer produced a candidate's gain terms.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum GainStage {
    /// Stage A only: the view-geometry surrogate.
    #[default]
    Surrogate,
    /// Stage B: re-scored with the single-triplet estimator.
    Estimator,
}

impl GainTerms {
    /// Total information gain.
    pub fn total(&self) -> f64 {
        self.observed + self.composed + self.explore
    }
}

/// Per-decision precomputation shared by all candidates: landmark samples from the belief
/// (common random numbers), the present and composed ISC levels of the known triplets and
/// an index of the known triplets by landmark pair. Everything is stored sparsely, per
/// triplet that has a record or a level (hash maps keyed by the sorted landmark indices),
/// so memory grows with the triplets the map knows, not with n³; the present surrogate
/// ISC of a triplet is computed the first time a candidate sees it and cached. Build
/// O(R·S_o·S_i + Σ_pairs m_p²) for R records without a host ISC and m_p known triplets on
/// pair p; then [`GainContext::gain`] per candidate.
pub struct GainContext<'a> {
    params: &'a GainParams,
    bank: NoiseBank,
    index: BTreeMap<u32, usize>,
    /// outer[i][s]: landmark i's position in outer sample s.
    outer: Vec<Vec<[f64; 2]>>,
    /// Present ISC level per triplet (host ISC, else the surrogate's for recorded ones);
    /// only levels > 0 are stored.
    levels: FxHashMap<Tri, f64>,
    /// Composition level of unseen triplets now (only levels > 0).
    composed: FxHashMap<Tri, f64>,
    /// Present surrogate ISC per triplet and its landmarks' information sums per outer
    /// draw, computed on first use (a pure function of the triplet, so the cache does not
    /// change any result; a candidate's view then adds one rank-one term per landmark).
    pre: Mutex<FxHashMap<Tri, Arc<PreSurrogate>>>,
    /// Record of each recorded triplet.
    rec: FxHashMap<Tri, &'a TripletRecord>,
    /// Known triplets (level > 0) by each of their three landmark pairs: the third
    /// landmark and the level, sorted by the third.
    pairs: FxHashMap<[usize; 2], Vec<(usize, f64)>>,
    /// Triplets whose present ISC is at least this are not re-evaluated
    /// ([`GainParams::saturation`]).
    pub saturation: f64,
    /// Landmark ids by dense index.
    ids: Vec<u32>,
    /// Landmark Gaussians by dense index.
    gauss: Vec<LandmarkGauss>,
    /// The map's view spacing: a view closer than this to a recorded view of a triplet
    /// adds nothing to it (the host does not take it).
    spacing: f64,
}

impl<'a> GainContext<'a> {
    /// Precompute for a decision. `max_range` is the camera's range (kept for the callers;
    /// the triplets a candidate can see come with each query).
    pub fn new(
        landmarks: &BTreeMap<u32, LandmarkGauss>,
        map: &'a TripletMap,
        params: &'a GainParams,
        max_range: f64,
    ) -> Self {
        let _ = max_range;
        let bank = NoiseBank::new(params);
        let ids: Vec<u32> = landmarks.keys().copied().collect();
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
        let mut ctx = GainContext {
            params,
            bank,
            index,
            outer,
            levels: FxHashMap::default(),
            composed: FxHashMap::default(),
            pre: Mutex::new(FxHashMap::default()),
            rec: FxHashMap::default(),
            pairs: FxHashMap::default(),
            saturation: params.saturation,
            gauss: ids.iter().map(|id| landmarks[id]).collect(),
            ids,
            spacing: map.min_view_spacing,
        };
        let mut recorded: Vec<(Tri, &'a TripletRecord)> = Vec::with_capacity(map.records.len());
        for (k, r) in &map.records {
            if let (Some(&i), Some(&j), Some(&l)) = (
                ctx.index.get(&k[0]),
                ctx.index.get(&k[1]),
                ctx.index.get(&k[2]),
            ) {
                recorded.push((sort3(i, j, l), r));
            }
        }
        ctx.rec = recorded.iter().copied().collect();
        // Present levels: the host's ISC where given, else the surrogate's present ISC of a
        // recorded triplet (so composition works without a host qualitative map).
        use rayon::prelude::*;
        let lv: Vec<(Tri, f64)> = recorded
            .par_iter()
            .map(|(t, r)| {
                let v = match r.isc {
                    Some(v) => v,
                    None if r.views.is_empty() => 0.0,
                    None => ctx.pre_isc(*t),
                };
                (*t, v)
            })
            .collect();
        ctx.levels = lv.iter().copied().filter(|(_, v)| *v > 0.0).collect();
        let mut pairs: FxHashMap<[usize; 2], Vec<(usize, f64)>> = FxHashMap::default();
        for &(t, v) in lv.iter().filter(|(_, v)| *v > 0.0) {
            for (p, third) in tri_pairs(t) {
                pairs.entry(p).or_default().push((third, v));
            }
        }
        for list in pairs.values_mut() {
            list.sort_by_key(|e| e.0);
        }
        ctx.pairs = pairs;
        ctx.composed = sparse_composition_levels(&ctx.pairs, &ctx.levels, params.alpha);
        ctx
    }

    /// Present level of a triplet (0 when unknown).
    fn level(&self, t: &Tri) -> f64 {
        self.levels.get(t).copied().unwrap_or(0.0)
    }

    /// Present surrogate ISC of a sorted triplet (cached).
    fn pre_isc(&self, t: Tri) -> f64 {
        self.pre_surrogate(t).isc
    }

    /// The present surrogate of a sorted triplet (cached): ISC and information sums.
    fn pre_surrogate(&self, t: Tri) -> Arc<PreSurrogate> {
        if let Some(v) = self.pre.lock().ok().and_then(|m| m.get(&t).cloned()) {
            return v;
        }
        let empty: Vec<[f64; 2]> = Vec::new();
        let views = self.rec.get(&t).map(|r| &r.views).unwrap_or(&empty);
        let ns = self.bank.outer.len();
        let mut info = Vec::with_capacity(ns);
        let mut acc = 0.0;
        for s in 0..ns {
            let pos = [
                self.outer[t[0]][s],
                self.outer[t[1]][s],
                self.outer[t[2]][s],
            ];
            let m = pos.map(|l| view_information(l, views, self.params));
            acc += surrogate_from_information(pos, m, self.params, &self.bank);
            info.push(m);
        }
        let v = Arc::new(PreSurrogate {
            isc: acc / ns as f64,
            info,
        });
        if let Ok(mut m) = self.pre.lock() {
            m.insert(t, Arc::clone(&v));
        }
        v
    }

    /// Surrogate ISC of a sorted triplet with its recorded views (+ `extra`), averaged
    /// over the outer draws. O(S_o·S_i) once the triplet's information is cached.
    fn surrogate_idx(&self, ix: [usize; 3], extra: Option<[f64; 2]>) -> f64 {
        let pre = self.pre_surrogate(ix);
        let Some(q) = extra else {
            return pre.isc;
        };
        let ns = self.bank.outer.len();
        let mut acc = 0.0;
        for s in 0..ns {
            let pos = [
                self.outer[ix[0]][s],
                self.outer[ix[1]][s],
                self.outer[ix[2]][s],
            ];
            let mut m = pre.info[s];
            for j in 0..3 {
                add_view_information(&mut m[j], pos[j], q, self.params);
            }
            acc += surrogate_from_information(pos, m, self.params, &self.bank);
        }
        acc / ns as f64
    }

    fn posterior_idx(&self, ix: [usize; 3], q: [f64; 2]) -> (f64, f64) {
        let t = sort3(ix[0], ix[1], ix[2]);
        let s_pre = self.pre_isc(t);
        let present = self.rec.get(&t).and_then(|r| r.isc).unwrap_or(s_pre);
        if present >= self.saturation {
            return (present, present);
        }
        let s_post = self.surrogate_idx(ix, Some(q)).max(s_pre);
        let resid = if s_pre < 1.0 - 1e-9 {
            ((1.0 - s_post) / (1.0 - s_pre)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let resid = resid.min(1.0 - self.params.min_view_gain.clamp(0.0, 1.0));
        (present, 1.0 - (1.0 - present) * resid)
    }

    /// The belief indices of a triplet's landmarks; an error names an unknown one.
    fn key_index(&self, key: &TripletKey) -> Result<[usize; 3], PlannerError> {
        let g = |id: u32| {
            self.index
                .get(&id)
                .copied()
                .ok_or(PlannerError::UnknownLandmark(id))
        };
        Ok([g(key[0])?, g(key[1])?, g(key[2])?])
    }

    /// (present ISC, expected posterior ISC) of a triplet for a view from `q`.
    pub fn triplet_posterior(
        &self,
        key: &TripletKey,
        q: [f64; 2],
    ) -> Result<(f64, f64), PlannerError> {
        Ok(self.posterior_idx(self.key_index(key)?, q))
    }

    /// Stage-A (present ISC, expected posterior ISC) of every triplet among `visible`
    /// (ids; unknown ids ignored), with dense index and landmark indices; triplets with a
    /// recorded view closer than the map's spacing to `q` are left out (a view there adds
    /// nothing). O(T_v·(S_o·S_i + V)).
    fn visible_posteriors(&self, q: [f64; 2], visible: &[u32]) -> Vec<SeenTriplet> {
        let mut vi: Vec<usize> = visible
            .iter()
            .filter_map(|id| self.index.get(id).copied())
            .collect();
        vi.sort_unstable();
        vi.dedup();
        let mut out = Vec::new();
        for a in 0..vi.len() {
            for b in a + 1..vi.len() {
                for c in b + 1..vi.len() {
                    let ix = [vi[a], vi[b], vi[c]];
                    let t = sort3(ix[0], ix[1], ix[2]);
                    let redundant = self
                        .rec
                        .get(&t)
                        .is_some_and(|r| r.views.iter().any(|v| dist(*v, q) < self.spacing));
                    if redundant {
                        continue;
                    }
                    let (present, post) = self.posterior_idx(ix, q);
                    out.push(SeenTriplet {
                        t,
                        ix,
                        present,
                        post,
                    });
                }
            }
        }
        out
    }

    /// Gain terms of a viewpoint `q` that sees `visible` (ids, ascending): the exploit term
    /// over the triplets among them and the one-step composed gain on unseen triplets
    /// (stage A, the surrogate). O(T_v·S_o·S_i + T_v·n·log T_v).
    pub fn gain(&self, q: [f64; 2], visible: &[u32]) -> GainTerms {
        let seen = self.visible_posteriors(q, visible);
        let mut terms = GainTerms {
            triplets_seen: seen.len(),
            ..GainTerms::default()
        };
        let mut changed: Vec<(Tri, f64)> = Vec::new();
        for s in &seen {
            terms.observed += (s.post - s.present).max(0.0);
            if s.post > self.level(&s.t) + 1e-12 {
                changed.push((s.t, s.post));
            }
        }
        terms.composed = self.composed_gain(changed);
        terms
    }

    /// Weighted increase of the composition levels of unseen triplets when the triplets in
    /// `changed` (sorted landmark indices, new level) rise: each changed triplet is a
    /// source with every known or changed triplet sharing one of its pairs (from the pair
    /// index). O(C·(m + C) + R·log R) for C changed triplets, m known triplets per pair
    /// and R raised targets.
    fn composed_gain(&self, mut changed: Vec<(Tri, f64)>) -> f64 {
        if self.params.composition_weight <= 0.0 || changed.is_empty() {
            return 0.0;
        }
        let changed_level: FxHashMap<Tri, f64> = changed.iter().copied().collect();
        // The changed triplets that were not known, by pair (the known ones are in the
        // pair index already).
        let mut fresh: FxHashMap<[usize; 2], Vec<(usize, f64)>> = FxHashMap::default();
        for &(u, l) in &changed {
            if self.level(&u) <= 0.0 {
                for (p, third) in tri_pairs(u) {
                    fresh.entry(p).or_default().push((third, l));
                }
            }
        }
        let f = 1.0 - self.params.alpha * self.params.alpha;
        let mut raised: Vec<(Tri, f64)> = Vec::new();
        changed.sort_by_key(|c| c.0);
        for &(t, l1) in &changed {
            for ([b, w], a) in tri_pairs(t) {
                // Sources on the pair (b, w): the known ones (at their new level if they
                // changed) and the changed ones that were not known.
                let known = self.pairs.get(&[b, w]).map(Vec::as_slice).unwrap_or(&[]);
                let new = fresh.get(&[b, w]).map(Vec::as_slice).unwrap_or(&[]);
                for &(d, l_old) in known.iter().chain(new) {
                    if d == a {
                        continue;
                    }
                    let l2 = changed_level.get(&sort3(b, w, d)).copied().unwrap_or(l_old);
                    let v = f * (l1 + l2) / 2.0;
                    for target in [sort3(a, b, d), sort3(a, w, d)] {
                        if self.levels.contains_key(&target) || changed_level.contains_key(&target)
                        {
                            continue;
                        }
                        let now = self.composed.get(&target).copied().unwrap_or(0.0);
                        if v > now {
                            raised.push((target, v));
                        }
                    }
                }
            }
        }
        raised.sort_by(|x, y| x.0.cmp(&y.0).then(y.1.total_cmp(&x.1)));
        raised.dedup_by_key(|x| x.0);
        let inc: f64 = raised
            .iter()
            .map(|(t, v)| v - self.composed.get(t).copied().unwrap_or(0.0))
            .sum();
        self.params.composition_weight * inc
    }

    /// Stage B for one triplet seen from camera pose `q` = [x, y, θ]: (present ISC,
    /// expected posterior ISC under the fast single-triplet estimator, views the estimator
    /// rejected summed over the draws). For each of `rescore_samples` draws of (A, B, C)
    /// from the belief: the recorded views (at most `rescore_max_views`) and then `q` are
    /// simulated with [`simulate_views`] (bearing noise `azimuth_sigma`; heading of each
    /// move with noise `heading_sigma`), and fed to the estimator as a host map does (a
    /// rejected view is skipped, so a view from `q` that the estimator rejects is worth
    /// nothing in that draw); the ISC after the last view is averaged over the draws. Present ISC = the host's, else the estimator's mean ISC after the recorded
    /// views, else 0 (no view). The draws, the simulated noise and the estimator seed
    /// depend only on the decision seed and the triplet (common random numbers across
    /// candidates). O(S·V) estimator steps.
    pub fn estimator_posterior(
        &self,
        key: &TripletKey,
        q: [f64; 3],
    ) -> Result<(f64, f64, usize), PlannerError> {
        Ok(self.estimator_idx(self.key_index(key)?, q))
    }

    fn estimator_idx(&self, ix: [usize; 3], q: [f64; 3]) -> (f64, f64, usize) {
        self.extend_prefixes(&self.prefixes(ix), q)
    }

    /// The candidate-independent part of stage B for one triplet: for each draw, the
    /// landmarks drawn from the belief and the estimator fed the (thinned) recorded views,
    /// and the seed of the candidate view's noise. Views the estimator rejects are skipped, as a
    /// host map skips them. O(S·V) estimator steps.
    fn prefixes(&self, ix: [usize; 3]) -> TripletPrefix {
        use rand_distr::Distribution as _;
        let p = self.params;
        let t = sort3(ix[0], ix[1], ix[2]);
        let rec = self.rec.get(&t).copied();
        let all: &[[f64; 2]] = rec.map(|r| r.views.as_slice()).unwrap_or(&[]);
        let views = thin_views(all, p.rescore_max_views.max(1));
        let noise = self.noise();
        let key = [self.ids[ix[0]], self.ids[ix[1]], self.ids[ix[2]]];
        let base = key.iter().fold(mix_seed(p.seed, 0x00B5_7A6E), |h, &id| {
            mix_seed(h, id as u64)
        });
        let draws = (0..p.rescore_samples.max(1))
            .map(|s| {
                let seed = mix_seed(base, s as u64);
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let mut draw = |gs: &LandmarkGauss| {
                    let z0: f64 = StandardNormal.sample(&mut rng);
                    let z1: f64 = StandardNormal.sample(&mut rng);
                    gs.sample(z0, z1)
                };
                let lm = [
                    draw(&self.gauss[ix[0]]),
                    draw(&self.gauss[ix[1]]),
                    draw(&self.gauss[ix[2]]),
                ];
                let centre = [
                    (lm[0][0] + lm[1][0] + lm[2][0]) / 3.0,
                    (lm[0][1] + lm[1][1] + lm[2][1]) / 3.0,
                ];
                // Recorded views keep positions only; the estimator's measurements are all
                // relative to the camera axis, so its direction is a gauge: face the triplet.
                let mut d = DrawPrefix {
                    lm,
                    est: TripletEstimator::new(Method::Fast, noise, p.estimator, mix_seed(seed, 1))
                        .ok(),
                    last: None,
                    failed: 0,
                    seed: mix_seed(seed, 2),
                };
                for v in &views {
                    let pose = [v[0], v[1], (centre[1] - v[1]).atan2(centre[0] - v[0])];
                    if !d.feed(pose, noise, &mut rng) {
                        d.failed += 1;
                    }
                }
                d
            })
            .collect();
        TripletPrefix {
            host: rec.and_then(|r| r.isc),
            draws,
        }
    }

    /// Extend each draw's prefix by the view from `q`: (present ISC, mean ISC after the
    /// view, rejected views). O(S) estimator steps (plus a clone of each prefix).
    fn extend_prefixes(&self, pre: &TripletPrefix, q: [f64; 3]) -> (f64, f64, usize) {
        let noise = self.noise();
        let (mut before, mut after, mut failed) = (0.0, 0.0, 0usize);
        for d in &pre.draws {
            let b0 = d.isc();
            let mut e = d.clone();
            let mut rng = ChaCha8Rng::seed_from_u64(d.seed);
            let accepted = e.feed(q, noise, &mut rng);
            before += b0;
            after += if accepted { e.isc() } else { b0 };
            failed += d.failed + usize::from(!accepted);
        }
        let k = pre.draws.len().max(1) as f64;
        (pre.host.unwrap_or(before / k), after / k, failed)
    }

    fn noise(&self) -> Noise {
        Noise {
            azimuth: self.params.azimuth_sigma,
            heading: self.params.heading_sigma,
        }
    }

    /// Stage B of the two-stage scorer for a batch of candidates, each given as its camera
    /// pose [x, y, θ] and the landmark ids it would see. For every candidate, up to
    /// `rescore_triplets` of the triplets it sees (least known first: lowest present
    /// level, then key; saturated ones skipped) get their expected posterior from
    /// [`GainContext::estimator_posterior`]; the rest keep the stage-A posterior. Observed
    /// gain = Σ max(0, posterior − present); the composed gain is recomputed from the
    /// stage-B posteriors. The recorded views of each distinct triplet are fed to the
    /// estimators once (they do not depend on the candidate); then all (candidate, triplet)
    /// jobs add their view in parallel (rayon) and are collected in order, so the result is
    /// deterministic. O(U·S·V + K·M·S) estimator steps for U distinct triplets.
    pub fn rescore(&self, candidates: &[([f64; 3], &[u32])]) -> Vec<GainTerms> {
        use rayon::prelude::*;
        let seen: Vec<Vec<SeenTriplet>> = candidates
            .par_iter()
            .map(|(q, vis)| self.visible_posteriors([q[0], q[1]], vis))
            .collect();
        let mut jobs: Vec<(usize, usize)> = Vec::new();
        for (ci, st) in seen.iter().enumerate() {
            let mut order: Vec<usize> = (0..st.len())
                .filter(|&k| st[k].present < self.saturation)
                .collect();
            order.sort_by(|&x, &y| {
                self.level(&st[x].t)
                    .total_cmp(&self.level(&st[y].t))
                    .then(st[x].t.cmp(&st[y].t))
            });
            order.truncate(self.params.rescore_triplets);
            jobs.extend(order.into_iter().map(|k| (ci, k)));
        }
        // The recorded-view part is candidate-independent (common random numbers): feed it
        // once per triplet, then extend a copy by each candidate's view.
        let mut uniq: Vec<(Tri, [usize; 3])> = jobs
            .iter()
            .map(|&(ci, k)| (seen[ci][k].t, seen[ci][k].ix))
            .collect();
        uniq.sort_unstable_by_key(|u| u.0);
        uniq.dedup_by_key(|u| u.0);
        let prefixes: Vec<TripletPrefix> = uniq.par_iter().map(|u| self.prefixes(u.1)).collect();
        let results: Vec<(f64, f64, usize)> = jobs
            .par_iter()
            .map(|&(ci, k)| {
                let t = seen[ci][k].t;
                let at = uniq.partition_point(|u| u.0 < t);
                self.extend_prefixes(&prefixes[at], candidates[ci].0)
            })
            .collect();
        let mut stage_b: Vec<Vec<Option<(f64, f64, usize)>>> =
            seen.iter().map(|st| vec![None; st.len()]).collect();
        for (&(ci, k), r) in jobs.iter().zip(results) {
            stage_b[ci][k] = Some(r);
        }
        seen.iter()
            .enumerate()
            .map(|(ci, st)| {
                let mut terms = GainTerms {
                    triplets_seen: st.len(),
                    stage: GainStage::Estimator,
                    ..GainTerms::default()
                };
                let mut changed: Vec<(Tri, f64)> = Vec::new();
                for (k, s) in st.iter().enumerate() {
                    let (present, post) = match stage_b[ci][k] {
                        Some((pr, po, f)) => {
                            terms.triplets_estimated += 1;
                            terms.estimator_failures += f;
                            (pr, po)
                        }
                        None => (s.present, s.post),
                    };
                    terms.observed += (post - present).max(0.0);
                    if post > self.level(&s.t) + 1e-12 {
                        changed.push((s.t, post));
                    }
                }
                terms.composed = self.composed_gain(changed);
                terms
            })
            .collect()
    }
}

/// Stage-B state of one triplet before the candidate's view: one prefix per draw.
#[derive(Clone)]
struct TripletPrefix {
    /// Host-supplied present ISC.
    host: Option<f64>,
    /// Per draw.
    draws: Vec<DrawPrefix>,
}

/// One draw of stage B: landmarks, the estimator after the accepted recorded views, the
/// last accepted camera pose, rejected views and the seed of the candidate view's noise.
#[derive(Clone)]
struct DrawPrefix {
    lm: [[f64; 2]; 3],
    est: Option<TripletEstimator>,
    last: Option<[f64; 3]>,
    failed: usize,
    /// Seed of the candidate view's noise (the same for every candidate).
    seed: u64,
}

impl DrawPrefix {
    /// ISC of the estimate so far (0 before any accepted view).
    fn isc(&self) -> f64 {
        match (&self.est, self.last) {
            (Some(e), Some(_)) => e.distribution().isc(),
            _ => 0.0,
        }
    }

    /// Simulate the view from `pose` (and the heading of the move from the last accepted
    /// pose) and feed it; a rejected view leaves the estimator unchanged. Returns whether
    /// it was accepted. One estimator step.
    fn feed(&mut self, pose: [f64; 3], noise: Noise, rng: &mut ChaCha8Rng) -> bool {
        use rand_distr::Distribution as _;
        let Some(est) = &self.est else {
            return false;
        };
        let view = simulate_views(
            self.lm[0],
            self.lm[1],
            self.lm[2],
            &[pose],
            noise,
            &mut *rng,
        )
        .ok()
        .and_then(|v| v.first().copied());
        let nz: f64 = StandardNormal.sample(&mut *rng);
        let Some(view) = view else {
            return false;
        };
        let mut trial = est.clone();
        if let Some(lp) = self.last {
            let h = (pose[1] - lp[1]).atan2(pose[0] - lp[0]) - lp[2] + noise.heading * nz;
            if trial
                .set_last_heading(qmap::estimate::wrap_angle(h))
                .is_err()
            {
                return false;
            }
        }
        if trial.add_view(view).is_err() {
            return false;
        }
        self.est = Some(trial);
        self.last = Some(pose);
        true
    }
}

/// One triplet in view of a candidate, with its stage-A posterior.
#[derive(Debug, Clone, Copy)]
struct SeenTriplet {
    /// The sorted landmark indices.
    t: Tri,
    /// Landmark indices.
    ix: [usize; 3],
    /// Present ISC.
    present: f64,
    /// Stage-A expected posterior ISC.
    post: f64,
}

/// At most `max` of `views`, evenly spaced, first and last kept, order preserved. O(max).
fn thin_views(views: &[[f64; 2]], max: usize) -> Vec<[f64; 2]> {
    if views.len() <= max {
        return views.to_vec();
    }
    if max == 1 {
        return vec![views[views.len() - 1]];
    }
    let last = (views.len() - 1) as f64;
    (0..max)
        .map(|i| views[((i as f64) * last / (max - 1) as f64).round() as usize])
        .collect()
}

/// A triplet by its three landmark indices, sorted ascending.
type Tri = [usize; 3];

/// The cached present surrogate of one triplet: its ISC, and per outer draw the three
/// landmarks' information sums (prior + recorded views).
struct PreSurrogate {
    isc: f64,
    info: Vec<[([f64; 3], usize); 3]>,
}

/// The sorted triple {i, j, k}.
fn sort3(i: usize, j: usize, k: usize) -> Tri {
    let mut v = [i, j, k];
    v.sort_unstable();
    v
}

/// The three landmark pairs of a sorted triple, each with the remaining landmark.
fn tri_pairs(t: Tri) -> [([usize; 2], usize); 3] {
    [
        ([t[0], t[1]], t[2]),
        ([t[0], t[2]], t[1]),
        ([t[1], t[2]], t[0]),
    ]
}

/// One-step decay-model composition level of every unseen triplet reachable from two known
/// ones sharing a pair (the sparse form of [`composition_levels`], on sorted indices): for
/// each pair (b, w) and each two known triplets {a, b, w}, {d, b, w} on it, the targets
/// {a, b, d} and {a, w, d} get `(1 − α²)·(l₁ + l₂)/2`; each target keeps its best, known
/// triplets are left out. O(Σ_pairs m_p²).
fn sparse_composition_levels(
    pairs: &FxHashMap<[usize; 2], Vec<(usize, f64)>>,
    levels: &FxHashMap<Tri, f64>,
    alpha: f64,
) -> FxHashMap<Tri, f64> {
    let f = 1.0 - alpha * alpha;
    let mut out: FxHashMap<Tri, f64> = FxHashMap::default();
    for (&[b, w], list) in pairs {
        for (x, &(a, l1)) in list.iter().enumerate() {
            for &(d, l2) in &list[x + 1..] {
                let v = f * (l1 + l2) / 2.0;
                for target in [sort3(a, b, d), sort3(a, w, d)] {
                    if levels.get(&target).is_some_and(|l| *l > 0.0) {
                        continue;
                    }
                    let e = out.entry(target).or_insert(0.0);
                    if v > *e {
                        *e = v;
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn sparse_composition_levels_equal_the_dense_reference() {
        use rand::RngExt;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let ids: Vec<u32> = (10..18).collect();
        for _ in 0..20 {
            let mut known: BTreeMap<TripletKey, f64> = BTreeMap::new();
            for i in 0..ids.len() {
                for j in i + 1..ids.len() {
                    for k in j + 1..ids.len() {
                        if rng.random_range(0.0..1.0) < 0.3 {
                            known.insert([ids[i], ids[j], ids[k]], rng.random_range(0.05..1.0));
                        }
                    }
                }
            }
            let dense = composition_levels(&ids, &known, 0.5);
            let ix = |id: u32| (id - 10) as usize;
            let levels: FxHashMap<Tri, f64> = known
                .iter()
                .map(|(k, v)| (sort3(ix(k[0]), ix(k[1]), ix(k[2])), *v))
                .collect();
            let mut pairs: FxHashMap<[usize; 2], Vec<(usize, f64)>> = FxHashMap::default();
            for (&t, &v) in &levels {
                for (p, third) in tri_pairs(t) {
                    pairs.entry(p).or_default().push((third, v));
                }
            }
            let sparse = sparse_composition_levels(&pairs, &levels, 0.5);
            assert_eq!(sparse.len(), dense.len());
            for (k, v) in &dense {
                let s = sparse[&sort3(ix(k[0]), ix(k[1]), ix(k[2]))];
                assert!((s - v).abs() < 1e-12, "{k:?}: {s} vs {v}");
            }
        }
    }

    use super::*;

    #[test]
    fn params_validate_accepts_defaults_and_names_bad_fields() {
        assert!(GainParams::default().validate().is_ok());
        let field_of = |p: GainParams| match p.validate() {
            Err(PlannerError::InvalidParam { field, .. })
            | Err(PlannerError::NonFinite { field }) => field,
            other => panic!("expected a parameter error, got {other:?}"),
        };
        let d = GainParams::default;
        let mut est = EstimatorParams::default();
        est.fast.sigma_scale = -1.0;
        let cases: Vec<(GainParams, &str)> = vec![
            (
                GainParams {
                    azimuth_sigma: 0.0,
                    ..d()
                },
                "azimuth_sigma",
            ),
            (
                GainParams {
                    azimuth_sigma: 4.0,
                    ..d()
                },
                "azimuth_sigma",
            ),
            (
                GainParams {
                    prior_sigma: f64::NAN,
                    ..d()
                },
                "prior_sigma",
            ),
            (
                GainParams {
                    few_view_inflation: [100.0, 0.5],
                    ..d()
                },
                "few_view_inflation[1]",
            ),
            (
                GainParams {
                    outer_samples: 0,
                    ..d()
                },
                "outer_samples",
            ),
            (
                GainParams {
                    inner_samples: 1_000_000_000,
                    ..d()
                },
                "inner_samples",
            ),
            (GainParams { alpha: 1.5, ..d() }, "alpha"),
            (
                GainParams {
                    composition_weight: -0.5,
                    ..d()
                },
                "composition_weight",
            ),
            (
                GainParams {
                    rescore_top: usize::MAX,
                    ..d()
                },
                "rescore_top",
            ),
            (
                GainParams {
                    rescore_samples: 0,
                    ..d()
                },
                "rescore_samples",
            ),
            (
                GainParams {
                    rescore_max_views: 0,
                    ..d()
                },
                "rescore_max_views",
            ),
            (
                GainParams {
                    heading_sigma: -0.1,
                    ..d()
                },
                "heading_sigma",
            ),
            (
                GainParams {
                    min_view_gain: 2.0,
                    ..d()
                },
                "min_view_gain",
            ),
            (
                GainParams {
                    saturation: f64::NEG_INFINITY,
                    ..d()
                },
                "saturation",
            ),
            (
                GainParams {
                    estimator: est,
                    ..d()
                },
                "estimator.fast.sigma_scale",
            ),
        ];
        for (p, want) in cases {
            assert_eq!(field_of(p), want);
        }
        // Stage B off and a single triplet per candidate are valid.
        assert!(
            GainParams {
                rescore_top: 0,
                rescore_triplets: 0,
                ..d()
            }
            .validate()
            .is_ok()
        );
    }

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
    fn a_view_next_to_a_recorded_one_gains_nothing() {
        let p = GainParams::default();
        let l = lms();
        let mut map = TripletMap::new(0.6);
        map.record_view([3.0, -1.0], &[1, 2, 3]);
        map.record_view([3.0, 3.0], &[1, 2, 3]);
        // Closer than the spacing to a recorded view (not only the last): not recorded.
        map.record_view([3.2, -1.1], &[1, 2, 3]);
        assert_eq!(map.records[&[1, 2, 3]].views.len(), 2);
        map.set_isc([1, 2, 3], 0.3).unwrap();
        let ctx = GainContext::new(&l, &map, &p, 6.0);
        let near = ctx.gain([3.2, -1.1], &[1, 2, 3]);
        assert_eq!(near.triplets_seen, 0);
        assert_eq!(near.observed, 0.0);
        let far = ctx.gain([0.5, 4.0], &[1, 2, 3]);
        assert_eq!(far.triplets_seen, 1);
        assert!(far.observed > 0.0, "{far:?}");
        let b = ctx.rescore(&[([3.2, -1.1, 0.0], &[1, 2, 3][..])]);
        assert_eq!(b[0].observed, 0.0);
        // A new place removes at least `min_view_gain` of the remaining uncertainty in
        // stage A, however sure the metric surrogate already is.
        assert!(
            far.observed >= p.min_view_gain * (1.0 - 0.3) - 1e-12,
            "{far:?}"
        );
        let off = GainParams {
            min_view_gain: 0.0,
            ..GainParams::default()
        };
        let ctx0 = GainContext::new(&l, &map, &off, 6.0);
        assert!(ctx0.gain([0.5, 4.0], &[1, 2, 3]).observed <= far.observed + 1e-12);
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
    fn thin_views_keeps_first_and_last_in_order() {
        let v: Vec<[f64; 2]> = (0..10).map(|i| [i as f64, 0.0]).collect();
        assert_eq!(thin_views(&v, 20), v);
        let t = thin_views(&v, 4);
        assert_eq!(t.len(), 4);
        assert_eq!(t[0], v[0]);
        assert_eq!(t[3], v[9]);
        assert!(t.windows(2).all(|w| w[0][0] < w[1][0]));
        assert_eq!(thin_views(&v, 1), vec![v[9]]);
    }

    #[test]
    fn stage_b_gain_is_the_estimator_posterior_minus_present() {
        let p = GainParams {
            composition_weight: 0.0,
            ..GainParams::default()
        };
        let l = lms();
        let mut map = TripletMap::new(0.2);
        map.record_view([3.0, -1.0], &[1, 2, 3]);
        map.record_view([3.5, 0.5], &[1, 2, 3]);
        map.set_isc([1, 2, 3], 0.3).unwrap();
        let ctx = GainContext::new(&l, &map, &p, 6.0);
        let q = [-2.0, 1.0, 0.0];
        let t = ctx.rescore(&[(q, &[1, 2, 3])]);
        let (present, post, _) = ctx.estimator_posterior(&[1, 2, 3], q).unwrap();
        assert_eq!(present, 0.3);
        assert_eq!(t[0].stage, GainStage::Estimator);
        assert_eq!(t[0].triplets_estimated, 1);
        assert!((t[0].observed - (post - present).max(0.0)).abs() < 1e-12);
        assert!(ctx.estimator_posterior(&[1, 2, 9], q).is_err());
        // Cap of zero triplets: the stage-A posteriors are kept.
        let p0 = GainParams {
            rescore_triplets: 0,
            ..p.clone()
        };
        let ctx0 = GainContext::new(&l, &map, &p0, 6.0);
        let t0 = ctx0.rescore(&[(q, &[1, 2, 3])]);
        let a = ctx0.gain([q[0], q[1]], &[1, 2, 3]);
        assert_eq!(t0[0].triplets_estimated, 0);
        assert!((t0[0].observed - a.observed).abs() < 1e-12);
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
