//! Exploration policies: what the core asks at every decision, and the three it ships.
//!
//! A [`Policy`] sees a [`DecisionContext`] (the robot's own estimates only: belief,
//! qualitative map, coverage grid, known obstacles, roadmap and clearance-grid
//! reachability, goal memory) and returns a [`Outcome`]: a goal with its path, or a
//! typed [`StopReason`]. Hosts may implement their own policy; the core treats every
//! policy alike (budgets, recovery, goal memory, driving).
//!
//! - [`FrontierPolicy`] (explore_lite style): the nearest reachable frontier.
//! - [`NbvPolicy`]: the planner's next-best view by expected ISC gain
//!   ([`crate::nbv::decide`]); when no candidate carries gain above its threshold it
//!   explores the nearest reachable frontier, so it never stops while a reachable
//!   frontier remains.
//! - [`RandomPolicy`]: a random reachable free cell.
//!
//! **Frontier goals** ([`DecisionContext::frontier_goals`]). Every frontier cluster of the
//! coverage grid (free cells next to unknown ones, at least `frontier_min_cells`) offers
//! up to 32 of its cells; each is moved to the nearest cell within `frontier_search` that
//! the clearance grid reaches with the planning disc (so detection and reachability agree
//! with the robot's real clearance); the cheapest such cell by grid path cost is the
//! cluster's goal. Cells near a place where a goal failed are avoided while other
//! frontiers remain, and skipped for good once the place is blacklisted.
//! `O(F · 32 · (s/cell)²)`.

use std::cell::LazyCell;
use std::ops::Deref;

use rand::RngExt;
use rand::rngs::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use topo_graph::coverage::CoverageGrid;
use topo_graph::cspace::Reach;
use topo_graph::prm::{Prm, smooth_path};
use topo_graph::{DiscChecker, ObstacleSet, Point, ValidityChecker};

use crate::belief::Belief;
use crate::candidates::Frontier as PlannerFrontier;
use crate::error::PlannerError;
use crate::gain::TripletMap;
use crate::geom::Pose2;
use crate::nbv::{NbvParams, PlanContext, Prepared, decide, prepare, score};
use qmap::qualmap::QualMap;

use super::{ExplorerParams, GoalMemory, RobotModel, SensorModel, StopReason};

/// Why a goal was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum GoalKind {
    /// A viewpoint scored by expected information gain.
    Viewpoint,
    /// A frontier of the coverage grid.
    Frontier,
    /// A random reachable cell.
    Random,
}

/// A goal and the path to it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Goal position.
    pub goal: [f64; 2],
    /// Path from the robot to the goal (first point = robot position estimate).
    pub path: Vec<[f64; 2]>,
    /// The policy's score of the goal (policy-specific units).
    pub score: f64,
    /// Why it was chosen.
    pub kind: GoalKind,
}

/// What a policy answers.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Outcome {
    /// Go there.
    Goal(Plan),
    /// Stop, for this reason.
    Stop(StopReason),
}

/// A reachable frontier goal (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrontierGoal {
    /// The goal cell's centre.
    pub goal: [f64; 2],
    /// Grid path cost from the robot (m).
    pub cost: f64,
    /// Cluster size (cells).
    pub cells: usize,
}

/// The frontier goals of one decision.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrontierGoals {
    /// Reachable, not blacklisted, cheapest first.
    pub goals: Vec<FrontierGoal>,
    /// Clusters that are reachable only at blacklisted (failed) places.
    pub blacklisted: usize,
}

/// What a policy sees at a decision: only the robot's own estimates.
pub struct DecisionContext<'a> {
    /// Pose estimate.
    pub pose: Pose2,
    /// The EKF belief.
    pub belief: &'a Belief,
    /// The qualitative map (propagated for this decision).
    pub qualmap: &'a QualMap,
    /// Coverage grid of the scans.
    pub coverage: &'a CoverageGrid,
    /// Known obstacles (surfaces and estimated landmark cylinders).
    pub obstacles: &'a ObstacleSet,
    /// Validity checker of the planning disc among `obstacles`.
    pub checker: &'a DiscChecker<'a>,
    /// The persistent roadmap.
    pub prm: &'a mut Prm,
    /// Clearance-grid costs from the robot for the robot's own disc plus a margin
    /// ([`ExplorerParams::reach_radius`]); the core computes it on first use (a
    /// [`LazyReach`]).
    pub reach: &'a (dyn Deref<Target = Reach> + 'a),
    /// Failed and reached goals.
    pub memory: &'a GoalMemory,
    /// The robot.
    pub robot: RobotModel,
    /// The sensor.
    pub sensor: SensorModel,
    /// The map frame's extent `[xmin, ymin, xmax, ymax]`.
    pub bounds: [f64; 4],
    /// The policy's random stream.
    pub rng: &'a mut ChaCha8Rng,
    /// The core's parameters.
    pub params: &'a ExplorerParams,
}

/// What a policy may read before the qualitative map is propagated for a decision
/// ([`Policy::prepare`]): a [`DecisionContext`] without the map, the reachability and the
/// random stream, with the keyframes (pose and landmarks seen) instead.
pub struct PrepareContext<'a> {
    /// Pose estimate.
    pub pose: Pose2,
    /// The EKF belief.
    pub belief: &'a Belief,
    /// Every keyframe so far, as [`QualMap::keyframes`] gives them.
    pub keyframes: &'a [([f64; 3], Vec<u32>)],
    /// Coverage grid of the scans.
    pub coverage: &'a CoverageGrid,
    /// Known obstacles (surfaces and estimated landmark cylinders).
    pub obstacles: &'a ObstacleSet,
    /// Validity checker of the planning disc among `obstacles` (the decision's own).
    pub checker: &'a DiscChecker<'a>,
    /// The persistent roadmap.
    pub prm: &'a mut Prm,
    /// Failed and reached goals.
    pub memory: &'a GoalMemory,
    /// The map frame's extent `[xmin, ymin, xmax, ymax]`.
    pub bounds: [f64; 4],
    /// The core's parameters.
    pub params: &'a ExplorerParams,
}

/// A [`Reach`] computed on first dereference (a Dijkstra over the whole clearance grid,
/// which a decision often does not need).
pub type LazyReach<'a> = LazyCell<Reach, Box<dyn FnOnce() -> Reach + 'a>>;

fn pt(p: [f64; 2]) -> Point {
    Point::new(p[0], p[1])
}

impl DecisionContext<'_> {
    /// Whether `g` lies near a place where a goal failed.
    pub fn near_failed(&self, g: [f64; 2]) -> bool {
        self.memory.is_failed(g, self.params.failed_goal_radius, 1)
    }

    /// Whether `g` lies near a place blacklisted for good (`blacklist_after` failures).
    pub fn blacklisted(&self, g: [f64; 2]) -> bool {
        self.memory.is_failed(
            g,
            self.params.failed_goal_radius,
            self.params.blacklist_after,
        )
    }

    /// A path from the robot to `goal`: the roadmap's (planning disc) when it reaches the
    /// goal, else the clearance grid's (the robot's own disc plus a margin, kept to the
    /// middle of passages; shortened where the planning disc fits). `None` when neither
    /// reaches it.
    /// `O(roadmap query + path)`.
    pub fn path_to(&mut self, goal: [f64; 2]) -> Option<Vec<[f64; 2]>> {
        let start = pt(self.pose.xy());
        if let Ok(map) = self.prm.cost_map(self.checker, start)
            && let Some(p) = map.path_to(self.checker, pt(goal))
        {
            return Some(p.points.iter().map(|q| [q.x, q.y]).collect());
        }
        let raw = self.reach.path_to(pt(goal))?;
        // Shortcut only where the planning disc still fits (shortcuts at a smaller disc
        // would pull the path back against the walls); else keep the grid path, which
        // keeps to the middle of passages by its clearance cost.
        let pts = if raw
            .windows(2)
            .all(|w| self.checker.motion_valid(w[0], w[1]))
        {
            smooth_path(raw, self.checker, self.prm.params())
        } else {
            raw
        };
        Some(pts.iter().map(|q| [q.x, q.y]).collect())
    }

    /// The reachable frontier goals (see the module documentation): away from every
    /// place where a goal failed when `avoid_failed`, else only away from blacklisted ones.
    pub fn frontier_goals(&self, avoid_failed: bool) -> FrontierGoals {
        let start = self.pose.xy();
        let mut out = FrontierGoals::default();
        for f in self
            .coverage
            .frontiers(self.params.frontier_min_cells.max(1))
        {
            let stride = f.cells.len().div_ceil(32).max(1);
            let mut best: Option<FrontierGoal> = None;
            let mut blocked = false;
            for c in f.cells.iter().step_by(stride) {
                let Some((g, cost)) = self
                    .reach
                    .nearest_reachable(pt(*c), self.params.frontier_search)
                else {
                    continue;
                };
                let g = [g.x, g.y];
                if (g[0] - start[0]).hypot(g[1] - start[1]) < 0.5 {
                    continue;
                }
                let failed = if avoid_failed {
                    self.near_failed(g)
                } else {
                    self.blacklisted(g)
                };
                if failed {
                    blocked = true;
                    continue;
                }
                if best.is_none_or(|b| cost < b.cost) {
                    best = Some(FrontierGoal {
                        goal: g,
                        cost,
                        cells: f.cells.len(),
                    });
                }
            }
            match best {
                Some(b) => out.goals.push(b),
                None if blocked => out.blacklisted += 1,
                None => {}
            }
        }
        out.goals.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        out
    }

    /// The nearest reachable frontier as a plan, or why there is none: no reachable
    /// frontier at all ([`StopReason::Complete`]) or only blacklisted ones
    /// ([`StopReason::FrontiersBlacklisted`]).
    pub fn nearest_frontier(&mut self) -> Outcome {
        let mut fg = FrontierGoals::default();
        for avoid_failed in [true, false] {
            fg = self.frontier_goals(avoid_failed);
            for f in &fg.goals {
                if let Some(path) = self.path_to(f.goal) {
                    return Outcome::Goal(Plan {
                        goal: f.goal,
                        path,
                        score: -f.cost,
                        kind: GoalKind::Frontier,
                    });
                }
            }
        }
        if fg.blacklisted > 0 {
            Outcome::Stop(StopReason::FrontiersBlacklisted {
                frontiers: fg.blacklisted,
            })
        } else {
            Outcome::Stop(StopReason::Complete)
        }
    }
}

/// An exploration policy: picks the next goal, or says why to stop.
pub trait Policy: Send {
    /// Name used in records.
    fn name(&self) -> &str;
    /// Choose the next goal and its path, or a stop reason.
    ///
    /// # Errors
    /// A [`PlannerError`] for a fault (not for "nothing to do", which is a stop reason).
    fn decide(&mut self, ctx: &mut DecisionContext<'_>) -> Result<Outcome, PlannerError>;

    /// Work for the coming [`Policy::decide`] that does not read the qualitative map; the
    /// core runs it beside the map's propagation, then calls `decide` for the same
    /// decision (same pose, obstacles, checker and roadmap). The default does nothing.
    ///
    /// # Errors
    /// A [`PlannerError`] for a fault; the core then does not decide.
    fn prepare(&mut self, ctx: &mut PrepareContext<'_>) -> Result<(), PlannerError> {
        let _ = ctx;
        Ok(())
    }
}

/// Which built-in policy drives the exploration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum PolicyKind {
    /// Next-best view by expected ISC gain (the planner).
    Nbv,
    /// Nearest frontier of the coverage grid (explore_lite style).
    Frontier,
    /// A random reachable viewpoint.
    Random,
}

impl PolicyKind {
    /// All policies.
    pub const ALL: [PolicyKind; 3] = [PolicyKind::Nbv, PolicyKind::Frontier, PolicyKind::Random];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            PolicyKind::Nbv => "nbv",
            PolicyKind::Frontier => "frontier",
            PolicyKind::Random => "random",
        }
    }

    /// The policy with the core's parameters.
    pub fn build(self, params: &ExplorerParams) -> Box<dyn Policy> {
        match self {
            PolicyKind::Frontier => Box::new(FrontierPolicy),
            PolicyKind::Random => Box::new(RandomPolicy {
                samples: params.random_samples,
            }),
            PolicyKind::Nbv => Box::new(NbvPolicy::new(params)),
        }
    }
}

impl std::str::FromStr for PolicyKind {
    type Err = PlannerError;
    fn from_str(s: &str) -> Result<Self, PlannerError> {
        match s {
            "nbv" => Ok(PolicyKind::Nbv),
            "frontier" => Ok(PolicyKind::Frontier),
            "random" => Ok(PolicyKind::Random),
            _ => Err(PlannerError::invalid(
                "policy",
                format!("`{s}` is not one of nbv, frontier, random"),
            )),
        }
    }
}

/// Nearest reachable frontier (explore_lite style); see the module documentation.
#[derive(Debug, Clone, Copy, Default)]
pub struct FrontierPolicy;

impl Policy for FrontierPolicy {
    fn name(&self) -> &str {
        "frontier"
    }

    fn decide(&mut self, ctx: &mut DecisionContext<'_>) -> Result<Outcome, PlannerError> {
        Ok(ctx.nearest_frontier())
    }
}

/// A random reachable viewpoint: free cells of the coverage grid drawn uniformly, the
/// first that the clearance grid reaches (at least 1 m away, not near a failed goal)
/// becomes the goal; with none found, the nearest frontier.
#[derive(Debug, Clone, Default)]
pub struct RandomPolicy {
    /// Samples tried per decision.
    pub samples: usize,
}

impl Policy for RandomPolicy {
    fn name(&self) -> &str {
        "random"
    }

    fn decide(&mut self, ctx: &mut DecisionContext<'_>) -> Result<Outcome, PlannerError> {
        let start = ctx.pose.xy();
        let free = ctx.coverage.free_cells();
        if !free.is_empty() {
            for _ in 0..self.samples.max(1) {
                let c = free[ctx.rng.random_range(0..free.len())];
                if (c[0] - start[0]).hypot(c[1] - start[1]) < 1.0
                    || ctx.near_failed(c)
                    || !ctx.reach.reachable(pt(c))
                    || !ctx.checker.is_valid(pt(c))
                {
                    continue;
                }
                if let Some(path) = ctx.path_to(c) {
                    let len = path
                        .windows(2)
                        .map(|w| crate::geom::dist(w[0], w[1]))
                        .sum::<f64>();
                    return Ok(Outcome::Goal(Plan {
                        goal: c,
                        score: -len,
                        path,
                        kind: GoalKind::Random,
                    }));
                }
            }
        }
        Ok(ctx.nearest_frontier())
    }
}

/// Next-best view by expected ISC gain ([`crate::nbv::decide`]), with the nearest
/// reachable frontier when no viewpoint carries gain above `min_gain`.
///
/// Each decision it brings the planner's triplet bookkeeping up to date — the view
/// positions of every keyframe since the last decision (`TripletMap::record_view`) and the
/// present ISC of every triplet of the qualitative map — hands it the known obstacles,
/// the frontier clusters (centre = the cluster's free cell nearest its centroid that the
/// disc can occupy, size = cells × cell size) and the shared roadmap, and takes the
/// best-ranked candidate with enough gain that is not near a failed goal.
#[derive(Debug, Clone)]
pub struct NbvPolicy {
    /// Planner parameters (the robot radius is set per decision from the checker).
    pub params: NbvParams,
    /// Viewpoints with less total expected gain are not goals.
    pub min_gain: f64,
    map: TripletMap,
    keyframes_seen: usize,
    /// Candidates prepared beside the propagation for the next decision.
    prepared: Option<PreparedViews>,
}

/// The nbv policy's share of [`Policy::prepare`]: the frontiers and candidates of one
/// decision, with the pose and keyframe count they were made for.
#[derive(Debug, Clone)]
struct PreparedViews {
    pose: Pose2,
    keyframes: usize,
    frontiers: Vec<PlannerFrontier>,
    candidates: Result<Prepared, PlannerError>,
}

/// The frontier clusters as the planner takes them: each at its free cell nearest the
/// centroid that is not near a failed goal and that the planning disc can occupy, sized
/// cells × cell size. `O(F · c log c)` for F clusters of c cells.
fn planner_frontiers(
    coverage: &CoverageGrid,
    memory: &GoalMemory,
    checker: &DiscChecker<'_>,
    params: &ExplorerParams,
) -> Vec<PlannerFrontier> {
    let cell = params.coverage_cell;
    coverage
        .frontiers(params.frontier_min_cells.max(1))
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
                .find(|c| {
                    !memory.is_failed(*c, params.failed_goal_radius, 1) && checker.is_valid(pt(*c))
                })
                .map(|c| PlannerFrontier {
                    position: c,
                    size: f.cells.len() as f64 * cell,
                })
        })
        .collect()
}

impl NbvPolicy {
    /// A policy with the core's parameters.
    pub fn new(params: &ExplorerParams) -> NbvPolicy {
        NbvPolicy {
            params: params.nbv.clone(),
            min_gain: params.nbv_min_gain,
            map: TripletMap::new(params.qualmap.min_baseline),
            keyframes_seen: 0,
            prepared: None,
        }
    }

    /// Record the view positions of the keyframes not seen yet.
    fn record_views(&mut self, keys: &[([f64; 3], Vec<u32>)]) {
        for (pose, seen) in &keys[self.keyframes_seen.min(keys.len())..] {
            self.map.record_view([pose[0], pose[1]], seen);
        }
        self.keyframes_seen = keys.len();
    }

    /// The planner's parameters for a decision with this checker.
    fn plan_params(&self, checker: &DiscChecker<'_>) -> NbvParams {
        let mut params = self.params.clone();
        params.robot_radius = checker.radius();
        // Every scored candidate: when the best-scoring ones (often close by) carry no
        // gain, the pick below falls through to the best-scoring one that does.
        params.report_top = usize::MAX;
        params
    }

    fn viewpoint(&mut self, ctx: &mut DecisionContext<'_>) -> Result<Option<Plan>, PlannerError> {
        self.record_views(ctx.qualmap.keyframes());
        for (id, d) in ctx.qualmap.observed() {
            self.map.set_isc(*id, d.isc())?;
        }
        for (id, d) in ctx.qualmap.composed() {
            self.map.set_isc(*id, d.isc())?;
        }
        // The candidates prepared beside the propagation, when they were made for this
        // decision (else computed here: the result is the same).
        let prepared = self
            .prepared
            .take()
            .filter(|p| p.pose == ctx.pose && p.keyframes == self.keyframes_seen);
        let (frontiers, candidates) = match prepared {
            Some(p) => (p.frontiers, Some(p.candidates)),
            None => (
                planner_frontiers(ctx.coverage, ctx.memory, ctx.checker, ctx.params),
                None,
            ),
        };
        let params = self.plan_params(ctx.checker);
        let pc = PlanContext {
            belief: ctx.belief,
            map: &self.map,
            obstacles: ctx.obstacles,
            frontiers: &frontiers,
            bounds: ctx.bounds,
        };
        let decided = match candidates {
            Some(c) => c.and_then(|c| score(&pc, c, &params)),
            None => decide(&pc, ctx.prm, &params),
        };
        let d = match decided {
            Ok(d) => d,
            // Nothing to score, or the roadmap cannot take the robot's start this time
            // (the frontier fallback plans on the clearance grid instead).
            Err(PlannerError::NothingToExplore)
            | Err(PlannerError::NoCandidate(_))
            | Err(PlannerError::Topo(
                topo_graph::TopoError::NoPath { .. } | topo_graph::TopoError::StartInvalid { .. },
            )) => {
                return Ok(None);
            }
            Err(e) => return Err(e),
        };
        let pick = d.ranked.iter().enumerate().find(|(_, c)| {
            c.gain.total() >= self.min_gain && !ctx.near_failed([c.pose.x, c.pose.y])
        });
        let Some((i, c)) = pick else {
            return Ok(None);
        };
        let goal = [c.pose.x, c.pose.y];
        let score = c.score;
        let path = if i == 0 {
            Some(d.path)
        } else {
            ctx.path_to(goal)
        };
        Ok(path.map(|path| Plan {
            goal,
            path,
            score,
            kind: GoalKind::Viewpoint,
        }))
    }
}

impl Policy for NbvPolicy {
    fn name(&self) -> &str {
        "nbv"
    }

    fn decide(&mut self, ctx: &mut DecisionContext<'_>) -> Result<Outcome, PlannerError> {
        if let Some(plan) = self.viewpoint(ctx)? {
            return Ok(Outcome::Goal(plan));
        }
        Ok(ctx.nearest_frontier())
    }

    /// Records the new keyframes' views, then takes the frontiers and generates, prices
    /// and dedups the candidate views ([`crate::nbv::prepare`]): all of a decision but
    /// the scoring, which needs the propagated map.
    fn prepare(&mut self, ctx: &mut PrepareContext<'_>) -> Result<(), PlannerError> {
        self.record_views(ctx.keyframes);
        let frontiers = planner_frontiers(ctx.coverage, ctx.memory, ctx.checker, ctx.params);
        let params = self.plan_params(ctx.checker);
        let pc = PlanContext {
            belief: ctx.belief,
            map: &self.map,
            obstacles: ctx.obstacles,
            frontiers: &frontiers,
            bounds: ctx.bounds,
        };
        let candidates = prepare(&pc, ctx.prm, &params);
        self.prepared = Some(PreparedViews {
            pose: ctx.pose,
            keyframes: self.keyframes_seen,
            frontiers,
            candidates,
        });
        Ok(())
    }
}
