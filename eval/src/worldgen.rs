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
//! ([`ClearanceGrid`]) and its 4-connected components at the passage radius
//! `min_passage/2 − 0.06` are labelled; the start is a random cell centre of the largest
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
//! reachable ([`reach::reachable_landmarks`] at the robot radius on the 0.1 m grid);
//! otherwise the layout is drawn again from the same random stream (at most 8 times).
//!
//! **Names.** A world is named `KIND-sSEED-SIZEm`, e.g. `maze-s3-20m`; [`from_spec`]
//! builds one from `gen:KIND:SEED[:SIZE]`, which is how [`load`] (and so every
//! `--world` option) accepts generated worlds without a file.
//!
//! Cost: `O(N + Σ C_s·P_s)` for the rasterisation (`N` grid cells), `O(A·(L + P))` for
//! `A` landmark draws, and the reachability check.

use std::fmt;
use std::str::FromStr;

use nalgebra::Point2;
use rand::rngs::ChaCha8Rng;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::geom;
use crate::reach::{self, ClearanceGrid};
use crate::world::{Landmark, Obstacle, Pose, RobotSpec, SensorSpec, World};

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

/// A uniform draw in `[lo, hi)`, or `lo` when the interval is empty.
fn uni(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

fn round_mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// Obstacles in a `w × h` frame with its origin at the lower left corner.
#[derive(Debug, Clone)]
struct Layout {
    w: f64,
    h: f64,
    polys: Vec<Vec<Point2<f64>>>,
}

type Box2 = (Point2<f64>, Point2<f64>);

/// Whether the boxes `a` and `b` come closer than `gap` (a cheap pre-test).
fn boxes_near(a: &Box2, b: &Box2, gap: f64) -> bool {
    !(b.0.x > a.1.x + gap || b.1.x < a.0.x - gap || b.0.y > a.1.y + gap || b.1.y < a.0.y - gap)
}

impl Layout {
    fn new(w: f64, h: f64) -> Layout {
        Layout {
            w,
            h,
            polys: Vec::new(),
        }
    }

    /// Add the rectangle `[x0, x1] × [y0, y1]` clipped to the frame (dropped when the
    /// clipped rectangle is thinner than 1 cm).
    fn rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64) {
        let (x0, x1) = (x0.max(0.0), x1.min(self.w));
        let (y0, y1) = (y0.max(0.0), y1.min(self.h));
        if x1 - x0 >= 0.01 && y1 - y0 >= 0.01 {
            self.polys.push(vec![
                Point2::new(x0, y0),
                Point2::new(x1, y0),
                Point2::new(x1, y1),
                Point2::new(x0, y1),
            ]);
        }
    }

    /// A horizontal wall of thickness `t` centred on `y` from `x0` to `x1`.
    fn hwall(&mut self, x0: f64, x1: f64, y: f64, t: f64) {
        self.rect(x0, y - t / 2.0, x1, y + t / 2.0);
    }

    /// A vertical wall of thickness `t` centred on `x` from `y0` to `y1`.
    fn vwall(&mut self, x: f64, y0: f64, y1: f64, t: f64) {
        self.rect(x - t / 2.0, y0, x + t / 2.0, y1);
    }

    /// Whether the convex polygon `poly` keeps at least `gap` from the frame's walls and
    /// from every polygon in `self.polys` (whose boxes are `boxes`). `O(Σ P·P')` over
    /// the polygons whose boxes come within `gap`.
    fn separated(&self, boxes: &[Box2], poly: &[Point2<f64>], gap: f64) -> bool {
        if poly
            .iter()
            .any(|p| p.x < gap || p.y < gap || p.x > self.w - gap || p.y > self.h - gap)
        {
            return false;
        }
        let bb = reach::bbox(poly);
        self.polys
            .iter()
            .zip(boxes)
            .all(|(q, qb)| !boxes_near(&bb, qb, gap) || polygon_distance(poly, q) >= gap)
    }

    /// Add `poly` when [`Layout::separated`] holds, keeping `boxes` in step.
    fn push_separated(&mut self, boxes: &mut Vec<Box2>, poly: Vec<Point2<f64>>, gap: f64) -> bool {
        if boxes.len() != self.polys.len() {
            *boxes = self.polys.iter().map(|q| reach::bbox(q)).collect();
        }
        if self.separated(boxes, &poly, gap) {
            boxes.push(reach::bbox(&poly));
            self.polys.push(poly);
            true
        } else {
            false
        }
    }

    /// Swap the axes.
    fn transpose(&mut self) {
        std::mem::swap(&mut self.w, &mut self.h);
        for poly in &mut self.polys {
            for p in poly.iter_mut() {
                *p = Point2::new(p.y, p.x);
            }
        }
    }
}

/// Distance between two filled polygons (0 when they meet): the smallest
/// vertex-to-edge distance either way, or 0 when an edge of one crosses an edge of the
/// other or a vertex lies inside the other. Plain `f64` arithmetic. `O(P·P')`.
fn polygon_distance(a: &[Point2<f64>], b: &[Point2<f64>]) -> f64 {
    if geom::point_in_polygon(&a[0], b) || geom::point_in_polygon(&b[0], a) {
        return 0.0;
    }
    let xy = |p: &Point2<f64>| [p.x, p.y];
    let mut d2 = f64::INFINITY;
    for (u, v) in [(a, b), (b, a)] {
        for p in u {
            for j in 0..v.len() {
                let (e0, e1) = (xy(&v[j]), xy(&v[(j + 1) % v.len()]));
                d2 = d2.min(reach::point_segment_dist2(p.x, p.y, e0, e1));
            }
        }
    }
    let orient = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
    };
    for i in 0..a.len() {
        let (p1, p2) = (xy(&a[i]), xy(&a[(i + 1) % a.len()]));
        for j in 0..b.len() {
            let (q1, q2) = (xy(&b[j]), xy(&b[(j + 1) % b.len()]));
            let (d1, d2_, d3, d4) = (
                orient(q1, q2, p1),
                orient(q1, q2, p2),
                orient(p1, p2, q1),
                orient(p1, p2, q2),
            );
            if d1 * d2_ < 0.0 && d3 * d4 < 0.0 {
                return 0.0;
            }
        }
    }
    d2.sqrt()
}

/// A random convex shape centred at `c`: a rotated box with sides in `box_sides`, a
/// regular polygon (3–6 vertices) of circumradius in `ngon_radius`, or (when
/// `plank_len` is given) a thin plank.
fn convex_shape(
    rng: &mut ChaCha8Rng,
    c: Point2<f64>,
    box_sides: (f64, f64),
    ngon_radius: (f64, f64),
    plank_len: Option<(f64, f64)>,
) -> Vec<Point2<f64>> {
    let angle = uni(rng, 0.0, std::f64::consts::PI);
    let u: f64 = rng.random();
    let local: Vec<(f64, f64)> = if u < 0.5 || (plank_len.is_none() && u >= 0.8) {
        let a = uni(rng, box_sides.0, box_sides.1) / 2.0;
        let b = uni(rng, box_sides.0, box_sides.1) / 2.0;
        vec![(-a, -b), (a, -b), (a, b), (-a, b)]
    } else if u < 0.8 {
        let n = rng.random_range(3..7);
        let r = uni(rng, ngon_radius.0, ngon_radius.1);
        (0..n)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / n as f64;
                (r * t.cos(), r * t.sin())
            })
            .collect()
    } else {
        let (l0, l1) = plank_len.unwrap_or((1.0, 1.0));
        let a = uni(rng, l0, l1) / 2.0;
        let b = uni(rng, 0.12, 0.2) / 2.0;
        vec![(-a, -b), (a, -b), (a, b), (-a, b)]
    };
    let (s, co) = angle.sin_cos();
    local
        .into_iter()
        .map(|(x, y)| Point2::new(c.x + co * x - s * y, c.y + s * x + co * y))
        .collect()
}

/// Short side for a kind whose aspect ratio is drawn in `[lo, hi)`.
fn short_side(rng: &mut ChaCha8Rng, size: f64, lo: f64, hi: f64) -> f64 {
    size * uni(rng, lo, hi)
}

fn maze(p: &GenParams, size: f64, rng: &mut ChaCha8Rng) -> Result<Layout, EvalError> {
    let (w, h) = (size, short_side(rng, size, 0.65, 1.0));
    let t = if rng.random_bool(0.35) {
        uni(rng, 0.3, 0.5)
    } else {
        p.wall_thickness
    };
    let lo = (p.min_passage + t + 0.3).max(1.8);
    let pitch = uni(rng, lo, lo + 0.8);
    let mut nx = ((w / pitch).round() as usize).max(2);
    let mut ny = ((h / pitch).round() as usize).max(2);
    while nx > 2 && w / nx as f64 - t < p.min_passage + 0.3 {
        nx -= 1;
    }
    while ny > 2 && h / ny as f64 - t < p.min_passage + 0.3 {
        ny -= 1;
    }
    let (cx, cy) = (w / nx as f64, h / ny as f64);
    if cx.min(cy) - t < p.min_passage {
        return Err(EvalError::param(
            "min_passage",
            format!("{} m passages do not fit a maze of {size} m", p.min_passage),
        ));
    }
    // hwall[j][i]: wall on the line y = j·cy between cells (i, j-1) and (i, j);
    // vwall[i][j]: wall on the line x = i·cx between cells (i-1, j) and (i, j).
    let mut hwall = vec![vec![true; nx]; ny + 1];
    let mut vwall = vec![vec![true; ny]; nx + 1];
    let mut visited = vec![vec![false; ny]; nx];
    let first = (rng.random_range(0..nx), rng.random_range(0..ny));
    visited[first.0][first.1] = true;
    let mut stack = vec![first];
    while let Some(&(i, j)) = stack.last() {
        let mut next = Vec::with_capacity(4);
        if i > 0 && !visited[i - 1][j] {
            next.push((i - 1, j));
        }
        if i + 1 < nx && !visited[i + 1][j] {
            next.push((i + 1, j));
        }
        if j > 0 && !visited[i][j - 1] {
            next.push((i, j - 1));
        }
        if j + 1 < ny && !visited[i][j + 1] {
            next.push((i, j + 1));
        }
        if next.is_empty() {
            stack.pop();
            continue;
        }
        let (a, b) = next[rng.random_range(0..next.len())];
        if a != i {
            vwall[i.max(a)][j] = false;
        } else {
            hwall[j.max(b)][i] = false;
        }
        visited[a][b] = true;
        stack.push((a, b));
    }
    // Braid: open about 10 % of the remaining inner walls.
    for row in hwall.iter_mut().take(ny).skip(1) {
        for wall in row.iter_mut() {
            if *wall && rng.random_bool(0.1) {
                *wall = false;
            }
        }
    }
    for col in vwall.iter_mut().take(nx).skip(1) {
        for wall in col.iter_mut() {
            if *wall && rng.random_bool(0.1) {
                *wall = false;
            }
        }
    }
    let mut out = Layout::new(w, h);
    for (j, row) in hwall.iter().enumerate().take(ny).skip(1) {
        let y = j as f64 * cy;
        let mut i = 0;
        while i < nx {
            if !row[i] {
                i += 1;
                continue;
            }
            let i0 = i;
            while i < nx && row[i] {
                i += 1;
            }
            out.hwall(i0 as f64 * cx - t / 2.0, i as f64 * cx + t / 2.0, y, t);
        }
    }
    for (i, col) in vwall.iter().enumerate().take(nx).skip(1) {
        let x = i as f64 * cx;
        let mut j = 0;
        while j < ny {
            if !col[j] {
                j += 1;
                continue;
            }
            let j0 = j;
            while j < ny && col[j] {
                j += 1;
            }
            out.vwall(x, j0 as f64 * cy - t / 2.0, j as f64 * cy + t / 2.0, t);
        }
    }
    Ok(out)
}

/// Grid lines `0 = c_0 < … < c_n = total` with the inner ones jittered by ±12 % of the
/// pitch.
fn jittered_lines(rng: &mut ChaCha8Rng, total: f64, n: usize) -> Vec<f64> {
    let pitch = total / n as f64;
    (0..=n)
        .map(|k| {
            if k == 0 || k == n {
                k as f64 * pitch
            } else {
                k as f64 * pitch + uni(rng, -0.12, 0.12) * pitch
            }
        })
        .collect()
}

/// A door `[s, s + width]` on the wall span `[lo, hi]`, at least `margin` from its ends;
/// its start is drawn in the middle fraction `spread` of the feasible interval.
fn door(
    rng: &mut ChaCha8Rng,
    p: &GenParams,
    (lo, hi): (f64, f64),
    margin: f64,
    spread: f64,
) -> (f64, f64) {
    let width = uni(rng, p.min_passage, p.min_passage + 0.5)
        .min(hi - lo - 2.0 * margin)
        .max(p.min_passage);
    let (a, b) = (lo + margin, hi - margin - width);
    let (mid, half) = ((a + b) / 2.0, (b - a).max(0.0) * spread / 2.0);
    let s = uni(rng, mid - half, mid + half);
    (s, s + width)
}

/// Wall pieces of `[lo, hi]` outside the sorted, disjoint `doors`.
fn pieces(lo: f64, hi: f64, doors: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut a = lo;
    for &(s, e) in doors {
        out.push((a, s));
        a = e;
    }
    out.push((a, hi));
    out
}

fn find(parent: &mut [usize], mut k: usize) -> usize {
    while parent[k] != k {
        parent[k] = parent[parent[k]];
        k = parent[k];
    }
    k
}

fn rooms(p: &GenParams, size: f64, rng: &mut ChaCha8Rng) -> Layout {
    let (w, h) = (size, short_side(rng, size, 0.6, 1.0));
    let t = p.wall_thickness;
    let rs_lo = (p.min_passage + 3.0 * t + 2.0).max(4.0);
    let rs = uni(rng, rs_lo, rs_lo + 2.0);
    let mut nx = ((w / rs).round() as usize).max(1);
    let ny = ((h / rs).round() as usize).max(1);
    if nx * ny < 2 {
        nx = 2;
    }
    let xs = jittered_lines(rng, w, nx);
    let ys = jittered_lines(rng, h, ny);
    // Shared walls: (room a, room b, vertical?, line coordinate, span lo, span hi).
    let mut edges: Vec<(usize, usize, bool, f64, f64, f64)> = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let k = j * nx + i;
            if i + 1 < nx {
                edges.push((k, k + 1, true, xs[i + 1], ys[j], ys[j + 1]));
            }
            if j + 1 < ny {
                edges.push((k, k + nx, false, ys[j + 1], xs[i], xs[i + 1]));
            }
        }
    }
    edges.shuffle(rng);
    let mut parent: Vec<usize> = (0..nx * ny).collect();
    let mut out = Layout::new(w, h);
    let margin = t / 2.0 + 0.3;
    for &(a, b, vertical, c, lo, hi) in &edges {
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        let tree = ra != rb;
        if tree {
            parent[ra] = rb;
        }
        let doors = if tree || rng.random_bool(0.3) {
            vec![door(rng, p, (lo, hi), margin, 0.6)]
        } else {
            Vec::new()
        };
        for (s, e) in pieces(lo - t / 2.0, hi + t / 2.0, &doors) {
            if vertical {
                out.vwall(c, s, e, t);
            } else {
                out.hwall(s, e, c, t);
            }
        }
    }
    // Furniture.
    let mut boxes = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            for _ in 0..rng.random_range(0..3) {
                for _try in 0..20 {
                    let c = Point2::new(uni(rng, xs[i], xs[i + 1]), uni(rng, ys[j], ys[j + 1]));
                    let poly = convex_shape(rng, c, (0.4, 1.2), (0.3, 0.6), None);
                    if out.push_separated(&mut boxes, poly, p.min_passage) {
                        break;
                    }
                }
            }
        }
    }
    out
}

/// A solid rectangle `[x0, x1] × [y0, y1]` with, on each side and with probability ½,
/// a rectangular notch (an alcove of the corridor around it): 1.2–3 m long, 0.5–1.5 m
/// deep (at most a third of the block across), at least 1.8 m from the corners, so
/// notches never meet and the polygon stays simple. Counter-clockwise.
fn notched_block(rng: &mut ChaCha8Rng, x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<Point2<f64>> {
    const CORNER: f64 = 1.8;
    let mut notch = |s0: f64, s1: f64, across: f64| -> Option<(f64, f64, f64)> {
        let room = s1 - s0 - 2.0 * CORNER;
        if room < 1.2 || across < 1.5 || !rng.random_bool(0.5) {
            return None;
        }
        let len = uni(rng, 1.2, room.min(3.0));
        let depth = uni(rng, 0.5, (across / 3.0).min(1.5));
        let a = uni(rng, s0 + CORNER, s1 - CORNER - len);
        Some((a, a + len, depth))
    };
    let (bottom, right, top, left) = (
        notch(x0, x1, y1 - y0),
        notch(y0, y1, x1 - x0),
        notch(x0, x1, y1 - y0),
        notch(y0, y1, x1 - x0),
    );
    let mut v = vec![Point2::new(x0, y0)];
    if let Some((a, b, d)) = bottom {
        v.extend([(a, y0), (a, y0 + d), (b, y0 + d), (b, y0)].map(|(x, y)| Point2::new(x, y)));
    }
    v.push(Point2::new(x1, y0));
    if let Some((a, b, d)) = right {
        v.extend([(x1, a), (x1 - d, a), (x1 - d, b), (x1, b)].map(|(x, y)| Point2::new(x, y)));
    }
    v.push(Point2::new(x1, y1));
    if let Some((a, b, d)) = top {
        v.extend([(b, y1), (b, y1 - d), (a, y1 - d), (a, y1)].map(|(x, y)| Point2::new(x, y)));
    }
    v.push(Point2::new(x0, y1));
    if let Some((a, b, d)) = left {
        v.extend([(x0, b), (x0 + d, b), (x0 + d, a), (x0, a)].map(|(x, y)| Point2::new(x, y)));
    }
    v
}

fn ring(p: &GenParams, size: f64, rng: &mut ChaCha8Rng) -> Layout {
    let wlo = (p.min_passage + 0.3).max(1.6);
    let whi = (wlo + 1.0).max(2.8);
    let (wl, wr, wb, wt) = (
        uni(rng, wlo, whi),
        uni(rng, wlo, whi),
        uni(rng, wlo, whi),
        uni(rng, wlo, whi),
    );
    // A size too small for the corridors makes the frame larger than `size`, which
    // `generate_with` reports as a `min_passage` fault.
    let w = size.max(wl + wr + 2.0);
    let h = short_side(rng, size, 0.6, 1.0).max(wb + wt + 2.0);
    let mut out = Layout::new(w, h);
    let (bx0, by0, bx1, by1) = (wl, wb, w - wr, h - wt);
    // One block, or (half the time, when there is room) two blocks split by a cross
    // corridor across the longer side of the block: a figure eight.
    let wc = uni(rng, wlo, whi);
    let mut blocks = vec![(bx0, by0, bx1, by1)];
    let split = rng.random_bool(0.5);
    if split && bx1 - bx0 >= by1 - by0 && bx1 - bx0 >= wc + 4.0 {
        let xm = uni(rng, bx0 + 2.0 + wc / 2.0, bx1 - 2.0 - wc / 2.0);
        blocks = vec![
            (bx0, by0, xm - wc / 2.0, by1),
            (xm + wc / 2.0, by0, bx1, by1),
        ];
    } else if split && by1 - by0 > bx1 - bx0 && by1 - by0 >= wc + 4.0 {
        let ym = uni(rng, by0 + 2.0 + wc / 2.0, by1 - 2.0 - wc / 2.0);
        blocks = vec![
            (bx0, by0, bx1, ym - wc / 2.0),
            (bx0, ym + wc / 2.0, bx1, by1),
        ];
    }
    for (x0, y0, x1, y1) in blocks {
        out.polys.push(notched_block(rng, x0, y0, x1, y1));
    }
    // Bumps on the outer wall: side 0 bottom, 1 top, 2 left, 3 right; each leaves at
    // least `min_passage` to the block's side line and keeps `min_passage` from the
    // corners and from the other bumps of its side.
    for (side, width) in [wb, wt, wl, wr].into_iter().enumerate() {
        let slack = width - p.min_passage;
        if slack < 0.35 {
            continue;
        }
        let (lo, hi) = if side < 2 {
            (bx0 + p.min_passage, bx1 - p.min_passage)
        } else {
            (by0 + p.min_passage, by1 - p.min_passage)
        };
        let mut placed: Vec<(f64, f64)> = Vec::new();
        for _ in 0..rng.random_range(0..3) {
            let len = uni(rng, 0.3, 1.2);
            let depth = uni(rng, 0.25, (slack - 0.05).min(1.2));
            let a = uni(rng, lo, hi - len);
            if a + len > hi
                || placed
                    .iter()
                    .any(|&(s, e)| a < e + p.min_passage && a + len > s - p.min_passage)
            {
                continue;
            }
            placed.push((a, a + len));
            let e = a + len;
            match side {
                0 => out.rect(a, 0.0, e, depth),
                1 => out.rect(a, h - depth, e, h),
                2 => out.rect(0.0, a, depth, e),
                _ => out.rect(w - depth, a, w, e),
            }
        }
    }
    out
}

/// Cuts `0 = c_0 < … < c_n = total` with gaps drawn in `[lo, hi)`; the last gap is at
/// least `lo` (a short remainder joins the previous gap).
fn partition(rng: &mut ChaCha8Rng, total: f64, lo: f64, hi: f64) -> Vec<f64> {
    let mut cuts = vec![0.0];
    let mut x = 0.0;
    loop {
        let g = uni(rng, lo, hi);
        if total - (x + g) < lo {
            cuts.push(total);
            return cuts;
        }
        x += g;
        cuts.push(x);
    }
}

fn corridor(p: &GenParams, size: f64, rng: &mut ChaCha8Rng) -> Layout {
    let t = p.wall_thickness;
    let w = size;
    let wc = uni(
        rng,
        (p.min_passage + 0.3).max(1.6),
        (p.min_passage + 1.0).max(2.4),
    );
    let base = (0.2 * size).clamp(2.6, 5.0);
    let mut db = base * uni(rng, 0.85, 1.15);
    let mut dt = base * uni(rng, 0.85, 1.15);
    // Keep the short side at most 90 % of the long one.
    let budget = 0.9 * size - t - wc;
    if db + dt > budget {
        let f = budget / (db + dt);
        db *= f;
        dt *= f;
    }
    let (yb, yt) = (db, db + t + wc);
    let h = yt + dt;
    let mut out = Layout::new(w, h);
    let margin = t / 2.0 + 0.3;
    let rw_lo = (p.min_passage + 2.0 * margin + 0.8).max(3.0);
    // Bottom rooms span [0, yb], top rooms [yt, h]; the corridor wall of each side
    // lies on y = yb (resp. yt).
    for (wall_y, y_far) in [(yb, 0.0), (yt, h)] {
        let cuts = partition(rng, w, rw_lo, rw_lo + 2.0);
        let mut doors = Vec::new();
        for k in 0..cuts.len() - 1 {
            doors.push(door(rng, p, (cuts[k], cuts[k + 1]), margin, 1.0));
        }
        for (s, e) in pieces(0.0, w, &doors) {
            out.hwall(s, e, wall_y, t);
        }
        let (ylo, yhi) = if y_far < wall_y {
            (0.0, wall_y)
        } else {
            (wall_y, h)
        };
        for &x in &cuts[1..cuts.len() - 1] {
            // Clear span of the partition wall, from the outer wall to the corridor wall.
            let (clo, chi) = if y_far < wall_y {
                (0.0, wall_y - t / 2.0)
            } else {
                (wall_y + t / 2.0, h)
            };
            let doors = if rng.random_bool(0.3) && chi - clo - 2.0 * margin >= p.min_passage {
                vec![door(rng, p, (clo, chi), margin, 1.0)]
            } else {
                Vec::new()
            };
            for (s, e) in pieces(ylo, yhi, &doors) {
                out.vwall(x, s, e, t);
            }
        }
    }
    out
}

fn clutter(p: &GenParams, size: f64, rng: &mut ChaCha8Rng) -> Layout {
    let (w, h) = (size, short_side(rng, size, 0.6, 1.0));
    let mut out = Layout::new(w, h);
    let target = (w * h / uni(rng, 3.5, 5.5)).round() as usize;
    let mut placed = 0;
    let mut boxes = Vec::new();
    for _ in 0..30 * target {
        if placed >= target {
            break;
        }
        let c = Point2::new(uni(rng, 0.0, w), uni(rng, 0.0, h));
        let poly = convex_shape(rng, c, (0.3, 1.0), (0.25, 0.6), Some((0.8, 1.8)));
        if out.push_separated(&mut boxes, poly, p.min_passage) {
            placed += 1;
        }
    }
    out
}

fn open(p: &GenParams, size: f64, rng: &mut ChaCha8Rng) -> Layout {
    let (w, h) = (size, short_side(rng, size, 0.6, 1.0));
    let mut out = Layout::new(w, h);
    let n = rng.random_range(0..4);
    let mut placed = 0;
    let mut boxes = Vec::new();
    for _ in 0..200 {
        if placed >= n {
            break;
        }
        let c = Point2::new(uni(rng, 0.0, w), uni(rng, 0.0, h));
        let poly = convex_shape(rng, c, (0.6, 2.5), (0.4, 1.0), None);
        if out.push_separated(&mut boxes, poly, p.min_passage) {
            placed += 1;
        }
    }
    out
}

/// Place the start and the landmarks in `layout` and check the result; `Ok(Err(why))`
/// asks for another layout.
fn finish(
    p: &GenParams,
    size: f64,
    layout: &Layout,
    rng: &mut ChaCha8Rng,
) -> Result<Result<World, String>, EvalError> {
    let obstacles: Vec<Obstacle> = layout
        .polys
        .iter()
        .map(|poly| Obstacle {
            polygon: poly
                .iter()
                .map(|v| [round_mm(v.x), round_mm(v.y)])
                .collect(),
        })
        .collect();
    let mut world = World {
        name: format!("{}-s{}-{}m", p.kind, p.seed, size),
        bounds: [0.0, 0.0, round_mm(layout.w), round_mm(layout.h)],
        landmarks: Vec::new(),
        obstacles,
        start: Pose {
            x: layout.w / 2.0,
            y: layout.h / 2.0,
            theta: 0.0,
        },
        robot: RobotSpec {
            radius: p.robot_radius,
            ..RobotSpec::default()
        },
        sensor: SensorSpec::default(),
    };
    let lm_clear = p.landmark_radius + p.landmark_clearance;
    let rho = p.min_passage / 2.0 - 0.6 * GRID_CELL;
    let cap = p.start_clearance.max(lm_clear).max(rho) + 0.05;
    let grid = ClearanceGrid::new(&world, GRID_CELL, cap, false)?;
    let (nx, ny) = grid.dims();
    let (label, sizes) = grid.components(rho);
    let Some(main) = (0..sizes.len()).max_by_key(|&k| (sizes[k], usize::MAX - k)) else {
        return Ok(Err("no free space at the passage radius".into()));
    };
    let main = main as u32;
    let in_main = |k: usize| label[k] == main;
    // Start.
    let starts: Vec<usize> = (0..nx * ny)
        .filter(|&k| in_main(k) && grid.clearance(k % nx, k / nx) >= p.start_clearance)
        .collect();
    if starts.is_empty() {
        return Ok(Err("no start position with the required clearance".into()));
    }
    let k = starts[rng.random_range(0..starts.len())];
    let s = grid.centre(k % nx, k / nx);
    world.start = Pose {
        x: round_mm(s.x),
        y: round_mm(s.y),
        theta: round_mm(uni(rng, -std::f64::consts::PI, std::f64::consts::PI)),
    };
    let start = Point2::new(world.start.x, world.start.y);
    // Landmarks.
    let free_cells = (0..ny)
        .flat_map(|j| (0..nx).map(move |i| (i, j)))
        .filter(|&(i, j)| grid.free(i, j, p.robot_radius))
        .count();
    let free_area = free_cells as f64 * GRID_CELL * GRID_CELL;
    let n =
        ((free_area / p.landmark_area).round() as usize).clamp(p.min_landmarks, p.max_landmarks);
    let cands: Vec<usize> = (0..nx * ny)
        .filter(|&k| in_main(k) && grid.clearance(k % nx, k / nx) >= lm_clear)
        .collect();
    let near_wall = lm_clear + 0.4;
    // Clearance of a point to the walls and obstacles, exact up to `near_wall` (larger
    // values are reported as `near_wall`): only obstacles whose boxes come that close
    // are visited.
    let rings: Vec<(Box2, &[[f64; 2]])> = world
        .obstacles
        .iter()
        .map(|o| (reach::bbox(&o.points()), o.polygon.as_slice()))
        .collect();
    let b = world.bounds;
    let clearance = |q: &Point2<f64>| {
        let mut d = (q.x - b[0])
            .min(b[2] - q.x)
            .min(q.y - b[1])
            .min(b[3] - q.y)
            .min(near_wall);
        let qb = (*q, *q);
        for (bb, ring) in &rings {
            if boxes_near(&qb, bb, d) {
                d = d.min(reach::polygon_distance_xy(q.x, q.y, ring));
            }
        }
        d
    };
    let min_spacing = 2.0 * p.landmark_radius + p.landmark_clearance;
    let mut spacing = (0.6 * (free_area / n.max(1) as f64).sqrt()).clamp(1.0, 4.0);
    let mut pts: Vec<Point2<f64>> = Vec::new();
    if !cands.is_empty() {
        'rounds: loop {
            for _ in 0..60 * n {
                if pts.len() >= n {
                    break 'rounds;
                }
                let k = cands[rng.random_range(0..cands.len())];
                let c = grid.centre(k % nx, k / nx);
                let q = Point2::new(
                    round_mm(c.x + uni(rng, -0.5, 0.5) * GRID_CELL),
                    round_mm(c.y + uni(rng, -0.5, 0.5) * GRID_CELL),
                );
                let clear = clearance(&q);
                if clear < lm_clear
                    || (q - start).norm() < lm_clear + p.robot_radius
                    || pts.iter().any(|o| (q - o).norm() < spacing)
                {
                    continue;
                }
                if clear >= near_wall && rng.random_bool(0.5) {
                    continue;
                }
                pts.push(q);
            }
            if spacing <= min_spacing {
                break;
            }
            spacing = (spacing * 0.8).max(min_spacing);
        }
    }
    if pts.len() < p.min_landmarks {
        return Ok(Err(format!(
            "room for only {} of {} landmarks",
            pts.len(),
            p.min_landmarks
        )));
    }
    world.landmarks = pts
        .iter()
        .enumerate()
        .map(|(k, q)| Landmark {
            id: k as u32 + 1,
            x: q.x,
            y: q.y,
            radius: p.landmark_radius,
        })
        .collect();
    world.validate()?;
    let reachable = reach::reachable_landmarks(&world, p.robot_radius, GRID_CELL)?;
    if reachable.len() != world.landmarks.len() {
        return Ok(Err(format!(
            "{} of {} landmarks reachable",
            reachable.len(),
            world.landmarks.len()
        )));
    }
    Ok(Ok(world))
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
