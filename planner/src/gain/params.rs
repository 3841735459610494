//! Parameters of the gain model.

use crate::error::{PlannerError, check_count, check_positive, check_range};
use qmap::estimate::EstimatorParams;
use serde::{Deserialize, Serialize};

/// Parameters of the gain model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GainParams {
    /// Bearing noise σφ of the camera (standard deviation, degrees).
    pub azimuth_noise_deg: f64,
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
    /// (0 disables stage B). Default 8: stage B is about a third of a decision's scoring,
    /// and against 16 (the first default) the decisions of `qexplore bench scale` runs
    /// were the same in 12 of 14 generated worlds (open n = 100 at nine world seeds
    /// 100–1100, n = 60 at two, n = 200 at one; clutter n = 100 at two); in the other two
    /// the landmarks seen went 95 → 91 and 30 → 30 (observed accuracy 0.994 → 1.0), at
    /// about 0.88× the decision time (2026-12-21).
    pub rescore_top: usize,
    /// Stage B: triplets per candidate run through the estimator (least known first).
    pub rescore_triplets: usize,
    /// Stage B: landmark draws from the belief per (candidate, triplet).
    pub rescore_samples: usize,
    /// Stage B: recorded views of a triplet used at most (evenly spaced, first and last
    /// kept), before the candidate's view.
    pub rescore_max_views: usize,
    /// Stage B: heading noise σψ of the simulated moves (standard deviation, degrees).
    pub heading_noise_deg: f64,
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
    /// Stage A: triplets in view scored per candidate at most, the least known first
    /// (lowest present level, ties by key); the others count as no gain. Saturated
    /// triplets are never scored. Bounds a candidate's cost where it sees many landmarks
    /// (an open world: 11 landmarks in view are 165 triplets, each a surrogate and a
    /// composition step). 0 = no bound.
    pub scored_triplets: usize,
}

impl Default for GainParams {
    fn default() -> Self {
        GainParams {
            azimuth_noise_deg: 1.0,
            prior_sigma: 2.0,
            few_view_inflation: [100.0, 9.0],
            outer_samples: 3,
            inner_samples: 12,
            alpha: 0.5,
            composition_weight: 0.5,
            seed: 0,
            rescore_top: 8,
            rescore_triplets: 4,
            rescore_samples: 3,
            rescore_max_views: 4,
            heading_noise_deg: 3.0,
            estimator: EstimatorParams::default(),
            min_view_gain: 0.2,
            saturation: 0.8,
            scored_triplets: 48,
        }
    }
}

impl GainParams {
    /// Check every field's range: `azimuth_noise_deg` in (0, 180]; `prior_sigma` finite and > 0;
    /// `few_view_inflation[i]` finite and ≥ 1; `outer_samples` in 1..=1000;
    /// `inner_samples` in 1..=10 000; `alpha` in [0, 1]; `composition_weight` finite and
    /// ≥ 0; `rescore_top` ≤ 100 000; `rescore_triplets` ≤ 1000; `rescore_samples` and
    /// `rescore_max_views` in 1..=1000; `heading_noise_deg` in [0, 180]; `min_view_gain` and
    /// `saturation` in [0, 1]; `scored_triplets` ≤ 100 000; `estimator` by
    /// [`EstimatorParams::validate`] (its field named as `estimator.<field>`). `seed` is
    /// free. O(1).
    ///
    /// # Errors
    /// [`PlannerError::InvalidParam`] / [`PlannerError::NonFinite`] naming the first bad field.
    pub fn validate(&self) -> Result<(), PlannerError> {
        check_positive("azimuth_noise_deg", self.azimuth_noise_deg)?;
        check_range("azimuth_noise_deg", self.azimuth_noise_deg, 0.0, 180.0)?;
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
        check_range("heading_noise_deg", self.heading_noise_deg, 0.0, 180.0)?;
        check_range("min_view_gain", self.min_view_gain, 0.0, 1.0)?;
        check_range("saturation", self.saturation, 0.0, 1.0)?;
        check_count("scored_triplets", self.scored_triplets, 0, 100_000)?;
        self.estimator
            .validate()
            .map_err(|e| crate::error::qmap_within("estimator", e))
    }
}
