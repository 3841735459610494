//! Property tests: PRM paths over random worlds keep the robot disc clear under exact
//! geometry (checked by an independent brute-force distance computation here, not by the
//! crate's collision code) and join start and goal exactly; the PRM also runs on a
//! validity checker implemented outside the crate.

use proptest::prelude::*;
use topo_graph::collision::{DiscChecker, ObstacleSet, Point, ValidityChecker};
use topo_graph::error::TopoError;
use topo_graph::prm::{Prm, PrmParams};

#[derive(Debug, Clone)]
enum Shape {
    Box { x0: f64, y0: f64, x1: f64, y1: f64 },
    Circle { x: f64, y: f64, r: f64 },
}

/// Independent closest-point distance from point `p` to segment `a b`.
fn pt_seg(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let l2 = dx * dx + dy * dy;
    let t = if l2 == 0.0 {
        0.0
    } else {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0)
    };
    ((p.0 - a.0 - t * dx).powi(2) + (p.1 - a.1 - t * dy).powi(2)).sqrt()
}

fn cross(o: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
}

fn seg_seg(a: (f64, f64), b: (f64, f64), c: (f64, f64), d: (f64, f64)) -> f64 {
    let proper = cross(a, b, c) * cross(a, b, d) < 0.0 && cross(c, d, a) * cross(c, d, b) < 0.0;
    if proper {
        return 0.0;
    }
    pt_seg(a, c, d)
        .min(pt_seg(b, c, d))
        .min(pt_seg(c, a, b))
        .min(pt_seg(d, a, b))
}

/// Clearance of the motion `a b` from a shape (negative / zero when inside or crossing).
fn clearance(s: &Shape, a: (f64, f64), b: (f64, f64)) -> f64 {
    match *s {
        Shape::Circle { x, y, r } => pt_seg((x, y), a, b) - r,
        Shape::Box { x0, y0, x1, y1 } => {
            let inside = |p: (f64, f64)| p.0 > x0 && p.0 < x1 && p.1 > y0 && p.1 < y1;
            if inside(a) || inside(b) {
                return -1.0;
            }
            let c = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)];
            (0..4)
                .map(|i| seg_seg(a, b, c[i], c[(i + 1) % 4]))
                .fold(f64::INFINITY, f64::min)
        }
    }
}

fn shapes() -> impl Strategy<Value = Vec<Shape>> {
    let one = prop_oneof![
        (0.5..8.5f64, 0.5..8.5f64, 0.2..2.5f64, 0.2..2.5f64).prop_map(|(x, y, w, h)| Shape::Box {
            x0: x,
            y0: y,
            x1: (x + w).min(9.8),
            y1: (y + h).min(9.8),
        }),
        (0.5..9.5f64, 0.5..9.5f64, 0.1..0.8f64).prop_map(|(x, y, r)| Shape::Circle { x, y, r }),
    ];
    prop::collection::vec(one, 1..12)
}

fn build(shapes: &[Shape]) -> ObstacleSet {
    let mut o = ObstacleSet::new();
    o.set_bounds(0.0, 0.0, 10.0, 10.0).unwrap();
    for s in shapes {
        match *s {
            Shape::Box { x0, y0, x1, y1 } => {
                o.add_polygon(&[
                    Point::new(x0, y0),
                    Point::new(x1, y0),
                    Point::new(x1, y1),
                    Point::new(x0, y1),
                ])
                .unwrap();
            }
            Shape::Circle { x, y, r } => {
                o.add_circle(Point::new(x, y), r).unwrap();
            }
        }
    }
    o
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(40))]

    #[test]
    fn prm_paths_are_exactly_clear_and_join_endpoints(
        world in shapes(),
        sx in 0.3..9.7f64, sy in 0.3..9.7f64, gx in 0.3..9.7f64, gy in 0.3..9.7f64,
        seed in 0u64..1000,
    ) {
        let r = 0.2;
        let o = build(&world);
        let c = DiscChecker::new(&o, r).unwrap();
        let (s, g) = (Point::new(sx, sy), Point::new(gx, gy));
        prop_assume!(c.is_valid(s) && c.is_valid(g));
        let mut prm = Prm::build(&c, Point::new(0.0, 0.0), Point::new(10.0, 10.0),
            PrmParams { samples: 250, seed, ..PrmParams::default() }).unwrap();
        match prm.plan(&c, s, g) {
            Ok(path) => {
                prop_assert_eq!(path.points[0], s);
                prop_assert_eq!(*path.points.last().unwrap(), g);
                for w in path.points.windows(2) {
                    let (a, b) = ((w[0].x, w[0].y), (w[1].x, w[1].y));
                    for sh in &world {
                        let cl = clearance(sh, a, b);
                        prop_assert!(cl >= r - 1e-9, "{:?} -> {:?} clearance {} from {:?}", a, b, cl, sh);
                    }
                    for p in [a, b] {
                        prop_assert!(p.0 >= r - 1e-9 && p.0 <= 10.0 - r + 1e-9);
                        prop_assert!(p.1 >= r - 1e-9 && p.1 <= 10.0 - r + 1e-9);
                    }
                }
                let len: f64 = path.points.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
                prop_assert!((len - path.length).abs() < 1e-9);
            }
            Err(TopoError::NoPath { .. }) => {}
            Err(e) => prop_assert!(false, "unexpected error {}", e),
        }
    }
}

/// A validity checker written outside the crate: an annulus (ring corridor) between radii
/// 2 and 4 around the origin, for a disc of radius 0.25.
struct Annulus;

impl ValidityChecker for Annulus {
    fn is_valid(&self, p: Point) -> bool {
        let d = p.coords.norm();
        (2.25..=3.75).contains(&d)
    }
    fn clearance(&self, p: Point) -> f64 {
        let d = p.coords.norm();
        (d - 2.25).min(3.75 - d)
    }
    fn motion_valid(&self, a: Point, b: Point) -> bool {
        // outer circle convex: endpoints inside suffice; inner disc: distance of the
        // segment from the origin
        if !(self.is_valid(a) && self.is_valid(b)) {
            return false;
        }
        let ab = b - a;
        let t = if ab.norm_squared() > 0.0 {
            (-a.coords.dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (a.coords + ab * t).norm() >= 2.25
    }
}

#[test]
fn prm_on_an_external_checker() {
    let (s, g) = (Point::new(3.0, 0.0), Point::new(-3.0, 0.0));
    let mut prm = Prm::build(
        &Annulus,
        Point::new(-4.0, -4.0),
        Point::new(4.0, 4.0),
        PrmParams::default(),
    )
    .unwrap();
    let path = prm.plan(&Annulus, s, g).unwrap();
    assert_eq!(path.points[0], s);
    assert_eq!(*path.points.last().unwrap(), g);
    assert!(path.is_valid(&Annulus));
    // half way round the ring at a radius of at least 2.25
    assert!(
        path.length >= std::f64::consts::PI * 2.25 - 1e-9,
        "{}",
        path.length
    );
    assert!(path.length <= std::f64::consts::PI * 3.0, "{}", path.length);
    let costs = prm
        .cost_to_go(&Annulus, s, &[g, Point::new(0.0, 0.0)])
        .unwrap();
    assert!(costs[0].is_some() && costs[1].is_none());
}
