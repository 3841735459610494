//! Exact collision queries for a disc robot over static 2D geometry, on parry2d.
//!
//! An [`ObstacleSet`] holds simple polygons (either orientation, possibly non-convex),
//! circles (landmark cylinders), free segments (obstacle surfaces of a topological feature
//! graph) and an optional bounds rectangle whose four sides act as walls and whose outside
//! counts as occupied. Every primitive (polygon edge, segment, wall, circle, polygon
//! interior) is a leaf of a parry [`Bvh`], so queries touch only the primitives whose boxes
//! meet the query box: `O(log n + k)` for `k` candidates instead of `O(n)`.
//!
//! The tests are exact, not sampled:
//! * a disc of radius `r` at `c` collides when the distance from `c` to some surface is
//!   `< r` (or `<= 0` for a point robot), when `c` lies inside a polygon or circle, or when
//!   `c` is outside the bounds;
//! * a disc sweeping the straight segment `a→b` (a capsule) collides when the
//!   segment–segment distance to an edge is `< r`, the point–segment distance from a circle
//!   centre is `< r + R`, or `a` lies inside a polygon / outside the bounds. That suffices:
//!   a path that never comes within `r` of any boundary stays in the region where it started.
//!
//! The public boundary speaks nalgebra ([`Point`], [`Vector`]); parry and glam types stay
//! inside this module.

use nalgebra::{Point2, Vector2};
use parry2d_f64::bounding_volume::Aabb;
use parry2d_f64::math::Vector as V2;
use parry2d_f64::partitioning::Bvh;
use parry2d_f64::query::{PointQuery, Ray, RayCast};
use parry2d_f64::shape::{Ball, Segment};
use serde::{Deserialize, Serialize};

use crate::error::TopoError;
use crate::geom;

/// A 2D point (metres).
pub type Point = Point2<f64>;
/// A 2D vector (metres).
pub type Vector = Vector2<f64>;

/// Which shape a query result belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum ShapeId {
    /// A shape added with `add_polygon`, `add_circle` or `add_segment`; the id they returned.
    Obstacle(usize),
    /// One of the four walls of the bounds rectangle.
    Bounds,
}

/// A shape as it was added, in nalgebra types.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Obstacle {
    /// A simple polygon (vertices in the order given).
    Polygon(Vec<Point>),
    /// A solid circle (a landmark cylinder).
    Circle {
        /// Centre.
        center: Point,
        /// Radius (> 0).
        radius: f64,
    },
    /// A thin obstacle surface between two points.
    Segment(Point, Point),
}

/// The first surface met by a ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// Distance from the ray origin to the hit point (the direction is normalised).
    pub distance: f64,
    /// The shape hit.
    pub shape: ShapeId,
    /// The hit point.
    pub point: Point,
    /// Unit surface normal at the hit point, facing the ray origin.
    pub normal: Vector,
}

#[derive(Debug, Clone, Copy)]
enum Prim {
    Edge { a: V2, b: V2, owner: ShapeId },
    Ball { c: V2, r: f64, owner: usize },
    Interior { shape: usize },
    Removed,
}

/// Static obstacle geometry with a bounding-volume hierarchy for exact disc queries.
///
/// Build it with [`ObstacleSet::new`] and the `add_*` methods; query it with
/// [`ObstacleSet::disc_collides`], [`ObstacleSet::segment_clear`],
/// [`ObstacleSet::ray_cast`], [`ObstacleSet::distance`], [`ObstacleSet::nearest_point`].
#[derive(Clone)]
pub struct ObstacleSet {
    shapes: Vec<Obstacle>,
    /// Polygon vertices in parry types, parallel to `shapes` (empty for non-polygons).
    rings: Vec<Vec<V2>>,
    prims: Vec<Prim>,
    bvh: Bvh,
    bounds: Option<[f64; 4]>,
    bounds_leaves: Vec<u32>,
}

impl std::fmt::Debug for ObstacleSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ObstacleSet")
            .field("shapes", &self.shapes)
            .field("bounds", &self.bounds)
            .field("primitives", &self.prims.len())
            .finish()
    }
}

impl Default for ObstacleSet {
    fn default() -> Self {
        Self::new()
    }
}

fn v2(p: &Point) -> V2 {
    V2::new(p.x, p.y)
}

fn pt(v: V2) -> Point {
    Point::new(v.x, v.y)
}

fn finite_pt(p: &Point) -> bool {
    p.x.is_finite() && p.y.is_finite()
}

fn cross(a: V2, b: V2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Closest point to `p` on segment `a b` (exact clamped projection,
/// [`geom::closest_on_segment`]).
fn closest_on_segment(p: V2, a: V2, b: V2) -> V2 {
    V2::from(geom::closest_on_segment(p.into(), a.into(), b.into()).0)
}

fn point_segment_distance(p: V2, a: V2, b: V2) -> f64 {
    geom::point_segment_distance_squared(p.into(), a.into(), b.into()).sqrt()
}

/// Euclidean distance from `p` to the closed segment `a b` (exact clamped projection;
/// a degenerate segment is its point). `O(1)`.
pub fn segment_point_distance(p: Point, a: Point, b: Point) -> f64 {
    point_segment_distance(v2(&p), v2(&a), v2(&b))
}

/// Orientation sign of `c` relative to `a→b`: +1 left, −1 right, 0 collinear.
fn orient(a: V2, b: V2, c: V2) -> i8 {
    let v = cross(b - a, c - a);
    if v > 0.0 {
        1
    } else if v < 0.0 {
        -1
    } else {
        0
    }
}

fn on_segment_collinear(p: V2, a: V2, b: V2) -> bool {
    p.x >= a.x.min(b.x) && p.x <= a.x.max(b.x) && p.y >= a.y.min(b.y) && p.y <= a.y.max(b.y)
}

/// Do closed segments `p1 p2` and `q1 q2` share a point? (orientation test, exact signs)
fn segments_intersect(p1: V2, p2: V2, q1: V2, q2: V2) -> bool {
    let o1 = orient(p1, p2, q1);
    let o2 = orient(p1, p2, q2);
    let o3 = orient(q1, q2, p1);
    let o4 = orient(q1, q2, p2);
    if o1 != o2 && o3 != o4 {
        // the endpoints of each segment straddle (or touch) the other's line
        return true;
    }
    (o1 == 0 && on_segment_collinear(q1, p1, p2))
        || (o2 == 0 && on_segment_collinear(q2, p1, p2))
        || (o3 == 0 && on_segment_collinear(p1, q1, q2))
        || (o4 == 0 && on_segment_collinear(p2, q1, q2))
}

/// Exact distance between two closed segments in 2D.
fn segment_segment_distance(p1: V2, p2: V2, q1: V2, q2: V2) -> f64 {
    if segments_intersect(p1, p2, q1, q2) {
        return 0.0;
    }
    point_segment_distance(p1, q1, q2)
        .min(point_segment_distance(p2, q1, q2))
        .min(point_segment_distance(q1, p1, p2))
        .min(point_segment_distance(q2, p1, p2))
}

/// Crossing-number point-in-polygon test (half-open rule on y,
/// [`geom::point_in_polygon`]). Points exactly on the boundary may go either way; callers
/// treat the boundary through distance tests.
fn point_in_ring(p: V2, ring: &[V2]) -> bool {
    geom::point_in_polygon(p.into(), ring)
}

/// Collision predicate on a surface distance: closer than `r`, or touching for a point.
fn hits(d: f64, r: f64) -> bool {
    d < r || d <= 0.0
}

fn seg_aabb(a: V2, b: V2, margin: f64) -> Aabb {
    Aabb::new(
        V2::new(a.x.min(b.x) - margin, a.y.min(b.y) - margin),
        V2::new(a.x.max(b.x) + margin, a.y.max(b.y) + margin),
    )
}

/// Check a polygon for the faults that make it unusable; returns its parry ring.
fn validate_polygon(pts: &[Point]) -> Result<Vec<V2>, TopoError> {
    let bad = |reason: String| TopoError::InvalidPolygon { reason };
    if pts.len() < 3 {
        return Err(bad(format!("{} vertices (need at least 3)", pts.len())));
    }
    if let Some(i) = pts.iter().position(|p| !finite_pt(p)) {
        return Err(TopoError::non_finite(format!("polygon vertex {i}")));
    }
    let ring: Vec<V2> = pts.iter().map(v2).collect();
    let n = ring.len();
    for i in 0..n {
        if ring[i] == ring[(i + 1) % n] {
            return Err(bad(format!("vertices {i} and {} coincide", (i + 1) % n)));
        }
    }
    let area2: f64 = (0..n).map(|i| cross(ring[i], ring[(i + 1) % n])).sum();
    if area2.abs() <= 1e-12 {
        return Err(bad("zero area".into()));
    }
    for i in 0..n {
        let (a1, a2) = (ring[i], ring[(i + 1) % n]);
        for j in (i + 1)..n {
            let (b1, b2) = (ring[j], ring[(j + 1) % n]);
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            if adjacent {
                // Adjacent edges share one vertex; they must not fold back onto each other.
                let shared = if j == i + 1 { a2 } else { a1 };
                let (u, w) = if j == i + 1 { (a1, b2) } else { (a2, b1) };
                let du = u - shared;
                let dw = w - shared;
                if cross(du, dw) == 0.0 && du.dot(dw) > 0.0 {
                    return Err(bad(format!("edges {i} and {j} overlap")));
                }
            } else if segments_intersect(a1, a2, b1, b2) {
                return Err(bad(format!("self-intersecting: edges {i} and {j} cross")));
            }
        }
    }
    Ok(ring)
}

impl ObstacleSet {
    /// An empty set (no shapes, no bounds).
    pub fn new() -> Self {
        ObstacleSet {
            shapes: Vec::new(),
            rings: Vec::new(),
            prims: Vec::new(),
            bvh: Bvh::new(),
            bounds: None,
            bounds_leaves: Vec::new(),
        }
    }

    fn push_prim(&mut self, prim: Prim, aabb: Aabb) -> u32 {
        let id = self.prims.len() as u32;
        self.prims.push(prim);
        self.bvh.insert(aabb, id);
        id
    }

    /// Add a simple polygon (≥ 3 vertices, either orientation, convex or not). Its inside
    /// counts as occupied. Returns the shape id. `O(n²)` validation for `n` vertices.
    ///
    /// # Errors
    /// [`TopoError::InvalidPolygon`] (too few vertices, repeated vertex, zero area,
    /// self-intersection) or [`TopoError::NonFinite`].
    pub fn add_polygon(&mut self, pts: &[Point]) -> Result<usize, TopoError> {
        let ring = validate_polygon(pts)?;
        let id = self.shapes.len();
        let n = ring.len();
        for i in 0..n {
            let (a, b) = (ring[i], ring[(i + 1) % n]);
            self.push_prim(
                Prim::Edge {
                    a,
                    b,
                    owner: ShapeId::Obstacle(id),
                },
                seg_aabb(a, b, 0.0),
            );
        }
        let mut mins = ring[0];
        let mut maxs = ring[0];
        for p in &ring {
            mins = mins.min(*p);
            maxs = maxs.max(*p);
        }
        self.push_prim(Prim::Interior { shape: id }, Aabb::new(mins, maxs));
        self.shapes.push(Obstacle::Polygon(pts.to_vec()));
        self.rings.push(ring);
        Ok(id)
    }

    /// Add a solid circle (a landmark cylinder). Returns the shape id.
    ///
    /// # Errors
    /// [`TopoError::InvalidCircle`] for a radius that is not finite and positive;
    /// [`TopoError::NonFinite`] for a non-finite centre.
    pub fn add_circle(&mut self, center: Point, radius: f64) -> Result<usize, TopoError> {
        if !finite_pt(&center) {
            return Err(TopoError::non_finite("circle centre"));
        }
        if !(radius.is_finite() && radius > 0.0) {
            return Err(TopoError::InvalidCircle {
                reason: format!("radius {radius} is not a positive finite number"),
            });
        }
        let id = self.shapes.len();
        let c = v2(&center);
        self.push_prim(
            Prim::Ball {
                c,
                r: radius,
                owner: id,
            },
            Aabb::new(c - V2::splat(radius), c + V2::splat(radius)),
        );
        self.shapes.push(Obstacle::Circle { center, radius });
        self.rings.push(Vec::new());
        Ok(id)
    }

    /// Add a thin obstacle surface from `a` to `b`. Returns the shape id.
    ///
    /// # Errors
    /// [`TopoError::InvalidSegment`] for a zero-length segment; [`TopoError::NonFinite`].
    pub fn add_segment(&mut self, a: Point, b: Point) -> Result<usize, TopoError> {
        if !finite_pt(&a) || !finite_pt(&b) {
            return Err(TopoError::non_finite("segment endpoint"));
        }
        if a == b {
            return Err(TopoError::InvalidSegment {
                reason: format!("zero length at ({}, {})", a.x, a.y),
            });
        }
        let id = self.shapes.len();
        let (pa, pb) = (v2(&a), v2(&b));
        self.push_prim(
            Prim::Edge {
                a: pa,
                b: pb,
                owner: ShapeId::Obstacle(id),
            },
            seg_aabb(pa, pb, 0.0),
        );
        self.shapes.push(Obstacle::Segment(a, b));
        self.rings.push(Vec::new());
        Ok(id)
    }

    /// Set (or replace) the bounds rectangle. Its sides are walls; its outside is occupied.
    ///
    /// # Errors
    /// [`TopoError::InvalidBounds`] when `xmin >= xmax`, `ymin >= ymax` or a value is not finite.
    pub fn set_bounds(
        &mut self,
        xmin: f64,
        ymin: f64,
        xmax: f64,
        ymax: f64,
    ) -> Result<(), TopoError> {
        if ![xmin, ymin, xmax, ymax].iter().all(|v| v.is_finite()) {
            return Err(TopoError::InvalidBounds {
                reason: "non-finite value".into(),
            });
        }
        if xmin >= xmax || ymin >= ymax {
            return Err(TopoError::InvalidBounds {
                reason: format!("[{xmin}, {ymin}, {xmax}, {ymax}] is inverted or empty"),
            });
        }
        for leaf in std::mem::take(&mut self.bounds_leaves) {
            self.bvh.remove(leaf);
            self.prims[leaf as usize] = Prim::Removed;
        }
        let c = [
            V2::new(xmin, ymin),
            V2::new(xmax, ymin),
            V2::new(xmax, ymax),
            V2::new(xmin, ymax),
        ];
        for i in 0..4 {
            let (a, b) = (c[i], c[(i + 1) % 4]);
            let leaf = self.push_prim(
                Prim::Edge {
                    a,
                    b,
                    owner: ShapeId::Bounds,
                },
                seg_aabb(a, b, 0.0),
            );
            self.bounds_leaves.push(leaf);
        }
        self.bounds = Some([xmin, ymin, xmax, ymax]);
        Ok(())
    }

    /// The bounds rectangle `[xmin, ymin, xmax, ymax]`, if set.
    pub fn bounds(&self) -> Option<[f64; 4]> {
        self.bounds
    }

    /// Number of shapes added (the bounds do not count).
    pub fn len(&self) -> usize {
        self.shapes.len()
    }

    /// True when no shape was added (bounds may still be set).
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }

    /// The shape with this id, as added.
    pub fn shape(&self, id: usize) -> Option<&Obstacle> {
        self.shapes.get(id)
    }

    /// All shapes in id order.
    pub fn shapes(&self) -> &[Obstacle] {
        &self.shapes
    }

    /// Smallest box `(min, max)` holding every shape and the bounds; `None` when empty.
    pub fn extent(&self) -> Option<(Point, Point)> {
        if self.bvh.is_empty() {
            return None;
        }
        let a = self.bvh.root_aabb();
        Some((pt(a.mins), pt(a.maxs)))
    }

    fn outside_bounds(&self, p: V2) -> bool {
        match self.bounds {
            Some([x0, y0, x1, y1]) => p.x < x0 || p.x > x1 || p.y < y0 || p.y > y1,
            None => false,
        }
    }

    /// Is `p` inside a polygon, inside a circle, or outside the bounds?
    /// `O(log n + k)`.
    pub fn point_occupied(&self, p: Point) -> bool {
        if !finite_pt(&p) {
            return true;
        }
        let q = v2(&p);
        if self.outside_bounds(q) {
            return true;
        }
        let probe = Aabb::new(q, q);
        self.bvh
            .intersect_aabb(&probe)
            .any(|leaf| match self.prims[leaf as usize] {
                Prim::Interior { shape } => point_in_ring(q, &self.rings[shape]),
                Prim::Ball { c, r, .. } => (q - c).length() < r,
                _ => false,
            })
    }

    /// Does a disc of `radius` at `center` touch any obstacle, circle, wall, or lie
    /// outside the bounds? Exact. Non-finite input counts as a collision.
    /// `O(log n + k)` with `k` primitives whose boxes meet the disc's box.
    pub fn disc_collides(&self, center: Point, radius: f64) -> bool {
        if !finite_pt(&center) || !radius.is_finite() {
            return true;
        }
        let r = radius.max(0.0);
        let c = v2(&center);
        if self.outside_bounds(c) {
            return true;
        }
        let q = Aabb::new(c - V2::splat(r), c + V2::splat(r));
        self.bvh
            .intersect_aabb(&q)
            .any(|leaf| match self.prims[leaf as usize] {
                Prim::Edge { a, b, .. } => hits(point_segment_distance(c, a, b), r),
                Prim::Ball { c: bc, r: br, .. } => hits((c - bc).length() - br, r),
                Prim::Interior { shape } => point_in_ring(c, &self.rings[shape]),
                Prim::Removed => false,
            })
    }

    /// Can a disc of `radius` sweep the straight segment `a→b` without touching anything?
    /// Exact swept-disc (capsule) test — no sampling. A zero-length motion is the disc test.
    /// Non-finite input is not clear. `O(log n + k)`.
    pub fn segment_clear(&self, a: Point, b: Point, radius: f64) -> bool {
        if !finite_pt(&a) || !finite_pt(&b) || !radius.is_finite() {
            return false;
        }
        let r = radius.max(0.0);
        let (pa, pb) = (v2(&a), v2(&b));
        if self.outside_bounds(pa) {
            return false;
        }
        let q = seg_aabb(pa, pb, r);
        !self
            .bvh
            .intersect_aabb(&q)
            .any(|leaf| match self.prims[leaf as usize] {
                Prim::Edge { a: ea, b: eb, .. } => {
                    hits(segment_segment_distance(pa, pb, ea, eb), r)
                }
                Prim::Ball { c, r: br, .. } => hits(point_segment_distance(c, pa, pb) - br, r),
                Prim::Interior { shape } => point_in_ring(pa, &self.rings[shape]),
                Prim::Removed => false,
            })
    }

    /// Smallest distance from the swept segment `a→b` to any surface (edges, segments,
    /// walls, circle boundaries), `f64::INFINITY` when there is none within `max_dist`.
    /// Does not look at containment. `O(log n + k)`.
    pub fn segment_distance(&self, a: Point, b: Point, max_dist: f64) -> f64 {
        let (pa, pb) = (v2(&a), v2(&b));
        let q = seg_aabb(pa, pb, max_dist.max(0.0));
        let mut best = f64::INFINITY;
        for leaf in self.bvh.intersect_aabb(&q) {
            let d = match self.prims[leaf as usize] {
                Prim::Edge { a: ea, b: eb, .. } => segment_segment_distance(pa, pb, ea, eb),
                Prim::Ball { c, r, .. } => (point_segment_distance(c, pa, pb) - r).max(0.0),
                _ => continue,
            };
            best = best.min(d);
        }
        if best <= max_dist {
            best
        } else {
            f64::INFINITY
        }
    }

    /// First surface hit by the ray from `origin` along `dir` (normalised internally) within
    /// `max_range`. Bounds walls count as hits; circles are solid (an origin inside one hits
    /// at distance 0). `None` for no hit, a zero or non-finite direction.
    /// `O(log n)` typical (best-first BVH traversal).
    pub fn ray_cast(&self, origin: Point, dir: Vector, max_range: f64) -> Option<RayHit> {
        let len = dir.norm();
        if !finite_pt(&origin)
            || !len.is_finite()
            || len <= 0.0
            || max_range.is_nan()
            || max_range < 0.0
        {
            return None;
        }
        let d = V2::new(dir.x / len, dir.y / len);
        let o = v2(&origin);
        let ray = Ray::new(o, d);
        let cast = |leaf: u32, best: f64| -> Option<f64> {
            match self.prims[leaf as usize] {
                Prim::Edge { a, b, .. } => Segment::new(a, b).cast_local_ray(&ray, best, true),
                Prim::Ball { c, r, .. } => {
                    Ball::new(r).cast_local_ray(&Ray::new(o - c, d), best, true)
                }
                _ => None,
            }
        };
        let (leaf, toi) = self.bvh.cast_ray(&ray, max_range, cast)?;
        if toi > max_range {
            return None;
        }
        let hit_point = o + d * toi;
        let (normal, shape) = match self.prims[leaf as usize] {
            Prim::Edge { a, b, owner } => {
                let t = b - a;
                let n = V2::new(-t.y, t.x).normalize();
                (if n.dot(d) > 0.0 { -n } else { n }, owner)
            }
            Prim::Ball { c, owner, .. } => {
                let n = hit_point - c;
                let l = n.length();
                (if l > 0.0 { n / l } else { -d }, ShapeId::Obstacle(owner))
            }
            _ => return None,
        };
        Some(RayHit {
            distance: toi,
            shape,
            point: pt(hit_point),
            normal: Vector::new(normal.x, normal.y),
        })
    }

    /// Nearest point on any surface (edges, segments, walls, circle boundaries) and its
    /// shape. `None` when the set has no surface. `O(log n)` typical.
    pub fn nearest(&self, p: Point) -> Option<(Point, ShapeId)> {
        if !finite_pt(&p) {
            return None;
        }
        let q = v2(&p);
        let (leaf, (_, near)) = self.bvh.find_best(
            f64::MAX,
            |node, _| node.aabb().distance_to_local_point(q, true),
            |leaf, _| match self.prims[leaf as usize] {
                Prim::Edge { a, b, .. } => {
                    let c = closest_on_segment(q, a, b);
                    Some(((q - c).length(), c))
                }
                Prim::Ball { c, r, .. } => {
                    let v = q - c;
                    let l = v.length();
                    let s = if l > 0.0 {
                        c + v * (r / l)
                    } else {
                        c + V2::new(r, 0.0)
                    };
                    Some(((l - r).abs(), s))
                }
                _ => None,
            },
        )?;
        let shape = match self.prims[leaf as usize] {
            Prim::Edge { owner, .. } => owner,
            Prim::Ball { owner, .. } => ShapeId::Obstacle(owner),
            _ => return None,
        };
        Some((pt(near), shape))
    }

    /// Nearest point on any obstacle surface. `None` when there is none.
    pub fn nearest_point(&self, p: Point) -> Option<Point> {
        self.nearest(p).map(|(q, _)| q)
    }

    /// Signed distance to the nearest surface: positive in free space, negative (minus the
    /// depth to the nearest surface) inside a polygon, a circle, or outside the bounds;
    /// `f64::INFINITY` when there is no surface. `O(log n + k)`.
    pub fn distance(&self, p: Point) -> f64 {
        if !finite_pt(&p) {
            return f64::NAN;
        }
        let Some(q) = self.nearest_point(p) else {
            return f64::INFINITY;
        };
        let d = (p - q).norm();
        if self.point_occupied(p) { -d } else { d }
    }
}

/// State validity in the spirit of OMPL's `StateValidityChecker` + `MotionValidator`, for a
/// point state in the plane. Planners in this crate take any implementation.
pub trait ValidityChecker: Sync {
    /// Is the robot at `p` collision-free?
    fn is_valid(&self, p: Point) -> bool;
    /// Distance from the robot's boundary at `p` to the nearest obstacle (negative in
    /// collision).
    fn clearance(&self, p: Point) -> f64;
    /// Is the straight motion `a→b` collision-free along its whole length?
    fn motion_valid(&self, a: Point, b: Point) -> bool;
}

impl<T: ValidityChecker + ?Sized> ValidityChecker for &T {
    fn is_valid(&self, p: Point) -> bool {
        (**self).is_valid(p)
    }
    fn clearance(&self, p: Point) -> f64 {
        (**self).clearance(p)
    }
    fn motion_valid(&self, a: Point, b: Point) -> bool {
        (**self).motion_valid(a, b)
    }
}

/// A disc robot of a given radius among an [`ObstacleSet`]: exact validity, clearance and
/// swept-disc motion checks.
#[derive(Debug, Clone, Copy)]
pub struct DiscChecker<'a> {
    obstacles: &'a ObstacleSet,
    radius: f64,
}

impl<'a> DiscChecker<'a> {
    /// A checker for a disc of `radius` (≥ 0; 0 is a point robot).
    ///
    /// # Errors
    /// [`TopoError::InvalidParam`] for a negative or non-finite radius.
    pub fn new(obstacles: &'a ObstacleSet, radius: f64) -> Result<Self, TopoError> {
        if !(radius.is_finite() && radius >= 0.0) {
            return Err(TopoError::param(
                "radius",
                format!("{radius} is not a finite non-negative number"),
            ));
        }
        Ok(DiscChecker { obstacles, radius })
    }

    /// The robot radius.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// The obstacles checked against.
    pub fn obstacles(&self) -> &'a ObstacleSet {
        self.obstacles
    }
}

impl ValidityChecker for DiscChecker<'_> {
    fn is_valid(&self, p: Point) -> bool {
        !self.obstacles.disc_collides(p, self.radius)
    }
    fn clearance(&self, p: Point) -> f64 {
        self.obstacles.distance(p) - self.radius
    }
    fn motion_valid(&self, a: Point, b: Point) -> bool {
        self.obstacles.segment_clear(a, b, self.radius)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64) -> Point {
        Point::new(x, y)
    }

    fn l_shape() -> ObstacleSet {
        let mut o = ObstacleSet::new();
        // Non-convex L: occupies [0,2]x[0,1] ∪ [0,1]x[0,2]
        o.add_polygon(&[
            p(0., 0.),
            p(2., 0.),
            p(2., 1.),
            p(1., 1.),
            p(1., 2.),
            p(0., 2.),
        ])
        .unwrap();
        o
    }

    #[test]
    fn polygon_validation_names_fault() {
        let mut o = ObstacleSet::new();
        assert!(matches!(
            o.add_polygon(&[p(0., 0.), p(1., 0.)]),
            Err(TopoError::InvalidPolygon { .. })
        ));
        // bow-tie
        let e = o
            .add_polygon(&[p(0., 0.), p(2., 2.), p(2., 0.), p(0., 1.)])
            .unwrap_err();
        assert!(e.to_string().contains("self-intersecting"), "{e}");
        assert!(matches!(
            o.add_polygon(&[p(0., 0.), p(1., 0.), p(f64::NAN, 1.)]),
            Err(TopoError::NonFinite { .. })
        ));
        assert!(o.add_polygon(&[p(0., 0.), p(1., 0.), p(2., 0.)]).is_err());
        assert!(o.add_circle(p(0., 0.), 0.0).is_err());
        assert!(o.add_segment(p(1., 1.), p(1., 1.)).is_err());
        assert!(o.set_bounds(1.0, 0.0, 0.0, 1.0).is_err());
        assert!(o.is_empty());
    }

    #[test]
    fn inside_non_convex_polygon_collides() {
        let o = l_shape();
        assert!(o.disc_collides(p(0.5, 1.5), 0.01));
        assert!(!o.disc_collides(p(1.5, 1.5), 0.2));
        assert!(o.disc_collides(p(1.5, 1.5), 0.6)); // reaches the edges at the reflex corner
        assert!(o.distance(p(0.5, 0.5)) < 0.0);
        assert!((o.distance(p(1.5, 1.5)) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn swept_disc_catches_corner_cut() {
        let o = l_shape();
        assert!(o.disc_collides(p(1.6, 0.5), 0.0));
        // A motion past the convex corner (2, 1): clear exactly up to its distance.
        let a = p(2.1, 1.0);
        let b = p(1.5, 1.6);
        assert!(!o.disc_collides(a, 0.05));
        assert!(!o.disc_collides(b, 0.05));
        let d = o.segment_distance(a, b, 10.0);
        assert!(o.segment_clear(a, b, d * 0.999));
        assert!(!o.segment_clear(a, b, d * 1.001));
        // a segment through the polygon with clear endpoints is blocked
        assert!(!o.segment_clear(p(-1.0, 0.5), p(3.0, 0.5), 0.0));
    }

    #[test]
    fn ray_cast_hits_walls_and_circles() {
        let mut o = ObstacleSet::new();
        o.set_bounds(-5.0, -5.0, 5.0, 5.0).unwrap();
        let c = o.add_circle(p(2.0, 0.0), 0.5).unwrap();
        let h = o
            .ray_cast(p(0.0, 0.0), Vector::new(2.0, 0.0), 10.0)
            .unwrap();
        assert!((h.distance - 1.5).abs() < 1e-12);
        assert_eq!(h.shape, ShapeId::Obstacle(c));
        assert!((h.normal - Vector::new(-1.0, 0.0)).norm() < 1e-12);
        let h = o
            .ray_cast(p(0.0, 0.0), Vector::new(0.0, 1.0), 10.0)
            .unwrap();
        assert_eq!(h.shape, ShapeId::Bounds);
        assert!((h.distance - 5.0).abs() < 1e-12);
        assert!((h.normal - Vector::new(0.0, -1.0)).norm() < 1e-12);
        assert!(
            o.ray_cast(p(0.0, 0.0), Vector::new(0.0, 1.0), 4.0)
                .is_none()
        );
        assert!(
            o.ray_cast(p(0.0, 0.0), Vector::new(0.0, 0.0), 4.0)
                .is_none()
        );
        // replacing bounds removes the old walls
        o.set_bounds(-10.0, -10.0, 10.0, 10.0).unwrap();
        let h = o
            .ray_cast(p(0.0, 0.0), Vector::new(0.0, 1.0), 20.0)
            .unwrap();
        assert!((h.distance - 10.0).abs() < 1e-12);
    }

    #[test]
    fn bounds_outside_is_occupied() {
        let mut o = ObstacleSet::new();
        o.set_bounds(0.0, 0.0, 4.0, 3.0).unwrap();
        assert!(o.disc_collides(p(-1.0, 1.0), 0.1));
        assert!(o.disc_collides(p(0.05, 1.0), 0.1));
        assert!(!o.disc_collides(p(2.0, 1.5), 0.5));
        assert!(!o.segment_clear(p(2.0, 1.5), p(5.0, 1.5), 0.1));
        assert!(o.distance(p(-1.0, 1.0)) < 0.0);
    }

    #[test]
    fn segments_block_motion() {
        let mut o = ObstacleSet::new();
        o.add_segment(p(0.0, -1.0), p(0.0, 1.0)).unwrap();
        assert!(!o.segment_clear(p(-1.0, 0.0), p(1.0, 0.0), 0.0));
        assert!(!o.segment_clear(p(-1.0, 1.15), p(1.0, 1.15), 0.2));
        assert!(o.segment_clear(p(-1.0, 1.25), p(1.0, 1.25), 0.2));
        let c = DiscChecker::new(&o, 0.2).unwrap();
        assert!((c.clearance(p(0.5, 0.0)) - 0.3).abs() < 1e-12);
    }
}
