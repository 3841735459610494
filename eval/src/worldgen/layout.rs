//! The layout every kind draws into: obstacle polygons in a `w × h` frame, with the
//! spacing tests and the convex shapes the kinds share.

use nalgebra::Point2;
use rand::RngExt;
use rand::rngs::ChaCha8Rng;

use crate::geom;
use crate::reach;

/// A uniform draw in `[lo, hi)`, or `lo` when the interval is empty.
pub(super) fn uni(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

pub(super) fn round_mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// Obstacles in a `w × h` frame with its origin at the lower left corner.
#[derive(Debug, Clone)]
pub(super) struct Layout {
    pub(super) w: f64,
    pub(super) h: f64,
    pub(super) polys: Vec<Vec<Point2<f64>>>,
}

pub(super) type Box2 = (Point2<f64>, Point2<f64>);

/// Whether the boxes `a` and `b` come closer than `gap` (a cheap pre-test).
pub(super) fn boxes_near(a: &Box2, b: &Box2, gap: f64) -> bool {
    !(b.0.x > a.1.x + gap || b.1.x < a.0.x - gap || b.0.y > a.1.y + gap || b.1.y < a.0.y - gap)
}

impl Layout {
    pub(super) fn new(w: f64, h: f64) -> Layout {
        Layout {
            w,
            h,
            polys: Vec::new(),
        }
    }

    /// Add the rectangle `[x0, x1] × [y0, y1]` clipped to the frame (dropped when the
    /// clipped rectangle is thinner than 1 cm).
    pub(super) fn rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64) {
        let (x0, x1) = (x0.max(0.0), x1.min(self.w));
        let (y0, y1) = (y0.max(0.0), y1.min(self.h));
        if x1 - x0 >= 0.01 && y1 - y0 >= 0.01 {
            self.polys.push(vec![
                Point2::new(x0, y0),
                Point2::new(x1, y0),
                Point2::new(x1, y1),
                Point2::new(x0, y1),
            ]);
        }
    }

    /// A horizontal wall of thickness `t` centred on `y` from `x0` to `x1`.
    pub(super) fn hwall(&mut self, x0: f64, x1: f64, y: f64, t: f64) {
        self.rect(x0, y - t / 2.0, x1, y + t / 2.0);
    }

    /// A vertical wall of thickness `t` centred on `x` from `y0` to `y1`.
    pub(super) fn vwall(&mut self, x: f64, y0: f64, y1: f64, t: f64) {
        self.rect(x - t / 2.0, y0, x + t / 2.0, y1);
    }

    /// Whether the convex polygon `poly` keeps at least `gap` from the frame's walls and
    /// from every polygon in `self.polys` (whose boxes are `boxes`). `O(Σ P·P')` over
    /// the polygons whose boxes come within `gap`.
    pub(super) fn separated(&self, boxes: &[Box2], poly: &[Point2<f64>], gap: f64) -> bool {
        if poly
            .iter()
            .any(|p| p.x < gap || p.y < gap || p.x > self.w - gap || p.y > self.h - gap)
        {
            return false;
        }
        let bb = reach::bbox(poly);
        self.polys
            .iter()
            .zip(boxes)
            .all(|(q, qb)| !boxes_near(&bb, qb, gap) || polygon_distance(poly, q) >= gap)
    }

    /// Add `poly` when [`Layout::separated`] holds, keeping `boxes` in step.
    pub(super) fn push_separated(
        &mut self,
        boxes: &mut Vec<Box2>,
        poly: Vec<Point2<f64>>,
        gap: f64,
    ) -> bool {
        if boxes.len() != self.polys.len() {
            *boxes = self.polys.iter().map(|q| reach::bbox(q)).collect();
        }
        if self.separated(boxes, &poly, gap) {
            boxes.push(reach::bbox(&poly));
            self.polys.push(poly);
            true
        } else {
            false
        }
    }

    /// Swap the axes.
    pub(super) fn transpose(&mut self) {
        std::mem::swap(&mut self.w, &mut self.h);
        for poly in &mut self.polys {
            for p in poly.iter_mut() {
                *p = Point2::new(p.y, p.x);
            }
        }
    }
}

/// Distance between two filled polygons (0 when they meet): the smallest
/// vertex-to-edge distance either way, or 0 when an edge of one crosses an edge of the
/// other or a vertex lies inside the other. Plain `f64` arithmetic. `O(P·P')`.
pub(super) fn polygon_distance(a: &[Point2<f64>], b: &[Point2<f64>]) -> f64 {
    if geom::point_in_polygon(&a[0], b) || geom::point_in_polygon(&b[0], a) {
        return 0.0;
    }
    let xy = |p: &Point2<f64>| [p.x, p.y];
    let mut d2 = f64::INFINITY;
    for (u, v) in [(a, b), (b, a)] {
        for p in u {
            for j in 0..v.len() {
                let (e0, e1) = (xy(&v[j]), xy(&v[(j + 1) % v.len()]));
                d2 = d2.min(reach::point_segment_dist2(p.x, p.y, e0, e1));
            }
        }
    }
    let orient = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
    };
    for i in 0..a.len() {
        let (p1, p2) = (xy(&a[i]), xy(&a[(i + 1) % a.len()]));
        for j in 0..b.len() {
            let (q1, q2) = (xy(&b[j]), xy(&b[(j + 1) % b.len()]));
            let (d1, d2_, d3, d4) = (
                orient(q1, q2, p1),
                orient(q1, q2, p2),
                orient(p1, p2, q1),
                orient(p1, p2, q2),
            );
            if d1 * d2_ < 0.0 && d3 * d4 < 0.0 {
                return 0.0;
            }
        }
    }
    d2.sqrt()
}

/// A random convex shape centred at `c`: a rotated box with sides in `box_sides`, a
/// regular polygon (3–6 vertices) of circumradius in `ngon_radius`, or (when
/// `plank_len` is given) a thin plank.
pub(super) fn convex_shape(
    rng: &mut ChaCha8Rng,
    c: Point2<f64>,
    box_sides: (f64, f64),
    ngon_radius: (f64, f64),
    plank_len: Option<(f64, f64)>,
) -> Vec<Point2<f64>> {
    let angle = uni(rng, 0.0, std::f64::consts::PI);
    let u: f64 = rng.random();
    let local: Vec<(f64, f64)> = if u < 0.5 || (plank_len.is_none() && u >= 0.8) {
        let a = uni(rng, box_sides.0, box_sides.1) / 2.0;
        let b = uni(rng, box_sides.0, box_sides.1) / 2.0;
        vec![(-a, -b), (a, -b), (a, b), (-a, b)]
    } else if u < 0.8 {
        let n = rng.random_range(3..7);
        let r = uni(rng, ngon_radius.0, ngon_radius.1);
        (0..n)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / n as f64;
                (r * t.cos(), r * t.sin())
            })
            .collect()
    } else {
        let (l0, l1) = plank_len.unwrap_or((1.0, 1.0));
        let a = uni(rng, l0, l1) / 2.0;
        let b = uni(rng, 0.12, 0.2) / 2.0;
        vec![(-a, -b), (a, -b), (a, b), (-a, b)]
    };
    let (s, co) = angle.sin_cos();
    local
        .into_iter()
        .map(|(x, y)| Point2::new(c.x + co * x - s * y, c.y + s * x + co * y))
        .collect()
}

/// Short side for a kind whose aspect ratio is drawn in `[lo, hi)`.
pub(super) fn short_side(rng: &mut ChaCha8Rng, size: f64, lo: f64, hi: f64) -> f64 {
    size * uni(rng, lo, hi)
}
