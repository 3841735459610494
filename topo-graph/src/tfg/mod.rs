//! Topological feature graph (TFG): obstacle surfaces extracted from range scans.
//!
//! **Vertices** are features with metric position estimates: landmarks (given by the
//! host's estimator) and surface endpoints — *corners*, where one scan run bends, and
//! *discontinuities*, where a run ends at a depth jump, a missing return or the end of the
//! scan. **Edges** are obstacle surfaces (straight line pieces) between two endpoint
//! vertices.
//!
//! **Per scan** (`O(N log N)` for `N` beams): beams are placed in the world with the pose
//! estimate; runs of consecutive returns are cut at breakpoints (no return, a jump between
//! consecutive hit points larger than `jump_abs + jump_rel·r·Δθ`, a point on a known
//! landmark cylinder). Each run is split recursively at the point farthest from its chord
//! while that distance exceeds `split_tolerance` (iterative end-point fit, IEPF), adjacent
//! pieces that fit one line within the tolerance are merged again, and every piece is fitted
//! by total least squares (principal axis of its points) and cut to the projections of its
//! end points.
//!
//! **Across scans** (`O(P·S)` for `P` new pieces and `S` surfaces): a piece merges into a
//! surface when their directions differ by less than `merge_angle_deg`, their end points
//! lie within `merge_distance` of each other's lines and their extents overlap or leave a gap
//! smaller than `merge_gap`. Each surface keeps the scatter sums (n, Σx, Σy, Σx², Σxy, Σy²)
//! of every point that supported it, so a merge refits the line on all supporting points
//! (a running average in the least-squares sense) and extends the extent to the union.
//! Surfaces that become compatible after a merge are merged too.
//!
//! **Vertices** are the surface end points clustered within `vertex_tolerance`
//! (union–find); a cluster's position is the mean of its end points, so surfaces meeting at
//! a corner share one vertex exactly. [`Tfg::to_obstacles`] builds the planning geometry
//! from those shared vertices plus the landmark cylinders (and the bounds, if known).
//!
//! **Frontiers** are free-space boundary points: the ends of beams with no return (at
//! `max_range`) and the middles of depth-discontinuity gaps. A frontier is dropped when a
//! later scan sees past it.
//!
//! **Size.** Each vertex carries one 2D position estimate: `2·V` variables. An occupancy
//! grid of the same area at resolution `h` has `⌈W/h⌉·⌈H/h⌉` cells;
//! [`Tfg::size_report`] puts the two side by side.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

mod fit;
mod params;

pub use params::TfgParams;

use crate::collision::{ObstacleSet, Point, Vector};
use crate::error::TopoError;
use fit::{Surface, iepf, max_chord_dev, union_box};

/// What kind of feature a vertex is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum VertexKind {
    /// A landmark with this id.
    Landmark(u64),
    /// Where a scanned surface bends (two or more surfaces meet).
    Corner,
    /// Where a surface ends at a depth discontinuity or a missing return.
    Discontinuity,
}

/// A TFG vertex: a feature with a position estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Vertex {
    /// Position estimate.
    pub position: Point,
    /// Feature kind.
    pub kind: VertexKind,
    /// Number of surfaces ending here.
    pub degree: usize,
}

/// A TFG edge: an obstacle surface between two vertices.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SurfaceEdge {
    /// Vertex index of one end (into [`TfgGraph::vertices`]).
    pub a: usize,
    /// Vertex index of the other end.
    pub b: usize,
    /// Scan points that support the surface.
    pub support: usize,
}

/// Vertices and edges of the TFG at one moment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TfgGraph {
    /// Features (landmarks first, in id order, then surface end points).
    pub vertices: Vec<Vertex>,
    /// Surfaces.
    pub edges: Vec<SurfaceEdge>,
}

/// How a frontier was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FrontierKind {
    /// The end of a beam with no return.
    NoReturn,
    /// The middle of a depth-discontinuity gap.
    Gap,
}

/// A free-space boundary point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Frontier {
    /// Position.
    pub position: Point,
    /// How it was found.
    pub kind: FrontierKind,
}

/// What one [`Tfg::integrate_scan`] did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ScanUpdate {
    /// Surface pieces extracted from the scan.
    pub pieces: usize,
    /// Pieces that became new surfaces.
    pub added: usize,
    /// Pieces merged into known surfaces.
    pub merged: usize,
    /// Boxes `(min, max)` of every surface that appeared or changed (for [`crate::prm::Prm::repair`]).
    pub changed: Vec<(Point, Point)>,
    /// Frontiers added.
    pub frontiers_added: usize,
    /// Frontiers cleared.
    pub frontiers_removed: usize,
}

/// The TFG size next to an occupancy grid's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SizeReport {
    /// Vertices (landmarks + surface end-point clusters).
    pub vertices: usize,
    /// Surfaces.
    pub edges: usize,
    /// Continuous variables: 2 per vertex.
    pub variables: usize,
    /// Cells of the occupancy grid of the same area.
    pub grid_cells: usize,
    /// `variables / grid_cells`.
    pub ratio: f64,
}

/// The topological feature graph. See the module documentation.
#[derive(Debug, Clone)]
pub struct Tfg {
    params: TfgParams,
    surfaces: Vec<Surface>,
    landmarks: BTreeMap<u64, (Point, f64)>,
    frontiers: Vec<Frontier>,
    bounds: Option<[f64; 4]>,
    scans: usize,
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

impl Tfg {
    /// An empty TFG.
    ///
    /// # Errors
    /// [`TopoError::InvalidParam`] naming a bad parameter.
    pub fn new(params: TfgParams) -> Result<Tfg, TopoError> {
        params.validate()?;
        Ok(Tfg {
            params,
            surfaces: Vec::new(),
            landmarks: BTreeMap::new(),
            frontiers: Vec::new(),
            bounds: None,
            scans: 0,
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> &TfgParams {
        &self.params
    }

    /// Declare the outer bounds `[xmin, ymin, xmax, ymax]` (walls in [`Tfg::to_obstacles`];
    /// frontiers outside are dropped).
    ///
    /// # Errors
    /// [`TopoError::InvalidBounds`] for inverted or non-finite bounds.
    pub fn set_bounds(&mut self, bounds: [f64; 4]) -> Result<(), TopoError> {
        ObstacleSet::new().set_bounds(bounds[0], bounds[1], bounds[2], bounds[3])?;
        self.bounds = Some(bounds);
        let b = bounds;
        self.frontiers.retain(|f| {
            let p = f.position;
            p.x >= b[0] && p.x <= b[2] && p.y >= b[1] && p.y <= b[3]
        });
        Ok(())
    }

    /// Insert or move a landmark feature (a cylinder of `radius` at `position`).
    ///
    /// # Errors
    /// [`TopoError::NonFinite`] / [`TopoError::InvalidCircle`].
    pub fn set_landmark(&mut self, id: u64, position: Point, radius: f64) -> Result<(), TopoError> {
        if !(position.x.is_finite() && position.y.is_finite()) {
            return Err(TopoError::non_finite(format!("landmark {id} position")));
        }
        if !(radius.is_finite() && radius > 0.0) {
            return Err(TopoError::InvalidCircle {
                reason: format!("landmark {id} radius {radius}"),
            });
        }
        self.landmarks.insert(id, (position, radius));
        Ok(())
    }

    /// Known landmarks `(id, position, radius)` in id order.
    pub fn landmarks(&self) -> Vec<(u64, Point, f64)> {
        self.landmarks
            .iter()
            .map(|(&i, &(p, r))| (i, p, r))
            .collect()
    }

    /// Number of scans integrated.
    pub fn scan_count(&self) -> usize {
        self.scans
    }

    /// Number of surfaces (edges).
    pub fn surface_count(&self) -> usize {
        self.surfaces.len()
    }

    /// Current frontiers.
    pub fn frontiers(&self) -> &[Frontier] {
        &self.frontiers
    }

    /// Surfaces as fitted segments (before vertex sharing), in storage order.
    pub fn raw_segments(&self) -> Vec<(Point, Point)> {
        self.surfaces.iter().map(|s| (s.a(), s.b())).collect()
    }

    /// Integrate one range scan taken at the estimated pose (`position`, `heading`).
    /// `angles[i]` is beam `i`'s angle relative to the heading (consecutive beams adjacent;
    /// a scan spanning the full circle wraps around), `ranges[i]` its range or `None` for
    /// no return within `max_range`.
    ///
    /// # Errors
    /// [`TopoError::InvalidScan`] for mismatched lengths, fewer than 2 beams, non-finite or
    /// negative values; [`TopoError::NonFinite`] for a non-finite pose.
    pub fn integrate_scan(
        &mut self,
        position: Point,
        heading: f64,
        angles: &[f64],
        ranges: &[Option<f64>],
        max_range: f64,
    ) -> Result<ScanUpdate, TopoError> {
        let bad = |reason: String| TopoError::InvalidScan { reason };
        if !(position.x.is_finite() && position.y.is_finite() && heading.is_finite()) {
            return Err(TopoError::non_finite("scan pose"));
        }
        if angles.len() != ranges.len() {
            return Err(bad(format!(
                "{} angles but {} ranges",
                angles.len(),
                ranges.len()
            )));
        }
        let n = angles.len();
        if n < 2 {
            return Err(bad("fewer than 2 beams".into()));
        }
        if !(max_range.is_finite() && max_range > 0.0) {
            return Err(bad(format!("max_range {max_range} must be positive")));
        }
        if let Some(i) = angles.iter().position(|a| !a.is_finite()) {
            return Err(bad(format!("angles[{i}] is not finite")));
        }
        if let Some(i) = ranges
            .iter()
            .position(|r| r.is_some_and(|r| !(r.is_finite() && r >= 0.0)))
        {
            return Err(bad(format!(
                "ranges[{i}] is not a finite non-negative number"
            )));
        }
        self.scans += 1;
        let p = &self.params;
        // mean beam spacing and whether the scan closes the circle
        let span = (angles[n - 1] - angles[0]).rem_euclid(std::f64::consts::TAU);
        let step = span / (n - 1) as f64;
        let wrap_gap = (angles[0] - angles[n - 1]).rem_euclid(std::f64::consts::TAU);
        let full_circle = (wrap_gap - step).abs() < 0.5 * step.max(1e-9);
        let dir = |i: usize| {
            let a = heading + angles[i];
            Vector::new(a.cos(), a.sin())
        };
        // hit points (None: no return, or on a known landmark)
        let hits: Vec<Option<(Point, f64)>> = (0..n)
            .map(|i| {
                let r = ranges[i]?;
                if r >= max_range - 1e-9 {
                    return None;
                }
                let q = position + dir(i) * r;
                let on_landmark = self
                    .landmarks
                    .values()
                    .any(|(c, rad)| (q - c).norm() <= rad + p.landmark_margin);
                if on_landmark { None } else { Some((q, r)) }
            })
            .collect();
        let jump = |a: (Point, f64), b: (Point, f64)| {
            let r = a.1.max(b.1);
            (a.0 - b.0).norm() > p.jump_abs + p.jump_rel * r * step.abs().max(1e-6)
        };
        // runs of consecutive connected hits; with a full circle, start after a break
        let start = if full_circle {
            (0..n)
                .find(|&i| {
                    let prev = (i + n - 1) % n;
                    match (hits[prev], hits[i]) {
                        (Some(a), Some(b)) => jump(a, b),
                        _ => true,
                    }
                })
                .unwrap_or(0)
        } else {
            0
        };
        let order: Vec<usize> = (0..n).map(|k| (start + k) % n).collect();
        let mut runs: Vec<Vec<usize>> = Vec::new();
        let mut cur: Vec<usize> = Vec::new();
        for &i in &order {
            match hits[i] {
                None => {
                    if !cur.is_empty() {
                        runs.push(std::mem::take(&mut cur));
                    }
                }
                Some(h) => {
                    if let Some(&last) = cur.last()
                        && let Some(hl) = hits[last]
                        && jump(hl, h)
                    {
                        runs.push(std::mem::take(&mut cur));
                    }
                    cur.push(i);
                }
            }
        }
        if !cur.is_empty() {
            runs.push(cur);
        }
        // segment every run
        let mut pieces: Vec<Surface> = Vec::new();
        for run in &runs {
            let pts: Vec<Point> = run.iter().filter_map(|&i| hits[i].map(|h| h.0)).collect();
            if pts.len() < p.min_points {
                continue;
            }
            let mut cuts = vec![0, pts.len() - 1];
            iepf(&pts, 0, pts.len() - 1, p.split_tolerance, &mut cuts);
            cuts.sort_unstable();
            cuts.dedup();
            // merge adjacent pieces that still fit one line
            let mut k = 1;
            while k + 1 < cuts.len() {
                let (lo, hi) = (cuts[k - 1], cuts[k + 1]);
                if max_chord_dev(&pts[lo..=hi]) <= p.split_tolerance {
                    cuts.remove(k);
                } else {
                    k += 1;
                }
            }
            for w in cuts.windows(2) {
                let (lo, hi) = (w[0], w[1]);
                if hi - lo + 1 < p.min_points.clamp(2, 3) {
                    continue;
                }
                let k0 = if lo == 0 {
                    VertexKind::Discontinuity
                } else {
                    VertexKind::Corner
                };
                let k1 = if hi == pts.len() - 1 {
                    VertexKind::Discontinuity
                } else {
                    VertexKind::Corner
                };
                let s = Surface::from_points(&pts[lo..=hi], k0, k1);
                if s.length() >= p.min_length {
                    pieces.push(s);
                }
            }
        }
        let mut update = ScanUpdate {
            pieces: pieces.len(),
            ..ScanUpdate::default()
        };
        for piece in pieces {
            self.insert_piece(piece, &mut update);
        }
        self.update_frontiers(
            position,
            heading,
            angles,
            ranges,
            max_range,
            &hits,
            &runs,
            full_circle,
            &mut update,
        );
        Ok(update)
    }

    fn compatible(&self, a: &Surface, b: &Surface) -> bool {
        let p = &self.params;
        let cos = a.d.dot(&b.d).abs().min(1.0);
        if cos.acos().to_degrees() > p.merge_angle_deg {
            return false;
        }
        // end points of the shorter within merge_distance of the longer's line
        let (long, short) = if a.length() >= b.length() {
            (a, b)
        } else {
            (b, a)
        };
        if long.line_distance(short.a()) > p.merge_distance
            || long.line_distance(short.b()) > p.merge_distance
        {
            return false;
        }
        let ta = (short.a() - long.c).dot(&long.d);
        let tb = (short.b() - long.c).dot(&long.d);
        let (lo, hi) = (ta.min(tb), ta.max(tb));
        hi >= long.t0 - p.merge_gap && lo <= long.t1 + p.merge_gap
    }

    fn insert_piece(&mut self, piece: Surface, update: &mut ScanUpdate) {
        let target = (0..self.surfaces.len()).find(|&i| self.compatible(&self.surfaces[i], &piece));
        let Some(mut t) = target else {
            update.changed.push(piece.bbox());
            self.surfaces.push(piece);
            update.added += 1;
            return;
        };
        update.merged += 1;
        let mut bbox = union_box(self.surfaces[t].bbox(), piece.bbox());
        self.surfaces[t].absorb(&piece);
        // cascade: other surfaces now compatible with the grown one
        loop {
            let other = (0..self.surfaces.len())
                .find(|&j| j != t && self.compatible(&self.surfaces[t], &self.surfaces[j]));
            let Some(j) = other else { break };
            let o = self.surfaces.remove(j);
            if j < t {
                t -= 1;
            }
            bbox = union_box(bbox, o.bbox());
            self.surfaces[t].absorb(&o);
        }
        bbox = union_box(bbox, self.surfaces[t].bbox());
        update.changed.push(bbox);
    }

    #[allow(clippy::too_many_arguments)]
    fn update_frontiers(
        &mut self,
        position: Point,
        heading: f64,
        angles: &[f64],
        ranges: &[Option<f64>],
        max_range: f64,
        hits: &[Option<(Point, f64)>],
        runs: &[Vec<usize>],
        full_circle: bool,
        update: &mut ScanUpdate,
    ) {
        let p = self.params.clone();
        let n = angles.len();
        // clear frontiers this scan sees past
        let before = self.frontiers.len();
        self.frontiers.retain(|f| {
            let v = f.position - position;
            let d = v.norm();
            let bearing = v.y.atan2(v.x) - heading;
            // nearest beam by angle
            let mut best = (f64::INFINITY, 0usize);
            for (i, a) in angles.iter().enumerate() {
                let diff = (bearing - a).rem_euclid(std::f64::consts::TAU);
                let diff = diff.min(std::f64::consts::TAU - diff);
                if diff < best.0 {
                    best = (diff, i);
                }
            }
            if best.0 > 0.05 {
                return true;
            }
            let seen = ranges[best.1].unwrap_or(max_range).min(max_range);
            d + p.frontier_clear_margin >= seen
        });
        update.frontiers_removed = before - self.frontiers.len();
        let mut fresh: Vec<Frontier> = Vec::new();
        // ends of no-return beams
        for i in 0..n {
            if ranges[i].is_none_or(|r| r >= max_range - 1e-9) {
                let a = heading + angles[i];
                let q = position + Vector::new(a.cos(), a.sin()) * max_range;
                fresh.push(Frontier {
                    position: q,
                    kind: FrontierKind::NoReturn,
                });
            }
        }
        // depth-discontinuity gaps between consecutive runs
        let nr = runs.len();
        let pairs = if full_circle {
            nr
        } else {
            nr.saturating_sub(1)
        };
        for k in 0..pairs {
            let (ra, rb) = (&runs[k], &runs[(k + 1) % nr]);
            let (Some(&ia), Some(&ib)) = (ra.last(), rb.first()) else {
                continue;
            };
            let adjacent = (ia + 1) % n == ib;
            if !adjacent {
                continue; // no-return beams between: already frontiers
            }
            if let (Some(a), Some(b)) = (hits[ia], hits[ib])
                && (a.0 - b.0).norm() >= p.frontier_min_gap
            {
                fresh.push(Frontier {
                    position: Point::from((a.0.coords + b.0.coords) * 0.5),
                    kind: FrontierKind::Gap,
                });
            }
        }
        for f in fresh {
            if let Some(b) = self.bounds {
                let q = f.position;
                if q.x < b[0] || q.x > b[2] || q.y < b[1] || q.y > b[3] {
                    continue;
                }
            }
            if self
                .frontiers
                .iter()
                .any(|g| (g.position - f.position).norm() < p.frontier_spacing)
            {
                continue;
            }
            self.frontiers.push(f);
            update.frontiers_added += 1;
        }
    }

    /// Vertices (landmarks, then surface end points clustered within `vertex_tolerance`)
    /// and surface edges. `O(S²)` for `S` surfaces.
    pub fn graph(&self) -> TfgGraph {
        let mut vertices: Vec<Vertex> = self
            .landmarks
            .iter()
            .map(|(&id, &(pos, _))| Vertex {
                position: pos,
                kind: VertexKind::Landmark(id),
                degree: 0,
            })
            .collect();
        let nl = vertices.len();
        let ends: Vec<(Point, VertexKind)> = self
            .surfaces
            .iter()
            .flat_map(|s| [(s.a(), s.kinds[0]), (s.b(), s.kinds[1])])
            .collect();
        let m = ends.len();
        let mut parent: Vec<usize> = (0..m).collect();
        let tol = self.params.vertex_tolerance;
        for i in 0..m {
            for j in (i + 1)..m {
                if i / 2 != j / 2 && (ends[i].0 - ends[j].0).norm() <= tol {
                    let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                    if a != b {
                        parent[a.max(b)] = a.min(b);
                    }
                }
            }
        }
        let mut cluster_of = vec![usize::MAX; m];
        let mut sums: Vec<(Vector, usize, bool)> = Vec::new();
        for i in 0..m {
            let r = find(&mut parent, i);
            if cluster_of[r] == usize::MAX {
                cluster_of[r] = sums.len();
                sums.push((Vector::zeros(), 0, false));
            }
            let c = cluster_of[r];
            cluster_of[i] = c;
            sums[c].0 += ends[i].0.coords;
            sums[c].1 += 1;
            sums[c].2 |= ends[i].1 == VertexKind::Corner;
        }
        for (sum, count, corner) in &sums {
            vertices.push(Vertex {
                position: Point::from(sum / *count as f64),
                kind: if *count > 1 || *corner {
                    VertexKind::Corner
                } else {
                    VertexKind::Discontinuity
                },
                degree: *count,
            });
        }
        let edges = self
            .surfaces
            .iter()
            .enumerate()
            .map(|(k, s)| SurfaceEdge {
                a: nl + cluster_of[2 * k],
                b: nl + cluster_of[2 * k + 1],
                support: s.scatter.n as usize,
            })
            .collect();
        TfgGraph { vertices, edges }
    }

    /// The planning geometry: every surface as a segment between its (shared) vertices,
    /// every landmark as a circle, and the bounds as walls if known. Surfaces whose two
    /// ends fall into one vertex are kept at their fitted extent. `O(S²)`.
    ///
    /// # Errors
    /// Only on geometry rejected by [`ObstacleSet`] (not expected for a valid TFG).
    pub fn to_obstacles(&self) -> Result<ObstacleSet, TopoError> {
        let g = self.graph();
        let mut o = ObstacleSet::new();
        if let Some(b) = self.bounds {
            o.set_bounds(b[0], b[1], b[2], b[3])?;
        }
        for (k, e) in g.edges.iter().enumerate() {
            let (a, b) = (g.vertices[e.a].position, g.vertices[e.b].position);
            if e.a != e.b && (a - b).norm() > 1e-9 {
                o.add_segment(a, b)?;
            } else {
                let s = &self.surfaces[k];
                if s.length() > 1e-9 {
                    o.add_segment(s.a(), s.b())?;
                }
            }
        }
        for &(c, r) in self.landmarks.values() {
            o.add_circle(c, r)?;
        }
        Ok(o)
    }

    /// Continuous variables of the TFG: two (x, y) per vertex.
    pub fn variable_count(&self) -> usize {
        2 * self.graph().vertices.len()
    }

    /// The TFG's size next to an occupancy grid of resolution `resolution` over `area`
    /// `[xmin, ymin, xmax, ymax]` (one variable per cell).
    ///
    /// # Errors
    /// [`TopoError::InvalidParam`] for a non-positive resolution or empty area.
    pub fn size_report(&self, resolution: f64, area: [f64; 4]) -> Result<SizeReport, TopoError> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(TopoError::param("resolution", "must be positive"));
        }
        let (w, h) = (area[2] - area[0], area[3] - area[1]);
        if !(w.is_finite() && h.is_finite() && w > 0.0 && h > 0.0) {
            return Err(TopoError::param("area", "must be a non-empty rectangle"));
        }
        let g = self.graph();
        let cells = ((w / resolution).ceil() * (h / resolution).ceil()) as usize;
        let variables = 2 * g.vertices.len();
        Ok(SizeReport {
            vertices: g.vertices.len(),
            edges: g.edges.len(),
            variables,
            grid_cells: cells,
            ratio: variables as f64 / cells as f64,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exact scan of a rectangle room from inside, by ray casting.
    fn room_scan(
        o: &ObstacleSet,
        pos: Point,
        n: usize,
        max_range: f64,
    ) -> (Vec<f64>, Vec<Option<f64>>) {
        let angles: Vec<f64> = (0..n)
            .map(|i| std::f64::consts::TAU * i as f64 / n as f64)
            .collect();
        let ranges = angles
            .iter()
            .map(|a| {
                o.ray_cast(pos, Vector::new(a.cos(), a.sin()), max_range)
                    .map(|h| h.distance)
            })
            .collect();
        (angles, ranges)
    }

    #[test]
    fn square_room_gives_four_walls_and_four_corners() {
        let mut o = ObstacleSet::new();
        o.set_bounds(0.0, 0.0, 4.0, 3.0).unwrap();
        let mut t = Tfg::new(TfgParams::default()).unwrap();
        for pos in [
            Point::new(1.0, 1.0),
            Point::new(3.0, 2.0),
            Point::new(2.0, 1.5),
        ] {
            let (a, r) = room_scan(&o, pos, 360, 10.0);
            t.integrate_scan(
                pos,
                0.3,
                &a.iter().map(|x| x - 0.3).collect::<Vec<_>>(),
                &r,
                10.0,
            )
            .unwrap();
        }
        assert_eq!(t.surface_count(), 4, "{:?}", t.raw_segments());
        let g = t.graph();
        assert_eq!(g.vertices.len(), 4);
        for v in &g.vertices {
            assert_eq!(v.kind, VertexKind::Corner);
            let near_corner = [(0.0, 0.0), (4.0, 0.0), (4.0, 3.0), (0.0, 3.0)]
                .iter()
                .any(|(x, y)| (v.position - Point::new(*x, *y)).norm() < 0.05);
            assert!(near_corner, "{:?}", v.position);
        }
        assert!(t.frontiers().is_empty());
        let rep = t.size_report(0.05, [0.0, 0.0, 4.0, 3.0]).unwrap();
        assert_eq!(rep.variables, 8);
        assert_eq!(rep.grid_cells, 80 * 60);
    }

    #[test]
    fn open_space_gives_frontiers_that_clear() {
        let mut o = ObstacleSet::new();
        o.add_segment(Point::new(2.0, -1.0), Point::new(2.0, 1.0))
            .unwrap();
        let mut t = Tfg::new(TfgParams::default()).unwrap();
        let (a, r) = room_scan(&o, Point::new(0.0, 0.0), 180, 3.0);
        let u = t
            .integrate_scan(Point::new(0.0, 0.0), 0.0, &a, &r, 3.0)
            .unwrap();
        assert_eq!(u.added, 1);
        assert!(u.frontiers_added > 5);
        assert!(
            t.frontiers()
                .iter()
                .any(|f| f.kind == FrontierKind::NoReturn)
        );
        // moving 1 m left, the scan sees past the frontiers on the left
        let (a, r) = room_scan(&o, Point::new(-1.0, 0.0), 180, 3.0);
        let u = t
            .integrate_scan(Point::new(-1.0, 0.0), 0.0, &a, &r, 3.0)
            .unwrap();
        assert!(u.frontiers_removed > 0);
        assert_eq!(t.surface_count(), 1);
        let obs = t.to_obstacles().unwrap();
        assert!(!obs.segment_clear(Point::new(0.0, 0.0), Point::new(3.0, 0.0), 0.0));
    }

    #[test]
    fn bad_scans_are_rejected() {
        let mut t = Tfg::new(TfgParams::default()).unwrap();
        let p = Point::new(0.0, 0.0);
        assert!(
            t.integrate_scan(p, 0.0, &[0.0, 1.0], &[Some(1.0)], 5.0)
                .is_err()
        );
        assert!(
            t.integrate_scan(p, 0.0, &[0.0, 1.0], &[Some(1.0), Some(f64::NAN)], 5.0)
                .is_err()
        );
        assert!(
            t.integrate_scan(p, f64::NAN, &[0.0, 1.0], &[None, None], 5.0)
                .is_err()
        );
        assert!(
            Tfg::new(TfgParams {
                split_tolerance: 0.0,
                ..TfgParams::default()
            })
            .is_err()
        );
    }
}
