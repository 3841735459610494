//! The nearest-neighbour index of the roadmap: a uniform bucket grid over the sampling
//! rectangle, with cells about two expected samples wide. A `k`-nearest query scans rings
//! of cells outwards until the `k`-th distance is within the scanned ring (`O(k)`
//! expected); a radius query scans the cells of the query box.

use std::cmp::Ordering;

use crate::collision::Point;

/// Uniform bucket grid over the sampling rectangle for neighbour queries.
#[derive(Debug, Clone)]
pub(super) struct Grid {
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
}

impl Grid {
    /// An empty grid over `region` for about `expected` points.
    pub(super) fn new(region: [f64; 4], expected: usize) -> Self {
        let [x0, y0, x1, y1] = region;
        let area = (x1 - x0) * (y1 - y0);
        let cell = (area / (expected.max(1) as f64 / 2.0)).sqrt().max(1e-6);
        let nx = (((x1 - x0) / cell).ceil() as usize).clamp(1, 4096);
        let ny = (((y1 - y0) / cell).ceil() as usize).clamp(1, 4096);
        Grid {
            x0,
            y0,
            x1,
            y1,
            cell,
            nx,
            ny,
            cells: vec![Vec::new(); nx * ny],
        }
    }

    /// The rectangle `[x0, y0, x1, y1]` the grid covers.
    pub(super) fn region(&self) -> [f64; 4] {
        [self.x0, self.y0, self.x1, self.y1]
    }

    pub(super) fn coords(&self, p: Point) -> (usize, usize) {
        let cx = ((p.x - self.x0) / self.cell).floor();
        let cy = ((p.y - self.y0) / self.cell).floor();
        (
            (cx.max(0.0) as usize).min(self.nx - 1),
            (cy.max(0.0) as usize).min(self.ny - 1),
        )
    }

    pub(super) fn inside(&self, p: Point) -> bool {
        p.x >= self.x0 && p.x <= self.x1 && p.y >= self.y0 && p.y <= self.y1
    }

    pub(super) fn insert(&mut self, id: u32, p: Point) {
        let (cx, cy) = self.coords(p);
        self.cells[cy * self.nx + cx].push(id);
    }

    pub(super) fn remove(&mut self, id: u32, p: Point) {
        let (cx, cy) = self.coords(p);
        self.cells[cy * self.nx + cx].retain(|&i| i != id);
    }

    pub(super) fn all(&self) -> impl Iterator<Item = u32> + '_ {
        self.cells.iter().flatten().copied()
    }

    /// The `k` nearest ids to `p` (excluding `skip`), nearest first; ties by id. An id
    /// whose squared distance clearly exceeds the k-th's (beyond rounding) is passed over
    /// without its square root or insertion; the others are ranked by the distance as
    /// before, so the result is the same.
    pub(super) fn knn(
        &self,
        p: Point,
        k: usize,
        pos: &impl Fn(u32) -> Point,
        skip: Option<u32>,
    ) -> Vec<(f64, u32)> {
        let mut best: Vec<(f64, u32)> = Vec::with_capacity(k + 1);
        // The k-th distance squared, widened by a margin far above the rounding of a
        // square and a square root (so a pass-over is never a tie or a nearer point).
        let mut bound = f64::INFINITY;
        let mut consider = |id: u32, best: &mut Vec<(f64, u32)>| {
            if Some(id) == skip {
                return;
            }
            let d2 = (pos(id) - p).norm_squared();
            if d2 > bound {
                return;
            }
            let d = d2.sqrt();
            if best.len() == k && cmp_pair(&(d, id), &best[k - 1]) != Ordering::Less {
                return;
            }
            let at = best.partition_point(|e| cmp_pair(e, &(d, id)) == Ordering::Less);
            best.insert(at, (d, id));
            best.truncate(k);
            if best.len() == k {
                let kd = best[k - 1].0;
                bound = kd * kd * (1.0 + 1e-9);
            }
        };
        if k == 0 {
            return best;
        }
        if !self.inside(p) {
            for id in self.all() {
                consider(id, &mut best);
            }
            return best;
        }
        let (cx, cy) = self.coords(p);
        let max_ring = self.nx.max(self.ny);
        for ring in 0..=max_ring {
            let r = ring as isize;
            let (cx, cy) = (cx as isize, cy as isize);
            for dy in -r..=r {
                for dx in -r..=r {
                    if dx.abs().max(dy.abs()) != r {
                        continue;
                    }
                    let (x, y) = (cx + dx, cy + dy);
                    if x < 0 || y < 0 || x >= self.nx as isize || y >= self.ny as isize {
                        continue;
                    }
                    for &id in &self.cells[y as usize * self.nx + x as usize] {
                        consider(id, &mut best);
                    }
                }
            }
            // Every id in a cell beyond this ring is at least `ring · cell` away: stop when
            // the k-th is nearer (strictly, so that a tie there is still broken by id).
            if best.len() == k && best[k - 1].0 < ring as f64 * self.cell {
                break;
            }
        }
        best
    }

    /// Ids within `radius` of `p` (excluding `skip`), nearest first.
    pub(super) fn within(
        &self,
        p: Point,
        radius: f64,
        pos: &impl Fn(u32) -> Point,
        skip: Option<u32>,
    ) -> Vec<(f64, u32)> {
        let (ax, ay) = self.coords(Point::new(p.x - radius, p.y - radius));
        let (bx, by) = self.coords(Point::new(p.x + radius, p.y + radius));
        let mut out = Vec::new();
        for y in ay..=by {
            for x in ax..=bx {
                for &id in &self.cells[y * self.nx + x] {
                    if Some(id) == skip {
                        continue;
                    }
                    let d = (pos(id) - p).norm();
                    if d <= radius {
                        out.push((d, id));
                    }
                }
            }
        }
        out.sort_by(cmp_pair);
        out
    }
}

pub(super) fn cmp_pair(a: &(f64, u32), b: &(f64, u32)) -> Ordering {
    a.0.total_cmp(&b.0).then(a.1.cmp(&b.1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::ChaCha8Rng;
    use rand::{RngExt, SeedableRng};

    /// The k nearest by sorting every id (the reference).
    fn brute(pts: &[Point], p: Point, k: usize, skip: Option<u32>) -> Vec<(f64, u32)> {
        let mut all: Vec<(f64, u32)> = (0..pts.len() as u32)
            .filter(|&i| Some(i) != skip)
            .map(|i| ((pts[i as usize] - p).norm(), i))
            .collect();
        all.sort_by(cmp_pair);
        all.truncate(k);
        all
    }

    #[test]
    fn knn_equals_the_sorted_reference_with_ties_and_outside_queries() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for round in 0..40 {
            let n = rng.random_range(1..300usize);
            let mut g = Grid::new([0.0, 0.0, 10.0, 6.0], n);
            // Half the rounds on a coarse lattice, so that many distances tie.
            let pts: Vec<Point> = (0..n)
                .map(|_| {
                    if round % 2 == 0 {
                        Point::new(
                            rng.random_range(0..=20) as f64 * 0.5,
                            rng.random_range(0..=12) as f64 * 0.5,
                        )
                    } else {
                        Point::new(rng.random_range(0.0..10.0), rng.random_range(0.0..6.0))
                    }
                })
                .collect();
            for (i, q) in pts.iter().enumerate() {
                g.insert(i as u32, *q);
            }
            let pos = |i: u32| pts[i as usize];
            for _ in 0..30 {
                let p = if rng.random_range(0..4) == 0 {
                    Point::new(rng.random_range(-5.0..15.0), rng.random_range(-5.0..11.0))
                } else if round % 2 == 0 {
                    Point::new(
                        rng.random_range(0..=20) as f64 * 0.5,
                        rng.random_range(0..=12) as f64 * 0.5,
                    )
                } else {
                    Point::new(rng.random_range(0.0..10.0), rng.random_range(0.0..6.0))
                };
                let k = rng.random_range(0..20usize);
                let skip = (rng.random_range(0..3) == 0).then(|| rng.random_range(0..n as u32));
                assert_eq!(g.knn(p, k, &pos, skip), brute(&pts, p, k, skip));
            }
        }
    }
}
