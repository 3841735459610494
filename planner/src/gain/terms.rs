//! The gain terms of one candidate and the stage that scored them.

use serde::{Deserialize, Serialize};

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
