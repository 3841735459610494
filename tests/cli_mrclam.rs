//! `qexplore mrclam` and `qexplore export mrclam`: the table on the committed fixture,
//! and every malformed-file case exits 2 naming `FILE:LINE`.

use std::path::{Path, PathBuf};

use crate::common::{run, run_ok};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("eval/tests/data/mrclam")
}

/// A copy of the fixture with `file`'s data line `k` (0-based, after the 4 header lines)
/// replaced by `with`; returns the folder and the 1-based line number changed.
fn corrupt(file: &str, k: usize, with: &str) -> (tempfile::TempDir, usize) {
    let dir = tempfile::tempdir().unwrap();
    for e in std::fs::read_dir(fixture()).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), dir.path().join(e.file_name())).unwrap();
    }
    let p = dir.path().join(file);
    let text = std::fs::read_to_string(&p).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[4 + k] = with.to_string();
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    (dir, 5 + k)
}

/// Run `qexplore mrclam` on the folder; it must exit 2 with `FILE:LINE: ...` and `what`.
fn expect_line_error(dir: &Path, file: &str, line: usize, what: &str) {
    let d = dir.to_str().unwrap();
    let out = run(&["mrclam", "--dir", d, "--robot", "1"], "");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    let at = format!("{file}:{line}: ");
    assert!(
        err.contains(&at) && err.contains(what),
        "wanted `{at}…{what}`, got: {err}"
    );
    assert_eq!(err.lines().count(), 1, "one line on stderr: {err}");
}

#[test]
fn the_table_on_the_fixture() {
    let v = run_ok(&["mrclam", "--dir", fixture().to_str().unwrap()], "");
    for k in ["dmse", "gmd", "entropy", "gt_rating"] {
        assert_eq!(v[k].as_array().unwrap().len(), 3, "{k}");
        assert_eq!(v["uniform"][k].as_array().unwrap().len(), 3, "uniform {k}");
        assert_eq!(
            v["composed"][k].as_array().unwrap().len(),
            3,
            "composed {k}"
        );
    }
    assert!(v["triplets"].as_u64().unwrap() > 0);
    for k in ["brier", "ece"] {
        assert!(v[k].as_f64().is_some() && v["uniform"][k].as_f64().is_some());
    }
    assert_eq!(v["method"], "posed");
    assert!(v["measurements"]["robot_sightings"].as_u64().unwrap() > 0);
    assert!(v["measurements"]["unknown_barcodes"].as_u64().unwrap() > 0);
    let f = run_ok(
        &[
            "mrclam",
            "--dir",
            fixture().to_str().unwrap(),
            "--method",
            "fast",
            "--triplets",
        ],
        "",
    );
    assert_eq!(f["method"], "fast");
    assert_eq!(
        f["per_triplet"].as_array().unwrap().len() as u64,
        f["triplets"].as_u64().unwrap()
    );
}

#[test]
fn bad_options_exit_2() {
    let d = fixture();
    let d = d.to_str().unwrap();
    for args in [
        vec!["mrclam", "--dir", d, "--method", "magic"],
        vec![
            "mrclam",
            "--dir",
            d,
            "--sensor",
            "range-bearing",
            "--method",
            "fast",
        ],
        vec!["mrclam", "--dir", d, "--robot", "7"],
        vec!["mrclam", "--dir", d, "--robot", "3"],
        vec!["mrclam", "--dir", "/nonexistent/mrclam"],
    ] {
        let out = run(&args, "");
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn export_writes_a_readable_data_set() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let s = run_ok(
        &[
            "export",
            "mrclam",
            "--world",
            "office",
            "--out",
            out.to_str().unwrap(),
            "--duration",
            "60",
        ],
        "",
    );
    assert_eq!(s["collisions"], 0);
    assert!(
        s["robot_rows"].as_u64().unwrap() > 0 || s["unknown_barcode_rows"].as_u64().unwrap() > 0
    );
    let v = run_ok(&["mrclam", "--dir", out.to_str().unwrap()], "");
    assert!(v["odometry_rows"].as_u64().unwrap() > 3000);
}

macro_rules! malformed {
    ($name:ident, $file:expr, $k:expr, $with:expr, $what:expr) => {
        #[test]
        fn $name() {
            let (dir, line) = corrupt($file, $k, $with);
            expect_line_error(dir.path(), $file, line, $what);
        }
    };
}

malformed!(
    odometry_wrong_column_count,
    "Robot1_Odometry.dat",
    10,
    "1248272262.200\t0.1",
    "expected 3 columns"
);
malformed!(
    measurement_not_a_number,
    "Robot1_Measurement.dat",
    3,
    "1248272262.255 63 abc 0.1",
    "column 3 (range): `abc` is not a number"
);
malformed!(
    measurement_not_finite,
    "Robot1_Measurement.dat",
    3,
    "1248272262.255 63 1.0 NaN",
    "not a finite number"
);
malformed!(
    measurement_barcode_not_an_integer,
    "Robot1_Measurement.dat",
    3,
    "1248272262.255 6.5 1.0 0.1",
    "(barcode): 6.5 is not a non-negative integer"
);
malformed!(
    measurement_negative_range,
    "Robot1_Measurement.dat",
    3,
    "1248272262.255 63 -1.0 0.1",
    "(range): -1 is negative"
);
malformed!(
    measurement_time_goes_back,
    "Robot1_Measurement.dat",
    3,
    "1000.0 63 1.0 0.1",
    "goes back"
);
malformed!(
    odometry_time_goes_back,
    "Robot1_Odometry.dat",
    10,
    "1000.0 0.1 0.0",
    "goes back"
);
malformed!(
    groundtruth_wrong_column_count,
    "Robot1_Groundtruth.dat",
    2,
    "1248272262.104 1.0 2.0",
    "expected 4 columns"
);
malformed!(
    barcodes_subject_out_of_range,
    "Barcodes.dat",
    0,
    "25 5",
    "subject 25 is outside 1–20"
);
malformed!(
    barcodes_duplicate_barcode,
    "Barcodes.dat",
    1,
    "2 5",
    "barcode 5 given to subjects 1 and 2"
);
malformed!(
    barcodes_duplicate_subject,
    "Barcodes.dat",
    1,
    "1 77",
    "subject 1 listed twice"
);
malformed!(
    landmark_subject_is_a_robot,
    "Landmark_Groundtruth.dat",
    0,
    "3 1.0 2.0 0.001 0.001",
    "subject 3 is not a landmark"
);
malformed!(
    landmark_negative_sd,
    "Landmark_Groundtruth.dat",
    0,
    "6 1.0 2.0 -0.001 0.001",
    "standard deviation is negative"
);
malformed!(
    landmark_listed_twice,
    "Landmark_Groundtruth.dat",
    1,
    "6 1.0 2.0 0.001 0.001",
    "landmark 6 listed twice"
);
malformed!(
    measurement_wrong_column_count,
    "Robot1_Measurement.dat",
    3,
    "1248272262.255 63 1.0",
    "expected 4 columns"
);
malformed!(
    odometry_not_finite,
    "Robot1_Odometry.dat",
    10,
    "1248272262.105 inf 0.0",
    "column 2 (v): `inf` is not a finite number"
);
malformed!(
    groundtruth_not_a_number,
    "Robot1_Groundtruth.dat",
    2,
    "1248272262.104 1.0 two 0.0",
    "column 3 (y): `two` is not a number"
);
malformed!(
    groundtruth_time_goes_back,
    "Robot1_Groundtruth.dat",
    2,
    "1000.0 1.0 2.0 0.0",
    "goes back"
);
malformed!(
    barcodes_wrong_column_count,
    "Barcodes.dat",
    0,
    "1 5 7",
    "expected 2 columns"
);
malformed!(
    barcodes_subject_not_an_integer,
    "Barcodes.dat",
    0,
    "-1 5",
    "(subject): -1 is not a non-negative integer"
);
malformed!(
    landmark_wrong_column_count,
    "Landmark_Groundtruth.dat",
    0,
    "6 1.0 2.0 0.001",
    "expected 5 columns"
);
malformed!(
    landmark_not_a_number,
    "Landmark_Groundtruth.dat",
    0,
    "6 1.0 y 0.001 0.001",
    "column 3 (y): `y` is not a number"
);

/// Faults of a whole file (no line to name) exit 2 naming the file and the fault.
#[test]
fn file_faults_name_the_file() {
    let copy = || {
        let dir = tempfile::tempdir().unwrap();
        for e in std::fs::read_dir(fixture()).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), dir.path().join(e.file_name())).unwrap();
        }
        dir
    };
    let check = |dir: &Path, what: &[&str]| {
        let out = run(&["mrclam", "--dir", dir.to_str().unwrap()], "");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        for w in what {
            assert!(err.contains(w), "wanted `{w}` in: {err}");
        }
        assert_eq!(err.lines().count(), 1, "one line on stderr: {err}");
    };
    // A missing file.
    let d = copy();
    std::fs::remove_file(d.path().join("Barcodes.dat")).unwrap();
    check(d.path(), &["Barcodes.dat", "cannot read"]);
    let d = copy();
    std::fs::remove_file(d.path().join("Robot1_Measurement.dat")).unwrap();
    check(d.path(), &["Robot1_Measurement.dat", "cannot read"]);
    // Only the header: no barcodes; a single odometry row.
    let d = copy();
    let head = |name: &str, keep: usize| {
        let p = d.path().join(name);
        let t = std::fs::read_to_string(&p).unwrap();
        let lines: Vec<&str> = t.lines().take(keep).collect();
        std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    };
    head("Barcodes.dat", 4);
    check(d.path(), &["Barcodes.dat", "no barcodes"]);
    let d = copy();
    let p = d.path().join("Robot1_Odometry.dat");
    let t = std::fs::read_to_string(&p).unwrap();
    let lines: Vec<&str> = t.lines().take(5).collect();
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    check(
        d.path(),
        &["Robot1_Odometry.dat", "needs at least 2 odometry rows"],
    );
}
