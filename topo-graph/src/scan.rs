//! A planar range scan, as a range scanner reports it: the sensor-side input of the
//! surface map ([`crate::surfaces`]) and the coverage grid ([`crate::coverage`]).
//!
//! Beams are given by their angle relative to the robot's heading; a beam that hit
//! nothing within `max_range` carries `None`.
//!
//! **Scan-to-map matching** ([`match_scan`]): point-to-line Gauss–Newton over the pose
//! `(x, y, θ)`. Each return `p` (robot frame) is placed with the current pose,
//! `w = R(θ) p + t`, and paired with the nearest point `q` of the known surfaces when
//! it lies within `gate`; with `n` the surface's unit normal the residual is
//! `n · (w − q)` and its Jacobian `[nₓ, n_y, n · (−(w_y − t_y), w_x − t_x)]`. Residuals
//! are Huber-weighted (`huber`), the normal equations damped (`damping`), and the gate
//! shrinks each iteration. A match is accepted only with at least `min_matches` pairs
//! making up `min_inlier_fraction` of the returns and a correction within
//! `max_correction` / `max_rotation`; its covariance is `σ² H⁻¹ · inflation` with σ² the
//! residual variance (floored by the range noise): beams are not independent, and the
//! map carries its own error. Along a featureless corridor `H` is nearly singular in the
//! corridor's direction and the covariance says so. `O(iterations · N log n)`.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::collision::{Obstacle, ObstacleSet, Point, ShapeId};
use crate::error::TopoError;

/// Parameters of [`match_scan`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MatchParams {
    /// Largest distance of a return from the surface it is paired with (m).
    pub gate: f64,
    /// Gauss–Newton iterations at most.
    pub iterations: usize,
    /// Pairs needed for a match.
    pub min_matches: usize,
    /// Fraction of the returns that must be paired.
    pub min_inlier_fraction: f64,
    /// Largest accepted translation correction (m).
    pub max_correction: f64,
    /// Largest accepted rotation correction (rad).
    pub max_rotation: f64,
    /// Huber threshold of the residuals (m).
    pub huber: f64,
    /// Damping added to the normal equations (relative to their trace).
    pub damping: f64,
    /// Covariance inflation.
    pub inflation: f64,
    /// Floor of the residual standard deviation (m).
    pub noise_floor: f64,
    /// Returns farther than this are not used (m).
    pub max_range: f64,
}

impl Default for MatchParams {
    fn default() -> Self {
        MatchParams {
            gate: 0.3,
            iterations: 10,
            min_matches: 30,
            min_inlier_fraction: 0.4,
            max_correction: 0.3,
            max_rotation: 0.12,
            huber: 0.05,
            damping: 1e-6,
            inflation: 20.0,
            noise_floor: 0.02,
            max_range: 5.0,
        }
    }
}

impl MatchParams {
    /// Check every field (positive finite distances, fractions in [0, 1], at least one
    /// iteration and one match).
    ///
    /// # Errors
    /// [`TopoError::InvalidParam`] naming the field.
    pub fn validate(&self) -> Result<(), TopoError> {
        for (f, v) in [
            ("gate", self.gate),
            ("max_correction", self.max_correction),
            ("max_rotation", self.max_rotation),
            ("huber", self.huber),
            ("inflation", self.inflation),
            ("noise_floor", self.noise_floor),
            ("max_range", self.max_range),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(TopoError::param(f, "must be positive and finite"));
            }
        }
        if !(self.damping.is_finite() && self.damping >= 0.0) {
            return Err(TopoError::param(
                "damping",
                "must be non-negative and finite",
            ));
        }
        if !(0.0..=1.0).contains(&self.min_inlier_fraction) {
            return Err(TopoError::param("min_inlier_fraction", "must be in [0, 1]"));
        }
        if self.iterations == 0 || self.iterations > 1000 {
            return Err(TopoError::param("iterations", "must be in 1..=1000"));
        }
        if self.min_matches < 3 {
            return Err(TopoError::param("min_matches", "must be at least 3"));
        }
        Ok(())
    }
}

/// An accepted scan match.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScanMatch {
    /// The matched pose `[x, y, θ]`.
    pub pose: [f64; 3],
    /// Its covariance.
    pub covariance: [[f64; 3]; 3],
    /// Returns paired with a surface at the end.
    pub matches: usize,
    /// Root-mean-square residual of the pairs (m).
    pub rms: f64,
}

/// Match `scan`, taken at the estimate `pose` `[x, y, θ]`, against the known `map`
/// surfaces (see the module documentation). `None` when the match is not accepted.
pub fn match_scan(
    map: &ObstacleSet,
    pose: [f64; 3],
    scan: &RangeScan,
    params: &MatchParams,
) -> Option<ScanMatch> {
    if map.is_empty() {
        return None;
    }
    let local: Vec<(f64, f64)> = scan
        .angles
        .iter()
        .zip(&scan.ranges)
        .filter_map(|(a, r)| {
            r.filter(|r| *r > 0.0 && *r <= params.max_range)
                .map(|r| (r * a.cos(), r * a.sin()))
        })
        .collect();
    if local.len() < params.min_matches {
        return None;
    }
    let mut x = Vector3::new(pose[0], pose[1], pose[2]);
    let mut gate = params.gate;
    let mut last: Option<(Matrix3<f64>, usize, f64)> = None;
    for _ in 0..params.iterations {
        let (c, s) = (x[2].cos(), x[2].sin());
        let mut h = Matrix3::zeros();
        let mut g = Vector3::zeros();
        let (mut count, mut sse) = (0usize, 0.0);
        for &(px, py) in &local {
            let w = Point::new(x[0] + c * px - s * py, x[1] + s * px + c * py);
            let Some((q, id)) = map.nearest(w) else {
                continue;
            };
            if (w - q).norm() > gate {
                continue;
            }
            let n = match id {
                ShapeId::Obstacle(i) => match map.shape(i) {
                    Some(Obstacle::Segment(a, b)) => {
                        let d = *b - *a;
                        let l = d.norm();
                        if l <= 1e-9 {
                            continue;
                        }
                        nalgebra::Vector2::new(-d.y / l, d.x / l)
                    }
                    _ => continue,
                },
                ShapeId::Bounds => continue,
            };
            let d = n.dot(&(w - q));
            let jac = Vector3::new(n.x, n.y, n.x * -(w.y - x[1]) + n.y * (w.x - x[0]));
            let wt = if d.abs() <= params.huber {
                1.0
            } else {
                params.huber / d.abs()
            };
            h += jac * jac.transpose() * wt;
            g += jac * (d * wt);
            count += 1;
            sse += d * d;
        }
        if count < params.min_matches {
            return None;
        }
        let lambda = params.damping * h.trace().max(1e-12);
        let hd = h + Matrix3::identity() * lambda;
        let delta = hd.cholesky()?.solve(&(-g));
        x += delta;
        last = Some((hd, count, sse));
        gate = (gate * 0.7).max(3.0 * params.huber);
        if delta.norm() < 1e-5 {
            break;
        }
    }
    let (h, count, sse) = last?;
    if (count as f64) < params.min_inlier_fraction * local.len() as f64 {
        return None;
    }
    let dx = (x[0] - pose[0]).hypot(x[1] - pose[1]);
    let dth = wrap(x[2] - pose[2]);
    if !(dx <= params.max_correction && dth.abs() <= params.max_rotation) {
        return None;
    }
    let var = (sse / (count.saturating_sub(3).max(1)) as f64).max(params.noise_floor.powi(2));
    let cov = h.try_inverse()? * (var * params.inflation);
    if !cov.iter().all(|v| v.is_finite()) {
        return None;
    }
    Some(ScanMatch {
        pose: [x[0], x[1], wrap(x[2])],
        covariance: [
            [cov[(0, 0)], cov[(0, 1)], cov[(0, 2)]],
            [cov[(1, 0)], cov[(1, 1)], cov[(1, 2)]],
            [cov[(2, 0)], cov[(2, 1)], cov[(2, 2)]],
        ],
        matches: count,
        rms: (sse / count as f64).sqrt(),
    })
}

use crate::geom::wrap_angle as wrap;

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

#[cfg(test)]
mod tests {
    use super::*;

    /// A room's walls as segments and a noiseless scan of them from `pose`.
    fn room() -> ObstacleSet {
        let mut o = ObstacleSet::new();
        let c = [
            (0.0, 0.0),
            (6.0, 0.0),
            (6.0, 4.0),
            (2.5, 4.0),
            (2.5, 2.5),
            (0.0, 2.5),
        ];
        for i in 0..c.len() {
            let (a, b) = (c[i], c[(i + 1) % c.len()]);
            o.add_segment(Point::new(a.0, a.1), Point::new(b.0, b.1))
                .unwrap();
        }
        o
    }

    fn scan_from(o: &ObstacleSet, pose: [f64; 3]) -> RangeScan {
        let angles: Vec<f64> = (0..180)
            .map(|k| k as f64 * std::f64::consts::TAU / 180.0)
            .collect();
        let ranges = angles
            .iter()
            .map(|a| {
                let th = pose[2] + a;
                o.ray_cast(
                    Point::new(pose[0], pose[1]),
                    crate::collision::Vector::new(th.cos(), th.sin()),
                    6.0,
                )
                .map(|h| h.distance)
            })
            .collect();
        RangeScan {
            angles,
            ranges,
            max_range: 6.0,
        }
    }

    #[test]
    fn a_perturbed_pose_is_pulled_back_to_the_truth() {
        let o = room();
        let truth = [3.0, 1.2, 0.3];
        let scan = scan_from(&o, truth);
        let guess = [3.12, 1.1, 0.3 + 3f64.to_radians()];
        let m = match_scan(&o, guess, &scan, &MatchParams::default()).unwrap();
        assert!(
            (m.pose[0] - truth[0]).hypot(m.pose[1] - truth[1]) < 0.01,
            "{m:?}"
        );
        assert!((m.pose[2] - truth[2]).abs() < 0.2f64.to_radians(), "{m:?}");
        assert!(m.rms < 0.01);
        // A correction beyond the limits is refused.
        let far = [3.6, 1.2, 0.3];
        assert!(match_scan(&o, far, &scan, &MatchParams::default()).is_none());
        // An empty map matches nothing.
        assert!(match_scan(&ObstacleSet::new(), guess, &scan, &MatchParams::default()).is_none());
    }

    #[test]
    fn a_corridor_leaves_its_axis_uncertain() {
        let mut o = ObstacleSet::new();
        o.add_segment(Point::new(-20.0, 0.0), Point::new(20.0, 0.0))
            .unwrap();
        o.add_segment(Point::new(-20.0, 1.5), Point::new(20.0, 1.5))
            .unwrap();
        let truth = [0.0, 0.75, 0.0];
        let mut scan = scan_from(&o, truth);
        scan.max_range = 6.0;
        let m = match_scan(&o, [0.05, 0.8, 0.0], &scan, &MatchParams::default()).unwrap();
        // Across the corridor: pinned; along it: the covariance is far larger.
        assert!((m.pose[1] - truth[1]).abs() < 0.01);
        assert!(m.covariance[0][0] > 100.0 * m.covariance[1][1], "{m:?}");
    }

    #[test]
    fn bad_parameters_are_named() {
        let p = MatchParams {
            gate: 0.0,
            ..MatchParams::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("gate"));
        assert!(MatchParams::default().validate().is_ok());
    }
}
