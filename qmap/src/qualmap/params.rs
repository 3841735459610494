//! The parameters of [`super::QualMap`]: views, estimator, kept graph, prediction.

use serde::{Deserialize, Serialize};

use crate::error::QmapError;
use crate::estimate::{EstimatorParams, Method as EstMethod};
use crate::refine::RefineParams;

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
    /// classification `m`, `p ∝ c^w · m`; the metric one alone where composition has no
    /// answer, and the composed one alone where the filter lacks a landmark only with
    /// `compose_fallback`.
    Fused,
}

/// Which propagation the map runs in the loop ([`super::QualMap::propagate_in_loop`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Propagation {
    /// The seed's greedy single pass (one composition path per triplet; incremental).
    Greedy,
    /// Damped loopy belief propagation over the whole graph (every composition path,
    /// messages instead of one path: `crate::propagate::loopy_bp` with its defaults).
    LoopyBp,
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
    /// [`super::QualMap::query`] answers the other triplets on demand.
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
    /// An observed triplet's new estimate within this total-variation distance
    /// (`½·Σ|p − q|`) of the one the triplet graph holds is not handed to the graph, so it
    /// seeds no re-propagation (the map still answers with the new estimate; the graph's
    /// copy is always within this distance of it). Like a relinearisation threshold in
    /// incremental smoothing: most re-estimates of a triplet with one more view are
    /// unchanged to 10⁻⁴. 0: every re-estimate is handed on. In `[0, 0.5]`.
    pub repropagate_tolerance: f64,
    /// Landmarks at most in the local graph that answers one [`super::QualMap::query`] of a
    /// triplet outside the kept graph (its three landmarks and those on the shortest
    /// co-visibility paths between them).
    pub query_landmarks: usize,
    /// How kept triplets never seen together are predicted (with a metric belief, see
    /// [`super::QualMap::propagate_in_loop`]; without one, composition only).
    pub prediction: Prediction,
    /// The propagation [`super::QualMap::propagate_in_loop`] runs.
    pub propagation: Propagation,
    /// Draws of the joint landmark Gaussian per metric classification.
    pub metric_samples: usize,
    /// Pseudo-count added to every state's count of the metric classification (a small
    /// smoothing: no state gets probability 0 from a finite sample).
    pub metric_pseudocount: f64,
    /// Inflate the landmark covariance by the filter's own consistency
    /// ([`super::MetricBelief::consistency`], when above 1) before sampling.
    pub metric_temper: bool,
    /// A fixed factor (≥ 1) on the landmark covariance before sampling, on top of the
    /// tempering.
    pub metric_inflation: f64,
    /// At most this many metric classifications are recomputed per
    /// [`super::QualMap::propagate_in_loop`] (the stalest first: new triplets, then those whose
    /// Gaussian moved most); the others keep their slightly stale answer until a later
    /// pass. 0: no bound. [`super::QualMap::propagate_with_metric`] always refreshes all.
    pub metric_refresh: usize,
    /// With `prediction` `fused`: where the filter does not hold all three landmarks of a
    /// triplet (in bearing mode, a landmark still waiting for its delayed
    /// initialisation), answer with the composed marginal. Off by default: on generated
    /// rooms worlds in bearing mode those answers scored worse than uniform (32 triplets,
    /// Brier 0.977 against uniform's 0.95), so the map reports no estimate there.
    pub compose_fallback: bool,
    /// Half-size `s` (in baselines) of the box the composition table assumes C and D
    /// uniform in: `[−s, s] × [−s, s + 1]` (2 = the shipped table; another value is
    /// generated on first use by `crate::compose::scaled_table`, in `[1, 64]`).
    pub table_scale: f64,
    /// In [`super::QualMap::propagate_in_loop`]: choose the box from the landmarks' estimated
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
            repropagate_tolerance: 0.01,
            query_landmarks: 12,
            prediction: Prediction::Fused,
            propagation: Propagation::Greedy,
            metric_samples: 400,
            metric_pseudocount: 0.05,
            metric_temper: true,
            metric_inflation: 1.0,
            metric_refresh: 256,
            compose_fallback: false,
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
        if !(self.repropagate_tolerance.is_finite()
            && (0.0..=0.5).contains(&self.repropagate_tolerance))
        {
            return Err(QmapError::param(
                "qualmap.repropagate_tolerance",
                format!("{} is not in [0, 0.5]", self.repropagate_tolerance),
            ));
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
