//! Regulated pure pursuit.
//!
//! The controller follows a polyline path. Each cycle it
//! 1. projects the robot onto the path, searching only forward from the previous
//!    projection within a bounded window (so a hairpin's other leg is never taken as
//!    progress), giving the arc length `s` covered so far;
//! 2. picks the look-ahead point at arc length `s + L` with `L = clamp(v·t_L, L_min, L_max)`
//!    (an arc-length look-ahead, not a Euclidean circle);
//! 3. computes the pure-pursuit curvature `κ = 2·sin α / d`, with `α` the bearing of the
//!    look-ahead point in the robot frame and `d` its distance;
//! 4. regulates the speed: by curvature (below the turning radius `r_reg` the speed scales
//!    with `r/r_reg`, and never exceeds `ω_max/|κ|`), by obstacle proximity (below the
//!    clearance `d_prox` the speed scales with `clearance/d_prox`), by the remaining arc
//!    length within the slow-down distance (independent of `L`), and by an acceleration
//!    limit;
//! 5. rotates in place when the look-ahead point lies more than `rotate_enter` off the
//!    heading (for example a path that starts behind the robot) until it is within
//!    `rotate_exit` (hysteresis);
//! 6. declares arrival within `goal_tolerance` of the goal (or once past the goal's end of
//!    the path within `goal_release`), and stays arrived until the robot is pushed farther
//!    than `goal_release` away: no oscillation at the goal.
//!
//! Complexity: O(w) per cycle for a projection window of w segments.

use crate::error::{PlannerError, check_finite};
use crate::geom::{Pose2, dist, wrap_angle};
use serde::{Deserialize, Serialize};

/// Free clearance (metres from the robot's centre to the nearest obstacle surface, minus
/// nothing: the caller decides whether to subtract the robot radius) at a point.
pub trait Clearance {
    /// Clearance at `p` (may be `f64::INFINITY`).
    fn clearance(&self, p: [f64; 2]) -> f64;
}

impl<F: Fn([f64; 2]) -> f64> Clearance for F {
    fn clearance(&self, p: [f64; 2]) -> f64 {
        self(p)
    }
}

/// A world without obstacles (clearance is infinite everywhere).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObstacles;

impl Clearance for NoObstacles {
    fn clearance(&self, _p: [f64; 2]) -> f64 {
        f64::INFINITY
    }
}

/// Parameters of the regulated pure-pursuit controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PursuitParams {
    /// Maximum forward speed (m/s).
    pub max_speed: f64,
    /// Maximum yaw rate (rad/s).
    pub max_yaw_rate: f64,
    /// Maximum forward acceleration (m/s²); deceleration is not limited.
    pub max_accel: f64,
    /// Look-ahead time t_L (s): L = clamp(v·t_L, L_min, L_max).
    pub lookahead_time: f64,
    /// Minimum look-ahead arc length (m).
    pub min_lookahead: f64,
    /// Maximum look-ahead arc length (m).
    pub max_lookahead: f64,
    /// Turning radius below which the speed is scaled down by r / r_reg (m).
    pub regulated_radius: f64,
    /// Clearance below which the speed is scaled down by clearance / d_prox (m).
    pub proximity_distance: f64,
    /// Lowest speed the regulation may impose while tracking (m/s).
    pub min_speed: f64,
    /// Remaining arc length below which the speed ramps down towards the goal (m).
    pub slowdown_distance: f64,
    /// Lowest approach speed near the goal (m/s).
    pub min_approach_speed: f64,
    /// Distance to the goal at which the goal counts as reached (m).
    pub goal_tolerance: f64,
    /// Distance from the goal beyond which an arrived controller resumes tracking (m).
    pub goal_release: f64,
    /// Heading error to the look-ahead point above which the robot rotates in place (rad).
    pub rotate_enter: f64,
    /// Heading error below which rotating in place ends (rad).
    pub rotate_exit: f64,
    /// Proportional gain of the in-place rotation (1/s).
    pub rotate_gain: f64,
    /// Arc length (m) of the forward window searched when projecting the robot on the path.
    pub projection_window: f64,
}

impl Default for PursuitParams {
    fn default() -> Self {
        PursuitParams {
            max_speed: 0.5,
            max_yaw_rate: 1.5,
            max_accel: 1.0,
            lookahead_time: 0.6,
            min_lookahead: 0.2,
            max_lookahead: 0.6,
            regulated_radius: 0.9,
            proximity_distance: 0.5,
            min_speed: 0.08,
            slowdown_distance: 0.6,
            min_approach_speed: 0.05,
            goal_tolerance: 0.05,
            goal_release: 0.2,
            rotate_enter: 1.0,
            rotate_exit: 0.25,
            rotate_gain: 2.5,
            projection_window: 1.0,
        }
    }
}

impl PursuitParams {
    /// Check every field: finite, speeds and rates in (0, 100] (`min_speed`,
    /// `min_approach_speed` in [0, 100]), `max_accel` in (0, 1000], `lookahead_time` in
    /// [0, 100] s, distances in (0, 1000] m (`regulated_radius`, `proximity_distance`,
    /// `slowdown_distance` may be 0), `rotate_enter` in [0, π], `rotate_gain` in
    /// (0, 1000]; `max_lookahead` ≥ `min_lookahead`, `goal_release` ≥ `goal_tolerance`,
    /// `rotate_exit` ≤ `rotate_enter`. O(1).
    ///
    /// # Errors
    /// [`PlannerError::InvalidParam`] / [`PlannerError::NonFinite`] naming the field.
    pub fn validate(&self) -> Result<(), PlannerError> {
        use crate::error::check_range;
        const POS: f64 = 1e-9;
        for (f, v, lo, hi) in [
            ("max_speed", self.max_speed, POS, 100.0),
            ("max_yaw_rate", self.max_yaw_rate, POS, 100.0),
            ("max_accel", self.max_accel, POS, 1000.0),
            ("lookahead_time", self.lookahead_time, 0.0, 100.0),
            ("min_lookahead", self.min_lookahead, POS, 1000.0),
            ("max_lookahead", self.max_lookahead, POS, 1000.0),
            ("regulated_radius", self.regulated_radius, 0.0, 1000.0),
            ("proximity_distance", self.proximity_distance, 0.0, 1000.0),
            ("min_speed", self.min_speed, 0.0, 100.0),
            ("slowdown_distance", self.slowdown_distance, 0.0, 1000.0),
            ("min_approach_speed", self.min_approach_speed, 0.0, 100.0),
            ("goal_tolerance", self.goal_tolerance, POS, 1000.0),
            ("goal_release", self.goal_release, POS, 1000.0),
            ("rotate_enter", self.rotate_enter, 0.0, std::f64::consts::PI),
            ("rotate_exit", self.rotate_exit, 0.0, std::f64::consts::PI),
            ("rotate_gain", self.rotate_gain, POS, 1000.0),
            ("projection_window", self.projection_window, POS, 1000.0),
        ] {
            check_range(f, v, lo, hi)?;
        }
        if self.max_lookahead < self.min_lookahead {
            return Err(PlannerError::invalid(
                "max_lookahead",
                "must be >= min_lookahead",
            ));
        }
        if self.goal_release < self.goal_tolerance {
            return Err(PlannerError::invalid(
                "goal_release",
                "must be >= goal_tolerance",
            ));
        }
        if self.rotate_exit > self.rotate_enter {
            return Err(PlannerError::invalid(
                "rotate_exit",
                "must be <= rotate_enter",
            ));
        }
        Ok(())
    }
}

/// What the controller is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum PursuitStatus {
    /// No path has been given.
    Idle,
    /// Turning on the spot towards the path.
    Rotating,
    /// Following the path.
    Tracking,
    /// At the goal (zero command).
    Arrived,
}

/// One cycle's output.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PursuitCommand {
    /// Forward speed (m/s).
    pub v: f64,
    /// Yaw rate (rad/s, counter-clockwise positive).
    pub omega: f64,
    /// Controller state after this cycle.
    pub status: PursuitStatus,
    /// The look-ahead point used.
    pub lookahead: [f64; 2],
    /// Pure-pursuit curvature 2·sin α / d (1/m).
    pub curvature: f64,
    /// Arc length of the robot's projection on the path (m).
    pub progress: f64,
}

/// The regulated pure-pursuit controller (owns the path it follows).
#[derive(Debug, Clone)]
pub struct PurePursuit {
    params: PursuitParams,
    path: Vec<[f64; 2]>,
    cum: Vec<f64>,
    progress: f64,
    last_v: f64,
    status: PursuitStatus,
}

impl PurePursuit {
    /// A controller with the given parameters and no path.
    pub fn new(params: PursuitParams) -> Result<Self, PlannerError> {
        params.validate()?;
        Ok(PurePursuit {
            params,
            path: Vec::new(),
            cum: Vec::new(),
            progress: 0.0,
            last_v: 0.0,
            status: PursuitStatus::Idle,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &PursuitParams {
        &self.params
    }

    /// Current status.
    pub fn status(&self) -> PursuitStatus {
        self.status
    }

    /// The path being followed.
    pub fn path(&self) -> &[[f64; 2]] {
        &self.path
    }

    /// Total arc length of the path.
    pub fn path_length(&self) -> f64 {
        self.cum.last().copied().unwrap_or(0.0)
    }

    /// Replace the path (at least one point; consecutive duplicates are dropped). The
    /// controller restarts from the path's beginning and first checks whether it must
    /// rotate in place. O(n).
    pub fn set_path(&mut self, path: &[[f64; 2]]) -> Result<(), PlannerError> {
        if path.is_empty() {
            return Err(PlannerError::invalid(
                "path",
                "must have at least one point",
            ));
        }
        let mut pts: Vec<[f64; 2]> = Vec::with_capacity(path.len());
        for (i, p) in path.iter().enumerate() {
            check_finite(&format!("path[{i}]"), p)?;
            if pts.last().is_none_or(|q| dist(*q, *p) > 1e-9) {
                pts.push(*p);
            }
        }
        let mut cum = Vec::with_capacity(pts.len());
        let mut s = 0.0;
        cum.push(0.0);
        for w in pts.windows(2) {
            s += dist(w[0], w[1]);
            cum.push(s);
        }
        self.path = pts;
        self.cum = cum;
        self.progress = 0.0;
        self.status = PursuitStatus::Tracking;
        Ok(())
    }

    /// Forget the path (the controller outputs zero until a new one is set).
    pub fn clear(&mut self) {
        self.path.clear();
        self.cum.clear();
        self.status = PursuitStatus::Idle;
        self.last_v = 0.0;
    }

    /// Point at arc length `s` (clamped to the path).
    pub fn point_at(&self, s: f64) -> [f64; 2] {
        let n = self.path.len();
        if n == 1 {
            return self.path[0];
        }
        let total = self.path_length();
        let s = s.clamp(0.0, total);
        let i = match self.cum.binary_search_by(|c| c.total_cmp(&s)) {
            Ok(i) => i.min(n - 2),
            Err(i) => i.saturating_sub(1).min(n - 2),
        };
        let seg = self.cum[i + 1] - self.cum[i];
        let t = if seg > 0.0 {
            (s - self.cum[i]) / seg
        } else {
            0.0
        };
        let a = self.path[i];
        let b = self.path[i + 1];
        [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
    }

    /// Project `p` on the path within the forward window from the current progress.
    fn project(&self, p: [f64; 2]) -> f64 {
        let n = self.path.len();
        if n < 2 {
            return 0.0;
        }
        let limit = self.progress + self.params.projection_window;
        let mut best = (f64::INFINITY, self.progress);
        let start = match self.cum.binary_search_by(|c| c.total_cmp(&self.progress)) {
            Ok(i) => i.min(n - 2),
            Err(i) => i.saturating_sub(1).min(n - 2),
        };
        for i in start..n - 1 {
            if self.cum[i] > limit {
                break;
            }
            let (d, t) = crate::geom::point_segment(p, self.path[i], self.path[i + 1]);
            let s = self.cum[i] + t * (self.cum[i + 1] - self.cum[i]);
            if s + 1e-12 < self.progress || s > limit {
                continue;
            }
            if d < best.0 {
                best = (d, s);
            }
        }
        best.1.max(self.progress)
    }

    /// One control cycle: the robot's pose estimate, the cycle time `dt` (s) and a
    /// clearance oracle in, a velocity command out. O(window) per call.
    pub fn step(
        &mut self,
        pose: Pose2,
        dt: f64,
        clearance: &dyn Clearance,
    ) -> Result<PursuitCommand, PlannerError> {
        check_finite("pose", &[pose.x, pose.y, pose.theta])?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(PlannerError::invalid("dt", "must be finite and > 0"));
        }
        let p = &self.params;
        if self.path.is_empty() {
            self.status = PursuitStatus::Idle;
            self.last_v = 0.0;
            return Ok(PursuitCommand {
                v: 0.0,
                omega: 0.0,
                status: PursuitStatus::Idle,
                lookahead: pose.xy(),
                curvature: 0.0,
                progress: 0.0,
            });
        }
        let goal = *self.path.last().unwrap_or(&[pose.x, pose.y]);
        let total = self.path_length();
        self.progress = self.project(pose.xy());
        let d_goal = dist(pose.xy(), goal);
        let passed_end = self.progress >= total - 1e-9;

        // Goal state with hysteresis.
        if self.status == PursuitStatus::Arrived {
            if d_goal <= p.goal_release {
                self.last_v = 0.0;
                return Ok(self.zero(goal));
            }
            self.status = PursuitStatus::Tracking;
        } else if d_goal <= p.goal_tolerance || (passed_end && d_goal <= p.goal_release) {
            self.status = PursuitStatus::Arrived;
            self.last_v = 0.0;
            return Ok(self.zero(goal));
        }

        // Look-ahead point on the path, by arc length.
        let l = (self.last_v.abs() * p.lookahead_time).clamp(p.min_lookahead, p.max_lookahead);
        let mut target = self.point_at(self.progress + l);
        if dist(target, pose.xy()) < 1e-9 {
            target = goal;
        }
        let local = pose.to_local(target);
        let d = local[0].hypot(local[1]).max(1e-9);
        let alpha = local[1].atan2(local[0]);
        let curvature = 2.0 * alpha.sin() / d;

        // Rotate in place (with hysteresis).
        let rotate = if self.status == PursuitStatus::Rotating {
            alpha.abs() > p.rotate_exit
        } else {
            alpha.abs() > p.rotate_enter
        };
        if rotate {
            self.status = PursuitStatus::Rotating;
            self.last_v = 0.0;
            let omega = (p.rotate_gain * alpha).clamp(-p.max_yaw_rate, p.max_yaw_rate);
            return Ok(PursuitCommand {
                v: 0.0,
                omega,
                status: PursuitStatus::Rotating,
                lookahead: target,
                curvature,
                progress: self.progress,
            });
        }
        self.status = PursuitStatus::Tracking;

        // Speed regulation.
        let mut v = p.max_speed;
        let k = curvature.abs();
        if k > 1e-9 {
            let r = 1.0 / k;
            if r < p.regulated_radius {
                v *= r / p.regulated_radius;
            }
        }
        let c = clearance.clearance(pose.xy());
        if c.is_finite() && c < p.proximity_distance && p.proximity_distance > 0.0 {
            v *= (c.max(0.0) / p.proximity_distance).clamp(0.0, 1.0);
        }
        v = v.max(p.min_speed.min(p.max_speed));
        let remaining = (total - self.progress)
            .max(0.0)
            .max(d_goal.min(p.goal_release));
        if p.slowdown_distance > 0.0 && remaining < p.slowdown_distance {
            let vs = p.max_speed * remaining / p.slowdown_distance;
            v = v.min(vs.max(p.min_approach_speed));
        }
        if k > 1e-9 {
            v = v.min(p.max_yaw_rate / k);
        }
        v = v.min(self.last_v + p.max_accel * dt).min(p.max_speed);
        let omega = (v * curvature).clamp(-p.max_yaw_rate, p.max_yaw_rate);
        self.last_v = v;
        Ok(PursuitCommand {
            v,
            omega,
            status: PursuitStatus::Tracking,
            lookahead: target,
            curvature,
            progress: self.progress,
        })
    }

    fn zero(&self, goal: [f64; 2]) -> PursuitCommand {
        PursuitCommand {
            v: 0.0,
            omega: 0.0,
            status: PursuitStatus::Arrived,
            lookahead: goal,
            curvature: 0.0,
            progress: self.progress,
        }
    }
}

/// A named reference path for the tracking benchmark.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferencePath {
    /// Name (`straight`, `l_turn`, `s_curve`, `hairpin`).
    pub name: String,
    /// The path's points.
    pub points: Vec<[f64; 2]>,
}

/// The four reference paths of `qexplore bench pursuit`: a 6 m straight line, an L-turn
/// (4 m, sharp 90° corner, 4 m), an S-curve (one period of y = sin(2πx/6), 6 m long in x,
/// minimum radius 0.91 m) and a hairpin (3 m, a 180° arc of radius 0.4 m, 3 m back).
pub fn reference_paths() -> Vec<ReferencePath> {
    let straight = vec![[0.0, 0.0], [6.0, 0.0]];
    let l_turn = vec![[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]];
    let s_curve: Vec<[f64; 2]> = (0..=120)
        .map(|i| {
            let x = i as f64 * 0.05;
            [x, (std::f64::consts::TAU * x / 6.0).sin()]
        })
        .collect();
    let mut hairpin = vec![[0.0, 0.0], [3.0, 0.0]];
    let r = 0.4;
    for i in 1..=36 {
        let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * i as f64 / 36.0;
        hairpin.push([3.0 + r * a.cos(), r + r * a.sin()]);
    }
    hairpin.push([0.0, 2.0 * r]);
    [
        ("straight", straight),
        ("l_turn", l_turn),
        ("s_curve", s_curve),
        ("hairpin", hairpin),
    ]
    .into_iter()
    .map(|(n, p)| ReferencePath {
        name: n.to_string(),
        points: p,
    })
    .collect()
}

/// Result of tracking one path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackingReport {
    /// Path name.
    pub name: String,
    /// RMS distance of the robot to the path over the ticks before arrival (m).
    pub rms_cross_track: f64,
    /// Largest distance of the robot to the path before arrival (m).
    pub max_cross_track: f64,
    /// Time of the first arrival (s), `None` if the goal was not reached in time.
    pub time_to_goal: Option<f64>,
    /// Times the controller left the arrived state after the first arrival, plus reversals
    /// (by more than 1 cm) of the approach to the goal within the slow-down distance.
    pub goal_oscillations: usize,
    /// Final distance to the goal (m).
    pub final_goal_distance: f64,
}

/// Drive `path` with a fresh controller from `start` through a `plant` (one call per tick:
/// pose, forward speed, yaw rate, dt → next pose), for at most `max_time` s and then 5 s
/// more to watch the goal. The plant is the simulator's robot in `qexplore bench pursuit`.
/// O(ticks · window).
pub fn track_path(
    reference: &ReferencePath,
    params: &PursuitParams,
    start: Pose2,
    dt: f64,
    max_time: f64,
    plant: &mut dyn FnMut(Pose2, f64, f64, f64) -> Pose2,
    clearance: &dyn Clearance,
) -> Result<TrackingReport, PlannerError> {
    let name = reference.name.as_str();
    let path = reference.points.as_slice();
    let mut pp = PurePursuit::new(params.clone())?;
    pp.set_path(path)?;
    let goal = *path
        .last()
        .ok_or_else(|| PlannerError::invalid("path", "empty"))?;
    let mut pose = start;
    let mut sq = 0.0;
    let mut n = 0usize;
    let mut max_ct: f64 = 0.0;
    let mut arrived_at: Option<f64> = None;
    let mut osc = 0usize;
    let mut prev_status = PursuitStatus::Tracking;
    let mut best_d = f64::INFINITY;
    let mut receding = false;
    let ticks = (max_time / dt).ceil() as usize;
    let mut settle_left = (5.0 / dt).ceil() as usize;
    for tick in 0..ticks + settle_left {
        let cmd = pp.step(pose, dt, clearance)?;
        if arrived_at.is_none() && cmd.status == PursuitStatus::Arrived {
            arrived_at = Some(tick as f64 * dt);
        }
        if arrived_at.is_some() {
            if prev_status == PursuitStatus::Arrived && cmd.status != PursuitStatus::Arrived {
                osc += 1;
            }
            settle_left = settle_left.saturating_sub(1);
            if settle_left == 0 {
                break;
            }
        } else {
            if tick >= ticks {
                break;
            }
            let ct = crate::geom::point_polyline(pose.xy(), path);
            sq += ct * ct;
            n += 1;
            max_ct = max_ct.max(ct);
            let dg = dist(pose.xy(), goal);
            if dg < params.slowdown_distance
                && cmd.progress > pp.path_length() - params.slowdown_distance - 1e-9
            {
                if dg < best_d {
                    if receding {
                        receding = false;
                    }
                    best_d = dg;
                } else if dg > best_d + 0.01 && !receding {
                    receding = true;
                    osc += 1;
                }
            }
        }
        prev_status = cmd.status;
        pose = plant(pose, cmd.v, cmd.omega, dt);
    }
    Ok(TrackingReport {
        name: name.to_string(),
        rms_cross_track: if n > 0 { (sq / n as f64).sqrt() } else { 0.0 },
        max_cross_track: max_ct,
        time_to_goal: arrived_at,
        goal_oscillations: osc,
        final_goal_distance: dist(pose.xy(), goal),
    })
}

/// Exact unicycle integration over one tick (constant v, ω): the reference plant used by
/// the tests when no simulator is around.
pub fn unicycle_step(pose: Pose2, v: f64, omega: f64, dt: f64) -> Pose2 {
    if omega.abs() < 1e-9 {
        Pose2::new(
            pose.x + v * dt * pose.theta.cos(),
            pose.y + v * dt * pose.theta.sin(),
            pose.theta,
        )
    } else {
        let th2 = pose.theta + omega * dt;
        let r = v / omega;
        Pose2::new(
            pose.x + r * (th2.sin() - pose.theta.sin()),
            pose.y - r * (th2.cos() - pose.theta.cos()),
            wrap_angle(th2),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drive(pp: &mut PurePursuit, mut pose: Pose2, steps: usize) -> (Pose2, Vec<PursuitCommand>) {
        let dt = 0.05;
        let mut out = Vec::new();
        for _ in 0..steps {
            let c = pp.step(pose, dt, &NoObstacles).unwrap();
            let th = pose.theta + c.omega * dt / 2.0;
            pose = Pose2::new(
                pose.x + c.v * dt * th.cos(),
                pose.y + c.v * dt * th.sin(),
                wrap_angle(pose.theta + c.omega * dt),
            );
            out.push(c);
        }
        (pose, out)
    }

    #[test]
    fn straight_line_reaches_goal_and_stays() {
        let mut pp = PurePursuit::new(PursuitParams::default()).unwrap();
        pp.set_path(&[[0.0, 0.0], [3.0, 0.0]]).unwrap();
        let (pose, cmds) = drive(&mut pp, Pose2::new(0.0, 0.0, 0.0), 400);
        assert!(dist(pose.xy(), [3.0, 0.0]) < 0.2);
        assert_eq!(pp.status(), PursuitStatus::Arrived);
        let last = cmds.iter().rev().take(50).all(|c| c.v == 0.0);
        assert!(last);
    }

    #[test]
    fn rotates_in_place_when_path_is_behind() {
        let mut pp = PurePursuit::new(PursuitParams::default()).unwrap();
        pp.set_path(&[[0.0, 0.0], [-2.0, 0.0]]).unwrap();
        let c = pp
            .step(Pose2::new(0.0, 0.0, 0.0), 0.05, &NoObstacles)
            .unwrap();
        assert_eq!(c.status, PursuitStatus::Rotating);
        assert_eq!(c.v, 0.0);
        assert!(c.omega.abs() > 0.0);
    }

    #[test]
    fn proximity_slows_down() {
        let mut a = PurePursuit::new(PursuitParams::default()).unwrap();
        let mut b = a.clone();
        a.set_path(&[[0.0, 0.0], [5.0, 0.0]]).unwrap();
        b.set_path(&[[0.0, 0.0], [5.0, 0.0]]).unwrap();
        let near = |_p: [f64; 2]| 0.1;
        let mut pose = Pose2::new(0.0, 0.0, 0.0);
        let mut va = 0.0;
        let mut vb = 0.0;
        for _ in 0..40 {
            va = a.step(pose, 0.05, &NoObstacles).unwrap().v;
            vb = b.step(pose, 0.05, &near).unwrap().v;
            pose.x += 0.01;
        }
        assert!(vb < va * 0.5, "{vb} vs {va}");
    }

    #[test]
    fn reference_paths_meet_targets_on_exact_unicycle() {
        for rp in reference_paths() {
            let start = Pose2::new(
                rp.points[0][0],
                rp.points[0][1],
                (rp.points[1][1] - rp.points[0][1]).atan2(rp.points[1][0] - rp.points[0][0]),
            );
            let r = track_path(
                &rp,
                &PursuitParams::default(),
                start,
                0.05,
                60.0,
                &mut |p, v, w, dt| unicycle_step(p, v, w, dt),
                &NoObstacles,
            )
            .unwrap();
            eprintln!("{r:?}");
            assert!(r.time_to_goal.is_some(), "{}", rp.name);
            assert_eq!(r.goal_oscillations, 0, "{}", rp.name);
            if rp.name != "hairpin" {
                assert!(r.rms_cross_track <= 0.05, "{r:?}");
            }
        }
    }

    #[test]
    fn bad_input_is_an_error() {
        let mut pp = PurePursuit::new(PursuitParams::default()).unwrap();
        assert!(pp.set_path(&[]).is_err());
        assert!(pp.set_path(&[[f64::NAN, 0.0]]).is_err());
        pp.set_path(&[[0.0, 0.0], [1.0, 0.0]]).unwrap();
        assert!(
            pp.step(Pose2::new(0.0, 0.0, f64::INFINITY), 0.05, &NoObstacles)
                .is_err()
        );
        assert!(
            pp.step(Pose2::new(0.0, 0.0, 0.0), 0.0, &NoObstacles)
                .is_err()
        );
        let bad = PursuitParams {
            goal_release: 0.01,
            ..PursuitParams::default()
        };
        assert!(PurePursuit::new(bad).is_err());
    }
}
