//! Reachability on a world's true geometry: which landmarks a disc robot can drive to
//! see from its start pose. Used to score exploration ("landmarks seen out of those
//! reachable") and by the world generator ([`crate::worldgen`]) to prove its worlds
//! connected.
//!
//! **Clearance grid.** [`ClearanceGrid`] lays square cells of side `cell` over the
//! bounds (cell centres at `xmin + (i + ½)·cell`, `ymin + (j + ½)·cell`) and stores, per
//! cell, the exact distance from the centre to the nearest wall, obstacle polygon and
//! (optionally) landmark cylinder, capped at `cap`; a centre inside a polygon or a
//! cylinder has clearance 0. A disc of radius `r ≤ cap` centred there is collision-free
//! exactly when the clearance is `≥ r` (touching is not a collision, as in the
//! simulator). Each shape only visits the cells of its bounding box grown by `cap`.
//!
//! **Configuration-space flood fill.** A cell is *free at radius r* when its clearance
//! is `≥ r`; free cells are joined 4-connected. The clearance is 1-Lipschitz, so on the
//! straight segment between two adjacent cell centres (length `cell`) it is at least the
//! smaller end value minus `cell/2`. [`reachable_landmarks`] therefore floods at the
//! inflated radius `robot_radius + cell/2`: every cell it calls reachable is joined to
//! the start by a polyline that the robot disc really sweeps without collision (a sound
//! under-approximation; passages narrower than `2·robot_radius + cell` may be missed).
//!
//! **Visibility.** A landmark is *reachable* when it is within the sensor's `max_range`
//! of the start or of a reachable cell centre and the ray from there to its centre first
//! meets its own cylinder — walls, polygons and the other cylinders occlude, exactly the
//! simulator's camera rule (the robot can turn, so the field of view does not matter).
//! Cells are tried on a stride of about 0.3 m first, then every reachable cell for the
//! landmarks that are still unseen, so the answer is exact on the grid.

use std::collections::VecDeque;

use nalgebra::Point2;
use topo_graph::collision::{ObstacleSet, ShapeId};

use crate::error::EvalError;
use crate::world::World;

/// Largest number of cells a grid may have (memory guard: 8 bytes per cell).
pub const MAX_CELLS: usize = 16_000_000;

/// Per-cell clearance over a world's bounds; see the module documentation.
#[derive(Debug, Clone)]
pub struct ClearanceGrid {
    origin: [f64; 2],
    cell: f64,
    nx: usize,
    ny: usize,
    cap: f64,
    clear: Vec<f64>,
}

impl ClearanceGrid {
    /// Rasterise the clearance of `world` on cells of side `cell`, capped at `cap`,
    /// counting landmark cylinders as obstacles when `include_landmarks`.
    /// `O(N + Σ_shapes C_s·P_s)` for `N` cells and `C_s` cells in shape `s`'s box grown
    /// by `cap` (`P_s` its vertex count).
    pub fn new(
        world: &World,
        cell: f64,
        cap: f64,
        include_landmarks: bool,
    ) -> Result<ClearanceGrid, EvalError> {
        if !(cell.is_finite() && cell > 0.0) {
            return Err(EvalError::param(
                "cell",
                format!("must be positive and finite, got {cell}"),
            ));
        }
        if !(cap.is_finite() && cap >= 0.0) {
            return Err(EvalError::param(
                "cap",
                format!("must be non-negative and finite, got {cap}"),
            ));
        }
        let b = world.bounds;
        let nxf = ((b[2] - b[0]) / cell).floor();
        let nyf = ((b[3] - b[1]) / cell).floor();
        if !(nxf >= 1.0 && nyf >= 1.0) || nxf * nyf > MAX_CELLS as f64 {
            return Err(EvalError::param(
                "cell",
                format!(
                    "{cell} m gives a {nxf} x {nyf} grid over the bounds (need 1 to {MAX_CELLS} cells)"
                ),
            ));
        }
        let (nx, ny) = (nxf as usize, nyf as usize);
        let mut g = ClearanceGrid {
            origin: [b[0], b[1]],
            cell,
            nx,
            ny,
            cap,
            clear: vec![cap; nx * ny],
        };
        for j in 0..ny {
            for i in 0..nx {
                let p = g.centre(i, j);
                let d = (p.x - b[0]).min(b[2] - p.x).min(p.y - b[1]).min(b[3] - p.y);
                let c = &mut g.clear[j * nx + i];
                *c = c.min(d.max(0.0));
            }
        }
        for o in &world.obstacles {
            let (lo, hi) = bbox(&o.points());
            let ring = &o.polygon;
            g.visit_box(lo, hi, |p| polygon_distance_xy(p.x, p.y, ring));
        }
        if include_landmarks {
            for l in &world.landmarks {
                let c = l.position();
                let r = l.radius;
                g.visit_box(
                    Point2::new(c.x - r, c.y - r),
                    Point2::new(c.x + r, c.y + r),
                    |p| ((p - c).norm() - r).max(0.0),
                );
            }
        }
        Ok(g)
    }

    /// Lower the clearance of every cell in the box `[lo, hi]` grown by `cap` to
    /// `dist(centre)` where smaller.
    fn visit_box(&mut self, lo: Point2<f64>, hi: Point2<f64>, dist: impl Fn(&Point2<f64>) -> f64) {
        let (i0, i1) = self.span(lo.x - self.cap, hi.x + self.cap, self.origin[0], self.nx);
        let (j0, j1) = self.span(lo.y - self.cap, hi.y + self.cap, self.origin[1], self.ny);
        for j in j0..j1 {
            for i in i0..i1 {
                let p = self.centre(i, j);
                let k = j * self.nx + i;
                if self.clear[k] > 0.0 {
                    let d = dist(&p);
                    if d < self.clear[k] {
                        self.clear[k] = d;
                    }
                }
            }
        }
    }

    /// Cell index range `[a, b)` whose centres may lie in `[lo, hi]`.
    fn span(&self, lo: f64, hi: f64, origin: f64, n: usize) -> (usize, usize) {
        let a = ((lo - origin) / self.cell - 0.5).floor().max(0.0);
        let b = ((hi - origin) / self.cell + 0.5).ceil().max(0.0);
        ((a as usize).min(n), (b as usize).min(n))
    }

    /// Cell side (m).
    pub fn cell(&self) -> f64 {
        self.cell
    }

    /// Number of cells along x and y.
    pub fn dims(&self) -> (usize, usize) {
        (self.nx, self.ny)
    }

    /// The clearance cap given at construction (m).
    pub fn cap(&self) -> f64 {
        self.cap
    }

    /// Centre of cell `(i, j)`.
    pub fn centre(&self, i: usize, j: usize) -> Point2<f64> {
        Point2::new(
            self.origin[0] + (i as f64 + 0.5) * self.cell,
            self.origin[1] + (j as f64 + 0.5) * self.cell,
        )
    }

    /// The cell containing `p`, `None` outside the grid.
    pub fn cell_of(&self, p: &Point2<f64>) -> Option<(usize, usize)> {
        let fx = ((p.x - self.origin[0]) / self.cell).floor();
        let fy = ((p.y - self.origin[1]) / self.cell).floor();
        if fx >= 0.0 && fy >= 0.0 && (fx as usize) < self.nx && (fy as usize) < self.ny {
            Some((fx as usize, fy as usize))
        } else {
            None
        }
    }

    /// Clearance of cell `(i, j)` at its centre, capped at [`ClearanceGrid::cap`].
    pub fn clearance(&self, i: usize, j: usize) -> f64 {
        self.clear[j * self.nx + i]
    }

    /// Whether cell `(i, j)` is free at radius `r` (clearance `≥ r`).
    pub fn free(&self, i: usize, j: usize, r: f64) -> bool {
        self.clear[j * self.nx + i] >= r
    }

    /// Flood fill (4-connected) of the cells free at radius `r` from the free cells among
    /// `seeds`; the result is indexed `j·nx + i`. `O(N)`.
    pub fn flood(&self, seeds: &[(usize, usize)], r: f64) -> Vec<bool> {
        let mut seen = vec![false; self.nx * self.ny];
        let mut queue = VecDeque::new();
        for &(i, j) in seeds {
            if i < self.nx && j < self.ny && self.free(i, j, r) && !seen[j * self.nx + i] {
                seen[j * self.nx + i] = true;
                queue.push_back((i, j));
            }
        }
        while let Some((i, j)) = queue.pop_front() {
            let mut push = |a: usize, b: usize| {
                let k = b * self.nx + a;
                if !seen[k] && self.clear[k] >= r {
                    seen[k] = true;
                    queue.push_back((a, b));
                }
            };
            if i > 0 {
                push(i - 1, j);
            }
            if i + 1 < self.nx {
                push(i + 1, j);
            }
            if j > 0 {
                push(i, j - 1);
            }
            if j + 1 < self.ny {
                push(i, j + 1);
            }
        }
        seen
    }

    /// Label the 4-connected components of the cells free at radius `r`: per cell its
    /// component (`u32::MAX` for blocked cells), and the size of each component.
    /// `O(N)`.
    pub fn components(&self, r: f64) -> (Vec<u32>, Vec<usize>) {
        let n = self.nx * self.ny;
        let mut label = vec![u32::MAX; n];
        let mut sizes = Vec::new();
        let mut queue = VecDeque::new();
        for start in 0..n {
            if label[start] != u32::MAX || self.clear[start] < r {
                continue;
            }
            let id = sizes.len() as u32;
            let mut size = 0;
            label[start] = id;
            queue.push_back(start);
            while let Some(k) = queue.pop_front() {
                size += 1;
                let (i, j) = (k % self.nx, k / self.nx);
                let mut nb = [usize::MAX; 4];
                if i > 0 {
                    nb[0] = k - 1;
                }
                if i + 1 < self.nx {
                    nb[1] = k + 1;
                }
                if j > 0 {
                    nb[2] = k - self.nx;
                }
                if j + 1 < self.ny {
                    nb[3] = k + self.nx;
                }
                for m in nb {
                    if m != usize::MAX && label[m] == u32::MAX && self.clear[m] >= r {
                        label[m] = id;
                        queue.push_back(m);
                    }
                }
            }
            sizes.push(size);
        }
        (label, sizes)
    }
}

/// Distance from `(x, y)` to the filled polygon `ring` (0 inside): the formulas of
/// [`crate::geom::point_polygon_distance`] in plain `f64` arithmetic, which keeps the
/// rasterisation fast in unoptimised builds. `O(P)`.
///
/// The world generator and the reachability grid are not the collision audit, so they
/// use the shared plain-`f64` geometry of [`topo_graph::geom`].
pub(crate) fn polygon_distance_xy(x: f64, y: f64, ring: &[[f64; 2]]) -> f64 {
    let n = ring.len();
    if n >= 3 && topo_graph::geom::point_in_polygon([x, y], ring) {
        return 0.0;
    }
    let mut d2 = f64::INFINITY;
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        d2 = d2.min(point_segment_dist2(x, y, ring[j], ring[i]));
        j = i;
    }
    d2.sqrt()
}

/// Squared distance from `(x, y)` to the closed segment `ab`
/// ([`topo_graph::geom::point_segment_distance_squared`]). `O(1)`.
pub(crate) fn point_segment_dist2(x: f64, y: f64, a: [f64; 2], b: [f64; 2]) -> f64 {
    topo_graph::geom::point_segment_distance_squared([x, y], a, b)
}

/// Axis-aligned bounding box of a point set.
pub(crate) fn bbox(pts: &[Point2<f64>]) -> (Point2<f64>, Point2<f64>) {
    let mut lo = Point2::new(f64::INFINITY, f64::INFINITY);
    let mut hi = Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
    for p in pts {
        lo.x = lo.x.min(p.x);
        lo.y = lo.y.min(p.y);
        hi.x = hi.x.max(p.x);
        hi.y = hi.y.max(p.y);
    }
    (lo, hi)
}

/// Which cells a disc of `robot_radius` can reach from the world's start pose, on a grid
/// of side `cell` with the landmark cylinders as obstacles: the flood fill at the
/// inflated radius `robot_radius + cell/2` (see the module documentation) seeded with
/// the cells within two cells of the start that the robot reaches by a straight
/// collision-free move. Returns the grid and the reachable mask (`j·nx + i`). `O(N)`
/// plus the rasterisation of [`ClearanceGrid::new`].
pub fn reachable_cells(
    world: &World,
    robot_radius: f64,
    cell: f64,
) -> Result<(ClearanceGrid, Vec<bool>), EvalError> {
    let (grid, _, mask) = reach_grid(world, robot_radius, cell)?;
    Ok((grid, mask))
}

/// [`reachable_cells`] plus the obstacle set (landmarks included) it was seeded with.
fn reach_grid(
    world: &World,
    robot_radius: f64,
    cell: f64,
) -> Result<(ClearanceGrid, ObstacleSet, Vec<bool>), EvalError> {
    if !(robot_radius.is_finite() && robot_radius > 0.0) {
        return Err(EvalError::param(
            "robot_radius",
            format!("must be positive and finite, got {robot_radius}"),
        ));
    }
    let grid = ClearanceGrid::new(world, cell, robot_radius + cell / 2.0, true)?;
    let set = world.obstacle_set(true)?;
    let mask = flood_from_start(world, &grid, &set, robot_radius);
    Ok((grid, set, mask))
}

fn flood_from_start(
    world: &World,
    grid: &ClearanceGrid,
    set: &ObstacleSet,
    robot_radius: f64,
) -> Vec<bool> {
    let r_eff = robot_radius + grid.cell / 2.0;
    let start = Point2::new(world.start.x, world.start.y);
    let mut seeds = Vec::new();
    if !set.disc_collides(start, robot_radius)
        && let Some((ci, cj)) = grid.cell_of(&start)
    {
        let (nx, ny) = grid.dims();
        for j in cj.saturating_sub(2)..(cj + 3).min(ny) {
            for i in ci.saturating_sub(2)..(ci + 3).min(nx) {
                if grid.free(i, j, r_eff)
                    && set.segment_clear(start, grid.centre(i, j), robot_radius)
                {
                    seeds.push((i, j));
                }
            }
        }
    }
    grid.flood(&seeds, r_eff)
}

/// Ids (sorted) of the landmarks a disc robot of `robot_radius` can see after driving
/// from the start, on a grid of side `cell`: within the sensor's `max_range` of the
/// start or of a reachable cell centre ([`reachable_cells`]) and in clear line of sight
/// (the first surface on the ray to its centre is its own cylinder). See the module
/// documentation for the exact rules. Errors on a non-positive radius or cell, or a grid
/// larger than [`MAX_CELLS`]. `O(N + L·V·log n)` for `V` viewpoints tried per landmark
/// (usually a handful: the nearest ones are tried first).
pub fn reachable_landmarks(
    world: &World,
    robot_radius: f64,
    cell: f64,
) -> Result<Vec<u32>, EvalError> {
    let (grid, set, mask) = reach_grid(world, robot_radius, cell)?;
    let first_landmark = world.obstacles.len();
    let range = world.sensor.max_range;
    let (nx, ny) = grid.dims();
    let stride = ((0.3 / cell).round() as usize).max(1);
    let start = Point2::new(world.start.x, world.start.y);
    let start_free = !set.disc_collides(start, robot_radius);
    let mut out = Vec::new();
    for (k, l) in world.landmarks.iter().enumerate() {
        let c = l.position();
        let own = ShapeId::Obstacle(first_landmark + k);
        let sees = |p: &Point2<f64>| {
            let d = c - p;
            let dist = d.norm();
            dist <= range
                && dist > l.radius
                && matches!(set.ray_cast(*p, d, dist), Some(h) if h.shape == own)
        };
        if start_free && sees(&start) {
            out.push(l.id);
            continue;
        }
        let (i0, i1) = span_of(c.x - range, c.x + range, grid.origin[0], cell, nx);
        let (j0, j1) = span_of(c.y - range, c.y + range, grid.origin[1], cell, ny);
        let mut found = false;
        for step in [stride, 1] {
            let mut cand: Vec<(f64, usize, usize)> = Vec::new();
            for j in (j0..j1).filter(|j| j % step == 0) {
                for i in (i0..i1).filter(|i| i % step == 0) {
                    if mask[j * nx + i] {
                        let dx = grid.origin[0] + (i as f64 + 0.5) * cell - c.x;
                        let dy = grid.origin[1] + (j as f64 + 0.5) * cell - c.y;
                        let d2 = dx * dx + dy * dy;
                        if d2 <= range * range {
                            cand.push((d2, i, j));
                        }
                    }
                }
            }
            cand.sort_by(|a, b| a.0.total_cmp(&b.0));
            if cand.iter().any(|&(_, i, j)| sees(&grid.centre(i, j))) {
                found = true;
                break;
            }
            if step == 1 {
                break;
            }
        }
        if found {
            out.push(l.id);
        }
    }
    out.sort_unstable();
    Ok(out)
}

fn span_of(lo: f64, hi: f64, origin: f64, cell: f64, n: usize) -> (usize, usize) {
    let a = ((lo - origin) / cell - 0.5).floor().max(0.0);
    let b = ((hi - origin) / cell + 0.5).ceil().max(0.0);
    ((a as usize).min(n), (b as usize).min(n))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom;
    use crate::world::{Landmark, Obstacle, Pose, RobotSpec, SensorSpec};

    fn world(obstacles: Vec<Vec<[f64; 2]>>, landmarks: &[(u32, f64, f64)]) -> World {
        World {
            name: "t".into(),
            bounds: [0.0, 0.0, 10.0, 6.0],
            landmarks: landmarks
                .iter()
                .map(|&(id, x, y)| Landmark {
                    id,
                    x,
                    y,
                    radius: 0.1,
                })
                .collect(),
            obstacles: obstacles
                .into_iter()
                .map(|polygon| Obstacle { polygon })
                .collect(),
            start: Pose {
                x: 1.0,
                y: 3.0,
                theta: 0.0,
            },
            robot: RobotSpec::default(),
            sensor: SensorSpec::default(),
        }
    }

    /// A wall across the world at x = 5 with a gap of `gap` metres centred at y = 3.
    fn wall_with_gap(gap: f64) -> Vec<Vec<[f64; 2]>> {
        let (a, b) = (3.0 - gap / 2.0, 3.0 + gap / 2.0);
        vec![
            vec![[4.9, 0.0], [5.1, 0.0], [5.1, a], [4.9, a]],
            vec![[4.9, b], [5.1, b], [5.1, 6.0], [4.9, 6.0]],
        ]
    }

    #[test]
    fn clearance_is_exact_at_centres() {
        let w = world(wall_with_gap(1.0), &[]);
        let g = ClearanceGrid::new(&w, 0.1, 2.0, false).unwrap();
        assert_eq!(g.dims(), (100, 60));
        let (i, j) = g.cell_of(&Point2::new(2.02, 3.03)).unwrap();
        let p = g.centre(i, j);
        assert!((g.clearance(i, j) - w.clearance(&p).min(2.0)).abs() < 1e-12);
        // Inside the wall.
        let (i, j) = g.cell_of(&Point2::new(5.0, 1.0)).unwrap();
        assert_eq!(g.clearance(i, j), 0.0);
    }

    /// A chicane: a wall at x = 5 with a gap of `gap` metres centred at y = 1, and a
    /// wall at x = 6 with a 0.8 m gap centred at y = 5. No straight line passes both
    /// gaps, so what lies beyond x = 6 is seen only from between the walls.
    fn chicane(gap: f64) -> Vec<Vec<[f64; 2]>> {
        let (a, b) = (1.0 - gap / 2.0, 1.0 + gap / 2.0);
        vec![
            vec![[4.9, 0.0], [5.1, 0.0], [5.1, a], [4.9, a]],
            vec![[4.9, b], [5.1, b], [5.1, 6.0], [4.9, 6.0]],
            vec![[5.9, 0.0], [6.1, 0.0], [6.1, 4.6], [5.9, 4.6]],
            vec![[5.9, 5.4], [6.1, 5.4], [6.1, 6.0], [5.9, 6.0]],
        ]
    }

    #[test]
    fn a_gap_the_robot_fits_through_joins_the_two_sides() {
        // Landmark 1 beyond the chicane, landmark 2 on the start side.
        let lms = [(1, 9.0, 3.0), (2, 3.0, 5.0)];
        let wide = world(chicane(0.8), &lms);
        assert_eq!(reachable_landmarks(&wide, 0.2, 0.1).unwrap(), vec![1, 2]);
        // A first gap of 0.38 m: the 0.4 m robot cannot pass it.
        let narrow = world(chicane(0.38), &lms);
        assert_eq!(reachable_landmarks(&narrow, 0.2, 0.1).unwrap(), vec![2]);
    }

    #[test]
    fn occlusion_by_another_cylinder_and_range() {
        // A 0.3 m slit at y = 3: too narrow to drive through, wide enough to look
        // through. Landmark 1 at (7, 3) is seen through it ...
        let w = world(wall_with_gap(0.3), &[(1, 7.0, 3.0)]);
        assert_eq!(reachable_landmarks(&w, 0.2, 0.1).unwrap(), vec![1]);
        // ... unless landmark 5 at (6, 3) stands in every ray through the slit (at
        // x = 6 a ray through the slit to (7, 3) is at most 0.075 m off y = 3).
        let w = world(wall_with_gap(0.3), &[(1, 7.0, 3.0), (5, 6.0, 3.0)]);
        assert_eq!(reachable_landmarks(&w, 0.2, 0.1).unwrap(), vec![5]);
        // Out of range: with a 1 m sensor landmark 5 is too far from the left side.
        let mut short = w.clone();
        short.sensor.max_range = 1.0;
        assert_eq!(
            reachable_landmarks(&short, 0.2, 0.1).unwrap(),
            Vec::<u32>::new()
        );
    }

    #[test]
    fn scalar_polygon_distance_matches_geom() {
        let ring = [[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 0.4], [0.0, 1.0]];
        let pts: Vec<Point2<f64>> = ring.iter().map(|v| Point2::new(v[0], v[1])).collect();
        for k in 0..400 {
            let p = Point2::new(-0.5 + 0.0077 * k as f64, -0.3 + 0.0041 * k as f64);
            let a = polygon_distance_xy(p.x, p.y, &ring);
            let b = geom::point_polygon_distance(&p, &pts);
            assert!((a - b).abs() < 1e-12, "{p}: {a} vs {b}");
        }
    }

    #[test]
    fn every_landmark_of_the_builtin_worlds_is_reachable() {
        // The explorer sees all of them in `bench explore`.
        for name in World::builtin_names() {
            let w = World::builtin(name).unwrap();
            let ids = reachable_landmarks(&w, w.robot.radius, 0.1).unwrap();
            assert_eq!(ids, w.landmark_ids(), "{name}");
        }
    }

    #[test]
    fn bad_arguments_are_named() {
        let w = world(vec![], &[]);
        let e = reachable_landmarks(&w, 0.2, 0.0).unwrap_err().to_string();
        assert!(e.contains("cell"), "{e}");
        let e = reachable_landmarks(&w, f64::NAN, 0.1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("robot_radius"), "{e}");
        let e = reachable_landmarks(&w, 0.2, 1e-5).unwrap_err().to_string();
        assert!(e.contains("cell"), "{e}");
    }

    #[test]
    fn components_and_flood_agree() {
        let w = world(
            vec![vec![[4.9, 0.0], [5.1, 0.0], [5.1, 6.0], [4.9, 6.0]]],
            &[],
        );
        let g = ClearanceGrid::new(&w, 0.1, 0.5, false).unwrap();
        let (label, sizes) = g.components(0.3);
        assert_eq!(sizes.len(), 2);
        let left = g.flood(&[(10, 30)], 0.3);
        let id = label[30 * 100 + 10];
        for (k, &s) in left.iter().enumerate() {
            assert_eq!(s, label[k] == id);
        }
    }
}
