//! **The exploration core**: a per-cycle state machine that a host drives.
//!
//! Each cycle the host hands [`Explorer::step`] what its robot sensed — odometry (for
//! the built-in EKF) or its own pose estimate, landmark detections (bearing, and range
//! where the sensor gives one) and a range scan — and gets back a velocity command and a
//! [`Status`]: driving, recovering, waiting for the host (suggest-only mode), or
//! `Done(StopReason)`. A new goal and path, with the [`ReplanReason`], come in
//! [`CycleOutput::replanned`] and [`Explorer::plan`]. The core never sees the world's
//! truth: scoring is the host's business, through an [`ExplorerObserver`].
//!
//! **What one cycle does.**
//! 1. *Ingest.* Odometry drives the EKF prediction (or the host's pose replaces it), the
//!    detections its update ([`crate::belief`]). Every `scan_every` cycles the scan,
//!    placed with the pose estimate, updates the known obstacle surfaces
//!    ([`topo_graph::surfaces`]), the coverage grid ([`topo_graph::coverage`]) and the
//!    clearance grid ([`topo_graph::cspace`]). Every `keyframe_distance` metres (or
//!    `keyframe_rotation` radians) the detections become a keyframe of the qualitative
//!    map ([`qmap::qualmap`]: views pooled per canonical triplet, solved jointly).
//! 2. *Check the current goal.* Re-plan when new surfaces block the rest of the path,
//!    when `replan_period` seconds have passed, when the robot moved less than
//!    `stuck_distance` in `stuck_time` seconds, or when it came no closer to the goal for
//!    `progress_timeout` seconds (the last two blacklist the goal).
//! 3. *Decide* when needed: budgets first (decisions, cycles); then recovery — after
//!    `escape_after` blocked decisions in a row without progress, turn away from the
//!    nearest scan return and drive `escape_distance` before planning again (move_base
//!    style); then the qualitative map is propagated, the roadmap repaired where surfaces
//!    changed, reachability computed on the clearance grid, and the [`Policy`] picks a
//!    goal and path, or says why to stop.
//! 4. *Drive.* Regulated pure pursuit ([`crate::pursuit`]) on the path, guarded by a
//!    reactive check on the latest scan ([`motion_unsafe`]); three refused cycles in a row
//!    blacklist the goal. A goal reached a second time joins the failed goals: what it
//!    promised did not materialise.
//!
//! **Completeness.** No policy stops while a reachable frontier remains (the nbv policy
//! falls back to the nearest frontier when no viewpoint carries gain): the run ends when
//! no reachable frontier is left and nothing is left to gain ([`StopReason::Complete`]),
//! when every reachable frontier is blacklisted, on a budget (which one is named), or
//! when the host asks. "Every triplet of the landmarks seen is known" is never a reason:
//! the unseen part of the world may hold more landmarks. The default budgets scale with
//! the map's area ([`ExplorerParams::budget`]).
//!
//! **Suggest-only mode** (`suggest_only`): the core decides goals but does not drive; the
//! command is always zero, the host's own stack drives to [`Explorer::plan`], and the
//! core re-plans when the pose comes within `goal_tolerance` of the goal, on the period,
//! when the host reports the goal failed ([`Explorer::fail_goal`]) or asks
//! ([`Explorer::request_replan`]).
//!
//! ```
//! use planner::Pose2;
//! use planner::explorer::{CycleInput, Explorer, ExplorerParams, ExplorerSetup, Motion, PolicyKind, Status};
//! use topo_graph::scan::{MatchParams, RangeScan, match_scan};
//!
//! let setup = ExplorerSetup { bounds: [0.0, 0.0, 8.0, 6.0], start: Pose2::new(1.0, 1.0, 0.0), ..Default::default() };
//! let params = ExplorerParams::default();
//! let mut ex = Explorer::new(setup, params.clone(), PolicyKind::Frontier.build(&params), 0).unwrap();
//! // An empty room as the scanner sees it: nothing within range in any direction.
//! let scan = RangeScan { angles: (0..90).map(|k| k as f64 * 0.0698).collect(), ranges: vec![None; 90], max_range: 2.0 };
//! let out = ex.step(CycleInput { motion: Motion::None, observations: &[], scan: Some(&scan), dt: 0.1 }).unwrap();
//! assert!(matches!(out.status, Status::Driving) || matches!(out.status, Status::Done(_)));
//! assert!(out.replanned.is_some());
//! ```

mod policy;
mod safety;

pub use policy::{
    DecisionContext, FrontierGoal, FrontierGoals, FrontierPolicy, GoalKind, NbvPolicy, Outcome,
    Plan, Policy, PolicyKind, RandomPolicy,
};
pub use safety::{motion_unsafe, remaining_path};

use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

use nalgebra::Matrix3;
use qmap::qualmap::{QualMap, QualMapParams};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use topo_graph::coverage::CoverageGrid;
use topo_graph::cspace::ClearanceGrid;
use topo_graph::prm::{Prm, PrmParams};
use topo_graph::scan::{MatchParams, RangeScan, match_scan};
use topo_graph::surfaces::{KnownMap, SurfaceMap, SurfaceParams};
use topo_graph::{DiscChecker, ObstacleSet, Point, ValidityChecker};

use crate::belief::{Belief, BeliefParams, Observation, Odometry};
use crate::error::PlannerError;
use crate::geom::{Pose2, wrap_angle};
use crate::nbv::NbvParams;
use crate::pursuit::{PurePursuit, PursuitParams, PursuitStatus};

/// The robot's body and limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotModel {
    /// Disc radius (m).
    pub radius: f64,
    /// Largest forward speed (m/s).
    pub max_speed: f64,
    /// Largest yaw rate (rad/s).
    pub max_yaw_rate: f64,
}

impl Default for RobotModel {
    fn default() -> Self {
        RobotModel {
            radius: 0.2,
            max_speed: 0.5,
            max_yaw_rate: 1.5,
        }
    }
}

/// Largest odometry one cycle may report, in metres and in radians: a larger one is a
/// fault of the host (units, wiring), refused as bad input.
pub const MAX_CYCLE_MOTION: f64 = 1000.0;

/// The landmark camera as the core models it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorModel {
    /// Field of view (rad, 2π = omnidirectional).
    pub fov: f64,
    /// Detection range (m).
    pub max_range: f64,
    /// Azimuth noise (standard deviation, rad).
    pub azimuth_noise: f64,
    /// Range noise (standard deviation, m).
    pub range_noise: f64,
}

impl Default for SensorModel {
    fn default() -> Self {
        SensorModel {
            fov: std::f64::consts::TAU,
            max_range: 6.0,
            azimuth_noise: 1f64.to_radians(),
            range_noise: 0.02,
        }
    }
}

/// What the core is told once: the map's extent, the start and the robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExplorerSetup {
    /// The map frame's extent `[xmin, ymin, xmax, ymax]` (m).
    pub bounds: [f64; 4],
    /// Start pose (the map frame's origin of the EKF).
    pub start: Pose2,
    /// The robot.
    pub robot: RobotModel,
    /// The camera.
    pub sensor: SensorModel,
}

impl Default for ExplorerSetup {
    fn default() -> Self {
        ExplorerSetup {
            bounds: [0.0, 0.0, 10.0, 10.0],
            start: Pose2::new(1.0, 1.0, 0.0),
            robot: RobotModel::default(),
            sensor: SensorModel::default(),
        }
    }
}

/// Parameters of the core.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExplorerParams {
    /// Budget of planning decisions; `None` derives it from the map's area
    /// ([`ExplorerParams::budget`]).
    pub max_steps: Option<usize>,
    /// Budget of cycles; `None` derives it from the map's area.
    pub max_ticks: Option<usize>,
    /// Distance between keyframes of the qualitative map (m).
    pub keyframe_distance: f64,
    /// Rotation between keyframes (rad).
    pub keyframe_rotation: f64,
    /// Cycles between scans integrated into the known surfaces and coverage.
    pub scan_every: usize,
    /// Re-plan at least this often (s).
    pub replan_period: f64,
    /// Re-plan (and blacklist the goal) when the robot moved less than `stuck_distance`
    /// in `stuck_time` seconds.
    pub stuck_time: f64,
    /// See `stuck_time` (m).
    pub stuck_distance: f64,
    /// Re-plan (and blacklist the goal) when the robot came no closer than
    /// `stuck_distance` to the goal for this long (s).
    pub progress_timeout: f64,
    /// Extra clearance added to the robot radius when planning (m).
    pub inflation: f64,
    /// Reactive safety margin on scan returns (m).
    pub safety_margin: f64,
    /// Look-ahead of the safety check beyond this cycle's motion (m).
    pub safety_lookahead: f64,
    /// Recovery: after this many decisions in a row that ended blocked with the robot
    /// moving less than `escape_distance`, back away from the nearest scan return before
    /// the next decision (0 turns recovery off).
    pub escape_after: usize,
    /// Recovery: distance to drive away (m).
    pub escape_distance: f64,
    /// Recovery: driving speed (m/s).
    pub escape_speed: f64,
    /// Recovery: cycles at most.
    pub escape_ticks: usize,
    /// Radius assumed for the landmark cylinders in the known map (m).
    pub landmark_radius: f64,
    /// The built-in EKF's noise models (the sensor fields are replaced by the
    /// [`SensorModel`]).
    pub belief: BeliefParams,
    /// Qualitative-map parameters.
    pub qualmap: QualMapParams,
    /// Surface-extraction parameters.
    pub surfaces: SurfaceParams,
    /// Keep the known obstacles in `topo_graph::tfg` (true) or in [`SurfaceMap`] (false).
    pub use_tfg: bool,
    /// Correct the pose by matching each integrated scan against the known surfaces
    /// (`topo_graph::scan::match_scan`), as an EKF pose update, before the scan is added.
    pub scan_matching: bool,
    /// Scan-matching parameters.
    pub scan_match: MatchParams,
    /// Roadmap parameters (its seed is replaced by the run seed).
    pub prm: PrmParams,
    /// Pure-pursuit parameters (speed limits are taken from the robot).
    pub pursuit: PursuitParams,
    /// Coverage-grid cell (m).
    pub coverage_cell: f64,
    /// Clearance-grid cell for reachability (m).
    pub reach_cell: f64,
    /// Reachability (and the paths the clearance grid gives) keeps the robot's own radius
    /// plus this margin (at least half a grid cell plus 1 cm) clear of known obstacles:
    /// a gap the robot can pass is reachable even where the inflated planning disc does
    /// not fit (m).
    pub reach_margin: f64,
    /// A frontier cell is moved to the nearest reachable cell within this distance (m).
    pub frontier_search: f64,
    /// Smallest frontier cluster (cells).
    pub frontier_min_cells: usize,
    /// Goals within this distance of a failed goal are skipped (m).
    pub failed_goal_radius: f64,
    /// A goal reached again within `failed_goal_radius` of an earlier reached goal joins
    /// the failed goals.
    pub fail_revisited_goals: bool,
    /// Failures at one place (within `failed_goal_radius`) after which it is blacklisted
    /// for good; before that it is only avoided while other goals exist.
    pub blacklist_after: usize,
    /// Random policy: samples drawn per decision.
    pub random_samples: usize,
    /// NBV policy: viewpoints with less total expected gain are not goals (the nearest
    /// frontier is explored instead).
    pub nbv_min_gain: f64,
    /// NBV policy: the planner's parameters (its robot radius and report length are set
    /// by the core).
    pub nbv: NbvParams,
    /// Suggest goals only; the host drives (see the module documentation).
    pub suggest_only: bool,
    /// Suggest-only mode: the goal counts as reached within this distance (m).
    pub goal_tolerance: f64,
}

impl Default for ExplorerParams {
    fn default() -> Self {
        ExplorerParams {
            max_steps: None,
            max_ticks: None,
            keyframe_distance: 0.4,
            keyframe_rotation: 0.6,
            scan_every: 5,
            replan_period: 30.0,
            stuck_time: 8.0,
            stuck_distance: 0.15,
            progress_timeout: 40.0,
            inflation: 0.12,
            safety_margin: 0.04,
            safety_lookahead: 0.1,
            escape_after: 2,
            escape_distance: 0.3,
            escape_speed: 0.15,
            escape_ticks: 80,
            landmark_radius: 0.15,
            belief: BeliefParams::default(),
            qualmap: QualMapParams::default(),
            surfaces: SurfaceParams::default(),
            use_tfg: false,
            scan_matching: true,
            scan_match: MatchParams::default(),
            prm: PrmParams {
                samples: 500,
                ..PrmParams::default()
            },
            pursuit: PursuitParams::default(),
            coverage_cell: 0.25,
            reach_cell: 0.1,
            reach_margin: 0.06,
            frontier_search: 0.6,
            frontier_min_cells: 4,
            failed_goal_radius: 0.6,
            fail_revisited_goals: true,
            blacklist_after: 3,
            random_samples: 40,
            nbv_min_gain: 0.05,
            nbv: NbvParams::default(),
            suggest_only: false,
            goal_tolerance: 0.3,
        }
    }
}

impl ExplorerParams {
    /// The decision and cycle budgets for a map of extent `bounds`: the explicit
    /// `max_steps` / `max_ticks`, or else derived from the area A (m²): decisions
    /// max(40, ⌈A / 1.5⌉), cycles max(12 000, ⌈60 · A⌉).
    pub fn budget(&self, bounds: [f64; 4]) -> (usize, usize) {
        let area = ((bounds[2] - bounds[0]) * (bounds[3] - bounds[1])).max(0.0);
        let steps = self
            .max_steps
            .unwrap_or_else(|| ((area / 1.5).ceil() as usize).max(40));
        let ticks = self
            .max_ticks
            .unwrap_or_else(|| ((area * 60.0).ceil() as usize).max(12_000));
        (steps, ticks)
    }

    /// The disc radius reachability uses for a robot of `radius`: `radius` plus
    /// max(`reach_margin`, `reach_cell`/2 + 0.01).
    pub fn reach_radius(&self, radius: f64) -> f64 {
        radius + self.reach_margin.max(0.5 * self.reach_cell + 0.01)
    }

    /// The clearance a clearance-grid path keeps (exactly, between cell centres):
    /// [`ExplorerParams::reach_radius`] less half a cell, which is more than `radius`.
    pub fn reach_slack(&self, radius: f64) -> f64 {
        self.reach_radius(radius) - 0.5 * self.reach_cell
    }

    /// Check every field's range, the nested ones included (named `qualmap.<field>`,
    /// `nbv.<field>`, `prm.<field>`, `pursuit.<field>`).
    ///
    /// # Errors
    /// [`PlannerError::InvalidParam`] / [`PlannerError::NonFinite`] naming the first bad field.
    pub fn validate(&self) -> Result<(), PlannerError> {
        use crate::error::{check_count, check_range, within};
        if let Some(n) = self.max_steps {
            check_count("max_steps", n, 1, 1_000_000)?;
        }
        if let Some(n) = self.max_ticks {
            check_count("max_ticks", n, 1, 1_000_000_000)?;
        }
        check_count("scan_every", self.scan_every, 1, 10_000)?;
        check_count("escape_ticks", self.escape_ticks, 0, 10_000)?;
        check_count("escape_after", self.escape_after, 0, 1_000)?;
        check_count("frontier_min_cells", self.frontier_min_cells, 1, 1_000_000)?;
        check_count("random_samples", self.random_samples, 1, 1_000_000)?;
        check_count("blacklist_after", self.blacklist_after, 1, 1_000)?;
        for (f, v) in [
            ("keyframe_distance", self.keyframe_distance),
            ("keyframe_rotation", self.keyframe_rotation),
            ("replan_period", self.replan_period),
            ("stuck_time", self.stuck_time),
            ("progress_timeout", self.progress_timeout),
            ("goal_tolerance", self.goal_tolerance),
        ] {
            check_range(f, v, 1e-9, f64::INFINITY)?;
        }
        check_range("escape_distance", self.escape_distance, 1e-9, 100.0)?;
        check_range("escape_speed", self.escape_speed, 1e-9, 100.0)?;
        check_range("coverage_cell", self.coverage_cell, 0.01, 10.0)?;
        check_range("reach_cell", self.reach_cell, 0.02, 1.0)?;
        // Lengths are bounded (100 m) as well: grid and search loops scale with them.
        for (f, v) in [
            ("inflation", self.inflation),
            ("safety_margin", self.safety_margin),
            ("safety_lookahead", self.safety_lookahead),
            ("stuck_distance", self.stuck_distance),
            ("failed_goal_radius", self.failed_goal_radius),
            ("frontier_search", self.frontier_search),
            ("reach_margin", self.reach_margin),
        ] {
            check_range(f, v, 0.0, 100.0)?;
        }
        check_range("landmark_radius", self.landmark_radius, 1e-3, 100.0)?;
        check_range("nbv_min_gain", self.nbv_min_gain, 0.0, f64::INFINITY)?;
        self.qualmap.validate()?;
        self.nbv.validate().map_err(|e| within("nbv", e))?;
        self.prm
            .validate()
            .map_err(|e| crate::error::topo_within("prm", e))?;
        self.pursuit.validate().map_err(|e| within("pursuit", e))?;
        self.scan_match
            .validate()
            .map_err(|e| crate::error::topo_within("scan_match", e))?;
        self.surfaces
            .validate()
            .map_err(|e| crate::error::topo_within("surfaces", e))?;
        self.belief.validate().map_err(|e| within("belief", e))?;
        // Fields of the nested structs that the core sets itself: a value given for them
        // would be silently replaced, so only their defaults are accepted.
        let nbv = NbvParams::default();
        let pursuit = PursuitParams::default();
        let qualmap = QualMapParams::default();
        let from_sensor = self.qualmap.noise_from_sensor;
        let derived: [(&str, bool, &str); 9] = [
            (
                "nbv.prm",
                self.nbv.prm == nbv.prm,
                "the core's roadmap is `prm`",
            ),
            (
                "nbv.robot_radius",
                self.nbv.robot_radius == nbv.robot_radius,
                "the core uses the robot's radius",
            ),
            (
                "nbv.report_top",
                self.nbv.report_top == nbv.report_top,
                "the core scores every candidate",
            ),
            (
                "prm.seed",
                self.prm.seed == PrmParams::default().seed,
                "the core seeds the roadmap with the run's seed",
            ),
            (
                "pursuit.max_speed",
                self.pursuit.max_speed == pursuit.max_speed,
                "the core takes it from the robot model",
            ),
            (
                "pursuit.max_yaw_rate",
                self.pursuit.max_yaw_rate == pursuit.max_yaw_rate,
                "the core takes it from the robot model",
            ),
            (
                "belief.sensor",
                self.belief.sensor == crate::belief::SensorNoise::default(),
                "the core takes it from the sensor model",
            ),
            (
                "qualmap.azimuth_noise_deg",
                !from_sensor || self.qualmap.azimuth_noise_deg == qualmap.azimuth_noise_deg,
                "qualmap.noise_from_sensor is on: the sensor's noise is used",
            ),
            (
                "qualmap.range_noise_m",
                !from_sensor || self.qualmap.range_noise_m == qualmap.range_noise_m,
                "qualmap.noise_from_sensor is on: the sensor's noise is used",
            ),
        ];
        for (field, default, why) in derived {
            if !default {
                return Err(PlannerError::invalid(
                    field,
                    format!("is not read ({why}); leave it out of the parameters"),
                ));
            }
        }
        Ok(())
    }
}

/// Why the core stopped. Every variant has a stable code ([`StopReason::code`], written
/// to run records) and a human message (`Display`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "code", rename_all = "snake_case")]
#[non_exhaustive]
pub enum StopReason {
    /// `decision_budget`: the budget of planning decisions is spent.
    DecisionBudget {
        /// The budget.
        decisions: usize,
    },
    /// `cycle_budget`: the budget of cycles is spent.
    CycleBudget {
        /// The budget.
        cycles: usize,
    },
    /// `complete`: no reachable frontier is left and no viewpoint carries gain.
    Complete,
    /// `frontiers_blacklisted`: frontiers remain, but every reachable one lies near a goal
    /// that failed before.
    FrontiersBlacklisted {
        /// How many frontier clusters are blacklisted.
        frontiers: usize,
    },
    /// `host_request`: the host asked the core to stop.
    HostRequest,
}

impl StopReason {
    /// Every code, in documentation order.
    pub const CODES: [&'static str; 5] = [
        "decision_budget",
        "cycle_budget",
        "complete",
        "frontiers_blacklisted",
        "host_request",
    ];

    /// The stable code of this reason.
    pub fn code(&self) -> &'static str {
        match self {
            StopReason::DecisionBudget { .. } => "decision_budget",
            StopReason::CycleBudget { .. } => "cycle_budget",
            StopReason::Complete => "complete",
            StopReason::FrontiersBlacklisted { .. } => "frontiers_blacklisted",
            StopReason::HostRequest => "host_request",
        }
    }
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StopReason::DecisionBudget { decisions } => {
                write!(
                    f,
                    "decision budget reached ({decisions} planning decisions)"
                )
            }
            StopReason::CycleBudget { cycles } => {
                write!(f, "cycle budget reached ({cycles} cycles)")
            }
            StopReason::Complete => write!(
                f,
                "exploration complete: no reachable frontier left and no viewpoint with expected gain"
            ),
            StopReason::FrontiersBlacklisted { frontiers } => write!(
                f,
                "every reachable frontier ({frontiers}) lies near a goal that failed before"
            ),
            StopReason::HostRequest => write!(f, "the host asked to stop"),
        }
    }
}

/// Why the core planned a new goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum ReplanReason {
    /// The first decision.
    Start,
    /// The goal was reached.
    GoalReached,
    /// New surfaces block the rest of the path.
    PathBlocked,
    /// The reactive check on the scan refused the motion three cycles in a row.
    SafetyStop,
    /// `replan_period` passed.
    Period,
    /// The robot barely moved for `stuck_time`.
    Stuck,
    /// The robot came no closer to the goal for `progress_timeout`.
    NoProgress,
    /// A recovery manoeuvre ended.
    Recovered,
    /// The host reported the goal failed.
    GoalFailed,
    /// The host asked for a new goal.
    HostRequest,
}

impl ReplanReason {
    /// The stable code (as serialised).
    pub fn code(self) -> &'static str {
        match self {
            ReplanReason::Start => "start",
            ReplanReason::GoalReached => "goal_reached",
            ReplanReason::PathBlocked => "path_blocked",
            ReplanReason::SafetyStop => "safety_stop",
            ReplanReason::Period => "period",
            ReplanReason::Stuck => "stuck",
            ReplanReason::NoProgress => "no_progress",
            ReplanReason::Recovered => "recovered",
            ReplanReason::GoalFailed => "goal_failed",
            ReplanReason::HostRequest => "host_request",
        }
    }
}

impl std::fmt::Display for ReplanReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.code())
    }
}

/// How the robot moved since the last cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Motion {
    /// Nothing to report (the first cycle, or a host without odometry this cycle).
    None,
    /// Odometry for the built-in EKF.
    Odometry(Odometry),
    /// The host's own pose estimate and covariance (replaces the EKF pose).
    Pose(Pose2, Matrix3<f64>),
}

/// One cycle's input.
#[derive(Debug, Clone, Copy)]
pub struct CycleInput<'a> {
    /// Motion since the last cycle.
    pub motion: Motion,
    /// Landmark detections of this cycle.
    pub observations: &'a [Observation],
    /// This cycle's range scan, if any.
    pub scan: Option<&'a RangeScan>,
    /// Cycle time (s).
    pub dt: f64,
}

/// A velocity command.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Velocity {
    /// Forward speed (m/s).
    pub v: f64,
    /// Yaw rate (rad/s).
    pub omega: f64,
}

/// What the core is doing after a cycle.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// Driving to the goal of [`Explorer::plan`].
    Driving,
    /// Backing away from a surface before planning again.
    Recovering,
    /// Suggest-only mode: a goal is out, the host drives.
    Waiting,
    /// Finished.
    Done(StopReason),
}

/// One cycle's output.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleOutput {
    /// The command to execute until the next cycle.
    pub command: Velocity,
    /// What the core is doing.
    pub status: Status,
    /// Set when a new goal was planned this cycle (the last reason if several).
    pub replanned: Option<ReplanReason>,
}

/// One planning decision as reported to an observer.
#[derive(Debug, Clone, PartialEq)]
pub struct DecisionEvent {
    /// Decisions so far, this one included.
    pub index: usize,
    /// The decision budget in force.
    pub budget: usize,
    /// Core time (s, the sum of `dt`).
    pub t: f64,
    /// Cycle count.
    pub cycle: usize,
    /// Why it was made.
    pub reason: ReplanReason,
    /// The plan, or `None` when the policy stopped.
    pub plan: Option<Plan>,
    /// Wall time of the decision (ms).
    pub planning_ms: f64,
}

/// Hooks a host can attach to the core (factrs-style observers): called after every
/// planning decision and once at the stop.
pub trait ExplorerObserver {
    /// After a decision; `explorer` shows the state it was made on.
    fn on_decision(&mut self, explorer: &Explorer, event: &DecisionEvent) {
        let _ = (explorer, event);
    }
    /// When the core stops.
    fn on_stop(&mut self, explorer: &Explorer, reason: &StopReason) {
        let _ = (explorer, reason);
    }
}

/// An observer that does nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;
impl ExplorerObserver for NoObserver {}

/// A place where goals failed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FailedGoal {
    /// Where (the first failed goal there).
    pub position: [f64; 2],
    /// Failures within `failed_goal_radius` of it.
    pub count: usize,
    /// The decision count at the last failure.
    pub decision: usize,
}

/// Failed and reached goals: the blacklist and the revisit memory.
///
/// A place whose goal failed (blocked, stuck, no progress, revisited, or reported by the
/// host) is avoided while other goals exist; after `blacklist_after` failures there it
/// is blacklisted for good. Frontier goals fall back to the places avoided but not yet
/// blacklisted before the core reports [`StopReason::FrontiersBlacklisted`].
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GoalMemory {
    /// Places where goals failed.
    pub failed: Vec<FailedGoal>,
    /// Goals reached.
    pub reached: Vec<[f64; 2]>,
}

impl GoalMemory {
    /// Record a failure at `g` (merged with a place within `radius`). `O(failed)`.
    pub fn fail(&mut self, g: [f64; 2], radius: f64, decision: usize) {
        match self
            .failed
            .iter_mut()
            .find(|f| (f.position[0] - g[0]).hypot(f.position[1] - g[1]) < radius)
        {
            Some(f) => {
                f.count += 1;
                f.decision = decision;
            }
            None => self.failed.push(FailedGoal {
                position: g,
                count: 1,
                decision,
            }),
        }
    }

    /// Whether `g` lies within `radius` of a place where a goal failed at least
    /// `min_count` times. `O(failed)`.
    pub fn is_failed(&self, g: [f64; 2], radius: f64, min_count: usize) -> bool {
        self.failed.iter().any(|f| {
            f.count >= min_count && (f.position[0] - g[0]).hypot(f.position[1] - g[1]) < radius
        })
    }
}

#[derive(Debug, Clone)]
struct Drive {
    t_start: f64,
    anchor: (f64, Pose2),
    progress: (f64, f64),
    blocked_ticks: usize,
    radius: f64,
}

#[derive(Debug, Clone)]
struct Escape {
    start: Pose2,
    target: f64,
    ticks: usize,
}

#[derive(Debug, Clone)]
enum Phase {
    Idle,
    Driving(Drive),
    Escaping(Escape),
    Waiting { t_start: f64 },
    Done(StopReason),
}

/// The exploration core (see the module documentation).
pub struct Explorer {
    params: ExplorerParams,
    setup: ExplorerSetup,
    policy: Box<dyn Policy>,
    belief: Belief,
    qualmap: QualMap,
    coverage: CoverageGrid,
    surfaces: KnownMap,
    clearance: ClearanceGrid,
    prm: Option<Prm>,
    pursuit: PurePursuit,
    last_scan: Option<RangeScan>,
    last_key: Pose2,
    last_obs: Vec<Observation>,
    changed: Vec<(Point, Point)>,
    seen: BTreeSet<u32>,
    rng: ChaCha8Rng,
    seed: u64,
    memory: GoalMemory,
    cycles: usize,
    time: f64,
    odometer: f64,
    decisions: usize,
    budget: (usize, usize),
    phase: Phase,
    plan: Option<Plan>,
    blocked_streak: usize,
    decision_odometer: f64,
    pending: Option<ReplanReason>,
    stop_requested: bool,
    last_dt: f64,
    started: bool,
}

impl std::fmt::Debug for Explorer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Explorer")
            .field("policy", &self.policy.name())
            .field("cycles", &self.cycles)
            .field("decisions", &self.decisions)
            .field("phase", &self.phase)
            .finish_non_exhaustive()
    }
}

fn pt(p: [f64; 2]) -> Point {
    Point::new(p[0], p[1])
}

impl Explorer {
    /// A core for the map `setup`, with `params`, driven by `policy`; `seed` seeds every
    /// random draw (roadmap, estimators, policy).
    ///
    /// # Errors
    /// [`PlannerError::InvalidParam`] / [`PlannerError::NonFinite`] naming a bad parameter or
    /// setup field.
    pub fn new(
        setup: ExplorerSetup,
        params: ExplorerParams,
        policy: Box<dyn Policy>,
        seed: u64,
    ) -> Result<Explorer, PlannerError> {
        params.validate()?;
        let b = setup.bounds;
        crate::error::check_finite("setup.bounds", &b)?;
        if b[2] <= b[0] || b[3] <= b[1] {
            return Err(PlannerError::invalid(
                "setup.bounds",
                "must be [xmin, ymin, xmax, ymax] with xmax > xmin, ymax > ymin",
            ));
        }
        let st = setup.start;
        crate::error::check_finite("setup.start", &[st.x, st.y, st.theta])?;
        let r = setup.robot;
        crate::error::check_range("setup.robot.radius", r.radius, 1e-3, 10.0)?;
        crate::error::check_range("setup.robot.max_speed", r.max_speed, 1e-3, 100.0)?;
        crate::error::check_range("setup.robot.max_yaw_rate", r.max_yaw_rate, 1e-3, 100.0)?;
        let s = setup.sensor;
        crate::error::check_range("setup.sensor.fov", s.fov, 1e-3, std::f64::consts::TAU)?;
        crate::error::check_range("setup.sensor.max_range", s.max_range, 1e-3, 1e4)?;
        crate::error::check_range("setup.sensor.azimuth_noise", s.azimuth_noise, 0.0, 1.0)?;
        crate::error::check_range("setup.sensor.range_noise", s.range_noise, 0.0, 100.0)?;

        let mut bp = params.belief.clone();
        bp.sensor.bearing_sigma = s.azimuth_noise.max(1e-4);
        bp.sensor.range_sigma = s.range_noise.max(1e-4);
        bp.sensor.max_range = s.max_range;
        bp.sensor.fov = s.fov;
        let belief = Belief::new(
            st,
            Matrix3::from_diagonal(&nalgebra::Vector3::new(1e-6, 1e-6, 1e-6)),
            bp,
        )?;
        // The robot knows its sensor's noise: the qualitative map assumes the same
        // (unless told otherwise).
        let mut qp = params.qualmap;
        if qp.noise_from_sensor {
            qp.azimuth_noise_deg = s.azimuth_noise.to_degrees();
            qp.range_noise_m = s.range_noise.max(1e-4);
        }
        let mut pp = params.pursuit.clone();
        pp.max_speed = r.max_speed;
        pp.max_yaw_rate = r.max_yaw_rate;
        let pursuit = PurePursuit::new(pp)?;
        let surfaces = if params.use_tfg {
            let t = topo_graph::tfg::Tfg::new(Default::default())?;
            KnownMap::Tfg(Box::new(t), ObstacleSet::new())
        } else {
            KnownMap::Surfaces(SurfaceMap::new(params.surfaces))
        };
        let cap = (r.radius + params.inflation).max(params.reach_radius(r.radius)) + 0.3;
        let clearance = ClearanceGrid::new(b, params.reach_cell, cap)?;
        let budget = params.budget(b);
        Ok(Explorer {
            qualmap: QualMap::new(qp, seed)?,
            coverage: CoverageGrid::new(b, params.coverage_cell),
            surfaces,
            clearance,
            prm: None,
            pursuit,
            last_scan: None,
            last_key: st,
            last_obs: Vec::new(),
            changed: Vec::new(),
            seen: BTreeSet::new(),
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x005E_ED0F_901C),
            seed,
            memory: GoalMemory::default(),
            cycles: 0,
            time: 0.0,
            odometer: 0.0,
            decisions: 0,
            budget,
            phase: Phase::Idle,
            plan: None,
            blocked_streak: 0,
            decision_odometer: 0.0,
            pending: None,
            stop_requested: false,
            last_dt: 0.1,
            started: false,
            belief,
            policy,
            params,
            setup,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &ExplorerParams {
        &self.params
    }
    /// The setup.
    pub fn setup(&self) -> &ExplorerSetup {
        &self.setup
    }
    /// The policy's name.
    pub fn policy_name(&self) -> &str {
        self.policy.name()
    }
    /// The metric belief.
    pub fn belief(&self) -> &Belief {
        &self.belief
    }
    /// The qualitative map.
    pub fn qualmap(&self) -> &QualMap {
        &self.qualmap
    }
    /// Propagate the qualitative map now (composition to unseen triplets), e.g. before
    /// reading it back at the end of a run.
    ///
    /// # Errors
    /// A [`PlannerError::Qmap`] from the propagation.
    pub fn propagate(&mut self) -> Result<(), PlannerError> {
        self.qualmap.propagate_in_loop(&self.belief)?;
        Ok(())
    }
    /// The coverage grid.
    pub fn coverage(&self) -> &CoverageGrid {
        &self.coverage
    }
    /// The known obstacle surfaces.
    pub fn surfaces(&self) -> &KnownMap {
        &self.surfaces
    }
    /// Landmarks detected so far.
    pub fn landmarks_seen(&self) -> &BTreeSet<u32> {
        &self.seen
    }
    /// The current goal and path, if any.
    pub fn plan(&self) -> Option<&Plan> {
        self.plan.as_ref()
    }
    /// Failed and reached goals.
    pub fn memory(&self) -> &GoalMemory {
        &self.memory
    }
    /// Planning decisions so far.
    pub fn decisions(&self) -> usize {
        self.decisions
    }
    /// The decision and cycle budgets in force.
    pub fn budget(&self) -> (usize, usize) {
        self.budget
    }
    /// Cycles so far.
    pub fn cycles(&self) -> usize {
        self.cycles
    }
    /// Core time (s).
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Why the core stopped, once it has.
    pub fn stop_reason(&self) -> Option<&StopReason> {
        match &self.phase {
            Phase::Done(r) => Some(r),
            _ => None,
        }
    }

    /// Ask the core to stop at the next cycle ([`StopReason::HostRequest`]).
    pub fn request_stop(&mut self) {
        self.stop_requested = true;
    }
    /// Ask for a new goal at the next cycle.
    pub fn request_replan(&mut self) {
        self.pending = Some(ReplanReason::HostRequest);
    }
    /// The host's stack could not reach the current goal: blacklist it and plan anew at
    /// the next cycle.
    pub fn fail_goal(&mut self) {
        if let Some(p) = &self.plan {
            let g = p.goal;
            self.fail(g);
        }
        self.pending = Some(ReplanReason::GoalFailed);
    }

    /// The known obstacles: surfaces plus the landmark cylinders at their estimates.
    ///
    /// # Errors
    /// A [`PlannerError::Topo`] from building the set.
    pub fn known_obstacles(&self) -> Result<ObstacleSet, PlannerError> {
        Ok(self.surfaces.obstacle_set(&self.cylinders())?)
    }

    fn cylinders(&self) -> Vec<([f64; 2], f64)> {
        self.belief
            .landmarks()
            .into_iter()
            .map(|(_, p)| (p, self.params.landmark_radius))
            .collect()
    }

    fn plan_radius(&self) -> f64 {
        self.setup.robot.radius + self.params.inflation
    }

    /// One cycle with no observer; see [`Explorer::step_observed`].
    ///
    /// # Errors
    /// As [`Explorer::step_observed`].
    pub fn step(&mut self, input: CycleInput<'_>) -> Result<CycleOutput, PlannerError> {
        self.step_observed(input, &mut NoObserver)
    }

    /// One cycle (see the module documentation): ingest, check, decide if needed,
    /// command. Once done, every further call returns the same `Done`.
    /// `O(EKF update + scan + decision)`.
    ///
    /// # Errors
    /// [`PlannerError::NonFinite`] / [`PlannerError::InvalidParam`] naming a bad input field;
    /// faults of the layers below.
    pub fn step_observed(
        &mut self,
        input: CycleInput<'_>,
        observer: &mut dyn ExplorerObserver,
    ) -> Result<CycleOutput, PlannerError> {
        if let Phase::Done(r) = &self.phase {
            return Ok(CycleOutput {
                command: Velocity::default(),
                status: Status::Done(r.clone()),
                replanned: None,
            });
        }
        self.ingest(&input)?;
        let mut replanned = None;
        if self.stop_requested {
            return self.finish(StopReason::HostRequest, observer);
        }
        // The cycle budget is checked at decisions; a hard bound of twice the budget (at
        // least budget + 1000) ends a run that never decides again (a vanishing `dt`:
        // neither time nor the robot advances, so no re-plan trigger fires).
        let (_, max_ticks) = self.budget;
        if self.cycles >= max_ticks.saturating_add(max_ticks.max(1000)) {
            return self.finish(StopReason::CycleBudget { cycles: max_ticks }, observer);
        }
        // Check the current goal.
        let mut need: Option<ReplanReason> = self.pending.take();
        match self.phase.clone() {
            Phase::Idle => need = need.or(Some(ReplanReason::Start)),
            Phase::Escaping(esc) => {
                if let Some(cmd) = self.escape_command(&esc)? {
                    if let Phase::Escaping(e) = &mut self.phase {
                        e.ticks += 1;
                    }
                    return Ok(CycleOutput {
                        command: cmd,
                        status: Status::Recovering,
                        replanned: None,
                    });
                }
                need = need.or(Some(ReplanReason::Recovered));
            }
            Phase::Driving(drive) => {
                if need.is_none() {
                    need = self.check_drive(&drive, input.dt)?;
                }
            }
            Phase::Waiting { t_start } => {
                if need.is_none() {
                    let here = self.belief.pose().xy();
                    if let Some(p) = &self.plan
                        && (p.goal[0] - here[0]).hypot(p.goal[1] - here[1])
                            <= self.params.goal_tolerance
                    {
                        self.arrived(p.goal);
                        need = Some(ReplanReason::GoalReached);
                    } else if self.time - t_start >= self.params.replan_period {
                        need = Some(ReplanReason::Period);
                    }
                }
            }
            Phase::Done(_) => {}
        }
        // Decide and command; an arrival right after a decision decides again (bounded).
        for _ in 0..4 {
            if let Some(reason) = need.take() {
                match self.decide(reason, observer)? {
                    DecideResult::Planned => replanned = Some(reason),
                    DecideResult::Escaping => {
                        let Phase::Escaping(esc) = self.phase.clone() else {
                            break;
                        };
                        if let Some(cmd) = self.escape_command(&esc)? {
                            if let Phase::Escaping(e) = &mut self.phase {
                                e.ticks += 1;
                            }
                            return Ok(CycleOutput {
                                command: cmd,
                                status: Status::Recovering,
                                replanned,
                            });
                        }
                        need = Some(ReplanReason::Recovered);
                        continue;
                    }
                    DecideResult::Stopped(r) => {
                        return Ok(CycleOutput {
                            command: Velocity::default(),
                            status: Status::Done(r),
                            replanned,
                        });
                    }
                }
            }
            if self.params.suggest_only {
                return Ok(CycleOutput {
                    command: Velocity::default(),
                    status: Status::Waiting,
                    replanned,
                });
            }
            match self.drive_command(input.dt)? {
                DriveResult::Command(c) => {
                    return Ok(CycleOutput {
                        command: c,
                        status: Status::Driving,
                        replanned,
                    });
                }
                DriveResult::Replan(r) => need = Some(r),
            }
        }
        Ok(CycleOutput {
            command: Velocity::default(),
            status: Status::Driving,
            replanned,
        })
    }

    fn finish(
        &mut self,
        reason: StopReason,
        observer: &mut dyn ExplorerObserver,
    ) -> Result<CycleOutput, PlannerError> {
        self.phase = Phase::Done(reason.clone());
        self.pursuit.clear();
        observer.on_stop(self, &reason);
        Ok(CycleOutput {
            command: Velocity::default(),
            status: Status::Done(reason),
            replanned: None,
        })
    }

    fn ingest(&mut self, input: &CycleInput<'_>) -> Result<(), PlannerError> {
        if !(input.dt.is_finite() && input.dt > 0.0) {
            return Err(PlannerError::invalid("dt", "must be positive and finite"));
        }
        if let Motion::Odometry(o) = input.motion {
            crate::error::check_finite("odometry", &[o.ds, o.dtheta])?;
            // One cycle's motion: anything beyond this is a unit or wiring fault of the
            // host, not a motion (the filter's covariance would overflow).
            if o.ds.abs() > MAX_CYCLE_MOTION || o.dtheta.abs() > MAX_CYCLE_MOTION {
                return Err(PlannerError::invalid(
                    "odometry",
                    format!(
                        "one cycle's motion must be within {MAX_CYCLE_MOTION} m and \
                         {MAX_CYCLE_MOTION} rad (got ds {}, dtheta {})",
                        o.ds, o.dtheta
                    ),
                ));
            }
        }
        self.last_dt = input.dt;
        let first = !self.started;
        self.started = true;
        if !first {
            self.cycles += 1;
            self.time += input.dt;
        }
        match input.motion {
            Motion::None => {}
            Motion::Odometry(o) => {
                self.odometer += o.ds.abs();
                self.belief.predict(o)?;
            }
            Motion::Pose(p, c) => {
                let before = self.belief.pose();
                self.belief.set_host_pose(p, c)?;
                self.odometer += (p.x - before.x).hypot(p.y - before.y);
            }
        }
        for (i, o) in input.observations.iter().enumerate() {
            if !o.bearing.is_finite() {
                return Err(PlannerError::NonFinite {
                    field: format!("observations[{i}].bearing"),
                });
            }
            if let Some(r) = o.range
                && !(r.is_finite() && r >= 0.0)
            {
                return Err(PlannerError::invalid(
                    format!("observations[{i}].range"),
                    "must be finite and non-negative",
                ));
            }
        }
        self.belief.update(input.observations)?;
        for o in input.observations {
            self.seen.insert(o.id);
        }
        self.last_obs = input.observations.to_vec();
        let mut fresh = false;
        if let Some(scan) = input.scan {
            scan.validate()?;
            self.last_scan = Some(scan.clone());
            if self.cycles.is_multiple_of(self.params.scan_every) {
                fresh = self.integrate_scan()?;
            }
        }
        if first {
            self.keyframe()?;
        } else {
            self.keyframe_if_due()?;
        }
        if fresh
            && let Phase::Driving(_) = self.phase
            && self.path_blocked()?
        {
            self.pending = self.pending.or(Some(ReplanReason::PathBlocked));
        }
        Ok(())
    }

    /// The scan into the surfaces, coverage and clearance grid; whether surfaces changed.
    fn integrate_scan(&mut self) -> Result<bool, PlannerError> {
        let Some(scan) = &self.last_scan else {
            return Ok(false);
        };
        if self.params.scan_matching {
            let p = self.belief.pose();
            let set = self.surfaces.surface_set();
            if let Some(m) = match_scan(set, [p.x, p.y, p.theta], scan, &self.params.scan_match) {
                let c = m.covariance;
                let cov = Matrix3::new(
                    c[0][0], c[0][1], c[0][2], c[1][0], c[1][1], c[1][2], c[2][0], c[2][1], c[2][2],
                );
                // A rejected (gated) or ill-conditioned match leaves the pose alone.
                let _ = self
                    .belief
                    .update_pose(Pose2::new(m.pose[0], m.pose[1], m.pose[2]), cov);
            }
        }
        let p = self.belief.pose();
        let pose = [p.x, p.y, p.theta];
        self.coverage.integrate(pose, scan);
        let boxes = self.surfaces.integrate(pose, scan)?;
        if boxes.is_empty() {
            return Ok(false);
        }
        let set = self.surfaces.obstacle_set(&[])?;
        self.clearance.update(&set, &boxes);
        self.changed.extend(boxes);
        Ok(true)
    }

    /// New surfaces: is the rest of the path still free? Checked with no more clearance
    /// than the path was planned with (a decision next to a wall plans with a shrunk
    /// disc), and shrunk to the robot's own clearance where it now sits closer than that.
    fn path_blocked(&self) -> Result<bool, PlannerError> {
        let Phase::Driving(d) = &self.phase else {
            return Ok(false);
        };
        let known = self.known_obstacles()?;
        let pose = self.belief.pose();
        let here = known.distance(pt(pose.xy()));
        let r = self.setup.robot.radius;
        let mut check = (r + 0.5 * self.params.inflation).min(d.radius);
        if here.is_finite() && here < check + 0.01 {
            check = (here - 0.01).clamp(0.5 * r, check);
        }
        let checker = DiscChecker::new(&known, check)?;
        let rest = remaining_path(self.pursuit.path(), pose.xy());
        Ok(!rest
            .windows(2)
            .all(|w| checker.motion_valid(pt(w[0]), pt(w[1]))))
    }

    fn keyframe_if_due(&mut self) -> Result<(), PlannerError> {
        let pose = self.belief.pose();
        let moved = (pose.x - self.last_key.x).hypot(pose.y - self.last_key.y);
        let turned = wrap_angle(pose.theta - self.last_key.theta).abs();
        if moved >= self.params.keyframe_distance || turned >= self.params.keyframe_rotation {
            self.keyframe()?;
        }
        Ok(())
    }

    fn keyframe(&mut self) -> Result<(), PlannerError> {
        let az: BTreeMap<u32, f64> = self.last_obs.iter().map(|b| (b.id, b.bearing)).collect();
        let p = self.belief.pose();
        let c = self.belief.pose_covariance();
        let cov = [
            [c[(0, 0)], c[(0, 1)], c[(0, 2)]],
            [c[(1, 0)], c[(1, 1)], c[(1, 2)]],
            [c[(2, 0)], c[(2, 1)], c[(2, 2)]],
        ];
        let ranges: BTreeMap<u32, f64> = self
            .last_obs
            .iter()
            .filter_map(|b| b.range.map(|r| (b.id, r)))
            .collect();
        self.qualmap
            .add_keyframe_with_covariance([p.x, p.y, p.theta], cov, &az, &ranges)?;
        self.last_key = p;
        Ok(())
    }

    fn check_drive(&mut self, d: &Drive, _dt: f64) -> Result<Option<ReplanReason>, PlannerError> {
        let now = self.time;
        let pose = self.belief.pose();
        if now - d.t_start >= self.params.replan_period {
            return Ok(Some(ReplanReason::Period));
        }
        let goal = self.plan.as_ref().map(|p| p.goal);
        if now - d.anchor.0 >= self.params.stuck_time {
            let moved = (pose.x - d.anchor.1.x).hypot(pose.y - d.anchor.1.y);
            if moved < self.params.stuck_distance {
                if let Some(g) = goal {
                    self.fail(g);
                }
                return Ok(Some(ReplanReason::Stuck));
            }
            if let Phase::Driving(dd) = &mut self.phase {
                dd.anchor = (now, pose);
            }
        }
        if let Some(g) = goal {
            let dist = (g[0] - pose.x).hypot(g[1] - pose.y);
            let (best, since) = d.progress;
            if dist < best - self.params.stuck_distance {
                if let Phase::Driving(dd) = &mut self.phase {
                    dd.progress = (dist, now);
                }
            } else if now - since >= self.params.progress_timeout {
                self.fail(g);
                return Ok(Some(ReplanReason::NoProgress));
            }
        }
        Ok(None)
    }

    fn fail(&mut self, g: [f64; 2]) {
        self.memory
            .fail(g, self.params.failed_goal_radius, self.decisions);
    }

    fn arrived(&mut self, g: [f64; 2]) {
        let r = self.params.failed_goal_radius;
        if self.params.fail_revisited_goals
            && self
                .memory
                .reached
                .iter()
                .any(|q| (q[0] - g[0]).hypot(q[1] - g[1]) < r)
        {
            self.fail(g);
        }
        self.memory.reached.push(g);
    }

    fn drive_command(&mut self, dt: f64) -> Result<DriveResult, PlannerError> {
        let est = self.belief.pose();
        let r = self.setup.robot.radius;
        let cmd = {
            let known = &self.surfaces;
            let clearance = |p: [f64; 2]| known.distance(pt(p)) - r;
            self.pursuit.step(est, dt, &clearance)?
        };
        if cmd.status == PursuitStatus::Arrived || cmd.status == PursuitStatus::Idle {
            if let Some(p) = &self.plan {
                let g = p.goal;
                self.arrived(g);
            }
            return Ok(DriveResult::Replan(ReplanReason::GoalReached));
        }
        let (mut v, omega) = (cmd.v, cmd.omega);
        let unsafe_motion = self.last_scan.as_ref().is_some_and(|s| {
            motion_unsafe(
                s,
                v,
                omega,
                dt,
                r,
                self.params.safety_margin,
                self.params.safety_lookahead,
            )
        });
        if unsafe_motion {
            v = 0.0;
            let mut give_up = false;
            if let Phase::Driving(d) = &mut self.phase {
                d.blocked_ticks += 1;
                give_up = d.blocked_ticks >= 3;
            }
            if give_up {
                if let Some(p) = &self.plan {
                    let g = p.goal;
                    self.fail(g);
                }
                // Make sure the surfaces that stopped us reach the roadmap.
                self.integrate_scan()?;
                return Ok(DriveResult::Replan(ReplanReason::SafetyStop));
            }
        } else if let Phase::Driving(d) = &mut self.phase {
            d.blocked_ticks = 0;
        }
        Ok(DriveResult::Command(Velocity { v, omega }))
    }

    /// The next recovery command, or `None` when the manoeuvre is over.
    fn escape_command(&mut self, e: &Escape) -> Result<Option<Velocity>, PlannerError> {
        let est = self.belief.pose();
        let p = &self.params;
        if e.ticks >= p.escape_ticks
            || (est.x - e.start.x).hypot(est.y - e.start.y) >= p.escape_distance
        {
            return Ok(None);
        }
        let err = wrap_angle(e.target - est.theta);
        let yaw = self.setup.robot.max_yaw_rate;
        let omega = (2.0 * err).clamp(-yaw, yaw);
        let v = if err.abs() > 0.25 {
            0.0
        } else {
            p.escape_speed
        };
        let dt = self.last_dt;
        if self.last_scan.as_ref().is_some_and(|s| {
            motion_unsafe(
                s,
                v,
                omega,
                dt,
                self.setup.robot.radius,
                p.safety_margin,
                p.safety_lookahead,
            )
        }) {
            return Ok(None);
        }
        Ok(Some(Velocity { v, omega }))
    }

    fn start_escape(&mut self) -> bool {
        let Some(scan) = &self.last_scan else {
            return false;
        };
        let Some((ang, _)) = scan
            .angles
            .iter()
            .zip(&scan.ranges)
            .filter_map(|(a, r)| r.map(|r| (*a, r)))
            .min_by(|x, y| x.1.total_cmp(&y.1))
        else {
            return false;
        };
        let start = self.belief.pose();
        self.phase = Phase::Escaping(Escape {
            start,
            target: wrap_angle(start.theta + ang + std::f64::consts::PI),
            ticks: 0,
        });
        self.pursuit.clear();
        true
    }

    fn decide(
        &mut self,
        reason: ReplanReason,
        observer: &mut dyn ExplorerObserver,
    ) -> Result<DecideResult, PlannerError> {
        let (max_steps, max_ticks) = self.budget;
        if self.decisions >= max_steps {
            let r = StopReason::DecisionBudget {
                decisions: max_steps,
            };
            self.finish(r.clone(), observer)?;
            return Ok(DecideResult::Stopped(r));
        }
        if self.cycles >= max_ticks {
            let r = StopReason::CycleBudget { cycles: max_ticks };
            self.finish(r.clone(), observer)?;
            return Ok(DecideResult::Stopped(r));
        }
        // Recover from a spot where paths keep being refused.
        if reason != ReplanReason::Recovered {
            let driven = self.odometer - self.decision_odometer;
            let blocked = matches!(reason, ReplanReason::PathBlocked | ReplanReason::SafetyStop);
            self.blocked_streak = if blocked && driven < self.params.escape_distance {
                self.blocked_streak + 1
            } else {
                0
            };
            if !self.params.suggest_only
                && self.params.escape_after > 0
                && self.blocked_streak >= self.params.escape_after
            {
                self.blocked_streak = 0;
                if self.start_escape() {
                    return Ok(DecideResult::Escaping);
                }
            }
        }
        self.decision_odometer = self.odometer;
        let t0 = Instant::now();
        self.qualmap.propagate_in_loop(&self.belief)?;
        let known = self.known_obstacles()?;
        let plan_radius = self.plan_radius();
        let r = self.setup.robot.radius;
        // When the robot itself sits closer than the planning disc to a known surface
        // (e.g. in a doorway), shrink the disc for this decision so the start can join
        // the roadmap (the safety check still guards the motion).
        let here = self.belief.pose();
        let clear = known.distance(Point::new(here.x, here.y));
        let radius = if clear.is_finite() && clear < plan_radius + 0.01 {
            (clear - 0.01).clamp(0.5 * r, plan_radius)
        } else {
            plan_radius
        };
        let checker = DiscChecker::new(&known, radius)?;
        {
            let full = DiscChecker::new(&known, plan_radius)?;
            match self.prm.as_mut() {
                None => {
                    let b = self.setup.bounds;
                    let mut pp = self.params.prm.clone();
                    pp.seed = self.seed;
                    self.prm = Some(Prm::build(
                        &full,
                        Point::new(b[0], b[1]),
                        Point::new(b[2], b[3]),
                        pp,
                    )?);
                }
                Some(prm) => {
                    let changed = std::mem::take(&mut self.changed);
                    prm.repair(&full, &changed, plan_radius);
                }
            }
        }
        self.changed.clear();
        let cylinders = self.cylinders();
        let reach_radius = self.params.reach_radius(r);
        let reach = self.clearance.reach(
            Point::new(here.x, here.y),
            reach_radius,
            &cylinders,
            reach_radius + 0.2,
            plan_radius + 0.2,
        );
        let outcome = {
            let prm = self
                .prm
                .as_mut()
                .ok_or_else(|| PlannerError::invalid("prm", "roadmap missing"))?;
            let mut ctx = DecisionContext {
                pose: here,
                belief: &self.belief,
                qualmap: &self.qualmap,
                coverage: &self.coverage,
                obstacles: &known,
                checker: &checker,
                prm,
                reach: &reach,
                memory: &self.memory,
                robot: self.setup.robot,
                sensor: self.setup.sensor,
                bounds: self.setup.bounds,
                rng: &mut self.rng,
                params: &self.params,
            };
            self.policy.decide(&mut ctx)?
        };
        let ms = t0.elapsed().as_secs_f64() * 1000.0;
        self.decisions += 1;
        let (plan, stop) = match outcome {
            Outcome::Goal(mut p) => {
                if p.path.is_empty() {
                    p.path.push(p.goal);
                }
                (Some(p), None)
            }
            Outcome::Stop(r) => (None, Some(r)),
        };
        let event = DecisionEvent {
            index: self.decisions,
            budget: max_steps,
            t: self.time,
            cycle: self.cycles,
            reason,
            plan: plan.clone(),
            planning_ms: ms,
        };
        self.plan = plan;
        observer.on_decision(self, &event);
        let Some(plan) = &self.plan else {
            let reason = stop.unwrap_or(StopReason::Complete);
            self.finish(reason.clone(), observer)?;
            return Ok(DecideResult::Stopped(reason));
        };
        if self.params.suggest_only {
            self.phase = Phase::Waiting { t_start: self.time };
        } else {
            self.pursuit.set_path(&plan.path)?;
            // A clearance-grid path may pass where the decision's disc does not fit: the
            // fresh-surface re-check then uses the clearance it was planned with.
            let valid = plan
                .path
                .windows(2)
                .all(|w| checker.motion_valid(pt(w[0]), pt(w[1])));
            let radius = if valid {
                radius
            } else {
                self.params.reach_slack(r).min(radius)
            };
            let g = plan.goal;
            let dist = (g[0] - here.x).hypot(g[1] - here.y);
            self.phase = Phase::Driving(Drive {
                t_start: self.time,
                anchor: (self.time, here),
                progress: (dist, self.time),
                blocked_ticks: 0,
                radius,
            });
        }
        Ok(DecideResult::Planned)
    }
}

enum DecideResult {
    Planned,
    Escaping,
    Stopped(StopReason),
}

enum DriveResult {
    Command(Velocity),
    Replan(ReplanReason),
}
