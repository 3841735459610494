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

mod cycle;
mod events;
mod memory;
mod params;
mod policy;
mod safety;

pub use cycle::{CycleInput, CycleOutput, Motion, Status, Velocity};
pub use events::{DecisionEvent, ExplorerObserver, NoObserver, ReplanReason, StopReason};
pub use memory::{FailedGoal, GoalMemory};
pub use params::{ExplorerParams, ExplorerSetup, MAX_CYCLE_MOTION, RobotModel, SensorModel};

pub use policy::{
    DecisionContext, FrontierGoal, FrontierGoals, FrontierPolicy, GoalKind, LazyReach, NbvPolicy,
    Outcome, Plan, Policy, PolicyKind, PrepareContext, RandomPolicy,
};
pub use safety::{motion_unsafe, remaining_path};

use std::cell::LazyCell;
use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

use nalgebra::Matrix3;
use qmap::qualmap::QualMap;
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use topo_graph::coverage::CoverageGrid;
use topo_graph::cspace::ClearanceGrid;
use topo_graph::prm::Prm;
use topo_graph::scan::{RangeScan, match_scan};
use topo_graph::surfaces::{KnownMap, SurfaceMap};
use topo_graph::{DiscChecker, ObstacleSet, Point, ValidityChecker};

use crate::belief::{Belief, Observation};
use crate::error::PlannerError;
use crate::geom::{Pose2, wrap_angle};
use crate::pursuit::{PurePursuit, PursuitStatus};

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
        crate::error::check_range("setup.sensor.fov_deg", s.fov_deg, 1e-3, 360.0)?;
        crate::error::check_range("setup.sensor.max_range", s.max_range, 1e-3, 1e4)?;
        crate::error::check_range(
            "setup.sensor.azimuth_noise_deg",
            s.azimuth_noise_deg,
            0.0,
            180.0,
        )?;
        crate::error::check_range("setup.sensor.range_noise", s.range_noise, 0.0, 100.0)?;

        let mut bp = params.belief.clone();
        bp.sensor.azimuth_noise_deg = s.azimuth_noise_deg.max(1e-4_f64.to_degrees());
        bp.sensor.range_noise = s.range_noise.max(1e-4);
        bp.sensor.max_range = s.max_range;
        bp.sensor.fov_deg = s.fov_deg;
        let belief = Belief::new(
            st,
            Matrix3::from_diagonal(&nalgebra::Vector3::new(1e-6, 1e-6, 1e-6)),
            bp,
        )?;
        // The robot knows its sensor's noise: the qualitative map assumes the same
        // (unless told otherwise).
        let mut qp = params.qualmap;
        if qp.noise_from_sensor {
            qp.azimuth_noise_deg = s.azimuth_noise_deg;
            qp.range_noise = s.range_noise.max(1e-4);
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
    /// The map's answer for any canonical triplet of landmarks seen, with the metric
    /// belief ([`QualMap::query_with`]): the kept estimate, else the filter's
    /// classification, else a composition on demand. `None` when nothing answers.
    ///
    /// # Errors
    /// A [`PlannerError::Qmap`] for a triplet that is not canonical.
    pub fn query(
        &self,
        id: [u32; 3],
    ) -> Result<Option<(qmap::dist::Dist, qmap::qualmap::Source)>, PlannerError> {
        Ok(self.qualmap.query_with(id, Some(&self.belief))?)
    }
    /// Propagate the qualitative map now (composition to unseen triplets), e.g. before
    /// reading it back at the end of a run.
    ///
    /// # Errors
    /// A [`PlannerError::Qmap`] from the propagation.
    pub fn propagate(&mut self) -> Result<(), PlannerError> {
        self.qualmap.propagate_complete(&self.belief)?;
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

    /// The timed part of a decision after the known obstacles: the roadmap's repair, the
    /// propagation beside the policy's preparation, then the policy's decision.
    /// `O(propagation + decision)`.
    fn decision_core(
        &mut self,
        known: &ObstacleSet,
        checker: &DiscChecker<'_>,
        here: Pose2,
    ) -> Result<Outcome, PlannerError> {
        let plan_radius = self.plan_radius();
        let r = self.setup.robot.radius;
        {
            let full = DiscChecker::new(known, plan_radius)?;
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
        // The qualitative map propagates while the policy prepares what does not read it
        // (the nbv policy's candidate views); the result is the same as one after the
        // other.
        {
            let keyframes = self.qualmap.keyframes().to_vec();
            let prm = self
                .prm
                .as_mut()
                .ok_or_else(|| PlannerError::invalid("prm", "roadmap missing"))?;
            let mut pctx = PrepareContext {
                pose: here,
                belief: &self.belief,
                keyframes: &keyframes,
                coverage: &self.coverage,
                obstacles: known,
                checker,
                prm,
                memory: &self.memory,
                bounds: self.setup.bounds,
                params: &self.params,
            };
            let (qualmap, belief, policy) = (&mut self.qualmap, &self.belief, &mut self.policy);
            let (propagated, prepared) = rayon::join(
                || qualmap.propagate_in_loop(belief),
                || policy.prepare(&mut pctx),
            );
            propagated?;
            prepared?;
        }
        let cylinders = self.cylinders();
        let reach_radius = self.params.reach_radius(r);
        // Computed on first use only: the nbv policy needs it just for its frontier
        // fallback and for goals the roadmap does not reach.
        let clearance = &self.clearance;
        let reach: LazyReach<'_> = LazyCell::new(Box::new(move || {
            clearance.reach(
                Point::new(here.x, here.y),
                reach_radius,
                &cylinders,
                reach_radius + 0.2,
                plan_radius + 0.2,
            )
        }));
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
                obstacles: known,
                checker,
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
        drop(reach);
        Ok(outcome)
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
        // The rest runs on a worker of rayon's pool (from outside the pool, `rayon::scope`
        // runs its closure there): the decision's many parallel steps then share their
        // work between the workers directly, instead of each being handed over from this
        // thread and back.
        let outcome = rayon::scope(|_| self.decision_core(&known, &checker, here))?;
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
