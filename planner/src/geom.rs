//! Small planar geometry shared by the planner modules.

use serde::{Deserialize, Serialize};

/// A planar pose: position in metres and heading in radians (counter-clockwise from +x).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Pose2 {
    /// x position (m).
    pub x: f64,
    /// y position (m).
    pub y: f64,
    /// Heading (rad).
    pub theta: f64,
}

impl Pose2 {
    /// A pose from its parts.
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Pose2 { x, y, theta }
    }

    /// The position as an array.
    pub fn xy(&self) -> [f64; 2] {
        [self.x, self.y]
    }

    /// Express a world point in this pose's frame (x forward, y left).
    pub fn to_local(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.theta.sin_cos();
        let dx = p[0] - self.x;
        let dy = p[1] - self.y;
        [c * dx + s * dy, -s * dx + c * dy]
    }

    /// Compose with a relative motion `(dx, dy, dtheta)` given in this pose's frame.
    pub fn compose(&self, dx: f64, dy: f64, dtheta: f64) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2 {
            x: self.x + c * dx - s * dy,
            y: self.y + s * dx + c * dy,
            theta: wrap_angle(self.theta + dtheta),
        }
    }
}

pub use topo_graph::geom::wrap_angle;

/// Euclidean distance of two points.
pub fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Distance from `p` to the segment `a`–`b`, and the parameter t∈\[0,1\] of the nearest point.
///
/// The projection is [`topo_graph::geom::closest_on_segment`]; the distance is taken with
/// `hypot`, as [`dist`].
pub fn point_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> (f64, f64) {
    let (q, t) = topo_graph::geom::closest_on_segment(p, a, b);
    (dist(p, q), t)
}

/// Distance from `p` to a polyline (infinite if the polyline is empty). O(n).
pub fn point_polyline(p: [f64; 2], path: &[[f64; 2]]) -> f64 {
    match path.len() {
        0 => f64::INFINITY,
        1 => dist(p, path[0]),
        _ => path
            .windows(2)
            .map(|w| point_segment(p, w[0], w[1]).0)
            .fold(f64::INFINITY, f64::min),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_is_in_range() {
        for k in -20..20 {
            let a = wrap_angle(k as f64 * 0.77);
            assert!(a > -std::f64::consts::PI - 1e-12 && a <= std::f64::consts::PI + 1e-12);
        }
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn local_roundtrip() {
        let p = Pose2::new(1.0, 2.0, 0.7);
        let q = p.compose(0.5, -0.2, 0.1);
        let l = p.to_local(q.xy());
        assert!((l[0] - 0.5).abs() < 1e-12 && (l[1] + 0.2).abs() < 1e-12);
    }

    #[test]
    fn polyline_distance() {
        let path = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]];
        assert!((point_polyline([0.5, 0.3], &path) - 0.3).abs() < 1e-12);
        assert!((point_polyline([2.0, 0.5], &path) - 1.0).abs() < 1e-12);
    }
}
