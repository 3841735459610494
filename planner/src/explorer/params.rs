//! The core's parameters: the robot and sensor models, the setup a host gives, and
//! [`ExplorerParams`] with its `validate`.

use qmap::qualmap::QualMapParams;
use serde::{Deserialize, Serialize};
use topo_graph::prm::PrmParams;
use topo_graph::scan::MatchParams;
use topo_graph::surfaces::SurfaceParams;

use crate::belief::BeliefParams;
use crate::error::PlannerError;
use crate::geom::Pose2;
use crate::nbv::NbvParams;
use crate::pursuit::PursuitParams;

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
    /// Field of view (degrees, 360 = omnidirectional).
    pub fov_deg: f64,
    /// Detection range (m).
    pub max_range: f64,
    /// Azimuth noise (standard deviation, degrees).
    pub azimuth_noise_deg: f64,
    /// Range noise (standard deviation, m).
    pub range_noise: f64,
}

impl Default for SensorModel {
    fn default() -> Self {
        SensorModel {
            fov_deg: 360.0,
            max_range: 6.0,
            azimuth_noise_deg: 1.0,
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
    /// Keep the known obstacles in `topo_graph::tfg` (true) or in
    /// [`SurfaceMap`](topo_graph::surfaces::SurfaceMap) (false).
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
                "qualmap.range_noise",
                !from_sensor || self.qualmap.range_noise == qualmap.range_noise,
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
