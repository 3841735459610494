//! Line fitting of the topological feature graph: scatter sums and their total least
//! squares line, surfaces as fitted pieces with an extent along the line, and the
//! iterative end-point fit (IEPF) that splits a scan run at the point farthest from its
//! chord.

use serde::{Deserialize, Serialize};

use super::VertexKind;
use crate::collision::{Point, Vector};

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub(super) struct Scatter {
    pub(super) n: f64,
    pub(super) sx: f64,
    pub(super) sy: f64,
    pub(super) sxx: f64,
    pub(super) sxy: f64,
    pub(super) syy: f64,
}

impl Scatter {
    pub(super) fn add(&mut self, p: Point) {
        self.n += 1.0;
        self.sx += p.x;
        self.sy += p.y;
        self.sxx += p.x * p.x;
        self.sxy += p.x * p.y;
        self.syy += p.y * p.y;
    }

    pub(super) fn merge(&mut self, o: &Scatter) {
        self.n += o.n;
        self.sx += o.sx;
        self.sy += o.sy;
        self.sxx += o.sxx;
        self.sxy += o.sxy;
        self.syy += o.syy;
    }

    /// Centroid and principal direction (total least squares line).
    pub(super) fn fit(&self) -> (Point, Vector) {
        let n = self.n.max(1.0);
        let (mx, my) = (self.sx / n, self.sy / n);
        let cxx = self.sxx / n - mx * mx;
        let cxy = self.sxy / n - mx * my;
        let cyy = self.syy / n - my * my;
        let th = 0.5 * (2.0 * cxy).atan2(cxx - cyy);
        (Point::new(mx, my), Vector::new(th.cos(), th.sin()))
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(super) struct Surface {
    pub(super) scatter: Scatter,
    pub(super) c: Point,
    pub(super) d: Vector,
    pub(super) t0: f64,
    pub(super) t1: f64,
    pub(super) kinds: [VertexKind; 2],
}

impl Surface {
    pub(super) fn from_points(pts: &[Point], k0: VertexKind, k1: VertexKind) -> Surface {
        let mut s = Scatter::default();
        for p in pts {
            s.add(*p);
        }
        let (c, d) = s.fit();
        let ta = (pts[0] - c).dot(&d);
        let tb = (pts[pts.len() - 1] - c).dot(&d);
        let (t0, t1, kinds) = if ta <= tb {
            (ta, tb, [k0, k1])
        } else {
            (tb, ta, [k1, k0])
        };
        Surface {
            scatter: s,
            c,
            d,
            t0,
            t1,
            kinds,
        }
    }

    pub(super) fn a(&self) -> Point {
        self.c + self.d * self.t0
    }

    pub(super) fn b(&self) -> Point {
        self.c + self.d * self.t1
    }

    pub(super) fn length(&self) -> f64 {
        self.t1 - self.t0
    }

    pub(super) fn line_distance(&self, p: Point) -> f64 {
        (p - self.c).perp(&self.d).abs()
    }

    pub(super) fn bbox(&self) -> (Point, Point) {
        let (a, b) = (self.a(), self.b());
        (
            Point::new(a.x.min(b.x), a.y.min(b.y)),
            Point::new(a.x.max(b.x), a.y.max(b.y)),
        )
    }

    /// Absorb another surface: refit on all points, extend to the union of extents.
    pub(super) fn absorb(&mut self, o: &Surface) {
        let ends = [
            (self.a(), self.kinds[0]),
            (self.b(), self.kinds[1]),
            (o.a(), o.kinds[0]),
            (o.b(), o.kinds[1]),
        ];
        self.scatter.merge(&o.scatter);
        let (c, mut d) = self.scatter.fit();
        // keep the orientation stable
        if d.dot(&self.d) < 0.0 {
            d = -d;
        }
        self.c = c;
        self.d = d;
        let mut lo = (f64::INFINITY, VertexKind::Discontinuity);
        let mut hi = (f64::NEG_INFINITY, VertexKind::Discontinuity);
        for (p, k) in ends {
            let t = (p - c).dot(&d);
            if t < lo.0 {
                lo = (t, k);
            }
            if t > hi.0 {
                hi = (t, k);
            }
        }
        self.t0 = lo.0;
        self.t1 = hi.0;
        self.kinds = [lo.1, hi.1];
    }
}

pub(super) fn union_box(a: (Point, Point), b: (Point, Point)) -> (Point, Point) {
    (
        Point::new(a.0.x.min(b.0.x), a.0.y.min(b.0.y)),
        Point::new(a.1.x.max(b.1.x), a.1.y.max(b.1.y)),
    )
}

/// Largest distance of `pts` from the chord between the first and last point.
pub(super) fn max_chord_dev(pts: &[Point]) -> f64 {
    let (a, b) = (pts[0], pts[pts.len() - 1]);
    let d = b - a;
    let l = d.norm();
    pts.iter()
        .map(|p| {
            if l > 0.0 {
                (p - a).perp(&d).abs() / l
            } else {
                (p - a).norm()
            }
        })
        .fold(0.0, f64::max)
}

/// Iterative end-point fit: split `[lo, hi]` at the point farthest from the chord while it
/// exceeds `tol`, recording split indices in `cuts`.
pub(super) fn iepf(pts: &[Point], lo: usize, hi: usize, tol: f64, cuts: &mut Vec<usize>) {
    if hi <= lo + 1 {
        return;
    }
    let (a, b) = (pts[lo], pts[hi]);
    let d = b - a;
    let l = d.norm();
    let mut best = (0.0, lo);
    for (k, p) in pts.iter().enumerate().take(hi).skip(lo + 1) {
        let dev = if l > 0.0 {
            (p - a).perp(&d).abs() / l
        } else {
            (p - a).norm()
        };
        if dev > best.0 {
            best = (dev, k);
        }
    }
    if best.0 > tol {
        cuts.push(best.1);
        iepf(pts, lo, best.1, tol, cuts);
        iepf(pts, best.1, hi, tol, cuts);
    }
}
