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
    /// Predicted from the metric belief alone (samples of the filter's joint Gaussian of
    /// the three landmarks, classified).
    Metric,
    /// Predicted by composition and the metric belief together (see
    /// [`Prediction::Fused`]).
    Fused,
}

/// How the map predicts the kept triplets never seen together.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Prediction {
    /// Composition on the triplet graph only (the seed's qualitative map).
    Composition,
    /// The metric belief only: every kept unobserved triplet classified from samples of
    /// the filter's joint landmark Gaussian (an anchor: no composition is used).
    Metric,
    /// Both: the composed marginal `c` tempered by `compose_weight` times the metric
    /// classification `m`, `p ∝ c^w · m`; either alone where the other has no answer.
    Fused,
}

/// Which propagation the map runs in the loop ([`QualMap::propagate_in_loop`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Propagation {
    /// The seed's greedy single pass (one composition path per triplet; incremental).
    Greedy,
    /// Damped loopy belief propagation over the whole graph (every composition path,
    /// messages instead of one path: `crate::propagate::loopy_bp` with its defaults).
    LoopyBp,
}

/// The metric belief as the qualitative map reads it: the filter's Gaussian over the
/// positions of three landmarks, and how consistent the filter has been.
pub trait MetricBelief {
    /// Mean `[xa, ya, xb, yb, xc, yc]` and covariance (row-major 6×6) of the positions of
    /// landmarks `ids`, `None` when any of them is not in the filter.
    fn landmarks_gaussian(&self, ids: [u32; 3]) -> Option<([f64; 6], [[f64; 6]; 6])>;
    /// The filter's own consistency: the mean normalised innovation squared per degree of
    /// freedom of its recent updates (1 for a consistent filter, above 1 when its
    /// covariance is too small for the innovations it sees). Default 1.
    fn consistency(&self) -> f64 {
        1.0
    }
    /// The mean position of one landmark, `None` when it is not in the filter (used to
    /// estimate the scene's spread, [`QualMapParams::table_scale_from_spread`]). Default
    /// `None`.
    fn landmark_position(&self, id: u32) -> Option<[f64; 2]> {
        let _ = id;
        None
    }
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
    /// How kept triplets never seen together are predicted (with a metric belief, see
    /// [`QualMap::propagate_in_loop`]; without one, composition only).
    pub prediction: Prediction,
    /// The propagation [`QualMap::propagate_in_loop`] runs.
    pub propagation: Propagation,
    /// Draws of the joint landmark Gaussian per metric classification.
    pub metric_samples: usize,
    /// Pseudo-count added to every state's count of the metric classification (a small
    /// smoothing: no state gets probability 0 from a finite sample).
    pub metric_pseudocount: f64,
    /// Inflate the landmark covariance by the filter's own consistency
    /// ([`MetricBelief::consistency`], when above 1) before sampling.
    pub metric_temper: bool,
    /// A fixed factor (≥ 1) on the landmark covariance before sampling, on top of the
    /// tempering.
    pub metric_inflation: f64,
    /// At most this many metric classifications are recomputed per
    /// [`QualMap::propagate_in_loop`] (the stalest first: new triplets, then those whose
    /// Gaussian moved most); the others keep their slightly stale answer until a later
    /// pass. 0: no bound. [`QualMap::propagate_with_metric`] always refreshes all.
    pub metric_refresh: usize,
    /// Half-size `s` (in baselines) of the box the composition table assumes C and D
    /// uniform in: `[−s, s] × [−s, s + 1]` (2 = the shipped table; another value is
    /// generated on first use by `crate::compose::scaled_table`, in `[1, 64]`).
    pub table_scale: f64,
    /// In [`QualMap::propagate_in_loop`]: choose the box from the landmarks' estimated
    /// spread instead of `table_scale`: the 75th percentile, over the kept triplets, of
    /// `max(|AC|, |BC|) / |AB|` from the filter's landmark means, snapped to the nearest
    /// of 2, 4, 8, 16 (in log; a change re-propagates the whole graph).
    pub table_scale_from_spread: bool,
    /// Exponent `w` of the composed marginal in the fused prediction `p ∝ c^w · m`
    /// (0 ignores composition where the metric belief answers, 1 multiplies the two as
    /// independent evidence). Default 0, by measurement: in the loop the metric
    /// classification is far sharper and better calibrated than composition, and
    /// multiplying in the composed marginal (`w` = 1) only raised the Brier score.
    pub compose_weight: f64,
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
            prediction: Prediction::Fused,
            propagation: Propagation::Greedy,
            metric_samples: 400,
            metric_pseudocount: 0.05,
            metric_temper: true,
            metric_inflation: 1.0,
            metric_refresh: 256,
            compose_weight: 0.0,
            table_scale: 2.0,
            table_scale_from_spread: false,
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
        if !(16..=100_000).contains(&self.metric_samples) {
            return Err(QmapError::param(
                "qualmap.metric_samples",
                "must be in 16..=100000",
            ));
        }
        if !(self.metric_pseudocount.is_finite() && self.metric_pseudocount > 0.0) {
            return Err(QmapError::param(
                "qualmap.metric_pseudocount",
                "must be a finite number > 0",
            ));
        }
        if !(self.metric_inflation.is_finite() && self.metric_inflation >= 1.0) {
            return Err(QmapError::param(
                "qualmap.metric_inflation",
                "must be a finite number >= 1",
            ));
        }
        if !(self.compose_weight.is_finite() && (0.0..=1.0).contains(&self.compose_weight)) {
            return Err(QmapError::param(
                "qualmap.compose_weight",
                "must be in [0, 1]",
            ));
        }
        if !(self.table_scale.is_finite() && (1.0..=64.0).contains(&self.table_scale)) {
            return Err(QmapError::param(
                "qualmap.table_scale",
                "must be in [1, 64]",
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
    /// Metric classifications of kept unobserved triplets, with the Gaussian they came from.
    metric: BTreeMap<TripletId, MetricEntry>,
    /// The map's prediction of the kept unobserved triplets as of the last
    /// [`QualMap::propagate_with_metric`] (empty after a plain [`QualMap::propagate`]).
    predicted: BTreeMap<TripletId, (Dist, Source)>,
    /// Box half-size of the table the graph composes with now.
    table_scale: f64,
}

/// One metric classification to run: triplet, mean, covariance, σ, seed.
type MetricJob = (TripletId, [f64; 6], [[f64; 6]; 6], [f64; 6], u64);

/// One metric classification run: triplet, mean, σ, result.
type MetricDone = (TripletId, [f64; 6], [f64; 6], Option<Dist>);

/// One cached metric classification: the Gaussian's mean and standard deviations, the
/// covariance factor it was drawn with, the result.
#[derive(Debug, Clone)]
struct MetricEntry {
    mean: [f64; 6],
    sd: [f64; 6],
    inflation: f64,
    dist: Dist,
}

impl MetricEntry {
    /// How far a Gaussian with `mean`, `sd` and `inflation` is from this one, in units of
    /// the freshness tolerances (≤ 1: it classifies as this one did, up to the Monte Carlo
    /// error, and is not recomputed): the largest of the
    /// inflation's relative change over 5 %, each mean's shift over 0.1 σ and each σ's
    /// relative change over 5 %. `O(1)`.
    fn staleness(&self, mean: &[f64; 6], sd: &[f64; 6], inflation: f64) -> f64 {
        let mut s = (inflation / self.inflation - 1.0).abs() / 0.05;
        for i in 0..6 {
            s = s.max((mean[i] - self.mean[i]).abs() / (0.1 * sd[i]).max(1e-300));
            s = s.max((sd[i] / self.sd[i].max(1e-300) - 1.0).abs() / 0.05);
        }
        if s.is_nan() { f64::INFINITY } else { s }
    }
}

/// Classify `samples` draws of the 6-D Gaussian `mean`, `cov` of the positions
/// `[xa, ya, xb, yb, xc, yc]` of three landmarks into the 20 states of AB:C
/// ([`crate::edc::classify`]); the counts plus `pseudocount` per state, normalised.
/// The draws come from a `ChaCha8Rng` seeded with `seed` (the same input gives the same
/// answer). A covariance that is not positive definite gets a growing diagonal jitter;
/// `None` when it still fails, when the input is not finite, or when every draw is
/// degenerate (A on B). `O(samples)`.
pub fn classify_gaussian(
    mean: &[f64; 6],
    cov: &[[f64; 6]; 6],
    samples: usize,
    pseudocount: f64,
    seed: u64,
) -> Option<Dist> {
    use nalgebra::{Matrix6, Vector6};
    use rand::rngs::ChaCha8Rng;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;
    if !mean
        .iter()
        .chain(cov.iter().flatten())
        .all(|v| v.is_finite())
    {
        return None;
    }
    let m = Matrix6::from_fn(|r, c| 0.5 * (cov[r][c] + cov[c][r]));
    let scale = (m.trace() / 6.0).abs().max(1e-12);
    let l = (0..8).find_map(|k| {
        let jitter = if k == 0 {
            0.0
        } else {
            scale * 10f64.powi(2 * k - 14)
        };
        (m + Matrix6::identity() * jitter).cholesky().map(|c| c.l())
    })?;
    let mu = Vector6::from_column_slice(mean);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut counts = [0.0f64; crate::edc::NUM_STATES];
    let mut valid = 0usize;
    for _ in 0..samples {
        let z = Vector6::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal));
        let x = mu + l * z;
        if let Ok(st) = crate::edc::classify([x[0], x[1]], [x[2], x[3]], [x[4], x[5]]) {
            counts[st.index()] += 1.0;
            valid += 1;
        }
    }
    if valid == 0 {
        return None;
    }
    for c in counts.iter_mut() {
        *c += pseudocount;
    }
    Dist::from_weights(&counts).ok()
}

/// `p ∝ c^w · m` over the 20 states; `m` alone when the product vanishes. `O(20)`.
fn fuse(c: &Dist, m: &Dist, w: f64) -> Dist {
    let mut out = [0.0; crate::edc::NUM_STATES];
    for (k, o) in out.iter_mut().enumerate() {
        let ck = c.probs()[k];
        *o = if w == 0.0 { 1.0 } else { ck.powf(w) } * m.probs()[k];
    }
    Dist::from_weights(&out).unwrap_or_else(|_| m.clone())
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
        } else {
            self.compose_pass(method)?;
        }
        self.predict(belief, refresh);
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

    /// Refresh the metric classifications (at most `refresh` of them, the stalest first;
    /// 0: every stale one) and the predictions (see [`QualMap::propagate_with_metric`]).
    /// `O(kept triplets · log + samples · refreshed)`.
    fn predict(&mut self, belief: &dyn MetricBelief, refresh: usize) {
        self.predicted.clear();
        if self.params.prediction == Prediction::Composition {
            self.metric.clear();
            return;
        }
        let p = self.params;
        let inflation = self.metric_factor(belief);
        let targets: Vec<TripletId> = self
            .graph
            .node_ids()
            .into_iter()
            .filter(|id| !self.observed.contains_key(id))
            .collect();
        let keep: BTreeSet<TripletId> = targets.iter().copied().collect();
        self.metric.retain(|id, _| keep.contains(id));
        let mut stale: Vec<(f64, MetricJob)> = Vec::new();
        for &t in &targets {
            let Some((mean, cov)) = belief.landmarks_gaussian(t) else {
                self.metric.remove(&t);
                continue;
            };
            let sd: [f64; 6] = std::array::from_fn(|i| cov[i][i].max(0.0).sqrt());
            let staleness = self
                .metric
                .get(&t)
                .map_or(f64::INFINITY, |e| e.staleness(&mean, &sd, inflation));
            if staleness <= 1.0 {
                continue;
            }
            let seed = self.metric_seed(t);
            stale.push((staleness, (t, mean, cov, sd, seed)));
        }
        if refresh > 0 && stale.len() > refresh {
            // The stalest first (new triplets are infinitely stale), ties to the lower id.
            stale.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.0.cmp(&y.1.0)));
            stale.truncate(refresh);
        }
        let jobs: Vec<MetricJob> = stale.into_iter().map(|(_, j)| j).collect();
        let done: Vec<MetricDone> = jobs
            .into_par_iter()
            .map(|(t, mean, cov, sd, seed)| {
                let scaled: [[f64; 6]; 6] =
                    std::array::from_fn(|r| std::array::from_fn(|c| cov[r][c] * inflation));
                let d =
                    classify_gaussian(&mean, &scaled, p.metric_samples, p.metric_pseudocount, seed);
                (t, mean, sd, d)
            })
            .collect();
        for (t, mean, sd, d) in done {
            match d {
                Some(dist) => {
                    self.metric.insert(
                        t,
                        MetricEntry {
                            mean,
                            sd,
                            inflation,
                            dist,
                        },
                    );
                }
                None => {
                    self.metric.remove(&t);
                }
            }
        }
        for t in targets {
            let m = self.metric.get(&t).map(|e| &e.dist);
            let c = self.composed.get(&t);
            let answer = match (p.prediction, c, m) {
                (Prediction::Metric, _, Some(m)) => Some((m.clone(), Source::Metric)),
                (Prediction::Fused, Some(c), Some(m)) => {
                    Some((fuse(c, m, p.compose_weight), Source::Fused))
                }
                (Prediction::Fused, None, Some(m)) => Some((m.clone(), Source::Metric)),
                _ => None,
            };
            if let Some(a) = answer {
                self.predicted.insert(t, a);
            }
        }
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

    /// The factor on a landmark covariance before the metric classification:
    /// `metric_inflation`, times (with `metric_temper`) the filter's consistency when
    /// above 1. `O(1)`.
    fn metric_factor(&self, belief: &dyn MetricBelief) -> f64 {
        self.params.metric_inflation
            * if self.params.metric_temper {
                let c = belief.consistency();
                if c.is_finite() { c.max(1.0) } else { 1.0 }
            } else {
                1.0
            }
    }

    /// The seed of one triplet's metric classification (the same triplet gets the same
    /// draws in the kept graph and on demand).
    fn metric_seed(&self, t: TripletId) -> u64 {
        self.seed.wrapping_mul(0xD1B5_4A32_D192_ED03)
            ^ ((t[0] as u64) << 42 | (t[1] as u64) << 21 | t[2] as u64)
    }

    /// [`QualMap::query`] with the metric belief: a triplet outside the kept graph whose
    /// three landmarks the filter holds is classified from the filter's joint Gaussian
    /// (as the kept ones are, [`QualMap::propagate_with_metric`]; `Source::Metric`) unless
    /// `prediction` is `Composition`; otherwise, or without `belief`, it is composed on
    /// demand as [`QualMap::query`] does. Not cached. `O(metric_samples)` for a metric
    /// answer.
    pub fn query_with(
        &self,
        id: TripletId,
        belief: Option<&dyn MetricBelief>,
    ) -> Result<Option<(Dist, Source)>, QmapError> {
        if let (Some(b), true) = (belief, self.params.prediction != Prediction::Composition) {
            if !(id[0] < id[1] && id[1] < id[2]) {
                return Err(QmapError::param(
                    format!("triplet {id:?}"),
                    "must be canonical: three distinct ids in ascending order",
                ));
            }
            if let Some((d, s)) = self.get(id) {
                return Ok(Some((d.clone(), s)));
            }
            if let Some((mean, cov)) = b.landmarks_gaussian(id) {
                let f = self.metric_factor(b);
                let scaled: [[f64; 6]; 6] =
                    std::array::from_fn(|r| std::array::from_fn(|c| cov[r][c] * f));
                let p = &self.params;
                if let Some(d) = classify_gaussian(
                    &mean,
                    &scaled,
                    p.metric_samples,
                    p.metric_pseudocount,
                    self.metric_seed(id),
                ) {
                    return Ok(Some((d, Source::Metric)));
                }
            }
        }
        self.query(id)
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
                    .filter(|(id, _)| !self.predicted.contains_key(*id))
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

    /// Reliability of [`classify_gaussian`] on simulated data: true positions of A, B, C,
    /// a Gaussian measurement of them with a random covariance, the classification of the
    /// posterior (the measurement's Gaussian, flat prior) scored against the true state.
    /// Returns the ECE over `draws` (10 bins of the top probability).
    fn simulated_ece(draws: usize, shrink: f64) -> f64 {
        use nalgebra::{Matrix6, Vector6};
        use rand::rngs::ChaCha8Rng;
        use rand::{RngExt, SeedableRng};
        use rand_distr::StandardNormal;
        let mut rng = ChaCha8Rng::seed_from_u64(77);
        let mut rel = crate::metrics::Reliability::new();
        let mut n = 0;
        while n < draws {
            let x: [f64; 6] = std::array::from_fn(|_| rng.random_range(0.0..4.0));
            let Ok(truth) = crate::edc::classify([x[0], x[1]], [x[2], x[3]], [x[4], x[5]]) else {
                continue;
            };
            // A random covariance: σ from 2 cm to 0.6 m, random correlations.
            let sigma = 0.02 * 30f64.powf(rng.random_range(0.0..1.0));
            let g = Matrix6::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal));
            let cov = (g * g.transpose() / 6.0 + Matrix6::identity() * 0.2) * sigma * sigma;
            let l = cov.cholesky().unwrap().l();
            let z = Vector6::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal));
            let y = Vector6::from_column_slice(&x) + l * z;
            let mean: [f64; 6] = std::array::from_fn(|i| y[i]);
            let c: [[f64; 6]; 6] =
                std::array::from_fn(|r| std::array::from_fn(|k| cov[(r, k)] * shrink));
            let d = classify_gaussian(&mean, &c, 400, 0.05, n as u64).unwrap();
            rel.add(&d, truth);
            n += 1;
        }
        rel.ece()
    }

    #[test]
    #[cfg_attr(debug_assertions, ignore = "slow in debug: run with --release")]
    fn the_metric_classifier_is_calibrated_on_simulated_gaussian_data() {
        let ece = simulated_ece(4000, 1.0);
        assert!(ece < 0.03, "ECE {ece}");
        // The check can fail: a filter four times too confident is caught.
        let over = simulated_ece(4000, 0.25);
        assert!(over > 0.03, "over-confident ECE {over}");
    }

    #[test]
    fn the_metric_classifier_is_deterministic_and_answers_a_clear_triplet() {
        let mean = [0.0, 0.0, 0.0, 2.0, -1.2, 2.9];
        let mut cov = [[0.0; 6]; 6];
        for (i, row) in cov.iter_mut().enumerate() {
            row[i] = 1e-4;
        }
        let truth = crate::edc::classify([0.0, 0.0], [0.0, 2.0], [-1.2, 2.9]).unwrap();
        let d = classify_gaussian(&mean, &cov, 200, 0.05, 3).unwrap();
        assert!(d.p(truth) > 0.95, "{:?}", d.probs());
        assert_eq!(classify_gaussian(&mean, &cov, 200, 0.05, 3).unwrap(), d);
        // A singular covariance gets a jitter; a non-finite input no answer.
        assert!(classify_gaussian(&mean, &[[0.0; 6]; 6], 50, 0.05, 1).is_some());
        cov[2][2] = f64::NAN;
        assert!(classify_gaussian(&mean, &cov, 50, 0.05, 1).is_none());
    }

    /// A metric belief that knows the true positions to `sigma`.
    struct Known(Vec<(u32, [f64; 2])>, f64);
    impl MetricBelief for Known {
        fn landmarks_gaussian(&self, ids: [u32; 3]) -> Option<([f64; 6], [[f64; 6]; 6])> {
            let mut mean = [0.0; 6];
            for (k, id) in ids.iter().enumerate() {
                let p = self.0.iter().find(|(i, _)| i == id)?.1;
                mean[2 * k] = p[0];
                mean[2 * k + 1] = p[1];
            }
            let mut cov = [[0.0; 6]; 6];
            for (i, row) in cov.iter_mut().enumerate() {
                row[i] = self.1 * self.1;
            }
            Some((mean, cov))
        }
    }

    #[test]
    fn the_metric_belief_predicts_the_kept_triplets_and_composition_stays_apart() {
        let lms: Vec<(u32, [f64; 2])> = (1..=9)
            .map(|i| (i, [1.5 * i as f64, if i % 2 == 0 { 1.0 } else { -1.2 }]))
            .collect();
        let belief = Known(lms.clone(), 0.01);
        let mut m = corridor_map(QualMapParams::default(), 9, 4.0);
        m.propagate_with_metric(&PropMethod::Greedy, Some(&belief))
            .unwrap();
        assert!(!m.predicted().is_empty());
        assert!(!m.metric().is_empty());
        for (id, (d, src)) in m.predicted() {
            assert!(!m.observed().contains_key(id));
            let p = |l: u32| lms[(l - 1) as usize].1;
            assert_eq!(m.get(*id).unwrap().1, *src);
            if id.iter().all(|&l| l % 2 == id[0] % 2) {
                // Three on one line: C sits on the boundary of AB's line, the mass is
                // split among the states that meet there.
                continue;
            }
            let truth = crate::edc::classify(p(id[0]), p(id[1]), p(id[2])).unwrap();
            assert!(d.p(truth) > 0.5, "{id:?} {src:?} {:?}", d.probs());
        }
        // The estimates list every triplet once; the anchors come from copies.
        let est = m.estimates();
        let ids: BTreeSet<TripletId> = est.iter().map(|e| e.id).collect();
        assert_eq!(ids.len(), est.len());
        let metric_only = m.estimates_with(Prediction::Metric, &belief).unwrap();
        assert!(
            metric_only
                .iter()
                .all(|e| matches!(e.source, Source::Observed | Source::Metric))
        );
        let seed = m.estimates_with(Prediction::Composition, &belief).unwrap();
        assert!(
            seed.iter()
                .all(|e| matches!(e.source, Source::Observed | Source::Composed))
        );
        assert_eq!(m.estimates(), est);
        // A second propagation with the same belief reuses every classification.
        let before = m
            .metric()
            .into_iter()
            .map(|(k, d)| (k, d.clone()))
            .collect::<Vec<_>>();
        m.propagate_with_metric(&PropMethod::Greedy, Some(&belief))
            .unwrap();
        let after = m
            .metric()
            .into_iter()
            .map(|(k, d)| (k, d.clone()))
            .collect::<Vec<_>>();
        assert_eq!(before, after);
        // Without a belief the map is the seed's.
        m.propagate(&PropMethod::Greedy).unwrap();
        assert!(m.predicted().is_empty());
        let bad = QualMapParams {
            metric_inflation: 0.5,
            ..QualMapParams::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("qualmap.metric_inflation")
        );
    }
}
