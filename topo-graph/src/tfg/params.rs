//! Parameters of the topological feature graph: segmentation, merging and frontiers.

use serde::{Deserialize, Serialize};

use crate::error::TopoError;

/// Parameters of segmentation, merging and frontier bookkeeping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TfgParams {
    /// IEPF split threshold: largest distance of a point from its piece's chord (m).
    pub split_tolerance: f64,
    /// Absolute part of the breakpoint jump between consecutive hit points (m).
    pub jump_abs: f64,
    /// Relative part: multiples of the beam spacing at the range, `r·Δθ`.
    pub jump_rel: f64,
    /// Fewest points a surface piece needs.
    pub min_points: usize,
    /// Shortest surface piece kept (m).
    pub min_length: f64,
    /// Largest direction difference for merging (degrees).
    pub merge_angle_deg: f64,
    /// Largest distance of end points from the other line for merging (m).
    pub merge_distance: f64,
    /// Largest gap along the line for merging (m).
    pub merge_gap: f64,
    /// End points closer than this form one vertex (m).
    pub vertex_tolerance: f64,
    /// Points within a known landmark's radius plus this margin are not surface points (m).
    pub landmark_margin: f64,
    /// Smallest spacing between frontier points (m).
    pub frontier_spacing: f64,
    /// A frontier is cleared when a later beam sees this far past it (m).
    pub frontier_clear_margin: f64,
    /// Smallest depth-discontinuity gap that yields a frontier (m).
    pub frontier_min_gap: f64,
}

impl Default for TfgParams {
    fn default() -> Self {
        TfgParams {
            split_tolerance: 0.06,
            jump_abs: 0.25,
            jump_rel: 3.0,
            min_points: 4,
            min_length: 0.12,
            merge_angle_deg: 10.0,
            merge_distance: 0.12,
            merge_gap: 0.35,
            vertex_tolerance: 0.1,
            landmark_margin: 0.08,
            frontier_spacing: 0.6,
            frontier_clear_margin: 0.3,
            frontier_min_gap: 0.6,
        }
    }
}

impl TfgParams {
    /// Check every field: the tolerances, `jump_abs`, `merge_angle_deg` and
    /// `frontier_spacing` finite and > 0; the margins, gaps and lengths finite and ≥ 0;
    /// `min_points` ≥ 2. O(1).
    ///
    /// # Errors
    /// [`TopoError::InvalidParam`] naming the first bad field.
    pub fn validate(&self) -> Result<(), TopoError> {
        let pos = [
            ("split_tolerance", self.split_tolerance),
            ("jump_abs", self.jump_abs),
            ("merge_angle_deg", self.merge_angle_deg),
            ("merge_distance", self.merge_distance),
            ("vertex_tolerance", self.vertex_tolerance),
            ("frontier_spacing", self.frontier_spacing),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(TopoError::param(name, format!("{v} must be positive")));
            }
        }
        let nonneg = [
            ("jump_rel", self.jump_rel),
            ("min_length", self.min_length),
            ("merge_gap", self.merge_gap),
            ("landmark_margin", self.landmark_margin),
            ("frontier_clear_margin", self.frontier_clear_margin),
            ("frontier_min_gap", self.frontier_min_gap),
        ];
        for (name, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(TopoError::param(name, format!("{v} must be >= 0")));
            }
        }
        if self.min_points < 2 {
            return Err(TopoError::param("min_points", "must be at least 2"));
        }
        Ok(())
    }
}
