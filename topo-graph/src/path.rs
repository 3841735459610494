//! Polyline paths returned by the planners.

use serde::{Deserialize, Serialize};

use crate::collision::{Point, ValidityChecker};

/// A polyline path of the robot's centre, from its first point to its last.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Path {
    /// Waypoints; the first is the start, the last the goal.
    pub points: Vec<Point>,
    /// Euclidean length (sum of segment lengths), metres.
    pub length: f64,
}

impl Path {
    /// A path through `points` with its length computed. `O(n)`.
    pub fn from_points(points: Vec<Point>) -> Self {
        let length = polyline_length(&points);
        Path { points, length }
    }

    /// Does every segment pass the checker's exact motion test (and every waypoint its
    /// state test)? `O(n)` motion checks.
    pub fn is_valid<C: ValidityChecker + ?Sized>(&self, checker: &C) -> bool {
        self.points.iter().all(|p| checker.is_valid(*p))
            && self
                .points
                .windows(2)
                .all(|w| checker.motion_valid(w[0], w[1]))
    }

    /// Number of waypoints.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when the path has no waypoints.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// Sum of segment lengths of a polyline. `O(n)`.
pub fn polyline_length(points: &[Point]) -> f64 {
    points.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// Entry of a min-heap keyed by cost (ties broken by the lower node index), for the
/// Dijkstra / A* searches of the PRM and the visibility graph: `BinaryHeap` is a max-heap,
/// so the order is reversed.
#[derive(PartialEq)]
pub(crate) struct Item(pub(crate) f64, pub(crate) u32);
impl Eq for Item {}
impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Item {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}
