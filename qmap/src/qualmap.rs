//! The explorer's qualitative map: one incremental single-triplet estimator per canonical
//! triplet fed with keyframe views as they arrive, and composition to the triplets never
//! seen together, on a `crate::graph::TripletGraph`.
//!
//! **Views.** A keyframe is the robot's pose estimate (with its covariance) and the
//! azimuths (and, from a depth camera, ranges) of every landmark the camera saw there. A canonical triplet `[a, b, c]` (`a < b < c`, AB:C) pools the
//! keyframes that see all three, keeping one only if its pose is at least `min_baseline`
//! from every pooled pose (a covering of the places it was seen from, at most
//! `crate::estimate::MAX_VIEWS`). The estimate uses up to `max_views` of them chosen by
//! farthest-point sampling (the first pooled view, then repeatedly the one farthest from
//! those chosen), in the order they were taken: spread-out views triangulate C far better
//! than the first few along the path. The heading of each chosen view is the direction
//! to the next chosen pose in its camera frame (`atan2` of the later position in the
//! earlier pose's frame).
//!
//! **Estimator.** With `refine` on (the default) and at least three chosen views, the
//! triplet is solved jointly. With `pose_priors` (the default) the keyframe pose
//! estimates count as measurements with their filter covariance (plus the floors
//! `pose_floor_m`, `pose_floor_deg`), and with `ranges` (the default, where every chosen
//! view has them) so do the depth camera's ranges to A, B and C:
//! `crate::refine::refine_triplet_posed` solves for the poses and the three landmarks and
//! samples the joint Laplace posterior. With `pose_priors` off, `crate::refine::refine_triplet`
//! uses the bearings and headings only (the seed's camera-only model; the pose estimates
//! just start the solver). The office's triplets, for example, are seen together only
//! through doorways, from a cone a metre or two wide several metres from the far
//! landmark, which leaves a C near a boundary poorly determined even with many views.
//! Where the refinement refuses (rays too parallel to start, views that do not determine
//! C, contradictory views) the triplet keeps its previous estimate, if any, and waits for
//! better views; with `chain_fallback` the chain estimator `method` of `crate::estimate`
//! answers instead (off by default: on such view sets it is confidently wrong; the README
//! gives the figures). With `refine` off the chain
//! method is used throughout. A triplet is re-estimated only when its chosen views change;
//! the triplets touched by one keyframe are estimated in parallel (each with its own seed,
//! so the result does not depend on the thread count).
//!
//! **The kept graph (co-visibility neighbourhood).** Two landmarks are co-visible when a
//! keyframe saw both; each landmark keeps as neighbours the `neighbours` (default 16)
//! landmarks it was seen together with in the most keyframes (ties to the lower id), and
//! a pair is kept when either end keeps it (kept pairs are never dropped). The graph's
//! nodes are the observed triplets and every canonical triplet whose three pairs are kept
//! (the triangles of the kept pairs): with a bounded number of neighbours per landmark
//! this grows linearly with the number of landmarks, where the seed's full graph
//! (`dense`) holds all `n(n−1)(n−2)/6` triplets and `O(n⁴)` factors.
//!
//! **Composition.** Observed triplets carry their estimate; the graph's automatic
//! composition factors (AB:C, BC:D → AB:D) join the nodes, and the greedy single pass (or
//! another `crate::graph::Method`) gives a marginal for every node: nodes not reached by
//! any factor chain from an observed one stay unknown (no estimate). With `incremental`
//! (the default) a propagation recomputes only the nodes within `repropagate_hops` factor
//! steps of an observation that changed or of a new node, and pins the other composed
//! marginals as evidence.
//!
//! **Queries.** [`QualMap::query`] answers any canonical triplet of landmarks seen: from
//! the kept graph when it holds it, else by composing along short chains on a small local
//! graph (the three landmarks, those on the shortest kept co-visibility paths between
//! them, then the landmarks most of those keep as neighbours, at most `query_landmarks`;
//! the kept estimates among them as evidence; one greedy pass), cached until the next
//! propagation.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Mutex;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dist::Dist;
use crate::error::QmapError;
use crate::estimate::{EstimatorParams, Method as EstMethod, Noise, View, estimate, wrap_angle};
use crate::graph::{GraphParams, Method as PropMethod, TripletGraph, TripletId};
use crate::refine::{PosePrior, RefineParams, refine_triplet, refine_triplet_posed};

/// Where a triplet's estimate came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum Source {
    /// Estimated from the robot's own views of the three landmarks.
    Observed,
    /// Predicted by composition from other triplets.
    Composed,
}

/// One entry of the qualitative map as reported (e.g. in a run record).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// Triplet `[a, b, c]` (AB:C).
    pub id: [u32; 3],
    /// Distribution over the 20 states (index 0 = state 1).
    pub p: Vec<f64>,
    /// Observed or composed.
    pub source: Source,
}

/// Parameters of the qualitative map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QualMapParams {
    /// Single-triplet chain method used live when `refine` is off (or refuses, with
    /// `chain_fallback`).
    pub method: EstMethod,
    /// Solve each triplet jointly with `crate::refine` (Laplace posterior).
    pub refine: bool,
    /// Parameters of the joint refinement.
    pub refine_params: RefineParams,
    /// With `refine`: run the chain `method` on the views the refinement refuses (see the
    /// module documentation; off by default).
    pub chain_fallback: bool,
    /// Azimuth noise assumed by the estimator (degrees; an exploration run replaces it by
    /// the sensor's with `noise_from_sensor`).
    pub azimuth_noise_deg: f64,
    /// Heading noise assumed by the estimator (degrees; not used with `pose_priors`, whose
    /// poses carry the relative motion).
    pub heading_noise_deg: f64,
    /// Views one estimate uses at most (farthest-point sample of the pooled views).
    pub max_views: usize,
    /// Minimum distance from a new view's pose to every pooled view of the triplet (m).
    pub min_baseline: f64,
    /// Views a triplet needs before its estimate counts as observed (three views
    /// determine C; fewer leave a one-parameter family).
    pub min_views: usize,
    /// With `refine`: use the keyframe pose estimates as measurements (priors with their
    /// covariance, `crate::refine::refine_triplet_posed`) instead of only to start the
    /// solver. A navigation stack knows its camera's metric motion, not just the heading
    /// of each move as a monocular camera would.
    pub pose_priors: bool,
    /// Standard deviation (m) added in quadrature to each keyframe's position covariance
    /// (and assumed alone where a keyframe comes without one): a guard against a filter's
    /// over-confidence and against the correlations between keyframe poses the priors
    /// leave out.
    pub pose_floor_m: f64,
    /// The same floor for the heading (degrees).
    pub pose_floor_deg: f64,
    /// With `pose_priors`: use the measured range to each landmark as well, where every
    /// chosen view of a triplet has all three (a depth camera).
    pub ranges: bool,
    /// Range noise assumed by the estimator (m).
    #[serde(alias = "range_noise_m")]
    pub range_noise: f64,
    /// In an exploration run: replace `azimuth_noise_deg` and `range_noise` by the
    /// world's sensor noise (the robot knows its sensor, as its filter does).
    pub noise_from_sensor: bool,
    /// Whether to compose unseen triplets.
    pub compose: bool,
    /// Residual tolerance scale of the fast method (`qmap` `fast.sigma_scale`).
    pub fast_sigma_scale: f64,
    /// Keep every canonical triplet of the landmarks seen in the graph (the seed's full
    /// graph: `O(n³)` nodes and `O(n⁴)` composition factors). Off by default: the graph
    /// keeps the co-visibility neighbourhood (see the module documentation) and
    /// [`QualMap::query`] answers the other triplets on demand.
    pub dense: bool,
    /// Co-visibility neighbours each landmark keeps (the landmarks seen together with it in
    /// the most keyframes); the kept triplets are the triangles of the kept pairs.
    pub neighbours: usize,
    /// Re-propagate only the part of the graph that changed: the nodes within
    /// `repropagate_hops` factor steps of a triplet whose observed estimate changed or of a
    /// new node; the other composed triplets keep their marginals, pinned as evidence.
    /// With the greedy method only (the others always run on the whole graph).
    pub incremental: bool,
    /// Factor steps around a change that [`QualMapParams::incremental`] re-propagates.
    pub repropagate_hops: usize,
    /// Landmarks at most in the local graph that answers one [`QualMap::query`] of a
    /// triplet outside the kept graph (its three landmarks and those on the shortest
    /// co-visibility paths between them).
    pub query_landmarks: usize,
}

impl Default for QualMapParams {
    fn default() -> Self {
        QualMapParams {
            method: EstMethod::Fast,
            refine: true,
            refine_params: RefineParams::default(),
            chain_fallback: false,
            azimuth_noise_deg: 1.0,
            heading_noise_deg: 3.0,
            max_views: 20,
            min_baseline: 0.6,
            min_views: 4,
            pose_priors: true,
            pose_floor_m: 0.02,
            pose_floor_deg: 0.5,
            ranges: true,
            range_noise: 0.02,
            noise_from_sensor: true,
            compose: true,
            fast_sigma_scale: 1.0,
            dense: false,
            neighbours: 16,
            incremental: true,
            repropagate_hops: 3,
            query_landmarks: 12,
        }
    }
}

impl QualMapParams {
    /// Check every field; returns the chain estimator's parameters these imply.
    pub fn validate(&self) -> Result<EstimatorParams, QmapError> {
        if self.max_views < 1 || self.max_views > crate::estimate::MAX_VIEWS {
            return Err(QmapError::param("qualmap.max_views", "must be in 1..=64"));
        }
        if self.min_views < 1 {
            return Err(QmapError::param("qualmap.min_views", "must be at least 1"));
        }
        if !(2..=64).contains(&self.neighbours) {
            return Err(QmapError::param("qualmap.neighbours", "must be in 2..=64"));
        }
        if self.repropagate_hops > 16 {
            return Err(QmapError::param(
                "qualmap.repropagate_hops",
                "must be at most 16",
            ));
        }
        if !(3..=12).contains(&self.query_landmarks) {
            return Err(QmapError::param(
                "qualmap.query_landmarks",
                "must be in 3..=12",
            ));
        }
        if !(self.min_baseline.is_finite() && self.min_baseline >= 0.0) {
            return Err(QmapError::param(
                "qualmap.min_baseline",
                "must be non-negative and finite",
            ));
        }
        for (f, v) in [
            ("qualmap.azimuth_noise_deg", self.azimuth_noise_deg),
            ("qualmap.heading_noise_deg", self.heading_noise_deg),
            ("qualmap.pose_floor_m", self.pose_floor_m),
            ("qualmap.pose_floor_deg", self.pose_floor_deg),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(QmapError::param(f, "must be non-negative and finite"));
            }
        }
        if !(self.range_noise.is_finite() && self.range_noise > 0.0) {
            return Err(QmapError::param(
                "qualmap.range_noise",
                "must be a finite number > 0",
            ));
        }
        let mut est_params = EstimatorParams::default();
        est_params.fast.sigma_scale = self.fast_sigma_scale;
        est_params.validate().map_err(|e| match e {
            QmapError::InvalidParam { reason, .. } => {
                QmapError::param("qualmap.fast_sigma_scale", reason)
            }
            other => other,
        })?;
        self.refine_params.validate().map_err(|e| match e {
            QmapError::InvalidParam { field, reason } => QmapError::param(
                format!(
                    "qualmap.refine_params.{}",
                    field.strip_prefix("refine.").unwrap_or(&field)
                ),
                reason,
            ),
            other => other,
        })?;
        Ok(est_params)
    }
}

/// One estimation job: the triplet, its chosen views, their pose estimates, their ranges
/// (when every chosen view has them), its seed.
type Job = (
    TripletId,
    Vec<View>,
    Vec<PosePrior>,
    Option<Vec<[f64; 3]>>,
    u64,
);

/// One pooled view of a triplet: the keyframe pose estimate and the three azimuths.
#[derive(Debug, Clone, Copy)]
struct Pooled {
    pose: [f64; 3],
    /// The pose's covariance, floors included.
    cov: [[f64; 3]; 3],
    az: [f64; 3],
    /// Ranges to the three landmarks, when measured.
    range: Option<[f64; 3]>,
}

#[derive(Debug, Clone)]
struct TripletTrack {
    pool: Vec<Pooled>,
    /// Pool indices of the views behind the current estimate.
    chosen: Vec<usize>,
    seed: u64,
}

/// Farthest-point sample of at most `k` of `items` by their planar position `xy`: the
/// first item, then repeatedly the one farthest from those chosen (ties to the earlier
/// one, items at distance 0 never), returned in input order. `O(k · n)`.
pub fn farthest_point_sample<T>(items: &[T], k: usize, xy: impl Fn(&T) -> [f64; 2]) -> Vec<usize> {
    if items.is_empty() || k == 0 {
        return Vec::new();
    }
    let pts: Vec<[f64; 2]> = items.iter().map(xy).collect();
    let d2 = |a: &[f64; 2], b: &[f64; 2]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
    let mut chosen = vec![0];
    let mut near: Vec<f64> = pts.iter().map(|p| d2(p, &pts[0])).collect();
    while chosen.len() < k.min(pts.len()) {
        let mut best = None;
        let mut bd = 0.0;
        for (i, &d) in near.iter().enumerate() {
            if d > bd {
                bd = d;
                best = Some(i);
            }
        }
        let Some(b) = best else { break };
        chosen.push(b);
        for (i, p) in pts.iter().enumerate() {
            near[i] = near[i].min(d2(p, &pts[b]));
        }
    }
    chosen.sort_unstable();
    chosen
}

/// Farthest-point sample of at most `k` pool entries by pose position (first entry
/// first), returned in pool order. `O(k · n)`.
fn farthest_points(pool: &[Pooled], k: usize) -> Vec<usize> {
    farthest_point_sample(pool, k, |p| [p.pose[0], p.pose[1]])
}

/// The estimator input of the chosen views: azimuths, and the heading to the next chosen
/// pose in each camera frame.
fn chosen_views(
    pool: &[Pooled],
    chosen: &[usize],
) -> (Vec<View>, Vec<PosePrior>, Option<Vec<[f64; 3]>>) {
    let ranges: Option<Vec<[f64; 3]>> = chosen.iter().map(|&i| pool[i].range).collect();
    let poses: Vec<PosePrior> = chosen
        .iter()
        .map(|&i| PosePrior {
            pose: pool[i].pose,
            cov: pool[i].cov,
        })
        .collect();
    let views = chosen
        .iter()
        .enumerate()
        .map(|(j, &i)| {
            let p = pool[i];
            let heading = poses.get(j + 1).map(|q| {
                let (dx, dy) = (q.pose[0] - p.pose[0], q.pose[1] - p.pose[1]);
                wrap_angle(dy.atan2(dx) - p.pose[2])
            });
            View {
                a: p.az[0],
                b: p.az[1],
                c: p.az[2],
                heading,
            }
        })
        .collect();
    (views, poses, ranges)
}

/// The qualitative map (see the module documentation).
#[derive(Debug, Clone)]
pub struct QualMap {
    params: QualMapParams,
    est_params: EstimatorParams,
    seed: u64,
    tracks: BTreeMap<TripletId, TripletTrack>,
    observed: BTreeMap<TripletId, Dist>,
    composed: BTreeMap<TripletId, Dist>,
    landmarks: BTreeSet<u32>,
    graph: TripletGraph,
    failures: usize,
    keyframes: Vec<([f64; 3], Vec<u32>)>,
    /// `covis[a][b]`: keyframes that saw both `a` and `b` (both directions stored).
    covis: BTreeMap<u32, BTreeMap<u32, u32>>,
    /// Kept co-visibility pairs, as adjacency sets.
    adj: BTreeMap<u32, BTreeSet<u32>>,
    /// Observed triplets whose estimate changed since the last propagation.
    changed_obs: BTreeSet<TripletId>,
    /// Answers of [`QualMap::query`] since the last propagation.
    cache: QueryCache,
}

/// The cache of [`QualMap::query`] answers (cloning a map clones its answers).
#[derive(Debug, Default)]
struct QueryCache(Mutex<BTreeMap<TripletId, Option<Dist>>>);

impl Clone for QueryCache {
    fn clone(&self) -> Self {
        let inner = self.0.lock().map(|c| c.clone()).unwrap_or_default();
        QueryCache(Mutex::new(inner))
    }
}

impl QualMap {
    /// An empty map. `seed` seeds the estimators (each triplet derives its own).
    pub fn new(params: QualMapParams, seed: u64) -> Result<QualMap, QmapError> {
        let est_params = params.validate()?;
        Ok(QualMap {
            params,
            est_params,
            seed,
            tracks: BTreeMap::new(),
            observed: BTreeMap::new(),
            composed: BTreeMap::new(),
            landmarks: BTreeSet::new(),
            graph: TripletGraph::new(GraphParams::default()),
            failures: 0,
            keyframes: Vec::new(),
            covis: BTreeMap::new(),
            adj: BTreeMap::new(),
            changed_obs: BTreeSet::new(),
            cache: QueryCache::default(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &QualMapParams {
        &self.params
    }

    /// Add one keyframe: the camera pose estimate `[x, y, θ]` and the measured azimuth
    /// of every landmark seen there (id → rad). Returns the triplets whose estimate
    /// changed. `O(k³ · estimator)` for `k` landmarks seen.
    ///
    /// Without a covariance, the pose priors (on by default) take the pose as known to
    /// the floors `pose_floor_m` and `pose_floor_deg` alone: pass the filter's covariance
    /// with [`QualMap::add_keyframe_with_covariance`], or turn `pose_priors` off for rough
    /// poses such as raw odometry.
    pub fn add_keyframe(
        &mut self,
        pose: [f64; 3],
        azimuths: &BTreeMap<u32, f64>,
    ) -> Result<Vec<TripletId>, QmapError> {
        self.add_keyframe_with_covariance(pose, [[0.0; 3]; 3], azimuths, &BTreeMap::new())
    }

    /// [`QualMap::add_keyframe`] with the pose estimate's covariance (row-major, x, y, θ),
    /// which the pose priors use (see [`QualMapParams::pose_priors`]; the floors are added
    /// to it), and the measured range to any of the landmarks seen (id → m; see
    /// [`QualMapParams::ranges`]). Errors on a non-finite covariance or a non-finite or
    /// negative range.
    pub fn add_keyframe_with_covariance(
        &mut self,
        pose: [f64; 3],
        cov: [[f64; 3]; 3],
        azimuths: &BTreeMap<u32, f64>,
        ranges: &BTreeMap<u32, f64>,
    ) -> Result<Vec<TripletId>, QmapError> {
        if !cov.iter().flatten().all(|v| v.is_finite()) {
            return Err(QmapError::param(
                "keyframe covariance",
                "must be finite numbers",
            ));
        }
        if let Some((id, r)) = ranges.iter().find(|(_, r)| !(r.is_finite() && **r >= 0.0)) {
            return Err(QmapError::param(
                format!("keyframe range of landmark {id}"),
                format!("must be a finite number >= 0 (got {r})"),
            ));
        }
        let mut cov = cov;
        cov[0][0] += self.params.pose_floor_m.powi(2);
        cov[1][1] += self.params.pose_floor_m.powi(2);
        cov[2][2] += self.params.pose_floor_deg.to_radians().powi(2);
        self.keyframes
            .push((pose, azimuths.keys().copied().collect()));
        for &id in azimuths.keys() {
            if self.landmarks.insert(id) {
                self.graph.add_landmark(id);
                if self.params.compose && self.params.dense {
                    // Canonical nodes among the landmarks known so far.
                    let known: Vec<u32> = self.landmarks.iter().copied().collect();
                    for i in 0..known.len() {
                        for j in (i + 1)..known.len() {
                            let mut t = [known[i], known[j], id];
                            t.sort_unstable();
                            if t[0] != t[1] && t[1] != t[2] && !self.graph.contains(t) {
                                self.graph.add_node(t)?;
                            }
                        }
                    }
                }
            }
        }
        let ids: Vec<u32> = azimuths.keys().copied().collect();
        if self.params.compose && !self.params.dense {
            self.grow_neighbourhood(&ids)?;
        }
        // Pool the view in every triplet it sees; collect the triplets whose chosen views
        // changed.
        let mut dirty: Vec<TripletId> = Vec::new();
        for i in 0..ids.len() {
            for j in (i + 1)..ids.len() {
                for k in (j + 1)..ids.len() {
                    let t = [ids[i], ids[j], ids[k]];
                    let base = self.seed;
                    let track = self.tracks.entry(t).or_insert_with(|| TripletTrack {
                        pool: Vec::new(),
                        chosen: Vec::new(),
                        seed: base.wrapping_mul(0x9E37_79B9_7F4A_7C15)
                            ^ ((t[0] as u64) << 42 | (t[1] as u64) << 21 | t[2] as u64),
                    });
                    if track.pool.len() >= crate::estimate::MAX_VIEWS {
                        continue;
                    }
                    let far = track.pool.iter().all(|p| {
                        (p.pose[0] - pose[0]).hypot(p.pose[1] - pose[1]) >= self.params.min_baseline
                    });
                    if !far {
                        continue;
                    }
                    track.pool.push(Pooled {
                        pose,
                        cov,
                        az: [azimuths[&t[0]], azimuths[&t[1]], azimuths[&t[2]]],
                        range: match (ranges.get(&t[0]), ranges.get(&t[1]), ranges.get(&t[2])) {
                            (Some(&r0), Some(&r1), Some(&r2)) => Some([r0, r1, r2]),
                            _ => None,
                        },
                    });
                    let chosen = farthest_points(&track.pool, self.params.max_views);
                    if chosen != track.chosen {
                        track.chosen = chosen;
                        if track.chosen.len() >= self.params.min_views {
                            dirty.push(t);
                        }
                    }
                }
            }
        }
        // Estimate the changed triplets in parallel (deterministic: per-triplet seeds).
        let noise = Noise::from_deg(self.params.azimuth_noise_deg, self.params.heading_noise_deg);
        let (params, est_params) = (self.params, self.est_params);
        let jobs: Vec<Job> = dirty
            .iter()
            .map(|t| {
                let tr = &self.tracks[t];
                let (v, p, r) = chosen_views(&tr.pool, &tr.chosen);
                (*t, v, p, r, tr.seed)
            })
            .collect();
        let results: Vec<(TripletId, Option<Dist>)> = jobs
            .into_par_iter()
            .map(|(t, views, poses, ranges, seed)| {
                let refined = if params.refine && params.pose_priors {
                    let rg = ranges.as_deref().filter(|_| params.ranges);
                    let rr = refine_triplet_posed(
                        &views,
                        &poses,
                        rg,
                        noise,
                        params.range_noise,
                        &params.refine_params,
                        seed,
                    );
                    rr.ok().map(|r| r.distribution)
                } else if params.refine {
                    let rough: Vec<[f64; 3]> = poses.iter().map(|p| p.pose).collect();
                    refine_triplet(&views, &rough, noise, &params.refine_params, seed)
                        .ok()
                        .map(|r| r.distribution)
                } else {
                    None
                };
                let d = if params.refine && !params.chain_fallback {
                    refined
                } else {
                    refined.or_else(|| {
                        estimate(&views, params.method, noise, &est_params, seed)
                            .ok()
                            .map(|e| e.distribution)
                    })
                };
                (t, d)
            })
            .collect();
        let mut changed = Vec::new();
        for (t, d) in results {
            match d {
                Some(d) => {
                    self.observed.insert(t, d);
                    self.composed.remove(&t);
                    self.changed_obs.insert(t);
                    changed.push(t);
                }
                // Both estimators refused these views (degenerate geometry): keep the
                // previous estimate, if any, and wait for better views.
                None => self.failures += 1,
            }
        }
        Ok(changed)
    }

    /// Count the co-visibility of the landmarks of one keyframe and keep, for each of
    /// them, its `neighbours` most co-visible landmarks (ties to the lower id); every pair
    /// newly kept adds the triangles it closes as graph nodes. Kept pairs and nodes are
    /// never dropped. `O(k² + k·d log d + new pairs · d)` for `k` landmarks seen and `d`
    /// co-visible landmarks each.
    fn grow_neighbourhood(&mut self, ids: &[u32]) -> Result<(), QmapError> {
        for i in 0..ids.len() {
            for j in (i + 1)..ids.len() {
                let (a, b) = (ids[i], ids[j]);
                *self.covis.entry(a).or_default().entry(b).or_insert(0) += 1;
                *self.covis.entry(b).or_default().entry(a).or_insert(0) += 1;
            }
        }
        let mut new_pairs: Vec<(u32, u32)> = Vec::new();
        for &a in ids {
            let mut partners: Vec<(u32, u32)> = self
                .covis
                .get(&a)
                .into_iter()
                .flatten()
                .map(|(&b, &c)| (b, c))
                .collect();
            partners.sort_by(|p, q| q.1.cmp(&p.1).then(p.0.cmp(&q.0)));
            for &(b, _) in partners.iter().take(self.params.neighbours) {
                if self.adj.entry(a).or_default().insert(b) {
                    self.adj.entry(b).or_default().insert(a);
                    new_pairs.push((a.min(b), a.max(b)));
                }
            }
        }
        for (a, b) in new_pairs {
            let common: Vec<u32> = match (self.adj.get(&a), self.adj.get(&b)) {
                (Some(x), Some(y)) => x.intersection(y).copied().collect(),
                _ => Vec::new(),
            };
            for c in common {
                let mut t = [a, b, c];
                t.sort_unstable();
                if !self.graph.contains(t) {
                    self.graph.add_node(t)?;
                }
            }
        }
        Ok(())
    }

    /// Recompute the composed estimates of the unobserved triplets with `method`.
    ///
    /// With [`QualMapParams::incremental`] and the greedy method, only the nodes within
    /// `repropagate_hops` factor steps of a changed observed estimate or of a node added
    /// since the last call are recomputed; the other composed marginals are pinned as
    /// evidence (the rest of the graph costs one pass over its factors). Otherwise, and on
    /// the first call, the whole graph. `O(propagation of the changed part)`.
    pub fn propagate(&mut self, method: &PropMethod) -> Result<(), QmapError> {
        if let Ok(mut c) = self.cache.0.lock() {
            c.clear();
        }
        if !self.params.compose || self.observed.is_empty() {
            self.composed.clear();
            self.changed_obs.clear();
            return Ok(());
        }
        for id in &self.changed_obs {
            if let Some(d) = self.observed.get(id) {
                self.graph.observe(*id, Some(d.clone()))?;
            }
        }
        let incremental = self.params.incremental
            && matches!(method, PropMethod::Greedy)
            && !self.composed.is_empty();
        if !incremental {
            for (id, d) in &self.observed {
                self.graph.observe(*id, Some(d.clone()))?;
            }
            self.changed_obs.clear();
            self.composed.clear();
            let m = self.graph.propagate(method)?;
            for (v, id) in m.ids.iter().enumerate() {
                if !m.observed[v] && m.reached[v] && !self.observed.contains_key(id) {
                    self.composed.insert(*id, m.dists[v].clone());
                }
            }
            return Ok(());
        }
        // Seeds: changed observations and nodes with no marginal yet.
        let mut seeds: Vec<TripletId> = std::mem::take(&mut self.changed_obs).into_iter().collect();
        seeds.extend(
            self.graph
                .node_ids()
                .into_iter()
                .filter(|id| !self.observed.contains_key(id) && !self.composed.contains_key(id)),
        );
        let region: BTreeSet<TripletId> = self
            .graph
            .neighbourhood(&seeds, self.params.repropagate_hops)
            .into_iter()
            .collect();
        let pinned: Vec<(TripletId, Dist)> = self
            .composed
            .iter()
            .filter(|(id, _)| !region.contains(*id))
            .map(|(id, d)| (*id, d.clone()))
            .collect();
        let m = self.graph.propagate_with(method, &pinned)?;
        for (v, id) in m.ids.iter().enumerate() {
            if !region.contains(id) || self.observed.contains_key(id) {
                continue;
            }
            if m.reached[v] && !m.observed[v] {
                self.composed.insert(*id, m.dists[v].clone());
            } else {
                self.composed.remove(id);
            }
        }
        Ok(())
    }

    /// The estimate of any canonical triplet `[a, b, c]` (`a < b < c`) of landmarks seen:
    /// the kept one where the graph has it, else composed on demand along short chains —
    /// a local graph over the three landmarks, those on the shortest kept co-visibility
    /// paths between them, and then the landmarks kept as neighbours by the most of those
    /// already chosen (at most `query_landmarks` in all), every
    /// canonical triplet of them a node, the kept estimates among them as evidence, one
    /// greedy pass. `None` when no chain reaches it. Answers are cached until the next
    /// [`QualMap::propagate`]. Errors on a triplet that is not canonical (two equal or
    /// unsorted ids). `O(1)` for a kept triplet; `O(q⁴)` compositions for `q` local
    /// landmarks otherwise.
    pub fn query(&self, id: TripletId) -> Result<Option<(Dist, Source)>, QmapError> {
        if !(id[0] < id[1] && id[1] < id[2]) {
            return Err(QmapError::param(
                format!("triplet {id:?}"),
                "must be canonical: three distinct ids in ascending order",
            ));
        }
        if let Some((d, s)) = self.get(id) {
            return Ok(Some((d.clone(), s)));
        }
        if !self.params.compose || id.iter().any(|l| !self.landmarks.contains(l)) {
            return Ok(None);
        }
        if let Some(hit) = self.cache.0.lock().ok().and_then(|c| c.get(&id).cloned()) {
            return Ok(hit.map(|d| (d, Source::Composed)));
        }
        let mut local: BTreeSet<u32> = id.iter().copied().collect();
        for (x, y) in [(id[0], id[1]), (id[1], id[2]), (id[0], id[2])] {
            if let Some(path) = self.covis_path(x, y) {
                for l in path {
                    if local.len() >= self.params.query_landmarks {
                        break;
                    }
                    local.insert(l);
                }
            }
        }
        // Fill up with the landmarks kept as neighbours by the most of those chosen.
        while local.len() < self.params.query_landmarks {
            let mut score: BTreeMap<u32, usize> = BTreeMap::new();
            for l in &local {
                for &m in self.adj.get(l).into_iter().flatten() {
                    if !local.contains(&m) {
                        *score.entry(m).or_insert(0) += 1;
                    }
                }
            }
            let Some((&best, _)) = score.iter().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)))
            else {
                break;
            };
            local.insert(best);
        }
        let ls: Vec<u32> = local.into_iter().collect();
        let mut g = TripletGraph::new(GraphParams::default());
        for i in 0..ls.len() {
            for j in (i + 1)..ls.len() {
                for k in (j + 1)..ls.len() {
                    let t = [ls[i], ls[j], ls[k]];
                    let known = self.get(t).map(|(d, _)| d.clone());
                    g.observe(t, known)?;
                }
            }
        }
        let answer = if g.estimate(id)?.is_some() {
            g.estimate(id)?.cloned()
        } else {
            let m = g.propagate(&PropMethod::Greedy)?;
            let v = m.ids.iter().position(|t| *t == id);
            v.filter(|&v| m.reached[v]).map(|v| m.dists[v].clone())
        };
        if let Ok(mut c) = self.cache.0.lock() {
            c.insert(id, answer.clone());
        }
        Ok(answer.map(|d| (d, Source::Composed)))
    }

    /// The landmarks strictly between `a` and `b` on a shortest path of kept
    /// co-visibility pairs (ties to lower ids), `None` when none joins them. `O(V + E)`.
    fn covis_path(&self, a: u32, b: u32) -> Option<Vec<u32>> {
        if a == b {
            return Some(Vec::new());
        }
        let mut prev: BTreeMap<u32, u32> = BTreeMap::new();
        let mut queue = std::collections::VecDeque::from([a]);
        prev.insert(a, a);
        while let Some(x) = queue.pop_front() {
            if x == b {
                break;
            }
            for &y in self.adj.get(&x).into_iter().flatten() {
                if let std::collections::btree_map::Entry::Vacant(e) = prev.entry(y) {
                    e.insert(x);
                    queue.push_back(y);
                }
            }
        }
        if !prev.contains_key(&b) {
            return None;
        }
        let mut path = Vec::new();
        let mut x = prev[&b];
        while x != a {
            path.push(x);
            x = prev[&x];
        }
        path.reverse();
        Some(path)
    }

    /// Kept co-visibility pairs (`a < b`), the neighbourhood the graph is built on.
    pub fn kept_pairs(&self) -> usize {
        self.adj.values().map(BTreeSet::len).sum::<usize>() / 2
    }

    /// The estimate of a triplet (observed first, else composed).
    pub fn get(&self, id: TripletId) -> Option<(&Dist, Source)> {
        if let Some(d) = self.observed.get(&id) {
            return Some((d, Source::Observed));
        }
        self.composed.get(&id).map(|d| (d, Source::Composed))
    }

    /// Number of views pooled for a triplet (each at least `min_baseline` from the others).
    pub fn views(&self, id: TripletId) -> usize {
        self.tracks.get(&id).map_or(0, |t| t.pool.len())
    }

    /// Number of views behind a triplet's current estimate.
    pub fn chosen_views(&self, id: TripletId) -> usize {
        self.tracks.get(&id).map_or(0, |t| t.chosen.len())
    }

    /// Observed triplets and their distributions.
    pub fn observed(&self) -> &BTreeMap<TripletId, Dist> {
        &self.observed
    }

    /// Composed triplets and their distributions.
    pub fn composed(&self) -> &BTreeMap<TripletId, Dist> {
        &self.composed
    }

    /// The triplet graph (canonical nodes of the landmarks seen, observed estimates set
    /// as of the last [`QualMap::propagate`]).
    pub fn graph(&self) -> &TripletGraph {
        &self.graph
    }

    /// Landmarks seen at least once, sorted.
    pub fn landmarks(&self) -> Vec<u32> {
        self.landmarks.iter().copied().collect()
    }

    /// Every keyframe so far: pose estimate and the landmark ids seen.
    pub fn keyframes(&self) -> &[([f64; 3], Vec<u32>)] {
        &self.keyframes
    }

    /// Estimates refused by both estimators (degenerate view sets) so far.
    pub fn rejected_views(&self) -> usize {
        self.failures
    }

    /// All estimates, canonical ids in lexicographic order.
    pub fn estimates(&self) -> Vec<Estimate> {
        let mut out: Vec<Estimate> = self
            .observed
            .iter()
            .map(|(id, d)| Estimate {
                id: *id,
                p: d.probs().to_vec(),
                source: Source::Observed,
            })
            .chain(self.composed.iter().map(|(id, d)| Estimate {
                id: *id,
                p: d.probs().to_vec(),
                source: Source::Composed,
            }))
            .collect();
        out.sort_by_key(|e| e.id);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pooled(x: f64, y: f64) -> Pooled {
        Pooled {
            pose: [x, y, 0.0],
            cov: [[0.0; 3]; 3],
            az: [0.0; 3],
            range: None,
        }
    }

    #[test]
    fn farthest_points_spread_and_keep_order() {
        let pool: Vec<Pooled> = (0..21).map(|i| pooled(i as f64 * 0.5, 0.0)).collect();
        let c = farthest_points(&pool, 3);
        // First, last, then the middle one.
        assert_eq!(c, vec![0, 10, 20]);
        assert_eq!(farthest_points(&pool, 50).len(), 21);
        assert!(farthest_points(&[], 4).is_empty());
    }

    /// Azimuths of every landmark from a pose (noiseless).
    fn azimuths(pose: [f64; 3], lms: &[(u32, [f64; 2])]) -> BTreeMap<u32, f64> {
        lms.iter()
            .map(|(id, p)| {
                let a = (p[1] - pose[1]).atan2(p[0] - pose[0]) - pose[2];
                (*id, wrap_angle(a))
            })
            .collect()
    }

    #[test]
    fn a_loop_of_keyframes_finds_the_true_state_deterministically() {
        let lms = [(1, [0.0, 0.0]), (2, [0.0, 2.0]), (3, [-1.2, 2.9])];
        let truth = crate::edc::classify(lms[0].1, lms[1].1, lms[2].1).unwrap();
        let run = || {
            let mut m = QualMap::new(QualMapParams::default(), 5).unwrap();
            for k in 0..16 {
                let t = k as f64 * 0.4;
                let pose = [2.5 * t.cos() + 0.5, 2.5 * t.sin() + 1.0, t + 1.6];
                m.add_keyframe(pose, &azimuths(pose, &lms)).unwrap();
            }
            m
        };
        let m = run();
        let (d, src) = m.get([1, 2, 3]).expect("observed");
        assert_eq!(src, Source::Observed);
        assert_eq!(d.argmax(), truth);
        assert!(d.p(truth) > 0.9, "{:?}", d.probs());
        assert!(m.chosen_views([1, 2, 3]) >= 4);
        assert!(m.views([1, 2, 3]) >= m.chosen_views([1, 2, 3]));
        let again = run();
        assert_eq!(again.get([1, 2, 3]).unwrap().0.probs(), d.probs());
    }

    #[test]
    fn refinement_off_uses_the_chain_method() {
        let lms = [(1, [0.0, 0.0]), (2, [0.0, 2.0]), (3, [-1.2, 2.9])];
        let p = QualMapParams {
            refine: false,
            ..QualMapParams::default()
        };
        let mut m = QualMap::new(p, 5).unwrap();
        for k in 0..16 {
            let t = k as f64 * 0.4;
            let pose = [2.5 * t.cos() + 0.5, 2.5 * t.sin() + 1.0, t + 1.6];
            m.add_keyframe(pose, &azimuths(pose, &lms)).unwrap();
        }
        assert!(m.get([1, 2, 3]).is_some());
        let bad = QualMapParams {
            refine_params: RefineParams {
                samples: 0,
                ..RefineParams::default()
            },
            ..QualMapParams::default()
        };
        assert!(QualMap::new(bad, 0).is_err());
    }
    #[test]
    fn ranges_and_pose_priors_pin_a_triplet_near_a_boundary() {
        // C is 3% of |AB| inside B's circle (state 9); views from a short arc 6–8 m away,
        // 1° azimuth and 2 cm range noise, poses known to 1 cm.
        use rand::rngs::ChaCha8Rng;
        use rand::{RngExt, SeedableRng};
        use rand_distr::StandardNormal;
        let b = [0.0, 4.0];
        let c = [
            b[0] + 3.88 * (-20f64).to_radians().cos(),
            b[1] + 3.88 * (-20f64).to_radians().sin(),
        ];
        let lms = [(1, [0.0, 0.0]), (2, b), (3, c)];
        let truth = crate::edc::classify(lms[0].1, lms[1].1, lms[2].1).unwrap();
        assert_eq!(truth.number(), 9);
        let run = |params: QualMapParams| {
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            let mut m = QualMap::new(params, 1).unwrap();
            let cov = [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1e-5]];
            for k in 0..8 {
                let t = -0.9 + 0.08 * k as f64;
                let pose = [1.5 + 7.0 * t.cos(), 2.0 + 7.0 * t.sin(), 0.3 * k as f64];
                let mut az = azimuths(pose, &lms);
                let mut ranges = BTreeMap::new();
                for (id, p) in lms {
                    let n: f64 = rng.sample(StandardNormal);
                    *az.get_mut(&id).unwrap() += 1f64.to_radians() * n;
                    let nr: f64 = rng.sample(StandardNormal);
                    ranges.insert(id, (p[0] - pose[0]).hypot(p[1] - pose[1]) + 0.02 * nr);
                }
                m.add_keyframe_with_covariance(pose, cov, &az, &ranges)
                    .unwrap();
            }
            m.get([1, 2, 3]).map(|(d, _)| d.p(truth)).unwrap_or(0.0)
        };
        let with_ranges = run(QualMapParams::default());
        let camera_only = run(QualMapParams {
            ranges: false,
            ..QualMapParams::default()
        });
        assert!(with_ranges > 0.9, "P(truth) with ranges {with_ranges}");
        assert!(
            with_ranges > camera_only,
            "ranges {with_ranges} vs camera only {camera_only}"
        );
    }

    #[test]
    fn a_bad_keyframe_is_an_error() {
        let mut m = QualMap::new(QualMapParams::default(), 0).unwrap();
        let az: BTreeMap<u32, f64> = [(1, 0.1), (2, 0.2), (3, 0.3)].into_iter().collect();
        let mut cov = [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1e-5]];
        let neg: BTreeMap<u32, f64> = [(2, -1.0)].into_iter().collect();
        assert!(
            m.add_keyframe_with_covariance([0.0; 3], cov, &az, &neg)
                .is_err()
        );
        cov[1][1] = f64::NAN;
        assert!(
            m.add_keyframe_with_covariance([0.0; 3], cov, &az, &BTreeMap::new())
                .is_err()
        );
        let bad = QualMapParams {
            range_noise: 0.0,
            ..QualMapParams::default()
        };
        assert!(QualMap::new(bad, 0).is_err());
    }

    /// A row of landmarks 1.5 m apart and a robot driving along it that sees those within
    /// `range` of each pose (azimuths exact).
    fn corridor_map(params: QualMapParams, landmarks: u32, range: f64) -> QualMap {
        let lms: Vec<(u32, [f64; 2])> = (1..=landmarks)
            .map(|i| (i, [1.5 * i as f64, if i % 2 == 0 { 1.0 } else { -1.2 }]))
            .collect();
        let mut m = QualMap::new(params, 3).unwrap();
        for k in 0..(landmarks * 6) {
            let x = 0.25 * k as f64;
            let pose = [x, 0.1 * (k as f64 * 0.7).sin(), 0.05 * (k as f64).cos()];
            let seen: Vec<(u32, [f64; 2])> = lms
                .iter()
                .copied()
                .filter(|(_, p)| (p[0] - pose[0]).hypot(p[1] - pose[1]) <= range)
                .collect();
            m.add_keyframe(pose, &azimuths(pose, &seen)).unwrap();
        }
        m
    }

    #[test]
    fn the_local_graph_keeps_fewer_triplets_than_the_dense_one_and_answers_the_rest() {
        let local = corridor_map(QualMapParams::default(), 12, 4.0);
        let dense = corridor_map(
            QualMapParams {
                dense: true,
                incremental: false,
                ..QualMapParams::default()
            },
            12,
            4.0,
        );
        assert_eq!(dense.graph().num_nodes(), 220);
        assert!(
            local.graph().num_nodes() < 220,
            "{}",
            local.graph().num_nodes()
        );
        assert!(local.kept_pairs() > 0);
        // The same views give the same observed estimates.
        assert_eq!(local.observed(), dense.observed());
        let mut local = local;
        local.propagate(&PropMethod::Greedy).unwrap();
        // A kept triplet is answered from the map; a far one on demand.
        let (&kept, d) = local.observed().iter().next().unwrap();
        assert_eq!(local.query(kept).unwrap().unwrap().0, *d);
        let far = [1, 6, 12];
        assert!(local.get(far).is_none());
        let (d, src) = local.query(far).unwrap().expect("composed on demand");
        assert_eq!(src, Source::Composed);
        assert!((d.probs().iter().sum::<f64>() - 1.0).abs() < 1e-9);
        // The cache gives the same answer; a non-canonical id is an error.
        assert_eq!(local.query(far).unwrap().unwrap().0, d);
        assert!(local.query([6, 1, 12]).is_err());
        assert!(local.query([1, 1, 12]).is_err());
        // A landmark never seen has no answer.
        assert!(local.query([1, 2, 99]).unwrap().is_none());
    }

    #[test]
    fn incremental_propagation_over_the_whole_graph_equals_a_full_pass() {
        let params = QualMapParams {
            repropagate_hops: 16,
            ..QualMapParams::default()
        };
        let lms: Vec<(u32, [f64; 2])> = (1..=9)
            .map(|i| (i, [1.5 * i as f64, if i % 2 == 0 { 1.0 } else { -1.2 }]))
            .collect();
        let mut inc = QualMap::new(params, 3).unwrap();
        let mut full = QualMap::new(
            QualMapParams {
                incremental: false,
                ..params
            },
            3,
        )
        .unwrap();
        for k in 0..54 {
            let x = 0.25 * k as f64;
            let pose = [x, 0.1 * (k as f64 * 0.7).sin(), 0.05 * (k as f64).cos()];
            let seen: Vec<(u32, [f64; 2])> = lms
                .iter()
                .copied()
                .filter(|(_, p)| (p[0] - pose[0]).hypot(p[1] - pose[1]) <= 4.0)
                .collect();
            for m in [&mut inc, &mut full] {
                m.add_keyframe(pose, &azimuths(pose, &seen)).unwrap();
                if k % 9 == 8 {
                    m.propagate(&PropMethod::Greedy).unwrap();
                }
            }
        }
        assert!(!full.composed().is_empty());
        // Every node is within 16 factor steps of a change here, so the incremental pass
        // pins nothing and must agree with the full one.
        assert_eq!(inc.composed(), full.composed());
    }

    #[test]
    fn neighbourhood_parameters_are_checked() {
        for p in [
            QualMapParams {
                neighbours: 1,
                ..QualMapParams::default()
            },
            QualMapParams {
                query_landmarks: 2,
                ..QualMapParams::default()
            },
            QualMapParams {
                repropagate_hops: 17,
                ..QualMapParams::default()
            },
        ] {
            let e = p.validate().unwrap_err().to_string();
            assert!(e.contains("qualmap."), "{e}");
        }
    }
}
