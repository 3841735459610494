//! MRCLAM: the committed synthetic fixture has every quirk of the format and reads back;
//! the exporter round-trips; the evaluation is deterministic and scores the uniform row
//! as uniform; on a longer synthetic log the posed estimator meets the seed's table; a
//! user's real copy (`QEXPLORE_MRCLAM_DIR`) is read and evaluated when given.

use std::path::{Path, PathBuf};

use eval::mrclam::{
    Dataset, DeadReckoning, ExportParams, MrclamMethod, MrclamParams, SensorUse, evaluate,
    export_synthetic, groundtruth_at,
};
use eval::world::World;

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/mrclam")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("qexplore-mrclam-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn the_fixture_keeps_every_quirk() {
    let dir = fixture();
    for f in [
        "Barcodes.dat",
        "Landmark_Groundtruth.dat",
        "Robot1_Odometry.dat",
        "Robot1_Measurement.dat",
        "Robot1_Groundtruth.dat",
    ] {
        let text = std::fs::read_to_string(dir.join(f)).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert!(
            lines[..4].iter().all(|l| l.starts_with('#')),
            "{f}: 4 header lines"
        );
        assert!(!lines[4].starts_with('#'), "{f}: exactly 4 header lines");
        let data = &lines[4..];
        assert!(data.iter().any(|l| l.contains('\t')), "{f}: tabs");
        assert!(
            data.iter().any(|l| l.contains("   ")),
            "{f}: runs of spaces"
        );
    }
    let ds = Dataset::open(&dir).unwrap();
    assert_eq!(ds.barcodes.len(), 20);
    assert_eq!(ds.landmarks.len(), 15);
    let log = ds.robot(1).unwrap();
    let c = log.counts;
    assert!(c.robot_sightings > 0 && c.unknown_barcodes > 0, "{c:?}");
    assert_eq!(
        c.rows,
        c.kept + c.robot_sightings + c.unknown_barcodes + c.duplicates + c.no_groundtruth
    );
    // Separate clocks: the ground truth starts at another time and ticks at another rate.
    let gt = log.groundtruth.as_ref().unwrap();
    assert_ne!(gt[0].t, log.odometry[0].t);
    let odo_dt = (log.odometry[100].t - log.odometry[0].t) / 100.0;
    let gt_dt = (gt[100].t - gt[0].t) / 100.0;
    assert!((odo_dt - 0.015).abs() < 0.002, "~67 Hz odometry, {odo_dt}");
    assert!((gt_dt - odo_dt).abs() > 0.01, "{gt_dt} vs {odo_dt}");
    // Irregular odometry intervals.
    let gaps: std::collections::BTreeSet<i64> = log
        .odometry
        .windows(2)
        .map(|w| ((w[1].t - w[0].t) * 1000.0).round() as i64)
        .collect();
    assert!(gaps.len() >= 3, "{gaps:?}");
    // Frames share a timestamp; landmarks only.
    assert!(log.frames.iter().any(|f| f.sightings.len() >= 3));
    assert!(
        log.frames
            .iter()
            .flat_map(|f| &f.sightings)
            .all(|s| s.subject > 5)
    );
    // Dead reckoning follows the truth (aligned at the start) to within a few decimetres.
    let dr = DeadReckoning::new(&log.odometry, [0.0; 3]);
    let t_end = log.odometry.last().unwrap().t - 1.0;
    let (g0, g1) = (
        groundtruth_at(gt, gt[0].t).unwrap(),
        groundtruth_at(gt, t_end).unwrap(),
    );
    let (o0, o1) = (dr.pose_at(gt[0].t), dr.pose_at(t_end));
    let (s, c) = (g0[2] - o0[2]).sin_cos();
    let (dx, dy) = (o1[0] - o0[0], o1[1] - o0[1]);
    let p = [g0[0] + c * dx - s * dy, g0[1] + s * dx + c * dy];
    let err = (p[0] - g1[0]).hypot(p[1] - g1[1]);
    assert!(err < 0.5, "dead reckoning off by {err} m");
}

#[test]
fn evaluation_is_deterministic_and_uniform_scores_as_uniform() {
    let ds = Dataset::open(&fixture()).unwrap();
    let log = ds.robot(1).unwrap();
    let p = MrclamParams::default();
    let a = evaluate(&ds, &log, &p).unwrap();
    let b = evaluate(&ds, &log, &p).unwrap();
    assert_eq!(a, b);
    assert!(a.observed.triplets > 0);
    assert_eq!(a.uniform.triplets, a.observed.triplets);
    assert!((a.uniform.dmse[1] - 0.95f64.sqrt()).abs() < 1e-12);
    assert_eq!(a.uniform.gt_rating, [10.5; 3]);
    assert!(a.uniform.ece.abs() < 1e-12);
    let comp = a.composed.as_ref().unwrap();
    assert!(comp.triplets > 0);
    assert!(a.odometry_drift_m.unwrap() < 0.5);
    // Robots other than 1..=5, and robots without files, are errors.
    assert!(ds.robot(6).is_err());
    let e = ds.robot(2).unwrap_err().to_string();
    assert!(e.contains("Robot2_Odometry.dat: cannot read"), "{e}");
    // Ranges need the posed method.
    let bad = MrclamParams {
        method: MrclamMethod::Fast,
        sensor: SensorUse::RangeBearing,
        ..MrclamParams::default()
    };
    assert!(
        evaluate(&ds, &log, &bad)
            .unwrap_err()
            .to_string()
            .contains("sensor")
    );
}

/// `fast` gets each move's own heading sd (between the parameter's floor and the chain's
/// noise, the largest) and reports its fit; without `move_heading_sd`, no view has one.
#[test]
fn fast_gets_each_moves_own_heading_sd_and_reports_its_fit() {
    let ds = Dataset::open(&fixture()).unwrap();
    let log = ds.robot(1).unwrap();
    let p = MrclamParams {
        method: MrclamMethod::Fast,
        ..MrclamParams::default()
    };
    let r = evaluate(&ds, &log, &p).unwrap();
    assert!(!r.per_triplet.is_empty());
    let floor = p.heading_noise_deg.to_radians();
    let mut below_max = 0;
    for t in &r.per_triplet {
        let max = t.heading_noise_deg.to_radians();
        let (last, moves) = t.input.split_last().unwrap();
        assert!(last.heading_sd.is_none());
        for v in moves {
            let sd = v.heading_sd.expect("every move has its own sd");
            assert!(
                sd >= floor - 1e-12 && sd <= max + 1e-12,
                "{sd} not in [{floor}, {max}]"
            );
            if sd < max - 1e-9 {
                below_max += 1;
            }
        }
        if t.p.is_some() && t.views >= 3 {
            let fit = t.fit.expect("fast reports its fit");
            assert!(fit.temper >= 1.0 && fit.chi2 >= 0.0);
        }
    }
    assert!(below_max > 0);
    let off = MrclamParams {
        move_heading_sd: false,
        ..p
    };
    let r = evaluate(&ds, &log, &off).unwrap();
    assert!(
        r.per_triplet
            .iter()
            .all(|t| t.input.iter().all(|v| v.heading_sd.is_none()))
    );
}

#[test]
fn a_longer_synthetic_log_meets_the_seed_table_with_the_posed_estimator() {
    let dir = scratch("long");
    let params = ExportParams {
        seed: 3,
        duration_s: 900.0,
        groundtruth_hz: 10.0,
        ..ExportParams::default()
    };
    let s = export_synthetic(&World::builtin("arena").unwrap(), &params, &dir).unwrap();
    assert_eq!(s.collisions, 0);
    let ds = Dataset::open(&dir).unwrap();
    let log = ds.robot(1).unwrap();
    let p = MrclamParams {
        sensor: SensorUse::RangeBearing,
        ..MrclamParams::default()
    };
    let r = evaluate(&ds, &log, &p).unwrap();
    eprintln!(
        "posed range-bearing: {} triplets, dmse {:?}, gt_rating {:?}, ece {:.3}, brier {:.3}",
        r.observed.triplets,
        r.observed.dmse,
        r.observed.gt_rating,
        r.observed.ece,
        r.observed.brier
    );
    assert!(r.observed.triplets >= 20, "{}", r.observed.triplets);
    assert_eq!(r.observed.gt_rating[1], 1.0);
    assert!(r.observed.dmse[1] <= 0.45, "{:?}", r.observed.dmse);
    assert!(r.observed.brier < 0.5 * r.uniform.brier);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs on a user's own copy of a real MRCLAM data set folder (never committed):
/// `QEXPLORE_MRCLAM_DIR=/path/to/MRCLAM_Dataset1 cargo test -p eval mrclam`.
#[test]
fn a_real_copy_when_given() {
    let Some(dir) = std::env::var_os("QEXPLORE_MRCLAM_DIR") else {
        eprintln!("note: QEXPLORE_MRCLAM_DIR is not set; skipping the real MRCLAM data set test");
        return;
    };
    let ds = Dataset::open(Path::new(&dir)).unwrap();
    assert_eq!(ds.landmarks.len(), 15);
    let log = ds.robot(1).unwrap();
    assert!(log.odometry.len() > 1000 && !log.frames.is_empty());
    for method in [MrclamMethod::Posed, MrclamMethod::Fast] {
        let p = MrclamParams {
            method,
            ..MrclamParams::default()
        };
        let r = evaluate(&ds, &log, &p).unwrap();
        eprintln!(
            "real MRCLAM robot 1, {}: {} triplets, dmse {:?}, gt_rating {:?}, ece {:.3}; uniform dmse {:?}",
            method.name(),
            r.observed.triplets,
            r.observed.dmse,
            r.observed.gt_rating,
            r.observed.ece,
            r.uniform.dmse
        );
        assert!(r.observed.triplets > 0);
    }
}

/// The metre fields renamed to the world file's names (`range_noise`, `max_range`) still
/// read under their old names (`range_noise_m`, `max_range_m`).
#[test]
fn renamed_metre_fields_read_under_their_old_names() {
    let e: ExportParams =
        serde_json::from_str(r#"{"range_noise_m": 0.07, "max_range_m": 5.0}"#).unwrap();
    assert_eq!((e.range_noise, e.max_range), (0.07, 5.0));
    let m: MrclamParams = serde_json::from_str(r#"{"range_noise_m": 0.07}"#).unwrap();
    assert_eq!(m.range_noise, 0.07);
    let back = serde_json::to_value(e).unwrap();
    assert!(back.get("range_noise_m").is_none() && back.get("max_range").is_some());
}
