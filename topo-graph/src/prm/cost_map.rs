//! Single-source roadmap costs: a goal is priced by its best visible nearby roadmap node.

use crate::collision::{Point, ValidityChecker};
use crate::path::Path;

use super::PrmParams;
use super::grid::{Grid, cmp_pair};
use super::shortcut::smooth_path;

/// Single-source shortest roadmap distances from one start; see [`Prm::cost_map`](super::Prm::cost_map).
/// Owns a copy of the node positions, so it stays usable while the roadmap changes.
#[derive(Debug, Clone)]
pub struct CostMap {
    pub(super) start: Point,
    pub(super) positions: Vec<Point>,
    pub(super) dist: Vec<f64>,
    pub(super) pred: Vec<u32>,
    /// The reachable nodes (finite `dist`) by grid cell.
    pub(super) grid: Grid,
    pub(super) params: PrmParams,
}

impl CostMap {
    /// The start the map was computed from.
    pub fn start(&self) -> Point {
        self.start
    }

    /// Best joined node for `goal`: among its `join_candidates` nearest reachable nodes
    /// (ties by index), the visible one minimising `dist + |goal − node|`. `O(k)` expected
    /// for the grid query plus the checks.
    fn best_join<C: ValidityChecker + ?Sized>(
        &self,
        checker: &C,
        goal: Point,
    ) -> Option<(f64, u32)> {
        let k = self.params.join_candidates;
        let pos = |i: u32| self.positions[i as usize];
        let near = self.grid.knn(goal, k, &pos, None);
        if near.is_empty() {
            return None;
        }
        let mut scored: Vec<(f64, u32)> = near
            .into_iter()
            .map(|(d, i)| (self.dist[i as usize] + d, i))
            .collect();
        scored.sort_by(cmp_pair);
        scored
            .into_iter()
            .find(|&(_, i)| checker.motion_valid(self.positions[i as usize], goal))
    }

    /// Roadmap cost from the start to `goal` (straight line if visible); `None` if the goal
    /// is in collision or cannot be reached.
    pub fn cost_to<C: ValidityChecker + ?Sized>(&self, checker: &C, goal: Point) -> Option<f64> {
        if !(goal.x.is_finite() && goal.y.is_finite() && checker.is_valid(goal)) {
            return None;
        }
        if checker.motion_valid(self.start, goal) {
            return Some((goal - self.start).norm());
        }
        self.best_join(checker, goal).map(|(c, _)| c)
    }

    /// The shortened path from the start to `goal`, or `None` as for [`CostMap::cost_to`].
    pub fn path_to<C: ValidityChecker + ?Sized>(&self, checker: &C, goal: Point) -> Option<Path> {
        if !(goal.x.is_finite() && goal.y.is_finite() && checker.is_valid(goal)) {
            return None;
        }
        if checker.motion_valid(self.start, goal) {
            return Some(Path::from_points(vec![self.start, goal]));
        }
        let (_, mut cur) = self.best_join(checker, goal)?;
        let mut pts = vec![goal];
        while cur != u32::MAX {
            pts.push(self.positions[cur as usize]);
            cur = self.pred[cur as usize];
        }
        pts.push(self.start);
        pts.reverse();
        Some(Path::from_points(smooth_path(pts, checker, &self.params)))
    }
}
