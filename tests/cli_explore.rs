//! `qexplore explore` and `qexplore bench explore`: bad input exits 2 without partial
//! files; a short run writes a valid run.json, map.svg and map.png.

use crate::common::{json, run, run_ok};

fn files_in(dir: &std::path::Path) -> Vec<String> {
    match std::fs::read_dir(dir) {
        Ok(rd) => {
            let mut v: Vec<String> = rd
                .filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect();
            v.sort();
            v
        }
        Err(_) => Vec::new(),
    }
}

fn assert_exit2(args: &[&str], needle: &str) {
    let out = run(args, "");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(
        err.contains(needle),
        "{args:?}: expected `{needle}` in {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn explore_bad_input_exits_2_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let o = out.to_str().unwrap();
    assert_exit2(
        &["explore", "--world", "atlantis", "--out", o],
        "unknown world",
    );
    let missing = tmp.path().join("missing.json");
    assert_exit2(
        &["explore", "--world", missing.to_str().unwrap(), "--out", o],
        "unknown world",
    );
    // A directory given as a world file cannot be read.
    assert_exit2(
        &[
            "explore",
            "--world",
            tmp.path().to_str().unwrap(),
            "--out",
            o,
        ],
        "cannot read",
    );
    let bad = tmp.path().join("bad.json");
    std::fs::write(&bad, "{\"name\": \"x\", \"bounds\": [0, 0, 1").unwrap();
    assert_exit2(
        &["explore", "--world", bad.to_str().unwrap(), "--out", o],
        "bad.json",
    );
    let inv = tmp.path().join("inv.json");
    std::fs::write(
        &inv,
        r#"{"name": "x", "bounds": [0, 0, 10, 10], "landmarks": [],
            "obstacles": [{"polygon": [[1, 1], [2, 2]]}], "start": {"x": 5, "y": 5, "theta": 0}}"#,
    )
    .unwrap();
    assert_exit2(
        &["explore", "--world", inv.to_str().unwrap(), "--out", o],
        "obstacles[0].polygon",
    );
    assert_exit2(&["explore", "--max-steps", "0", "--out", o], "--max-steps");
    assert_exit2(&["explore", "--policy", "greedy", "--out", o], "--policy");
    assert_exit2(&["explore", "--map", "grid", "--out", o], "--map");
    // --params: unreadable, malformed, an unknown method, an out-of-range value.
    assert_exit2(
        &["explore", "--params", missing.to_str().unwrap(), "--out", o],
        "cannot read",
    );
    assert_exit2(
        &["explore", "--params", bad.to_str().unwrap(), "--out", o],
        "--params",
    );
    let p1 = tmp.path().join("p1.json");
    std::fs::write(&p1, r#"{"qualmap": {"method": "magic"}}"#).unwrap();
    assert_exit2(
        &["explore", "--params", p1.to_str().unwrap(), "--out", o],
        "--params",
    );
    let p2 = tmp.path().join("p2.json");
    std::fs::write(&p2, r#"{"keyframe_distance": -1.0}"#).unwrap();
    assert_exit2(
        &["explore", "--params", p2.to_str().unwrap(), "--out", o],
        "keyframe_distance",
    );
    // A bad planner (nbv) parameter is refused by name, nested ones with their path.
    let p3 = tmp.path().join("p3.json");
    std::fs::write(&p3, r#"{"nbv": {"path_step": 0.0}}"#).unwrap();
    assert_exit2(
        &["explore", "--params", p3.to_str().unwrap(), "--out", o],
        "nbv.path_step",
    );
    let p4 = tmp.path().join("p4.json");
    std::fs::write(&p4, r#"{"nbv": {"candidates": {"ring_radii": []}}}"#).unwrap();
    assert_exit2(
        &["explore", "--params", p4.to_str().unwrap(), "--out", o],
        "nbv.candidates.ring_radii",
    );
    // Nothing was created for any of these.
    assert!(!out.exists(), "{:?}", files_in(&out));
    // An --out below a regular file cannot be created.
    let file = tmp.path().join("plain");
    std::fs::write(&file, "x").unwrap();
    let under = file.join("sub");
    assert_exit2(&["explore", "--out", under.to_str().unwrap()], "--out");
    assert_exit2(
        &["explore", "--out", file.to_str().unwrap()],
        "not a directory",
    );
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "x");
}

#[test]
fn short_explore_writes_consistent_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let o = out.to_str().unwrap();
    let res = run(
        &[
            "explore",
            "--world",
            "field",
            "--policy",
            "frontier",
            "--seed",
            "2",
            "--max-steps",
            "2",
            "--out",
            o,
        ],
        "",
    );
    assert_eq!(
        res.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&res.stderr)
    );
    let summary = json(&res);
    assert_eq!(summary["policy"], "frontier");
    assert_eq!(
        files_in(&out),
        vec!["map.pgm", "map.png", "map.svg", "map.yaml", "run.json"]
    );
    // The robot's own map reloads as a map_server world.
    let (_, raster) = eval::mapserver::read_map_server(&out.join("map.yaml")).unwrap();
    let [free, occupied, unknown] = raster.counts();
    assert!(
        free > 0 && occupied > 0 && unknown > 0,
        "{free} {occupied} {unknown}"
    );
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    for k in [
        "world",
        "policy",
        "seed",
        "trajectory",
        "dt",
        "collisions",
        "path_length",
        "landmarks_observed",
        "estimates",
        "final",
        "planning_ms",
        "steps",
    ] {
        assert!(rec.get(k).is_some(), "run.json lacks `{k}`");
    }
    for k in [
        "triplets_estimated",
        "triplets_total",
        "map_accuracy",
        "mean_isc",
        "mean_dmse",
    ] {
        assert!(rec["final"].get(k).is_some(), "final lacks `{k}`");
    }
    for k in ["median", "max"] {
        assert!(rec["planning_ms"].get(k).is_some());
    }
    for s in rec["steps"].as_array().unwrap() {
        for k in [
            "t",
            "path_length",
            "landmarks_observed",
            "triplets_estimated",
            "mean_isc",
            "map_accuracy",
        ] {
            assert!(s.get(k).is_some(), "step lacks `{k}`");
        }
    }
    assert_eq!(rec["world"], "field");
    assert_eq!(rec["seed"], 2);
    assert_eq!(rec["final"]["triplets_total"], 220);
    let traj = rec["trajectory"].as_array().unwrap();
    assert_eq!(traj.len() as u64, rec["ticks"].as_u64().unwrap() + 1);
    assert!(
        std::fs::read_to_string(out.join("map.svg"))
            .unwrap()
            .starts_with("<svg")
    );
    assert_eq!(&std::fs::read(out.join("map.png")).unwrap()[1..4], b"PNG");
    let stderr = String::from_utf8_lossy(&res.stderr);
    assert!(
        stderr.contains("mean ISC") && stderr.contains("stopped"),
        "{stderr}"
    );

    // Same seed, same JSON apart from the *_ms fields.
    let out2 = tmp.path().join("run2");
    let res2 = run(
        &[
            "explore",
            "--world",
            "field",
            "--policy",
            "frontier",
            "--seed",
            "2",
            "--max-steps",
            "2",
            "--out",
            out2.to_str().unwrap(),
        ],
        "",
    );
    assert_eq!(res2.status.code(), Some(0));
    let mut a: serde_json::Value = rec;
    let mut b: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out2.join("run.json")).unwrap()).unwrap();
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => {
                m.retain(|k, _| !k.ends_with("_ms"));
                m.values_mut().for_each(strip);
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    strip(&mut a);
    strip(&mut b);
    assert_eq!(a, b);
}

#[test]
fn bench_explore_bad_input_exits_2() {
    let tmp = tempfile::tempdir().unwrap();
    let o = tmp.path().join("b");
    let o = o.to_str().unwrap();
    assert_exit2(
        &["bench", "explore", "--worlds", "arena,nowhere", "--out", o],
        "unknown world",
    );
    assert_exit2(&["bench", "explore", "--seeds", "0", "--out", o], "--seeds");
    assert_exit2(
        &["bench", "explore", "--policies", "nbv,best", "--out", o],
        "--policy",
    );
    assert_exit2(
        &["bench", "explore", "--max-steps", "0", "--out", o],
        "--max-steps",
    );
    let p = tmp.path().join("p.json");
    std::fs::write(&p, r#"{"qualmap": {"max_views": 0}}"#).unwrap();
    assert_exit2(
        &[
            "bench",
            "explore",
            "--params",
            p.to_str().unwrap(),
            "--out",
            o,
        ],
        "max_views",
    );
    std::fs::write(&p, r#"{"nbv": {"min_reachable_fraction": 1.5}}"#).unwrap();
    assert_exit2(
        &[
            "bench",
            "explore",
            "--params",
            p.to_str().unwrap(),
            "--out",
            o,
        ],
        "nbv.min_reachable_fraction",
    );
}

#[test]
fn bench_explore_small_run_writes_table_and_plot() {
    let tmp = tempfile::tempdir().unwrap();
    let o = tmp.path().join("b");
    let res = run(
        &[
            "bench",
            "explore",
            "--worlds",
            "field",
            "--seeds",
            "1",
            "--policies",
            "frontier,random",
            "--max-steps",
            "2",
            "--out",
            o.to_str().unwrap(),
        ],
        "",
    );
    assert_eq!(
        res.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&res.stderr)
    );
    let v = json(&res);
    assert_eq!(v["runs"].as_array().unwrap().len(), 2);
    for r in v["runs"].as_array().unwrap() {
        assert_eq!(r["collisions"], r["audited_collisions"]);
    }
    assert_eq!(
        files_in(&o),
        vec![
            "bench_explore.json",
            "bench_explore.md",
            "bench_explore.svg",
            "bench_reliability.svg"
        ]
    );
}

/// The parameter files a new user mistyped (issue 16's table), an unknown field at each
/// depth and fields the core sets itself: each exits 2 naming the field, and no output
/// directory is created (so no partial output exists). Each returns before any work.
#[test]
fn mistyped_params_exit_2_naming_the_field_and_write_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let o = out.to_str().unwrap();
    let cases = [
        (r#"{"nonsense_field": 1}"#, "nonsense_field"),
        (r#"{"surfaces": {"tolerance": -1}}"#, "surfaces.tolerance"),
        (
            r#"{"pursuit": {"min_lookahead": -1}}"#,
            "pursuit.min_lookahead",
        ),
        (r#"{"prm": {"samples": 0}}"#, "prm.samples"),
        (
            r#"{"pursuit": {"lookahead_time": -1}}"#,
            "pursuit.lookahead_time",
        ),
        (r#"{"qualmap": {"typo_field": 1}}"#, "qualmap.typo_field"),
        (
            r#"{"pursuit": {"lookahead_tim": 0.6}}"#,
            "pursuit.lookahead_tim",
        ),
        (r#"{"sim": {"odom": {"typo": 1}}}"#, "sim.odom.typo"),
        (
            r#"{"nbv": {"gain": {"estimator": {"fast": {"x": 1}}}}}"#,
            "nbv.gain.estimator.fast.x",
        ),
        (
            r#"{"prm": {"connection": {"rule": "k_nearest", "k": 3, "kk": 1}}}"#,
            "prm.connection.kk",
        ),
        (r#"{"sim": {"dt": "fast"}}"#, "sim.dt"),
        (r#"{"nbv": {"prm": {"samples": 100}}}"#, "nbv.prm"),
        (
            r#"{"belief": {"odometry": {"rot_per_m": 0.1}}}"#,
            "belief.odometry",
        ),
    ];
    for (i, (text, field)) in cases.iter().enumerate() {
        let p = tmp.path().join(format!("p{i}.json"));
        std::fs::write(&p, text).unwrap();
        let p = p.to_str().unwrap();
        assert_exit2(&["explore", "--params", p, "--out", o], field);
        assert_exit2(&["bench", "explore", "--params", p, "--out", o], field);
        assert_exit2(&["explore", "--print-params", "--params", p], field);
        assert!(!out.exists(), "{text}: {:?}", files_in(&out));
    }
}

/// `--print-params` prints the full defaults, which read back unchanged as a params file.
#[test]
fn print_params_prints_the_defaults_that_read_back() {
    let printed = run_ok(&["explore", "--print-params"], "");
    let defaults = serde_json::to_value(eval::explore::ExploreParams::default()).unwrap();
    assert_eq!(printed, defaults);
    assert_eq!(
        run_ok(&["bench", "explore", "--print-params"], ""),
        defaults
    );
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("params.json");
    std::fs::write(&p, serde_json::to_string_pretty(&printed).unwrap()).unwrap();
    let again = run_ok(
        &["explore", "--print-params", "--params", p.to_str().unwrap()],
        "",
    );
    assert_eq!(again, defaults);
}

/// Renamed sensor parameters: an old name whose unit was radians is refused as an
/// unknown field (read as degrees it would be wrong), an old name with the same unit is
/// still read under the new one.
#[test]
fn renamed_sensor_params_old_radian_names_exit_2_same_unit_aliases_read() {
    let tmp = tempfile::tempdir().unwrap();
    let refused = [
        (
            r#"{"nbv": {"gain": {"azimuth_sigma": 0.02}}}"#,
            "nbv.gain.azimuth_sigma",
        ),
        (
            r#"{"nbv": {"gain": {"heading_sigma": 0.05}}}"#,
            "nbv.gain.heading_sigma",
        ),
        (
            r#"{"belief": {"sensor": {"bearing_sigma": 0.02}}}"#,
            "belief.sensor.bearing_sigma",
        ),
        (
            r#"{"belief": {"sensor": {"fov": 6.28}}}"#,
            "belief.sensor.fov",
        ),
    ];
    for (i, (text, field)) in refused.iter().enumerate() {
        let p = tmp.path().join(format!("r{i}.json"));
        std::fs::write(&p, text).unwrap();
        assert_exit2(
            &["explore", "--print-params", "--params", p.to_str().unwrap()],
            field,
        );
    }
    let p = tmp.path().join("alias.json");
    std::fs::write(
        &p,
        r#"{"qualmap": {"noise_from_sensor": false, "range_noise_m": 0.03},
            "nbv": {"gain": {"azimuth_noise_deg": 2.0, "heading_noise_deg": 4.0}}}"#,
    )
    .unwrap();
    let v = run_ok(
        &["explore", "--print-params", "--params", p.to_str().unwrap()],
        "",
    );
    assert_eq!(v["qualmap"]["range_noise"], 0.03);
    assert!(v["qualmap"].get("range_noise_m").is_none());
    assert_eq!(v["nbv"]["gain"]["azimuth_noise_deg"], 2.0);
    assert_eq!(v["nbv"]["gain"]["heading_noise_deg"], 4.0);
    assert_eq!(v["belief"]["sensor"]["fov_deg"], 360.0);
}
