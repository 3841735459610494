//! Poses: dead reckoning from the velocity commands and the interpolated ground truth.

use super::*;

/// The unicycle arc from `p` under `(v, ω)` for `dt`.
fn arc(p: [f64; 3], v: f64, w: f64, dt: f64) -> [f64; 3] {
    let dth = w * dt;
    let chord = if dth.abs() < 1e-12 {
        v * dt
    } else {
        2.0 * (v / w) * (dth / 2.0).sin()
    };
    let dir = p[2] + dth / 2.0;
    [
        p[0] + chord * dir.cos(),
        p[1] + chord * dir.sin(),
        wrap_angle(p[2] + dth),
    ]
}

/// Dead reckoning from velocity commands: the pose at any time, and the covariance the
/// odometry noise model gives a pose relative to an earlier one.
#[derive(Debug, Clone)]
pub struct DeadReckoning {
    rows: Vec<OdomRow>,
    poses: Vec<[f64; 3]>,
    /// Distance and |rotation| commanded from the first row to each row.
    cum: Vec<[f64; 2]>,
}

impl DeadReckoning {
    /// Integrate the commands from `start` at the first row's time. `O(rows)`.
    pub fn new(rows: &[OdomRow], start: [f64; 3]) -> DeadReckoning {
        let mut poses = Vec::with_capacity(rows.len());
        let mut cum = Vec::with_capacity(rows.len());
        let mut p = start;
        let mut c = [0.0, 0.0];
        for (i, r) in rows.iter().enumerate() {
            if i > 0 {
                let q = &rows[i - 1];
                let dt = r.t - q.t;
                p = arc(p, q.v, q.omega, dt);
                c = [c[0] + q.v.abs() * dt, c[1] + q.omega.abs() * dt];
            }
            poses.push(p);
            cum.push(c);
        }
        DeadReckoning {
            rows: rows.to_vec(),
            poses,
            cum,
        }
    }

    /// Index of the last row at or before `t` (0 before the first).
    fn row_at(&self, t: f64) -> usize {
        self.rows.partition_point(|r| r.t <= t).saturating_sub(1)
    }

    /// The pose at time `t`: the arc of the preceding row's command (held after the last
    /// row; the first pose before the first row). `O(log rows)`.
    pub fn pose_at(&self, t: f64) -> [f64; 3] {
        let i = self.row_at(t);
        let r = &self.rows[i];
        if t <= r.t || i + 1 == self.rows.len() {
            return self.poses[i];
        }
        arc(self.poses[i], r.v, r.omega, t - r.t)
    }

    /// The heading variance the odometry noise model accumulates from the first row to
    /// `t` (`k_θθ·Σ|Δθ| + k_θs·Σ|Δs|`; the variance between two times is the difference).
    /// `O(log rows)`.
    pub fn heading_variance_to(&self, t: f64, noise: &OdomNoise) -> f64 {
        let i = self.row_at(t);
        let r = &self.rows[i];
        let dt = if i + 1 < self.rows.len() {
            (t.min(self.rows[i + 1].t) - r.t).max(0.0)
        } else {
            0.0
        };
        let (d, a) = (
            self.cum[i][0] + r.v.abs() * dt,
            self.cum[i][1] + r.omega.abs() * dt,
        );
        noise.rot_per_rad * a + noise.rot_per_m * d
    }

    /// Covariance (world frame, x, y, θ) of the pose at `t1` given the pose at `t0 ≤ t1`:
    /// each command interval's translation `Δs` and rotation `Δθ` get the variances of
    /// `noise` (`σ²_s = k_ss|Δs| + k_sθ|Δθ|`, `σ²_θ = k_θθ|Δθ| + k_θs|Δs|`), propagated
    /// through the motion's Jacobians. `O(rows between)`.
    pub fn relative_cov(&self, t0: f64, t1: f64, noise: &OdomNoise) -> [[f64; 3]; 3] {
        let mut cov = Matrix3::<f64>::zeros();
        let mut p = self.pose_at(t0);
        let mut t = t0;
        let mut i = self.row_at(t0);
        while t < t1 {
            let r = self.rows[i];
            let end = if i + 1 < self.rows.len() {
                self.rows[i + 1].t.min(t1)
            } else {
                t1
            };
            let dt = (end - t).max(0.0);
            let (ds, dth) = (r.v * dt, r.omega * dt);
            let m = p[2] + dth / 2.0;
            let (s, c) = m.sin_cos();
            let f = Matrix3::new(1.0, 0.0, -ds * s, 0.0, 1.0, ds * c, 0.0, 0.0, 1.0);
            let g = nalgebra::Matrix3x2::new(c, -ds / 2.0 * s, s, ds / 2.0 * c, 0.0, 1.0);
            let q = nalgebra::Matrix2::new(
                noise.trans_per_m * ds.abs() + noise.trans_per_rad * dth.abs(),
                0.0,
                0.0,
                noise.rot_per_rad * dth.abs() + noise.rot_per_m * ds.abs(),
            );
            cov = f * cov * f.transpose() + g * q * g.transpose();
            p = arc(p, r.v, r.omega, dt);
            t = end;
            if i + 1 < self.rows.len() {
                i += 1;
            } else {
                break;
            }
        }
        let mut out = [[0.0; 3]; 3];
        for (a, row) in out.iter_mut().enumerate() {
            for (b, v) in row.iter_mut().enumerate() {
                *v = cov[(a, b)];
            }
        }
        out
    }
}

/// The ground-truth pose at `t` by linear interpolation (the heading along the shorter
/// arc); `None` outside the rows' span. `O(log rows)`.
pub fn groundtruth_at(gt: &[GtRow], t: f64) -> Option<[f64; 3]> {
    let first = gt.first()?;
    let last = gt.last()?;
    if t < first.t || t > last.t {
        return None;
    }
    let k = gt.partition_point(|r| r.t <= t);
    if k == gt.len() {
        return Some([last.x, last.y, last.theta]);
    }
    let (a, b) = (&gt[k - 1], &gt[k]);
    let u = if b.t > a.t {
        (t - a.t) / (b.t - a.t)
    } else {
        0.0
    };
    Some([
        a.x + u * (b.x - a.x),
        a.y + u * (b.y - a.y),
        wrap_angle(a.theta + u * wrap_angle(b.theta - a.theta)),
    ])
}
