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
//! **Prediction from the metric belief.** The robot also has a metric belief (a filter
//! over the landmark positions, read through the small trait [`MetricBelief`]). With
//! [`QualMapParams::prediction`] `fused` (the default) or `metric`,
//! [`QualMap::propagate_in_loop`] classifies, for every kept triplet not observed, draws
//! of the filter's joint Gaussian of its three landmarks into the 20 states
//! ([`classify_gaussian`]: `metric_samples` draws from a per-triplet seeded `ChaCha8Rng`,
//! `metric_pseudocount` added to every state), the covariance first multiplied by the
//! filter's own consistency (its mean normalised innovation squared per degree of
//! freedom, when above 1: a filter whose innovations are larger than it predicts is
//! over-confident by about that factor). The prediction is that classification alone
//! (`metric`) or `p ∝ c^w · m` with the composed marginal `c` (`fused`,
//! `w` = `compose_weight`); composition alone answers where the filter does not hold
//! the three landmarks. The composed marginals themselves stay composition alone (what
//! [`QualMap::composed`] returns and the incremental pass pins), so the metric evidence
//! enters each triplet once and never circulates through the graph's loops. A
//! classification is reused until the Gaussian moves by more than the Monte Carlo error
//! (means by 0.1 σ, σ or the inflation by 5 %): a propagation costs `O(kept triplets)`
//! look-ups plus `O(metric_samples)` per triplet whose landmarks moved.
//! `prediction = composition` is the seed's qualitative map.
//!
//! **Scale of the composition table.** The table assumes C and D uniform in a box of
//! `table_scale` baselines (2, the shipped table); `table_scale_from_spread` picks the box
//! from the landmarks' estimated spread instead (see the field).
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
use crate::estimate::{EstimatorParams, Noise, View, estimate, wrap_angle};
use crate::graph::{GraphParams, Method as PropMethod, TripletGraph, TripletId};
use crate::refine::{PosePrior, refine_triplet, refine_triplet_posed};

mod metric;
mod params;

use metric::MetricEntry;
pub use metric::{MetricBelief, classify_gaussian};
pub use params::{Prediction, Propagation, QualMapParams};

/// Where a triplet's estimate came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum Source {
    /// Estimated from the robot's own views of the three landmarks.
    Observed,
    /// Predicted by composition from other triplets.
    Composed,
    /// Predicted from the metric belief alone (samples of the filter's joint Gaussian of
    /// the three landmarks, classified).
    Metric,
    /// Predicted by composition and the metric belief together (see
    /// [`Prediction::Fused`]).
    Fused,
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
                move_length: None,
                heading_sd: None,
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
    /// Metric classifications of kept unobserved triplets, with the Gaussian they came from.
    metric: BTreeMap<TripletId, MetricEntry>,
    /// The map's prediction of the kept unobserved triplets as of the last
    /// [`QualMap::propagate_with_metric`] (empty after a plain [`QualMap::propagate`]).
    predicted: BTreeMap<TripletId, (Dist, Source)>,
    /// Whether the last propagation predicted from a metric belief (then the composed
    /// marginals answer only through `predicted`, or with `compose_fallback`).
    metric_active: bool,
    /// Box half-size of the table the graph composes with now.
    table_scale: f64,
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
            metric: BTreeMap::new(),
            predicted: BTreeMap::new(),
            metric_active: false,
            table_scale: crate::compose::DEFAULT_BOX[1],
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
                    self.predicted.remove(&t);
                    self.metric.remove(&t);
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
        if !self.params.table_scale_from_spread {
            self.choose_table(None)?;
        }
        self.predicted.clear();
        self.metric_active = false;
        self.compose_pass(method)
    }

    /// The propagation of the exploration loop: [`QualMapParams::propagation`] (greedy,
    /// incremental; or loopy BP over the whole graph), then the prediction of
    /// [`QualMapParams::prediction`] from `belief` ([`QualMap::propagate_with_metric`]).
    pub fn propagate_in_loop(&mut self, belief: &dyn MetricBelief) -> Result<(), QmapError> {
        let method = match self.params.propagation {
            Propagation::Greedy => PropMethod::Greedy,
            Propagation::LoopyBp => PropMethod::LoopyBp(crate::propagate::BpParams::default()),
        };
        self.propagate_bounded(&method, belief, self.params.metric_refresh)
    }

    /// [`QualMap::propagate_in_loop`] without the `metric_refresh` bound: every stale
    /// metric classification is recomputed (e.g. before reading the map back at the end
    /// of a run).
    pub fn propagate_complete(&mut self, belief: &dyn MetricBelief) -> Result<(), QmapError> {
        let method = match self.params.propagation {
            Propagation::Greedy => PropMethod::Greedy,
            Propagation::LoopyBp => PropMethod::LoopyBp(crate::propagate::BpParams::default()),
        };
        self.propagate_bounded(&method, belief, 0)
    }

    /// [`QualMap::propagate`] followed by the prediction of the kept unobserved triplets
    /// from composition and the metric belief, as [`QualMapParams::prediction`] says
    /// (with `Prediction::Metric` composition is skipped; without `belief` this is
    /// [`QualMap::propagate`]).
    ///
    /// **Metric classification.** For each kept triplet not observed whose three landmarks
    /// the filter holds, the filter's 6-D Gaussian of their positions, its covariance
    /// multiplied by `metric_inflation` and (with `metric_temper`) by the filter's
    /// consistency when above 1, is sampled `metric_samples` times and the draws
    /// classified ([`classify_gaussian`]). A classification is kept until the Gaussian
    /// moves (a mean by more than 0.1 σ, a σ or the factor by more than 5 %), so a
    /// propagation costs `O(kept triplets)` look-ups plus `O(samples)` per triplet whose
    /// landmarks moved (in parallel, each triplet with its own seed).
    ///
    /// **Fusion.** The composed marginal stays what composition alone gives (and is what
    /// [`QualMap::composed`] returns and the incremental pass pins), so the metric
    /// evidence enters each triplet once, never through the graph's loops; the prediction
    /// is `p ∝ c^w · m` (`w` = `compose_weight`).
    pub fn propagate_with_metric(
        &mut self,
        method: &PropMethod,
        belief: Option<&dyn MetricBelief>,
    ) -> Result<(), QmapError> {
        let Some(belief) = belief else {
            return self.propagate(method);
        };
        self.propagate_bounded(method, belief, 0)
    }

    /// [`QualMap::propagate_with_metric`] recomputing at most `refresh` metric
    /// classifications (0: all that are stale).
    fn propagate_bounded(
        &mut self,
        method: &PropMethod,
        belief: &dyn MetricBelief,
        refresh: usize,
    ) -> Result<(), QmapError> {
        self.choose_table(Some(belief))?;
        if self.params.prediction == Prediction::Metric {
            if let Ok(mut c) = self.cache.0.lock() {
                c.clear();
            }
            self.composed.clear();
            self.changed_obs.clear();
            self.predict(belief, refresh);
        } else {
            // The metric jobs read none of what the composition pass writes (the graph's
            // observations, the composed marginals), so they run beside it; the result is
            // the same as one after the other.
            // The plan's reads of the graph and the filter come first; the rest of it
            // (staleness, the cache's pruning) runs beside the pass with the jobs.
            let input = self.metric_input(belief, refresh);
            let params = self.params;
            let mut cache = std::mem::take(&mut self.metric);
            let (composed, (plan, done)) = rayon::join(
                || self.compose_pass(method),
                || {
                    let plan = metric::plan_metric(&mut cache, input);
                    let done = metric::run_metric_jobs(&plan, &params);
                    (plan, done)
                },
            );
            self.metric = cache;
            composed?;
            self.apply_predictions(plan, done);
        }
        Ok(())
    }

    /// Set the graph's composition table: `table_scale`, or with
    /// `table_scale_from_spread` and a belief the scene's (see
    /// [`QualMapParams::table_scale_from_spread`]). A change clears the composed
    /// marginals, so the next pass covers the whole graph. `O(kept triplets)` with the
    /// spread, else `O(1)` (plus the table's generation on its first use).
    fn choose_table(&mut self, belief: Option<&dyn MetricBelief>) -> Result<(), QmapError> {
        let mut s = self.params.table_scale;
        if let (true, Some(b)) = (self.params.table_scale_from_spread, belief) {
            let mut r: Vec<f64> = Vec::new();
            for t in self.graph.node_ids() {
                let (Some(a), Some(bb), Some(c)) = (
                    b.landmark_position(t[0]),
                    b.landmark_position(t[1]),
                    b.landmark_position(t[2]),
                ) else {
                    continue;
                };
                let ab = (a[0] - bb[0]).hypot(a[1] - bb[1]);
                if ab > 1e-9 {
                    let far = (a[0] - c[0])
                        .hypot(a[1] - c[1])
                        .max((bb[0] - c[0]).hypot(bb[1] - c[1]));
                    r.push(far / ab);
                }
            }
            if !r.is_empty() {
                r.sort_by(f64::total_cmp);
                let q = r[(3 * r.len()) / 4].max(1e-9);
                s = [2.0f64, 4.0, 8.0, 16.0]
                    .into_iter()
                    .min_by(|x, y| (x.ln() - q.ln()).abs().total_cmp(&(y.ln() - q.ln()).abs()))
                    .unwrap_or(2.0);
            }
        }
        if s != self.table_scale {
            self.graph.set_table(Some(crate::compose::scaled_table(s)?));
            self.table_scale = s;
            self.composed.clear();
        }
        Ok(())
    }

    /// One composition pass (the body of [`QualMap::propagate`]).
    fn compose_pass(&mut self, method: &PropMethod) -> Result<(), QmapError> {
        if let Ok(mut c) = self.cache.0.lock() {
            c.clear();
        }
        if !self.params.compose || self.observed.is_empty() {
            self.composed.clear();
            self.changed_obs.clear();
            return Ok(());
        }
        // A changed estimate within `repropagate_tolerance` of the one the graph holds
        // leaves the graph as it is (and seeds no re-propagation).
        let tol = self.params.repropagate_tolerance;
        let mut moved: BTreeSet<TripletId> = BTreeSet::new();
        for id in std::mem::take(&mut self.changed_obs) {
            let Some(d) = self.observed.get(&id) else {
                continue;
            };
            if let Ok(Some(g)) = self.graph.estimate(id)
                && tol > 0.0
                && d.total_variation(g) <= tol
            {
                continue;
            }
            self.graph.observe(id, Some(d.clone()))?;
            moved.insert(id);
        }
        self.changed_obs = moved;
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
        // Only the region can change: the rest stays at its marginals, and the pass runs
        // on the region and its boundary (`TripletGraph::propagate_region`).
        let composed = &self.composed;
        let m = self
            .graph
            .propagate_region(method, &region, |id| composed.get(&id))?;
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

    /// The estimate of a triplet: observed first, else predicted (metric or fused, see
    /// [`QualMap::propagate_with_metric`]), else composed.
    pub fn get(&self, id: TripletId) -> Option<(&Dist, Source)> {
        if let Some(d) = self.observed.get(&id) {
            return Some((d, Source::Observed));
        }
        if let Some((d, s)) = self.predicted.get(&id) {
            return Some((d, *s));
        }
        if self.composed_answers() {
            self.composed.get(&id).map(|d| (d, Source::Composed))
        } else {
            None
        }
    }

    /// Whether a kept composed marginal answers for itself ([`QualMap::get`],
    /// [`QualMap::estimates`]): always after a composition-only propagation; after a
    /// metric one only with `compose_fallback` (and `prediction` not `metric`).
    fn composed_answers(&self) -> bool {
        !self.metric_active
            || (self.params.compose_fallback && self.params.prediction == Prediction::Fused)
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

    /// Composed triplets and their distributions: composition alone, whatever
    /// [`QualMapParams::prediction`] says (see [`QualMap::predicted`] for the map's answer).
    pub fn composed(&self) -> &BTreeMap<TripletId, Dist> {
        &self.composed
    }

    /// The metric classification of the kept unobserved triplets as of the last
    /// [`QualMap::propagate_with_metric`] (empty with `Prediction::Composition`).
    pub fn metric(&self) -> BTreeMap<TripletId, &Dist> {
        self.metric.iter().map(|(id, e)| (*id, &e.dist)).collect()
    }

    /// The map's prediction (metric or fused) of the kept unobserved triplets as of the
    /// last [`QualMap::propagate_with_metric`]; where it has none, [`QualMap::get`] falls
    /// back to the composed marginal.
    pub fn predicted(&self) -> &BTreeMap<TripletId, (Dist, Source)> {
        &self.predicted
    }

    /// The estimates this map would report with `prediction` in place of its own
    /// (composition with the greedy pass over the whole graph for
    /// `Prediction::Composition`, the seed's map; the metric classification of every kept
    /// unobserved triplet for `Prediction::Metric`; the shipped table for the former), on
    /// the same views: the anchors a
    /// benchmark sets beside the configured map. Works on a copy. `O(propagation)`.
    pub fn estimates_with(
        &self,
        prediction: Prediction,
        belief: &dyn MetricBelief,
    ) -> Result<Vec<Estimate>, QmapError> {
        let mut m = self.clone();
        m.params.prediction = prediction;
        if prediction == Prediction::Composition {
            m.params.table_scale = crate::compose::DEFAULT_BOX[1];
            m.params.table_scale_from_spread = false;
        }
        m.params.incremental = false;
        m.composed.clear();
        m.predicted.clear();
        if prediction == Prediction::Composition {
            m.params.propagation = Propagation::Greedy;
        }
        m.propagate_in_loop(belief)?;
        Ok(m.estimates())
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
            .chain(self.predicted.iter().map(|(id, (d, s))| Estimate {
                id: *id,
                p: d.probs().to_vec(),
                source: *s,
            }))
            .chain(
                self.composed
                    .iter()
                    .filter(|(id, _)| self.composed_answers() && !self.predicted.contains_key(*id))
                    .map(|(id, d)| Estimate {
                        id: *id,
                        p: d.probs().to_vec(),
                        source: Source::Composed,
                    }),
            )
            .collect();
        out.sort_by_key(|e| e.id);
        out
    }
}

#[cfg(test)]
mod tests;
