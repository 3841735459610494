//! The seed's per-triplet evaluation: parameters, view choice, estimation, scores.

use super::*;

/// Single-triplet estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum MrclamMethod {
    /// The seed's geometry-only chain (`qmap::estimate`, fast).
    Fast,
    /// The seed's chain with noise draws (`qmap::estimate`, full).
    Full,
    /// The explorer's joint refinement with pose priors (`refine_triplet_posed`).
    Posed,
}

impl std::str::FromStr for MrclamMethod {
    type Err = EvalError;
    fn from_str(s: &str) -> Result<Self, EvalError> {
        match s {
            "fast" => Ok(MrclamMethod::Fast),
            "full" => Ok(MrclamMethod::Full),
            "posed" => Ok(MrclamMethod::Posed),
            _ => Err(EvalError::param(
                "method",
                format!("`{s}` is not one of fast, full, posed"),
            )),
        }
    }
}

impl MrclamMethod {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            MrclamMethod::Fast => "fast",
            MrclamMethod::Full => "full",
            MrclamMethod::Posed => "posed",
        }
    }
}

/// Which measurements of a sighting the estimator uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum SensorUse {
    /// Bearings only (the seed's camera model).
    Bearing,
    /// Bearings and ranges (`posed` only).
    RangeBearing,
}

impl std::str::FromStr for SensorUse {
    type Err = EvalError;
    fn from_str(s: &str) -> Result<Self, EvalError> {
        match s {
            "bearing" => Ok(SensorUse::Bearing),
            "range-bearing" => Ok(SensorUse::RangeBearing),
            _ => Err(EvalError::param(
                "sensor",
                format!("`{s}` is not one of bearing, range-bearing"),
            )),
        }
    }
}

/// Where the view poses come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum PoseSource {
    /// Integrated odometry (what a robot has).
    Odometry,
    /// The ground truth, interpolated (isolates the estimator from odometry drift).
    Groundtruth,
}

/// Composition method of the full map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum Propagation {
    /// The seed's greedy single pass.
    Greedy,
    /// Damped loopy belief propagation (default parameters).
    Bp,
}

/// The chain methods' estimator for logs: the library's defaults with a finer α
/// quadrature for `fast` (1024 first cells, up to 8192 hypotheses, and the 8 heaviest
/// cells split 8 ways twice on their Laplace masses, [`qmap::estimate::FastParams`]).
/// With move lengths the posterior is narrower than the default grid's cells. On 24
/// synthetic 1-hour logs (arena, field and office, seeds 61–64 and 71–74; 455
/// triplets), the default grid with move lengths gave Brier 0.402, log score −1.42 and
/// ECE 0.092; this grid 0.361, −1.05 and 0.063. An estimate costs a few times more;
/// a log is still seconds.
pub fn mrclam_estimator() -> EstimatorParams {
    let mut e = EstimatorParams::default();
    e.fast.chain.first_samples = 1024;
    e.fast.chain.max_hypotheses = 8192;
    e.fast.mass_refine_top = 8;
    e.fast.mass_refine_factor = 8;
    e.fast.mass_refine_levels = 2;
    e
}

/// Parameters of [`evaluate`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MrclamParams {
    /// Single-triplet estimator.
    pub method: MrclamMethod,
    /// Measurements used.
    pub sensor: SensorUse,
    /// Pose source.
    pub poses: PoseSource,
    /// Bearing noise the estimator assumes (degrees).
    pub azimuth_noise_deg: f64,
    /// Heading noise of a move the chain methods assume (degrees), beyond the dead
    /// reckoning's: with odometry poses the chain methods add, in quadrature, the largest
    /// standard deviation of a move's direction under the odometry noise model `odom`
    /// (see the module docs).
    pub heading_noise_deg: f64,
    /// Range noise `posed` assumes with ranges (m).
    #[serde(alias = "range_noise_m")]
    pub range_noise: f64,
    /// Views a triplet needs (at least 3).
    pub min_views: usize,
    /// Views one estimate uses at most; `None`: 8 for `fast` and `posed`, 4 for `full`.
    /// Since `fast` takes its Laplace step at the slice mode, more views sharpen it more
    /// than they mislead it: on 24 synthetic 1-hour logs not used to choose this (arena,
    /// field and office, seeds 41–44 and 51–54; 459 triplets) 8 against 4 gave Brier
    /// 0.496 against 0.525, log score −1.32 against −1.39, median DMSE 0.53 against 0.59,
    /// and ECE 0.090 against 0.079. `full` with 8 was overconfident (seeds 11–14: Brier
    /// 0.585 against 0.512, ECE 0.18 against 0.09).
    pub max_views: Option<usize>,
    /// Minimum distance between the poses of two views of a triplet (m); `None`: 1 m for
    /// the chain methods, 0.25 m for `posed`. The chain methods take the measured values
    /// as the chain's backbone and are overconfident on views close together relative
    /// to the landmarks' distance; 1 m was chosen on synthetic logs of other seeds than
    /// the README reports (arena and field, seeds 21–24: ECE 0.16 → 0.08).
    pub min_baseline_m: Option<f64>,
    /// A triplet's views come from one window of the log over which the dead-reckoned
    /// heading's standard deviation (from the odometry noise model `odom`, relative to the
    /// window's first view) stays below this (degrees); with ground-truth poses the whole
    /// log is one window.
    pub max_heading_sd_deg: f64,
    /// `fast` also gets the length of every move between a triplet's views from the
    /// poses ([`qmap::estimate::MoveLength`]: only their ratios matter), with the relative
    /// error the odometry noise model `odom` gives the move along its direction plus
    /// `pose_floor_m` at each end. Off: the seed's model, directions of the moves only.
    pub move_lengths: bool,
    /// `fast` also gets each move's own heading standard deviation
    /// ([`qmap::estimate::View::heading_sd`]): `heading_noise_deg` plus, in quadrature,
    /// that move's direction deviation under `odom`. Off: every move gets the chain's
    /// heading noise, the largest of them.
    pub move_heading_sd: bool,
    /// Parameters of the chain methods' estimator; the default is
    /// [`mrclam_estimator`].
    pub estimator: EstimatorParams,
    /// Odometry noise model behind `posed`'s pose covariances.
    pub odom: OdomNoise,
    /// Position standard deviation added to every pose prior (m).
    pub pose_floor_m: f64,
    /// Heading standard deviation added to every pose prior (degrees).
    pub pose_floor_deg: f64,
    /// Parameters of `posed`.
    pub refine: RefineParams,
    /// Compose the unseen triplets.
    pub compose: bool,
    /// Composition method.
    pub propagation: Propagation,
    /// Seed of the estimators' random draws.
    pub seed: u64,
}

impl Default for MrclamParams {
    fn default() -> Self {
        MrclamParams {
            method: MrclamMethod::Posed,
            sensor: SensorUse::Bearing,
            poses: PoseSource::Odometry,
            azimuth_noise_deg: 1.5,
            heading_noise_deg: 2.0,
            range_noise: 0.05,
            min_views: 3,
            max_views: None,
            min_baseline_m: None,
            max_heading_sd_deg: 8.0,
            move_lengths: true,
            move_heading_sd: true,
            estimator: mrclam_estimator(),
            odom: EXPORT_ODOM,
            pose_floor_m: 0.01,
            pose_floor_deg: 0.3,
            refine: RefineParams::default(),
            compose: true,
            propagation: Propagation::Greedy,
            seed: 0,
        }
    }
}

impl MrclamParams {
    /// The views one estimate uses at most (`max_views` or the method's default).
    pub fn views_cap(&self) -> usize {
        self.max_views.unwrap_or(match self.method {
            MrclamMethod::Full => 4,
            MrclamMethod::Fast | MrclamMethod::Posed => 8,
        })
    }

    /// The minimum baseline between two views (`min_baseline_m` or the method's
    /// default).
    pub fn baseline(&self) -> f64 {
        self.min_baseline_m.unwrap_or(match self.method {
            MrclamMethod::Fast | MrclamMethod::Full => 1.0,
            MrclamMethod::Posed => 0.25,
        })
    }

    /// Check every field, naming the first bad one.
    pub fn validate(&self) -> Result<(), EvalError> {
        for (f, v) in [
            ("azimuth_noise_deg", self.azimuth_noise_deg),
            ("heading_noise_deg", self.heading_noise_deg),
            ("min_baseline_m", self.baseline()),
            ("max_heading_sd_deg", self.max_heading_sd_deg),
            ("pose_floor_m", self.pose_floor_m),
            ("pose_floor_deg", self.pose_floor_deg),
            ("odom.trans_per_m", self.odom.trans_per_m),
            ("odom.trans_per_rad", self.odom.trans_per_rad),
            ("odom.rot_per_rad", self.odom.rot_per_rad),
            ("odom.rot_per_m", self.odom.rot_per_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(EvalError::param(
                    format!("mrclam.{f}"),
                    format!("must be a finite number >= 0, got {v}"),
                ));
            }
        }
        if !(self.range_noise.is_finite() && self.range_noise > 0.0) {
            return Err(EvalError::param(
                "mrclam.range_noise",
                "must be a finite number > 0",
            ));
        }
        if !(self.pose_floor_m > 0.0 && self.pose_floor_deg > 0.0) {
            return Err(EvalError::param(
                "mrclam.pose_floor_m",
                "pose_floor_m and pose_floor_deg must be > 0 (the first view's prior)",
            ));
        }
        if let Err(e) = self.estimator.validate() {
            return Err(EvalError::param("mrclam.estimator", e.to_string()));
        }
        if self.min_views < 3 {
            return Err(EvalError::param(
                "mrclam.min_views",
                "must be at least 3 (three views determine C)",
            ));
        }
        let mv = self.views_cap();
        if mv < self.min_views || mv > qmap::estimate::MAX_VIEWS {
            return Err(EvalError::param(
                "mrclam.max_views",
                format!(
                    "must be in min_views..={}, got {mv}",
                    qmap::estimate::MAX_VIEWS
                ),
            ));
        }
        if self.sensor == SensorUse::RangeBearing && self.method != MrclamMethod::Posed {
            return Err(EvalError::param(
                "sensor",
                format!(
                    "range-bearing needs the posed method ({} uses bearings only)",
                    self.method.name()
                ),
            ));
        }
        self.refine
            .validate()
            .map_err(|e| EvalError::from_qmap_within("mrclam", e))
    }
}

/// One row of the table: scores of a set of triplet distributions against the truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScoreRow {
    /// Triplets scored.
    pub triplets: usize,
    /// Of those, how many the estimator refused (scored as uniform).
    pub failures: usize,
    /// DMSE quartiles `[p25, p50, p75]`.
    pub dmse: [f64; 3],
    /// gmd quartiles.
    pub gmd: [f64; 3],
    /// Entropy quartiles (nats).
    pub entropy: [f64; 3],
    /// GT rating quartiles.
    pub gt_rating: [f64; 3],
    /// Mean Brier score.
    pub brier: f64,
    /// Expected calibration error over 10 bins of the top probability.
    pub ece: f64,
    /// Mean log score ln P(truth), floored at ln 10⁻⁶.
    pub log_score: f64,
    /// Argmax accuracy (ties shared).
    pub accuracy: f64,
}

/// Whether the truth is the argmax, ties shared: `[P_g = max]/#states at the max`.
fn argmax_hit(d: &Dist, g: State) -> f64 {
    let p = d.probs();
    let max = p.iter().copied().fold(0.0, f64::max);
    if d.p(g) < max {
        return 0.0;
    }
    1.0 / p.iter().filter(|&&x| x == max).count() as f64
}

/// Expected calibration error over 10 equal bins of the top probability. `O(n)`.
pub fn ece(items: &[(Dist, State)]) -> f64 {
    if items.is_empty() {
        return f64::NAN;
    }
    let mut bins = [[0.0f64; 3]; 10];
    for (d, g) in items {
        let conf = d.probs().iter().copied().fold(0.0, f64::max);
        let b = ((conf * 10.0).floor() as usize).min(9);
        bins[b][0] += conf;
        bins[b][1] += argmax_hit(d, *g);
        bins[b][2] += 1.0;
    }
    let n = items.len() as f64;
    bins.iter()
        .filter(|b| b[2] > 0.0)
        .map(|b| (b[2] / n) * (b[1] / b[2] - b[0] / b[2]).abs())
        .sum()
}

/// Score distributions against their true states. `O(n log n)`.
pub fn score_row(items: &[(Dist, State)], failures: usize) -> ScoreRow {
    let s: Vec<qmap::metrics::Scores> = items
        .iter()
        .map(|(d, g)| qmap::metrics::scores(d, *g))
        .collect();
    let q = |f: &dyn Fn(&qmap::metrics::Scores) -> f64| {
        qmap::triplet_bench::quartiles(&s.iter().map(f).collect::<Vec<_>>())
    };
    let n = items.len().max(1) as f64;
    ScoreRow {
        triplets: items.len(),
        failures,
        dmse: q(&|x| x.dmse),
        gmd: q(&|x| x.gmd),
        entropy: q(&|x| x.entropy),
        gt_rating: q(&|x| x.gt_rating),
        brier: s.iter().map(|x| x.dmse * x.dmse).sum::<f64>() / n,
        ece: ece(items),
        log_score: s
            .iter()
            .map(|x| x.gt_likelihood.max(1e-6).ln())
            .sum::<f64>()
            / n,
        accuracy: items.iter().map(|(d, g)| argmax_hit(d, *g)).sum::<f64>() / n,
    }
}

/// A view: a camera frame with at least three landmarks, and the pose it was taken at.
#[derive(Debug, Clone)]
struct ViewFrame {
    t: f64,
    pose: [f64; 3],
    /// Dead-reckoning heading variance accumulated from the log's start (rad²).
    budget: f64,
    obs: BTreeMap<u32, (f64, f64)>,
}

/// One estimated triplet.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TripletResult {
    /// `[a, b, c]`, AB:C.
    pub id: TripletId,
    /// Views used.
    pub views: usize,
    /// The estimate (`None` when the estimator refused the views).
    pub p: Option<Vec<f64>>,
    /// The true state.
    pub truth: u8,
    /// The chain methods' fallback, when they could not explain the views as given.
    pub fallback: Option<qmap::estimate::Fallback>,
    /// The heading noise the estimator assumed (degrees; see `MrclamParams`).
    pub heading_noise_deg: f64,
    /// `fast`'s fit of the joint model ([`qmap::estimate::Fit`]); `None` for the other
    /// methods and before the third view.
    pub fit: Option<qmap::estimate::Fit>,
    /// The views as the estimator got them (azimuths of A, B, C and the heading of the
    /// move to the next view, camera frame, radians): the input of `qexplore triplet
    /// estimate`.
    pub input: Vec<View>,
}

/// The seed's MRCLAM table for one robot, with context.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MrclamReport {
    /// The robot.
    pub robot: u32,
    /// Estimator name.
    pub method: String,
    /// Measurements used.
    pub sensor: SensorUse,
    /// Pose source.
    pub poses: PoseSource,
    /// Odometry rows read.
    pub odometry_rows: usize,
    /// Camera frames with a landmark.
    pub frames: usize,
    /// Frames with at least three landmarks (views).
    pub views: usize,
    /// Measurement rows and what was dropped.
    pub measurements: MeasurementCounts,
    /// Landmarks seen in views.
    pub landmarks_seen: usize,
    /// Largest distance between the dead-reckoned and the true position at a view, after
    /// aligning both at the first odometry time (m); `None` without ground truth.
    pub odometry_drift_m: Option<f64>,
    /// The triplets seen together (`triplets`, `dmse`, ... at the top level).
    #[serde(flatten)]
    pub observed: ScoreRow,
    /// The uniform distribution on the same triplets.
    pub uniform: ScoreRow,
    /// The triplets predicted by composition (never seen together).
    pub composed: Option<ScoreRow>,
    /// Every estimated triplet.
    #[serde(skip)]
    pub per_triplet: Vec<TripletResult>,
}

/// Starts of windows tried per triplet at most.
const MAX_WINDOW_STARTS: usize = 64;

/// The views chosen for one triplet (indices into `views`, whose `budget` is the
/// dead-reckoning heading variance accumulated since the log's start), see the module
/// docs. `O(S · n)` for `n` views of the triplet and `S ≤ 64` window starts.
fn choose_views(
    views: &[ViewFrame],
    seen: &[usize],
    p: &MrclamParams,
    windowed: bool,
) -> Vec<usize> {
    let limit = p.max_heading_sd_deg.to_radians().powi(2);
    let baseline = p.baseline();
    let step = seen.len().div_ceil(MAX_WINDOW_STARTS).max(1);
    let mut best: Vec<usize> = Vec::new();
    for s in (0..seen.len()).step_by(step) {
        let b0 = views[seen[s]].budget;
        let mut pool: Vec<usize> = Vec::new();
        for &i in &seen[s..] {
            let v = &views[i];
            if windowed && v.budget - b0 > limit {
                break;
            }
            let far = pool.iter().all(|&j| {
                let q = &views[j].pose;
                (q[0] - v.pose[0]).hypot(q[1] - v.pose[1]) >= baseline
            });
            if far {
                pool.push(i);
            }
        }
        if pool.len() > best.len() {
            best = pool;
        }
        if !windowed {
            break;
        }
    }
    if best.len() < p.min_views {
        return Vec::new();
    }
    let poses: Vec<[f64; 3]> = best.iter().map(|&i| views[i].pose).collect();
    qmap::qualmap::farthest_point_sample(&poses, p.views_cap(), |q| [q[0], q[1]])
        .into_iter()
        .map(|k| best[k])
        .collect()
}

/// The noise the chain methods assume for one triplet's views: the bearings'
/// `azimuth_noise_deg`, and as the heading noise σψ of every move the root sum of squares
/// of `heading_noise_deg` and the largest standard deviation, over the moves, of the
/// move's direction as dead reckoning gives it. The direction of the move from view `i`
/// to view `i + 1` in camera `i`'s frame depends only on the odometry between the two
/// (the error of the pose at `i` cancels); with `Σ` the covariance of the pose at `i + 1`
/// given the pose at `i` ([`DeadReckoning::relative_cov`]) and `d` the move, its variance
/// is `uᵀΣu` with `u = (−d_y, d_x)/|d|²` (first order). Without dead reckoning
/// (ground-truth poses) σψ is `heading_noise_deg`. `dir_vars` holds that variance per
/// move ([`direction_variance`] of the Σ of [`move_covs`]; empty without dead
/// reckoning). `O(moves)`.
fn chain_noise(dir_vars: &[Option<f64>], p: &MrclamParams) -> Noise {
    let worst = dir_vars.iter().flatten().copied().fold(0.0f64, f64::max);
    Noise {
        azimuth: p.azimuth_noise_deg.to_radians(),
        heading: (p.heading_noise_deg.to_radians().powi(2) + worst).sqrt(),
    }
}

/// The variance of the direction of the move from `a` to `b` (rad²) under the
/// covariance `cov` of `b` given `a`; `None` when the two poses coincide. O(1).
fn direction_variance(a: &ViewFrame, b: &ViewFrame, cov: &[[f64; 3]; 3]) -> Option<f64> {
    let (dx, dy) = (b.pose[0] - a.pose[0], b.pose[1] - a.pose[1]);
    let r2 = dx * dx + dy * dy;
    (r2 > 0.0).then(|| position_variance(cov, [-dy / r2, dx / r2]))
}

/// The covariance of the pose at each next chosen view given the pose at the one before
/// ([`DeadReckoning::relative_cov`]), for the chain methods with dead reckoning; empty
/// otherwise. O(rows between the first and last view).
fn move_covs(
    chosen: &[usize],
    views: &[ViewFrame],
    dr: Option<&DeadReckoning>,
    p: &MrclamParams,
) -> Vec<[[f64; 3]; 3]> {
    match dr {
        Some(d) if matches!(p.method, MrclamMethod::Fast | MrclamMethod::Full) => chosen
            .windows(2)
            .map(|w| d.relative_cov(views[w[0]].t, views[w[1]].t, &p.odom))
            .collect(),
        _ => Vec::new(),
    }
}

/// `uᵀΣu` over the position block of the pose covariance `c`. O(1).
fn position_variance(c: &[[f64; 3]; 3], u: [f64; 2]) -> f64 {
    u[0] * u[0] * c[0][0] + 2.0 * u[0] * u[1] * c[0][1] + u[1] * u[1] * c[1][1]
}

/// The length of the move from view `a` to view `b` and its relative error: the
/// dead-reckoned displacement `d`, with variance `d̂ᵀΣd̂` along its direction (`cov`: Σ
/// the covariance of the pose at `b` given the pose at `a`, [`move_covs`]; `None`, zero,
/// with ground-truth poses) plus `pose_floor_m`² at each end. `None` for a move of zero
/// length. O(1).
fn move_length(
    a: &ViewFrame,
    b: &ViewFrame,
    cov: Option<&[[f64; 3]; 3]>,
    p: &MrclamParams,
) -> Option<MoveLength> {
    let (dx, dy) = (b.pose[0] - a.pose[0], b.pose[1] - a.pose[1]);
    let len = dx.hypot(dy);
    if len.is_nan() || len <= 1e-9 {
        return None;
    }
    let along = cov.map_or(0.0, |c| position_variance(c, [dx / len, dy / len]));
    let sd = (along.max(0.0) + 2.0 * p.pose_floor_m.powi(2)).sqrt();
    (sd > 0.0).then(|| MoveLength {
        length: len,
        rel_sd: sd / len,
    })
}

/// One triplet's estimate with what went into it.
struct Estimated {
    /// The views as the estimator got them.
    views: Vec<View>,
    /// The heading noise assumed (degrees).
    heading_noise_deg: f64,
    /// The distribution and the chain's fallback; `None` when the estimator refused.
    result: Option<(Dist, Option<qmap::estimate::Fallback>)>,
    /// `fast`'s fit of the joint model.
    fit: Option<qmap::estimate::Fit>,
}

/// Estimate one triplet from its chosen views.
fn estimate_triplet(
    id: TripletId,
    chosen: &[usize],
    views: &[ViewFrame],
    dr: Option<&DeadReckoning>,
    p: &MrclamParams,
    seed: u64,
) -> Estimated {
    let covs = move_covs(chosen, views, dr, p);
    let dir_vars: Vec<Option<f64>> = chosen
        .windows(2)
        .zip(&covs)
        .map(|(w, c)| direction_variance(&views[w[0]], &views[w[1]], c))
        .collect();
    let noise = chain_noise(&dir_vars, p);
    let lengths = p.move_lengths && p.method == MrclamMethod::Fast;
    let own_sd = p.move_heading_sd && p.method == MrclamMethod::Fast;
    let base_var = p.heading_noise_deg.to_radians().powi(2);
    let vs: Vec<View> = chosen
        .iter()
        .enumerate()
        .map(|(j, &i)| {
            let v = &views[i];
            let next = chosen.get(j + 1).map(|&n| &views[n]);
            let heading = next.map(|w| {
                let q = w.pose;
                wrap_angle((q[1] - v.pose[1]).atan2(q[0] - v.pose[0]) - v.pose[2])
            });
            View {
                a: v.obs[&id[0]].0,
                b: v.obs[&id[1]].0,
                c: v.obs[&id[2]].0,
                heading,
                move_length: next
                    .filter(|_| lengths)
                    .and_then(|w| move_length(v, w, covs.get(j), p)),
                heading_sd: dir_vars
                    .get(j)
                    .copied()
                    .flatten()
                    .filter(|_| own_sd)
                    .map(|dv| (base_var + dv).sqrt())
                    .filter(|sd| *sd > 0.0),
            }
        })
        .collect();
    match p.method {
        MrclamMethod::Fast | MrclamMethod::Full => {
            let m = if p.method == MrclamMethod::Fast {
                ChainMethod::Fast
            } else {
                ChainMethod::Full
            };
            let e = qmap::estimate::estimate(&vs, m, noise, &p.estimator, seed).ok();
            Estimated {
                views: vs,
                heading_noise_deg: noise.heading.to_degrees(),
                fit: e.as_ref().and_then(|e| e.fit),
                result: e.map(|e| (e.distribution, e.fallback)),
            }
        }
        MrclamMethod::Posed => {
            let t0 = views[chosen[0]].t;
            let fm = p.pose_floor_m.powi(2);
            let fd = p.pose_floor_deg.to_radians().powi(2);
            let priors: Vec<PosePrior> = chosen
                .iter()
                .map(|&i| {
                    let v = &views[i];
                    let mut cov = match dr {
                        Some(d) => d.relative_cov(t0, v.t, &p.odom),
                        None => [[0.0; 3]; 3],
                    };
                    cov[0][0] += fm;
                    cov[1][1] += fm;
                    cov[2][2] += fd;
                    PosePrior { pose: v.pose, cov }
                })
                .collect();
            let ranges: Option<Vec<[f64; 3]>> = (p.sensor == SensorUse::RangeBearing).then(|| {
                chosen
                    .iter()
                    .map(|&i| id.map(|s| views[i].obs[&s].1))
                    .collect()
            });
            let e = refine_triplet_posed(
                &vs,
                &priors,
                ranges.as_deref(),
                noise,
                p.range_noise,
                &p.refine,
                seed,
            )
            .ok()
            .map(|r| (r.distribution, None));
            Estimated {
                views: vs,
                heading_noise_deg: noise.heading.to_degrees(),
                result: e,
                fit: None,
            }
        }
    }
}

/// The seed's MRCLAM evaluation of one robot's logs (see the module documentation).
/// Errors: bad parameters, ground-truth poses asked for without a ground-truth file.
/// `O(T · estimator)` for T triplets, in parallel (per-triplet seeds, so the output does
/// not depend on the thread count).
pub fn evaluate(
    ds: &Dataset,
    log: &RobotLog,
    params: &MrclamParams,
) -> Result<MrclamReport, EvalError> {
    params.validate()?;
    let dr = DeadReckoning::new(&log.odometry, [0.0, 0.0, 0.0]);
    let gt = log.groundtruth.as_deref();
    if params.poses == PoseSource::Groundtruth && gt.is_none() {
        return Err(EvalError::file(
            ds.dir
                .join(format!("Robot{}_Groundtruth.dat", log.robot))
                .display(),
            "missing (needed for --poses groundtruth)",
        ));
    }
    // Alignment of the dead reckoning with the ground truth at the first time both
    // clocks cover: the rigid motion taking the dead-reckoned pose there to the true one.
    let align = gt.and_then(|g| {
        let ta = g.first()?.t.max(log.odometry[0].t);
        Some((dr.pose_at(ta), groundtruth_at(g, ta)?))
    });
    let to_gt = |p: [f64; 3]| match align {
        Some((o, a)) => {
            let dth = a[2] - o[2];
            let (s, c) = dth.sin_cos();
            let (dx, dy) = (p[0] - o[0], p[1] - o[1]);
            [
                a[0] + c * dx - s * dy,
                a[1] + s * dx + c * dy,
                wrap_angle(p[2] + dth),
            ]
        }
        None => p,
    };
    let mut drift: Option<f64> = None;
    let mut views: Vec<ViewFrame> = Vec::new();
    for f in &log.frames {
        if f.sightings.len() < 3 {
            continue;
        }
        let odo = dr.pose_at(f.t);
        let truth = gt.and_then(|g| groundtruth_at(g, f.t));
        if let (Some(tp), Some(_)) = (truth, align) {
            let a = to_gt(odo);
            let e = (a[0] - tp[0]).hypot(a[1] - tp[1]);
            drift = Some(drift.map_or(e, |d: f64| d.max(e)));
        }
        let pose = match params.poses {
            PoseSource::Odometry => odo,
            PoseSource::Groundtruth => match truth {
                Some(t) => t,
                None => continue,
            },
        };
        views.push(ViewFrame {
            t: f.t,
            pose,
            budget: dr.heading_variance_to(f.t, &params.odom),
            obs: f
                .sightings
                .iter()
                .map(|s| (s.subject, (s.bearing, s.range)))
                .collect(),
        });
    }
    // Which views see each canonical triplet.
    let mut seen: BTreeMap<TripletId, Vec<usize>> = BTreeMap::new();
    let mut landmarks: BTreeSet<u32> = BTreeSet::new();
    for (i, v) in views.iter().enumerate() {
        let ids: Vec<u32> = v.obs.keys().copied().collect();
        landmarks.extend(ids.iter().copied());
        for a in 0..ids.len() {
            for b in a + 1..ids.len() {
                for c in b + 1..ids.len() {
                    seen.entry([ids[a], ids[b], ids[c]]).or_default().push(i);
                }
            }
        }
    }
    let truth_of = |id: TripletId| -> Result<State, EvalError> {
        let pos = |s: u32| {
            let l = &ds.landmarks[&s];
            [l.x, l.y]
        };
        qmap::edc::classify(pos(id[0]), pos(id[1]), pos(id[2])).map_err(|source| {
            EvalError::QmapAt {
                what: format!("truth of triplet {id:?}"),
                source,
            }
        })
    };
    let jobs: Vec<(TripletId, Vec<usize>)> = seen
        .iter()
        .map(|(id, s)| {
            let windowed = params.poses == PoseSource::Odometry;
            (*id, choose_views(&views, s, params, windowed))
        })
        .filter(|(_, c)| c.len() >= params.min_views)
        .collect();
    let dr_ref = (params.poses == PoseSource::Odometry).then_some(&dr);
    let estimates: Vec<(TripletId, usize, Estimated)> = jobs
        .par_iter()
        .map(|(id, chosen)| {
            let seed = qmap::estimate::mix_seed(
                params.seed,
                (id[0] as u64) << 42 | (id[1] as u64) << 21 | id[2] as u64,
            );
            let e = estimate_triplet(*id, chosen, &views, dr_ref, params, seed);
            (*id, chosen.len(), e)
        })
        .collect();
    let mut observed_items = Vec::with_capacity(estimates.len());
    let mut uniform_items = Vec::with_capacity(estimates.len());
    let mut failures = 0;
    let mut per_triplet = Vec::with_capacity(estimates.len());
    for (id, n, est) in &estimates {
        let g = truth_of(*id)?;
        let e = &est.result;
        let d = e.as_ref().map(|e| &e.0);
        if d.is_none() {
            failures += 1;
        }
        observed_items.push((d.cloned().unwrap_or_else(Dist::uniform), g));
        uniform_items.push((Dist::uniform(), g));
        per_triplet.push(TripletResult {
            id: *id,
            views: *n,
            p: d.map(|d| d.probs().to_vec()),
            truth: g.number(),
            fallback: e.as_ref().and_then(|e| e.1),
            heading_noise_deg: est.heading_noise_deg,
            fit: est.fit,
            input: est.views.clone(),
        });
    }
    let composed = if params.compose && !estimates.is_empty() {
        let up = EvalError::Qmap;
        let mut graph = TripletGraph::new(GraphParams::default());
        let ls: Vec<u32> = landmarks.iter().copied().collect();
        for a in 0..ls.len() {
            for b in a + 1..ls.len() {
                for c in b + 1..ls.len() {
                    graph.add_node([ls[a], ls[b], ls[c]]).map_err(up)?;
                }
            }
        }
        for (id, _, est) in &estimates {
            if let Some((d, _)) = &est.result {
                graph.observe(*id, Some(d.clone())).map_err(up)?;
            }
        }
        let method = match params.propagation {
            Propagation::Greedy => PropMethod::Greedy,
            Propagation::Bp => PropMethod::LoopyBp(BpParams::default()),
        };
        let m = graph.propagate(&method).map_err(up)?;
        let seen_ids: BTreeSet<TripletId> = estimates.iter().map(|e| e.0).collect();
        let mut items = Vec::new();
        for (v, id) in m.ids.iter().enumerate() {
            if !m.observed[v] && m.reached[v] && !seen_ids.contains(id) {
                items.push((m.dists[v].clone(), truth_of(*id)?));
            }
        }
        Some(score_row(&items, 0))
    } else {
        None
    };
    Ok(MrclamReport {
        robot: log.robot,
        method: params.method.name().to_string(),
        sensor: params.sensor,
        poses: params.poses,
        odometry_rows: log.odometry.len(),
        frames: log.frames.len(),
        views: views.len(),
        measurements: log.counts,
        landmarks_seen: landmarks.len(),
        odometry_drift_m: drift,
        observed: score_row(&observed_items, failures),
        uniform: score_row(&uniform_items, 0),
        composed,
        per_triplet,
    })
}
