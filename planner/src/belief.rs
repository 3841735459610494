//! Metric belief: an EKF over the robot pose and landmark positions.
//!
//! **State.** `x = [x, y, θ, l₁ₓ, l₁ᵧ, …]` with covariance `P`, landmarks in the order they
//! were initialised (a `BTreeMap` from id to slot keeps lookups deterministic).
//!
//! **Motion (odometry).** One reading is the chord length `ds` and the rotation `dθ` of a
//! tick (the odometry motion model's turn–translate–turn with half turns):
//! `x' = x + ds·cos(θ + dθ/2)`, `y' = y + ds·sin(θ + dθ/2)`, `θ' = θ + dθ`, with independent
//! Gaussian errors of variances `σ²_s = k_ss·|ds| + k_sθ·|dθ|`, `σ²_θ = k_θθ·|dθ| + k_θs·|ds|`
//! (variance linear in the motion, so the dead-reckoning variance grows with the path,
//! independent of the tick). Prediction: `P ← F P Fᵀ + G Q Gᵀ` on the pose rows/columns,
//! `O(n)` for n landmarks.
//!
//! **Measurements.** Range–bearing `z = (‖l − p‖, atan2(l_y − y, l_x − x) − θ)` with noise
//! `diag(σ_r², σ_b²)`, or bearing only. Update: the standard EKF with the innovation angle
//! wrapped, the `P − K H P` covariance update (symmetrised) and a χ² gate (`O(n²)` per measurement).
//! A new landmark seen with a range is initialised from the inverse measurement with the
//! full cross-covariance (`P_ll = G_x P_xx G_xᵀ + G_z R G_zᵀ`, `P_lx = G_x P_x·`).
//! **Bearing-only with delayed initialisation**: the first bearing of an unknown landmark is
//! stored with the pose estimate of that moment; once a later bearing's ray differs by
//! at least `min_parallax`, the two rays are triangulated and the landmark is initialised
//! from the current pose with that range and a range variance from the triangulation
//! geometry (`σ_r = r·σ_b·√2 / sin(parallax)` plus the stored pose's position spread,
//! inflated by `delayed_init_inflation`). This ignores the correlation with the earlier
//! pose (a known approximation, made conservative by the inflation).
//!
//! **Host pose.** [`Belief::set_host_pose`] lets a navigation stack supply the pose and
//! its covariance: the pose block is overwritten and its cross-covariances with the
//! landmarks are cleared (the host's estimate is treated as independent of the map).

use crate::error::{PlannerError, check_finite};
use crate::geom::{Pose2, wrap_angle};
use nalgebra::{DMatrix, DVector, Matrix2, Matrix3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Odometry noise: variance per metre and per radian of each reading's motion (the same
/// model as the simulator's, so a filter with matching parameters is consistent).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryNoise {
    /// Translation variance per metre (m²/m).
    pub trans_per_m: f64,
    /// Translation variance per radian (m²/rad).
    pub trans_per_rad: f64,
    /// Rotation variance per radian (rad²/rad).
    pub rot_per_rad: f64,
    /// Rotation variance per metre (rad²/m).
    pub rot_per_m: f64,
}

impl Default for OdometryNoise {
    fn default() -> Self {
        OdometryNoise {
            trans_per_m: 4e-4,
            trans_per_rad: 1e-5,
            rot_per_rad: 1e-3,
            rot_per_m: 1e-4,
        }
    }
}

impl OdometryNoise {
    /// Covariance of one reading `(ds, dθ)`.
    pub fn covariance(&self, odo: Odometry) -> Matrix2<f64> {
        let vs = self.trans_per_m * odo.ds.abs() + self.trans_per_rad * odo.dtheta.abs();
        let vt = self.rot_per_rad * odo.dtheta.abs() + self.rot_per_m * odo.ds.abs();
        Matrix2::new(vs.max(1e-12), 0.0, 0.0, vt.max(1e-12))
    }
}

/// Camera / range sensor noise and reach.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorNoise {
    /// Bearing (azimuth) standard deviation (degrees).
    pub azimuth_noise_deg: f64,
    /// Range standard deviation (m).
    #[serde(alias = "range_sigma")]
    pub range_noise: f64,
    /// Maximum sensing range (m).
    pub max_range: f64,
    /// Field of view (degrees, full angle; 360 for omnidirectional).
    pub fov_deg: f64,
}

impl Default for SensorNoise {
    fn default() -> Self {
        SensorNoise {
            azimuth_noise_deg: 1.0,
            range_noise: 0.02,
            max_range: 6.0,
            fov_deg: 360.0,
        }
    }
}

/// Parameters of the belief.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BeliefParams {
    /// Odometry noise model.
    pub odometry: OdometryNoise,
    /// Sensor noise model.
    pub sensor: SensorNoise,
    /// χ² gate on a measurement's normalised innovation (0 disables gating).
    pub gate: f64,
    /// Minimum ray-angle difference to triangulate a bearing-only landmark (rad).
    pub min_parallax: f64,
    /// Variance inflation of a delayed (bearing-only) initialisation.
    pub delayed_init_inflation: f64,
}

impl Default for BeliefParams {
    fn default() -> Self {
        BeliefParams {
            odometry: OdometryNoise::default(),
            sensor: SensorNoise::default(),
            gate: 16.0,
            min_parallax: 15f64.to_radians(),
            delayed_init_inflation: 4.0,
        }
    }
}

impl OdometryNoise {
    /// Check every variance: finite and in [0, 100]. O(1).
    ///
    /// # Errors
    /// [`PlannerError::InvalidParam`] / [`PlannerError::NonFinite`] naming the field.
    pub fn validate(&self) -> Result<(), PlannerError> {
        for (f, v) in [
            ("trans_per_m", self.trans_per_m),
            ("trans_per_rad", self.trans_per_rad),
            ("rot_per_rad", self.rot_per_rad),
            ("rot_per_m", self.rot_per_m),
        ] {
            crate::error::check_range(f, v, 0.0, 100.0)?;
        }
        Ok(())
    }
}

impl SensorNoise {
    /// Check every field: `azimuth_noise_deg` in (0, 180] degrees, `range_noise` in
    /// (0, 100] m, `max_range` in (0, 10 000] m, `fov_deg` in (0, 360] degrees. O(1).
    ///
    /// # Errors
    /// [`PlannerError::InvalidParam`] / [`PlannerError::NonFinite`] naming the field.
    pub fn validate(&self) -> Result<(), PlannerError> {
        use crate::error::check_range;
        check_range("azimuth_noise_deg", self.azimuth_noise_deg, 1e-9, 180.0)?;
        check_range("range_noise", self.range_noise, 1e-9, 100.0)?;
        check_range("max_range", self.max_range, 1e-9, 1e4)?;
        check_range("fov_deg", self.fov_deg, 1e-9, 360.0)
    }
}

impl BeliefParams {
    /// Check every field, the nested ones included (named `odometry.<field>`,
    /// `sensor.<field>`): `gate` in [0, 10⁶] (0 disables gating), `min_parallax` in
    /// [0, π/2] rad, `delayed_init_inflation` in [1, 10⁶]. O(1).
    ///
    /// # Errors
    /// [`PlannerError::InvalidParam`] / [`PlannerError::NonFinite`] naming the field.
    pub fn validate(&self) -> Result<(), PlannerError> {
        use crate::error::{check_range, within};
        self.odometry
            .validate()
            .map_err(|e| within("odometry", e))?;
        self.sensor.validate().map_err(|e| within("sensor", e))?;
        check_range("gate", self.gate, 0.0, 1e6)?;
        check_range(
            "min_parallax",
            self.min_parallax,
            0.0,
            std::f64::consts::FRAC_PI_2,
        )?;
        check_range(
            "delayed_init_inflation",
            self.delayed_init_inflation,
            1.0,
            1e6,
        )
    }
}

/// One odometry reading: chord length and rotation of the motion since the last reading.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Odometry {
    /// Translation along the chord (m, signed).
    pub ds: f64,
    /// Rotation (rad).
    pub dtheta: f64,
}

/// One landmark detection in the robot frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// Landmark id.
    pub id: u32,
    /// Bearing (rad, counter-clockwise from the heading).
    pub bearing: f64,
    /// Range to the landmark centre (m), if the sensor gives one.
    pub range: Option<f64>,
}

/// What an update did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct UpdateReport {
    /// Measurements applied as EKF updates.
    pub applied: usize,
    /// Landmarks newly added to the state.
    pub initialised: Vec<u32>,
    /// Bearing-only detections stored for delayed initialisation.
    pub deferred: usize,
    /// Measurements rejected by the χ² gate.
    pub rejected: usize,
}

#[derive(Debug, Clone)]
struct Pending {
    pose: Pose2,
    pos_var: f64,
    ray: f64,
}

/// Where the pose estimate comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum PoseSource {
    /// The EKF estimates the pose from odometry and landmarks (SLAM).
    Slam,
    /// A host navigation stack supplies the pose each cycle.
    Host,
}

/// The EKF belief over pose and landmarks. See the module documentation.
#[derive(Debug, Clone)]
pub struct Belief {
    params: BeliefParams,
    mean: DVector<f64>,
    cov: DMatrix<f64>,
    slots: BTreeMap<u32, usize>,
    pending: BTreeMap<u32, Pending>,
    source: PoseSource,
    /// χ² and degrees of freedom of the last gated update's innovation.
    last_nis: (f64, usize),
    /// Exponentially weighted sums of the landmark innovations' χ² (capped at the gate)
    /// and of their degrees of freedom (see [`Belief::consistency`]).
    nis_sum: f64,
    nis_dof: f64,
}

/// Forgetting factor per landmark measurement of [`Belief::consistency`] (a window of
/// about 200 measurements).
const NIS_FORGET: f64 = 0.995;

/// The motion model: next pose, Jacobian F wrt the pose, Jacobian G wrt the reading.
pub fn motion_model(pose: Pose2, odo: Odometry) -> (Pose2, Matrix3<f64>, nalgebra::Matrix3x2<f64>) {
    let m = pose.theta + odo.dtheta / 2.0;
    let (s, c) = m.sin_cos();
    let next = Pose2::new(
        pose.x + odo.ds * c,
        pose.y + odo.ds * s,
        wrap_angle(pose.theta + odo.dtheta),
    );
    let f = Matrix3::new(1.0, 0.0, -odo.ds * s, 0.0, 1.0, odo.ds * c, 0.0, 0.0, 1.0);
    let g = nalgebra::Matrix3x2::new(c, -odo.ds * s / 2.0, s, odo.ds * c / 2.0, 0.0, 1.0);
    (next, f, g)
}

/// Predicted range and bearing of landmark `l` from `pose`, with the Jacobians wrt the pose
/// (2×3) and the landmark (2×2). `None` when the landmark coincides with the robot.
pub fn range_bearing(
    pose: Pose2,
    l: [f64; 2],
) -> Option<([f64; 2], nalgebra::Matrix2x3<f64>, Matrix2<f64>)> {
    let dx = l[0] - pose.x;
    let dy = l[1] - pose.y;
    let q = dx * dx + dy * dy;
    if q < 1e-12 {
        return None;
    }
    let r = q.sqrt();
    let b = wrap_angle(dy.atan2(dx) - pose.theta);
    let hp = nalgebra::Matrix2x3::new(-dx / r, -dy / r, 0.0, dy / q, -dx / q, -1.0);
    let hl = Matrix2::new(dx / r, dy / r, -dy / q, dx / q);
    Some(([r, b], hp, hl))
}

impl Belief {
    /// A belief at `start` with pose covariance `start_cov` and no landmarks.
    pub fn new(
        start: Pose2,
        start_cov: Matrix3<f64>,
        params: BeliefParams,
    ) -> Result<Self, PlannerError> {
        check_finite("start", &[start.x, start.y, start.theta])?;
        check_finite("start_cov", start_cov.as_slice())?;
        check_psd(
            "start_cov",
            &DMatrix::from_column_slice(3, 3, start_cov.as_slice()),
        )?;
        check_finite(
            "belief params",
            &[
                params.sensor.azimuth_noise_deg,
                params.sensor.range_noise,
                params.sensor.max_range,
                params.sensor.fov_deg,
                params.gate,
                params.min_parallax,
                params.delayed_init_inflation,
            ],
        )?;
        if params.sensor.azimuth_noise_deg <= 0.0 || params.sensor.range_noise <= 0.0 {
            return Err(PlannerError::invalid("sensor", "noise sigmas must be > 0"));
        }
        Ok(Belief {
            params,
            mean: DVector::from_vec(vec![start.x, start.y, wrap_angle(start.theta)]),
            cov: DMatrix::from_column_slice(3, 3, start_cov.as_slice()),
            slots: BTreeMap::new(),
            pending: BTreeMap::new(),
            source: PoseSource::Slam,
            last_nis: (0.0, 0),
            nis_sum: 0.0,
            nis_dof: 0.0,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &BeliefParams {
        &self.params
    }

    /// Where the pose comes from.
    pub fn pose_source(&self) -> PoseSource {
        self.source
    }

    /// Mean pose.
    pub fn pose(&self) -> Pose2 {
        Pose2::new(self.mean[0], self.mean[1], self.mean[2])
    }

    /// Pose covariance (3×3).
    pub fn pose_covariance(&self) -> Matrix3<f64> {
        self.cov.fixed_view::<3, 3>(0, 0).into_owned()
    }

    /// Number of landmarks in the state.
    pub fn landmark_count(&self) -> usize {
        self.slots.len()
    }

    /// Ids of the landmarks in the state, ascending.
    pub fn landmark_ids(&self) -> Vec<u32> {
        self.slots.keys().copied().collect()
    }

    /// Mean and covariance of one landmark.
    pub fn landmark(&self, id: u32) -> Option<([f64; 2], Matrix2<f64>)> {
        let s = *self.slots.get(&id)?;
        let i = 3 + 2 * s;
        Some((
            [self.mean[i], self.mean[i + 1]],
            self.cov.fixed_view::<2, 2>(i, i).into_owned(),
        ))
    }

    /// All landmark means, ascending by id.
    pub fn landmarks(&self) -> Vec<(u32, [f64; 2])> {
        self.slots
            .iter()
            .map(|(&id, &s)| (id, [self.mean[3 + 2 * s], self.mean[4 + 2 * s]]))
            .collect()
    }

    /// Joint covariance of the pose and the given landmarks, in the order
    /// `[x, y, θ, l_ids[0], l_ids[1], …]`. O((3+2k)²).
    pub fn joint_covariance(&self, ids: &[u32]) -> Result<DMatrix<f64>, PlannerError> {
        let mut idx = vec![0, 1, 2];
        for &id in ids {
            let s = *self
                .slots
                .get(&id)
                .ok_or(PlannerError::UnknownLandmark(id))?;
            idx.push(3 + 2 * s);
            idx.push(4 + 2 * s);
        }
        let n = idx.len();
        Ok(DMatrix::from_fn(n, n, |r, c| self.cov[(idx[r], idx[c])]))
    }

    /// Full mean vector and covariance (pose then landmarks in slot order).
    pub fn state(&self) -> (&DVector<f64>, &DMatrix<f64>) {
        (&self.mean, &self.cov)
    }

    /// EKF prediction with one odometry reading. O(n).
    pub fn predict(&mut self, odo: Odometry) -> Result<(), PlannerError> {
        check_finite("odometry", &[odo.ds, odo.dtheta])?;
        let (next, f, g) = motion_model(self.pose(), odo);
        let q = g * self.params.odometry.covariance(odo) * g.transpose();
        let n = self.mean.len();
        self.mean[0] = next.x;
        self.mean[1] = next.y;
        self.mean[2] = next.theta;
        // P_pp ← F P_pp Fᵀ + Q ; P_pl ← F P_pl.
        let ppp = self.cov.fixed_view::<3, 3>(0, 0).into_owned();
        let new_pp = f * ppp * f.transpose() + q;
        if n > 3 {
            let ppl = self.cov.view((0, 3), (3, n - 3)).into_owned();
            let new_pl = f * ppl;
            self.cov.view_mut((0, 3), (3, n - 3)).copy_from(&new_pl);
            self.cov
                .view_mut((3, 0), (n - 3, 3))
                .copy_from(&new_pl.transpose());
        }
        self.cov.fixed_view_mut::<3, 3>(0, 0).copy_from(&new_pp);
        Ok(())
    }

    /// Replace the pose by a host-supplied estimate and switch to [`PoseSource::Host`].
    /// Cross-covariances of the pose with the landmarks are cleared. O(n).
    pub fn set_host_pose(&mut self, pose: Pose2, cov: Matrix3<f64>) -> Result<(), PlannerError> {
        check_finite("host pose", &[pose.x, pose.y, pose.theta])?;
        check_finite("host pose covariance", cov.as_slice())?;
        check_psd(
            "host pose covariance",
            &DMatrix::from_column_slice(3, 3, cov.as_slice()),
        )?;
        let n = self.mean.len();
        self.mean[0] = pose.x;
        self.mean[1] = pose.y;
        self.mean[2] = wrap_angle(pose.theta);
        if n > 3 {
            self.cov.view_mut((0, 3), (3, n - 3)).fill(0.0);
            self.cov.view_mut((3, 0), (n - 3, 3)).fill(0.0);
        }
        self.cov.fixed_view_mut::<3, 3>(0, 0).copy_from(&cov);
        self.source = PoseSource::Host;
        Ok(())
    }

    /// An EKF update with a direct measurement `z` of the pose (e.g. from scan matching)
    /// with covariance `cov`; χ²-gated like the landmark updates (a rejected one returns
    /// `false`). The pose–landmark cross-covariances carry the correction to the
    /// landmarks. O(n²).
    ///
    /// # Errors
    /// [`PlannerError::NonFinite`] for a non-finite measurement,
    /// [`PlannerError::NotPositiveDefinite`] for a bad covariance.
    pub fn update_pose(&mut self, z: Pose2, cov: Matrix3<f64>) -> Result<bool, PlannerError> {
        check_finite("pose measurement", &[z.x, z.y, z.theta])?;
        check_finite("pose measurement covariance", cov.as_slice())?;
        let n = self.mean.len();
        let nu = DVector::from_vec(vec![
            z.x - self.mean[0],
            z.y - self.mean[1],
            wrap_angle(z.theta - self.mean[2]),
        ]);
        let ph = self.cov.columns(0, 3).into_owned();
        let s = self.cov.view((0, 0), (3, 3)).into_owned()
            + DMatrix::from_column_slice(3, 3, cov.as_slice());
        debug_assert_eq!(self.cov.nrows(), n);
        self.gated_update(&ph, s, &nu, "pose innovation covariance")
    }

    /// Apply one cycle's detections (in input order). Unknown landmarks with a range are
    /// initialised; unknown bearing-only ones go through delayed initialisation.
    /// O(m·n²) for m detections.
    pub fn update(&mut self, observations: &[Observation]) -> Result<UpdateReport, PlannerError> {
        for (i, o) in observations.iter().enumerate() {
            check_finite(&format!("observations[{i}].bearing"), &[o.bearing])?;
            if let Some(r) = o.range {
                check_finite(&format!("observations[{i}].range"), &[r])?;
                if r <= 0.0 {
                    return Err(PlannerError::invalid(
                        format!("observations[{i}].range"),
                        "must be > 0",
                    ));
                }
            }
        }
        let mut rep = UpdateReport::default();
        for o in observations {
            if let Some(&s) = self.slots.get(&o.id) {
                if self.update_known(s, o)? {
                    rep.applied += 1;
                } else {
                    rep.rejected += 1;
                }
            } else if let Some(r) = o.range {
                self.init_range_bearing(o.id, r, o.bearing, 1.0)?;
                rep.initialised.push(o.id);
            } else if self.try_delayed_init(o)? {
                rep.initialised.push(o.id);
            } else {
                rep.deferred += 1;
            }
        }
        Ok(rep)
    }

    fn update_known(&mut self, slot: usize, o: &Observation) -> Result<bool, PlannerError> {
        let n = self.mean.len();
        let li = 3 + 2 * slot;
        let l = [self.mean[li], self.mean[li + 1]];
        let Some((zp, hp, hl)) = range_bearing(self.pose(), l) else {
            return Ok(false);
        };
        let sn = self.params.sensor;
        let (rows, innov, rdiag): (usize, Vec<f64>, Vec<f64>) = match o.range {
            Some(r) => (
                2,
                vec![r - zp[0], wrap_angle(o.bearing - zp[1])],
                vec![
                    sn.range_noise.powi(2),
                    sn.azimuth_noise_deg.to_radians().powi(2),
                ],
            ),
            None => (
                1,
                vec![wrap_angle(o.bearing - zp[1])],
                vec![sn.azimuth_noise_deg.to_radians().powi(2)],
            ),
        };
        let mut h = DMatrix::zeros(rows, n);
        let off = 2 - rows; // bearing-only uses the second row
        for r in 0..rows {
            for c in 0..3 {
                h[(r, c)] = hp[(r + off, c)];
            }
            for c in 0..2 {
                h[(r, li + c)] = hl[(r + off, c)];
            }
        }
        let rmat = DMatrix::from_diagonal(&DVector::from_vec(rdiag));
        let ph = &self.cov * h.transpose();
        let s = &h * &ph + &rmat;
        let ok = self.gated_update(&ph, s, &DVector::from_vec(innov), "innovation covariance")?;
        let (d2, dof) = self.last_nis;
        let cap = if self.params.gate > 0.0 {
            self.params.gate
        } else {
            f64::INFINITY
        };
        self.nis_sum = NIS_FORGET * self.nis_sum + d2.min(cap);
        self.nis_dof = NIS_FORGET * self.nis_dof + dof as f64;
        Ok(ok)
    }

    /// The filter's own consistency: the mean normalised innovation squared per degree
    /// of freedom of its recent landmark measurements (χ² of each innovation against its
    /// predicted covariance, capped at the gate, weighted by `0.995^age`). A consistent
    /// filter gives about 1; above 1 its covariance is too small for what it measures.
    /// 1 before the first measurement. `O(1)`.
    pub fn consistency(&self) -> f64 {
        if self.nis_dof > 0.0 {
            self.nis_sum / self.nis_dof
        } else {
            1.0
        }
    }

    /// Mean `[xa, ya, xb, yb, xc, yc]` and covariance of the positions of three
    /// landmarks, `None` when one is not in the state. `O(1)`.
    pub fn landmarks_gaussian(&self, ids: [u32; 3]) -> Option<([f64; 6], [[f64; 6]; 6])> {
        let mut idx = [0usize; 6];
        for (k, id) in ids.iter().enumerate() {
            let s = *self.slots.get(id)?;
            idx[2 * k] = 3 + 2 * s;
            idx[2 * k + 1] = 4 + 2 * s;
        }
        let mean = std::array::from_fn(|i| self.mean[idx[i]]);
        let cov = std::array::from_fn(|r| std::array::from_fn(|c| self.cov[(idx[r], idx[c])]));
        Some((mean, cov))
    }

    /// The gated EKF correction shared by every update: with `ph` = P Hᵀ, the innovation
    /// covariance `s` and the innovation `nu`, apply x ← x + K ν and P ← P − K (H P)
    /// (symmetrised) unless ν's χ² exceeds the gate (then `false`). O(n²·rows).
    fn gated_update(
        &mut self,
        ph: &DMatrix<f64>,
        s: DMatrix<f64>,
        nu: &DVector<f64>,
        what: &str,
    ) -> Result<bool, PlannerError> {
        let s_inv = s
            .cholesky()
            .ok_or_else(|| PlannerError::NotPositiveDefinite(what.into()))?
            .inverse();
        let d2 = (nu.transpose() * &s_inv * nu)[(0, 0)];
        self.last_nis = (d2, nu.len());
        if self.params.gate > 0.0 && d2 > self.params.gate {
            return Ok(false);
        }
        let k = ph * &s_inv;
        self.mean += &k * nu;
        self.mean[2] = wrap_angle(self.mean[2]);
        self.cov -= &k * ph.transpose();
        let p = &self.cov;
        self.cov = (p + p.transpose()) * 0.5;
        Ok(true)
    }

    fn init_range_bearing(
        &mut self,
        id: u32,
        r: f64,
        b: f64,
        inflation: f64,
    ) -> Result<(), PlannerError> {
        let pose = self.pose();
        let a = pose.theta + b;
        let (s, c) = a.sin_cos();
        let l = [pose.x + r * c, pose.y + r * s];
        let gx = nalgebra::Matrix2x3::new(1.0, 0.0, -r * s, 0.0, 1.0, r * c);
        let gz = Matrix2::new(c, -r * s, s, r * c);
        let sn = self.params.sensor;
        let rm = Matrix2::new(
            sn.range_noise.powi(2) * inflation,
            0.0,
            0.0,
            sn.azimuth_noise_deg.to_radians().powi(2) * inflation,
        );
        let n = self.mean.len();
        let pxx = self.cov.fixed_view::<3, 3>(0, 0).into_owned();
        let pll = gx * pxx * gx.transpose() + gz * rm * gz.transpose();
        let plx = gx * self.cov.view((0, 0), (3, n)); // 2×n
        let mut cov = DMatrix::zeros(n + 2, n + 2);
        cov.view_mut((0, 0), (n, n)).copy_from(&self.cov);
        cov.view_mut((n, 0), (2, n)).copy_from(&plx);
        cov.view_mut((0, n), (n, 2)).copy_from(&plx.transpose());
        cov.view_mut((n, n), (2, 2)).copy_from(&pll);
        let mut mean = DVector::zeros(n + 2);
        mean.rows_mut(0, n).copy_from(&self.mean);
        mean[n] = l[0];
        mean[n + 1] = l[1];
        self.mean = mean;
        self.cov = cov;
        let slot = self.slots.len();
        self.slots.insert(id, slot);
        self.pending.remove(&id);
        Ok(())
    }

    fn try_delayed_init(&mut self, o: &Observation) -> Result<bool, PlannerError> {
        let pose = self.pose();
        let ray = wrap_angle(pose.theta + o.bearing);
        let pc = self.pose_covariance();
        let pos_var = pc[(0, 0)] + pc[(1, 1)];
        let Some(p) = self.pending.get(&o.id).cloned() else {
            self.pending.insert(o.id, Pending { pose, pos_var, ray });
            return Ok(false);
        };
        let parallax = wrap_angle(ray - p.ray).abs();
        if parallax < self.params.min_parallax {
            return Ok(false);
        }
        // Intersect p.pose + s·u1 with pose + t·u2.
        let u1 = [p.ray.cos(), p.ray.sin()];
        let u2 = [ray.cos(), ray.sin()];
        let det = u1[0] * (-u2[1]) - u1[1] * (-u2[0]);
        if det.abs() < 1e-9 {
            return Ok(false);
        }
        let bx = pose.x - p.pose.x;
        let by = pose.y - p.pose.y;
        let s = (bx * (-u2[1]) - by * (-u2[0])) / det;
        let t = (u1[0] * by - u1[1] * bx) / det;
        if s <= 0.0 || t <= 0.0 {
            // Rays diverge: restart from this detection.
            self.pending.insert(o.id, Pending { pose, pos_var, ray });
            return Ok(false);
        }
        let sb = self.params.sensor.azimuth_noise_deg.to_radians();
        let sin_p = parallax.sin().abs().max(1e-3);
        let cos_p = parallax.cos();
        // Shift of the intersection along the current ray under each ray's bearing noise,
        // plus the spread of the stored position across the current ray.
        let sigma_r = ((s * s + t * t * cos_p * cos_p) * sb * sb / (sin_p * sin_p)
            + p.pos_var / (sin_p * sin_p))
            .sqrt();
        let infl = self.params.delayed_init_inflation.max(1.0);
        let saved = self.params.sensor.range_noise;
        self.params.sensor.range_noise = sigma_r;
        let res = self.init_range_bearing(o.id, t, o.bearing, infl);
        self.params.sensor.range_noise = saved;
        res?;
        Ok(true)
    }

    /// Normalised estimation error squared of the pose against a true pose:
    /// `eᵀ P_pp⁻¹ e` with the heading error wrapped (3 degrees of freedom).
    pub fn pose_nees(&self, truth: Pose2) -> Result<f64, PlannerError> {
        let e = nalgebra::Vector3::new(
            truth.x - self.mean[0],
            truth.y - self.mean[1],
            wrap_angle(truth.theta - self.mean[2]),
        );
        let inv = self
            .pose_covariance()
            .try_inverse()
            .ok_or_else(|| PlannerError::NotPositiveDefinite("pose covariance".into()))?;
        Ok((e.transpose() * inv * e)[(0, 0)])
    }
}

fn check_psd(name: &str, m: &DMatrix<f64>) -> Result<(), PlannerError> {
    let sym = (m - m.transpose()).abs().max();
    if sym > 1e-9 * (1.0 + m.abs().max()) {
        return Err(PlannerError::invalid(name, "must be symmetric"));
    }
    if m.clone().cholesky().is_none() {
        return Err(PlannerError::NotPositiveDefinite(name.to_string()));
    }
    Ok(())
}

/// The metric belief as the qualitative map reads it (for the triplets never seen
/// together).
impl qmap::qualmap::MetricBelief for Belief {
    fn landmarks_gaussian(&self, ids: [u32; 3]) -> Option<([f64; 6], [[f64; 6]; 6])> {
        Belief::landmarks_gaussian(self, ids)
    }
    fn consistency(&self) -> f64 {
        Belief::consistency(self)
    }
    fn landmark_position(&self, id: u32) -> Option<[f64; 2]> {
        self.landmark(id).map(|(p, _)| p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_bearing_jacobian_matches_finite_differences() {
        let pose = Pose2::new(0.3, -0.2, 0.4);
        let l = [2.0, 1.5];
        let (z, hp, hl) = range_bearing(pose, l).unwrap();
        let e = 1e-6;
        for c in 0..3 {
            let mut p2 = pose;
            match c {
                0 => p2.x += e,
                1 => p2.y += e,
                _ => p2.theta += e,
            }
            let (z2, _, _) = range_bearing(p2, l).unwrap();
            assert!(((z2[0] - z[0]) / e - hp[(0, c)]).abs() < 1e-4);
            assert!((wrap_angle(z2[1] - z[1]) / e - hp[(1, c)]).abs() < 1e-4);
        }
        for c in 0..2 {
            let mut l2 = l;
            l2[c] += e;
            let (z2, _, _) = range_bearing(pose, l2).unwrap();
            assert!(((z2[0] - z[0]) / e - hl[(0, c)]).abs() < 1e-4);
            assert!((wrap_angle(z2[1] - z[1]) / e - hl[(1, c)]).abs() < 1e-4);
        }
    }

    #[test]
    fn init_and_update_shrink_uncertainty() {
        let mut b = Belief::new(
            Pose2::default(),
            Matrix3::identity() * 1e-4,
            BeliefParams::default(),
        )
        .unwrap();
        let rep = b
            .update(&[Observation {
                id: 7,
                bearing: 0.5,
                range: Some(2.0),
            }])
            .unwrap();
        assert_eq!(rep.initialised, vec![7]);
        let (_, c0) = b.landmark(7).unwrap();
        b.update(&[Observation {
            id: 7,
            bearing: 0.5,
            range: Some(2.0),
        }])
        .unwrap();
        let (m, c1) = b.landmark(7).unwrap();
        assert!(c1.trace() < c0.trace());
        assert!((m[0] - 2.0 * 0.5f64.cos()).abs() < 0.05);
        assert!(b.landmark(8).is_none());
        assert!(b.joint_covariance(&[8]).is_err());
    }

    #[test]
    fn bearing_only_delayed_init_triangulates() {
        let mut b = Belief::new(
            Pose2::default(),
            Matrix3::identity() * 1e-6,
            BeliefParams::default(),
        )
        .unwrap();
        let l = [3.0, 2.0];
        let mut pose = Pose2::default();
        let mut inited = false;
        for _ in 0..40 {
            let bearing = wrap_angle((l[1] - pose.y).atan2(l[0] - pose.x) - pose.theta);
            let rep = b
                .update(&[Observation {
                    id: 1,
                    bearing,
                    range: None,
                }])
                .unwrap();
            if !rep.initialised.is_empty() {
                inited = true;
                break;
            }
            b.predict(Odometry {
                ds: 0.1,
                dtheta: 0.0,
            })
            .unwrap();
            pose.x += 0.1;
        }
        assert!(inited);
        let (m, _) = b.landmark(1).unwrap();
        assert!(crate::geom::dist(m, l) < 0.2, "{m:?}");
    }

    #[test]
    fn bad_input_is_an_error() {
        let mut b = Belief::new(
            Pose2::default(),
            Matrix3::identity(),
            BeliefParams::default(),
        )
        .unwrap();
        assert!(
            b.predict(Odometry {
                ds: f64::NAN,
                dtheta: 0.0
            })
            .is_err()
        );
        assert!(
            b.update(&[Observation {
                id: 1,
                bearing: 0.0,
                range: Some(-1.0)
            }])
            .is_err()
        );
        assert!(
            b.set_host_pose(Pose2::default(), -Matrix3::identity())
                .is_err()
        );
        assert!(Belief::new(Pose2::default(), Matrix3::zeros(), BeliefParams::default()).is_err());
    }
}
