//! CLI tests of the planner's bench subcommands (`bench pursuit`, `bench focused`, `bench nbv`).

use crate::common::{json, run};

#[test]
fn bench_pursuit_meets_tracking_targets() {
    let out = run(&["bench", "pursuit", "--seed", "1"], "");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json(&out);
    let paths = v["paths"].as_array().expect("paths");
    let names: Vec<&str> = paths.iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["straight", "l_turn", "s_curve", "hairpin"]);
    for p in paths {
        assert_eq!(p["goal_oscillations"], 0, "{p}");
        assert!(p["time_to_goal"].as_f64().is_some(), "{p}");
        if p["name"] != "hairpin" {
            assert!(p["rms_cross_track"].as_f64().unwrap() <= 0.05, "{p}");
        }
    }
    let again = run(&["bench", "pursuit", "--seed", "1"], "");
    assert_eq!(out.stdout, again.stdout, "same seed, same output");
}

#[test]
fn bench_pursuit_rejects_bad_dt() {
    let out = run(&["bench", "pursuit", "--dt", "0"], "");
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn bench_focused_bound_dominates() {
    let args = [
        "bench",
        "focused",
        "--instances",
        "14",
        "--mc-samples",
        "200",
        "--mc-scenarios",
        "4",
    ];
    let out = run(&args, "");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json(&out);
    let inst = v["instances"].as_array().expect("instances");
    assert!(inst.len() >= 14);
    for i in inst {
        let g = i["greedy"].as_f64().unwrap();
        let b = i["bound"].as_f64().unwrap();
        assert!(g <= b + 1e-9, "{i}");
        if let Some(bf) = i["brute"].as_f64() {
            assert!(bf <= b + 1e-9 && g <= bf + 1e-9, "{i}");
        }
    }
    let f = v["greedy_optimal_fraction"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&f));
    assert!(v["calibration"]["half_plane"].as_array().unwrap().len() == 7);
    let again = run(&args, "");
    let strip = |o: &std::process::Output| {
        let mut v = json(o);
        v["relaxation_50_ms"] = serde_json::Value::Null;
        v["greedy_50_ms"] = serde_json::Value::Null;
        v["relaxation_50_dense_ms"] = serde_json::Value::Null;
        v
    };
    assert_eq!(strip(&out), strip(&again));
}

#[test]
fn bench_focused_rejects_zero_instances() {
    let out = run(&["bench", "focused", "--instances", "0"], "");
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn bench_nbv_on_a_world_reports_a_row() {
    let args = [
        "bench",
        "nbv",
        "--world",
        "office",
        "--repeats",
        "1",
        "--seed",
        "3",
    ];
    let out = run(&args, "");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json(&out);
    let rows = v["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), 1);
    let r = &rows[0];
    assert!(r["landmarks"].as_u64().unwrap() > 0);
    assert!(r["candidates"].as_u64().unwrap() > 0);
    assert!(r["ms_per_decision"].as_f64().unwrap() >= 0.0);
    let again = json(&run(&args, ""));
    assert_eq!(
        r["goal"], again["rows"][0]["goal"],
        "same seed, same decision"
    );
}

#[test]
fn bench_nbv_rejects_missing_world() {
    let out = run(&["bench", "nbv", "--world", "/no/such/world.json"], "");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--world"));
}

#[test]
fn bench_nbv_rejects_bad_params_naming_the_field() {
    let dir = std::env::temp_dir().join(format!("qx-bench-nbv-params-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("bad.json");
    std::fs::write(&p, r#"{"gain": {"alpha": -1.0}}"#).unwrap();
    let out = run(&["bench", "nbv", "--params", p.to_str().unwrap()], "");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("gain.alpha"), "{err}");
    assert!(out.stdout.is_empty());
    std::fs::remove_dir_all(&dir).ok();
}
