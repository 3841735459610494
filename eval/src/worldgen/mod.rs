//! Seeded world generator: six kinds of layout, modelled on Explore-Bench's scenario
//! types, written in the world-file format ([`World`]).
//!
//! Every world is a rectangle whose longer side is `size` metres (8 to 60; a default
//! per kind, see [`WorldKind::default_size`]); its obstacles are simple polygons (walls
//! are thin rectangles of `wall_thickness`), its landmarks cylinders. Every random draw
//! comes from one `ChaCha8Rng` seeded with the seed, so the same parameters give the same
//! world, byte for byte. The long side lies along x or y at random.
//!
//! **Kinds.** In all of them, every passage between two obstacles, or an obstacle and
//! the outer wall, that the layout relies on is at least `min_passage` wide (default
//! 1.2 m, three robot diameters; checked to be at least that):
//! - `maze`: a grid of square-ish cells of pitch `p` drawn in `[p0, p0 + 0.8]` with
//!   `p0 = max(1.8, min_passage + wall + 0.3)` (1.8–2.6 m with thin walls); a perfect
//!   maze carved by a randomised depth-first search, then about 10 % of the remaining
//!   inner walls removed, so there are loops. Walls are merged runs of rectangles
//!   centred on the grid lines and extended by half a thickness at their ends, so every
//!   opening is `p − wall` wide; about one world in three uses thick (0.3–0.5 m) walls
//!   instead of `wall_thickness`.
//! - `rooms`: a grid of rooms of 4–6 m (grid lines jittered by ±12 %), joined by doors on
//!   a random spanning tree of the room adjacency graph (Kruskal on a shuffled edge list)
//!   plus a door on 30 % of the other shared walls; doors are `min_passage` to
//!   `min_passage + 0.5` m wide, in the middle 60 % of their wall and at least 0.3 m
//!   from a corner. Up to two pieces of furniture (rotated boxes or small regular
//!   polygons) per room, each at least `min_passage` from everything.
//! - `loop`: a ring corridor around a solid block, each side 1.6–2.8 m wide (at least
//!   `min_passage + 0.3`); half the time a cross corridor splits the block in two (a
//!   figure eight). Each block side may carry a notch (an alcove 1.2–3 m long, 0.5–1.5 m
//!   deep, at least 1.8 m from the corners), and the outer wall up to two bumps per side
//!   that leave at least `min_passage` to the block's side line, away from the corners
//!   and from each other.
//! - `corridor`: a straight corridor (1.6–2.4 m clear, at least `min_passage + 0.3`)
//!   along the long side with side rooms 3–5 m wide (the last of a row up to 8 m) and
//!   0.2·size deep (clamped to 2.6–5 m, ±15 %, the short side at most 90 % of the long
//!   one) on both sides, each with a door onto the corridor; 30 % of the walls between
//!   neighbouring rooms have a door too.
//! - `clutter`: one small convex obstacle (box, regular polygon or plank) per 3.5–5.5 m²,
//!   placed by rejection so that every obstacle is at least `min_passage` from every
//!   other and from the walls.
//! - `open`: zero to three larger convex obstacles, spaced the same way.
//!
//! Separated convex obstacles cannot cut free space apart: grown by `min_passage/2`
//! they are disjoint convex sets that do not reach the walls, and the complement of such
//! sets in a rectangle is connected.
//!
//! **Start and landmarks.** The free space is rasterised on a 0.1 m grid
//! ([`ClearanceGrid`](crate::reach::ClearanceGrid)) and its 4-connected components at
//! the passage radius `min_passage/2 − 0.06` are labelled; the start is a random cell centre of the largest
//! component with clearance at least `start_clearance` (default 0.6 m), with a random
//! heading. The landmark count is the free area (cells where the robot disc fits) over
//! `landmark_area` (default one per 10 m²), clamped to `[min_landmarks, max_landmarks]`
//! (10 to 40). Landmarks (radius `landmark_radius`, ids `1..n`) are drawn in the same
//! component, each with at least `landmark_clearance` (0.45 m) of free space between its
//! cylinder and any wall, obstacle, other landmark or the start disc, and at least a
//! spacing (about 0.6·√(area per landmark), relaxed when the world is full) from each
//! other; a draw more than `landmark_clearance + 0.4` m from every wall and obstacle
//! is kept with probability ½ only, which favours places near walls. Because the clearance exceeds the robot's diameter, a landmark never
//! closes a passage for the robot.
//!
//! **Check.** The world must pass [`World::validate`] and every landmark must be
//! reachable ([`reach::reachable_landmarks`](crate::reach::reachable_landmarks) at the
//! robot radius on the 0.1 m grid); otherwise the layout is drawn again from the same random stream (at most 8 times).
//!
//! **Names.** A world is named `KIND-sSEED-SIZEm`, e.g. `maze-s3-20m`; [`from_spec`]
//! builds one from `gen:KIND:SEED[:SIZE]`, which is how [`load`] (and so every
//! `--world` option) accepts generated worlds without a file.
//!
//! Cost: `O(N + Σ C_s·P_s)` for the rasterisation (`N` grid cells), `O(A·(L + P))` for
//! `A` landmark draws, and the reachability check.

use std::fmt;
use std::str::FromStr;

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::world::World;

mod kinds;
mod layout;
mod place;

use kinds::{clutter, corridor, maze, open, ring, rooms};
use place::finish;

/// Smallest accepted world size (longer side, m).
pub const MIN_SIZE: f64 = 8.0;
/// Largest accepted world size (longer side, m).
pub const MAX_SIZE: f64 = 60.0;
/// Side of the grid used to place the start and landmarks and to check reachability (m).
pub const GRID_CELL: f64 = 0.1;
const ATTEMPTS: usize = 8;

/// The kinds of generated world; see the module documentation.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default, Serialize, Deserialize,
)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum WorldKind {
    /// Walls (or boxes) on a grid, a braided maze.
    #[default]
    Maze,
    /// A grid of rooms joined by doors.
    Rooms,
    /// A ring corridor.
    Loop,
    /// A long corridor with side rooms.
    Corridor,
    /// Many small obstacles.
    Clutter,
    /// Few or no obstacles.
    Open,
}

impl WorldKind {
    /// Every kind, in documentation order.
    pub const ALL: [WorldKind; 6] = [
        WorldKind::Maze,
        WorldKind::Rooms,
        WorldKind::Loop,
        WorldKind::Corridor,
        WorldKind::Clutter,
        WorldKind::Open,
    ];

    /// The lowercase name (as in JSON and on the command line).
    pub fn name(self) -> &'static str {
        match self {
            WorldKind::Maze => "maze",
            WorldKind::Rooms => "rooms",
            WorldKind::Loop => "loop",
            WorldKind::Corridor => "corridor",
            WorldKind::Clutter => "clutter",
            WorldKind::Open => "open",
        }
    }

    /// The size (longer side, m) used when none is given: maze 16, rooms 20, loop 20,
    /// corridor 24, clutter 16, open 12.
    pub fn default_size(self) -> f64 {
        match self {
            WorldKind::Maze => 16.0,
            WorldKind::Rooms => 20.0,
            WorldKind::Loop => 20.0,
            WorldKind::Corridor => 24.0,
            WorldKind::Clutter => 16.0,
            WorldKind::Open => 12.0,
        }
    }
}

impl fmt::Display for WorldKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for WorldKind {
    type Err = EvalError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        WorldKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                EvalError::param(
                    "kind",
                    format!(
                        "unknown world kind `{s}` (one of {})",
                        WorldKind::ALL.map(|k| k.name()).join(", ")
                    ),
                )
            })
    }
}

/// Parameters of [`generate_with`]; see the module documentation for their roles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GenParams {
    /// Layout kind.
    pub kind: WorldKind,
    /// Seed of the random stream.
    pub seed: u64,
    /// Longer side of the world (m), in `[MIN_SIZE, MAX_SIZE]`; `None`: the kind's
    /// default size.
    pub size: Option<f64>,
    /// Robot disc radius (m), in (0, 0.5]; written to the world's robot spec.
    pub robot_radius: f64,
    /// Narrowest passage the layout relies on (m): at least three robot diameters
    /// (`6·robot_radius`), at most 3.
    pub min_passage: f64,
    /// Thickness of thin walls (m), in [0.05, 0.5].
    pub wall_thickness: f64,
    /// Landmark cylinder radius (m), in [0.05, 0.3].
    pub landmark_radius: f64,
    /// Free space between a landmark's cylinder and anything else (m): at least the
    /// robot's diameter, at most 2.
    pub landmark_clearance: f64,
    /// Free area per landmark (m²), in [1, 1000].
    pub landmark_area: f64,
    /// Fewest landmarks; a world that cannot hold them is an error.
    pub min_landmarks: usize,
    /// Most landmarks, at most 500.
    pub max_landmarks: usize,
    /// Clearance of the start position (m): at least the robot radius, at most
    /// `min_passage / 2`.
    pub start_clearance: f64,
}

impl Default for GenParams {
    fn default() -> Self {
        GenParams {
            kind: WorldKind::Maze,
            seed: 0,
            size: None,
            robot_radius: 0.2,
            min_passage: 1.2,
            wall_thickness: 0.15,
            landmark_radius: 0.12,
            landmark_clearance: 0.45,
            landmark_area: 10.0,
            min_landmarks: 10,
            max_landmarks: 40,
            start_clearance: 0.6,
        }
    }
}

fn check_range(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), EvalError> {
    // A relative slack of 1e-9 so that bounds computed in floating point (6 × 0.2)
    // accept the round value.
    let tol = 1e-9 * (1.0 + lo.abs().max(hi.abs()));
    if v.is_finite() && v >= lo - tol && v <= hi + tol {
        Ok(())
    } else {
        Err(EvalError::param(
            field,
            format!("must be in [{lo}, {hi}], got {v}"),
        ))
    }
}

impl GenParams {
    /// The size used: `size` or the kind's default.
    pub fn size(&self) -> f64 {
        self.size.unwrap_or(self.kind.default_size())
    }

    /// Check every field; the error names it.
    pub fn validate(&self) -> Result<(), EvalError> {
        if let Some(s) = self.size {
            check_range("size", s, MIN_SIZE, MAX_SIZE)?;
        }
        if !(self.robot_radius.is_finite() && self.robot_radius > 0.0 && self.robot_radius <= 0.5) {
            return Err(EvalError::param(
                "robot_radius",
                format!("must be in (0, 0.5], got {}", self.robot_radius),
            ));
        }
        check_range(
            "min_passage",
            self.min_passage,
            6.0 * self.robot_radius,
            3.0,
        )
        .map_err(|_| {
            EvalError::param(
                "min_passage",
                format!(
                    "must be at least three robot diameters ({:.3}) and at most 3, got {}",
                    6.0 * self.robot_radius,
                    self.min_passage
                ),
            )
        })?;
        check_range("wall_thickness", self.wall_thickness, 0.05, 0.5)?;
        check_range("landmark_radius", self.landmark_radius, 0.05, 0.3)?;
        check_range(
            "landmark_clearance",
            self.landmark_clearance,
            2.0 * self.robot_radius,
            2.0,
        )?;
        check_range("landmark_area", self.landmark_area, 1.0, 1000.0)?;
        if self.max_landmarks > 500 {
            return Err(EvalError::param(
                "max_landmarks",
                format!("must be at most 500, got {}", self.max_landmarks),
            ));
        }
        if self.min_landmarks > self.max_landmarks {
            return Err(EvalError::param(
                "min_landmarks",
                format!(
                    "{} exceeds max_landmarks {}",
                    self.min_landmarks, self.max_landmarks
                ),
            ));
        }
        check_range(
            "start_clearance",
            self.start_clearance,
            self.robot_radius,
            self.min_passage / 2.0,
        )?;
        Ok(())
    }
}

/// Generate a world of `kind` from `seed` with the default parameters and `size`
/// (longer side, m; `None`: the kind's default). See [`generate_with`].
pub fn generate(kind: WorldKind, seed: u64, size: Option<f64>) -> Result<World, EvalError> {
    generate_with(&GenParams {
        kind,
        seed,
        size,
        ..GenParams::default()
    })
}

/// Generate a world; see the module documentation. Errors name the faulty parameter,
/// or say that no valid world was drawn in 8 attempts (parameters that leave no room for
/// `min_landmarks` landmarks).
pub fn generate_with(params: &GenParams) -> Result<World, EvalError> {
    params.validate()?;
    let size = params.size();
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut why = String::new();
    for _ in 0..ATTEMPTS {
        let mut layout = match params.kind {
            WorldKind::Maze => maze(params, size, &mut rng)?,
            WorldKind::Rooms => rooms(params, size, &mut rng),
            WorldKind::Loop => ring(params, size, &mut rng),
            WorldKind::Corridor => corridor(params, size, &mut rng),
            WorldKind::Clutter => clutter(params, size, &mut rng),
            WorldKind::Open => open(params, size, &mut rng),
        };
        if (layout.w.max(layout.h) - size).abs() > 1e-9 {
            return Err(EvalError::param(
                "min_passage",
                format!(
                    "{} m passages do not fit a {} world of {size} m",
                    params.min_passage, params.kind
                ),
            ));
        }
        if rng.random_bool(0.5) {
            layout.transpose();
        }
        match finish(params, size, &layout, &mut rng)? {
            Ok(world) => return Ok(world),
            Err(reason) => why = reason,
        }
    }
    Err(EvalError::param(
        "kind",
        format!(
            "no valid {} world of {size} m from seed {} in {ATTEMPTS} attempts (last: {why})",
            params.kind, params.seed
        ),
    ))
}

/// Parse a generated-world spec `gen:KIND:SEED[:SIZE[:LANDMARKS]]` into parameters:
/// `None` when `spec` does not start with `gen:`, an error naming the faulty part
/// otherwise. `LANDMARKS` fixes the landmark count (both `min_landmarks` and
/// `max_landmarks`; at most 500), as `bench scale` does for a fixed density.
pub fn parse_spec(spec: &str) -> Option<Result<GenParams, EvalError>> {
    let rest = spec.strip_prefix("gen:")?;
    let bad = |msg: String| EvalError::param("world", format!("`{spec}`: {msg}"));
    let parts: Vec<&str> = rest.split(':').collect();
    if parts.len() < 2 || parts.len() > 4 {
        return Some(Err(bad(
            "expected gen:KIND:SEED, gen:KIND:SEED:SIZE or gen:KIND:SEED:SIZE:LANDMARKS".into(),
        )));
    }
    let kind = match parts[0].parse::<WorldKind>() {
        Ok(k) => k,
        Err(e) => return Some(Err(bad(e.to_string()))),
    };
    let seed = match parts[1].parse::<u64>() {
        Ok(s) => s,
        Err(_) => return Some(Err(bad(format!("seed `{}` is not an integer", parts[1])))),
    };
    let size = match parts.get(2) {
        None => None,
        Some(t) => match t.parse::<f64>() {
            Ok(v) => Some(v),
            Err(_) => return Some(Err(bad(format!("size `{t}` is not a number")))),
        },
    };
    let mut p = GenParams {
        kind,
        seed,
        size,
        ..GenParams::default()
    };
    if let Some(t) = parts.get(3) {
        match t.parse::<usize>() {
            Ok(n) => {
                p.min_landmarks = n;
                p.max_landmarks = n;
            }
            Err(_) => {
                return Some(Err(bad(format!(
                    "landmark count `{t}` is not a non-negative integer"
                ))));
            }
        }
    }
    Some(p.validate().map(|_| p).map_err(|e| bad(e.to_string())))
}

/// The generated world named by `gen:KIND:SEED[:SIZE]` (default parameters otherwise);
/// `None` when `spec` does not start with `gen:`.
pub fn from_spec(spec: &str) -> Option<Result<World, EvalError>> {
    Some(parse_spec(spec)?.and_then(|p| generate_with(&p)))
}

/// Load a world by spec: a generated world `gen:KIND:SEED[:SIZE]` (e.g. `gen:maze:3:20`:
/// kind, seed and optional longer side in metres, default generator parameters), else a
/// built-in world by name or a world file by path ([`World::load`]).
///
/// # Errors
/// As [`from_spec`] and [`World::load`].
pub fn load(spec: &str) -> Result<World, EvalError> {
    match from_spec(spec) {
        Some(generated) => generated,
        None => World::load(spec),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_round_trip() {
        for k in WorldKind::ALL {
            assert_eq!(k.name().parse::<WorldKind>().unwrap(), k);
            let j = serde_json::to_string(&k).unwrap();
            assert_eq!(j, format!("\"{}\"", k.name()));
            assert_eq!(serde_json::from_str::<WorldKind>(&j).unwrap(), k);
        }
        let e = "mazes".parse::<WorldKind>().unwrap_err().to_string();
        assert!(e.contains("kind") && e.contains("mazes"), "{e}");
    }

    #[test]
    fn params_are_checked_by_name() {
        let cases: [(&str, GenParams); 6] = [
            (
                "size",
                GenParams {
                    size: Some(7.0),
                    ..Default::default()
                },
            ),
            (
                "size",
                GenParams {
                    size: Some(f64::NAN),
                    ..Default::default()
                },
            ),
            (
                "min_passage",
                GenParams {
                    min_passage: 1.1,
                    ..Default::default()
                },
            ),
            (
                "robot_radius",
                GenParams {
                    robot_radius: 0.0,
                    ..Default::default()
                },
            ),
            (
                "min_landmarks",
                GenParams {
                    min_landmarks: 50,
                    ..Default::default()
                },
            ),
            (
                "start_clearance",
                GenParams {
                    start_clearance: 0.7,
                    ..Default::default()
                },
            ),
        ];
        for (field, p) in cases {
            let e = generate_with(&p).unwrap_err().to_string();
            assert!(e.contains(field), "{field}: {e}");
        }
        let e = serde_json::from_str::<GenParams>(r#"{"sizee": 3}"#).unwrap_err();
        assert!(e.to_string().contains("sizee"));
    }

    #[test]
    fn specs() {
        assert!(parse_spec("arena").is_none());
        let p = parse_spec("gen:rooms:7:18.5").unwrap().unwrap();
        assert_eq!((p.kind, p.seed, p.size), (WorldKind::Rooms, 7, Some(18.5)));
        let p = parse_spec("gen:open:2").unwrap().unwrap();
        assert_eq!(p.size, None);
        for bad in [
            "gen:",
            "gen:maze",
            "gen:mase:1",
            "gen:maze:x",
            "gen:maze:1:big",
            "gen:maze:1:70",
            "gen:maze:1:20:x",
            "gen:maze:1:20:12:4",
        ] {
            let e = parse_spec(bad).unwrap().unwrap_err().to_string();
            assert!(e.contains(bad), "{bad}: {e}");
        }
        let p = parse_spec("gen:open:3:20:25").unwrap().unwrap();
        assert_eq!((p.min_landmarks, p.max_landmarks), (25, 25));
        let w = from_spec("gen:loop:1:12").unwrap().unwrap();
        assert_eq!(w.name, "loop-s1-12m");
        assert_eq!(w, generate(WorldKind::Loop, 1, Some(12.0)).unwrap());
    }

    #[test]
    fn size_is_the_longer_side() {
        for k in WorldKind::ALL {
            let w = generate(k, 5, Some(14.0)).unwrap();
            let b = w.bounds;
            let long = (b[2] - b[0]).max(b[3] - b[1]);
            assert!((long - 14.0).abs() < 1e-9, "{k}: {b:?}");
            assert_eq!(w.name, format!("{k}-s5-14m"));
        }
    }

    #[test]
    fn a_too_wide_passage_for_the_size_is_an_error() {
        let p = GenParams {
            kind: WorldKind::Loop,
            size: Some(8.0),
            min_passage: 3.0,
            start_clearance: 0.6,
            ..Default::default()
        };
        // Two 3.3 m corridors and a 2 m block need 8.6 m.
        let e = generate_with(&p).unwrap_err().to_string();
        assert!(e.contains("min_passage"), "{e}");
    }
}
