//! Plane geometry in plain `f64`, the one copy for this crate and the crates above it
//! (planner, eval): angle wrapping, the clamped projection of a point on a segment and
//! the point–segment distance built on it, and the crossing-number point-in-polygon test.
//!
//! **Projection.** The point of the closed segment `a b` nearest to `p` is `a + t·(b − a)`
//! with `t = clamp((p − a)·(b − a) / |b − a|², 0, 1)`; a degenerate segment (`|b − a|² = 0`)
//! is its point `a` (`t = 0`).
//!
//! **Point in polygon.** Even–odd rule over the edges `(v[i], v[i−1])`: an edge counts
//! when it straddles the horizontal line through `p` (half-open on y) and crosses it to
//! the right of `p`. Points exactly on the boundary may go either way; callers treat the
//! boundary with distance tests.
//!
//! (qmap depends on no other workspace member and keeps its own angle wrap,
//! `qmap::estimate::wrap_angle`, with the same arithmetic. `eval`'s collision audit keeps
//! its own geometry on purpose, so that it checks the planner independently.)

use std::f64::consts::{PI, TAU};

/// Wrap an angle to `(−π, π]`. `O(1)`.
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    let r = a.rem_euclid(TAU);
    if r > PI { r - TAU } else { r }
}

/// The point of the closed segment `a b` nearest to `p`, and its parameter `t ∈ [0, 1]`
/// (see the module docs). `O(1)`.
#[inline]
pub fn closest_on_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> ([f64; 2], f64) {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    if l2 <= 0.0 {
        return (a, 0.0);
    }
    let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0);
    ([a[0] + dx * t, a[1] + dy * t], t)
}

/// Squared Euclidean distance from `p` to the closed segment `a b`. `O(1)`.
#[inline]
pub fn point_segment_distance_squared(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (q, _) = closest_on_segment(p, a, b);
    let (ex, ey) = (p[0] - q[0], p[1] - q[1]);
    ex * ex + ey * ey
}

/// Even–odd test: whether `p` lies inside the polygon `ring` (any vertex type that
/// converts to `[x, y]`; boundary points may go either way). `O(n)`.
#[inline]
pub fn point_in_polygon<P: Copy + Into<[f64; 2]>>(p: [f64; 2], ring: &[P]) -> bool {
    let n = ring.len();
    let mut inside = false;
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let (a, b): ([f64; 2], [f64; 2]) = (ring[i].into(), ring[j].into());
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if p[0] < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wraps_to_half_open_interval() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-12);
    }

    #[test]
    fn projection_clamps_and_handles_points() {
        assert_eq!(
            closest_on_segment([0.5, 1.0], [0.0, 0.0], [1.0, 0.0]),
            ([0.5, 0.0], 0.5)
        );
        assert_eq!(
            closest_on_segment([-1.0, 1.0], [0.0, 0.0], [1.0, 0.0]),
            ([0.0, 0.0], 0.0)
        );
        assert_eq!(
            closest_on_segment([3.0, 4.0], [1.0, 1.0], [1.0, 1.0]),
            ([1.0, 1.0], 0.0)
        );
        assert_eq!(
            point_segment_distance_squared([3.0, 4.0], [0.0, 0.0], [0.0, 0.0]),
            25.0
        );
    }

    #[test]
    fn square_contains_its_centre_only() {
        let sq = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
        assert!(point_in_polygon([1.0, 1.0], &sq));
        assert!(!point_in_polygon([3.0, 1.0], &sq));
        assert!(!point_in_polygon([1.0, 3.0], &sq));
        assert!(!point_in_polygon::<[f64; 2]>([0.0, 0.0], &[]));
    }
}
