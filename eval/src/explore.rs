//! The simulator as a host of the exploration core, and scoring through an observer.
//!
//! The core (`planner::explorer::Explorer`) is what a navigation stack embeds; this
//! module is a thin host for it, the same loop `examples/nbv_embed.rs` writes by hand:
//! every simulator tick it hands the core the odometry of the last tick, the camera's
//! detections and the range scan, and executes the velocity command it gets back, until
//! the core says it is done. The core never sees the world; the truth is used only by
//! the [`Scorer`], an `ExplorerObserver` that scores the qualitative map against the
//! world's true triplet states at every planning decision (the `steps` of the run
//! record) and reports progress.

use std::collections::BTreeMap;
use std::time::Instant;

use planner::PlannerError;
use planner::belief::{Observation, Odometry as BeliefOdometry};
use planner::explorer::{
    CycleInput, DecisionEvent, Explorer, ExplorerObserver, ExplorerParams, ExplorerSetup, Motion,
    RobotModel, SensorModel, Status, StopReason,
};
pub use planner::explorer::{Policy, PolicyKind};
use qmap::edc::State;
use qmap::error::QmapError;
use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::record::{
    FinalScore, PlanningMs, RunRecord, StepRecord, canonical_triplets, score_estimates, truth_table,
};
use crate::sim::{BearingObs, Command, Sim, SimParams};
use crate::world::World;

/// Parameters of a simulated exploration: the core's (at the top level, as in a params
/// file: `{"qualmap": {...}, "nbv": {...}, "max_steps": 60}`) and the simulator's (`sim`).
///
/// Deserialisation is strict at every depth: an unknown field or a value of the wrong
/// type is an error naming its full path (`qualmap.typo_field`, `sim.dt`). The core's
/// fields are not a serde `flatten` (which would silently drop unknown keys and the
/// paths of nested errors) but an explicit split: `sim` goes to [`SimParams`], every
/// other key to [`ExplorerParams`], both deserialised with their paths tracked.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct ExploreParams {
    /// The exploration core's parameters.
    #[serde(flatten)]
    pub core: ExplorerParams,
    /// Simulator parameters.
    pub sim: SimParams,
}

impl<'de> Deserialize<'de> for ExploreParams {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error as _;
        let mut map = serde_json::Map::<String, serde_json::Value>::deserialize(d)?;
        let sim = match map.remove("sim") {
            Some(v) => {
                crate::params::from_value_at::<SimParams>(v, "sim").map_err(D::Error::custom)?
            }
            None => SimParams::default(),
        };
        let core =
            crate::params::from_value_at::<ExplorerParams>(serde_json::Value::Object(map), "")
                .map_err(D::Error::custom)?;
        Ok(ExploreParams { core, sim })
    }
}

/// A planner-side parameter error as an [`EvalError`] naming the field.
pub fn param_error(e: PlannerError) -> EvalError {
    match e {
        PlannerError::InvalidParam { field, reason }
        | PlannerError::Qmap(QmapError::InvalidParam { field, reason }) => {
            EvalError::InvalidParam { field, reason }
        }
        PlannerError::NonFinite { field } | PlannerError::Qmap(QmapError::NonFinite { field }) => {
            EvalError::NonFinite { field }
        }
        other => EvalError::from(other),
    }
}

impl ExploreParams {
    /// Check every field (the core's, named as in the params file, and the simulator's).
    ///
    /// # Errors
    /// [`EvalError::InvalidParam`] naming the first bad field.
    pub fn validate(&self) -> Result<(), EvalError> {
        self.core.validate().map_err(param_error)?;
        if self.core.belief.odometry != planner::belief::OdometryNoise::default() {
            return Err(EvalError::param(
                "belief.odometry",
                "is not read in a simulated run (the filter's odometry model is the simulator's, `sim.odom`); leave it out of the parameters",
            ));
        }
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

/// The core's view of a world: bounds, start, robot and camera (no obstacles, no
/// landmarks: those it must sense).
pub fn setup_for(world: &World) -> ExplorerSetup {
    let st = world.start;
    let s = world.sensor;
    ExplorerSetup {
        bounds: world.bounds,
        start: planner::Pose2::new(st.x, st.y, st.theta),
        robot: RobotModel {
            radius: world.robot.radius,
            max_speed: world.robot.max_speed,
            max_yaw_rate: world.robot.max_yaw_rate,
        },
        sensor: SensorModel {
            fov_deg: s.fov_deg,
            max_range: s.max_range,
            azimuth_noise_deg: s.azimuth_noise_deg,
            range_noise: s.range_noise,
        },
    }
}

/// The core's parameters for a simulated run: the EKF's odometry model is the
/// simulator's (the robot knows its odometry noise).
pub fn core_params(params: &ExploreParams) -> ExplorerParams {
    let mut core = params.core.clone();
    let o = params.sim.odom;
    core.belief.odometry.trans_per_m = o.trans_per_m;
    core.belief.odometry.trans_per_rad = o.trans_per_rad;
    core.belief.odometry.rot_per_rad = o.rot_per_rad;
    core.belief.odometry.rot_per_m = o.rot_per_m;
    core
}

/// Camera detections as the core's observations.
pub fn observations(obs: &[BearingObs]) -> Vec<Observation> {
    obs.iter()
        .map(|b| Observation {
            id: b.id,
            bearing: b.azimuth,
            range: b.range,
        })
        .collect()
}

/// Scores the map at every decision against the truth (the host's business, never the
/// core's) and reports progress.
pub struct Scorer<'a> {
    truth: &'a BTreeMap<[u32; 3], State>,
    /// Simulated time at the current cycle (s).
    pub t: f64,
    /// Simulator tick at the current cycle.
    pub tick: usize,
    /// True metres driven at the current cycle.
    pub path_length: f64,
    /// One record per decision.
    pub steps: Vec<StepRecord>,
    /// Planning wall times (ms).
    pub planning: Vec<f64>,
    /// The first scoring error, if any (observers cannot fail).
    pub error: Option<EvalError>,
    progress: &'a mut dyn FnMut(&Progress),
}

impl<'a> Scorer<'a> {
    /// A scorer against `truth` calling `progress` after every decision.
    pub fn new(
        truth: &'a BTreeMap<[u32; 3], State>,
        progress: &'a mut dyn FnMut(&Progress),
    ) -> Self {
        Scorer {
            truth,
            t: 0.0,
            tick: 0,
            path_length: 0.0,
            steps: Vec::new(),
            planning: Vec::new(),
            error: None,
            progress,
        }
    }
}

impl ExplorerObserver for Scorer<'_> {
    fn on_decision(&mut self, ex: &Explorer, ev: &DecisionEvent) {
        let sc = match score_estimates(self.truth, &ex.qualmap().estimates()) {
            Ok(s) => s,
            Err(e) => {
                self.error.get_or_insert(e);
                FinalScore::default()
            }
        };
        self.planning.push(ev.planning_ms);
        self.steps.push(StepRecord {
            t: self.t,
            tick: self.tick,
            path_length: self.path_length,
            landmarks_observed: ex.landmarks_seen().len(),
            triplets_estimated: sc.triplets_estimated,
            triplets_observed: sc.triplets_observed,
            mean_isc: sc.mean_isc,
            map_accuracy: sc.map_accuracy,
            goal: ev.plan.as_ref().map(|p| p.goal),
            score: ev.plan.as_ref().map(|p| p.score),
            reason: ev.reason.code().to_string(),
            planning_ms: ev.planning_ms,
        });
        (self.progress)(&Progress {
            step: ev.index,
            max_steps: ev.budget,
            t: self.t,
            path_length: self.path_length,
            landmarks_observed: ex.landmarks_seen().len(),
            mean_isc: sc.mean_isc,
        });
    }
}

/// Run one closed-loop exploration of `world` with `policy` and `seed`; `progress` is
/// called after every planning decision. The record's `elapsed_ms` is the run's wall
/// time. Deterministic for a given world, policy, seed and parameters (apart from the
/// `_ms` timings).
///
/// # Errors
/// [`EvalError::InvalidParam`] / [`EvalError::InvalidWorld`] for bad input; a fault of
/// the core.
pub fn run_exploration(
    world: &World,
    policy: PolicyKind,
    seed: u64,
    params: &ExploreParams,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunRecord, EvalError> {
    run_with_policy(world, policy.build(&params.core), seed, params, progress)
}

/// [`run_exploration`] with any [`Policy`] implementation.
///
/// # Errors
/// As [`run_exploration`].
pub fn run_with_policy(
    world: &World,
    policy: Box<dyn Policy>,
    seed: u64,
    params: &ExploreParams,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunRecord, EvalError> {
    explore_with_map(world, policy, seed, params, progress).map(|(rec, _)| rec)
}

/// The robot's own map at the end of a run: what it scanned and the surfaces it
/// extracted, in the map frame (its estimates, not the truth).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotMap {
    /// The map frame's extent.
    pub bounds: [f64; 4],
    /// Coverage-grid cell (m).
    pub cell: f64,
    /// Centres of the cells a beam passed through.
    pub free_cells: Vec<[f64; 2]>,
    /// Known obstacle surfaces.
    pub segments: Vec<([f64; 2], [f64; 2])>,
    /// Landmark cylinders at their estimates `(centre, radius)`.
    pub landmarks: Vec<([f64; 2], f64)>,
}

/// Drive `ex` with `sim` until the core stops: each cycle the simulator's landmark
/// detections and scan go in (after `before(sim, observer)`), the observer sees the
/// core's decisions, `after(observer)` may end the run with an error, and the command
/// moves the simulated robot, whose odometry is the next cycle's motion. The core ends a
/// run by twice its cycle budget at the latest; running past that is a fault. Returns
/// why it stopped. `O(cycles)` core steps.
pub(crate) fn drive<O: ExplorerObserver>(
    sim: &mut Sim,
    ex: &mut Explorer,
    observer: &mut O,
    dt: f64,
    mut before: impl FnMut(&Sim, &mut O),
    mut after: impl FnMut(&mut O) -> Result<(), EvalError>,
) -> Result<StopReason, EvalError> {
    let (_, max_cycles) = ex.budget();
    let mut motion = Motion::None;
    loop {
        let obs = observations(&sim.observe_landmarks());
        let scan = sim.scan();
        before(sim, observer);
        let out = ex.step_observed(
            CycleInput {
                motion,
                observations: &obs,
                scan: Some(&scan),
                dt,
            },
            observer,
        )?;
        after(observer)?;
        if let Status::Done(r) = out.status {
            return Ok(r);
        }
        if sim.ticks() > max_cycles.saturating_mul(2).saturating_add(10_000) {
            return Err(EvalError::Upstream(
                "the core kept running past its cycle budget".into(),
            ));
        }
        let step = sim.step(Command {
            v: out.command.v,
            omega: out.command.omega,
        });
        motion = Motion::Odometry(BeliefOdometry {
            ds: step.odometry.ds,
            dtheta: step.odometry.dtheta,
        });
    }
}

/// [`run_with_policy`], also returning the robot's own map.
///
/// # Errors
/// As [`run_exploration`].
pub fn explore_with_map(
    world: &World,
    policy: Box<dyn Policy>,
    seed: u64,
    params: &ExploreParams,
    progress: &mut dyn FnMut(&Progress),
) -> Result<(RunRecord, RobotMap), EvalError> {
    params.validate()?;
    world.validate()?;
    let started = Instant::now();
    let name = policy.name().to_string();
    let mut sim = Sim::new(world, params.sim, seed)?;
    let mut ex =
        Explorer::new(setup_for(world), core_params(params), policy, seed).map_err(param_error)?;
    let truth = truth_table(world)?;
    let mut scorer = Scorer::new(&truth, progress);
    let stop = drive(
        &mut sim,
        &mut ex,
        &mut scorer,
        params.sim.dt,
        |sim, scorer| {
            scorer.t = sim.time();
            scorer.tick = sim.ticks();
            scorer.path_length = sim.path_length();
        },
        |scorer| scorer.error.take().map_or(Ok(()), Err),
    )?;
    ex.propagate()?;
    let estimates = ex.qualmap().estimates();
    let final_score = score_estimates(&truth, &estimates)?;
    let mut anchors = crate::record::Anchors::default();
    // The anchors: the same map's predictions by the metric belief alone and by
    // composition alone (the seed's map), on the same views.
    for (prediction, slot) in [
        (qmap::qualmap::Prediction::Metric, &mut anchors.metric_only),
        (
            qmap::qualmap::Prediction::Composition,
            &mut anchors.composition_only,
        ),
    ] {
        let est = ex.qualmap().estimates_with(prediction, ex.belief())?;
        *slot = score_estimates(&truth, &est)?.predicted;
    }
    debug_assert_eq!(final_score.triplets_total, canonical_triplets(world).len());
    let trajectory: Vec<[f64; 3]> = sim
        .trajectory()
        .iter()
        .map(|p| [p.x, p.y, p.theta])
        .collect();
    let robot_map = RobotMap {
        bounds: world.bounds,
        cell: params.core.coverage_cell,
        free_cells: ex.coverage().free_cells(),
        segments: ex.surfaces().edges().iter().map(|e| (e.a, e.b)).collect(),
        landmarks: ex
            .belief()
            .landmarks()
            .into_iter()
            .map(|(_, p)| (p, params.core.landmark_radius))
            .collect(),
    };
    let record = RunRecord {
        world: world.name.clone(),
        policy: name,
        seed,
        dt: params.sim.dt,
        ticks: sim.ticks(),
        trajectory,
        collisions: sim.collisions(),
        path_length: sim.path_length(),
        landmarks_observed: ex.landmarks_seen().iter().copied().collect(),
        estimates,
        final_score,
        planning_ms: PlanningMs::from_samples(&scorer.planning),
        steps: std::mem::take(&mut scorer.steps),
        stop_reason: stop.code().to_string(),
        stop_detail: stop.to_string(),
        tfg_edges: ex.surfaces().edges(),
        tfg_vertices: ex.surfaces().vertex_count(),
        elapsed_ms: started.elapsed().as_secs_f64() * 1000.0,
        anchors,
    };
    Ok((record, robot_map))
}

/// Which landmark measurements the robot's camera gives (`--sensor`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum SensorMode {
    /// Bearing and range to every landmark seen (a depth camera; the default).
    #[default]
    RangeBearing,
    /// Bearings only, as from a monocular camera: no range is used anywhere for landmarks
    /// (the EKF initialises them from bearings, the qualitative map uses none). The range
    /// scanner still maps the obstacles.
    Bearing,
}

impl SensorMode {
    /// The mode's name as the command line spells it.
    pub fn name(self) -> &'static str {
        match self {
            SensorMode::RangeBearing => "range-bearing",
            SensorMode::Bearing => "bearing",
        }
    }

    /// Set the parameters of a simulated run for this mode: with `Bearing` the simulated
    /// camera reports no ranges (`sim.camera_range`) and the qualitative map uses none
    /// (`qualmap.ranges`). `RangeBearing` leaves them as they are.
    pub fn apply(self, params: &mut ExploreParams) {
        if self == SensorMode::Bearing {
            params.sim.camera_range = false;
            params.core.qualmap.ranges = false;
        }
    }
}

impl std::str::FromStr for SensorMode {
    type Err = EvalError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "range-bearing" => Ok(SensorMode::RangeBearing),
            "bearing" => Ok(SensorMode::Bearing),
            other => Err(EvalError::param(
                "sensor",
                format!("unknown sensor `{other}` (expected range-bearing or bearing)"),
            )),
        }
    }
}

#[cfg(test)]
mod sensor_tests {
    use super::*;

    #[test]
    fn bearing_mode_turns_every_landmark_range_off() {
        let mut p = ExploreParams::default();
        "range-bearing".parse::<SensorMode>().unwrap().apply(&mut p);
        assert_eq!(p, ExploreParams::default());
        let m: SensorMode = "bearing".parse().unwrap();
        assert_eq!(m.name(), "bearing");
        m.apply(&mut p);
        assert!(!p.sim.camera_range && !p.core.qualmap.ranges);
        let e = "sonar".parse::<SensorMode>().unwrap_err().to_string();
        assert!(e.contains("sonar"), "{e}");
    }
}
