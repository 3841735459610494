//! map_server worlds on the command line: `export map` then `plan --world map.yaml`;
//! every fault exits 2 naming the file and the field.

use std::path::Path;

use crate::common::{run, run_ok};

fn exported(dir: &Path) -> (String, String) {
    let v = run_ok(
        &[
            "export",
            "map",
            "--world",
            "office",
            "--resolution",
            "0.05",
            "--out",
            dir.to_str().unwrap(),
        ],
        "",
    );
    assert_eq!(v["width"], 320);
    (
        v["yaml"].as_str().unwrap().to_string(),
        v["landmarks"].as_str().unwrap().to_string(),
    )
}

#[test]
fn plan_on_an_exported_map() {
    let dir = tempfile::tempdir().unwrap();
    let (yaml, lms) = exported(dir.path());
    let v = run_ok(
        &[
            "plan",
            "--world",
            &yaml,
            "--landmarks",
            &lms,
            "--from",
            "1.0,5.0",
            "--to",
            "14.5,8.5",
        ],
        "",
    );
    assert_eq!(v["world"], "map");
    let world = eval::world::World::builtin("office").unwrap();
    let pts: Vec<nalgebra::Point2<f64>> = v["path"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| nalgebra::Point2::new(p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
        .collect();
    for w in pts.windows(2) {
        assert!(world.segment_clearance(&w[0], &w[1]) >= world.robot.radius - 1e-9);
    }
    // With an explicit start as well.
    run_ok(
        &[
            "plan",
            "--world",
            &yaml,
            "--start",
            "1.0,5.0,0.0",
            "--from",
            "1.0,5.0",
            "--to",
            "3,2",
        ],
        "",
    );
}

fn expect_bad(args: &[&str], what: &[&str]) {
    let out = run(args, "");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    for w in what {
        assert!(err.contains(w), "wanted `{w}` in: {err}");
    }
}

#[test]
fn map_faults_exit_2_naming_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let (yaml, _) = exported(dir.path());
    let text = std::fs::read_to_string(&yaml).unwrap();
    // Start (from --from) in the wall at x 5.2–5.4.
    expect_bad(
        &["plan", "--world", &yaml, "--from", "5.3,2.0", "--to", "1,5"],
        &["map.yaml: start (5.3, 2) is in an occupied cell (image pixel"],
    );
    // Bad resolution.
    let bad = dir.path().join("bad.yaml");
    std::fs::write(&bad, text.replace("resolution: 0.05", "resolution: -0.05")).unwrap();
    expect_bad(
        &[
            "plan",
            "--world",
            bad.to_str().unwrap(),
            "--from",
            "1,5",
            "--to",
            "2,5",
        ],
        &["bad.yaml: resolution: must be a positive number"],
    );
    // Missing image.
    let missing = dir.path().join("missing.yaml");
    std::fs::write(&missing, text.replace("map.pgm", "gone.pgm")).unwrap();
    expect_bad(
        &[
            "plan",
            "--world",
            missing.to_str().unwrap(),
            "--from",
            "1,5",
            "--to",
            "2,5",
        ],
        &["gone.pgm: image not found", "missing.yaml"],
    );
    // Unreadable PGM.
    std::fs::write(dir.path().join("broken.pgm"), b"P5\n320 200\n255\n\x00\x01").unwrap();
    let broken = dir.path().join("broken.yaml");
    std::fs::write(&broken, text.replace("map.pgm", "broken.pgm")).unwrap();
    expect_bad(
        &[
            "plan",
            "--world",
            broken.to_str().unwrap(),
            "--from",
            "1,5",
            "--to",
            "2,5",
        ],
        &["broken.pgm: unreadable image"],
    );
    // Nonzero yaw.
    let yaw = dir.path().join("yaw.yaml");
    std::fs::write(&yaw, text.replace(", 0.0]", ", 0.3]")).unwrap();
    expect_bad(
        &[
            "plan",
            "--world",
            yaw.to_str().unwrap(),
            "--from",
            "1,5",
            "--to",
            "2,5",
        ],
        &["yaw.yaml: origin[2]: a nonzero yaw"],
    );
    // Bad --start text, bad landmark file.
    expect_bad(
        &[
            "plan", "--world", &yaml, "--start", "1,2", "--from", "1,5", "--to", "2,5",
        ],
        &["--start", "X,Y,THETA"],
    );
    let lm = dir.path().join("l.json");
    std::fs::write(&lm, "[{\"id\": 1}]").unwrap();
    expect_bad(
        &[
            "plan",
            "--world",
            &yaml,
            "--landmarks",
            lm.to_str().unwrap(),
            "--from",
            "1,5",
            "--to",
            "2,5",
        ],
        &["l.json: expected a JSON list"],
    );
}

#[test]
fn landmarks_and_start_override_a_json_world() {
    let dir = tempfile::tempdir().unwrap();
    let lm = dir.path().join("l.json");
    std::fs::write(
        &lm,
        "[{\"id\": 1, \"x\": 7.0, \"y\": 4.0, \"radius\": 0.1}]",
    )
    .unwrap();
    run_ok(
        &[
            "plan",
            "--world",
            "arena",
            "--landmarks",
            lm.to_str().unwrap(),
            "--from",
            "1,1",
            "--to",
            "12,6",
        ],
        "",
    );
    expect_bad(
        &[
            "plan", "--world", "arena", "--start", "-5,1,0", "--from", "1,1", "--to", "12,6",
        ],
        &["--start", "not inside the bounds"],
    );
}

/// The map `explore` writes (`DIR/map.yaml` + `DIR/map.pgm`, the robot's own map) loads
/// back as `--world`, and a plan on it from the start along the scanned corridor
/// succeeds.
#[test]
fn the_map_explore_writes_reloads_and_plans() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = out.to_str().unwrap();
    run_ok(
        &[
            "explore",
            "--world",
            "office",
            "--seed",
            "1",
            "--max-steps",
            "6",
            "--out",
            o,
        ],
        "",
    );
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    let traj = rec["trajectory"].as_array().unwrap();
    let at = |p: &serde_json::Value| format!("{},{}", p[0], p[1]);
    // From the start to a corridor point the run scanned (7.7, 4.5). The robot's map is
    // conservative: its free cells are the 0.2 m coverage cells the scanner swept, so a
    // door narrows by up to 0.2 m on each side and a plan through one can fail.
    let (from, to) = (at(&traj[0]), "7.7,4.5".to_string());
    let yaml = out.join("map.yaml");
    let v = run_ok(
        &[
            "plan",
            "--world",
            yaml.to_str().unwrap(),
            "--from",
            &from,
            "--to",
            &to,
        ],
        "",
    );
    assert!(v["path"].as_array().unwrap().len() >= 2, "{v}");
    // And it is a world for `explore` too.
    let start = format!("{from},0");
    run_ok(
        &[
            "explore",
            "--world",
            yaml.to_str().unwrap(),
            "--start",
            &start,
            "--max-steps",
            "2",
            "--out",
            dir.path().join("again").to_str().unwrap(),
        ],
        "",
    );
}
