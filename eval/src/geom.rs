//! Exact planar geometry used by world validation and by the independent collision
//! audit of a trajectory: closed-segment intersection, point/segment/polygon
//! distances, even–odd point-in-polygon. Every function is `O(n)` in the number of
//! polygon vertices (or `O(1)` for segments) and uses only `f64` arithmetic.
//!
//! These functions repeat on purpose what `topo_graph::geom` and `topo_graph::collision`
//! compute for the planner (point–segment distance, point-in-polygon): the collision audit
//! must not share code with the system it checks, so a fault there cannot hide itself.

use nalgebra::{Point2, Vector2};

fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

fn orient(a: &Point2<f64>, b: &Point2<f64>, c: &Point2<f64>) -> f64 {
    cross(b - a, c - a)
}

fn on_segment(a: &Point2<f64>, b: &Point2<f64>, p: &Point2<f64>) -> bool {
    p.x >= a.x.min(b.x) && p.x <= a.x.max(b.x) && p.y >= a.y.min(b.y) && p.y <= a.y.max(b.y)
}

/// Whether the closed segments `p1p2` and `q1q2` share at least one point
/// (touching and collinear overlap count). `O(1)`.
pub fn segments_intersect(
    p1: &Point2<f64>,
    p2: &Point2<f64>,
    q1: &Point2<f64>,
    q2: &Point2<f64>,
) -> bool {
    let d1 = orient(q1, q2, p1);
    let d2 = orient(q1, q2, p2);
    let d3 = orient(p1, p2, q1);
    let d4 = orient(p1, p2, q2);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on_segment(q1, q2, p1))
        || (d2 == 0.0 && on_segment(q1, q2, p2))
        || (d3 == 0.0 && on_segment(p1, p2, q1))
        || (d4 == 0.0 && on_segment(p1, p2, q2))
}

/// Euclidean distance from `p` to the closed segment `ab`. `O(1)`.
pub fn point_segment_distance(p: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    if len2 == 0.0 {
        return (p - a).norm();
    }
    let t = ((p - a).dot(&ab) / len2).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

/// Distance between the closed segments `p1p2` and `q1q2` (0 when they meet). `O(1)`.
pub fn segment_segment_distance(
    p1: &Point2<f64>,
    p2: &Point2<f64>,
    q1: &Point2<f64>,
    q2: &Point2<f64>,
) -> f64 {
    if segments_intersect(p1, p2, q1, q2) {
        return 0.0;
    }
    point_segment_distance(p1, q1, q2)
        .min(point_segment_distance(p2, q1, q2))
        .min(point_segment_distance(q1, p1, p2))
        .min(point_segment_distance(q2, p1, p2))
}

/// Even–odd test: whether `p` lies strictly inside the polygon (boundary points
/// may go either way; callers combine it with a boundary distance). `O(n)`.
pub fn point_in_polygon(p: &Point2<f64>, poly: &[Point2<f64>]) -> bool {
    let n = poly.len();
    let mut inside = false;
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let (a, b) = (&poly[i], &poly[j]);
        if (a.y > p.y) != (b.y > p.y) {
            let x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
            if p.x < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Distance from `p` to the polygon as a filled region: 0 inside, else the distance
/// to its boundary. `O(n)`.
pub fn point_polygon_distance(p: &Point2<f64>, poly: &[Point2<f64>]) -> f64 {
    if poly.len() >= 3 && point_in_polygon(p, poly) {
        return 0.0;
    }
    let n = poly.len();
    (0..n)
        .map(|i| point_segment_distance(p, &poly[i], &poly[(i + 1) % n]))
        .fold(f64::INFINITY, f64::min)
}

/// Distance from the closed segment `ab` to the filled polygon (0 when the segment
/// touches or enters it). A disc of radius `r` swept along `ab` is collision-free
/// against the polygon exactly when this is `> r`. `O(n)`.
pub fn segment_polygon_distance(a: &Point2<f64>, b: &Point2<f64>, poly: &[Point2<f64>]) -> f64 {
    if poly.len() >= 3 && (point_in_polygon(a, poly) || point_in_polygon(b, poly)) {
        return 0.0;
    }
    let n = poly.len();
    (0..n)
        .map(|i| segment_segment_distance(a, b, &poly[i], &poly[(i + 1) % n]))
        .fold(f64::INFINITY, f64::min)
}

/// Twice the signed area of the polygon (positive when counter-clockwise). `O(n)`.
pub fn polygon_area2(poly: &[Point2<f64>]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|i| {
            let (a, b) = (&poly[i], &poly[(i + 1) % n]);
            a.x * b.y - b.x * a.y
        })
        .sum()
}

/// Indices `(i, j)` of the first pair of edges of the closed polygon that meet
/// although they are not neighbours, or of neighbouring edges that fold back onto
/// each other; `None` when the polygon is simple. Edge `i` runs from vertex `i` to
/// vertex `i+1`. `O(n²)`.
pub fn self_intersection(poly: &[Point2<f64>]) -> Option<(usize, usize)> {
    let n = poly.len();
    for i in 0..n {
        let (a1, a2) = (&poly[i], &poly[(i + 1) % n]);
        for j in (i + 1)..n {
            let (b1, b2) = (&poly[j], &poly[(j + 1) % n]);
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            if adjacent {
                // Neighbours share one vertex; they must not overlap beyond it.
                let shared = if j == i + 1 { a2 } else { a1 };
                let (u, v) = if j == i + 1 { (a1, b2) } else { (a2, b1) };
                let du = u - shared;
                let dv = v - shared;
                if cross(du, dv) == 0.0 && du.dot(&dv) > 0.0 {
                    return Some((i, j));
                }
            } else if segments_intersect(a1, a2, b1, b2) {
                return Some((i, j));
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64) -> Point2<f64> {
        Point2::new(x, y)
    }

    #[test]
    fn crossing_and_touching_segments() {
        assert!(segments_intersect(
            &p(0., 0.),
            &p(1., 1.),
            &p(0., 1.),
            &p(1., 0.)
        ));
        assert!(segments_intersect(
            &p(0., 0.),
            &p(1., 0.),
            &p(1., 0.),
            &p(2., 5.)
        ));
        assert!(!segments_intersect(
            &p(0., 0.),
            &p(1., 0.),
            &p(0., 1.),
            &p(1., 1.)
        ));
        assert!(segments_intersect(
            &p(0., 0.),
            &p(2., 0.),
            &p(1., 0.),
            &p(3., 0.)
        ));
        assert!(!segments_intersect(
            &p(0., 0.),
            &p(1., 0.),
            &p(2., 0.),
            &p(3., 0.)
        ));
    }

    #[test]
    fn distances() {
        let sq = [p(0., 0.), p(1., 0.), p(1., 1.), p(0., 1.)];
        assert_eq!(point_polygon_distance(&p(0.5, 0.5), &sq), 0.0);
        assert!((point_polygon_distance(&p(2.0, 0.5), &sq) - 1.0).abs() < 1e-12);
        assert!((segment_polygon_distance(&p(-1., 2.), &p(2., 2.), &sq) - 1.0).abs() < 1e-12);
        assert_eq!(
            segment_polygon_distance(&p(-1., 0.5), &p(2., 0.5), &sq),
            0.0
        );
        assert!((polygon_area2(&sq) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn bow_tie_is_self_intersecting() {
        let bow = [p(0., 0.), p(1., 1.), p(1., 0.), p(0., 1.)];
        assert!(self_intersection(&bow).is_some());
        let sq = [p(0., 0.), p(1., 0.), p(1., 1.), p(0., 1.)];
        assert!(self_intersection(&sq).is_none());
        let spike = [p(0., 0.), p(2., 0.), p(1., 0.), p(1., 1.)];
        assert!(self_intersection(&spike).is_some());
        let tri = [p(0., 0.), p(1., 0.), p(0., 1.)];
        assert!(self_intersection(&tri).is_none());
    }
}
