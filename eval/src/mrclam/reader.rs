//! Reading a data set folder: the five files, line by line (see the parent module).

use super::*;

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
