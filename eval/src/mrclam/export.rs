//! The synthetic exporter: the MRCLAM layout written from the simulator.

use super::*;

/// Parameters of [`export_synthetic`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExportParams {
    /// Seed of the walk and of every noise draw.
    pub seed: u64,
    /// Length of the log (simulated seconds).
    pub duration_s: f64,
    /// Cruise speed (m/s).
    pub speed: f64,
    /// Camera field of view (degrees, centred on the heading).
    pub fov_deg: f64,
    /// Camera range (m).
    #[serde(alias = "max_range_m")]
    pub max_range: f64,
    /// Bearing noise (degrees).
    pub azimuth_noise_deg: f64,
    /// Range noise (m).
    #[serde(alias = "range_noise_m")]
    pub range_noise: f64,
    /// Mean interval between camera frames (s); each interval is drawn in ±25% of it.
    pub camera_period_s: f64,
    /// Ground-truth rate (Hz).
    pub groundtruth_hz: f64,
    /// Offset of the ground-truth clock from the odometry clock (s).
    pub groundtruth_offset_s: f64,
    /// Unix time of the first odometry row (s).
    pub start_time: f64,
    /// Every how many camera frames an unlisted barcode is sighted (0: never).
    pub unknown_barcode_every: usize,
    /// Sightings of a fake second robot circling the world's centre.
    pub fake_robot: bool,
    /// Odometry noise of the simulated robot.
    pub odom: OdomNoise,
}

impl Default for ExportParams {
    fn default() -> Self {
        ExportParams {
            seed: 0,
            duration_s: 600.0,
            speed: 0.2,
            fov_deg: 70.0,
            max_range: 6.0,
            azimuth_noise_deg: 1.5,
            range_noise: 0.05,
            camera_period_s: 0.2,
            groundtruth_hz: 100.0,
            groundtruth_offset_s: 0.0037,
            start_time: 1_248_272_262.0,
            unknown_barcode_every: 40,
            fake_robot: true,
            odom: EXPORT_ODOM,
        }
    }
}

/// The odometry noise of [`export_synthetic`]'s robot and the default of
/// [`MrclamParams::odom`]: 1 cm of translation and 0.26° of heading per √m, 0.57° per
/// √rad turned — a quarter to a tenth of the simulator's default variances (which drift
/// about 6 m in an hour of this walk, and leave too few views inside one window).
pub const EXPORT_ODOM: OdomNoise = OdomNoise {
    trans_per_m: 1e-4,
    trans_per_rad: 1e-5,
    rot_per_rad: 1e-4,
    rot_per_m: 2e-5,
};

impl ExportParams {
    /// Check every field, naming the first bad one.
    pub fn validate(&self) -> Result<(), EvalError> {
        for (f, v) in [
            ("duration_s", self.duration_s),
            ("speed", self.speed),
            ("fov_deg", self.fov_deg),
            ("max_range", self.max_range),
            ("camera_period_s", self.camera_period_s),
            ("groundtruth_hz", self.groundtruth_hz),
            ("start_time", self.start_time),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(EvalError::param(
                    format!("export.{f}"),
                    format!("must be a finite number > 0, got {v}"),
                ));
            }
        }
        if self.fov_deg > 360.0 {
            return Err(EvalError::param("export.fov_deg", "must be at most 360"));
        }
        if self.camera_period_s < 0.02 {
            return Err(EvalError::param(
                "export.camera_period_s",
                "must be at least 0.02 s",
            ));
        }
        if self.duration_s > 36_000.0 {
            return Err(EvalError::param(
                "export.duration_s",
                "must be at most 36000 s",
            ));
        }
        for (f, v) in [
            ("azimuth_noise_deg", self.azimuth_noise_deg),
            ("range_noise", self.range_noise),
            ("groundtruth_offset_s", self.groundtruth_offset_s.abs()),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(EvalError::param(
                    format!("export.{f}"),
                    format!("must be a finite number >= 0, got {v}"),
                ));
            }
        }
        SimParams {
            odom: self.odom,
            ..SimParams::default()
        }
        .validate()
        .map_err(|e| match e {
            EvalError::InvalidParam { field, reason } => EvalError::InvalidParam {
                field: field.replacen("sim.", "export.", 1),
                reason,
            },
            other => other,
        })
    }
}

/// What [`export_synthetic`] wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportSummary {
    /// The files written.
    pub files: Vec<String>,
    /// Odometry rows.
    pub odometry_rows: usize,
    /// Ground-truth rows.
    pub groundtruth_rows: usize,
    /// Measurement rows (all kinds).
    pub measurement_rows: usize,
    /// Camera frames with at least one row.
    pub frames: usize,
    /// Rows sighting the fake robot.
    pub robot_rows: usize,
    /// Rows with the unlisted barcode.
    pub unknown_barcode_rows: usize,
    /// Metres driven.
    pub path_m: f64,
    /// Colliding simulator ticks (0 on a sound walk).
    pub collisions: usize,
    /// World landmark id → MRCLAM subject.
    pub subjects: BTreeMap<u32, u32>,
}

/// Barcodes of subjects 1..=20 (made up, distinct, none equal to [`UNKNOWN_BARCODE`]).
const BARCODES: [u32; 20] = [
    5, 14, 41, 32, 23, 63, 25, 45, 16, 61, 36, 18, 9, 72, 70, 81, 54, 27, 7, 90,
];
/// The barcode sighted now and then that `Barcodes.dat` does not list.
pub const UNKNOWN_BARCODE: u32 = 99;

/// Column separators, mixed tabs and spaces (varies by line).
fn sep(k: usize, col: usize) -> &'static str {
    match (k + col) % 3 {
        0 => "\t",
        1 => "   ",
        _ => " \t ",
    }
}

fn line(k: usize, cols: &[String]) -> String {
    let mut s = String::new();
    for (i, c) in cols.iter().enumerate() {
        if i > 0 {
            s.push_str(sep(k, i));
        }
        s.push_str(c);
    }
    s.push('\n');
    s
}

fn header(title: &str, columns: &str) -> String {
    format!(
        "# {title}\n# Synthetic data written by qexplore export mrclam (not the UTIAS data set)\n#\n# {columns}\n"
    )
}

/// Write a synthetic MRCLAM data set for robot 1 in `dir` (created if needed), driving
/// the simulator in `world` (see the module documentation). The world may have at most
/// 15 landmarks (subjects 6–20, in increasing id order). Deterministic in the seed.
/// `O(duration · (rates + L))`.
pub fn export_synthetic(
    world: &World,
    params: &ExportParams,
    dir: &Path,
) -> Result<ExportSummary, EvalError> {
    params.validate()?;
    let ids = world.landmark_ids();
    let max_l = (MAX_SUBJECT - ROBOTS) as usize;
    if ids.len() > max_l || ids.len() < 3 {
        return Err(EvalError::param(
            "world.landmarks",
            format!(
                "MRCLAM has subjects 6–20: a world needs 3 to {max_l} landmarks, this one has {}",
                ids.len()
            ),
        ));
    }
    let subjects: BTreeMap<u32, u32> = ids
        .iter()
        .enumerate()
        .map(|(k, &id)| (id, ROBOTS + 1 + k as u32))
        .collect();
    let mut w = world.clone();
    w.sensor.fov_deg = params.fov_deg;
    w.sensor.max_range = params.max_range;
    w.sensor.azimuth_noise_deg = params.azimuth_noise_deg;
    w.sensor.range_noise = params.range_noise;
    w.robot.max_speed = w.robot.max_speed.max(params.speed);
    let dt = 0.005;
    let sim_params = SimParams {
        dt,
        odom: params.odom,
        camera_range: true,
        ..SimParams::default()
    };
    let mut sim = Sim::new(&w, sim_params, params.seed)?;
    let mut rng = ChaCha8Rng::seed_from_u64(qmap::estimate::mix_seed(params.seed, 0xC0FFEE));
    let up = EvalError::Topo;
    let set = w.obstacle_set(true)?;
    let margin = 0.15;
    let checker =
        topo_graph::collision::DiscChecker::new(&set, w.robot.radius + margin).map_err(up)?;
    let b = w.bounds;
    let mut prm = topo_graph::prm::Prm::build(
        &checker,
        Point2::new(b[0], b[1]),
        Point2::new(b[2], b[3]),
        topo_graph::prm::PrmParams {
            seed: params.seed,
            ..topo_graph::prm::PrmParams::default()
        },
    )
    .map_err(up)?;
    let ticks_total = (params.duration_s / dt).ceil() as usize;
    let t0 = params.start_time;
    let time_of = |tick: usize| t0 + tick as f64 * dt;
    let fmt_t = |t: f64| format!("{t:.3}");

    let mut odo = header(
        "Robot 1 Odometry Data",
        "Time [s]    Forward Velocity [m/s]    Angular Velocity [rad/s]",
    );
    let mut meas = header(
        "Robot 1 Measurement Data",
        "Time [s]    Subject #    range [m]    bearing [rad]",
    );
    let mut summary = ExportSummary {
        files: Vec::new(),
        odometry_rows: 0,
        groundtruth_rows: 0,
        measurement_rows: 0,
        frames: 0,
        robot_rows: 0,
        unknown_barcode_rows: 0,
        path_m: 0.0,
        collisions: 0,
        subjects: subjects.clone(),
    };
    let mut path: Vec<Point2<f64>> = Vec::new();
    let mut next_frame = 0usize;
    let mut frame_count = 0usize;
    let centre = [0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3])];
    let ring = 0.3 * (b[2] - b[0]).min(b[3] - b[1]);
    let (sa, sr) = (params.azimuth_noise_deg.to_radians(), params.range_noise);
    let mut tick = 0usize;
    let mut stuck = 0usize;
    while tick < ticks_total {
        // A new waypoint when the path is used up.
        if path.is_empty() {
            let p = sim.pose();
            let here = Point2::new(p.x, p.y);
            let mut found = false;
            for _ in 0..50 {
                let goal = Point2::new(rng.random_range(b[0]..b[2]), rng.random_range(b[1]..b[3]));
                if (goal - here).norm() < 1.5
                    || !topo_graph::collision::ValidityChecker::is_valid(&checker, goal)
                {
                    continue;
                }
                if let Ok(pth) = prm.plan(&checker, here, goal) {
                    path = pth.points.into_iter().skip(1).collect();
                    found = !path.is_empty();
                    break;
                }
            }
            if !found {
                stuck += 1;
                if stuck > 20 {
                    return Err(EvalError::Upstream(
                        "export: no waypoint reachable from the robot's position".into(),
                    ));
                }
            }
        }
        // One odometry interval of 2–4 ticks (10–20 ms) under one command.
        let n = rng.random_range(2..=4usize).min(ticks_total - tick).max(1);
        let p = sim.pose();
        let cmd = match path.first() {
            Some(g) => {
                let (dx, dy) = (g.x - p.x, g.y - p.y);
                if dx.hypot(dy) < 0.05 {
                    path.remove(0);
                    Command { v: 0.0, omega: 0.0 }
                } else {
                    let err = wrap_angle(dy.atan2(dx) - p.theta);
                    let omega = (2.0 * err).clamp(-0.8, 0.8);
                    let v = if err.abs() > 0.3 {
                        0.0
                    } else {
                        params.speed.min(dx.hypot(dy) / (n as f64 * dt))
                    };
                    Command { v, omega }
                }
            }
            None => Command { v: 0.0, omega: 0.0 },
        };
        let t_row = time_of(tick);
        let (mut ds, mut dth) = (0.0, 0.0);
        for _ in 0..n {
            let out = sim.step(cmd);
            ds += out.odometry.ds;
            dth += out.odometry.dtheta;
            tick += 1;
            if tick >= next_frame {
                // A camera frame.
                let t = fmt_t(time_of(tick));
                let k = frame_count;
                let mut rows = Vec::new();
                for o in sim.observe_landmarks() {
                    let s = subjects[&o.id];
                    rows.push((BARCODES[s as usize - 1], o.range.unwrap_or(0.0), o.azimuth));
                }
                let pose = sim.pose();
                if params.fake_robot {
                    let ang = 0.05 * (tick as f64 * dt);
                    let q = [centre[0] + ring * ang.cos(), centre[1] + ring * ang.sin()];
                    let (dx, dy) = (q[0] - pose.x, q[1] - pose.y);
                    let d = dx.hypot(dy);
                    let az = wrap_angle(dy.atan2(dx) - pose.theta);
                    if d < params.max_range && az.abs() <= params.fov_deg.to_radians() / 2.0 {
                        let nb: f64 = rng.sample(StandardNormal);
                        let nr: f64 = rng.sample(StandardNormal);
                        rows.push((
                            BARCODES[1],
                            (d + sr * nr).max(0.0),
                            wrap_angle(az + sa * nb),
                        ));
                        summary.robot_rows += 1;
                    }
                }
                if params.unknown_barcode_every > 0
                    && k % params.unknown_barcode_every == 7 % params.unknown_barcode_every
                {
                    let half = params.fov_deg.to_radians() / 2.0;
                    rows.push((
                        UNKNOWN_BARCODE,
                        rng.random_range(0.5..3.0),
                        rng.random_range(-half..half),
                    ));
                    summary.unknown_barcode_rows += 1;
                }
                if !rows.is_empty() {
                    summary.frames += 1;
                }
                for (bc, r, az) in rows {
                    meas.push_str(&line(
                        summary.measurement_rows,
                        &[
                            t.clone(),
                            bc.to_string(),
                            format!("{r:.3}"),
                            format!("{az:.4}"),
                        ],
                    ));
                    summary.measurement_rows += 1;
                }
                frame_count += 1;
                let per = params.camera_period_s * rng.random_range(0.75..1.25);
                next_frame = tick + ((per / dt).round() as usize).max(1);
            }
        }
        let span = n as f64 * dt;
        odo.push_str(&line(
            summary.odometry_rows,
            &[
                fmt_t(t_row),
                format!("{:.4}", ds / span),
                format!("{:.4}", dth / span),
            ],
        ));
        summary.odometry_rows += 1;
    }
    odo.push_str(&line(
        summary.odometry_rows,
        &[fmt_t(time_of(tick)), "0.0000".into(), "0.0000".into()],
    ));
    summary.odometry_rows += 1;
    // Ground truth on its own clock, interpolated along the true trajectory.
    let traj = sim.trajectory();
    let mut gt = header(
        "Robot 1 Groundtruth Data",
        "Time [s]    x [m]    y [m]    orientation [rad]",
    );
    let period = 1.0 / params.groundtruth_hz;
    let mut k = 0usize;
    loop {
        let rel = params.groundtruth_offset_s + k as f64 * period;
        let pos = rel / dt;
        if pos < 0.0 {
            k += 1;
            continue;
        }
        let i = pos.floor() as usize;
        if i + 1 >= traj.len() {
            break;
        }
        let u = pos - i as f64;
        let (a, c) = (&traj[i], &traj[i + 1]);
        let th = wrap_angle(a.theta + u * wrap_angle(c.theta - a.theta));
        gt.push_str(&line(
            k,
            &[
                fmt_t(t0 + rel),
                format!("{:.4}", a.x + u * (c.x - a.x)),
                format!("{:.4}", a.y + u * (c.y - a.y)),
                format!("{th:.4}"),
            ],
        ));
        summary.groundtruth_rows += 1;
        k += 1;
    }
    let mut bar = header("Barcodes", "Subject #    Barcode #");
    for (s, bc) in BARCODES.iter().enumerate() {
        bar.push_str(&line(s, &[(s + 1).to_string(), bc.to_string()]));
    }
    let mut lgt = header(
        "Landmark Groundtruth",
        "Subject #    x [m]    y [m]    x std-dev [m]    y std-dev [m]",
    );
    for (k, (id, s)) in subjects.iter().enumerate() {
        let l = world.landmark(*id).expect("a world landmark");
        lgt.push_str(&line(
            k,
            &[
                s.to_string(),
                format!("{:.6}", l.x),
                format!("{:.6}", l.y),
                "0.001000".into(),
                "0.001000".into(),
            ],
        ));
    }
    summary.path_m = sim.path_length();
    summary.collisions = sim.collisions();
    std::fs::create_dir_all(dir)
        .map_err(|e| EvalError::file(dir.display(), format!("cannot create: {e}")))?;
    for (name, text) in [
        ("Barcodes.dat", bar),
        ("Landmark_Groundtruth.dat", lgt),
        ("Robot1_Odometry.dat", odo),
        ("Robot1_Measurement.dat", meas),
        ("Robot1_Groundtruth.dat", gt),
    ] {
        let p = dir.join(name);
        std::fs::write(&p, text)
            .map_err(|e| EvalError::file(p.display(), format!("cannot write: {e}")))?;
        summary.files.push(name.to_string());
    }
    Ok(summary)
}
