//! A coarse coverage grid of what the range scanner has swept, for the frontier and
//! random baselines (explore_lite-style frontiers) and for reporting explored area.
//!
//! Cells are `Unknown`, `Free` (a beam passed through) or `Occupied` (a beam ended
//! there). Each beam is traced from the robot's estimated position in steps of half a
//! cell up to its return (or the maximum range): `O(range / cell)` per beam.
//! A **frontier cell** is a free cell with an unknown 4-neighbour; frontier cells are
//! grouped into 8-connected clusters (`O(cells)`).

use serde::{Deserialize, Serialize};

use crate::scan::RangeScan;

/// What is known about a cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Cell {
    /// Never swept.
    Unknown,
    /// A beam passed through it.
    Free,
    /// A beam ended in it.
    Occupied,
}

/// A frontier cluster: its cells' centres and their mean.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frontier {
    /// Mean of the cell centres.
    pub centroid: [f64; 2],
    /// Cell centres.
    pub cells: Vec<[f64; 2]>,
}

/// The coverage grid (see the module documentation).
#[derive(Debug, Clone)]
pub struct CoverageGrid {
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Cell>,
}

impl CoverageGrid {
    /// A grid of `cell`-sized squares over `[xmin, ymin, xmax, ymax]`, all unknown.
    pub fn new(bounds: [f64; 4], cell: f64) -> CoverageGrid {
        let cell = if cell.is_finite() && cell > 0.0 {
            cell
        } else {
            0.2
        };
        let nx = (((bounds[2] - bounds[0]) / cell).ceil() as usize).max(1);
        let ny = (((bounds[3] - bounds[1]) / cell).ceil() as usize).max(1);
        CoverageGrid {
            x0: bounds[0],
            y0: bounds[1],
            cell,
            nx,
            ny,
            cells: vec![Cell::Unknown; nx * ny],
        }
    }

    fn index(&self, x: f64, y: f64) -> Option<usize> {
        let i = ((x - self.x0) / self.cell).floor();
        let j = ((y - self.y0) / self.cell).floor();
        if i < 0.0 || j < 0.0 || i >= self.nx as f64 || j >= self.ny as f64 {
            return None;
        }
        Some(j as usize * self.nx + i as usize)
    }

    fn centre(&self, k: usize) -> [f64; 2] {
        let (i, j) = (k % self.nx, k / self.nx);
        [
            self.x0 + (i as f64 + 0.5) * self.cell,
            self.y0 + (j as f64 + 0.5) * self.cell,
        ]
    }

    /// The state of the cell containing `(x, y)` (`Unknown` outside the grid).
    pub fn at(&self, x: f64, y: f64) -> Cell {
        self.index(x, y).map_or(Cell::Unknown, |k| self.cells[k])
    }

    /// Integrate a scan taken at the estimated pose `[x, y, θ]`.
    pub fn integrate(&mut self, pose: [f64; 3], scan: &RangeScan) {
        let step = self.cell * 0.5;
        for (a, r) in scan.angles.iter().zip(&scan.ranges) {
            let th = pose[2] + a;
            let (c, s) = (th.cos(), th.sin());
            let free_to = r.unwrap_or(scan.max_range);
            let mut d = 0.0;
            while d < free_to - step {
                if let Some(k) = self.index(pose[0] + d * c, pose[1] + d * s)
                    && self.cells[k] == Cell::Unknown
                {
                    self.cells[k] = Cell::Free;
                }
                d += step;
            }
            if let Some(r) = r
                && let Some(k) = self.index(pose[0] + r * c, pose[1] + r * s)
            {
                self.cells[k] = Cell::Occupied;
            }
        }
    }

    /// Fraction of cells that are not unknown.
    pub fn explored_fraction(&self) -> f64 {
        self.cells.iter().filter(|c| **c != Cell::Unknown).count() as f64 / self.cells.len() as f64
    }

    /// Frontier clusters with at least `min_cells` cells, largest first (ties by
    /// position). `O(cells)`.
    pub fn frontiers(&self, min_cells: usize) -> Vec<Frontier> {
        let (nx, ny) = (self.nx, self.ny);
        let is_frontier = |k: usize| {
            if self.cells[k] != Cell::Free {
                return false;
            }
            let (i, j) = (k % nx, k / nx);
            (i > 0 && self.cells[k - 1] == Cell::Unknown)
                || (i + 1 < nx && self.cells[k + 1] == Cell::Unknown)
                || (j > 0 && self.cells[k - nx] == Cell::Unknown)
                || (j + 1 < ny && self.cells[k + nx] == Cell::Unknown)
        };
        let mut seen = vec![false; self.cells.len()];
        let mut out = Vec::new();
        for k0 in 0..self.cells.len() {
            if seen[k0] || !is_frontier(k0) {
                continue;
            }
            let mut stack = vec![k0];
            seen[k0] = true;
            let mut cells = Vec::new();
            while let Some(k) = stack.pop() {
                cells.push(self.centre(k));
                let (i, j) = ((k % nx) as isize, (k / nx) as isize);
                for di in -1..=1 {
                    for dj in -1..=1 {
                        let (a, b) = (i + di, j + dj);
                        if a < 0 || b < 0 || a >= nx as isize || b >= ny as isize {
                            continue;
                        }
                        let q = b as usize * nx + a as usize;
                        if !seen[q] && is_frontier(q) {
                            seen[q] = true;
                            stack.push(q);
                        }
                    }
                }
            }
            if cells.len() >= min_cells {
                let n = cells.len() as f64;
                let cx = cells.iter().map(|c| c[0]).sum::<f64>() / n;
                let cy = cells.iter().map(|c| c[1]).sum::<f64>() / n;
                out.push(Frontier {
                    centroid: [cx, cy],
                    cells,
                });
            }
        }
        out.sort_by(|a, b| {
            b.cells
                .len()
                .cmp(&a.cells.len())
                .then(a.centroid[0].total_cmp(&b.centroid[0]))
                .then(a.centroid[1].total_cmp(&b.centroid[1]))
        });
        out
    }

    /// Centres of all free cells (for sampling random viewpoints). `O(cells)`.
    pub fn free_cells(&self) -> Vec<[f64; 2]> {
        (0..self.cells.len())
            .filter(|&k| self.cells[k] == Cell::Free)
            .map(|k| self.centre(k))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_beam_marks_free_and_occupied() {
        let mut g = CoverageGrid::new([0.0, 0.0, 4.0, 4.0], 0.2);
        let scan = RangeScan {
            angles: vec![0.0],
            ranges: vec![Some(2.0)],
            max_range: 6.0,
        };
        g.integrate([1.0, 1.0, 0.0], &scan);
        assert_eq!(g.at(1.5, 1.05), Cell::Free);
        assert_eq!(g.at(3.01, 1.05), Cell::Occupied);
        assert_eq!(g.at(3.5, 1.05), Cell::Unknown);
        let f = g.frontiers(1);
        assert!(!f.is_empty());
    }
}
