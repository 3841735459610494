//! The UTIAS multi-robot data set (MRCLAM) format: a reader, the seed's per-triplet
//! evaluation on it, and a synthetic exporter that writes the same layout from the
//! simulator.
//!
//! # The format
//!
//! A data set is a folder of whitespace-separated text files. Each file starts with 4
//! comment lines beginning with `#`; columns are separated by tabs and spaces mixed (the
//! reader splits on any run of whitespace and skips every line starting with `#` and
//! blank lines). Time is Unix epoch seconds.
//! - `Barcodes.dat`: `subject barcode`. Subjects 1–5 are the robots, 6–20 the landmarks.
//! - `Landmark_Groundtruth.dat`: `subject x y x_sd y_sd` (metres).
//! - `Robot{n}_Odometry.dat`: `time v ω`, the forward-speed and yaw-rate *commands*
//!   (m/s, rad/s), at irregular times, about 67 Hz. A row's command holds until the next
//!   row.
//! - `Robot{n}_Measurement.dat`: `time barcode range bearing` (m, rad counter-clockwise
//!   from the heading). The column the original header calls "Subject #" holds the
//!   *barcode*, mapped to a subject through `Barcodes.dat`. Rows that sight another robot
//!   (subjects 1–5) are dropped, and so are rows with a barcode `Barcodes.dat` does not
//!   list, each with a count. Rows sharing a timestamp are one camera frame.
//! - `Robot{n}_Groundtruth.dat`: `time x y θ`, on its own clock (optional here).
//!
//! A malformed line — wrong column count, a non-number, a non-finite value, a subject or
//! barcode that is not a non-negative integer, a subject outside its range, a
//! duplicate, a negative range or standard deviation, time going backwards — is an error
//! naming `FILE:LINE`.
//!
//! # Poses and views
//!
//! The odometry commands are integrated exactly (unicycle arcs, each command held from its
//! row's time to the next row's) from the pose (0, 0, 0) at the first odometry time; the
//! pose at a camera frame's time is the arc from the preceding row — the clocks differ, so
//! poses are interpolated, never taken from the nearest row. The ground truth is
//! interpolated linearly (angles along the shorter arc) at any time inside its span. Every
//! frame seeing at least three landmarks is a *view*: its pose and the bearing (and
//! range) of each landmark.
//!
//! # Estimation, as the seed did
//!
//! Every canonical triplet `[a, b, c]` (subjects `a < b < c`, read AB:C) seen together in
//! some views is estimated from its own views. Dead reckoning drifts, so its views come
//! from one *window* of the log: one over which the heading's standard deviation under
//! the odometry noise model (`k_θθ·Σ|Δθ| + k_θs·Σ|Δs|`, exact for the heading) grows by at
//! most `max_heading_sd_deg` from the window's first view. Of the windows starting at (up
//! to 64 of) the triplet's views, the one with the most views at least `min_baseline_m`
//! apart (1 m for the chain methods, 0.25 m for `posed`) is used, and from it at most
//! `max_views` by farthest-point sampling, in time order. With ground-truth poses the
//! whole log is one window. Methods:
//! - `fast` / `full`: `qmap::estimate` (the seed's chain, geometry only / with noise
//!   draws) on the azimuths and the heading of each move to the next chosen view, in the
//!   camera frame, from the integrated poses (bearings only). The direction of a move
//!   comes from dead reckoning between its two views, so its noise is the odometry's: the
//!   chain's heading noise σψ is `heading_noise_deg` and the largest standard deviation
//!   of a move's direction under `odom` added in quadrature (first order:
//!   `uᵀΣu`, `Σ` the covariance of the pose at the move's end given its start, `u` the
//!   gradient of the direction, `(−d_y, d_x)/|d|²` for the move `d`). Inside a window of
//!   8° of heading drift this is a few degrees (median about 6° on the synthetic logs), not
//!   the 2° of a single move;
//! - `posed`: `qmap::refine::refine_triplet_posed`, the explorer's estimator: the poses
//!   as priors — the first chosen view known to `pose_floor_*`, every later one with the
//!   covariance of the dead reckoning since the first (the odometry noise model `odom`
//!   propagated along the commands, plus the floors) — and, with `range-bearing`, the
//!   ranges.
//!
//! `posed` is the default: on synthetic logs with MRCLAM-like noise (from
//! [`export_synthetic`]) it is the best calibrated of the three, from bearings alone and
//! more so with ranges. The chain methods are overconfident on these logs even with
//! ground-truth poses: the views of a ±35° camera are close together relative to the
//! landmarks' distance, where the chain's folds and near-tangent intersections make the
//! Laplace weights of `fast` too narrow (the README's real-data table has the figures).
//!
//! The *full map* puts every canonical triplet of the landmarks seen in views into a
//! `qmap::graph::TripletGraph`, sets the estimated ones as observed and propagates
//! (greedy by default, or loopy BP); the triplets reached but never seen together are the
//! *composed* ones.
//!
//! # Scores
//!
//! The truth of `[a, b, c]` is `qmap::edc::classify` of the three positions in
//! `Landmark_Groundtruth.dat`. Per row (observed, uniform on the same triplets,
//! composed): quartiles `[p25, p50, p75]` of DMSE, gmd, entropy and GT rating
//! (`qmap::metrics`), the mean Brier score (= mean DMSE²), the mean log score
//! (ln P(truth), floored at ln 10⁻⁶), the argmax accuracy (ties shared) and the expected
//! calibration error ECE = Σ_b (n_b/N)·|accuracy_b − confidence_b| over 10 equal bins of
//! the top probability. A triplet whose estimator refuses its views is scored as the
//! uniform distribution and counted in `failures`.
//!
//! # Synthetic export
//!
//! [`export_synthetic`] drives the simulator's robot in a world on a random waypoint walk
//! (PRM paths between random free waypoints, followed at `speed`), with a camera of
//! `fov_deg` field of view and MRCLAM-like noise, and writes the five files with every
//! quirk: 4 header lines, mixed tab/space separators, barcodes, sightings of a fake second
//! robot, an unlisted barcode now and then, odometry rows at irregular 10–20 ms
//! intervals (the measured motion of each interval as its command) and the ground truth
//! on a clock of its own (another rate and an offset).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Point2};
use qmap::dist::Dist;
use qmap::edc::State;
use qmap::estimate::{EstimatorParams, Method as ChainMethod, Noise, View};
use qmap::graph::{GraphParams, Method as PropMethod, TripletGraph, TripletId};
use qmap::propagate::BpParams;
use qmap::refine::{PosePrior, RefineParams, refine_triplet_posed};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::sim::{Command, OdomNoise, Sim, SimParams, wrap_angle};
use crate::world::World;

/// Robots are subjects `1..=ROBOTS`.
pub const ROBOTS: u32 = 5;
/// The largest subject number (landmarks are `ROBOTS + 1..=MAX_SUBJECT`).
pub const MAX_SUBJECT: u32 = 20;

// ------------------------------------------------------------------ reading

/// One data line: its 1-based number and values.
struct Row {
    line: usize,
    vals: Vec<f64>,
}

fn line_err(file: &str, line: usize, msg: impl Into<String>) -> EvalError {
    EvalError::Line {
        file: file.to_string(),
        line,
        msg: msg.into(),
    }
}

/// Read the data lines of a file with the given columns. `O(bytes)`.
fn read_rows(path: &Path, cols: &[&str]) -> Result<Vec<Row>, EvalError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| EvalError::file(&file, format!("cannot read: {e}")))?;
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = t.split_whitespace().collect();
        if fields.len() != cols.len() {
            return Err(line_err(
                &file,
                k + 1,
                format!(
                    "expected {} columns ({}), got {}",
                    cols.len(),
                    cols.join(" "),
                    fields.len()
                ),
            ));
        }
        let mut vals = Vec::with_capacity(cols.len());
        for (i, f) in fields.iter().enumerate() {
            let v: f64 = f.parse().map_err(|_| {
                line_err(
                    &file,
                    k + 1,
                    format!("column {} ({}): `{f}` is not a number", i + 1, cols[i]),
                )
            })?;
            if !v.is_finite() {
                return Err(line_err(
                    &file,
                    k + 1,
                    format!(
                        "column {} ({}): `{f}` is not a finite number",
                        i + 1,
                        cols[i]
                    ),
                ));
            }
            vals.push(v);
        }
        out.push(Row { line: k + 1, vals });
    }
    Ok(out)
}

/// A column holding a non-negative integer.
fn int_col(file: &str, row: &Row, i: usize, name: &str) -> Result<u32, EvalError> {
    let v = row.vals[i];
    if v < 0.0 || v.fract() != 0.0 || v > u32::MAX as f64 {
        return Err(line_err(
            file,
            row.line,
            format!(
                "column {} ({name}): {v} is not a non-negative integer",
                i + 1
            ),
        ));
    }
    Ok(v as u32)
}

/// Times must not decrease.
fn check_time_order(file: &str, rows: &[Row]) -> Result<(), EvalError> {
    for w in rows.windows(2) {
        if w[1].vals[0] < w[0].vals[0] {
            return Err(line_err(
                file,
                w[1].line,
                format!(
                    "time {} goes back from {} (line {})",
                    w[1].vals[0], w[0].vals[0], w[0].line
                ),
            ));
        }
    }
    Ok(())
}

/// A landmark's surveyed position.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LandmarkTruth {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Standard deviation of x (m).
    pub x_sd: f64,
    /// Standard deviation of y (m).
    pub y_sd: f64,
}

/// One odometry row: a velocity command from `t` until the next row.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OdomRow {
    /// Time (s, Unix epoch).
    pub t: f64,
    /// Forward speed (m/s).
    pub v: f64,
    /// Yaw rate (rad/s).
    pub omega: f64,
}

/// One ground-truth row.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GtRow {
    /// Time (s).
    pub t: f64,
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Heading (rad).
    pub theta: f64,
}

/// One landmark sighting in a camera frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sighting {
    /// The landmark's subject number.
    pub subject: u32,
    /// Range (m).
    pub range: f64,
    /// Bearing (rad, counter-clockwise from the heading).
    pub bearing: f64,
}

/// Rows sharing one timestamp: one camera frame (landmark sightings only).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Time (s).
    pub t: f64,
    /// The landmarks seen, in file order, one sighting per landmark.
    pub sightings: Vec<Sighting>,
}

/// What happened to the measurement rows.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MeasurementCounts {
    /// Data rows read.
    pub rows: usize,
    /// Landmark sightings kept.
    pub kept: usize,
    /// Rows sighting another robot (dropped).
    pub robot_sightings: usize,
    /// Rows with a barcode `Barcodes.dat` does not list (dropped).
    pub unknown_barcodes: usize,
    /// Rows sighting a landmark missing from `Landmark_Groundtruth.dat` (dropped).
    pub no_groundtruth: usize,
    /// A landmark seen twice in one frame: the later rows (dropped).
    pub duplicates: usize,
}

/// The shared files of a data set folder.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// The folder.
    pub dir: PathBuf,
    /// Barcode → subject.
    pub barcodes: BTreeMap<u32, u32>,
    /// Landmark subject → surveyed position.
    pub landmarks: BTreeMap<u32, LandmarkTruth>,
}

/// One robot's logs.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotLog {
    /// The robot's subject number.
    pub robot: u32,
    /// Odometry commands in time order.
    pub odometry: Vec<OdomRow>,
    /// Ground truth in time order (`None` when the file is absent).
    pub groundtruth: Option<Vec<GtRow>>,
    /// Camera frames with at least one landmark sighting, in time order.
    pub frames: Vec<Frame>,
    /// Measurement row counts.
    pub counts: MeasurementCounts,
}

impl Dataset {
    /// Read `Barcodes.dat` and `Landmark_Groundtruth.dat` of `dir`. Errors name the file
    /// (and `FILE:LINE` for a malformed line).
    pub fn open(dir: &Path) -> Result<Dataset, EvalError> {
        if !dir.is_dir() {
            return Err(EvalError::file(dir.display(), "not a folder"));
        }
        let bpath = dir.join("Barcodes.dat");
        let bfile = bpath.display().to_string();
        let mut barcodes = BTreeMap::new();
        let mut subjects = BTreeMap::new();
        for row in read_rows(&bpath, &["subject", "barcode"])? {
            let s = int_col(&bfile, &row, 0, "subject")?;
            let b = int_col(&bfile, &row, 1, "barcode")?;
            if !(1..=MAX_SUBJECT).contains(&s) {
                return Err(line_err(
                    &bfile,
                    row.line,
                    format!("subject {s} is outside 1–{MAX_SUBJECT}"),
                ));
            }
            if let Some(l) = subjects.insert(s, row.line) {
                return Err(line_err(
                    &bfile,
                    row.line,
                    format!("subject {s} listed twice (also line {l})"),
                ));
            }
            if let Some(prev) = barcodes.insert(b, s) {
                return Err(line_err(
                    &bfile,
                    row.line,
                    format!("barcode {b} given to subjects {prev} and {s}"),
                ));
            }
        }
        if barcodes.is_empty() {
            return Err(EvalError::file(&bfile, "no barcodes"));
        }
        let lpath = dir.join("Landmark_Groundtruth.dat");
        let lfile = lpath.display().to_string();
        let mut landmarks = BTreeMap::new();
        for row in read_rows(&lpath, &["subject", "x", "y", "x_sd", "y_sd"])? {
            let s = int_col(&lfile, &row, 0, "subject")?;
            if !(ROBOTS + 1..=MAX_SUBJECT).contains(&s) {
                return Err(line_err(
                    &lfile,
                    row.line,
                    format!(
                        "subject {s} is not a landmark ({}–{MAX_SUBJECT})",
                        ROBOTS + 1
                    ),
                ));
            }
            let v = &row.vals;
            if v[3] < 0.0 || v[4] < 0.0 {
                return Err(line_err(
                    &lfile,
                    row.line,
                    "a standard deviation is negative",
                ));
            }
            let t = LandmarkTruth {
                x: v[1],
                y: v[2],
                x_sd: v[3],
                y_sd: v[4],
            };
            if landmarks.insert(s, t).is_some() {
                return Err(line_err(
                    &lfile,
                    row.line,
                    format!("landmark {s} listed twice"),
                ));
            }
        }
        Ok(Dataset {
            dir: dir.to_path_buf(),
            barcodes,
            landmarks,
        })
    }

    /// Read robot `n`'s odometry, measurements and (when present) ground truth.
    /// `O(rows)`.
    pub fn robot(&self, n: u32) -> Result<RobotLog, EvalError> {
        if !(1..=ROBOTS).contains(&n) {
            return Err(EvalError::param(
                "robot",
                format!("must be in 1–{ROBOTS}, got {n}"),
            ));
        }
        let opath = self.dir.join(format!("Robot{n}_Odometry.dat"));
        let ofile = opath.display().to_string();
        let orows = read_rows(&opath, &["time", "v", "omega"])?;
        check_time_order(&ofile, &orows)?;
        if orows.len() < 2 {
            return Err(EvalError::file(
                &ofile,
                format!("needs at least 2 odometry rows, has {}", orows.len()),
            ));
        }
        let odometry = orows
            .iter()
            .map(|r| OdomRow {
                t: r.vals[0],
                v: r.vals[1],
                omega: r.vals[2],
            })
            .collect();
        let mpath = self.dir.join(format!("Robot{n}_Measurement.dat"));
        let mfile = mpath.display().to_string();
        let mrows = read_rows(&mpath, &["time", "barcode", "range", "bearing"])?;
        check_time_order(&mfile, &mrows)?;
        let mut counts = MeasurementCounts {
            rows: mrows.len(),
            ..MeasurementCounts::default()
        };
        let mut frames: Vec<Frame> = Vec::new();
        for r in &mrows {
            let barcode = int_col(&mfile, r, 1, "barcode")?;
            if r.vals[2] < 0.0 {
                return Err(line_err(
                    &mfile,
                    r.line,
                    format!("column 3 (range): {} is negative", r.vals[2]),
                ));
            }
            let Some(&subject) = self.barcodes.get(&barcode) else {
                counts.unknown_barcodes += 1;
                continue;
            };
            if subject <= ROBOTS {
                counts.robot_sightings += 1;
                continue;
            }
            if !self.landmarks.contains_key(&subject) {
                counts.no_groundtruth += 1;
                continue;
            }
            let t = r.vals[0];
            let s = Sighting {
                subject,
                range: r.vals[2],
                bearing: r.vals[3],
            };
            match frames.last_mut() {
                Some(f) if f.t == t => {
                    if f.sightings.iter().any(|x| x.subject == subject) {
                        counts.duplicates += 1;
                        continue;
                    }
                    f.sightings.push(s);
                }
                _ => frames.push(Frame {
                    t,
                    sightings: vec![s],
                }),
            }
            counts.kept += 1;
        }
        let gpath = self.dir.join(format!("Robot{n}_Groundtruth.dat"));
        let groundtruth = if gpath.exists() {
            let gfile = gpath.display().to_string();
            let grows = read_rows(&gpath, &["time", "x", "y", "theta"])?;
            check_time_order(&gfile, &grows)?;
            Some(
                grows
                    .iter()
                    .map(|r| GtRow {
                        t: r.vals[0],
                        x: r.vals[1],
                        y: r.vals[2],
                        theta: r.vals[3],
                    })
                    .collect(),
            )
        } else {
            None
        };
        Ok(RobotLog {
            robot: n,
            odometry,
            groundtruth,
            frames,
            counts,
        })
    }
}

// ------------------------------------------------------------------ poses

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

// ------------------------------------------------------------------ estimation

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
    pub range_noise_m: f64,
    /// Views a triplet needs (at least 3).
    pub min_views: usize,
    /// Views one estimate uses at most; `None`: 4 for the chain methods (more views make
    /// the chain fail more often), 8 for `posed`.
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
            range_noise_m: 0.05,
            min_views: 3,
            max_views: None,
            min_baseline_m: None,
            max_heading_sd_deg: 8.0,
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
            MrclamMethod::Fast | MrclamMethod::Full => 4,
            MrclamMethod::Posed => 8,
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
        if !(self.range_noise_m.is_finite() && self.range_noise_m > 0.0) {
            return Err(EvalError::param(
                "mrclam.range_noise_m",
                "must be a finite number > 0",
            ));
        }
        if !(self.pose_floor_m > 0.0 && self.pose_floor_deg > 0.0) {
            return Err(EvalError::param(
                "mrclam.pose_floor_m",
                "pose_floor_m and pose_floor_deg must be > 0 (the first view's prior)",
            ));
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
/// (ground-truth poses) σψ is `heading_noise_deg`. `O(rows between the first and last
/// view)`.
fn chain_noise(
    chosen: &[usize],
    views: &[ViewFrame],
    dr: Option<&DeadReckoning>,
    p: &MrclamParams,
) -> Noise {
    let mut var = p.heading_noise_deg.to_radians().powi(2);
    if let Some(d) = dr
        && matches!(p.method, MrclamMethod::Fast | MrclamMethod::Full)
    {
        let mut worst = 0.0f64;
        for w in chosen.windows(2) {
            let (a, b) = (&views[w[0]], &views[w[1]]);
            let (dx, dy) = (b.pose[0] - a.pose[0], b.pose[1] - a.pose[1]);
            let r2 = dx * dx + dy * dy;
            if r2 <= 0.0 {
                continue;
            }
            let c = d.relative_cov(a.t, b.t, &p.odom);
            let u = [-dy / r2, dx / r2];
            let v = u[0] * u[0] * c[0][0] + 2.0 * u[0] * u[1] * c[0][1] + u[1] * u[1] * c[1][1];
            worst = worst.max(v);
        }
        var += worst;
    }
    Noise {
        azimuth: p.azimuth_noise_deg.to_radians(),
        heading: var.sqrt(),
    }
}

/// One triplet's estimate with what went into it.
struct Estimated {
    /// The views as the estimator got them.
    views: Vec<View>,
    /// The heading noise assumed (degrees).
    heading_noise_deg: f64,
    /// The distribution and the chain's fallback; `None` when the estimator refused.
    result: Option<(Dist, Option<qmap::estimate::Fallback>)>,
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
    let noise = chain_noise(chosen, views, dr, p);
    let vs: Vec<View> = chosen
        .iter()
        .enumerate()
        .map(|(j, &i)| {
            let v = &views[i];
            let heading = chosen.get(j + 1).map(|&n| {
                let q = views[n].pose;
                wrap_angle((q[1] - v.pose[1]).atan2(q[0] - v.pose[0]) - v.pose[2])
            });
            View {
                a: v.obs[&id[0]].0,
                b: v.obs[&id[1]].0,
                c: v.obs[&id[2]].0,
                heading,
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
            let e = qmap::estimate::estimate(&vs, m, noise, &EstimatorParams::default(), seed)
                .ok()
                .map(|e| (e.distribution, e.fallback));
            Estimated {
                views: vs,
                heading_noise_deg: noise.heading.to_degrees(),
                result: e,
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
                p.range_noise_m,
                &p.refine,
                seed,
            )
            .ok()
            .map(|r| (r.distribution, None));
            Estimated {
                views: vs,
                heading_noise_deg: noise.heading.to_degrees(),
                result: e,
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

// ------------------------------------------------------------------ export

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
    pub max_range_m: f64,
    /// Bearing noise (degrees).
    pub azimuth_noise_deg: f64,
    /// Range noise (m).
    pub range_noise_m: f64,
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
            max_range_m: 6.0,
            azimuth_noise_deg: 1.5,
            range_noise_m: 0.05,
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
            ("max_range_m", self.max_range_m),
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
            ("range_noise_m", self.range_noise_m),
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
    w.sensor.max_range = params.max_range_m;
    w.sensor.azimuth_noise_deg = params.azimuth_noise_deg;
    w.sensor.range_noise = params.range_noise_m;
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
    let (sa, sr) = (params.azimuth_noise_deg.to_radians(), params.range_noise_m);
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
                    if d < params.max_range_m && az.abs() <= params.fov_deg.to_radians() / 2.0 {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dead_reckoning_integrates_arcs_and_interpolates() {
        let rows = [
            OdomRow {
                t: 10.0,
                v: 1.0,
                omega: 0.0,
            },
            OdomRow {
                t: 12.0,
                v: 0.0,
                omega: std::f64::consts::FRAC_PI_2,
            },
            OdomRow {
                t: 13.0,
                v: 0.0,
                omega: 0.0,
            },
        ];
        let dr = DeadReckoning::new(&rows, [0.0, 0.0, 0.0]);
        let p = dr.pose_at(11.0);
        assert!((p[0] - 1.0).abs() < 1e-12 && p[1].abs() < 1e-12);
        let p = dr.pose_at(12.5);
        assert!((p[0] - 2.0).abs() < 1e-12 && (p[2] - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        let p = dr.pose_at(20.0);
        assert!((p[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // Covariance grows with distance: 2 m straight gives σ²_x = 2·k_ss.
        let n = OdomNoise::default();
        let c = dr.relative_cov(10.0, 12.0, &n);
        assert!((c[0][0] - 2.0 * n.trans_per_m).abs() < 1e-12);
        assert!(c[1][1] > 0.0 && c[2][2] > 0.0);
        let c0 = dr.relative_cov(11.0, 11.0, &n);
        assert_eq!(c0, [[0.0; 3]; 3]);
    }

    #[test]
    fn groundtruth_interpolates_the_shorter_arc() {
        let g = [
            GtRow {
                t: 0.0,
                x: 0.0,
                y: 0.0,
                theta: 3.0,
            },
            GtRow {
                t: 1.0,
                x: 1.0,
                y: 2.0,
                theta: -3.0,
            },
        ];
        let p = groundtruth_at(&g, 0.5).unwrap();
        assert!((p[0] - 0.5).abs() < 1e-12 && (p[1] - 1.0).abs() < 1e-12);
        assert!(p[2].abs() > 3.0, "{}", p[2]);
        assert!(groundtruth_at(&g, 1.5).is_none());
    }

    #[test]
    fn ece_of_calibrated_and_overconfident_sets() {
        let s = |k: u8| State::new(k).unwrap();
        // Always certain and always right: 0.
        let right: Vec<(Dist, State)> = (1..=20).map(|k| (Dist::one_hot(s(k)), s(k))).collect();
        assert_eq!(ece(&right), 0.0);
        // Always certain, right half the time: 0.5.
        let half: Vec<(Dist, State)> = (1..=20)
            .map(|k| {
                (
                    Dist::one_hot(s(k)),
                    s(if k % 2 == 0 { k } else { (k % 20) + 1 }),
                )
            })
            .collect();
        assert!((ece(&half) - 0.5).abs() < 1e-12);
        // Uniform: confidence 0.05, ties shared → accuracy 0.05 → 0.
        let uni: Vec<(Dist, State)> = (1..=20).map(|k| (Dist::uniform(), s(k))).collect();
        assert!(ece(&uni).abs() < 1e-12);
    }
}
