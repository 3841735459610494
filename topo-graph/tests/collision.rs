//! Collision queries against brute-force geometry, and a checker implemented from outside.

use proptest::prelude::*;
use topo_graph::collision::{DiscChecker, ObstacleSet, Point, ValidityChecker};

/// Random axis-aligned-ish convex and non-convex polygons, circles and segments.
fn world(seed: &[(f64, f64, f64, u8)]) -> ObstacleSet {
    let mut o = ObstacleSet::new();
    o.set_bounds(-6.0, -6.0, 6.0, 6.0).unwrap();
    for &(x, y, s, kind) in seed {
        match kind % 3 {
            0 => {
                // a non-convex "U"
                let pts = [
                    (0.0, 0.0),
                    (3.0, 0.0),
                    (3.0, 2.0),
                    (2.0, 2.0),
                    (2.0, 1.0),
                    (1.0, 1.0),
                    (1.0, 2.0),
                    (0.0, 2.0),
                ];
                let pts: Vec<Point> = pts
                    .iter()
                    .map(|(a, b)| Point::new(x + a * s, y + b * s))
                    .collect();
                o.add_polygon(&pts).unwrap();
            }
            1 => {
                o.add_circle(Point::new(x, y), 0.1 + 0.3 * s).unwrap();
            }
            _ => {
                o.add_segment(Point::new(x, y), Point::new(x + s, y - 0.7 * s))
                    .unwrap();
            }
        }
    }
    o
}

fn shapes() -> impl Strategy<Value = Vec<(f64, f64, f64, u8)>> {
    prop::collection::vec((-5.0..4.0f64, -5.0..4.0f64, 0.2..1.0f64, 0u8..3), 1..8)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// If any sampled point of the sweep is in collision, the exact test must say so;
    /// if the exact test says "clear", every sample is clear.
    #[test]
    fn swept_disc_is_conservative_wrt_sampling(
        s in shapes(),
        ax in -5.5..5.5f64, ay in -5.5..5.5f64, bx in -5.5..5.5f64, by in -5.5..5.5f64,
        r in 0.0..0.5f64,
    ) {
        let o = world(&s);
        let (a, b) = (Point::new(ax, ay), Point::new(bx, by));
        let clear = o.segment_clear(a, b, r);
        let n = 400;
        let sampled_hit = (0..=n).any(|i| {
            let t = i as f64 / n as f64;
            o.disc_collides(a + (b - a) * t, r)
        });
        if sampled_hit {
            prop_assert!(!clear);
        }
        if clear {
            // exact: the sweep keeps distance >= r from all surfaces
            prop_assert!(o.segment_distance(a, b, 10.0) >= r);
        }
    }

    /// disc_collides agrees with the signed distance.
    #[test]
    fn disc_agrees_with_distance(s in shapes(), x in -5.9..5.9f64, y in -5.9..5.9f64, r in 0.01..0.5f64) {
        let o = world(&s);
        let p = Point::new(x, y);
        let d = o.distance(p);
        prop_assert_eq!(o.disc_collides(p, r), d < r, "d = {}", d);
        if let Some(q) = o.nearest_point(p) {
            prop_assert!(((p - q).norm() - d.abs()).abs() < 1e-9);
        }
    }

    /// A ray's hit point lies on a surface, and nothing is closer along the ray.
    #[test]
    fn ray_hit_is_first_surface(s in shapes(), x in -5.9..5.9f64, y in -5.9..5.9f64, th in 0.0..std::f64::consts::TAU) {
        let o = world(&s);
        let p = Point::new(x, y);
        prop_assume!(!o.point_occupied(p));
        let dir = topo_graph::collision::Vector::new(th.cos(), th.sin());
        let hit = o.ray_cast(p, dir, 100.0).expect("bounds always hit");
        prop_assert!(o.distance(hit.point).abs() < 1e-7);
        if hit.distance > 1e-6 {
            let before = p + dir * (hit.distance * 0.999);
            prop_assert!(o.segment_clear(p, before, 0.0));
        }
    }
}

/// A checker written outside the crate: a disc inside a circular arena.
struct Arena {
    radius: f64,
}

impl ValidityChecker for Arena {
    fn is_valid(&self, p: Point) -> bool {
        p.coords.norm() < self.radius
    }
    fn clearance(&self, p: Point) -> f64 {
        self.radius - p.coords.norm()
    }
    fn motion_valid(&self, a: Point, b: Point) -> bool {
        // a disc is convex: a segment between two inside points stays inside
        self.is_valid(a) && self.is_valid(b)
    }
}

#[test]
fn external_checker_and_disc_checker_share_the_trait() {
    fn count_valid(c: &dyn ValidityChecker, pts: &[Point]) -> usize {
        pts.iter().filter(|p| c.is_valid(**p)).count()
    }
    let pts = [
        Point::new(0.0, 0.0),
        Point::new(3.0, 0.0),
        Point::new(0.5, 0.5),
    ];
    assert_eq!(count_valid(&Arena { radius: 1.0 }, &pts), 2);
    let mut o = ObstacleSet::new();
    o.add_circle(Point::new(3.0, 0.0), 0.5).unwrap();
    let d = DiscChecker::new(&o, 0.2).unwrap();
    assert_eq!(count_valid(&d, &pts), 2);
    assert!(!d.motion_valid(Point::new(0.0, 0.0), Point::new(5.0, 0.0)));
    assert!(d.motion_valid(Point::new(0.0, 0.0), Point::new(5.0, 2.0)));
}
