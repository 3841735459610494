//! CLI tests of the planner's bench subcommands (`bench pursuit`, `bench focused`, `bench nbv`).

use crate::common::{json, run};

#[test]
fn bench_pursuit_meets_tracking_targets() {
    let out = run(&["bench", "pursuit", "--seed", "1"], "");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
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
