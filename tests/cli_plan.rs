//! `qexplore plan`: paths on the built-in worlds are exact-collision-free and join the
//! endpoints; malformed input exits 2; no path exits 3.

use std::io::Write;

use crate::common::{json, run};
use topo_graph::collision::{DiscChecker, Point, ValidityChecker};

fn path_of(v: &serde_json::Value) -> Vec<Point> {
    v["path"]
        .as_array()
        .expect("path array")
        .iter()
        .map(|p| Point::new(p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
        .collect()
}

#[test]
fn plan_on_builtin_office_is_exactly_collision_free() {
    let out = run(
        &[
            "plan", "--world", "office", "--from", "1.0,5.0", "--to", "14.5,8.5",
        ],
        "",
    );
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json(&out);
    let pts = path_of(&v);
    assert_eq!(pts[0], Point::new(1.0, 5.0));
    assert_eq!(*pts.last().unwrap(), Point::new(14.5, 8.5));
    let world = eval::world::World::builtin("office").unwrap();
    let obstacles = world.obstacle_set(true).unwrap();
    let c = DiscChecker::new(&obstacles, world.robot.radius).unwrap();
    for w in pts.windows(2) {
        assert!(
            c.motion_valid(w[0], w[1]),
            "segment {} -> {} collides",
            w[0],
            w[1]
        );
        // and eval's independent geometry agrees
        assert!(world.segment_clearance(&w[0], &w[1]) >= world.robot.radius - 1e-9);
    }
    let len: f64 = pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    assert!((len - v["length"].as_f64().unwrap()).abs() < 1e-9);
    assert!(v["elapsed_ms"].as_f64().unwrap() >= 0.0);
}

#[test]
fn same_seed_same_output() {
    let args = [
        "plan", "--world", "field", "--from", "1,1", "--to", "12,9", "--seed", "3",
    ];
    let mut a = json(&run(&args, ""));
    let mut b = json(&run(&args, ""));
    a["elapsed_ms"] = serde_json::Value::Null;
    b["elapsed_ms"] = serde_json::Value::Null;
    assert_eq!(a, b);
}

fn temp_world(text: &str) -> tempfile::NamedTempFile {
    let mut f = tempfile::NamedTempFile::new().unwrap();
    f.write_all(text.as_bytes()).unwrap();
    f
}

#[test]
fn sealed_room_exits_3() {
    let w = temp_world(
        r#"{"name": "sealed", "bounds": [0, 0, 10, 10], "landmarks": [],
            "obstacles": [
              {"polygon": [[3, 3], [7, 3], [7, 3.2], [3, 3.2]]},
              {"polygon": [[3, 6.8], [7, 6.8], [7, 7], [3, 7]]},
              {"polygon": [[3, 3.2], [3.2, 3.2], [3.2, 6.8], [3, 6.8]]},
              {"polygon": [[6.8, 3.2], [7, 3.2], [7, 6.8], [6.8, 6.8]]}],
            "start": {"x": 5, "y": 5, "theta": 0}}"#,
    );
    let out = run(
        &[
            "plan",
            "--world",
            w.path().to_str().unwrap(),
            "--from",
            "5,5",
            "--to",
            "1,1",
        ],
        "",
    );
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("no"));
    assert!(out.stdout.is_empty());
}

#[test]
fn start_inside_obstacle_exits_2_with_message() {
    // office wall segment [5.2, 5.4] x [0, 3.8]
    let out = run(
        &[
            "plan", "--world", "office", "--from", "5.3,2", "--to", "1,5",
        ],
        "",
    );
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--from") && err.contains("collision"), "{err}");
    let out = run(
        &["plan", "--world", "office", "--from", "1,5", "--to", "-3,5"],
        "",
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--to"));
}

#[test]
fn malformed_input_exits_2() {
    for args in [
        vec!["plan", "--world", "office", "--from", "1", "--to", "2,2"],
        vec!["plan", "--world", "office", "--from", "1,x", "--to", "2,2"],
        vec![
            "plan", "--world", "office", "--from", "1,NaN", "--to", "2,2",
        ],
        vec![
            "plan",
            "--world",
            "/no/such/world.json",
            "--from",
            "1,1",
            "--to",
            "2,2",
        ],
        vec![
            "plan",
            "--world",
            "office",
            "--from",
            "1,5",
            "--to",
            "2,5",
            "--samples",
            "0",
        ],
    ] {
        let out = run(&args, "");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(!out.stderr.is_empty());
    }
    let bad = temp_world(
        r#"{"name": "x", "bounds": [0, 0, 10, 10],
        "obstacles": [{"polygon": [[1, 1], [2, 2]]}], "start": {"x": 5, "y": 5, "theta": 0}}"#,
    );
    let out = run(
        &[
            "plan",
            "--world",
            bad.path().to_str().unwrap(),
            "--from",
            "5,5",
            "--to",
            "6,6",
        ],
        "",
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("obstacles[0]"));
}
