//! Focused mapping: collision probability along a path, and the two-stage selection of
//! landmarks (stage 1) and measurements (stage 2).
//!
//! **Collision probability.** At a path point x with predicted position covariance Σ(x)
//! and nearest obstacle point x_obs, the seed's approximation is
//! `P(x) ≈ exp(−δᵀ Σ(x)⁻¹ δ)` where δ is the clearance vector: x − x_obs shortened by the
//! robot radius (so a robot touching the obstacle has P = 1). A calibrated alternative,
//! [`CollisionModel::HalfPlane`], treats the obstacle locally as a half-plane:
//! `P = Φ(−c/σ_n)` with c the clearance and σ_n² = nᵀΣn the variance across it.
//!
//! **Stage 1** ([`select_focused_landmarks`]): predict Σ(x) along the path by propagating
//! the EKF covariance of [pose, candidate landmarks] with the odometry noise of each leg and
//! the range–bearing measurements the robot expects of the landmarks it keeps (within
//! range and field of view); greedily add the landmark whose upkeep lowers the worst
//! collision probability most, until it no longer drops, a budget is reached, or it is below
//! a target. Cost O(F·L·T·(3+2L)²) for F chosen among L landmarks over T path points.
//!
//! **Stage 2** ([`greedy_select`], [`relaxation_bound`], [`brute_force_select`]): choose
//! at most k of m measurements (information contributions Aᵢ Aᵢᵀ, Aᵢ d×lᵢ) maximising
//! `log det(Λ₀ + Σ Aᵢ Aᵢᵀ)`. Greedy uses the matrix determinant lemma: the gain of i is
//! `log det(I + Aᵢᵀ Σ Aᵢ)` with Σ = Λ⁻¹, and Σ is kept by Woodbury rank-lᵢ updates,
//! O(k·m·d²). The convex relaxation `max log det(Λ₀ + Σ wᵢ Aᵢ Aᵢᵀ), Σ wᵢ = k, 0 ≤ w ≤ 1`
//! is solved with clarabel using only second-order and exponential cones (no PSD cone,
//! pure Rust) by the D-optimal-design SOCP of Sagnol & Harman (2015): with Λ₀ = H₀H₀ᵀ,
//! variables Zᵢ (lᵢ×d), a lower-triangular J (d×d), tᵢⱼ ≥ 0,
//! `Σᵢ Hᵢ Zᵢ = J`, `‖Zᵢ eⱼ‖² ≤ tᵢⱼ wᵢ` (rotated cones; w₀ = 1), `Σᵢ tᵢⱼ ≤ Jⱼⱼ`, and
//! `τⱼ ≤ log Jⱼⱼ` (exponential cones); maximising Σ τⱼ gives exactly log det M(w). The
//! reported bound is certified independently of the solver's tolerance: for any w,
//! concavity gives `max_P f ≤ f(w) + max_{s∈P} ∇f(w)ᵀ(s − w)` with
//! `∂f/∂wᵢ = tr(Aᵢᵀ M(w)⁻¹ Aᵢ)` and the inner max = the sum of the k largest gradients
//! minus ∇fᵀw. So `bound` ≥ every selection's log det, whatever the solver returned.

use crate::belief::{OdometryNoise, SensorNoise, motion_model, range_bearing};
use crate::error::{PlannerError, check_finite};
use crate::geom::{Pose2, wrap_angle};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, Matrix2};
use serde::{Deserialize, Serialize};

/// Which collision-probability approximation to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[non_exhaustive]
pub enum CollisionModel {
    /// The seed's `exp(−δᵀ Σ⁻¹ δ)`.
    #[default]
    SeedExp,
    /// Local half-plane Gaussian tail `Φ(−c/σ_n)`.
    HalfPlane,
}

/// Standard normal CDF (Abramowitz–Stegun 7.1.26 via erf, |error| < 1.5e-7).
pub fn normal_cdf(x: f64) -> f64 {
    let z = x / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * z.abs());
    let y = 1.0
        - (((((1.061_405_429 * t - 1.453_152_027) * t) + 1.421_413_741) * t - 0.284_496_736) * t
            + 0.254_829_592)
            * t
            * (-z * z).exp();
    let erf = if z >= 0.0 { y } else { -y };
    0.5 * (1.0 + erf)
}

/// Collision probability of a disc robot of `radius` at `x` with position covariance `cov`,
/// given the nearest obstacle point `x_obs`. O(1).
pub fn collision_probability(
    x: [f64; 2],
    cov: &Matrix2<f64>,
    x_obs: [f64; 2],
    radius: f64,
    model: CollisionModel,
) -> f64 {
    let dx = x[0] - x_obs[0];
    let dy = x[1] - x_obs[1];
    let d = dx.hypot(dy);
    let c = d - radius;
    if c <= 0.0 {
        return 1.0;
    }
    let n = [dx / d, dy / d];
    match model {
        CollisionModel::SeedExp => {
            let Some(inv) = cov.try_inverse() else {
                return 0.0;
            };
            let dv = nalgebra::Vector2::new(n[0] * c, n[1] * c);
            (-(dv.transpose() * inv * dv)[(0, 0)]).exp().min(1.0)
        }
        CollisionModel::HalfPlane => {
            let nv = nalgebra::Vector2::new(n[0], n[1]);
            let var = (nv.transpose() * cov * nv)[(0, 0)];
            if var <= 0.0 {
                return 0.0;
            }
            normal_cdf(-c / var.sqrt())
        }
    }
}

/// Nearest obstacle point oracle (implemented for `topo_graph::ObstacleSet` and closures).
pub trait NearestObstacle {
    /// The nearest obstacle surface point to `p`, if any obstacle exists.
    fn nearest_obstacle(&self, p: [f64; 2]) -> Option<[f64; 2]>;
}

impl<F: Fn([f64; 2]) -> Option<[f64; 2]>> NearestObstacle for F {
    fn nearest_obstacle(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        self(p)
    }
}

impl NearestObstacle for topo_graph::ObstacleSet {
    fn nearest_obstacle(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        self.nearest_point(topo_graph::Point::new(p[0], p[1]))
            .map(|q| [q.x, q.y])
    }
}

/// A landmark available for upkeep: id, mean position.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LandmarkPrior {
    /// Landmark id.
    pub id: u32,
    /// Mean position.
    pub position: [f64; 2],
}

/// Predicted pose covariances (3×3) at each pose of `path`, starting from the joint
/// covariance `p0` of [pose, landmarks in `landmarks` order], propagating the odometry noise
/// of each leg (each leg = rotate to the next point's heading then translate, one odometry
/// reading) and updating with the expected range–bearing measurements of every landmark
/// within the sensor's range and field of view (covariance only: no measurement values are
/// needed). O(T·(3+2L)²·L).
pub fn predict_path_covariance(
    p0: &DMatrix<f64>,
    landmarks: &[LandmarkPrior],
    path: &[Pose2],
    odometry: &OdometryNoise,
    sensor: &SensorNoise,
) -> Result<Vec<nalgebra::Matrix3<f64>>, PlannerError> {
    let n = 3 + 2 * landmarks.len();
    if p0.nrows() != n || p0.ncols() != n {
        return Err(PlannerError::invalid(
            "p0",
            format!("expected {n}×{n} for {} landmarks", landmarks.len()),
        ));
    }
    check_finite("p0", p0.as_slice())?;
    let mut p = p0.clone();
    let mut out = Vec::with_capacity(path.len());
    let rdiag = [
        sensor.range_noise.powi(2),
        sensor.azimuth_noise_deg.to_radians().powi(2),
    ];
    for (k, pose) in path.iter().enumerate() {
        check_finite("path pose", &[pose.x, pose.y, pose.theta])?;
        if k > 0 {
            let prev = path[k - 1];
            let ds = (pose.x - prev.x).hypot(pose.y - prev.y);
            let dth = wrap_angle(pose.theta - prev.theta);
            let odo = crate::belief::Odometry { ds, dtheta: dth };
            let (_, f, g) = motion_model(prev, odo);
            let q = g * odometry.covariance(odo) * g.transpose();
            let ppp = p.fixed_view::<3, 3>(0, 0).into_owned();
            let new_pp = f * ppp * f.transpose() + q;
            if n > 3 {
                let ppl = p.view((0, 3), (3, n - 3)).into_owned();
                let new_pl = f * ppl;
                p.view_mut((0, 3), (3, n - 3)).copy_from(&new_pl);
                p.view_mut((3, 0), (n - 3, 3))
                    .copy_from(&new_pl.transpose());
            }
            p.fixed_view_mut::<3, 3>(0, 0).copy_from(&new_pp);
        }
        for (j, l) in landmarks.iter().enumerate() {
            if !visible(pose, l.position, sensor) {
                continue;
            }
            let Some((_, hp, hl)) = range_bearing(*pose, l.position) else {
                continue;
            };
            let li = 3 + 2 * j;
            for row in 0..2 {
                // Sequential scalar updates (the two rows have independent noise).
                let mut h = vec![0.0; n];
                h[..3].copy_from_slice(&[hp[(row, 0)], hp[(row, 1)], hp[(row, 2)]]);
                h[li] = hl[(row, 0)];
                h[li + 1] = hl[(row, 1)];
                let hv = nalgebra::DVector::from_vec(h);
                let ph = &p * &hv;
                let s = hv.dot(&ph) + rdiag[row];
                p -= (&ph * ph.transpose()) / s;
            }
        }
        let pp = p.fixed_view::<3, 3>(0, 0).into_owned();
        out.push((pp + pp.transpose()) * 0.5);
    }
    Ok(out)
}

/// Whether `l` is within the sensor's range and field of view from `pose`.
pub fn visible(pose: &Pose2, l: [f64; 2], sensor: &SensorNoise) -> bool {
    let dx = l[0] - pose.x;
    let dy = l[1] - pose.y;
    let r = dx.hypot(dy);
    if r > sensor.max_range || r < 1e-9 {
        return false;
    }
    let b = wrap_angle(dy.atan2(dx) - pose.theta);
    b.abs() <= sensor.fov_deg.to_radians() / 2.0 + 1e-12
}

/// Collision probability at every path pose and its maximum.
pub fn path_collision_probabilities(
    path: &[Pose2],
    covs: &[nalgebra::Matrix3<f64>],
    obstacles: &dyn NearestObstacle,
    radius: f64,
    model: CollisionModel,
) -> (Vec<f64>, f64) {
    let probs: Vec<f64> = path
        .iter()
        .zip(covs)
        .map(|(p, c)| match obstacles.nearest_obstacle(p.xy()) {
            None => 0.0,
            Some(o) => {
                let c2 = c.fixed_view::<2, 2>(0, 0).into_owned();
                collision_probability(p.xy(), &c2, o, radius, model)
            }
        })
        .collect();
    let worst = probs.iter().copied().fold(0.0, f64::max);
    (probs, worst)
}

/// Parameters of stage 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FocusParams {
    /// Robot radius (m).
    pub robot_radius: f64,
    /// Collision model.
    pub model: CollisionModel,
    /// Largest number of focused landmarks.
    pub max_landmarks: usize,
    /// Stop once the worst collision probability is at or below this.
    pub target_probability: f64,
    /// Smallest improvement of the worst probability that justifies another landmark.
    pub min_improvement: f64,
}

impl Default for FocusParams {
    fn default() -> Self {
        FocusParams {
            robot_radius: 0.2,
            model: CollisionModel::SeedExp,
            max_landmarks: 4,
            target_probability: 1e-3,
            min_improvement: 1e-4,
        }
    }
}

/// Result of stage 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FocusedSelection {
    /// Chosen landmark ids, in the order chosen.
    pub landmarks: Vec<u32>,
    /// Worst collision probability along the path with odometry only (no landmark kept).
    pub worst_without: f64,
    /// Worst collision probability after each addition.
    pub worst_after: Vec<f64>,
    /// Per-pose collision probability with the final selection.
    pub probabilities: Vec<f64>,
}

/// Stage 1: greedily choose the landmarks whose upkeep lowers the worst collision
/// probability along `path`. `joint` is the joint covariance of [pose, all `landmarks`]
/// (as from [`crate::belief::Belief::joint_covariance`]). O(F·L·T·(3+2F)²).
pub fn select_focused_landmarks(
    joint: &DMatrix<f64>,
    landmarks: &[LandmarkPrior],
    path: &[Pose2],
    obstacles: &dyn NearestObstacle,
    odometry: &OdometryNoise,
    sensor: &SensorNoise,
    params: &FocusParams,
) -> Result<FocusedSelection, PlannerError> {
    let n = 3 + 2 * landmarks.len();
    if joint.nrows() != n || joint.ncols() != n {
        return Err(PlannerError::invalid("joint", format!("expected {n}×{n}")));
    }
    let sub = |chosen: &[usize]| -> DMatrix<f64> {
        let mut idx = vec![0, 1, 2];
        for &j in chosen {
            idx.push(3 + 2 * j);
            idx.push(4 + 2 * j);
        }
        DMatrix::from_fn(idx.len(), idx.len(), |r, c| joint[(idx[r], idx[c])])
    };
    let eval = |chosen: &[usize]| -> Result<(Vec<f64>, f64), PlannerError> {
        let lms: Vec<LandmarkPrior> = chosen.iter().map(|&j| landmarks[j]).collect();
        let covs = predict_path_covariance(&sub(chosen), &lms, path, odometry, sensor)?;
        Ok(path_collision_probabilities(
            path,
            &covs,
            obstacles,
            params.robot_radius,
            params.model,
        ))
    };
    let (mut probs, worst0) = eval(&[])?;
    let mut worst = worst0;
    let mut chosen: Vec<usize> = Vec::new();
    let mut worst_after = Vec::new();
    while chosen.len() < params.max_landmarks && worst > params.target_probability {
        let mut best: Option<(usize, f64, Vec<f64>)> = None;
        for j in 0..landmarks.len() {
            if chosen.contains(&j) {
                continue;
            }
            let mut trial = chosen.clone();
            trial.push(j);
            let (p, w) = eval(&trial)?;
            if best.as_ref().is_none_or(|b| w < b.1) {
                best = Some((j, w, p));
            }
        }
        match best {
            Some((j, w, p)) if worst - w >= params.min_improvement => {
                chosen.push(j);
                worst = w;
                probs = p;
                worst_after.push(w);
            }
            _ => break,
        }
    }
    Ok(FocusedSelection {
        landmarks: chosen.iter().map(|&j| landmarks[j].id).collect(),
        worst_without: worst0,
        worst_after,
        probabilities: probs,
    })
}

/// A stage-2 instance: prior information Λ₀ (d×d, positive definite), candidate
/// measurements as information factors Aᵢ (d×lᵢ, contribution AᵢAᵢᵀ), and the budget k.
#[derive(Debug, Clone, PartialEq)]
pub struct SelectionProblem {
    /// Prior information Λ₀.
    pub prior: DMatrix<f64>,
    /// Information factors of the candidate measurements.
    pub factors: Vec<DMatrix<f64>>,
    /// Budget: at most k measurements.
    pub k: usize,
}

/// A chosen subset and its log det.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    /// Chosen candidate indices (ascending).
    pub chosen: Vec<usize>,
    /// log det(Λ₀ + Σ_chosen AᵢAᵢᵀ).
    pub log_det: f64,
}

/// The convex relaxation's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RelaxationResult {
    /// The relaxed weights w (clamped to [0, 1]).
    pub weights: Vec<f64>,
    /// Certified upper bound on every selection's log det (see the module docs).
    pub bound: f64,
    /// The solver's optimal objective (log det M(w*) up to its tolerance); when the solver
    /// stalled (see `status`), log det at the returned weights.
    pub solver_value: f64,
    /// log det M(w) at the returned weights.
    pub value_at_weights: f64,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Solver status text.
    pub status: String,
}

impl SelectionProblem {
    /// Check dimensions, finiteness and that Λ₀ is positive definite.
    pub fn validate(&self) -> Result<usize, PlannerError> {
        let d = self.prior.nrows();
        if d == 0 || self.prior.ncols() != d {
            return Err(PlannerError::invalid(
                "prior",
                "must be square and non-empty",
            ));
        }
        check_finite("prior", self.prior.as_slice())?;
        if self.prior.clone().cholesky().is_none() {
            return Err(PlannerError::NotPositiveDefinite("prior".into()));
        }
        for (i, a) in self.factors.iter().enumerate() {
            if a.nrows() != d || a.ncols() == 0 {
                return Err(PlannerError::invalid(
                    format!("factors[{i}]"),
                    format!("must have {d} rows and at least one column"),
                ));
            }
            check_finite(&format!("factors[{i}]"), a.as_slice())?;
        }
        if self.k > self.factors.len() {
            return Err(PlannerError::invalid(
                "k",
                format!(
                    "budget {} exceeds the {} candidates",
                    self.k,
                    self.factors.len()
                ),
            ));
        }
        Ok(d)
    }

    /// The information matrix M(w) = Λ₀ + Σ wᵢ AᵢAᵢᵀ.
    pub fn information(&self, w: &[f64]) -> DMatrix<f64> {
        let mut m = self.prior.clone();
        for (a, &wi) in self.factors.iter().zip(w) {
            if wi != 0.0 {
                m += a * a.transpose() * wi;
            }
        }
        m
    }

    /// log det M(w) (−∞ if not positive definite). O(m·d² + d³).
    pub fn log_det(&self, w: &[f64]) -> f64 {
        log_det_pd(&self.information(w))
    }

    /// log det of a subset.
    pub fn subset_log_det(&self, chosen: &[usize]) -> f64 {
        let mut w = vec![0.0; self.factors.len()];
        for &i in chosen {
            if i < w.len() {
                w[i] = 1.0;
            }
        }
        self.log_det(&w)
    }
}

fn log_det_pd(m: &DMatrix<f64>) -> f64 {
    match m.clone().cholesky() {
        Some(c) => 2.0 * c.l().diagonal().iter().map(|v| v.ln()).sum::<f64>(),
        None => f64::NEG_INFINITY,
    }
}

/// Greedy selection with rank-lᵢ (matrix determinant lemma) updates. O(k·m·d²) for lᵢ = 1.
pub fn greedy_select(problem: &SelectionProblem) -> Result<Selection, PlannerError> {
    let d = problem.validate()?;
    let mut sigma = problem
        .prior
        .clone()
        .cholesky()
        .ok_or_else(|| PlannerError::NotPositiveDefinite("prior".into()))?
        .inverse();
    let mut log_det = log_det_pd(&problem.prior);
    let mut used = vec![false; problem.factors.len()];
    let mut chosen = Vec::with_capacity(problem.k);
    for _ in 0..problem.k {
        let mut best: Option<(usize, f64)> = None;
        for (i, a) in problem.factors.iter().enumerate() {
            if used[i] {
                continue;
            }
            let s = a.transpose() * &sigma * a;
            let g = log_det_pd(&(DMatrix::identity(a.ncols(), a.ncols()) + s));
            if best.is_none_or(|b| g > b.1) {
                best = Some((i, g));
            }
        }
        let Some((i, g)) = best else { break };
        let a = &problem.factors[i];
        let sa = &sigma * a; // d×l
        let inner = DMatrix::identity(a.ncols(), a.ncols()) + a.transpose() * &sa;
        let inner_inv = inner
            .cholesky()
            .ok_or_else(|| PlannerError::NotPositiveDefinite("Woodbury inner matrix".into()))?
            .inverse();
        sigma -= &sa * inner_inv * sa.transpose();
        sigma = (&sigma + sigma.transpose()) * 0.5;
        log_det += g;
        used[i] = true;
        chosen.push(i);
    }
    let _ = d;
    chosen.sort_unstable();
    // Report the exactly recomputed value (the running sum only guided the choice).
    let exact = problem.subset_log_det(&chosen);
    Ok(Selection {
        chosen,
        log_det: if exact.is_finite() { exact } else { log_det },
    })
}

/// Brute force over all subsets of size exactly k (more never hurts log det), when
/// C(m, k) ≤ `max_subsets`; `None` otherwise. O(C(m,k)·(k·d² + d³)).
pub fn brute_force_select(
    problem: &SelectionProblem,
    max_subsets: u64,
) -> Result<Option<Selection>, PlannerError> {
    problem.validate()?;
    let m = problem.factors.len();
    let k = problem.k;
    let mut count: u64 = 1;
    for i in 0..k as u64 {
        count = count.saturating_mul(m as u64 - i) / (i + 1);
        if count > max_subsets {
            return Ok(None);
        }
    }
    let outer: Vec<DMatrix<f64>> = problem.factors.iter().map(|a| a * a.transpose()).collect();
    let mut idx: Vec<usize> = (0..k).collect();
    let mut best = Selection {
        chosen: idx.clone(),
        log_det: f64::NEG_INFINITY,
    };
    loop {
        let mut mm = problem.prior.clone();
        for &i in &idx {
            mm += &outer[i];
        }
        let v = log_det_pd(&mm);
        if v > best.log_det + 1e-12 {
            best = Selection {
                chosen: idx.clone(),
                log_det: v,
            };
        }
        // Next combination.
        let mut i = k;
        loop {
            if i == 0 {
                return Ok(Some(best));
            }
            i -= 1;
            if idx[i] < m - k + i {
                idx[i] += 1;
                for j in i + 1..k {
                    idx[j] = idx[j - 1] + 1;
                }
                break;
            }
        }
        if k == 0 {
            return Ok(Some(best));
        }
    }
}

/// Solver settings of the relaxation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RelaxationSettings {
    /// Maximum interior-point iterations.
    pub max_iter: u32,
    /// Absolute/relative gap tolerance.
    pub tol_gap: f64,
}

impl Default for RelaxationSettings {
    fn default() -> Self {
        RelaxationSettings {
            max_iter: 200,
            tol_gap: 1e-8,
        }
    }
}

/// The convex relaxation, solved with clarabel (SOC + exponential cones), with a certified
/// bound. Variables O(m·l·d + d²); one interior-point solve.
pub fn relaxation_bound(
    problem: &SelectionProblem,
    settings: &RelaxationSettings,
) -> Result<RelaxationResult, PlannerError> {
    solve_relaxation(problem, settings, None)
}

/// Coordinates coupled by the prior or by a common measurement, as sorted components
/// (union–find, O(m·d + d²)).
fn components(problem: &SelectionProblem, d: usize) -> Vec<Vec<usize>> {
    let mut parent: Vec<usize> = (0..d).collect();
    fn find(p: &mut [usize], x: usize) -> usize {
        let mut r = x;
        while p[r] != r {
            r = p[r];
        }
        let mut y = x;
        while p[y] != r {
            let n = p[y];
            p[y] = r;
            y = n;
        }
        r
    }
    let unite = |p: &mut Vec<usize>, a: usize, b: usize| {
        let ra = find(p, a);
        let rb = find(p, b);
        if ra != rb {
            p[ra.max(rb)] = ra.min(rb);
        }
    };
    for r in 0..d {
        for c in 0..r {
            if problem.prior[(r, c)] != 0.0 || problem.prior[(c, r)] != 0.0 {
                unite(&mut parent, r, c);
            }
        }
    }
    for a in &problem.factors {
        let support: Vec<usize> = (0..d)
            .filter(|&r| a.row(r).iter().any(|v| *v != 0.0))
            .collect();
        for w in support.windows(2) {
            unite(&mut parent, w[0], w[1]);
        }
    }
    let mut groups: std::collections::BTreeMap<usize, Vec<usize>> =
        std::collections::BTreeMap::new();
    for x in 0..d {
        let r = find(&mut parent, x);
        groups.entry(r).or_default().push(x);
    }
    groups.into_values().collect()
}

/// Solve the relaxation, optionally with the weights fixed (`fixed`), which makes the SOCP
/// evaluate log det M(w) at those weights (used by the tests to check the formulation).
///
/// The information matrix is first split into the blocks of coordinates that the prior and
/// the measurements couple (log det of a block-diagonal matrix is the sum over blocks), and
/// the SOCP is built per block inside one solve: cones O(Σᵢ |block(i)|) instead of O(m·d).
pub fn solve_relaxation(
    problem: &SelectionProblem,
    settings: &RelaxationSettings,
    fixed: Option<&[f64]>,
) -> Result<RelaxationResult, PlannerError> {
    let d = problem.validate()?;
    let m = problem.factors.len();
    if let Some(f) = fixed {
        if f.len() != m {
            return Err(PlannerError::invalid("fixed", "one weight per candidate"));
        }
        check_finite("fixed", f)?;
    }
    // Scale M by 1/c (c = mean prior diagonal) for conditioning: log det M = log det M' + d·ln c.
    let scale = (problem.prior.trace() / d as f64).max(1e-300);
    let inv_sqrt = 1.0 / scale.sqrt();
    let comps = components(problem, d);
    let mut comp_of = vec![0usize; d];
    let mut pos = vec![0usize; d];
    for (ci, c) in comps.iter().enumerate() {
        for (k, &x) in c.iter().enumerate() {
            comp_of[x] = ci;
            pos[x] = k;
        }
    }
    // Design points: (component, H restricted to the component's rows, weight index).
    struct Design {
        comp: usize,
        h: DMatrix<f64>,
        w: Option<usize>,
    }
    let mut designs: Vec<Design> = Vec::new();
    for (ci, c) in comps.iter().enumerate() {
        let block = DMatrix::from_fn(c.len(), c.len(), |r, q| problem.prior[(c[r], c[q])] / scale);
        let h0 = block
            .cholesky()
            .ok_or_else(|| PlannerError::NotPositiveDefinite("prior".into()))?
            .l();
        designs.push(Design {
            comp: ci,
            h: h0,
            w: None,
        });
    }
    for (i, a) in problem.factors.iter().enumerate() {
        let Some(r0) = (0..d).find(|&r| a.row(r).iter().any(|v| *v != 0.0)) else {
            continue; // a zero measurement carries no information
        };
        let ci = comp_of[r0];
        let c = &comps[ci];
        let h = DMatrix::from_fn(c.len(), a.ncols(), |r, q| a[(c[r], q)] * inv_sqrt);
        designs.push(Design {
            comp: ci,
            h,
            w: Some(i),
        });
    }
    // Variable layout: w (m) | Z per design (l × |C|) | J per component (lower tri) | t | τ.
    let mut off = m;
    let mut z_off = Vec::with_capacity(designs.len());
    for ds in &designs {
        z_off.push(off);
        off += ds.h.ncols() * comps[ds.comp].len();
    }
    let mut j_off = Vec::with_capacity(comps.len());
    for c in &comps {
        j_off.push(off);
        off += c.len() * (c.len() + 1) / 2;
    }
    let mut t_off = Vec::with_capacity(designs.len());
    for ds in &designs {
        t_off.push(off);
        off += comps[ds.comp].len();
    }
    let tau_off = off;
    off += d;
    let nvar = off;
    let jv = |ci: usize, r: usize, c: usize| j_off[ci] + r * (r + 1) / 2 + c; // r ≥ c (positions)

    let mut rows: Vec<usize> = Vec::new();
    let mut cols: Vec<usize> = Vec::new();
    let mut vals: Vec<f64> = Vec::new();
    let mut b: Vec<f64> = Vec::new();
    let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
    let mut row = 0usize;
    let mut push = |r: usize, c: usize, v: f64| {
        if v != 0.0 {
            rows.push(r);
            cols.push(c);
            vals.push(v);
        }
    };
    // Zero cone: Σ w = k (or w fixed), then per component Σ H_i Z_i − J = 0.
    let mut nzero = 0;
    match fixed {
        None => {
            for i in 0..m {
                push(row, i, 1.0);
            }
            b.push(problem.k as f64);
            row += 1;
            nzero += 1;
        }
        Some(f) => {
            for (i, &fi) in f.iter().enumerate() {
                push(row, i, 1.0);
                b.push(fi);
                row += 1;
                nzero += 1;
            }
        }
    }
    for (ci, c) in comps.iter().enumerate() {
        let n = c.len();
        for r in 0..n {
            for cc in 0..n {
                for (di, ds) in designs.iter().enumerate() {
                    if ds.comp != ci {
                        continue;
                    }
                    for q in 0..ds.h.ncols() {
                        push(row, z_off[di] + q * n + cc, ds.h[(r, q)]);
                    }
                }
                if r >= cc {
                    push(row, jv(ci, r, cc), -1.0);
                }
                b.push(0.0);
                row += 1;
                nzero += 1;
            }
        }
    }
    cones.push(SupportedConeT::ZeroConeT(nzero));
    // Nonnegative: w ≥ 0, 1 − w ≥ 0, J_jj − Σ_i t_ij ≥ 0.
    let mut nn = 0;
    if fixed.is_none() {
        for i in 0..m {
            push(row, i, -1.0);
            b.push(0.0);
            row += 1;
            push(row, i, 1.0);
            b.push(1.0);
            row += 1;
            nn += 2;
        }
    }
    for x in 0..d {
        let ci = comp_of[x];
        let px = pos[x];
        push(row, jv(ci, px, px), -1.0);
        for (di, ds) in designs.iter().enumerate() {
            if ds.comp == ci {
                push(row, t_off[di] + px, 1.0);
            }
        }
        b.push(0.0);
        row += 1;
        nn += 1;
    }
    cones.push(SupportedConeT::NonnegativeConeT(nn));
    // Rotated cones ‖Z_i e_j‖² ≤ t_ij w_i  ⇔  ‖(t − w, 2 z)‖ ≤ t + w  (w = 1 for priors).
    for (di, ds) in designs.iter().enumerate() {
        let n = comps[ds.comp].len();
        let l = ds.h.ncols();
        for j in 0..n {
            push(row, t_off[di] + j, -1.0);
            match ds.w {
                None => b.push(1.0),
                Some(i) => {
                    push(row, i, -1.0);
                    b.push(0.0);
                }
            }
            row += 1;
            push(row, t_off[di] + j, -1.0);
            match ds.w {
                None => b.push(-1.0),
                Some(i) => {
                    push(row, i, 1.0);
                    b.push(0.0);
                }
            }
            row += 1;
            for q in 0..l {
                push(row, z_off[di] + q * n + j, -2.0);
                b.push(0.0);
                row += 1;
            }
            cones.push(SupportedConeT::SecondOrderConeT(2 + l));
        }
    }
    // Exponential cones (τ_x, 1, J_xx): exp(τ_x) ≤ J_xx.
    for x in 0..d {
        push(row, tau_off + x, -1.0);
        b.push(0.0);
        row += 1;
        b.push(1.0);
        row += 1;
        push(row, jv(comp_of[x], pos[x], pos[x]), -1.0);
        b.push(0.0);
        row += 1;
        cones.push(SupportedConeT::ExponentialConeT());
    }
    let a = CscMatrix::new_from_triplets(row, nvar, rows, cols, vals);
    let p = CscMatrix::zeros((nvar, nvar));
    let mut q = vec![0.0; nvar];
    for x in 0..d {
        q[tau_off + x] = -1.0;
    }
    let st = DefaultSettings {
        verbose: false,
        max_iter: settings.max_iter,
        tol_gap_abs: settings.tol_gap,
        tol_gap_rel: settings.tol_gap,
        tol_feas: settings.tol_gap.max(1e-10),
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, st)
        .map_err(|e| PlannerError::Solver(format!("{e:?}")))?;
    solver.solve();
    let sol = &solver.solution;
    let status = sol.status;
    let solved = matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved);
    // Any weights certify a bound (concavity), so a solver that stalled still yields a valid
    // (looser) bound; fall back to uniform weights if its iterate is unusable.
    let mut weights: Vec<f64> = (0..m).map(|i| sol.x[i].clamp(0.0, 1.0)).collect();
    if weights.iter().any(|w| !w.is_finite()) || !problem.log_det(&weights).is_finite() {
        weights = vec![problem.k as f64 / m.max(1) as f64; m];
    }
    let solver_value = if solved {
        -sol.obj_val + d as f64 * scale.ln()
    } else {
        f64::NAN
    };
    let value_at_weights = problem.log_det(&weights);
    let solver_value = if solver_value.is_nan() {
        value_at_weights
    } else {
        solver_value
    };
    let bound = certified_bound(problem, &weights)?;
    Ok(RelaxationResult {
        weights,
        bound,
        solver_value,
        value_at_weights,
        iterations: sol.iterations,
        status: format!("{status:?}"),
    })
}

/// Certified upper bound on max log det over selections of size ≤ k, from any weights with
/// M(w) ≻ 0: `f(w) + Σ top-k ∇f − ∇fᵀw` (concavity). O(m·d² + d³).
pub fn certified_bound(problem: &SelectionProblem, w: &[f64]) -> Result<f64, PlannerError> {
    let mm = problem.information(w);
    let chol = mm
        .clone()
        .cholesky()
        .ok_or_else(|| PlannerError::NotPositiveDefinite("M(w)".into()))?;
    let f = 2.0 * chol.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
    let inv = chol.inverse();
    let mut grads: Vec<f64> = problem
        .factors
        .iter()
        .map(|a| (a.transpose() * &inv * a).trace())
        .collect();
    let lin: f64 = grads.iter().zip(w).map(|(g, wi)| g * wi).sum();
    grads.sort_by(|x, y| y.total_cmp(x));
    let top: f64 = grads.iter().take(problem.k).sum();
    Ok(f + (top - lin).max(0.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toy() -> SelectionProblem {
        let prior = DMatrix::from_row_slice(2, 2, &[1.0, 0.2, 0.2, 0.5]);
        let factors = (0..6)
            .map(|i| {
                let a = i as f64 * 0.7;
                DMatrix::from_column_slice(2, 1, &[a.cos() * (1.0 + 0.3 * i as f64), a.sin()])
            })
            .collect();
        SelectionProblem {
            prior,
            factors,
            k: 2,
        }
    }

    #[test]
    fn socp_evaluates_log_det_at_fixed_weights() {
        let p = toy();
        let w = [0.3, 1.0, 0.0, 0.5, 0.2, 0.9];
        let r = solve_relaxation(&p, &RelaxationSettings::default(), Some(&w)).unwrap();
        assert!(
            (r.solver_value - p.log_det(&w)).abs() < 1e-6,
            "{} vs {}",
            r.solver_value,
            p.log_det(&w)
        );
    }

    #[test]
    fn bound_dominates_brute_and_greedy() {
        let p = toy();
        let g = greedy_select(&p).unwrap();
        let bf = brute_force_select(&p, 1000).unwrap().unwrap();
        let r = relaxation_bound(&p, &RelaxationSettings::default()).unwrap();
        assert!(g.log_det <= bf.log_det + 1e-12);
        assert!(bf.log_det <= r.bound + 1e-9);
        assert!((r.bound - r.solver_value).abs() < 1e-3, "{r:?}");
        assert!((p.subset_log_det(&bf.chosen) - bf.log_det).abs() < 1e-12);
    }

    #[test]
    fn collision_probability_limits() {
        let cov = Matrix2::identity() * 0.01;
        assert_eq!(
            collision_probability([0.1, 0.0], &cov, [0.0, 0.0], 0.2, CollisionModel::SeedExp),
            1.0
        );
        let far = collision_probability([3.0, 0.0], &cov, [0.0, 0.0], 0.2, CollisionModel::SeedExp);
        assert!(far < 1e-100);
        let hp =
            collision_probability([0.3, 0.0], &cov, [0.0, 0.0], 0.2, CollisionModel::HalfPlane);
        assert!((hp - normal_cdf(-1.0)).abs() < 1e-6);
        assert!((normal_cdf(0.0) - 0.5).abs() < 1e-7);
        assert!((normal_cdf(1.959964) - 0.975).abs() < 1e-5);
    }

    #[test]
    fn invalid_problems_are_errors() {
        let mut p = toy();
        p.k = 7;
        assert!(greedy_select(&p).is_err());
        let mut p = toy();
        p.prior = DMatrix::zeros(2, 2);
        assert!(relaxation_bound(&p, &RelaxationSettings::default()).is_err());
        let mut p = toy();
        p.factors[0] = DMatrix::zeros(3, 1);
        assert!(brute_force_select(&p, 10).is_err());
    }
}
