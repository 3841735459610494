//! Candidate viewpoints: rings around known landmarks whose triplets still lack views, and
//! points at (and around) the frontiers of the topological feature graph; filtered for
//! validity (robot disc collision-free) and for reachability on the PRM.
//!
//! Cost: O(L·R·A + F·5) generation, then one PRM single-source search and one
//! `cost_to` per candidate (parallel).

use crate::error::{PlannerError, check_count, check_positive, check_range};
use crate::gain::TripletMap;
use crate::geom::{Pose2, dist, wrap_angle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use topo_graph::{ObstacleSet, Point, ValidityChecker, Vector};

/// A frontier (boundary between explored and unexplored space) reported by the host's TFG.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Frontier {
    /// Position of the frontier's centre (m).
    pub position: [f64; 2],
    /// Its extent (m); weights the exploration value.
    pub size: f64,
}

/// Why a candidate was generated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum CandidateKind {
    /// Around a landmark (its id).
    Landmark(u32),
    /// At or near a frontier (its index in the input).
    Frontier(usize),
}

/// A candidate viewpoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// The viewpoint pose (heading faces the landmark or the frontier).
    pub pose: Pose2,
    /// Why it exists.
    pub kind: CandidateKind,
    /// PRM cost from the robot (m); infinite until priced.
    pub path_cost: f64,
}

/// Parameters of the generation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CandidateParams {
    /// Ring radii around landmarks (m).
    pub ring_radii: Vec<f64>,
    /// Viewpoints per ring.
    pub ring_points: usize,
    /// A triplet still lacks views while it has fewer than this many.
    pub views_wanted: usize,
    /// Distance of the four extra points around a frontier (m).
    pub frontier_offset: f64,
    /// Keep candidates at least this far from the robot (m).
    pub min_distance: f64,
}

impl Default for CandidateParams {
    fn default() -> Self {
        CandidateParams {
            ring_radii: vec![1.0, 2.0, 3.0],
            ring_points: 12,
            views_wanted: 4,
            frontier_offset: 0.6,
            min_distance: 0.5,
        }
    }
}

impl CandidateParams {
    /// Check every field's range: `ring_radii` non-empty (at most 64 rings), each finite
    /// and > 0; `ring_points` in 1..=1000; `views_wanted` ≥ 1; `frontier_offset` and
    /// `min_distance` finite and ≥ 0. O(R) for R rings.
    ///
    /// # Errors
    /// [`PlannerError::InvalidParam`] / [`PlannerError::NonFinite`] naming the first bad field.
    pub fn validate(&self) -> Result<(), PlannerError> {
        let n = self.ring_radii.len();
        if !(1..=64).contains(&n) {
            return Err(PlannerError::invalid(
                "ring_radii",
                format!("{n} rings; need 1 to 64 ring radii"),
            ));
        }
        for (i, &r) in self.ring_radii.iter().enumerate() {
            let field = format!("ring_radii[{i}]");
            check_positive(&field, r)?;
        }
        check_count("ring_points", self.ring_points, 1, 1000)?;
        check_count("views_wanted", self.views_wanted, 1, usize::MAX)?;
        check_range("frontier_offset", self.frontier_offset, 0.0, f64::INFINITY)?;
        check_range("min_distance", self.min_distance, 0.0, f64::INFINITY)
    }
}

/// Landmarks with a triplet that still lacks views (or in no triplet yet), ascending.
pub fn landmarks_wanting_views(ids: &[u32], map: &TripletMap, views_wanted: usize) -> Vec<u32> {
    // One pass over the records: which landmarks have a record, and which have one with
    // fewer views than wanted.
    let mut any: BTreeSet<u32> = BTreeSet::new();
    let mut lacking: BTreeSet<u32> = BTreeSet::new();
    for (k, r) in &map.records {
        any.extend(k.iter().copied());
        if r.views.len() < views_wanted {
            lacking.extend(k.iter().copied());
        }
    }
    ids.iter()
        .copied()
        .filter(|id| !any.contains(id) || lacking.contains(id))
        .collect()
}

/// Generate candidates (unpriced), valid for `checker` and inside `bounds`
/// ([xmin, ymin, xmax, ymax]). Deterministic order.
pub fn generate(
    robot: Pose2,
    landmarks: &[(u32, [f64; 2])],
    map: &TripletMap,
    frontiers: &[Frontier],
    checker: &(dyn ValidityChecker + Sync),
    bounds: [f64; 4],
    params: &CandidateParams,
) -> Vec<Candidate> {
    let ids: Vec<u32> = landmarks.iter().map(|l| l.0).collect();
    let wanting = landmarks_wanting_views(&ids, map, params.views_wanted);
    let mut out = Vec::new();
    let inside =
        |p: [f64; 2]| p[0] > bounds[0] && p[0] < bounds[2] && p[1] > bounds[1] && p[1] < bounds[3];
    let mut push = |p: [f64; 2], face: [f64; 2], kind: CandidateKind| {
        if !inside(p) || dist(p, robot.xy()) < params.min_distance {
            return;
        }
        if !checker.is_valid(Point::new(p[0], p[1])) {
            return;
        }
        let heading = (face[1] - p[1]).atan2(face[0] - p[0]);
        out.push(Candidate {
            pose: Pose2::new(p[0], p[1], wrap_angle(heading)),
            kind,
            path_cost: f64::INFINITY,
        });
    };
    for &(id, l) in landmarks {
        if !wanting.contains(&id) {
            continue;
        }
        for &r in &params.ring_radii {
            for k in 0..params.ring_points {
                let a = std::f64::consts::TAU * (k as f64 + 0.5 * (r > 2.0) as u8 as f64)
                    / params.ring_points as f64;
                push(
                    [l[0] + r * a.cos(), l[1] + r * a.sin()],
                    l,
                    CandidateKind::Landmark(id),
                );
            }
        }
    }
    for (i, f) in frontiers.iter().enumerate() {
        // Face away from the robot, into the unexplored side.
        let away = [2.0 * f.position[0] - robot.x, 2.0 * f.position[1] - robot.y];
        push(f.position, away, CandidateKind::Frontier(i));
        for k in 0..4 {
            let a = std::f64::consts::FRAC_PI_2 * k as f64;
            let p = [
                f.position[0] + params.frontier_offset * a.cos(),
                f.position[1] + params.frontier_offset * a.sin(),
            ];
            push(p, away, CandidateKind::Frontier(i));
        }
    }
    out
}

/// Price candidates with one PRM cost map (from `robot`): the reachable ones, in input
/// order, with their path cost set (the input is left as it is, so it can be priced again
/// on a grown roadmap).
pub fn price(
    candidates: &[Candidate],
    map: &topo_graph::prm::CostMap,
    checker: &(dyn ValidityChecker + Sync),
) -> Vec<Candidate> {
    candidates
        .par_iter()
        .filter_map(|c| {
            let cost = map.cost_to(checker, Point::new(c.pose.x, c.pose.y))?;
            Some(Candidate {
                path_cost: cost,
                ..*c
            })
        })
        .collect()
}

/// Landmarks visible from `pose`: within `max_range`, inside the field of view, with an
/// unobstructed line of sight in `obstacles` (the ray may stop `clearance` short of the
/// landmark centre, its own cylinder). Ascending ids.
pub fn visible_landmarks(
    pose: Pose2,
    landmarks: &[(u32, [f64; 2])],
    obstacles: &ObstacleSet,
    max_range: f64,
    fov: f64,
    clearance: f64,
) -> Vec<u32> {
    let mut out = Vec::new();
    for &(id, l) in landmarks {
        let d = dist(pose.xy(), l);
        if d > max_range || d < 1e-6 {
            continue;
        }
        let b = wrap_angle((l[1] - pose.y).atan2(l[0] - pose.x) - pose.theta);
        if b.abs() > fov / 2.0 + 1e-12 {
            continue;
        }
        let reach = d - clearance;
        if reach > 0.0 {
            let dir = Vector::new(l[0] - pose.x, l[1] - pose.y);
            if obstacles
                .ray_cast(Point::new(pose.x, pose.y), dir, reach)
                .is_some()
            {
                continue;
            }
        }
        out.push(id);
    }
    out.sort_unstable();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field_of(p: &CandidateParams) -> String {
        match p.validate() {
            Err(PlannerError::InvalidParam { field, .. })
            | Err(PlannerError::NonFinite { field }) => field,
            other => panic!("expected a parameter error, got {other:?}"),
        }
    }

    #[test]
    fn validate_accepts_defaults_and_names_bad_fields() {
        assert!(CandidateParams::default().validate().is_ok());
        let d = CandidateParams::default;
        let cases: Vec<(CandidateParams, &str)> = vec![
            (
                CandidateParams {
                    ring_radii: vec![],
                    ..d()
                },
                "ring_radii",
            ),
            (
                CandidateParams {
                    ring_radii: vec![1.0; 65],
                    ..d()
                },
                "ring_radii",
            ),
            (
                CandidateParams {
                    ring_radii: vec![1.0, -2.0],
                    ..d()
                },
                "ring_radii[1]",
            ),
            (
                CandidateParams {
                    ring_radii: vec![0.0],
                    ..d()
                },
                "ring_radii[0]",
            ),
            (
                CandidateParams {
                    ring_radii: vec![f64::NAN],
                    ..d()
                },
                "ring_radii[0]",
            ),
            (
                CandidateParams {
                    ring_points: 0,
                    ..d()
                },
                "ring_points",
            ),
            (
                CandidateParams {
                    ring_points: 1_000_000,
                    ..d()
                },
                "ring_points",
            ),
            (
                CandidateParams {
                    views_wanted: 0,
                    ..d()
                },
                "views_wanted",
            ),
            (
                CandidateParams {
                    frontier_offset: -0.1,
                    ..d()
                },
                "frontier_offset",
            ),
            (
                CandidateParams {
                    min_distance: f64::INFINITY,
                    ..d()
                },
                "min_distance",
            ),
        ];
        for (p, want) in cases {
            assert_eq!(field_of(&p), want, "{p:?}");
        }
    }
}
