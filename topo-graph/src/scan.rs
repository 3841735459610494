//! A planar range scan, as a range scanner reports it: the sensor-side input of the
//! surface map ([`crate::surfaces`]) and the coverage grid ([`crate::coverage`]).
//!
//! Beams are given by their angle relative to the robot's heading; a beam that hit
//! nothing within `max_range` carries `None`.

use serde::{Deserialize, Serialize};

use crate::error::TopoError;

/// One range scan in the robot frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RangeScan {
    /// Beam angles relative to the heading (rad).
    pub angles: Vec<f64>,
    /// Measured range per beam, `None` when nothing was hit within `max_range`.
    pub ranges: Vec<Option<f64>>,
    /// The scanner's maximum range (m).
    pub max_range: f64,
}

impl RangeScan {
    /// Check the scan: as many ranges as angles, finite angles, finite non-negative
    /// ranges and a positive finite `max_range`. `O(N)`.
    ///
    /// # Errors
    /// [`TopoError::InvalidScan`] naming the first bad beam.
    pub fn validate(&self) -> Result<(), TopoError> {
        if self.angles.len() != self.ranges.len() {
            return Err(TopoError::InvalidScan {
                reason: format!(
                    "{} angles but {} ranges",
                    self.angles.len(),
                    self.ranges.len()
                ),
            });
        }
        if !(self.max_range.is_finite() && self.max_range > 0.0) {
            return Err(TopoError::InvalidScan {
                reason: "max_range must be positive and finite".into(),
            });
        }
        for (i, (a, r)) in self.angles.iter().zip(&self.ranges).enumerate() {
            if !a.is_finite() {
                return Err(TopoError::InvalidScan {
                    reason: format!("angles[{i}] is not finite"),
                });
            }
            if let Some(r) = r
                && !(r.is_finite() && *r >= 0.0)
            {
                return Err(TopoError::InvalidScan {
                    reason: format!("ranges[{i}] must be finite and non-negative"),
                });
            }
        }
        Ok(())
    }
}
