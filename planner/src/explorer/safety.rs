//! The reactive safety check on the latest range scan, and path bookkeeping of the core.

use topo_graph::Point;
use topo_graph::collision::segment_point_distance;
use topo_graph::scan::RangeScan;

/// Would the forward motion of this cycle (plus `lookahead`) bring a disc of `radius`
/// within `margin` of a scan return? Pure geometry in the robot frame: the chord of the
/// commanded arc, extended by `lookahead`, against every return point. When the robot is
/// already that close to a surface, only a motion that reduces its clearance (the
/// distance to the nearest return) counts as unsafe, so it can still drive along or away
/// from the surface. `O(N)` for `N` beams.
pub fn motion_unsafe(
    scan: &RangeScan,
    v: f64,
    omega: f64,
    dt: f64,
    radius: f64,
    margin: f64,
    lookahead: f64,
) -> bool {
    if v.abs() < 1e-9 {
        return false;
    }
    let dth = omega * dt;
    let chord = if dth.abs() < 1e-12 {
        v * dt
    } else {
        2.0 * (v / omega) * (dth / 2.0).sin()
    };
    let len = chord.abs() + lookahead;
    let dir = dth / 2.0
        + if chord < 0.0 {
            std::f64::consts::PI
        } else {
            0.0
        };
    let a = Point::new(0.0, 0.0);
    let b = Point::new(len * dir.cos(), len * dir.sin());
    // Closest return to the swept segment, and to the robot now.
    let (mut swept, mut now) = (f64::INFINITY, f64::INFINITY);
    for (ang, r) in scan.angles.iter().zip(&scan.ranges) {
        if let Some(r) = *r {
            let p = Point::new(r * ang.cos(), r * ang.sin());
            swept = swept.min(segment_point_distance(p, a, b));
            now = now.min(r);
        }
    }
    // swept ≤ now always (the segment starts at the centre); equal when the motion does
    // not reduce the clearance.
    swept < radius + margin && swept < now - 1e-9
}

/// The part of a polyline after the point nearest to `p` (starting at `p`). `O(n)`.
pub fn remaining_path(path: &[[f64; 2]], p: [f64; 2]) -> Vec<[f64; 2]> {
    if path.len() < 2 {
        return path.to_vec();
    }
    let q = Point::new(p[0], p[1]);
    let mut best = (f64::INFINITY, 0usize);
    for i in 0..path.len() - 1 {
        let a = Point::new(path[i][0], path[i][1]);
        let b = Point::new(path[i + 1][0], path[i + 1][1]);
        let d = segment_point_distance(q, a, b);
        if d < best.0 {
            best = (d, i);
        }
    }
    let mut out = vec![p];
    out.extend_from_slice(&path[best.1 + 1..]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scan of a straight wall `y = c` in the robot frame (beams every degree).
    fn wall(c: f64) -> RangeScan {
        let angles: Vec<f64> = (0..360).map(|k| (k as f64).to_radians()).collect();
        let ranges = angles
            .iter()
            .map(|a: &f64| {
                let s = a.sin();
                (s * c > 1e-9).then(|| c / s).filter(|r| *r < 6.0)
            })
            .collect();
        RangeScan {
            angles,
            ranges,
            max_range: 6.0,
        }
    }

    #[test]
    fn motion_toward_a_near_surface_is_unsafe_away_from_it_is_not() {
        let (r, m, look, dt) = (0.2, 0.04, 0.1, 0.1);
        // A wall on the left at y = 0.22, inside radius + margin = 0.24.
        let near = wall(0.22);
        // Straight ahead along the wall: the returns beside the robot come no closer.
        assert!(!motion_unsafe(&near, 0.3, 0.0, dt, r, m, look));
        // Turning left (towards the wall) brings the disc closer: unsafe.
        assert!(motion_unsafe(&near, 0.3, 1.5, dt, r, m, look));
        // Turning right (away) is allowed.
        assert!(!motion_unsafe(&near, 0.3, -1.5, dt, r, m, look));
        // A wall well clear on the left: any of the three is fine.
        let far = wall(0.6);
        for w in [-1.5, 0.0, 1.5] {
            assert!(!motion_unsafe(&far, 0.3, w, dt, r, m, look));
        }
        // Standing still is always safe.
        assert!(!motion_unsafe(&near, 0.0, 1.5, dt, r, m, look));
    }

    #[test]
    fn a_surface_ahead_within_reach_is_unsafe() {
        // Rotate the wall scan by −90°: the wall y = 0.3 becomes x = 0.3, straight ahead.
        let mut s = wall(0.3);
        for a in s.angles.iter_mut() {
            *a -= std::f64::consts::FRAC_PI_2;
        }
        assert!(motion_unsafe(&s, 0.3, 0.0, 0.1, 0.2, 0.04, 0.1));
        // Backing away from it is not.
        assert!(!motion_unsafe(&s, -0.3, 0.0, 0.1, 0.2, 0.04, 0.1));
    }

    #[test]
    fn remaining_path_starts_at_the_robot() {
        let path = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]];
        assert_eq!(
            remaining_path(&path, [1.0, 0.4]),
            vec![[1.0, 0.4], [1.0, 1.0]]
        );
        assert_eq!(remaining_path(&path[..1], [5.0, 5.0]), vec![[0.0, 0.0]]);
    }
}
