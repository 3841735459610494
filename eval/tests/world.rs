//! World loading and validation: every fault is named.

use eval::error::EvalError;
use eval::world::World;

fn base() -> serde_json::Value {
    serde_json::json!({
        "name": "t",
        "bounds": [0.0, 0.0, 10.0, 10.0],
        "landmarks": [{"id": 1, "x": 5.0, "y": 5.0, "radius": 0.1},
                      {"id": 2, "x": 7.0, "y": 5.0, "radius": 0.1}],
        "obstacles": [{"polygon": [[2.0, 2.0], [3.0, 2.0], [3.0, 3.0]]}],
        "start": {"x": 1.0, "y": 1.0, "theta": 0.0}
    })
}

fn err_of(v: serde_json::Value) -> String {
    match World::from_json(&v.to_string()) {
        Ok(_) => panic!("accepted an invalid world: {v}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn minimal_world_gets_defaults() {
    let w = World::from_json(&base().to_string()).unwrap();
    assert_eq!(w.robot.radius, 0.2);
    assert_eq!(w.robot.max_speed, 0.5);
    assert_eq!(w.robot.max_yaw_rate, 1.5);
    assert_eq!(w.sensor.fov_deg, 360.0);
    assert_eq!(w.sensor.max_range, 6.0);
    assert_eq!(w.sensor.azimuth_noise_deg, 1.0);
    assert_eq!(w.sensor.range_noise, 0.02);
}

#[test]
fn polygon_with_two_vertices() {
    let mut v = base();
    v["obstacles"] = serde_json::json!([
        {"polygon": [[2.0, 2.0], [3.0, 2.0], [3.0, 3.0]]},
        {"polygon": [[4.0, 4.0], [4.5, 4.0], [4.5, 4.5]]},
        {"polygon": [[6.0, 6.0], [7.0, 6.0]]}
    ]);
    let e = err_of(v);
    assert!(
        e.contains("obstacles[2].polygon") && e.contains("fewer than 3"),
        "{e}"
    );
}

#[test]
fn self_intersecting_polygon() {
    let mut v = base();
    v["obstacles"][0]["polygon"] =
        serde_json::json!([[2.0, 2.0], [3.0, 3.0], [3.0, 2.0], [2.0, 3.0]]);
    let e = err_of(v);
    assert!(
        e.contains("obstacles[0].polygon") && e.contains("self-intersecting"),
        "{e}"
    );
}

#[test]
fn non_finite_numbers() {
    // JSON cannot carry NaN; an out-of-range literal is rejected by the parser, and a
    // programmatically built world with NaN is rejected by `validate`.
    let text = base().to_string().replace("\"x\":5.0", "\"x\":1e999");
    assert!(World::from_json(&text).is_err());
    let mut w = World::from_json(&base().to_string()).unwrap();
    w.landmarks[1].y = f64::NAN;
    let e = w.validate().unwrap_err().to_string();
    assert!(e.contains("landmarks[1].y") && e.contains("finite"), "{e}");
    let mut w = World::from_json(&base().to_string()).unwrap();
    w.obstacles[0].polygon[1][0] = f64::INFINITY;
    let e = w.validate().unwrap_err().to_string();
    assert!(e.contains("obstacles[0].polygon[1][0]"), "{e}");
}

#[test]
fn non_positive_radius() {
    let mut v = base();
    v["landmarks"][1]["radius"] = serde_json::json!(0.0);
    let e = err_of(v);
    assert!(
        e.contains("landmarks[1].radius") && e.contains("positive"),
        "{e}"
    );
    let mut v = base();
    v["robot"] = serde_json::json!({"radius": -0.1});
    let e = err_of(v);
    assert!(e.contains("robot.radius"), "{e}");
}

#[test]
fn duplicate_ids() {
    let mut v = base();
    v["landmarks"][1]["id"] = serde_json::json!(1);
    let e = err_of(v);
    assert!(
        e.contains("landmarks[1].id") && e.contains("duplicate"),
        "{e}"
    );
}

#[test]
fn start_inside_obstacle_landmark_or_outside() {
    let mut v = base();
    v["start"] = serde_json::json!({"x": 2.8, "y": 2.3, "theta": 0.0});
    let e = err_of(v);
    assert!(e.contains("start") && e.contains("obstacles[0]"), "{e}");
    let mut v = base();
    v["start"] = serde_json::json!({"x": 5.2, "y": 5.0, "theta": 0.0});
    let e = err_of(v);
    assert!(e.contains("start") && e.contains("landmarks[0]"), "{e}");
    let mut v = base();
    v["start"] = serde_json::json!({"x": 0.1, "y": 5.0, "theta": 0.0});
    let e = err_of(v);
    assert!(e.contains("start") && e.contains("bounds"), "{e}");
}

#[test]
fn inverted_bounds() {
    let mut v = base();
    v["bounds"] = serde_json::json!([10.0, 0.0, 0.0, 10.0]);
    let e = err_of(v);
    assert!(e.contains("bounds") && e.contains("inverted"), "{e}");
}

#[test]
fn malformed_json_and_missing_fields() {
    assert!(matches!(World::from_json("{"), Err(EvalError::Parse(_))));
    let mut v = base();
    v.as_object_mut().unwrap().remove("start");
    let e = err_of(v);
    assert!(e.contains("start"), "{e}");
    let mut v = base();
    v["bounds"] = serde_json::json!([0.0, 0.0, 10.0]);
    assert!(World::from_json(&v.to_string()).is_err());
}

#[test]
fn sensor_limits() {
    let mut v = base();
    v["sensor"] = serde_json::json!({"fov_deg": 400.0});
    assert!(err_of(v).contains("sensor.fov_deg"));
    let mut v = base();
    v["sensor"] = serde_json::json!({"range_noise": -1.0});
    assert!(err_of(v).contains("sensor.range_noise"));
}

#[test]
fn load_builtin_file_and_unknown() {
    for n in World::builtin_names() {
        let w = World::load(n).unwrap();
        assert_eq!(&w.name, n);
        assert!(w.landmarks.len() >= 10);
    }
    match World::load("no-such-world") {
        Err(EvalError::UnknownWorld { name, known }) => {
            assert_eq!(name, "no-such-world");
            assert!(known.contains("arena"));
        }
        other => panic!("{other:?}"),
    }
    let dir = std::env::temp_dir().join(format!("eval-world-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("w.json");
    std::fs::write(&f, base().to_string()).unwrap();
    assert_eq!(World::load(f.to_str().unwrap()).unwrap().name, "t");
    std::fs::write(&f, "{not json").unwrap();
    let e = World::load(f.to_str().unwrap()).unwrap_err().to_string();
    assert!(e.contains("w.json"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn builtin_worlds_have_free_space_around_the_landmarks() {
    // Every landmark of every built-in world can be approached: some point at
    // 0.6 m from it keeps the robot disc clear.
    for n in World::builtin_names() {
        let w = World::builtin(n).unwrap();
        for l in &w.landmarks {
            let ok = (0..36).any(|k| {
                let a = k as f64 * std::f64::consts::PI / 18.0;
                let p = nalgebra::Point2::new(l.x + 0.6 * a.cos(), l.y + 0.6 * a.sin());
                w.clearance(&p) > w.robot.radius
            });
            assert!(ok, "{n}: landmark {} is walled in", l.id);
        }
    }
}
