//! The closed exploration loop and the policies it compares.
//!
//! **Loop.** Every simulator tick: the regulated pure-pursuit controller turns the
//! current path and the pose estimate into a velocity command; a reactive safety check
//! on the latest range scan (in the robot frame, no ground truth) stops forward motion
//! that would bring the disc within `safety_margin` of a return; the simulator moves;
//! odometry drives the EKF prediction and the camera's range–bearing detections its
//! update (`planner::belief`). Every `scan_every` ticks the scan, placed with the pose
//! estimate, updates the known obstacle surfaces and the coverage grid; every
//! `keyframe_distance` metres (or `keyframe_rotation` radians) the camera's azimuths
//! become a keyframe of the qualitative map (views pooled per canonical triplet and
//! solved jointly, see [`crate::qualmap`]). The loop re-plans when the goal is reached, when new surfaces
//! block the rest of the path (or the safety check stopped the robot), on a period, or
//! when the robot makes no progress; at each decision the qualitative map is propagated
//! (composition to unseen triplets), the roadmap is repaired where surfaces changed, and
//! the policy picks a goal and a PRM path on the known obstacles (unknown space counts
//! as free, obstacles are inflated by `inflation`).
//!
//! **Stops** with a stated reason: the policy has no goal (no reachable candidate with
//! gain above its threshold / no frontier left), the decision budget `max_steps`, the
//! tick budget `max_ticks`, or every canonical triplet of the landmarks seen is known
//! with ISC ≥ `known_isc`.
//!
//! The policies see only the robot's own estimates (belief, known surfaces, coverage,
//! qualitative map); the world's truth is used by the simulator and for scoring.

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::Matrix3;
use planner::Pose2;
use planner::belief::{Belief, BeliefParams, Observation, Odometry as BeliefOdometry};
use planner::pursuit::{PurePursuit, PursuitParams, PursuitStatus};
use qmap::graph::Method as PropMethod;
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use topo_graph::collision::{DiscChecker, ObstacleSet, Point, ValidityChecker};
use topo_graph::prm::{Prm, PrmParams};

use crate::coverage::CoverageGrid;
use crate::error::EvalError;
use crate::qualmap::{QualMap, QualMapParams};
use crate::record::{
    FinalScore, PlanningMs, RunRecord, StepRecord, canonical_triplets, score_estimates, truth_table,
};
use crate::sim::{BearingObs, Command, RangeScan, Sim, SimParams, wrap_angle};
use crate::surfaces::{KnownMap, SurfaceMap, SurfaceParams};
use crate::world::{RobotSpec, SensorSpec, World};

/// Which policy drives the exploration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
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
}

impl std::str::FromStr for PolicyKind {
    type Err = EvalError;
    fn from_str(s: &str) -> Result<Self, EvalError> {
        match s {
            "nbv" => Ok(PolicyKind::Nbv),
            "frontier" => Ok(PolicyKind::Frontier),
            "random" => Ok(PolicyKind::Random),
            _ => Err(EvalError::param(
                "policy",
                format!("`{s}` is not one of nbv, frontier, random"),
            )),
        }
    }
}

/// Parameters of an exploration run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ExploreParams {
    /// Simulator parameters.
    pub sim: SimParams,
    /// Budget of planning decisions.
    pub max_steps: usize,
    /// Budget of simulator ticks.
    pub max_ticks: usize,
    /// Distance between keyframes of the qualitative map (m).
    pub keyframe_distance: f64,
    /// Rotation between keyframes (rad).
    pub keyframe_rotation: f64,
    /// Ticks between scans integrated into the known surfaces and coverage.
    pub scan_every: usize,
    /// Re-plan at least this often (s).
    pub replan_period: f64,
    /// Re-plan when the robot moved less than `stuck_distance` in `stuck_time` seconds.
    pub stuck_time: f64,
    /// See `stuck_time` (m).
    pub stuck_distance: f64,
    /// Extra clearance added to the robot radius when planning (m).
    pub inflation: f64,
    /// Reactive safety margin on scan returns (m).
    pub safety_margin: f64,
    /// Look-ahead of the safety check beyond this tick's motion (m).
    pub safety_lookahead: f64,
    /// Recovery: after this many decisions in a row that ended blocked with the robot
    /// moving less than `escape_distance`, back away from the nearest scan return before
    /// the next decision (0 turns recovery off).
    pub escape_after: usize,
    /// Recovery: distance to drive away (m).
    pub escape_distance: f64,
    /// Recovery: driving speed (m/s).
    pub escape_speed: f64,
    /// Recovery: ticks at most.
    pub escape_ticks: usize,
    /// Radius assumed for the landmark cylinders in the known map (m).
    pub landmark_radius: f64,
    /// A triplet counts as known at this ISC.
    pub known_isc: f64,
    /// Qualitative-map parameters.
    pub qualmap: QualMapParams,
    /// Surface-extraction parameters.
    pub surfaces: SurfaceParams,
    /// Keep the known obstacles in `topo_graph::tfg` (true) or in [`SurfaceMap`] (false,
    /// the default: measured better in `bench explore` so far).
    pub use_tfg: bool,
    /// Roadmap parameters (its seed is replaced by the run seed).
    pub prm: PrmParams,
    /// Pure-pursuit parameters (speed limits are taken from the robot).
    pub pursuit: PursuitParams,
    /// Coverage-grid cell (m).
    pub coverage_cell: f64,
    /// Smallest frontier cluster (cells).
    pub frontier_min_cells: usize,
    /// Goals within this distance of a failed goal are skipped (m).
    pub failed_goal_radius: f64,
    /// A goal reached again within `failed_goal_radius` of an earlier reached goal joins
    /// the failed goals.
    pub fail_revisited_goals: bool,
    /// Random policy: samples drawn per decision.
    pub random_samples: usize,
    /// NBV policy: stop when the best candidate's expected gain is below this.
    pub nbv_min_gain: f64,
    /// NBV policy: the planner's parameters (its robot radius and report length are set
    /// by the loop).
    pub nbv: planner::nbv::NbvParams,
}

impl Default for ExploreParams {
    fn default() -> Self {
        ExploreParams {
            sim: SimParams::default(),
            max_steps: 40,
            max_ticks: 12_000,
            keyframe_distance: 0.4,
            keyframe_rotation: 0.6,
            scan_every: 5,
            replan_period: 30.0,
            stuck_time: 8.0,
            stuck_distance: 0.15,
            inflation: 0.12,
            safety_margin: 0.04,
            safety_lookahead: 0.1,
            escape_after: 2,
            escape_distance: 0.3,
            escape_speed: 0.15,
            escape_ticks: 80,
            landmark_radius: 0.15,
            known_isc: 0.8,
            qualmap: QualMapParams::default(),
            surfaces: SurfaceParams::default(),
            use_tfg: false,
            prm: PrmParams {
                samples: 500,
                ..PrmParams::default()
            },
            pursuit: PursuitParams::default(),
            coverage_cell: 0.25,
            frontier_min_cells: 4,
            failed_goal_radius: 0.6,
            fail_revisited_goals: true,
            random_samples: 40,
            nbv_min_gain: 0.05,
            nbv: planner::nbv::NbvParams::default(),
        }
    }
}

impl ExploreParams {
    /// Check the ranges of the loop's own parameters (and of the planner's, `nbv.<field>`).
    pub fn validate(&self) -> Result<(), EvalError> {
        if self.max_steps == 0 {
            return Err(EvalError::param("max_steps", "must be at least 1"));
        }
        if self.max_ticks == 0 {
            return Err(EvalError::param("max_ticks", "must be at least 1"));
        }
        if self.scan_every == 0 {
            return Err(EvalError::param("scan_every", "must be at least 1"));
        }
        if self.escape_ticks > 10_000 {
            return Err(EvalError::param("escape_ticks", "must be at most 10000"));
        }
        for (f, v) in [
            ("keyframe_distance", self.keyframe_distance),
            ("keyframe_rotation", self.keyframe_rotation),
            ("replan_period", self.replan_period),
            ("stuck_time", self.stuck_time),
            ("coverage_cell", self.coverage_cell),
            ("escape_distance", self.escape_distance),
            ("escape_speed", self.escape_speed),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(EvalError::param(f, "must be positive and finite"));
            }
        }
        for (f, v) in [
            ("inflation", self.inflation),
            ("safety_margin", self.safety_margin),
            ("safety_lookahead", self.safety_lookahead),
            ("landmark_radius", self.landmark_radius),
            ("stuck_distance", self.stuck_distance),
            ("failed_goal_radius", self.failed_goal_radius),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(EvalError::param(f, "must be non-negative and finite"));
            }
        }
        if !(0.0..=1.0).contains(&self.known_isc) {
            return Err(EvalError::param("known_isc", "must be in [0, 1]"));
        }
        self.qualmap.validate()?;
        self.nbv.validate().map_err(|e| match e {
            planner::PlannerError::Invalid { field, reason } => {
                EvalError::param(format!("nbv.{field}"), reason)
            }
            planner::PlannerError::NotFinite { field } => {
                EvalError::param(format!("nbv.{field}"), "must be a finite number")
            }
            other => EvalError::param("nbv", other.to_string()),
        })?;
        self.sim.validate()
    }
}

/// Progress reported after every planning decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Decisions so far.
    pub step: usize,
    /// Decision budget.
    pub max_steps: usize,
    /// Simulated time (s).
    pub t: f64,
    /// Metres driven.
    pub path_length: f64,
    /// Landmarks seen.
    pub landmarks_observed: usize,
    /// Mean ISC over the world's canonical triplets.
    pub mean_isc: f64,
}

/// A policy's decision: where to go, along which path, and its score.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// Goal position.
    pub goal: [f64; 2],
    /// Path from the robot to the goal (first point = robot position estimate).
    pub path: Vec<[f64; 2]>,
    /// The policy's score of the goal (policy-specific units).
    pub score: f64,
}

/// What a policy sees at a decision: only the robot's own estimates.
pub struct DecisionContext<'a> {
    /// Pose estimate.
    pub pose: Pose2,
    /// The EKF belief.
    pub belief: &'a Belief,
    /// The qualitative map.
    pub qualmap: &'a QualMap,
    /// Coverage grid of the scans.
    pub coverage: &'a CoverageGrid,
    /// Known obstacles (surfaces and estimated landmark cylinders).
    pub obstacles: &'a ObstacleSet,
    /// Validity checker of the inflated robot disc among `obstacles`.
    pub checker: &'a DiscChecker<'a>,
    /// The persistent roadmap.
    pub prm: &'a mut Prm,
    /// Goals that failed before (skip their neighbourhood).
    pub failed_goals: &'a [[f64; 2]],
    /// Radius around failed goals to skip (m).
    pub failed_goal_radius: f64,
    /// The robot.
    pub robot: RobotSpec,
    /// The sensor.
    pub sensor: SensorSpec,
    /// The map frame's extent `[xmin, ymin, xmax, ymax]`.
    pub bounds: [f64; 4],
    /// The policy's random stream.
    pub rng: &'a mut ChaCha8Rng,
}

impl DecisionContext<'_> {
    /// Whether `g` lies near a failed goal.
    pub fn near_failed(&self, g: [f64; 2]) -> bool {
        self.failed_goals.iter().any(|f| {
            ((f[0] - g[0]).powi(2) + (f[1] - g[1]).powi(2)).sqrt() < self.failed_goal_radius
        })
    }
}

/// An exploration policy: picks the next goal, or `Err`/`Ok(None)` to stop.
pub trait Policy {
    /// Name used in records.
    fn name(&self) -> &str;
    /// Choose the next goal and its path; `Ok(None)` ends the run (the reason is
    /// [`Policy::stop_reason`]).
    fn decide(&mut self, ctx: DecisionContext<'_>) -> Result<Option<Decision>, EvalError>;
    /// Why the last `decide` returned `None`.
    fn stop_reason(&self) -> String;
}

fn pt(p: [f64; 2]) -> Point {
    Point::new(p[0], p[1])
}

fn arr(p: &Point) -> [f64; 2] {
    [p.x, p.y]
}

/// Nearest reachable frontier of the coverage grid (explore_lite style): each frontier
/// cluster's cell closest to its centroid that the inflated disc can occupy is a goal;
/// the goal with the smallest roadmap cost wins. Stops when no frontier is reachable.
#[derive(Debug, Clone, Default)]
pub struct FrontierPolicy {
    /// Smallest cluster size (cells).
    pub min_cells: usize,
}

impl Policy for FrontierPolicy {
    fn name(&self) -> &str {
        "frontier"
    }

    fn decide(&mut self, ctx: DecisionContext<'_>) -> Result<Option<Decision>, EvalError> {
        let start = pt(ctx.pose.xy());
        let map = match ctx.prm.cost_map(ctx.checker, start) {
            Ok(m) => m,
            Err(_) => return Ok(None),
        };
        let mut best: Option<(f64, [f64; 2])> = None;
        for f in ctx.coverage.frontiers(self.min_cells.max(1)) {
            // Up to 32 cells spread over the cluster; its cheapest reachable one is the
            // cluster's goal.
            let stride = f.cells.len().div_ceil(32).max(1);
            for c in f.cells.iter().step_by(stride) {
                if ctx.near_failed(*c) || !ctx.checker.is_valid(pt(*c)) {
                    continue;
                }
                if ((c[0] - start.x).powi(2) + (c[1] - start.y).powi(2)).sqrt() < 0.5 {
                    continue;
                }
                if let Some(cost) = map.cost_to(ctx.checker, pt(*c))
                    && best.is_none_or(|b| cost < b.0)
                {
                    best = Some((cost, *c));
                }
            }
        }
        let Some((cost, goal)) = best else {
            return Ok(None);
        };
        let Some(path) = map.path_to(ctx.checker, pt(goal)) else {
            return Ok(None);
        };
        Ok(Some(Decision {
            goal,
            path: path.points.iter().map(arr).collect(),
            score: -cost,
        }))
    }

    fn stop_reason(&self) -> String {
        "no reachable frontier left".into()
    }
}

/// A random reachable viewpoint: free cells of the coverage grid drawn uniformly, the
/// first that the roadmap reaches (and at least 1 m away) becomes the goal.
#[derive(Debug, Clone, Default)]
pub struct RandomPolicy {
    /// Samples tried per decision.
    pub samples: usize,
}

impl Policy for RandomPolicy {
    fn name(&self) -> &str {
        "random"
    }

    fn decide(&mut self, ctx: DecisionContext<'_>) -> Result<Option<Decision>, EvalError> {
        let start = pt(ctx.pose.xy());
        let map = match ctx.prm.cost_map(ctx.checker, start) {
            Ok(m) => m,
            Err(_) => return Ok(None),
        };
        let free = ctx.coverage.free_cells();
        if free.is_empty() {
            return Ok(None);
        }
        for _ in 0..self.samples.max(1) {
            let c = free[ctx.rng.random_range(0..free.len())];
            if ((c[0] - start.x).powi(2) + (c[1] - start.y).powi(2)).sqrt() < 1.0
                || ctx.near_failed(c)
                || !ctx.checker.is_valid(pt(c))
            {
                continue;
            }
            if let Some(path) = map.path_to(ctx.checker, pt(c)) {
                return Ok(Some(Decision {
                    goal: c,
                    score: -path.length,
                    path: path.points.iter().map(arr).collect(),
                }));
            }
        }
        Ok(None)
    }

    fn stop_reason(&self) -> String {
        "no reachable random viewpoint found".into()
    }
}

/// Would the forward motion of this tick (plus `lookahead`) bring a disc of `radius`
/// within `margin` of a scan return? Pure geometry in the robot frame: the chord of
/// the commanded arc, extended by `lookahead`, against every return point. When the
/// robot is already that close to a surface, only a motion that reduces its clearance
/// (the distance to the nearest return) counts as unsafe, so it can still drive along
/// or away from the surface. `O(N)`.
pub fn motion_unsafe(
    scan: &RangeScan,
    v: f64,
    omega: f64,
    dt: f64,
    radius: f64,
    margin: f64,
    lookahead: f64,
) -> bool {
    if v.abs() < 1e-9 {
        return false;
    }
    let dth = omega * dt;
    let chord = if dth.abs() < 1e-12 {
        v * dt
    } else {
        2.0 * (v / omega) * (dth / 2.0).sin()
    };
    let len = chord.abs() + lookahead;
    let dir = dth / 2.0
        + if chord < 0.0 {
            std::f64::consts::PI
        } else {
            0.0
        };
    let a = Point::new(0.0, 0.0);
    let b = Point::new(len * dir.cos(), len * dir.sin());
    // Closest return to the swept segment, and to the robot now.
    let (mut swept, mut now) = (f64::INFINITY, f64::INFINITY);
    for (ang, r) in scan.angles.iter().zip(&scan.ranges) {
        if let Some(r) = *r {
            let p = Point::new(r * ang.cos(), r * ang.sin());
            swept = swept.min(crate::geom::point_segment_distance(&p, &a, &b));
            now = now.min(r);
        }
    }
    // swept ≤ now always (the segment starts at the centre); equal when the motion does
    // not reduce the clearance.
    swept < radius + margin && swept < now - 1e-9
}

struct Loop {
    params: ExploreParams,
    sim: Sim,
    belief: Belief,
    qualmap: QualMap,
    coverage: CoverageGrid,
    surfaces: KnownMap,
    prm: Option<Prm>,
    pursuit: PurePursuit,
    last_scan: RangeScan,
    last_key: Pose2,
    changed: Vec<(Point, Point)>,
    truth: BTreeMap<[u32; 3], qmap::edc::State>,
    seen: std::collections::BTreeSet<u32>,
}

fn up<E: std::fmt::Display>(e: E) -> EvalError {
    EvalError::Upstream(e.to_string())
}

impl Loop {
    fn new(world: &World, params: &ExploreParams, seed: u64) -> Result<Self, EvalError> {
        let mut sim = Sim::new(world, params.sim, seed)?;
        let s = world.sensor;
        let mut bp = BeliefParams::default();
        bp.odometry.trans_per_m = params.sim.odom.trans_per_m;
        bp.odometry.trans_per_rad = params.sim.odom.trans_per_rad;
        bp.odometry.rot_per_rad = params.sim.odom.rot_per_rad;
        bp.odometry.rot_per_m = params.sim.odom.rot_per_m;
        bp.sensor.bearing_sigma = s.azimuth_noise_deg.to_radians().max(1e-4);
        bp.sensor.range_sigma = s.range_noise.max(1e-4);
        bp.sensor.max_range = s.max_range;
        bp.sensor.fov = s.fov_deg.to_radians();
        // The robot knows its sensor's noise: the qualitative map assumes the same
        // (unless told otherwise).
        let mut qualmap_params = params.qualmap;
        if qualmap_params.noise_from_sensor {
            qualmap_params.azimuth_noise_deg = s.azimuth_noise_deg;
            qualmap_params.range_noise_m = s.range_noise.max(1e-4);
        }
        let st = world.start;
        let belief = Belief::new(
            Pose2::new(st.x, st.y, st.theta),
            Matrix3::from_diagonal(&nalgebra::Vector3::new(1e-6, 1e-6, 1e-6)),
            bp,
        )
        .map_err(up)?;
        let mut pp = params.pursuit.clone();
        pp.max_speed = world.robot.max_speed;
        pp.max_yaw_rate = world.robot.max_yaw_rate;
        let pursuit = PurePursuit::new(pp).map_err(up)?;
        let scan = sim.scan();
        Ok(Loop {
            params: params.clone(),
            belief,
            qualmap: QualMap::new(qualmap_params, seed)?,
            coverage: CoverageGrid::new(world.bounds, params.coverage_cell),
            surfaces: if params.use_tfg {
                let t = topo_graph::tfg::Tfg::new(Default::default()).map_err(up)?;
                KnownMap::Tfg(Box::new(t), ObstacleSet::new())
            } else {
                KnownMap::Surfaces(SurfaceMap::new(params.surfaces))
            },
            prm: None,
            pursuit,
            last_scan: scan,
            last_key: Pose2::new(st.x, st.y, st.theta),
            changed: Vec::new(),
            truth: truth_table(world)?,
            seen: Default::default(),
            sim,
        })
    }

    fn pose_arr(&self) -> [f64; 3] {
        let p = self.belief.pose();
        [p.x, p.y, p.theta]
    }

    fn integrate_scan(&mut self) -> Result<(), EvalError> {
        let pose = self.pose_arr();
        self.coverage.integrate(pose, &self.last_scan);
        let boxes = self.surfaces.integrate(pose, &self.last_scan)?;
        self.changed.extend(boxes);
        Ok(())
    }

    fn observe(&mut self) -> Result<Vec<BearingObs>, EvalError> {
        let obs = self.sim.observe_landmarks();
        let o: Vec<Observation> = obs
            .iter()
            .map(|b| Observation {
                id: b.id,
                bearing: b.azimuth,
                range: b.range,
            })
            .collect();
        self.belief.update(&o).map_err(up)?;
        for b in &obs {
            self.seen.insert(b.id);
        }
        Ok(obs)
    }

    /// One simulator tick with command `cmd`: odometry into the belief, a camera
    /// observation, a scan, and (every `scan_every` ticks) the scan into the known
    /// surfaces. Returns the observation and whether new surfaces were added.
    fn tick(&mut self, cmd: Command) -> Result<(Vec<BearingObs>, bool), EvalError> {
        let out = self.sim.step(cmd);
        self.belief
            .predict(BeliefOdometry {
                ds: out.odometry.ds,
                dtheta: out.odometry.dtheta,
            })
            .map_err(up)?;
        let obs = self.observe()?;
        self.last_scan = self.sim.scan();
        let mut fresh = false;
        if self.sim.ticks().is_multiple_of(self.params.scan_every) {
            let before = self.changed.len();
            self.integrate_scan()?;
            fresh = self.changed.len() > before;
        }
        Ok((obs, fresh))
    }

    /// Take a keyframe when the robot moved or turned enough since the last one.
    fn keyframe_if_due(&mut self, obs: &[BearingObs]) -> Result<(), EvalError> {
        let pose = self.belief.pose();
        let moved =
            ((pose.x - self.last_key.x).powi(2) + (pose.y - self.last_key.y).powi(2)).sqrt();
        let turned = wrap_angle(pose.theta - self.last_key.theta).abs();
        if moved >= self.params.keyframe_distance || turned >= self.params.keyframe_rotation {
            self.keyframe(obs)?;
        }
        Ok(())
    }

    /// Recovery from a spot where every path is refused (move_base style): turn away from
    /// the nearest scan return and drive `escape_distance` at `escape_speed`, with the
    /// reactive safety check, for at most `escape_ticks` ticks. Returns the distance
    /// driven. `O(escape_ticks · tick)`.
    fn escape(&mut self, robot: &crate::world::RobotSpec) -> Result<f64, EvalError> {
        let Some((ang, _)) = self
            .last_scan
            .angles
            .iter()
            .zip(&self.last_scan.ranges)
            .filter_map(|(a, r)| r.map(|r| (*a, r)))
            .min_by(|x, y| x.1.total_cmp(&y.1))
        else {
            return Ok(0.0);
        };
        let start = self.belief.pose();
        let target = wrap_angle(start.theta + ang + std::f64::consts::PI);
        let p = &self.params;
        let (dt, speed, yaw) = (p.sim.dt, p.escape_speed, robot.max_yaw_rate);
        let (ticks, distance) = (p.escape_ticks, p.escape_distance);
        let (margin, look) = (p.safety_margin, p.safety_lookahead);
        for _ in 0..ticks {
            let est = self.belief.pose();
            if (est.x - start.x).hypot(est.y - start.y) >= distance {
                break;
            }
            let err = wrap_angle(target - est.theta);
            let omega = (2.0 * err).clamp(-yaw, yaw);
            let v = if err.abs() > 0.25 { 0.0 } else { speed };
            if motion_unsafe(&self.last_scan, v, omega, dt, robot.radius, margin, look) {
                break;
            }
            let (obs, _) = self.tick(Command { v, omega })?;
            self.keyframe_if_due(&obs)?;
        }
        let end = self.belief.pose();
        Ok((end.x - start.x).hypot(end.y - start.y))
    }

    fn keyframe(&mut self, obs: &[BearingObs]) -> Result<(), EvalError> {
        let az: BTreeMap<u32, f64> = obs.iter().map(|b| (b.id, b.azimuth)).collect();
        let pose = self.pose_arr();
        let c = self.belief.pose_covariance();
        let cov = [
            [c[(0, 0)], c[(0, 1)], c[(0, 2)]],
            [c[(1, 0)], c[(1, 1)], c[(1, 2)]],
            [c[(2, 0)], c[(2, 1)], c[(2, 2)]],
        ];
        let ranges: BTreeMap<u32, f64> = obs
            .iter()
            .filter_map(|b| b.range.map(|r| (b.id, r)))
            .collect();
        self.qualmap
            .add_keyframe_with_covariance(pose, cov, &az, &ranges)?;
        self.last_key = self.belief.pose();
        Ok(())
    }

    fn known_set(&self) -> Result<ObstacleSet, EvalError> {
        let cyl: Vec<([f64; 2], f64)> = self
            .belief
            .landmarks()
            .into_iter()
            .map(|(_, p)| (p, self.params.landmark_radius))
            .collect();
        self.surfaces.obstacle_set(&cyl)
    }

    fn score(&self) -> Result<FinalScore, EvalError> {
        score_estimates(&self.truth, &self.qualmap.estimates())
    }

    fn all_known(&self) -> bool {
        let seen: Vec<u32> = self.seen.iter().copied().collect();
        if seen.len() < 3 {
            return false;
        }
        for i in 0..seen.len() {
            for j in (i + 1)..seen.len() {
                for k in (j + 1)..seen.len() {
                    match self.qualmap.get([seen[i], seen[j], seen[k]]) {
                        Some((d, _)) if d.isc() >= self.params.known_isc => {}
                        _ => return false,
                    }
                }
            }
        }
        true
    }
}

fn make_policy(kind: PolicyKind, params: &ExploreParams) -> Result<Box<dyn Policy>, EvalError> {
    Ok(match kind {
        PolicyKind::Frontier => Box::new(FrontierPolicy {
            min_cells: params.frontier_min_cells,
        }),
        PolicyKind::Random => Box::new(RandomPolicy {
            samples: params.random_samples,
        }),
        PolicyKind::Nbv => Box::new(crate::nbv::NbvPolicy::new(params)?),
    })
}

/// Run one closed-loop exploration of `world` with `policy` and `seed`; `progress` is
/// called after every planning decision. The record's `elapsed_ms` is the run's wall
/// time. Deterministic for a given world, policy, seed and parameters (apart from the
/// `_ms` timings).
pub fn run_exploration(
    world: &World,
    policy: PolicyKind,
    seed: u64,
    params: &ExploreParams,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunRecord, EvalError> {
    let mut pol = make_policy(policy, params)?;
    run_with_policy(world, pol.as_mut(), seed, params, progress)
}

/// [`run_exploration`] with any [`Policy`] implementation.
pub fn run_with_policy(
    world: &World,
    policy: &mut dyn Policy,
    seed: u64,
    params: &ExploreParams,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunRecord, EvalError> {
    params.validate()?;
    world.validate()?;
    let started = Instant::now();
    let mut lp = Loop::new(world, params, seed)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x005E_ED0F_901C);
    let dt = params.sim.dt;
    let robot = world.robot;
    let plan_radius = robot.radius + params.inflation;

    // Initial sensing.
    let obs = lp.observe()?;
    lp.integrate_scan()?;
    lp.keyframe(&obs)?;

    let mut steps: Vec<StepRecord> = Vec::new();
    let mut planning: Vec<f64> = Vec::new();
    let mut failed: Vec<[f64; 2]> = Vec::new();
    let mut reason = "start".to_string();
    let mut blocked_streak = 0usize;
    let mut reached: Vec<[f64; 2]> = Vec::new();
    let mut decision_start_length = 0.0;
    let stop_reason: String;
    let mut last_obs: Vec<BearingObs>;

    'decisions: loop {
        if steps.len() >= params.max_steps {
            stop_reason = format!(
                "decision budget reached ({} planning decisions)",
                params.max_steps
            );
            break;
        }
        if lp.sim.ticks() >= params.max_ticks {
            stop_reason = format!("tick budget reached ({} ticks)", params.max_ticks);
            break;
        }
        // Recover from a spot where paths keep being refused.
        let driven = lp.sim.path_length() - decision_start_length;
        blocked_streak = if reason == "path_blocked" && driven < params.escape_distance {
            blocked_streak + 1
        } else {
            0
        };
        if params.escape_after > 0 && blocked_streak >= params.escape_after {
            lp.escape(&robot)?;
            blocked_streak = 0;
        }
        decision_start_length = lp.sim.path_length();
        // Decide.
        let t0 = Instant::now();
        lp.qualmap.propagate(&PropMethod::Greedy)?;
        if lp.all_known() {
            stop_reason = format!(
                "every triplet of the {} landmarks seen is known (ISC ≥ {})",
                lp.seen.len(),
                params.known_isc
            );
            break;
        }
        let known = lp.known_set()?;
        // Plan with the inflated disc; when the robot itself sits closer than that to a
        // known surface (e.g. in a doorway), shrink the inflation for this decision so
        // the start can join the roadmap (the safety check still guards the motion).
        let here = lp.belief.pose();
        let clear = known.distance(Point::new(here.x, here.y));
        let radius = if clear.is_finite() && clear < plan_radius + 0.01 {
            (clear - 0.01).clamp(0.5 * robot.radius, plan_radius)
        } else {
            plan_radius
        };
        let checker = DiscChecker::new(&known, radius).map_err(up)?;
        match lp.prm.as_mut() {
            None => {
                let b = world.bounds;
                let mut pp = params.prm.clone();
                pp.seed = seed;
                let full = DiscChecker::new(&known, plan_radius).map_err(up)?;
                lp.prm = Some(
                    Prm::build(&full, Point::new(b[0], b[1]), Point::new(b[2], b[3]), pp)
                        .map_err(up)?,
                );
            }
            Some(prm) => {
                let changed = std::mem::take(&mut lp.changed);
                let full = DiscChecker::new(&known, plan_radius).map_err(up)?;
                prm.repair(&full, &changed, plan_radius);
            }
        }
        lp.changed.clear();
        let pose = lp.belief.pose();
        let decision = {
            let ctx = DecisionContext {
                pose,
                belief: &lp.belief,
                qualmap: &lp.qualmap,
                coverage: &lp.coverage,
                obstacles: &known,
                checker: &checker,
                prm: lp
                    .prm
                    .as_mut()
                    .ok_or_else(|| EvalError::Upstream("no roadmap".into()))?,
                failed_goals: &failed,
                failed_goal_radius: params.failed_goal_radius,
                robot,
                sensor: world.sensor,
                bounds: world.bounds,
                rng: &mut rng,
            };
            policy.decide(ctx)?
        };
        let ms = t0.elapsed().as_secs_f64() * 1000.0;
        planning.push(ms);
        let sc = lp.score()?;
        steps.push(StepRecord {
            t: lp.sim.time(),
            tick: lp.sim.ticks(),
            path_length: lp.sim.path_length(),
            landmarks_observed: lp.seen.len(),
            triplets_estimated: sc.triplets_estimated,
            triplets_observed: sc.triplets_observed,
            mean_isc: sc.mean_isc,
            map_accuracy: sc.map_accuracy,
            goal: decision.as_ref().map(|d| d.goal),
            score: decision.as_ref().map(|d| d.score),
            reason: reason.clone(),
            planning_ms: ms,
        });
        progress(&Progress {
            step: steps.len(),
            max_steps: params.max_steps,
            t: lp.sim.time(),
            path_length: lp.sim.path_length(),
            landmarks_observed: lp.seen.len(),
            mean_isc: sc.mean_isc,
        });
        let Some(decision) = decision else {
            stop_reason = policy.stop_reason();
            break;
        };
        let mut path = decision.path.clone();
        if path.is_empty() {
            path.push(decision.goal);
        }
        lp.pursuit.set_path(&path).map_err(up)?;

        // Drive.
        let t_start = lp.sim.time();
        let mut anchor = (lp.sim.time(), lp.belief.pose());
        let mut blocked_ticks = 0usize;
        loop {
            if lp.sim.ticks() >= params.max_ticks {
                continue 'decisions;
            }
            let est = lp.belief.pose();
            let known_ref = &lp.surfaces;
            let clearance = |p: [f64; 2]| known_ref.distance(pt(p)) - robot.radius;
            let cmd = lp.pursuit.step(est, dt, &clearance).map_err(up)?;
            if cmd.status == PursuitStatus::Arrived {
                // A goal reached a second time did not deliver what it promised the
                // first time (the policy's prediction of what is seen there is off, e.g.
                // an unmapped occluder): it joins the failed goals, which breaks an
                // oscillation between two such places.
                let g = decision.goal;
                let near =
                    |r: &[f64; 2]| (r[0] - g[0]).hypot(r[1] - g[1]) < params.failed_goal_radius;
                if params.fail_revisited_goals && reached.iter().any(near) {
                    failed.push(g);
                }
                reached.push(g);
                reason = "goal_reached".into();
                continue 'decisions;
            }
            let (mut v, omega) = (cmd.v, cmd.omega);
            if motion_unsafe(
                &lp.last_scan,
                v,
                omega,
                dt,
                robot.radius,
                params.safety_margin,
                params.safety_lookahead,
            ) {
                v = 0.0;
                blocked_ticks += 1;
                if blocked_ticks >= 3 {
                    failed.push(decision.goal);
                    reason = "path_blocked".into();
                    // Make sure the surfaces that stopped us reach the roadmap.
                    lp.integrate_scan()?;
                    continue 'decisions;
                }
            } else {
                blocked_ticks = 0;
            }
            let (obs, fresh) = lp.tick(Command { v, omega })?;
            last_obs = obs;
            let pose = lp.belief.pose();
            if fresh {
                // New surfaces: is the rest of the path still free? Checked with no
                // more clearance than the path was planned with (a decision next to a
                // wall plans with a shrunk disc), or a freshly planned path would be
                // "blocked" at once and the decision budget burnt on the spot.
                // Likewise where the robot now sits closer to the (re-estimated)
                // surfaces than that: the check shrinks to its clearance, as the
                // planner does at a decision.
                let known = lp.known_set()?;
                let here = known.distance(pt(pose.xy()));
                let mut check_radius = (robot.radius + 0.5 * params.inflation).min(radius);
                if here.is_finite() && here < check_radius + 0.01 {
                    check_radius = (here - 0.01).clamp(0.5 * robot.radius, check_radius);
                }
                let checker = DiscChecker::new(&known, check_radius).map_err(up)?;
                let rest = remaining_path(lp.pursuit.path(), pose.xy());
                if !rest
                    .windows(2)
                    .all(|w| checker.motion_valid(pt(w[0]), pt(w[1])))
                {
                    reason = "path_blocked".into();
                    continue 'decisions;
                }
            }
            lp.keyframe_if_due(&last_obs)?;
            let now = lp.sim.time();
            if now - t_start >= params.replan_period {
                reason = "period".into();
                continue 'decisions;
            }
            if now - anchor.0 >= params.stuck_time {
                let d = ((pose.x - anchor.1.x).powi(2) + (pose.y - anchor.1.y).powi(2)).sqrt();
                if d < params.stuck_distance {
                    failed.push(decision.goal);
                    reason = "stuck".into();
                    continue 'decisions;
                }
                anchor = (now, pose);
            }
        }
    }

    lp.qualmap.propagate(&PropMethod::Greedy)?;
    let estimates = lp.qualmap.estimates();
    let final_score = score_estimates(&lp.truth, &estimates)?;
    debug_assert_eq!(final_score.triplets_total, canonical_triplets(world).len());
    let trajectory: Vec<[f64; 3]> = lp
        .sim
        .trajectory()
        .iter()
        .map(|p| [p.x, p.y, p.theta])
        .collect();
    Ok(RunRecord {
        world: world.name.clone(),
        policy: policy.name().to_string(),
        seed,
        dt,
        ticks: lp.sim.ticks(),
        trajectory,
        collisions: lp.sim.collisions(),
        path_length: lp.sim.path_length(),
        landmarks_observed: lp.seen.iter().copied().collect(),
        estimates,
        final_score,
        planning_ms: PlanningMs::from_samples(&planning),
        steps,
        stop_reason,
        tfg_edges: lp.surfaces.edges(),
        tfg_vertices: lp.surfaces.vertex_count(),
        elapsed_ms: started.elapsed().as_secs_f64() * 1000.0,
    })
}

/// The part of a polyline after the point nearest to `p` (starting at `p`). `O(n)`.
fn remaining_path(path: &[[f64; 2]], p: [f64; 2]) -> Vec<[f64; 2]> {
    if path.len() < 2 {
        return path.to_vec();
    }
    let mut best = (f64::INFINITY, 0usize);
    for i in 0..path.len() - 1 {
        let d = crate::geom::point_segment_distance(&pt(p), &pt(path[i]), &pt(path[i + 1]));
        if d < best.0 {
            best = (d, i);
        }
    }
    let mut out = vec![p];
    out.extend_from_slice(&path[best.1 + 1..]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scan of a straight wall `y = c` in the robot frame (beams every degree).
    fn wall(c: f64) -> RangeScan {
        let angles: Vec<f64> = (0..360).map(|k| (k as f64).to_radians()).collect();
        let ranges = angles
            .iter()
            .map(|a: &f64| {
                let s = a.sin();
                (s * c > 1e-9).then(|| c / s).filter(|r| *r < 6.0)
            })
            .collect();
        RangeScan {
            angles,
            ranges,
            max_range: 6.0,
        }
    }

    #[test]
    fn motion_toward_a_near_surface_is_unsafe_away_from_it_is_not() {
        let (r, m, look, dt) = (0.2, 0.04, 0.1, 0.1);
        // Wall 0.5 m ahead (x = 0.5 as y = 0.5 after turning the scan: use a wall on the
        // left, y = 0.22, inside radius + margin = 0.24).
        let near = wall(0.22);
        // Straight ahead along the wall: the returns beside the robot come no closer.
        assert!(!motion_unsafe(&near, 0.3, 0.0, dt, r, m, look));
        // Turning left (towards the wall) brings the disc closer: unsafe.
        assert!(motion_unsafe(&near, 0.3, 1.5, dt, r, m, look));
        // Turning right (away) is allowed.
        assert!(!motion_unsafe(&near, 0.3, -1.5, dt, r, m, look));
        // A wall well clear on the left: any of the three is fine.
        let far = wall(0.6);
        for w in [-1.5, 0.0, 1.5] {
            assert!(!motion_unsafe(&far, 0.3, w, dt, r, m, look));
        }
        // Standing still is always safe.
        assert!(!motion_unsafe(&near, 0.0, 1.5, dt, r, m, look));
    }

    #[test]
    fn a_surface_ahead_within_reach_is_unsafe() {
        // Rotate the wall scan by −90°: the wall y = 0.3 becomes x = 0.3, straight ahead.
        let mut s = wall(0.3);
        for a in s.angles.iter_mut() {
            *a -= std::f64::consts::FRAC_PI_2;
        }
        assert!(motion_unsafe(&s, 0.3, 0.0, 0.1, 0.2, 0.04, 0.1));
        // Backing away from it is not.
        assert!(!motion_unsafe(&s, -0.3, 0.0, 0.1, 0.2, 0.04, 0.1));
    }
    #[test]
    fn escape_backs_a_cornered_robot_away_from_the_wall() {
        // Robot 0.23 m from the right wall (clearance 0.03 after its radius), facing it.
        let world = World::from_json(
            r#"{"name": "box", "bounds": [0, 0, 4, 3], "landmarks": [
                {"id": 1, "x": 1.0, "y": 1.0, "radius": 0.1},
                {"id": 2, "x": 1.0, "y": 2.0, "radius": 0.1},
                {"id": 3, "x": 2.0, "y": 2.5, "radius": 0.1}],
                "obstacles": [], "start": {"x": 3.77, "y": 1.5, "theta": 0.0}}"#,
        )
        .unwrap();
        let params = ExploreParams::default();
        let mut lp = Loop::new(&world, &params, 3).unwrap();
        let before = lp.sim.pose();
        // Driving on towards the wall is refused by the reactive check...
        let r = world.robot.radius;
        let (m, look, dt) = (params.safety_margin, params.safety_lookahead, params.sim.dt);
        assert!(motion_unsafe(&lp.last_scan, 0.2, 0.0, dt, r, m, look));
        // ...but the recovery turns away and drives off.
        let driven = lp.escape(&world.robot).unwrap();
        let after = lp.sim.pose();
        assert!(driven >= 0.9 * params.escape_distance, "drove {driven}");
        assert!(after.x < before.x - 0.2, "{before:?} -> {after:?}");
        assert_eq!(lp.sim.collisions(), 0);
        assert_eq!(
            crate::sim::audit_collisions(&world, lp.sim.trajectory()).len(),
            0
        );
        // Nothing to escape from: no scan return at all (an empty scan).
        lp.last_scan.ranges.iter_mut().for_each(|r| *r = None);
        assert_eq!(lp.escape(&world.robot).unwrap(), 0.0);
    }
}
