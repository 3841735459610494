//! World files: the JSON world format (`docs/cli.md`), its validation, and the built-in
//! worlds embedded in the binary.
//!
//! A world is a rectangle of walls (`bounds`), polygonal obstacles, cylindrical
//! landmarks (which block both motion and sight), the robot's start pose and optional
//! robot and sensor specifications. [`World::from_json`] parses and validates;
//! every validation error names the faulty field, e.g.
//! `obstacles[2].polygon: fewer than 3 vertices`.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use topo_graph::collision::ObstacleSet;

use crate::error::{EvalError, WorldError};
use crate::geom;

/// A cylindrical landmark: centre and radius in metres, and a unique id.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Landmark {
    /// Unique id (triplets are written with these).
    pub id: u32,
    /// Centre x (m).
    pub x: f64,
    /// Centre y (m).
    pub y: f64,
    /// Cylinder radius (m), positive.
    pub radius: f64,
}

impl Landmark {
    /// The centre as a point.
    pub fn position(&self) -> Point2<f64> {
        Point2::new(self.x, self.y)
    }
}

/// A simple polygonal obstacle (either orientation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    /// Vertices `[x, y]` in order; the closing edge is implicit.
    pub polygon: Vec<[f64; 2]>,
}

impl Obstacle {
    /// The vertices as points.
    pub fn points(&self) -> Vec<Point2<f64>> {
        self.polygon
            .iter()
            .map(|v| Point2::new(v[0], v[1]))
            .collect()
    }
}

/// A planar pose: position (m) and heading (rad, counter-clockwise from +x).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Heading (rad).
    pub theta: f64,
}

/// The robot: a disc with speed and yaw-rate limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RobotSpec {
    /// Disc radius (m).
    pub radius: f64,
    /// Maximum forward speed (m/s).
    pub max_speed: f64,
    /// Maximum yaw rate (rad/s).
    pub max_yaw_rate: f64,
}

impl Default for RobotSpec {
    fn default() -> Self {
        RobotSpec {
            radius: 0.2,
            max_speed: 0.5,
            max_yaw_rate: 1.5,
        }
    }
}

/// The bearing camera and range sensor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SensorSpec {
    /// Field of view in degrees, centred on the heading, in (0, 360].
    pub fov_deg: f64,
    /// Maximum range of camera and scanner (m).
    pub max_range: f64,
    /// Standard deviation of the azimuth noise (degrees).
    pub azimuth_noise_deg: f64,
    /// Standard deviation of the range noise (m).
    pub range_noise: f64,
}

impl Default for SensorSpec {
    fn default() -> Self {
        SensorSpec {
            fov_deg: 360.0,
            max_range: 6.0,
            azimuth_noise_deg: 1.0,
            range_noise: 0.02,
        }
    }
}

/// A world: see the module documentation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct World {
    /// Name shown in reports.
    pub name: String,
    /// Outer walls `[xmin, ymin, xmax, ymax]`.
    pub bounds: [f64; 4],
    /// Cylindrical landmarks.
    #[serde(default)]
    pub landmarks: Vec<Landmark>,
    /// Polygonal obstacles.
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    /// Start pose of the robot.
    pub start: Pose,
    /// Robot specification (defaults when absent).
    #[serde(default)]
    pub robot: RobotSpec,
    /// Sensor specification (defaults when absent).
    #[serde(default)]
    pub sensor: SensorSpec,
}

const BUILTIN_NAMES: &[&str] = &["arena", "office", "field"];
const ARENA_JSON: &str = include_str!("../worlds/arena.json");
const OFFICE_JSON: &str = include_str!("../worlds/office.json");
const FIELD_JSON: &str = include_str!("../worlds/field.json");

/// The name of the default built-in world.
pub const DEFAULT_WORLD: &str = "arena";

fn finite(field: &str, v: f64) -> Result<(), WorldError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(EvalError::world(field, "not a finite number"))
    }
}

fn positive(field: &str, v: f64) -> Result<(), WorldError> {
    finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(EvalError::world(
            field,
            format!("must be positive, got {v}"),
        ))
    }
}

impl World {
    /// Parse a world from JSON text and validate it. `O(P²)` for the polygon
    /// self-intersection checks (P vertices per polygon) plus `O(L log L)` for the
    /// landmark ids.
    pub fn from_json(text: &str) -> Result<World, WorldError> {
        let world: World =
            serde_json::from_str(text).map_err(|e| EvalError::Parse(e.to_string()))?;
        world.validate()?;
        Ok(world)
    }

    /// Load a built-in world by name, or else a world file by path (generated worlds
    /// `gen:KIND:SEED[:SIZE]` are loaded by `worldgen::load`, which falls back to this).
    pub fn load(path_or_builtin_name: &str) -> Result<World, WorldError> {
        if let Some(w) = World::builtin(path_or_builtin_name) {
            return Ok(w);
        }
        let path = std::path::Path::new(path_or_builtin_name);
        if !path.exists() {
            return Err(EvalError::UnknownWorld {
                name: path_or_builtin_name.to_string(),
                known: BUILTIN_NAMES.join(", "),
            });
        }
        let text = std::fs::read_to_string(path).map_err(|e| EvalError::Io {
            path: path_or_builtin_name.to_string(),
            msg: e.to_string(),
        })?;
        World::from_json(&text).map_err(|e| match e {
            EvalError::Parse(m) => EvalError::Parse(format!("{path_or_builtin_name}: {m}")),
            other => other,
        })
    }

    /// A built-in world by name (`arena`, `office`, `field`), `None` for other names.
    pub fn builtin(name: &str) -> Option<World> {
        let text = match name {
            "arena" => ARENA_JSON,
            "office" => OFFICE_JSON,
            "field" => FIELD_JSON,
            _ => return None,
        };
        // The embedded files are validated by the test suite; a failure here is a
        // packaging fault, reported as "not available" rather than a panic.
        World::from_json(text).ok()
    }

    /// Names of the built-in worlds.
    pub fn builtin_names() -> &'static [&'static str] {
        BUILTIN_NAMES
    }

    /// The default world ([`DEFAULT_WORLD`]).
    pub fn default_world() -> World {
        // Embedded and tested; fall back to a minimal valid world only if the
        // embedded file were ever broken.
        World::builtin(DEFAULT_WORLD).unwrap_or_else(|| World {
            name: "empty".into(),
            bounds: [0.0, 0.0, 10.0, 10.0],
            landmarks: Vec::new(),
            obstacles: Vec::new(),
            start: Pose {
                x: 5.0,
                y: 5.0,
                theta: 0.0,
            },
            robot: RobotSpec::default(),
            sensor: SensorSpec::default(),
        })
    }

    /// Landmark by id. `O(L)`.
    pub fn landmark(&self, id: u32) -> Option<&Landmark> {
        self.landmarks.iter().find(|l| l.id == id)
    }

    /// Sorted landmark ids. `O(L log L)`.
    pub fn landmark_ids(&self) -> Vec<u32> {
        let mut ids: Vec<u32> = self.landmarks.iter().map(|l| l.id).collect();
        ids.sort_unstable();
        ids
    }

    /// Check every rule of the world format; the error names the first faulty field.
    /// Rules: bounds finite and not inverted; polygons with ≥ 3 finite vertices,
    /// non-zero area and no self-intersection; landmarks with finite centres inside
    /// the bounds, positive radii and unique ids; robot and sensor parameters
    /// positive (noises non-negative, field of view in (0, 360]); the robot disc at
    /// the start inside the bounds and clear of every obstacle and landmark.
    /// `O(Σ P² + L log L)`.
    pub fn validate(&self) -> Result<(), WorldError> {
        let b = self.bounds;
        for (i, v) in b.iter().enumerate() {
            finite(&format!("bounds[{i}]"), *v)?;
        }
        if b[0] >= b[2] {
            return Err(EvalError::world(
                "bounds",
                format!("inverted: xmin {} >= xmax {}", b[0], b[2]),
            ));
        }
        if b[1] >= b[3] {
            return Err(EvalError::world(
                "bounds",
                format!("inverted: ymin {} >= ymax {}", b[1], b[3]),
            ));
        }
        for (k, o) in self.obstacles.iter().enumerate() {
            let f = format!("obstacles[{k}].polygon");
            if o.polygon.len() < 3 {
                return Err(EvalError::world(
                    f,
                    format!("fewer than 3 vertices ({})", o.polygon.len()),
                ));
            }
            for (i, v) in o.polygon.iter().enumerate() {
                finite(&format!("{f}[{i}][0]"), v[0])?;
                finite(&format!("{f}[{i}][1]"), v[1])?;
            }
            let pts = o.points();
            for i in 0..pts.len() {
                if pts[i] == pts[(i + 1) % pts.len()] {
                    return Err(EvalError::world(
                        f,
                        format!("vertices {i} and {} coincide", (i + 1) % pts.len()),
                    ));
                }
            }
            if let Some((i, j)) = geom::self_intersection(&pts) {
                return Err(EvalError::world(
                    f,
                    format!("self-intersecting (edges {i} and {j} meet)"),
                ));
            }
            if geom::polygon_area2(&pts).abs() < 1e-12 {
                return Err(EvalError::world(f, "zero area"));
            }
        }
        let mut ids: Vec<(u32, usize)> = Vec::with_capacity(self.landmarks.len());
        for (k, l) in self.landmarks.iter().enumerate() {
            finite(&format!("landmarks[{k}].x"), l.x)?;
            finite(&format!("landmarks[{k}].y"), l.y)?;
            positive(&format!("landmarks[{k}].radius"), l.radius)?;
            if l.x <= b[0] || l.x >= b[2] || l.y <= b[1] || l.y >= b[3] {
                return Err(EvalError::world(
                    format!("landmarks[{k}]"),
                    format!("centre ({}, {}) outside the bounds", l.x, l.y),
                ));
            }
            ids.push((l.id, k));
        }
        ids.sort_unstable();
        for w in ids.windows(2) {
            if w[0].0 == w[1].0 {
                return Err(EvalError::world(
                    format!("landmarks[{}].id", w[1].1.max(w[0].1)),
                    format!("duplicate landmark id {}", w[0].0),
                ));
            }
        }
        let r = &self.robot;
        positive("robot.radius", r.radius)?;
        positive("robot.max_speed", r.max_speed)?;
        positive("robot.max_yaw_rate", r.max_yaw_rate)?;
        let s = &self.sensor;
        positive("sensor.fov_deg", s.fov_deg)?;
        if s.fov_deg > 360.0 {
            return Err(EvalError::world(
                "sensor.fov_deg",
                format!("must be at most 360, got {}", s.fov_deg),
            ));
        }
        positive("sensor.max_range", s.max_range)?;
        for (f, v) in [
            ("sensor.azimuth_noise_deg", s.azimuth_noise_deg),
            ("sensor.range_noise", s.range_noise),
        ] {
            finite(f, v)?;
            if v < 0.0 {
                return Err(EvalError::world(
                    f,
                    format!("must be non-negative, got {v}"),
                ));
            }
        }
        let st = &self.start;
        finite("start.x", st.x)?;
        finite("start.y", st.y)?;
        finite("start.theta", st.theta)?;
        let rr = r.radius;
        if st.x - rr < b[0] || st.x + rr > b[2] || st.y - rr < b[1] || st.y + rr > b[3] {
            return Err(EvalError::world(
                "start",
                format!(
                    "robot disc (radius {rr}) at ({}, {}) is not inside the bounds",
                    st.x, st.y
                ),
            ));
        }
        let p = Point2::new(st.x, st.y);
        for (k, o) in self.obstacles.iter().enumerate() {
            if geom::point_polygon_distance(&p, &o.points()) < rr {
                return Err(EvalError::world(
                    "start",
                    format!(
                        "robot disc (radius {rr}) at ({}, {}) overlaps obstacles[{k}]",
                        st.x, st.y
                    ),
                ));
            }
        }
        for (k, l) in self.landmarks.iter().enumerate() {
            if (p - l.position()).norm() < rr + l.radius {
                return Err(EvalError::world(
                    "start",
                    format!(
                        "robot disc (radius {rr}) at ({}, {}) overlaps landmarks[{k}] (id {})",
                        st.x, st.y, l.id
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The world's geometry as a [`topo_graph::collision::ObstacleSet`]: the bounds as
    /// walls, every obstacle polygon (shape ids `0..obstacles.len()` in file order) and,
    /// when `include_landmarks`, every landmark cylinder (shape id
    /// `obstacles.len() + k` for `landmarks[k]`). The robot radius is *not* added:
    /// query with it. `O(n log n)` in the number of primitives.
    pub fn obstacle_set(&self, include_landmarks: bool) -> Result<ObstacleSet, WorldError> {
        let up = EvalError::Topo;
        let mut set = ObstacleSet::new();
        let b = self.bounds;
        set.set_bounds(b[0], b[1], b[2], b[3]).map_err(up)?;
        for o in &self.obstacles {
            set.add_polygon(&o.points()).map_err(up)?;
        }
        if include_landmarks {
            for l in &self.landmarks {
                set.add_circle(l.position(), l.radius).map_err(up)?;
            }
        }
        Ok(set)
    }

    /// Distance from the robot disc's centre at `p` to the nearest obstacle, landmark
    /// cylinder or wall, minus nothing (a disc of radius `r` there is free exactly when
    /// this exceeds `r`). `O(Σ P + L)`.
    pub fn clearance(&self, p: &Point2<f64>) -> f64 {
        let b = self.bounds;
        let mut d = (p.x - b[0]).min(b[2] - p.x).min(p.y - b[1]).min(b[3] - p.y);
        for o in &self.obstacles {
            d = d.min(geom::point_polygon_distance(p, &o.points()));
        }
        for l in &self.landmarks {
            d = d.min((p - l.position()).norm() - l.radius);
        }
        d
    }

    /// Distance from the segment `ab` (the path of a disc centre) to the nearest
    /// obstacle, landmark cylinder or wall: a disc of radius `r` swept along `ab` is
    /// collision-free exactly when this exceeds `r`. `O(Σ P + L)`.
    pub fn segment_clearance(&self, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
        let bd = self.bounds;
        let mut d = [a, b]
            .iter()
            .map(|p| {
                (p.x - bd[0])
                    .min(bd[2] - p.x)
                    .min(p.y - bd[1])
                    .min(bd[3] - p.y)
            })
            .fold(f64::INFINITY, f64::min);
        for o in &self.obstacles {
            d = d.min(geom::segment_polygon_distance(a, b, &o.points()));
        }
        for l in &self.landmarks {
            d = d.min(geom::point_segment_distance(&l.position(), a, b) - l.radius);
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_parse_and_validate() {
        for name in World::builtin_names() {
            let text = match *name {
                "arena" => ARENA_JSON,
                "office" => OFFICE_JSON,
                _ => FIELD_JSON,
            };
            let w = World::from_json(text).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(&w.name, name);
        }
        assert_eq!(World::default_world().name, DEFAULT_WORLD);
    }
}
