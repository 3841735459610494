//! Obstacle surfaces from range scans, as the explorer's known obstacle map.
//!
//! Each scan's returns, placed in the world with the pose estimate, are split into runs
//! of consecutive beams whose hit points lie within `max_gap` of each other (a larger
//! jump is a depth discontinuity); each run is simplified into line segments by
//! Douglas–Peucker with tolerance `tolerance`. A new segment is kept only if some part of
//! it is farther than `merge_distance` from the surfaces already known (so re-observing
//! a wall does not duplicate it). The known surfaces, plus the landmark cylinders at
//! their estimated positions, form an `ObstacleSet` for planning and control.
//!
//! **Carving.** A known segment that later beams see through is removed: a beam that
//! crosses it more than `carve_margin` before its own return (or before the maximum
//! range, for a beam that hit nothing), at more than `carve_min_angle` from the segment's
//! direction (a grazing crossing is weak evidence), counts one miss; after `carve_misses`
//! misses the segment goes. Copies of a wall drawn with a pose or heading error, and
//! grazing-angle artefacts, would otherwise close corridors and doors for good.
//! `O(N log n)` per scan for `N` beams plus `O(S log n)` look-ups for `S` new segments.

use serde::{Deserialize, Serialize};

use crate::collision::{ObstacleSet, Point, segment_point_distance};
use crate::error::TopoError;
use crate::scan::RangeScan;

/// One known obstacle surface (a segment), as recorded and drawn.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SurfaceEdge {
    /// One end `[x, y]`.
    pub a: [f64; 2],
    /// Other end `[x, y]`.
    pub b: [f64; 2],
}

/// Parameters of the surface extraction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SurfaceParams {
    /// Largest distance between consecutive hit points of one surface (m).
    pub max_gap: f64,
    /// Douglas–Peucker tolerance (m).
    pub tolerance: f64,
    /// A new segment within this distance of known surfaces everywhere is dropped (m).
    pub merge_distance: f64,
    /// Returns beyond this range are ignored (m); farther returns are less precise.
    pub max_range: f64,
    /// Carving: a beam must cross a segment this far before its return to count (m).
    pub carve_margin: f64,
    /// Carving: smallest angle between a crossing beam and the segment (rad).
    pub carve_min_angle: f64,
    /// Carving: misses that remove a segment (0 turns carving off).
    pub carve_misses: usize,
}

impl Default for SurfaceParams {
    fn default() -> Self {
        SurfaceParams {
            max_gap: 0.35,
            tolerance: 0.04,
            merge_distance: 0.08,
            max_range: 5.0,
            carve_margin: 0.2,
            carve_min_angle: 0.35,
            carve_misses: 2,
        }
    }
}

impl SurfaceParams {
    /// Check every field's range: `max_gap` in (0, 100] m (at least 1 mm); `tolerance`
    /// in [0.001, 10] m (a smaller Douglas–Peucker tolerance keeps every hit point as
    /// its own segment and the map grows without bound); `merge_distance`,
    /// `carve_margin` in [0, 100] m; `max_range` in [0.01, 10 000] m; `carve_min_angle`
    /// in [0, π/2]; `carve_misses` ≤ 1000. O(1).
    ///
    /// # Errors
    /// [`TopoError::InvalidParam`] / [`TopoError::NonFinite`] naming the first bad field.
    pub fn validate(&self) -> Result<(), TopoError> {
        use crate::error::check_range;
        check_range("max_gap", self.max_gap, 1e-3, 100.0)?;
        check_range("tolerance", self.tolerance, 1e-3, 10.0)?;
        check_range("merge_distance", self.merge_distance, 0.0, 100.0)?;
        check_range("max_range", self.max_range, 0.01, 1e4)?;
        check_range("carve_margin", self.carve_margin, 0.0, 100.0)?;
        check_range(
            "carve_min_angle",
            self.carve_min_angle,
            0.0,
            std::f64::consts::FRAC_PI_2,
        )?;
        if self.carve_misses > 1000 {
            return Err(TopoError::param(
                "carve_misses",
                format!("{} is not in 0..=1000", self.carve_misses),
            ));
        }
        Ok(())
    }
}

/// The known obstacle surfaces (see the module documentation).
#[derive(Debug, Clone)]
pub struct SurfaceMap {
    params: SurfaceParams,
    segments: Vec<(Point, Point)>,
    misses: Vec<usize>,
    set: ObstacleSet,
}

fn dp(points: &[Point], tol: f64, out: &mut Vec<(Point, Point)>) {
    let n = points.len();
    if n < 2 {
        return;
    }
    let (a, b) = (points[0], points[n - 1]);
    let mut worst = (0usize, 0.0f64);
    for (i, p) in points.iter().enumerate().take(n - 1).skip(1) {
        let d = segment_point_distance(*p, a, b);
        if d > worst.1 {
            worst = (i, d);
        }
    }
    if worst.1 > tol {
        dp(&points[..=worst.0], tol, out);
        dp(&points[worst.0..], tol, out);
    } else {
        out.push((a, b));
    }
}

impl SurfaceMap {
    /// An empty map.
    pub fn new(params: SurfaceParams) -> SurfaceMap {
        SurfaceMap {
            params,
            segments: Vec::new(),
            misses: Vec::new(),
            set: ObstacleSet::new(),
        }
    }

    /// Integrate one scan taken at the estimated pose `[x, y, θ]`. Returns the boxes
    /// `(min, max)` of the segments added (for roadmap repair).
    pub fn integrate(
        &mut self,
        pose: [f64; 3],
        scan: &RangeScan,
    ) -> Result<Vec<(Point, Point)>, TopoError> {
        let mut boxes = self.carve(pose, scan)?;
        let mut runs: Vec<Vec<Point>> = Vec::new();
        let mut cur: Vec<Point> = Vec::new();
        for (a, r) in scan.angles.iter().zip(&scan.ranges) {
            let hit = r.filter(|r| *r <= self.params.max_range).map(|r| {
                let th = pose[2] + a;
                Point::new(pose[0] + r * th.cos(), pose[1] + r * th.sin())
            });
            match hit {
                Some(p) => {
                    if let Some(q) = cur.last()
                        && (p - q).norm() > self.params.max_gap
                    {
                        runs.push(std::mem::take(&mut cur));
                    }
                    cur.push(p);
                }
                None => {
                    if !cur.is_empty() {
                        runs.push(std::mem::take(&mut cur));
                    }
                }
            }
        }
        if !cur.is_empty() {
            // The scan is circular: join the last run to the first when they meet.
            if let (Some(first), Some(q)) = (runs.first_mut(), cur.last())
                && scan.ranges.first().is_some_and(|r| r.is_some())
                && first
                    .first()
                    .is_some_and(|p| (p - q).norm() <= self.params.max_gap)
            {
                cur.append(first);
                *first = cur;
            } else {
                runs.push(cur);
            }
        }
        let mut segs = Vec::new();
        for run in &runs {
            if run.len() >= 2 {
                dp(run, self.params.tolerance, &mut segs);
            }
        }
        for (a, b) in segs {
            if (b - a).norm() < 1e-6 {
                continue;
            }
            let md = self.params.merge_distance;
            if !self.segments.is_empty() && self.set.segment_distance(a, b, md) <= md {
                // Known near one end or the middle: keep it only if some part is new.
                let mid = Point::new(0.5 * (a.x + b.x), 0.5 * (a.y + b.y));
                let new_part = [a, mid, b]
                    .iter()
                    .any(|p| self.set.segment_distance(*p, *p, md) > md);
                if !new_part {
                    continue;
                }
            }
            self.set.add_segment(a, b)?;
            self.segments.push((a, b));
            self.misses.push(0);
            boxes.push((
                Point::new(a.x.min(b.x), a.y.min(b.y)),
                Point::new(a.x.max(b.x), a.y.max(b.y)),
            ));
        }
        Ok(boxes)
    }

    /// Count the misses of the segments this scan's beams see through and remove those
    /// with `carve_misses` of them (see the module documentation); the removed
    /// segments' boxes. `O(N log n)`.
    fn carve(
        &mut self,
        pose: [f64; 3],
        scan: &RangeScan,
    ) -> Result<Vec<(Point, Point)>, TopoError> {
        let p = &self.params;
        if p.carve_misses == 0 || self.segments.is_empty() {
            return Ok(Vec::new());
        }
        let origin = Point::new(pose[0], pose[1]);
        let mut doomed = false;
        for (a, r) in scan.angles.iter().zip(&scan.ranges) {
            let reach = r.unwrap_or(scan.max_range).min(scan.max_range) - p.carve_margin;
            if reach <= 0.0 {
                continue;
            }
            let th = pose[2] + a;
            let dir = crate::collision::Vector::new(th.cos(), th.sin());
            let Some(hit) = self.set.ray_cast(origin, dir, reach) else {
                continue;
            };
            let crate::collision::ShapeId::Obstacle(i) = hit.shape else {
                continue;
            };
            let Some((sa, sb)) = self.segments.get(i) else {
                continue;
            };
            let d = *sb - *sa;
            let len = d.norm();
            if len <= 0.0 {
                continue;
            }
            let sin = (d.x * dir.y - d.y * dir.x).abs() / len;
            if sin < p.carve_min_angle.sin() {
                continue;
            }
            self.misses[i] += 1;
            doomed |= self.misses[i] >= p.carve_misses;
        }
        if !doomed {
            return Ok(Vec::new());
        }
        let mut removed = Vec::new();
        let mut keep = Vec::with_capacity(self.segments.len());
        let mut misses = Vec::with_capacity(self.segments.len());
        for (seg, m) in self.segments.iter().zip(&self.misses) {
            if *m >= p.carve_misses {
                let (a, b) = *seg;
                removed.push((
                    Point::new(a.x.min(b.x), a.y.min(b.y)),
                    Point::new(a.x.max(b.x), a.y.max(b.y)),
                ));
            } else {
                keep.push(*seg);
                misses.push(*m);
            }
        }
        let mut set = ObstacleSet::new();
        for (a, b) in &keep {
            set.add_segment(*a, *b)?;
        }
        self.set = set;
        self.segments = keep;
        self.misses = misses;
        Ok(removed)
    }

    /// The known segments.
    pub fn segments(&self) -> &[(Point, Point)] {
        &self.segments
    }

    /// Distance from `p` to the nearest known surface (`f64::INFINITY` when none).
    /// `O(log n)`.
    pub fn distance(&self, p: Point) -> f64 {
        self.set.distance(p)
    }

    /// The segments as record edges.
    pub fn edges(&self) -> Vec<SurfaceEdge> {
        self.segments
            .iter()
            .map(|(a, b)| SurfaceEdge {
                a: [a.x, a.y],
                b: [b.x, b.y],
            })
            .collect()
    }

    /// Number of distinct segment end points (vertices).
    pub fn vertex_count(&self) -> usize {
        let mut v: Vec<[i64; 2]> = self
            .segments
            .iter()
            .flat_map(|(a, b)| [*a, *b])
            .map(|p| [(p.x * 1e4).round() as i64, (p.y * 1e4).round() as i64])
            .collect();
        v.sort_unstable();
        v.dedup();
        v.len()
    }

    /// The surfaces plus landmark cylinders (`(centre, radius)`) as one obstacle set.
    /// `O(n log n)`.
    pub fn obstacle_set(&self, cylinders: &[([f64; 2], f64)]) -> Result<ObstacleSet, TopoError> {
        let mut set = self.set.clone();
        for (c, r) in cylinders {
            set.add_circle(Point::new(c[0], c[1]), *r)?;
        }
        Ok(set)
    }
}

/// The explorer's known obstacle map: its own scan surfaces ([`SurfaceMap`]) or the
/// topological feature graph of `topo_graph::tfg` (surfaces merged across scans, shared
/// corner vertices). Both take the same scans at the pose estimate.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub enum KnownMap {
    /// Scan segments kept when new ([`SurfaceMap`]).
    Surfaces(SurfaceMap),
    /// The topological feature graph, with its planning geometry cached after changes.
    Tfg(Box<crate::tfg::Tfg>, ObstacleSet),
}

impl KnownMap {
    /// Integrate one scan at the pose estimate; returns the changed boxes.
    pub fn integrate(
        &mut self,
        pose: [f64; 3],
        scan: &RangeScan,
    ) -> Result<Vec<(Point, Point)>, TopoError> {
        match self {
            KnownMap::Surfaces(m) => m.integrate(pose, scan),
            KnownMap::Tfg(t, cache) => {
                let u = t.integrate_scan(
                    Point::new(pose[0], pose[1]),
                    pose[2],
                    &scan.angles,
                    &scan.ranges,
                    scan.max_range,
                )?;
                if !u.changed.is_empty() {
                    *cache = t.to_obstacles()?;
                }
                Ok(u.changed)
            }
        }
    }

    /// Distance from `p` to the nearest known surface. `O(log n)`.
    pub fn distance(&self, p: Point) -> f64 {
        match self {
            KnownMap::Surfaces(m) => m.distance(p),
            KnownMap::Tfg(_, cache) => cache.distance(p),
        }
    }

    /// The known surfaces alone (no landmark cylinders), without a copy.
    pub fn surface_set(&self) -> &ObstacleSet {
        match self {
            KnownMap::Surfaces(m) => &m.set,
            KnownMap::Tfg(_, cache) => cache,
        }
    }

    /// Known surfaces plus landmark cylinders as one obstacle set.
    pub fn obstacle_set(&self, cylinders: &[([f64; 2], f64)]) -> Result<ObstacleSet, TopoError> {
        let mut set = match self {
            KnownMap::Surfaces(m) => return m.obstacle_set(cylinders),
            KnownMap::Tfg(_, cache) => cache.clone(),
        };
        for (c, r) in cylinders {
            set.add_circle(Point::new(c[0], c[1]), *r)?;
        }
        Ok(set)
    }

    /// Surfaces as record edges.
    pub fn edges(&self) -> Vec<SurfaceEdge> {
        match self {
            KnownMap::Surfaces(m) => m.edges(),
            KnownMap::Tfg(t, _) => {
                let g = t.graph();
                g.edges
                    .iter()
                    .map(|e| SurfaceEdge {
                        a: [g.vertices[e.a].position.x, g.vertices[e.a].position.y],
                        b: [g.vertices[e.b].position.x, g.vertices[e.b].position.y],
                    })
                    .collect()
            }
        }
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        match self {
            KnownMap::Surfaces(m) => m.vertex_count(),
            KnownMap::Tfg(t, _) => t.graph().vertices.len(),
        }
    }
}
