//! The `nbv` policy: the planner's next-best-view decision (`planner::nbv::decide`) inside
//! the exploration loop.
//!
//! Each decision it brings the planner's triplet bookkeeping up to date — the view
//! positions of every keyframe since the last decision (`TripletMap::record_view`) and the
//! present ISC of every triplet of the explorer's qualitative map — hands it the known
//! obstacles, the coverage grid's frontier clusters (centre = the cluster's free cell
//! nearest its centroid that the disc can occupy, size = cells × cell size) and the
//! shared roadmap, and returns the planner's goal and path. It stops when the planner has
//! no reachable candidate, or when the best candidate's total expected gain is below
//! `min_gain`.

use planner::candidates::Frontier as PlannerFrontier;
use planner::gain::TripletMap;
use planner::nbv::{NbvParams, PlanContext, decide};
use topo_graph::collision::{Point, ValidityChecker};

use crate::error::EvalError;
use crate::explore::{Decision, DecisionContext, ExploreParams, Policy};

/// Next-best view by expected ISC gain (wraps `planner::nbv::decide`).
#[derive(Debug, Clone)]
pub struct NbvPolicy {
    /// Planner parameters (the robot radius is set per decision from the loop's checker).
    pub params: NbvParams,
    /// Stop when the best candidate's expected gain is below this.
    pub min_gain: f64,
    map: TripletMap,
    keyframes_seen: usize,
    cell: f64,
    frontier_min_cells: usize,
    stop: String,
}

impl NbvPolicy {
    /// A policy with the loop's parameters.
    pub fn new(params: &ExploreParams) -> Result<NbvPolicy, EvalError> {
        Ok(NbvPolicy {
            params: params.nbv.clone(),
            min_gain: params.nbv_min_gain,
            map: TripletMap::new(params.qualmap.min_baseline),
            keyframes_seen: 0,
            cell: params.coverage_cell,
            frontier_min_cells: params.frontier_min_cells,
            stop: String::new(),
        })
    }
}

impl Policy for NbvPolicy {
    fn name(&self) -> &str {
        "nbv"
    }

    fn decide(&mut self, ctx: DecisionContext<'_>) -> Result<Option<Decision>, EvalError> {
        let up = |e: planner::PlannerError| EvalError::Upstream(e.to_string());
        let keys = ctx.qualmap.keyframes();
        for (pose, seen) in &keys[self.keyframes_seen.min(keys.len())..] {
            self.map.record_view([pose[0], pose[1]], seen);
        }
        self.keyframes_seen = keys.len();
        for (id, d) in ctx.qualmap.observed() {
            self.map.set_isc(*id, d.isc()).map_err(up)?;
        }
        for (id, d) in ctx.qualmap.composed() {
            self.map.set_isc(*id, d.isc()).map_err(up)?;
        }
        let frontiers: Vec<PlannerFrontier> = ctx
            .coverage
            .frontiers(self.frontier_min_cells.max(1))
            .into_iter()
            .filter_map(|f| {
                let mut cells = f.cells.clone();
                cells.sort_by(|a, b| {
                    let da = (a[0] - f.centroid[0]).powi(2) + (a[1] - f.centroid[1]).powi(2);
                    let db = (b[0] - f.centroid[0]).powi(2) + (b[1] - f.centroid[1]).powi(2);
                    da.total_cmp(&db)
                });
                cells
                    .into_iter()
                    .find(|c| !ctx.near_failed(*c) && ctx.checker.is_valid(Point::new(c[0], c[1])))
                    .map(|c| PlannerFrontier {
                        position: c,
                        size: f.cells.len() as f64 * self.cell,
                    })
            })
            .collect();
        let mut params = self.params.clone();
        params.robot_radius = ctx.checker.radius();
        // Every scored candidate: when the best-scoring ones (often close by) carry no
        // gain, the pick below falls through to the best-scoring one that does.
        params.report_top = usize::MAX;
        let pc = PlanContext {
            belief: ctx.belief,
            map: &self.map,
            obstacles: ctx.obstacles,
            frontiers: &frontiers,
            bounds: ctx.bounds,
        };
        let d = match decide(&pc, ctx.prm, &params) {
            Ok(d) => d,
            Err(e @ planner::PlannerError::NothingToExplore) => {
                self.stop = format!("exploration complete ({e})");
                return Ok(None);
            }
            Err(planner::PlannerError::NoCandidate(m)) => {
                self.stop = format!("no reachable candidate ({m})");
                return Ok(None);
            }
            Err(e) => return Err(up(e)),
        };
        // The best-ranked candidate with enough expected gain that did not fail before
        // (the planner does not know about failures).
        let pick = d.ranked.iter().enumerate().find(|(_, c)| {
            c.gain.total() >= self.min_gain && !ctx.near_failed([c.pose.x, c.pose.y])
        });
        let Some((i, c)) = pick else {
            let best = d.ranked.iter().map(|c| c.gain.total()).fold(0.0, f64::max);
            self.stop = if best >= self.min_gain {
                format!(
                    "every candidate with expected gain above {} lies near a goal that failed before",
                    self.min_gain
                )
            } else {
                format!(
                    "no reachable candidate with expected gain above {} (best {best:.4})",
                    self.min_gain
                )
            };
            return Ok(None);
        };
        let goal = [c.pose.x, c.pose.y];
        if i == 0 {
            return Ok(Some(Decision {
                goal,
                path: d.path,
                score: c.score,
            }));
        }
        let start = ctx.pose.xy();
        let checker = ctx.checker;
        let path = ctx
            .prm
            .cost_map(checker, Point::new(start[0], start[1]))
            .ok()
            .and_then(|m| m.path_to(checker, Point::new(goal[0], goal[1])));
        match path {
            Some(p) => Ok(Some(Decision {
                goal,
                path: p.points.iter().map(|q| [q.x, q.y]).collect(),
                score: c.score,
            })),
            None => {
                self.stop = "no path to the chosen candidate".into();
                Ok(None)
            }
        }
    }

    fn stop_reason(&self) -> String {
        self.stop.clone()
    }
}
