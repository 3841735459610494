//! The 2D simulator: a unicycle disc robot with noisy odometry, a bearing camera and a
//! range scanner, in a [`World`].
//!
//! **Motion.** A command `(v, ω)` is clamped to the robot's limits
//! (`|v| ≤ max_speed`, `|ω| ≤ max_yaw_rate`) and held for one tick `dt`. The pose
//! advances to the exact unicycle end point (`Δθ = ω·dt`; the chord has length
//! `2·(v/ω)·sin(Δθ/2)` and direction `θ + Δθ/2`, or `v·dt` along `θ` when `ω = 0`).
//! The path the disc takes during the tick is that chord (turn `Δθ/2`, translate,
//! turn `Δθ/2` — the odometry motion model's decomposition), so the swept disc is a
//! capsule and the collision test is exact: a tick collides when the capsule of the
//! robot radius around the chord comes strictly closer than the radius to an
//! obstacle, a landmark cylinder or a wall (touching is not a collision).
//!
//! **Colliding motions are not blocked** (unless [`SimParams::block_collisions`] is
//! set): the simulator is an evaluation instrument, it executes the commanded motion
//! and counts the tick. The count is then exactly what [`audit_collisions`]
//! recomputes from the recorded trajectory with independent geometry
//! ([`crate::geom`]), and a policy that drives into walls is penalised rather than
//! silently rescued. With `block_collisions` the robot keeps its pose for a colliding
//! tick (the tick still counts).
//!
//! **Odometry.** The robot measures each tick's translation `Δs` and rotation `Δθ`
//! with zero-mean Gaussian errors whose *variances* grow linearly with the distance
//! and the rotation of the tick: `σ²_s = k_ss·|Δs| + k_sθ·|Δθ|`,
//! `σ²_θ = k_θθ·|Δθ| + k_θs·|Δs|`, so the accumulated dead-reckoning variance grows
//! linearly with the path, independent of `dt`.
//!
//! **Camera.** A landmark is seen when its centre is within `max_range`, its azimuth
//! (counter-clockwise from the heading, in `(−π, π]`) is within half the field of
//! view, and the ray from the robot to its centre first meets that landmark's own
//! cylinder (so obstacles, walls and other cylinders occlude it). The measurement is
//! the azimuth plus `N(0, σφ²)` and, optionally, the centre range plus `N(0, σr²)`.
//!
//! **Scanner.** `N` beams evenly spaced over the full circle starting at the heading;
//! each returns the first hit distance plus `N(0, σr²)` (clamped at 0), or nothing
//! within `max_range`.
//!
//! Every random draw comes from one of three `ChaCha8Rng` streams (motion, camera,
//! scanner) seeded from the run seed, so the same seed and the same commands give the
//! same results, and how often the camera or scanner is used does not change the
//! odometry noise.

use nalgebra::{Point2, Vector2};
use rand::RngExt;
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use topo_graph::collision::{ObstacleSet, ShapeId};

use crate::error::EvalError;
use crate::world::{Pose, World};

/// Odometry noise: variance per metre and per radian of each tick's motion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdomNoise {
    /// Translation variance per metre travelled (m²/m).
    pub trans_per_m: f64,
    /// Translation variance per radian turned (m²/rad).
    pub trans_per_rad: f64,
    /// Rotation variance per radian turned (rad²/rad).
    pub rot_per_rad: f64,
    /// Rotation variance per metre travelled (rad²/m).
    pub rot_per_m: f64,
}

impl Default for OdomNoise {
    fn default() -> Self {
        // About 2 cm and 0.6° of standard deviation per metre, 1.8° per radian turned.
        OdomNoise {
            trans_per_m: 4e-4,
            trans_per_rad: 1e-5,
            rot_per_rad: 1e-3,
            rot_per_m: 1e-4,
        }
    }
}

/// Simulator parameters (the robot and sensor specifications come from the world).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimParams {
    /// Fixed tick (s).
    pub dt: f64,
    /// Odometry noise model.
    pub odom: OdomNoise,
    /// Number of scanner beams over the full circle.
    pub scan_beams: usize,
    /// Whether camera measurements carry a (noisy) range.
    pub camera_range: bool,
    /// Keep the pose on a colliding tick instead of executing the motion.
    pub block_collisions: bool,
}

impl Default for SimParams {
    fn default() -> Self {
        SimParams {
            dt: 0.1,
            odom: OdomNoise::default(),
            scan_beams: 180,
            camera_range: true,
            block_collisions: false,
        }
    }
}

impl SimParams {
    /// Check ranges: `dt` in [10⁻⁴, 1] s, 4 to 100 000 beams, noise variances finite and in
    /// [0, 100].
    pub fn validate(&self) -> Result<(), EvalError> {
        if !(self.dt.is_finite() && (1e-4..=1.0).contains(&self.dt)) {
            return Err(EvalError::param("sim.dt", "must be in [0.0001, 1] s"));
        }
        if !(4..=100_000).contains(&self.scan_beams) {
            return Err(EvalError::param("sim.scan_beams", "must be in 4..=100000"));
        }
        let o = self.odom;
        for (f, v) in [
            ("sim.odom.trans_per_m", o.trans_per_m),
            ("sim.odom.trans_per_rad", o.trans_per_rad),
            ("sim.odom.rot_per_rad", o.rot_per_rad),
            ("sim.odom.rot_per_m", o.rot_per_m),
        ] {
            if !(v.is_finite() && (0.0..=100.0).contains(&v)) {
                return Err(EvalError::param(f, "must be finite and in [0, 100]"));
            }
        }
        Ok(())
    }
}

/// A velocity command: forward speed (m/s) and yaw rate (rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Command {
    /// Forward speed (m/s).
    pub v: f64,
    /// Yaw rate (rad/s, counter-clockwise positive).
    pub omega: f64,
}

/// One tick's odometry reading: measured translation along the chord and rotation.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Odometry {
    /// Measured translation (m, signed).
    pub ds: f64,
    /// Measured rotation (rad).
    pub dtheta: f64,
}

/// What a tick produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// The odometry reading of this tick.
    pub odometry: Odometry,
    /// Whether the motion of this tick collided.
    pub collided: bool,
}

/// One camera detection.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BearingObs {
    /// Landmark id.
    pub id: u32,
    /// Measured azimuth (rad, counter-clockwise from the heading, wrapped to (−π, π]).
    pub azimuth: f64,
    /// Measured range to the centre (m), when the camera reports ranges.
    pub range: Option<f64>,
}

pub use topo_graph::scan::RangeScan;

pub use topo_graph::geom::wrap_angle;

/// The motion of one tick from `pose` under `cmd` (already clamped): the end pose,
/// and the chord length (signed by the direction of travel).
fn integrate(pose: &Pose, v: f64, omega: f64, dt: f64) -> (Pose, f64) {
    let dth = omega * dt;
    let chord = if dth.abs() < 1e-12 {
        v * dt
    } else {
        2.0 * (v / omega) * (dth / 2.0).sin()
    };
    let dir = pose.theta + dth / 2.0;
    (
        Pose {
            x: pose.x + chord * dir.cos(),
            y: pose.y + chord * dir.sin(),
            theta: wrap_angle(pose.theta + dth),
        },
        chord,
    )
}

/// The simulator. See the module documentation for the models.
#[derive(Debug)]
pub struct Sim {
    world: World,
    params: SimParams,
    obstacles: ObstacleSet,
    first_landmark_shape: usize,
    pose: Pose,
    odom_pose: Pose,
    motion_rng: ChaCha8Rng,
    camera_rng: ChaCha8Rng,
    scan_rng: ChaCha8Rng,
    trajectory: Vec<Pose>,
    collisions: usize,
    path_length: f64,
}

impl Sim {
    /// A simulator at the world's start pose. The world is validated again; `seed`
    /// seeds the three noise streams. `O(n log n)` to build the collision geometry.
    pub fn new(world: &World, params: SimParams, seed: u64) -> Result<Sim, EvalError> {
        world.validate()?;
        params.validate()?;
        let obstacles = world.obstacle_set(true)?;
        let stream = |k: u64| {
            ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(k))
        };
        Ok(Sim {
            world: world.clone(),
            params,
            obstacles,
            first_landmark_shape: world.obstacles.len(),
            pose: world.start,
            odom_pose: world.start,
            motion_rng: stream(1),
            camera_rng: stream(2),
            scan_rng: stream(3),
            trajectory: vec![world.start],
            collisions: 0,
            path_length: 0.0,
        })
    }

    /// Advance one tick under `cmd` (clamped to the robot's limits). Returns the
    /// odometry reading and whether the motion collided. `O(log n + k)`.
    pub fn step(&mut self, cmd: Command) -> StepOutcome {
        let r = self.world.robot;
        let v = if cmd.v.is_finite() {
            cmd.v.clamp(-r.max_speed, r.max_speed)
        } else {
            0.0
        };
        let w = if cmd.omega.is_finite() {
            cmd.omega.clamp(-r.max_yaw_rate, r.max_yaw_rate)
        } else {
            0.0
        };
        let (next, chord) = integrate(&self.pose, v, w, self.params.dt);
        let a = Point2::new(self.pose.x, self.pose.y);
        let b = Point2::new(next.x, next.y);
        let collided = !self.obstacles.segment_clear(a, b, r.radius);
        if collided {
            self.collisions += 1;
        }
        let moved = !(collided && self.params.block_collisions);
        let dth = w * self.params.dt;
        let (ds_true, dth_true) = if moved {
            self.pose = next;
            self.path_length += chord.abs();
            (chord, dth)
        } else {
            (0.0, 0.0)
        };
        self.trajectory.push(self.pose);
        let o = self.params.odom;
        let var_s = o.trans_per_m * ds_true.abs() + o.trans_per_rad * dth_true.abs();
        let var_t = o.rot_per_rad * dth_true.abs() + o.rot_per_m * ds_true.abs();
        let ns: f64 = self.motion_rng.sample(StandardNormal);
        let nt: f64 = self.motion_rng.sample(StandardNormal);
        let odometry = Odometry {
            ds: ds_true + var_s.sqrt() * ns,
            dtheta: dth_true + var_t.sqrt() * nt,
        };
        let mid = self.odom_pose.theta + odometry.dtheta / 2.0;
        self.odom_pose = Pose {
            x: self.odom_pose.x + odometry.ds * mid.cos(),
            y: self.odom_pose.y + odometry.ds * mid.sin(),
            theta: wrap_angle(self.odom_pose.theta + odometry.dtheta),
        };
        StepOutcome { odometry, collided }
    }

    /// The landmarks the camera sees now, sorted by id, with noisy azimuths (and
    /// ranges). `O(L log n)` — one ray cast per landmark in range.
    pub fn observe_landmarks(&mut self) -> Vec<BearingObs> {
        let s = self.world.sensor;
        let p = Point2::new(self.pose.x, self.pose.y);
        let half_fov = s.fov_deg.to_radians() / 2.0;
        let sigma_az = s.azimuth_noise_deg.to_radians();
        let mut order: Vec<usize> = (0..self.world.landmarks.len()).collect();
        order.sort_by_key(|&k| self.world.landmarks[k].id);
        let mut out = Vec::new();
        for k in order {
            let l = self.world.landmarks[k];
            let d: Vector2<f64> = l.position() - p;
            let dist = d.norm();
            if dist > s.max_range || dist <= l.radius {
                continue;
            }
            let az = wrap_angle(d.y.atan2(d.x) - self.pose.theta);
            if s.fov_deg < 360.0 && az.abs() > half_fov {
                continue;
            }
            let own = ShapeId::Obstacle(self.first_landmark_shape + k);
            match self.obstacles.ray_cast(p, d, dist) {
                Some(hit) if hit.shape == own => {}
                _ => continue,
            }
            let n: f64 = self.camera_rng.sample(StandardNormal);
            let range = if self.params.camera_range {
                let nr: f64 = self.camera_rng.sample(StandardNormal);
                Some((dist + s.range_noise * nr).max(0.0))
            } else {
                None
            };
            out.push(BearingObs {
                id: l.id,
                azimuth: wrap_angle(az + sigma_az * n),
                range,
            });
        }
        out
    }

    /// One range scan from the current pose. `O(N log n)` for `N` beams.
    pub fn scan(&mut self) -> RangeScan {
        let s = self.world.sensor;
        let n = self.params.scan_beams;
        let p = Point2::new(self.pose.x, self.pose.y);
        let mut angles = Vec::with_capacity(n);
        let mut ranges = Vec::with_capacity(n);
        for i in 0..n {
            let rel = wrap_angle(std::f64::consts::TAU * i as f64 / n as f64);
            let a = self.pose.theta + rel;
            let hit = self
                .obstacles
                .ray_cast(p, Vector2::new(a.cos(), a.sin()), s.max_range);
            let z: f64 = self.scan_rng.sample(StandardNormal);
            angles.push(rel);
            ranges.push(hit.map(|h| (h.distance + s.range_noise * z).clamp(0.0, s.max_range)));
        }
        RangeScan {
            angles,
            ranges,
            max_range: s.max_range,
        }
    }

    /// The true pose.
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// The dead-reckoning pose integrated from the odometry readings.
    pub fn odom_pose(&self) -> Pose {
        self.odom_pose
    }

    /// Ticks executed so far.
    pub fn ticks(&self) -> usize {
        self.trajectory.len() - 1
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.ticks() as f64 * self.params.dt
    }

    /// Number of colliding ticks so far.
    pub fn collisions(&self) -> usize {
        self.collisions
    }

    /// Metres driven (sum of chord lengths).
    pub fn path_length(&self) -> f64 {
        self.path_length
    }

    /// The true pose at time 0 and after every tick (`ticks() + 1` entries).
    pub fn trajectory(&self) -> &[Pose] {
        &self.trajectory
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The parameters.
    pub fn params(&self) -> &SimParams {
        &self.params
    }

    /// The true collision geometry (bounds, obstacles, landmark cylinders).
    pub fn obstacles(&self) -> &ObstacleSet {
        &self.obstacles
    }
}

/// Recompute the colliding ticks of a trajectory with independent exact geometry
/// ([`crate::geom`], not parry): tick `i ≥ 1` collides when the disc of the robot
/// radius swept along the chord from `trajectory[i−1]` to `trajectory[i]` comes
/// strictly closer than the radius to an obstacle, landmark or wall; the pose at
/// index 0 counts when its disc overlaps. Returns the colliding indices.
/// `O(T·(ΣP + L))`.
pub fn audit_collisions(world: &World, trajectory: &[Pose]) -> Vec<usize> {
    let r = world.robot.radius;
    let mut out = Vec::new();
    for (i, p) in trajectory.iter().enumerate() {
        let b = Point2::new(p.x, p.y);
        let clear = if i == 0 {
            world.clearance(&b)
        } else {
            let q = &trajectory[i - 1];
            world.segment_clearance(&Point2::new(q.x, q.y), &b)
        };
        if clear < r {
            out.push(i);
        }
    }
    out
}

/// Length of the straight chords joining consecutive trajectory positions. `O(T)`.
pub fn trajectory_length(trajectory: &[Pose]) -> f64 {
    trajectory
        .windows(2)
        .map(|w| ((w[1].x - w[0].x).powi(2) + (w[1].y - w[0].y).powi(2)).sqrt())
        .sum()
}

/// Minimum over a trajectory's chords of the distance to the nearest obstacle,
/// landmark or wall (exact, [`crate::geom`]). `O(T·(ΣP + L))`.
pub fn trajectory_clearance(world: &World, trajectory: &[Pose]) -> f64 {
    let pts: Vec<Point2<f64>> = trajectory.iter().map(|p| Point2::new(p.x, p.y)).collect();
    if pts.len() == 1 {
        return world.clearance(&pts[0]);
    }
    pts.windows(2)
        .map(|w| world.segment_clearance(&w[0], &w[1]))
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-12);
        assert!((wrap_angle(7.0) - (7.0 - std::f64::consts::TAU)).abs() < 1e-12);
    }

    #[test]
    fn integrate_matches_arc_end_point() {
        let p = Pose {
            x: 1.0,
            y: 2.0,
            theta: 0.3,
        };
        let (v, w, dt) = (0.5, 1.2, 0.7);
        let (q, _) = integrate(&p, v, w, dt);
        let ex = p.x + v / w * ((p.theta + w * dt).sin() - p.theta.sin());
        let ey = p.y - v / w * ((p.theta + w * dt).cos() - p.theta.cos());
        assert!((q.x - ex).abs() < 1e-12 && (q.y - ey).abs() < 1e-12);
        assert!((q.theta - (0.3 + 0.84)).abs() < 1e-12);
    }
}
