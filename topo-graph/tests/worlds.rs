//! Loading the built-in world files of `eval` (read from `eval/worlds/*.json`, the same
//! files `eval` embeds) into an [`ObstacleSet`], for tests and benches of this crate that
//! must not depend on `eval`.
#![allow(dead_code)]

use topo_graph::collision::{ObstacleSet, Point};

/// A world as this crate sees it: obstacles (polygons, landmark circles, bounds), the
/// robot radius and the bounds.
pub struct TestWorld {
    pub name: String,
    pub obstacles: ObstacleSet,
    pub radius: f64,
    pub bounds: [f64; 4],
}

/// Parse the world-file format (`docs/cli.md`; only the geometry).
pub fn parse_world(text: &str) -> TestWorld {
    let v: serde_json::Value = serde_json::from_str(text).expect("world json");
    let f = |x: &serde_json::Value| x.as_f64().expect("number");
    let b: Vec<f64> = v["bounds"].as_array().unwrap().iter().map(f).collect();
    let mut o = ObstacleSet::new();
    o.set_bounds(b[0], b[1], b[2], b[3]).unwrap();
    for ob in v["obstacles"].as_array().unwrap() {
        let pts: Vec<Point> = ob["polygon"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| Point::new(f(&p[0]), f(&p[1])))
            .collect();
        o.add_polygon(&pts).unwrap();
    }
    for l in v["landmarks"].as_array().unwrap() {
        o.add_circle(Point::new(f(&l["x"]), f(&l["y"])), f(&l["radius"]))
            .unwrap();
    }
    let radius = v["robot"]["radius"].as_f64().unwrap_or(0.2);
    TestWorld {
        name: v["name"].as_str().unwrap_or("?").to_string(),
        obstacles: o,
        radius,
        bounds: [b[0], b[1], b[2], b[3]],
    }
}

/// The built-in worlds, read from the `eval` crate's files.
pub fn builtin_worlds() -> Vec<TestWorld> {
    ["arena", "office", "field"]
        .iter()
        .map(|n| {
            let path = format!("{}/../eval/worlds/{n}.json", env!("CARGO_MANIFEST_DIR"));
            parse_world(&std::fs::read_to_string(&path).expect("world file"))
        })
        .collect()
}
