//! A clearance grid over the known map: the configuration space of a disc robot on a
//! regular grid, for reachability that agrees with the robot's real clearance.
//!
//! **Field.** Every cell stores the distance from its centre to the nearest known
//! surface (exact, from [`ObstacleSet::distance`]), capped at `cap` (distances beyond the
//! largest radius ever asked about do not matter). Surfaces arrive incrementally: after a
//! scan adds segments, [`ClearanceGrid::update`] recomputes only the cells within `cap`
//! of the changed boxes. Landmark cylinders move with their estimates, so they are not
//! stored: each query takes them as discs and blocks the cells they cover.
//!
//! **Reachability.** [`ClearanceGrid::reach`] runs Dijkstra from the robot over the
//! cells whose clearance is at least the robot radius, 8-connected (a diagonal step also
//! needs both side cells free, so it never cuts a corner), with step costs 1 and √2 cells.
//! Steps into cells with less clearance than `prefer` cost more (by a factor up to
//! 1 + `PREFER_WEIGHT`, linear in the shortfall), so grid paths keep to the middle of
//! corridors and doors the way a costmap's inflation does. A cell is *reachable* when
//! its cost is finite. Where the robot itself sits closer than
//! its radius to a surface (a doorway), the search starts from the free cells within
//! `start_slack` of it. Unknown space counts as free (what the robot has not seen is not
//! an obstacle yet), as in the planner's roadmap; the grid's extent is the map's bounds.
//!
//! A frontier the grid calls reachable is reachable by a disc of that radius through the
//! cell centres up to the grid's resolution: a gap of width `w` passes a robot of radius
//! `r` when `w − 2r` exceeds one cell (the 1 m gap of a maze with a 0.32 m planning disc
//! leaves 0.36 m, three cells of 0.1 m). Paths out of the grid are polylines through cell
//! centres; callers shorten them with the exact motion checker.
//!
//! Costs: `update` is `O(k · log n)` for `k` cells near the changes; `reach` is
//! `O(N log N)` for `N` cells plus `O(L · (r/cell)²)` for `L` discs.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::collision::{ObstacleSet, Point};
use crate::error::TopoError;

/// The clearance field (see the module documentation).
#[derive(Debug, Clone)]
pub struct ClearanceGrid {
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    cap: f64,
    dist: Vec<f64>,
}

/// Costs from one start over a [`ClearanceGrid`] (see [`ClearanceGrid::reach`]).
#[derive(Debug, Clone)]
pub struct Reach {
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    cost: Vec<f64>,
    parent: Vec<u32>,
    clear: Vec<f64>,
    prefer: f64,
    start: Point,
}

#[derive(PartialEq)]
struct Item(f64, u32);
impl Eq for Item {}
impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Item {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then_with(|| o.1.cmp(&self.1))
    }
}

const NONE: u32 = u32::MAX;

/// Cost factor of a step into a cell with no clearance beyond the robot's (see the
/// module documentation).
pub const PREFER_WEIGHT: f64 = 3.0;

impl ClearanceGrid {
    /// An empty field (no surfaces: every cell at `cap`) of `cell`-sized squares over
    /// `[xmin, ymin, xmax, ymax]`.
    ///
    /// # Errors
    /// [`TopoError::InvalidParam`] for a non-positive cell or cap, or a grid of more
    /// than 16 million cells; [`TopoError::InvalidBounds`] for empty or non-finite bounds.
    pub fn new(bounds: [f64; 4], cell: f64, cap: f64) -> Result<ClearanceGrid, TopoError> {
        if !(cell.is_finite() && cell > 0.0) {
            return Err(TopoError::param("cell", "must be positive and finite"));
        }
        if !(cap.is_finite() && cap > 0.0) {
            return Err(TopoError::param("cap", "must be positive and finite"));
        }
        if !bounds.iter().all(|v| v.is_finite()) || bounds[2] <= bounds[0] || bounds[3] <= bounds[1]
        {
            return Err(TopoError::InvalidBounds {
                reason: format!("{bounds:?} is not a non-empty finite box"),
            });
        }
        let nx = ((bounds[2] - bounds[0]) / cell).ceil().max(1.0);
        let ny = ((bounds[3] - bounds[1]) / cell).ceil().max(1.0);
        if nx * ny > 16.0e6 {
            return Err(TopoError::param(
                "cell",
                format!("{cell} m gives {} cells, more than 16 million", nx * ny),
            ));
        }
        let (nx, ny) = (nx as usize, ny as usize);
        Ok(ClearanceGrid {
            x0: bounds[0],
            y0: bounds[1],
            cell,
            nx,
            ny,
            cap,
            dist: vec![cap; nx * ny],
        })
    }

    /// Cell size (m).
    pub fn cell(&self) -> f64 {
        self.cell
    }

    /// Grid size in cells `(nx, ny)`.
    pub fn size(&self) -> (usize, usize) {
        (self.nx, self.ny)
    }

    fn centre(&self, k: usize) -> Point {
        let (i, j) = (k % self.nx, k / self.nx);
        Point::new(
            self.x0 + (i as f64 + 0.5) * self.cell,
            self.y0 + (j as f64 + 0.5) * self.cell,
        )
    }

    fn index(&self, p: Point) -> Option<usize> {
        let i = ((p.x - self.x0) / self.cell).floor();
        let j = ((p.y - self.y0) / self.cell).floor();
        if !(i >= 0.0 && j >= 0.0 && i < self.nx as f64 && j < self.ny as f64) {
            return None;
        }
        Some(j as usize * self.nx + i as usize)
    }

    /// Cell index range `(i0, i1, j0, j1)` (inclusive) covering a box grown by `m`.
    fn range(&self, lo: Point, hi: Point, m: f64) -> Option<(usize, usize, usize, usize)> {
        let f = |v: f64, o: f64, n: usize| ((v - o) / self.cell).floor().clamp(0.0, n as f64 - 1.0);
        if !(lo.x.is_finite() && lo.y.is_finite() && hi.x.is_finite() && hi.y.is_finite()) {
            return None;
        }
        let (i0, i1) = (f(lo.x - m, self.x0, self.nx), f(hi.x + m, self.x0, self.nx));
        let (j0, j1) = (f(lo.y - m, self.y0, self.ny), f(hi.y + m, self.y0, self.ny));
        Some((i0 as usize, i1 as usize, j0 as usize, j1 as usize))
    }

    /// Recompute the cells within `cap` of the changed boxes `(min, max)` against the
    /// known `surfaces`. `O(k log n)` for `k` such cells.
    pub fn update(&mut self, surfaces: &ObstacleSet, changed: &[(Point, Point)]) {
        for (lo, hi) in changed {
            let Some((i0, i1, j0, j1)) = self.range(*lo, *hi, self.cap + self.cell) else {
                continue;
            };
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let k = j * self.nx + i;
                    let d = surfaces.distance(self.centre(k));
                    self.dist[k] = if d.is_nan() { 0.0 } else { d.min(self.cap) };
                }
            }
        }
    }

    /// Recompute every cell against `surfaces`. `O(N log n)`.
    pub fn rebuild(&mut self, surfaces: &ObstacleSet) {
        for k in 0..self.dist.len() {
            let d = surfaces.distance(self.centre(k));
            self.dist[k] = if d.is_nan() { 0.0 } else { d.min(self.cap) };
        }
    }

    /// Clearance of the cell containing `p` (distance of its centre to the nearest known
    /// surface, capped), `None` outside the grid.
    pub fn clearance_at(&self, p: Point) -> Option<f64> {
        self.index(p).map(|k| self.dist[k])
    }

    /// Dijkstra from `start` over the cells free for a disc of `radius` (clearance ≥
    /// `radius`, and outside every disc `(centre, r)` of `discs` grown by `radius`). When
    /// the start cell is not free, every free cell within `start_slack` of the start seeds
    /// the search at its distance. Steps are dearer into cells with clearance below
    /// `prefer` (see the module documentation). `O(N log N + L (r/cell)²)`.
    pub fn reach(
        &self,
        start: Point,
        radius: f64,
        discs: &[([f64; 2], f64)],
        start_slack: f64,
        prefer: f64,
    ) -> Reach {
        let prefer = prefer.max(radius + 1e-9);
        let n = self.nx * self.ny;
        let mut free: Vec<bool> = self.dist.iter().map(|d| *d >= radius).collect();
        for (c, r) in discs {
            let rr = r + radius;
            let c = Point::new(c[0], c[1]);
            if let Some((i0, i1, j0, j1)) = self.range(c, c, rr) {
                for j in j0..=j1 {
                    for i in i0..=i1 {
                        let k = j * self.nx + i;
                        if (self.centre(k) - c).norm() < rr {
                            free[k] = false;
                        }
                    }
                }
            }
        }
        let mut cost = vec![f64::INFINITY; n];
        let mut parent = vec![NONE; n];
        let mut heap = BinaryHeap::new();
        match self.index(start) {
            Some(k) if free[k] => {
                cost[k] = 0.0;
                heap.push(Item(0.0, k as u32));
            }
            _ => {
                if let Some((i0, i1, j0, j1)) = self.range(start, start, start_slack.max(0.0)) {
                    for j in j0..=j1 {
                        for i in i0..=i1 {
                            let k = j * self.nx + i;
                            let d = (self.centre(k) - start).norm();
                            if free[k] && d <= start_slack && d < cost[k] {
                                cost[k] = d;
                                heap.push(Item(d, k as u32));
                            }
                        }
                    }
                }
            }
        }
        let (nx, ny) = (self.nx as i64, self.ny as i64);
        let diag = std::f64::consts::SQRT_2 * self.cell;
        while let Some(Item(c, k)) = heap.pop() {
            let k = k as usize;
            if c > cost[k] {
                continue;
            }
            let (i, j) = ((k % self.nx) as i64, (k / self.nx) as i64);
            for (di, dj) in [
                (1, 0),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
            ] {
                let (a, b) = (i + di, j + dj);
                if a < 0 || b < 0 || a >= nx || b >= ny {
                    continue;
                }
                let m = (b * nx + a) as usize;
                if !free[m] {
                    continue;
                }
                let step = if di != 0 && dj != 0 {
                    // No corner cutting: both side cells must be free too.
                    let s1 = (j * nx + a) as usize;
                    let s2 = (b * nx + i) as usize;
                    if !(free[s1] && free[s2]) {
                        continue;
                    }
                    diag
                } else {
                    self.cell
                };
                let short = ((prefer - self.dist[m]) / (prefer - radius)).clamp(0.0, 1.0);
                let nc = c + step * (1.0 + PREFER_WEIGHT * short);
                if nc < cost[m] {
                    cost[m] = nc;
                    parent[m] = k as u32;
                    heap.push(Item(nc, m as u32));
                }
            }
        }
        Reach {
            x0: self.x0,
            y0: self.y0,
            cell: self.cell,
            nx: self.nx,
            ny: self.ny,
            cost,
            parent,
            clear: self.dist.clone(),
            prefer,
            start,
        }
    }
}

impl Reach {
    fn index(&self, p: Point) -> Option<usize> {
        let i = ((p.x - self.x0) / self.cell).floor();
        let j = ((p.y - self.y0) / self.cell).floor();
        if !(i >= 0.0 && j >= 0.0 && i < self.nx as f64 && j < self.ny as f64) {
            return None;
        }
        Some(j as usize * self.nx + i as usize)
    }

    fn centre(&self, k: usize) -> Point {
        let (i, j) = (k % self.nx, k / self.nx);
        Point::new(
            self.x0 + (i as f64 + 0.5) * self.cell,
            self.y0 + (j as f64 + 0.5) * self.cell,
        )
    }

    /// The start the costs are measured from.
    pub fn start(&self) -> Point {
        self.start
    }

    /// Grid path cost (m) to the cell containing `p`, `None` when unreachable. `O(1)`.
    pub fn cost_at(&self, p: Point) -> Option<f64> {
        self.index(p)
            .map(|k| self.cost[k])
            .filter(|c| c.is_finite())
    }

    /// Whether the cell containing `p` is reachable. `O(1)`.
    pub fn reachable(&self, p: Point) -> bool {
        self.cost_at(p).is_some()
    }

    /// The cheapest reachable cell centre within `radius` of `p` and its cost (grid cost
    /// plus the distance from the centre to `p` is not added: the goal is the centre).
    /// `O((radius/cell)²)`.
    pub fn nearest_reachable(&self, p: Point, radius: f64) -> Option<(Point, f64)> {
        let r = (radius / self.cell).ceil() as i64;
        let i = ((p.x - self.x0) / self.cell).floor() as i64;
        let j = ((p.y - self.y0) / self.cell).floor() as i64;
        let mut best: Option<(f64, usize)> = None;
        for b in (j - r)..=(j + r) {
            for a in (i - r)..=(i + r) {
                if a < 0 || b < 0 || a >= self.nx as i64 || b >= self.ny as i64 {
                    continue;
                }
                let k = b as usize * self.nx + a as usize;
                let c = self.cost[k];
                if !c.is_finite() || (self.centre(k) - p).norm() > radius {
                    continue;
                }
                // Prefer cells close to p, then cheap ones with room around them.
                let short = (self.prefer - self.clear[k]).max(0.0);
                let key = (self.centre(k) - p).norm() * 4.0 + c + 4.0 * short;
                if best.is_none_or(|(bk, _)| key < bk) {
                    best = Some((key, k));
                }
            }
        }
        best.map(|(_, k)| (self.centre(k), self.cost[k]))
    }

    /// The grid path from the start to the cell containing `p` (start, cell centres,
    /// then `p` itself), `None` when unreachable. `O(path length)`.
    pub fn path_to(&self, p: Point) -> Option<Vec<Point>> {
        let mut k = self.index(p)?;
        if !self.cost[k].is_finite() {
            return None;
        }
        let mut rev = vec![p];
        let mut guard = 0usize;
        while self.parent[k] != NONE {
            rev.push(self.centre(k));
            k = self.parent[k] as usize;
            guard += 1;
            if guard > self.cost.len() {
                return None;
            }
        }
        rev.push(self.centre(k));
        rev.push(self.start);
        rev.reverse();
        rev.dedup_by(|a, b| (*a - *b).norm() < 1e-12);
        Some(rev)
    }

    /// Number of reachable cells.
    pub fn reachable_cells(&self) -> usize {
        self.cost.iter().filter(|c| c.is_finite()).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64) -> Point {
        Point::new(x, y)
    }

    /// A wall across x = 5 with a gap of width `gap` centred at y = 3.
    fn wall_with_gap(gap: f64) -> ObstacleSet {
        let mut o = ObstacleSet::new();
        o.add_segment(p(5.0, 0.0), p(5.0, 3.0 - gap / 2.0)).unwrap();
        o.add_segment(p(5.0, 3.0 + gap / 2.0), p(5.0, 6.0)).unwrap();
        o
    }

    #[test]
    fn a_gap_wider_than_the_disc_is_passable_a_narrower_one_is_not() {
        let bounds = [0.0, 0.0, 10.0, 6.0];
        for (gap, passable) in [(1.0, true), (0.5, false)] {
            let o = wall_with_gap(gap);
            let mut g = ClearanceGrid::new(bounds, 0.1, 1.0).unwrap();
            g.rebuild(&o);
            let r = g.reach(p(2.0, 3.0), 0.32, &[], 0.5, 0.5);
            assert_eq!(r.reachable(p(8.0, 3.0)), passable, "gap {gap}");
            if passable {
                let path = r.path_to(p(8.0, 3.0)).unwrap();
                // Every vertex keeps the disc's clearance.
                for q in &path[1..path.len() - 1] {
                    assert!(o.distance(*q) >= 0.32 - 1e-9, "{q:?}");
                }
                assert!(r.cost_at(p(8.0, 3.0)).unwrap() >= 6.0 - 0.2);
                // Through the door's middle: the grid path keeps to y ≈ 3 there.
                let at_door = path
                    .iter()
                    .min_by(|a, b| (a.x - 5.0).abs().total_cmp(&(b.x - 5.0).abs()))
                    .unwrap();
                assert!((at_door.y - 3.0).abs() <= 0.1, "{at_door:?}");
            }
        }
    }

    #[test]
    fn incremental_update_matches_rebuild() {
        let bounds = [0.0, 0.0, 10.0, 6.0];
        let o = wall_with_gap(1.0);
        let mut inc = ClearanceGrid::new(bounds, 0.2, 0.8).unwrap();
        inc.update(&o, &[(p(5.0, 0.0), p(5.0, 6.0))]);
        let mut full = ClearanceGrid::new(bounds, 0.2, 0.8).unwrap();
        full.rebuild(&o);
        assert_eq!(inc.dist, full.dist);
    }

    #[test]
    fn discs_block_and_a_start_near_a_wall_still_joins() {
        let o = wall_with_gap(1.0);
        let mut g = ClearanceGrid::new([0.0, 0.0, 10.0, 6.0], 0.1, 1.0).unwrap();
        g.rebuild(&o);
        // A landmark cylinder in the gap closes it.
        let r = g.reach(p(2.0, 3.0), 0.32, &[([5.0, 3.0], 0.15)], 0.5, 0.5);
        assert!(!r.reachable(p(8.0, 3.0)));
        // A start 0.2 m from the wall (inside the disc's clearance) joins through slack.
        let r = g.reach(p(4.8, 1.0), 0.32, &[], 0.5, 0.5);
        assert!(r.reachable(p(2.0, 1.0)));
        assert!(r.reachable(p(8.0, 3.0)));
        assert!(g.reach(p(4.8, 1.0), 0.32, &[], 0.0, 0.5).reachable_cells() == 0);
    }

    #[test]
    fn bad_parameters_are_errors() {
        assert!(ClearanceGrid::new([0.0, 0.0, 1.0, 1.0], 0.0, 1.0).is_err());
        assert!(ClearanceGrid::new([0.0, 0.0, 1.0, 1.0], 0.1, f64::NAN).is_err());
        assert!(ClearanceGrid::new([0.0, 0.0, 0.0, 1.0], 0.1, 1.0).is_err());
        assert!(ClearanceGrid::new([0.0, 0.0, 1e5, 1e5], 0.01, 1.0).is_err());
    }
}
