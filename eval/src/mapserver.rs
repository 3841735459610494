//! ROS `map_server` occupancy maps in and out: a YAML file beside a PGM or PNG image,
//! the format Nav2's `map_saver` writes and its `map_server` loads.
//!
//! **Reading.** The YAML holds `image` (a path, relative to the YAML's folder unless
//! absolute), `resolution` (metres per pixel), `origin` `[x, y, yaw]` (the pose of the
//! image's *lower-left* pixel corner), `negate` (0/1 or a boolean, default 0),
//! `occupied_thresh` and `free_thresh` (defaults 0.65 and 0.25, Nav2's) and `mode`
//! (`trinary`, the default, `scale` or `raw`); other keys are ignored. A pixel's shade
//! `s ∈ [0, 1]` is the mean of its red, green and blue channels over the channel maximum
//! (for a grey image, its value over the PGM's `maxval`); in trinary mode an alpha
//! channel's opacity is averaged in as a fourth channel. Its occupancy is
//! `p = 1 − s` (or `s` with `negate`). Then, as in Nav2:
//! - trinary: `p > occupied_thresh` → occupied, `p < free_thresh` → free, else unknown;
//! - scale: a pixel that is not fully opaque is unknown, otherwise as trinary — the
//!   values in between (Nav2 keeps them as costs 1–99) count as unknown here;
//! - raw: the value `v = round(255·s)` is an occupancy in percent when `v ≤ 100`
//!   (unknown otherwise), thresholded like `p = v/100`.
//!
//! The image's top row is the map's highest row (row `height − 1` of the grid, whose
//! row 0 is at `origin.y`). A nonzero origin yaw is refused with an error (Nav2 itself
//! ignores the yaw in most places; rotate the image instead).
//!
//! **Into a [`World`].** Occupied *and unknown* cells are obstacles (the planner must not
//! route through space nobody has seen). The obstacle cells of each row are grouped
//! into runs, and a run with the same column span as a rectangle ending on the row below
//! extends it; every rectangle becomes one obstacle polygon. The bounds (walls) are the
//! image's extent. **Guarantee:** a point lies in some obstacle polygon (closed) exactly
//! when it lies in the closed square of an obstacle cell — the collision layer *is* the
//! raster, with no simplification error (the rectangles are whole cells, so there is
//! nothing to simplify). Landmarks come from a JSON list `[{"id", "x", "y", "radius"}]`
//! ([`load_landmarks`]); each is a cylinder of its own in the world (blocking motion and
//! sight), so its centre must not lie in an obstacle cell (an error naming the pixel),
//! and occupied cells drawn around it would hide it from the camera — a robot's own map
//! clears its landmarks' cells first ([`OccupancyRaster::clear_discs`]). The start pose
//! is checked against the map: the cell under the start and every cell the robot disc
//! overlaps must be free (the error names the pixel). Robot and sensor take their
//! default specifications.
//!
//! **Writing.** [`OccupancyRaster`] is a free / occupied / unknown grid;
//! [`write_map_server`] writes `NAME.yaml` and `NAME.pgm` (binary P5, the values
//! `map_saver` uses in trinary mode: 254 free, 0 occupied, 205 unknown; thresholds 0.65
//! and 0.196, with which 205 reads back as unknown). [`OccupancyRaster::from_world`]
//! rasterises a world's true obstacles (a cell is occupied when a polygon or the outside
//! of the bounds meets the cell's square shrunk by 10⁻⁹ of a cell, so every obstacle is
//! covered); [`OccupancyRaster::from_robot_map`] builds the robot's own map: free where
//! its coverage grid was swept, occupied on the cells its extracted surface segments pass
//! through, unknown elsewhere.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use nalgebra::Point2;
use serde::Deserialize;

use crate::error::EvalError;
use crate::geom;
use crate::world::{Landmark, Pose, RobotSpec, SensorSpec, World};

/// What a map cell holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Occ {
    /// Known free.
    Free,
    /// Known occupied.
    Occupied,
    /// Not known (an obstacle for planning).
    Unknown,
}

impl Occ {
    /// Whether the cell is an obstacle for planning (occupied or unknown).
    pub fn is_obstacle(self) -> bool {
        self != Occ::Free
    }

    fn name(self) -> &'static str {
        match self {
            Occ::Free => "free",
            Occ::Occupied => "occupied",
            Occ::Unknown => "unknown",
        }
    }
}

/// Largest grid this module builds (cells); larger requests are refused.
pub const MAX_CELLS: usize = 100_000_000;

/// An occupancy grid: `width × height` square cells of side `resolution`, cell
/// `(col, row)` covering `[ox + col·res, ox + (col+1)·res] × [oy + row·res, oy + (row+1)·res]`
/// with `origin = [ox, oy]`; `cells` is row-major from the bottom row (row 0, lowest y),
/// like ROS's `OccupancyGrid`.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyRaster {
    /// World position of the lower-left corner of cell (0, 0) (m).
    pub origin: [f64; 2],
    /// Cell side (m).
    pub resolution: f64,
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `width · height` cells, row-major, bottom row first.
    pub cells: Vec<Occ>,
}

/// How pixel values become occupancy (the YAML `mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum MapMode {
    /// Three classes by the two thresholds.
    Trinary,
    /// Like trinary, translucent pixels unknown, values between the thresholds unknown here.
    Scale,
    /// Pixel values are occupancy percentages (0–100), others unknown.
    Raw,
}

/// The fields of a map_server YAML file, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct MapYaml {
    /// The image path as written in the file.
    pub image: String,
    /// The image path resolved against the YAML's folder.
    pub image_path: PathBuf,
    /// Metres per pixel.
    pub resolution: f64,
    /// `[x, y, yaw]` of the lower-left pixel corner.
    pub origin: [f64; 3],
    /// Whether dark pixels are free.
    pub negate: bool,
    /// Occupancy above which a pixel is occupied.
    pub occupied_thresh: f64,
    /// Occupancy below which a pixel is free.
    pub free_thresh: f64,
    /// The interpretation mode.
    pub mode: MapMode,
}

/// Threshold written by [`write_map_server`] (and the reader's default) for occupied.
pub const WRITE_OCCUPIED_THRESH: f64 = 0.65;
/// Free threshold written by [`write_map_server`]: 0.196, the classic ROS value, below
/// the occupancy 50/255 ≈ 0.19608 of the unknown shade 205.
pub const WRITE_FREE_THRESH: f64 = 0.196;
/// The reader's default free threshold when the YAML has none (Nav2's `map_saver` default).
pub const DEFAULT_FREE_THRESH: f64 = 0.25;

fn check_resolution(field: &str, res: f64) -> Result<(), EvalError> {
    if res.is_finite() && res > 0.0 {
        Ok(())
    } else {
        Err(EvalError::param(
            field,
            format!("must be a positive finite number of metres, got {res}"),
        ))
    }
}

impl OccupancyRaster {
    /// A `width × height` grid filled with `fill`. Errors: a resolution that is not
    /// positive and finite, a non-finite origin, an empty grid or more than
    /// [`MAX_CELLS`] cells.
    pub fn new(
        origin: [f64; 2],
        resolution: f64,
        width: usize,
        height: usize,
        fill: Occ,
    ) -> Result<OccupancyRaster, EvalError> {
        check_resolution("resolution", resolution)?;
        if !(origin[0].is_finite() && origin[1].is_finite()) {
            return Err(EvalError::param("origin", "must be finite numbers"));
        }
        if width == 0 || height == 0 {
            return Err(EvalError::param(
                "size",
                format!("the grid is empty ({width} × {height})"),
            ));
        }
        let n = width
            .checked_mul(height)
            .filter(|&n| n <= MAX_CELLS)
            .ok_or_else(|| {
                EvalError::param(
                    "size",
                    format!("{width} × {height} cells is more than {MAX_CELLS}"),
                )
            })?;
        Ok(OccupancyRaster {
            origin,
            resolution,
            width,
            height,
            cells: vec![fill; n],
        })
    }

    /// A grid of `resolution` cells covering `bounds` `[xmin, ymin, xmax, ymax]` (the last
    /// column and row may stick out), filled with `fill`.
    fn covering(
        bounds: [f64; 4],
        resolution: f64,
        fill: Occ,
    ) -> Result<OccupancyRaster, EvalError> {
        check_resolution("resolution", resolution)?;
        if !bounds.iter().all(|v| v.is_finite()) || bounds[0] >= bounds[2] || bounds[1] >= bounds[3]
        {
            return Err(EvalError::param(
                "bounds",
                format!("must be finite with xmin < xmax and ymin < ymax, got {bounds:?}"),
            ));
        }
        let count = |span: f64| {
            let c = (span / resolution - 1e-9).ceil();
            if c > MAX_CELLS as f64 {
                usize::MAX
            } else {
                (c as usize).max(1)
            }
        };
        let (w, h) = (count(bounds[2] - bounds[0]), count(bounds[3] - bounds[1]));
        OccupancyRaster::new([bounds[0], bounds[1]], resolution, w, h, fill)
    }

    /// The extent `[xmin, ymin, xmax, ymax]` of the grid.
    pub fn bounds(&self) -> [f64; 4] {
        [
            self.origin[0],
            self.origin[1],
            self.x_at(self.width),
            self.y_at(self.height),
        ]
    }

    fn x_at(&self, col: usize) -> f64 {
        self.origin[0] + col as f64 * self.resolution
    }

    fn y_at(&self, row: usize) -> f64 {
        self.origin[1] + row as f64 * self.resolution
    }

    /// The square `[x0, y0, x1, y1]` of cell `(col, row)`.
    pub fn cell_square(&self, col: usize, row: usize) -> [f64; 4] {
        [
            self.x_at(col),
            self.y_at(row),
            self.x_at(col + 1),
            self.y_at(row + 1),
        ]
    }

    /// The centre of cell `(col, row)`.
    pub fn cell_centre(&self, col: usize, row: usize) -> [f64; 2] {
        [
            self.origin[0] + (col as f64 + 0.5) * self.resolution,
            self.origin[1] + (row as f64 + 0.5) * self.resolution,
        ]
    }

    /// The cell containing `(x, y)` (a point on a shared edge goes to the upper/right
    /// cell), `None` outside the grid.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let i = ((x - self.origin[0]) / self.resolution).floor();
        let j = ((y - self.origin[1]) / self.resolution).floor();
        if !(i >= 0.0 && j >= 0.0 && i < self.width as f64 && j < self.height as f64) {
            return None;
        }
        Some((i as usize, j as usize))
    }

    /// The cell `(col, row)`, `None` outside the grid.
    pub fn get(&self, col: usize, row: usize) -> Option<Occ> {
        (col < self.width && row < self.height).then(|| self.cells[row * self.width + col])
    }

    /// Set cell `(col, row)` (ignored outside the grid).
    pub fn set(&mut self, col: usize, row: usize, v: Occ) {
        if col < self.width && row < self.height {
            self.cells[row * self.width + col] = v;
        }
    }

    /// Mark free every cell whose centre lies within `radius + margin` of one of the
    /// discs' centres: for a robot's own map, the landmark cylinders it knows — their
    /// outline in the scans would otherwise be occupied cells that hide them from the
    /// camera when the map is loaded as a world (where each landmark is a cylinder of its
    /// own). `O(Σ ((r + margin)/res)²)`.
    pub fn clear_discs(&mut self, discs: &[([f64; 2], f64)], margin: f64) {
        for (c, radius) in discs {
            let reach = radius + margin;
            if !(reach.is_finite() && c[0].is_finite() && c[1].is_finite()) {
                continue;
            }
            let Some((c0, r0, c1, r1)) =
                self.cell_range(c[0] - reach, c[1] - reach, c[0] + reach, c[1] + reach)
            else {
                continue;
            };
            for row in r0..=r1 {
                for col in c0..=c1 {
                    let m = self.cell_centre(col, row);
                    if (m[0] - c[0]).hypot(m[1] - c[1]) <= reach {
                        self.set(col, row, Occ::Free);
                    }
                }
            }
        }
    }

    /// A cell named as the image pixel a user would look up (column, row from the top).
    fn pixel_name(&self, col: usize, row: usize) -> String {
        format!(
            "image pixel (column {col}, row {} from the top)",
            self.height - 1 - row
        )
    }

    /// Numbers of free, occupied and unknown cells. `O(cells)`.
    pub fn counts(&self) -> [usize; 3] {
        let mut c = [0; 3];
        for v in &self.cells {
            c[match v {
                Occ::Free => 0,
                Occ::Occupied => 1,
                Occ::Unknown => 2,
            }] += 1;
        }
        c
    }

    /// Rasterise a world's true obstacles at `resolution`: the grid covers the bounds
    /// from their lower-left corner; a cell is occupied when an obstacle polygon, or the
    /// outside of the bounds, meets the cell's square shrunk by 10⁻⁹ of a cell on every
    /// side (so every obstacle is covered, and a polygon edge lying on a grid line does not
    /// spill into the neighbouring cell); every other cell is free. Landmarks are not
    /// drawn (they travel in the landmark list). `O(cells + Σ bbox cells · P)`.
    pub fn from_world(world: &World, resolution: f64) -> Result<OccupancyRaster, EvalError> {
        let mut r = OccupancyRaster::covering(world.bounds, resolution, Occ::Free)?;
        let eps = 1e-9 * resolution;
        let b = world.bounds;
        for row in 0..r.height {
            for col in 0..r.width {
                let s = r.cell_square(col, row);
                if s[2] - eps > b[2] || s[3] - eps > b[3] {
                    r.set(col, row, Occ::Occupied);
                }
            }
        }
        for o in &world.obstacles {
            let pts = o.points();
            let (mut lo, mut hi) = (pts[0], pts[0]);
            for p in &pts {
                lo = Point2::new(lo.x.min(p.x), lo.y.min(p.y));
                hi = Point2::new(hi.x.max(p.x), hi.y.max(p.y));
            }
            let Some((c0, r0, c1, r1)) = r.cell_range(lo.x, lo.y, hi.x, hi.y) else {
                continue;
            };
            for row in r0..=r1 {
                for col in c0..=c1 {
                    let s = r.cell_square(col, row);
                    if polygon_meets_box(&pts, [s[0] + eps, s[1] + eps, s[2] - eps, s[3] - eps]) {
                        r.set(col, row, Occ::Occupied);
                    }
                }
            }
        }
        Ok(r)
    }

    /// Range of cells (clamped to the grid) whose squares may meet the box, `None` when
    /// the box misses the grid.
    fn cell_range(
        &self,
        x0: f64,
        y0: f64,
        x1: f64,
        y1: f64,
    ) -> Option<(usize, usize, usize, usize)> {
        let f = |v: f64, o: f64, n: usize| {
            ((v - o) / self.resolution).floor().clamp(-1.0, n as f64) as i64
        };
        let (c0, c1) = (
            f(x0, self.origin[0], self.width),
            f(x1, self.origin[0], self.width),
        );
        let (r0, r1) = (
            f(y0, self.origin[1], self.height),
            f(y1, self.origin[1], self.height),
        );
        let (w, h) = (self.width as i64, self.height as i64);
        if c1 < 0 || r1 < 0 || c0 >= w || r0 >= h {
            return None;
        }
        Some((
            c0.max(0) as usize,
            r0.max(0) as usize,
            c1.min(w - 1) as usize,
            r1.min(h - 1) as usize,
        ))
    }

    /// The robot's own map: a grid of `resolution` cells over `bounds`
    /// `[xmin, ymin, xmax, ymax]`; a cell is free when its centre lies in one of the
    /// squares of side `free_cell_size` centred on `free_cells` (the cells the scanner
    /// swept, e.g. a coverage grid's free cells), occupied when one of the `segments`
    /// (extracted obstacle surfaces) passes through its square (an exact grid
    /// traversal, so a surface is a 4-connected line of cells one cell thick; occupied
    /// wins over free), and unknown otherwise. Non-finite points are an error.
    /// `O(cells + F·(size/res)² + Σ segment length / res)`.
    pub fn from_robot_map(
        bounds: [f64; 4],
        resolution: f64,
        free_cells: &[[f64; 2]],
        free_cell_size: f64,
        segments: &[([f64; 2], [f64; 2])],
    ) -> Result<OccupancyRaster, EvalError> {
        let mut r = OccupancyRaster::covering(bounds, resolution, Occ::Unknown)?;
        check_resolution("free_cell_size", free_cell_size)?;
        let h = free_cell_size / 2.0;
        for (k, c) in free_cells.iter().enumerate() {
            if !(c[0].is_finite() && c[1].is_finite()) {
                return Err(EvalError::param(format!("free_cells[{k}]"), "not finite"));
            }
            let Some((c0, r0, c1, r1)) = r.cell_range(c[0] - h, c[1] - h, c[0] + h, c[1] + h)
            else {
                continue;
            };
            for row in r0..=r1 {
                for col in c0..=c1 {
                    let m = r.cell_centre(col, row);
                    // Half-open squares: a centre on a shared edge belongs to one square.
                    if m[0] >= c[0] - h && m[0] < c[0] + h && m[1] >= c[1] - h && m[1] < c[1] + h {
                        r.set(col, row, Occ::Free);
                    }
                }
            }
        }
        for (k, (a, b)) in segments.iter().enumerate() {
            if !a.iter().chain(b.iter()).all(|v| v.is_finite()) {
                return Err(EvalError::param(format!("segments[{k}]"), "not finite"));
            }
            for (col, row) in r.traverse(*a, *b) {
                r.set(col, row, Occ::Occupied);
            }
        }
        Ok(r)
    }

    /// The cells whose squares the closed segment `a–b` passes through, in order
    /// (Amanatides–Woo traversal after clipping to the grid). `O(length / res)`.
    fn traverse(&self, a: [f64; 2], b: [f64; 2]) -> Vec<(usize, usize)> {
        let bd = self.bounds();
        let Some((a, b)) = clip_segment(a, b, bd) else {
            return Vec::new();
        };
        let res = self.resolution;
        let g = |p: [f64; 2]| [(p[0] - bd[0]) / res, (p[1] - bd[1]) / res];
        let (ga, gb) = (g(a), g(b));
        let clampc = |v: f64, n: usize| (v.floor().max(0.0) as usize).min(n - 1);
        let (mut i, mut j) = (clampc(ga[0], self.width), clampc(ga[1], self.height));
        let (ie, je) = (clampc(gb[0], self.width), clampc(gb[1], self.height));
        let (dx, dy) = (gb[0] - ga[0], gb[1] - ga[1]);
        let next = |g0: f64, d: f64, c: usize| {
            if d > 0.0 {
                ((c + 1) as f64 - g0) / d
            } else if d < 0.0 {
                (g0 - c as f64) / -d
            } else {
                f64::INFINITY
            }
        };
        let (mut tx, mut ty) = (next(ga[0], dx, i), next(ga[1], dy, j));
        let (sx, sy) = (1.0 / dx.abs(), 1.0 / dy.abs());
        let steps = i.abs_diff(ie) + j.abs_diff(je);
        let mut out = Vec::with_capacity(steps + 1);
        out.push((i, j));
        for _ in 0..steps {
            if (i == ie || tx > ty) && j != je {
                j = if dy > 0.0 { j + 1 } else { j - 1 };
                ty += sy;
            } else if i != ie {
                i = if dx > 0.0 { i + 1 } else { i - 1 };
                tx += sx;
            } else {
                break;
            }
            out.push((i, j));
        }
        out
    }

    /// The obstacle (occupied or unknown) cells merged into rectangles
    /// `[x0, y0, x1, y1]`: runs of obstacle cells per row, a run extending the rectangle
    /// above-below it when their column spans agree. The union of the rectangles is
    /// exactly the union of the obstacle cells' closed squares; sorted by bottom row, then
    /// column. `O(cells)`.
    pub fn obstacle_rectangles(&self) -> Vec<[f64; 4]> {
        self.rectangles_where(|o| o.is_obstacle())
    }

    fn rectangles_where(&self, pick: impl Fn(Occ) -> bool) -> Vec<[f64; 4]> {
        // Open rectangles keyed by column span → first row.
        let mut open: HashMap<(usize, usize), usize> = HashMap::new();
        let mut done: Vec<(usize, usize, usize, usize)> = Vec::new();
        for row in 0..=self.height {
            let mut runs: Vec<(usize, usize)> = Vec::new();
            if row < self.height {
                let line = &self.cells[row * self.width..(row + 1) * self.width];
                let mut c = 0;
                while c < self.width {
                    if pick(line[c]) {
                        let s = c;
                        while c < self.width && pick(line[c]) {
                            c += 1;
                        }
                        runs.push((s, c));
                    } else {
                        c += 1;
                    }
                }
            }
            let mut next: HashMap<(usize, usize), usize> = HashMap::with_capacity(runs.len());
            for run in runs {
                let start = open.remove(&run).unwrap_or(row);
                next.insert(run, start);
            }
            for ((c0, c1), r0) in open.drain() {
                done.push((r0, c0, row, c1));
            }
            open = next;
        }
        done.sort_unstable();
        done.into_iter()
            .map(|(r0, c0, r1, c1)| [self.x_at(c0), self.y_at(r0), self.x_at(c1), self.y_at(r1)])
            .collect()
    }

    /// The binary PGM (P5, maxval 255) of the trinary map: 254 free, 0 occupied, 205
    /// unknown, top row first. `O(cells)`.
    pub fn to_pgm(&self) -> Vec<u8> {
        let mut out = format!(
            "P5\n# qexplore occupancy map, {} m/cell\n{} {}\n255\n",
            self.resolution, self.width, self.height
        )
        .into_bytes();
        out.reserve(self.cells.len());
        for row in (0..self.height).rev() {
            for v in &self.cells[row * self.width..(row + 1) * self.width] {
                out.push(match v {
                    Occ::Free => 254,
                    Occ::Occupied => 0,
                    Occ::Unknown => 205,
                });
            }
        }
        out
    }

    /// The YAML text describing this map with image file `image_name` (trinary mode,
    /// thresholds [`WRITE_OCCUPIED_THRESH`] / [`WRITE_FREE_THRESH`], yaw 0).
    pub fn to_yaml(&self, image_name: &str) -> String {
        let quoted = serde_json::to_string(image_name).unwrap_or_else(|_| "\"map.pgm\"".into());
        format!(
            "image: {quoted}\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: {WRITE_OCCUPIED_THRESH}\nfree_thresh: {WRITE_FREE_THRESH}\n",
            fmt_f64(self.resolution),
            fmt_f64(self.origin[0]),
            fmt_f64(self.origin[1]),
        )
    }
}

/// A float as YAML reads it back to the same value (Rust's shortest round-trip form,
/// with a decimal point).
fn fmt_f64(v: f64) -> String {
    let s = format!("{v:?}");
    if s.contains(['.', 'e', 'E', 'n', 'i']) {
        s
    } else {
        format!("{s}.0")
    }
}

/// Whether the closed polygon (as a filled region) meets the closed box `[x0, y0, x1, y1]`.
/// `O(P)`.
fn polygon_meets_box(pts: &[Point2<f64>], b: [f64; 4]) -> bool {
    if b[0] > b[2] || b[1] > b[3] {
        return false;
    }
    if pts
        .iter()
        .any(|p| p.x >= b[0] && p.x <= b[2] && p.y >= b[1] && p.y <= b[3])
    {
        return true;
    }
    let centre = Point2::new(0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3]));
    if geom::point_in_polygon(&centre, pts) {
        return true;
    }
    let corners = [
        Point2::new(b[0], b[1]),
        Point2::new(b[2], b[1]),
        Point2::new(b[2], b[3]),
        Point2::new(b[0], b[3]),
    ];
    let n = pts.len();
    (0..n).any(|i| {
        let (p, q) = (&pts[i], &pts[(i + 1) % n]);
        (0..4).any(|k| geom::segments_intersect(p, q, &corners[k], &corners[(k + 1) % 4]))
    })
}

/// Clip the segment to the box (Liang–Barsky); `None` when it misses.
fn clip_segment(a: [f64; 2], b: [f64; 2], bd: [f64; 4]) -> Option<([f64; 2], [f64; 2])> {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, a[0] - bd[0]),
        (dx, bd[2] - a[0]),
        (-dy, a[1] - bd[1]),
        (dy, bd[3] - a[1]),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    (t0 <= t1).then(|| {
        (
            [a[0] + t0 * dx, a[1] + t0 * dy],
            [a[0] + t1 * dx, a[1] + t1 * dy],
        )
    })
}

/// Write `yaml_path` and, beside it, its image (the same name with extension `.pgm`):
/// see [`OccupancyRaster::to_yaml`] and [`OccupancyRaster::to_pgm`]. Each file goes to a
/// temporary file in the same folder first and is renamed into place only when both
/// were written. Errors name the file.
pub fn write_map_server(yaml_path: &Path, raster: &OccupancyRaster) -> Result<(), EvalError> {
    let pgm_path = yaml_path.with_extension("pgm");
    if pgm_path == yaml_path {
        return Err(EvalError::file(
            yaml_path.display(),
            "the map YAML must not have the extension .pgm",
        ));
    }
    let image_name = pgm_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| EvalError::file(yaml_path.display(), "not a file name"))?;
    let files = [
        (
            yaml_path.to_path_buf(),
            raster.to_yaml(&image_name).into_bytes(),
        ),
        (pgm_path, raster.to_pgm()),
    ];
    let tmp = |p: &Path| {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        p.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
    };
    for (p, bytes) in &files {
        if let Err(e) = std::fs::write(tmp(p), bytes) {
            for (q, _) in &files {
                let _ = std::fs::remove_file(tmp(q));
            }
            return Err(EvalError::file(p.display(), format!("cannot write: {e}")));
        }
    }
    for (p, _) in &files {
        std::fs::rename(tmp(p), p)
            .map_err(|e| EvalError::file(p.display(), format!("cannot write: {e}")))?;
    }
    Ok(())
}

/// A YAML value as the map file may hold it (enough to check each field's type).
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum YVal {
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Seq(Vec<YVal>),
    Map(BTreeMap<String, YVal>),
    Null(()),
}

impl YVal {
    fn describe(&self) -> String {
        match self {
            YVal::Bool(b) => format!("the boolean {b}"),
            YVal::Int(i) => format!("the integer {i}"),
            YVal::Float(f) => format!("the number {f}"),
            YVal::Str(s) => format!("the string `{s}`"),
            YVal::Seq(v) => format!("a list of {} items", v.len()),
            YVal::Map(m) => format!("a mapping of {} keys", m.len()),
            YVal::Null(()) => "null".into(),
        }
    }

    fn number(&self) -> Option<f64> {
        match self {
            YVal::Int(i) => Some(*i as f64),
            YVal::Float(f) => Some(*f),
            _ => None,
        }
    }
}

/// Parse and validate a map_server YAML text; `path` names the file in errors and
/// anchors a relative image path. Errors are `FILE: field: reason`.
pub fn parse_map_yaml(text: &str, path: &Path) -> Result<MapYaml, EvalError> {
    let file = path.display().to_string();
    let bad = |field: &str, msg: String| EvalError::file(&file, format!("{field}: {msg}"));
    let doc: BTreeMap<String, YVal> = serde_saphyr::from_str(text).map_err(|e| {
        let msg = e.to_string();
        let first = msg.lines().next().unwrap_or("").to_string();
        EvalError::file(&file, format!("not a map_server YAML mapping: {first}"))
    })?;
    let num = |field: &str, default: Option<f64>| -> Result<f64, EvalError> {
        match doc.get(field) {
            None | Some(YVal::Null(())) => {
                default.ok_or_else(|| bad(field, "missing (a required field)".into()))
            }
            Some(v) => match v.number() {
                Some(x) if x.is_finite() => Ok(x),
                _ => Err(bad(
                    field,
                    format!("expected a finite number, got {}", v.describe()),
                )),
            },
        }
    };
    let image = match doc.get("image") {
        Some(YVal::Str(s)) if !s.trim().is_empty() => s.clone(),
        Some(YVal::Str(_)) => return Err(bad("image", "is empty".into())),
        None | Some(YVal::Null(())) => {
            return Err(bad("image", "missing (a required field)".into()));
        }
        Some(v) => {
            return Err(bad(
                "image",
                format!("expected a file name, got {}", v.describe()),
            ));
        }
    };
    let resolution = num("resolution", None)?;
    if resolution <= 0.0 {
        return Err(bad(
            "resolution",
            format!("must be a positive number of metres per pixel, got {resolution}"),
        ));
    }
    let origin = match doc.get("origin") {
        None | Some(YVal::Null(())) => {
            return Err(bad("origin", "missing (a required field)".into()));
        }
        Some(YVal::Seq(v)) if v.len() == 3 => {
            let mut o = [0.0; 3];
            for (i, x) in v.iter().enumerate() {
                o[i] = match x.number() {
                    Some(n) if n.is_finite() => n,
                    _ => {
                        return Err(bad(
                            &format!("origin[{i}]"),
                            format!("expected a finite number, got {}", x.describe()),
                        ));
                    }
                };
            }
            o
        }
        Some(v) => {
            return Err(bad(
                "origin",
                format!(
                    "expected a list [x, y, yaw] of 3 numbers, got {}",
                    v.describe()
                ),
            ));
        }
    };
    if origin[2].abs() > 1e-12 {
        return Err(bad(
            "origin[2]",
            format!(
                "a nonzero yaw ({}) is not supported: rotate the image so that the map is axis-aligned and set the yaw to 0",
                origin[2]
            ),
        ));
    }
    let negate = match doc.get("negate") {
        None | Some(YVal::Null(())) => false,
        Some(YVal::Bool(b)) => *b,
        Some(YVal::Int(i)) => *i != 0,
        Some(v) => {
            return Err(bad(
                "negate",
                format!("expected 0, 1 or a boolean, got {}", v.describe()),
            ));
        }
    };
    let occupied_thresh = num("occupied_thresh", Some(WRITE_OCCUPIED_THRESH))?;
    let free_thresh = num("free_thresh", Some(DEFAULT_FREE_THRESH))?;
    for (f, v) in [
        ("occupied_thresh", occupied_thresh),
        ("free_thresh", free_thresh),
    ] {
        if !(0.0..=1.0).contains(&v) {
            return Err(bad(f, format!("must be in [0, 1], got {v}")));
        }
    }
    if free_thresh >= occupied_thresh {
        return Err(bad(
            "free_thresh",
            format!("must be below occupied_thresh ({occupied_thresh}), got {free_thresh}"),
        ));
    }
    let mode = match doc.get("mode") {
        None | Some(YVal::Null(())) => MapMode::Trinary,
        Some(YVal::Str(s)) => match s.as_str() {
            "trinary" => MapMode::Trinary,
            "scale" => MapMode::Scale,
            "raw" => MapMode::Raw,
            other => {
                return Err(bad(
                    "mode",
                    format!("`{other}` is not one of trinary, scale, raw"),
                ));
            }
        },
        Some(v) => {
            return Err(bad(
                "mode",
                format!("expected trinary, scale or raw, got {}", v.describe()),
            ));
        }
    };
    let img = Path::new(&image);
    let image_path = if img.is_absolute() {
        img.to_path_buf()
    } else {
        path.parent().unwrap_or(Path::new("")).join(img)
    };
    Ok(MapYaml {
        image,
        image_path,
        resolution,
        origin,
        negate,
        occupied_thresh,
        free_thresh,
        mode,
    })
}

/// Read a map_server map: the YAML at `yaml_path` and its image, classified per the
/// module documentation. Errors name the file and the fault (a missing or unreadable
/// YAML or image, a bad field). `O(pixels)`.
pub fn read_map_server(yaml_path: &Path) -> Result<(MapYaml, OccupancyRaster), EvalError> {
    let file = yaml_path.display().to_string();
    let text = std::fs::read_to_string(yaml_path)
        .map_err(|e| EvalError::file(&file, format!("cannot read: {e}")))?;
    let y = parse_map_yaml(&text, yaml_path)?;
    let ifile = y.image_path.display().to_string();
    if !y.image_path.exists() {
        return Err(EvalError::file(
            &ifile,
            format!("image not found (the `image` field of {file})"),
        ));
    }
    let img = image::io::Reader::open(&y.image_path)
        .and_then(|r| r.with_guessed_format())
        .map_err(|e| EvalError::file(&ifile, format!("cannot read: {e}")))?
        .decode()
        .map_err(|e| {
            EvalError::file(&ifile, format!("unreadable image (PGM P2/P5 or PNG): {e}"))
        })?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mut raster =
        OccupancyRaster::new([y.origin[0], y.origin[1]], y.resolution, w, h, Occ::Unknown)
            .map_err(|e| EvalError::file(&ifile, e.to_string()))?;
    let has_alpha = img.color().has_alpha();
    let rgba = img.to_rgba16();
    const MAX: f64 = 65535.0;
    for (x, yy, px) in rgba.enumerate_pixels() {
        let [r, g, b, a] = px.0.map(f64::from);
        let shade = if y.mode == MapMode::Trinary && has_alpha {
            (r + g + b + a) / (4.0 * MAX)
        } else {
            (r + g + b) / (3.0 * MAX)
        };
        let occ = if y.negate { shade } else { 1.0 - shade };
        let classify = |p: f64| {
            if p > y.occupied_thresh {
                Occ::Occupied
            } else if p < y.free_thresh {
                Occ::Free
            } else {
                Occ::Unknown
            }
        };
        let v = match y.mode {
            MapMode::Trinary => classify(occ),
            MapMode::Scale if has_alpha && a < MAX => Occ::Unknown,
            MapMode::Scale => classify(occ),
            MapMode::Raw => {
                let v = (shade * 255.0).round();
                if v <= 100.0 {
                    classify(v / 100.0)
                } else {
                    Occ::Unknown
                }
            }
        };
        raster.set(x as usize, h - 1 - yy as usize, v);
    }
    Ok((y, raster))
}

/// Read a landmark list `[{"id", "x", "y", "radius"}, ...]` (JSON). Errors name the file
/// and serde's line and column; values are checked with the world (see [`map_world`]).
pub fn load_landmarks(path: &Path) -> Result<Vec<Landmark>, EvalError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| EvalError::file(&file, format!("cannot read: {e}")))?;
    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct L {
        id: u32,
        x: f64,
        y: f64,
        radius: f64,
    }
    let v: Vec<L> = serde_json::from_str(&text).map_err(|e| {
        EvalError::file(
            &file,
            format!("expected a JSON list of {{\"id\", \"x\", \"y\", \"radius\"}}: {e}"),
        )
    })?;
    Ok(v.into_iter()
        .map(|l| Landmark {
            id: l.id,
            x: l.x,
            y: l.y,
            radius: l.radius,
        })
        .collect())
}

/// The landmark list of a world in the format [`load_landmarks`] reads.
pub fn landmarks_json(world: &World) -> String {
    serde_json::to_string_pretty(&world.landmarks).unwrap_or_else(|_| "[]".into())
}

/// Parse a start pose `X,Y,THETA` (metres, metres, radians). Errors name the fault.
pub fn parse_start(text: &str) -> Result<Pose, EvalError> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(EvalError::param(
            "start",
            format!("expected X,Y,THETA (three numbers separated by commas), got `{text}`"),
        ));
    }
    let mut v = [0.0; 3];
    for (i, p) in parts.iter().enumerate() {
        v[i] = p
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| EvalError::param("start", format!("`{p}` is not a finite number")))?;
    }
    Ok(Pose {
        x: v[0],
        y: v[1],
        theta: v[2],
    })
}

/// Turn a raster into a world (see the module documentation): obstacle cells as
/// rectangle polygons, bounds = the grid's extent, default robot and sensor. The start
/// and the landmark centres are checked against the raster: the error names the cell
/// (as an image pixel, column and row from the top) and whether it is occupied or
/// unknown. `source` names the map in errors. `O(cells + L)`.
pub fn world_from_raster(
    raster: &OccupancyRaster,
    name: &str,
    landmarks: Vec<Landmark>,
    start: Pose,
    source: &str,
) -> Result<World, EvalError> {
    let r = raster;
    for (k, l) in landmarks.iter().enumerate() {
        if !(l.x.is_finite() && l.y.is_finite() && l.radius.is_finite() && l.radius > 0.0) {
            return Err(EvalError::file(
                source,
                format!(
                    "landmarks[{k}] (id {}): needs a finite centre and a positive radius",
                    l.id
                ),
            ));
        }
        if let Some((c, rw)) = r.cell_of(l.x, l.y) {
            let v = r.cells[rw * r.width + c];
            if v.is_obstacle() {
                return Err(EvalError::file(
                    source,
                    format!(
                        "landmarks[{k}] (id {}): centre ({}, {}) is in an {} cell ({}); a landmark is a cylinder of its own: mark its cells free in the map",
                        l.id,
                        l.x,
                        l.y,
                        v.name(),
                        r.pixel_name(c, rw)
                    ),
                ));
            }
        }
    }
    check_start(r, &start, RobotSpec::default().radius, source)?;
    let obstacles = r
        .obstacle_rectangles()
        .into_iter()
        .map(|b| crate::world::Obstacle {
            polygon: vec![[b[0], b[1]], [b[2], b[1]], [b[2], b[3]], [b[0], b[3]]],
        })
        .collect();
    let world = World {
        name: name.to_string(),
        bounds: r.bounds(),
        landmarks,
        obstacles,
        start,
        robot: RobotSpec::default(),
        sensor: SensorSpec::default(),
    };
    world
        .validate()
        .map_err(|e| EvalError::file(source, e.to_string()))?;
    Ok(world)
}

/// The start's cell and the cells the robot disc overlaps must be free.
fn check_start(
    r: &OccupancyRaster,
    start: &Pose,
    radius: f64,
    source: &str,
) -> Result<(), EvalError> {
    let pixel = |col: usize, row: usize| r.pixel_name(col, row);
    let Some((c, rw)) = r.cell_of(start.x, start.y) else {
        let b = r.bounds();
        return Err(EvalError::file(
            source,
            format!(
                "start ({}, {}) is outside the map [{}, {}] × [{}, {}]",
                start.x, start.y, b[0], b[2], b[1], b[3]
            ),
        ));
    };
    let v = r.cells[rw * r.width + c];
    if v.is_obstacle() {
        return Err(EvalError::file(
            source,
            format!(
                "start ({}, {}) is in an {} cell ({})",
                start.x,
                start.y,
                v.name(),
                pixel(c, rw)
            ),
        ));
    }
    if let Some((c0, r0, c1, r1)) = r.cell_range(
        start.x - radius,
        start.y - radius,
        start.x + radius,
        start.y + radius,
    ) {
        for row in r0..=r1 {
            for col in c0..=c1 {
                let v = r.cells[row * r.width + col];
                if !v.is_obstacle() {
                    continue;
                }
                let s = r.cell_square(col, row);
                let dx = (s[0] - start.x).max(start.x - s[2]).max(0.0);
                let dy = (s[1] - start.y).max(start.y - s[3]).max(0.0);
                if dx.hypot(dy) < radius {
                    return Err(EvalError::file(
                        source,
                        format!(
                            "start ({}, {}): the robot disc (radius {radius} m) overlaps an {} cell ({})",
                            start.x,
                            start.y,
                            v.name(),
                            pixel(col, row)
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// Load a map_server map as a world: [`read_map_server`], the landmarks of
/// `landmarks` (none when `None`), the start pose, then [`world_from_raster`]; the
/// world is named after the YAML file's stem. Errors name the file and the fault.
pub fn map_world(
    yaml_path: &Path,
    landmarks: Option<&Path>,
    start: Pose,
) -> Result<World, EvalError> {
    let (_, raster) = read_map_server(yaml_path)?;
    let lms = match landmarks {
        Some(p) => load_landmarks(p)?,
        None => Vec::new(),
    };
    let name = yaml_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "map".into());
    world_from_raster(&raster, &name, lms, start, &yaml_path.display().to_string())
}

/// Whether a world argument names a map_server YAML file (extension `.yaml` or `.yml`).
pub fn is_map_yaml(spec: &str) -> bool {
    let ext = Path::new(spec)
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    matches!(ext.as_deref(), Some("yaml" | "yml"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raster(rows: &[&str]) -> OccupancyRaster {
        // rows given top first; '#' occupied, '?' unknown, '.' free
        let h = rows.len();
        let w = rows[0].len();
        let mut r = OccupancyRaster::new([0.0, 0.0], 1.0, w, h, Occ::Free).unwrap();
        for (k, line) in rows.iter().enumerate() {
            for (c, ch) in line.chars().enumerate() {
                r.set(
                    c,
                    h - 1 - k,
                    match ch {
                        '#' => Occ::Occupied,
                        '?' => Occ::Unknown,
                        _ => Occ::Free,
                    },
                );
            }
        }
        r
    }

    #[test]
    fn rectangles_cover_exactly_the_obstacle_cells() {
        let r = raster(&["##..?", "##..?", "#...#", "....."]);
        let rects = r.obstacle_rectangles();
        for row in 0..r.height {
            for col in 0..r.width {
                let m = r.cell_centre(col, row);
                let inside = rects
                    .iter()
                    .any(|b| m[0] > b[0] && m[0] < b[2] && m[1] > b[1] && m[1] < b[3]);
                assert_eq!(
                    inside,
                    r.get(col, row).unwrap().is_obstacle(),
                    "{col},{row}"
                );
            }
        }
        // the 2×2 block, the lone cell below it, and the unknown column with the
        // occupied cell under it (same span)
        assert_eq!(rects.len(), 3, "{rects:?}");
        let area: f64 = rects.iter().map(|b| (b[2] - b[0]) * (b[3] - b[1])).sum();
        assert_eq!(area, 8.0);
    }

    #[test]
    fn traversal_is_four_connected_and_exact() {
        let r = OccupancyRaster::new([0.0, 0.0], 1.0, 10, 10, Occ::Unknown).unwrap();
        let cells = r.traverse([0.5, 0.5], [7.5, 3.2]);
        assert_eq!(cells[0], (0, 0));
        assert_eq!(*cells.last().unwrap(), (7, 3));
        for w in cells.windows(2) {
            assert_eq!(w[0].0.abs_diff(w[1].0) + w[0].1.abs_diff(w[1].1), 1);
        }
        // every cell on the list is met by the segment (sampled finely)
        let hit = |c: (usize, usize)| {
            (0..=10000).any(|k| {
                let t = k as f64 / 10000.0;
                let (x, y) = (0.5 + 7.0 * t, 0.5 + 2.7 * t);
                x >= c.0 as f64 && x <= c.0 as f64 + 1.0 && y >= c.1 as f64 && y <= c.1 as f64 + 1.0
            })
        };
        assert!(cells.iter().all(|&c| hit(c)));
        // a segment leaving the grid is clipped
        let out = r.traverse([-5.0, 5.5], [20.0, 5.5]);
        assert_eq!(out.len(), 10);
    }

    #[test]
    fn pgm_values_and_yaml_text() {
        let r = raster(&["#?", ".."]);
        let pgm = r.to_pgm();
        assert!(pgm.ends_with(&[0, 205, 254, 254]));
        let y = r.to_yaml("m.pgm");
        let parsed = parse_map_yaml(&y, Path::new("/tmp/m.yaml")).unwrap();
        assert_eq!(parsed.image_path, Path::new("/tmp/m.pgm"));
        assert_eq!(parsed.free_thresh, WRITE_FREE_THRESH);
        assert_eq!(parsed.mode, MapMode::Trinary);
        // 205 reads back as unknown, 254 as free
        let p205 = 1.0 - 205.0 / 255.0;
        assert!(p205 >= parsed.free_thresh && p205 <= parsed.occupied_thresh);
        assert!(1.0 - 254.0 / 255.0 < parsed.free_thresh);
    }

    #[test]
    fn yaml_faults_name_the_field() {
        let p = Path::new("m.yaml");
        let err = |t: &str| parse_map_yaml(t, p).unwrap_err().to_string();
        let ok = "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n";
        assert!(parse_map_yaml(ok, p).is_ok());
        assert!(err("resolution: 0.05\norigin: [0,0,0]\n").contains("m.yaml: image: missing"));
        assert!(
            err("image: m.pgm\nresolution: -1\norigin: [0,0,0]\n").contains("m.yaml: resolution:")
        );
        assert!(
            err("image: m.pgm\nresolution: abc\norigin: [0,0,0]\n")
                .contains("resolution: expected a finite number")
        );
        assert!(
            err("image: m.pgm\nresolution: 0.1\norigin: [0,0]\n")
                .contains("origin: expected a list")
        );
        assert!(
            err("image: m.pgm\nresolution: 0.1\norigin: [0,0,0.5]\n")
                .contains("origin[2]: a nonzero yaw")
        );
        assert!(err(&format!("{ok}mode: fancy\n")).contains("mode: `fancy`"));
        assert!(err(&format!("{ok}free_thresh: 0.9\n")).contains("free_thresh: must be below"));
        assert!(err(&format!("{ok}negate: maybe\n")).contains("negate:"));
        assert!(err("[1, 2]").contains("m.yaml: not a map_server YAML"));
    }

    #[test]
    fn start_checks_name_the_pixel() {
        let r = raster(&["#....", ".....", "....."]);
        let e = check_start(
            &r,
            &Pose {
                x: 0.5,
                y: 2.5,
                theta: 0.0,
            },
            0.2,
            "m.yaml",
        )
        .unwrap_err();
        assert!(
            e.to_string()
                .contains("occupied cell (image pixel (column 0, row 0"),
            "{e}"
        );
        let e = check_start(
            &r,
            &Pose {
                x: 1.1,
                y: 1.9,
                theta: 0.0,
            },
            0.2,
            "m.yaml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("robot disc"), "{e}");
        check_start(
            &r,
            &Pose {
                x: 2.5,
                y: 1.5,
                theta: 0.0,
            },
            0.2,
            "m.yaml",
        )
        .unwrap();
    }

    #[test]
    fn robot_map_marks_free_surfaces_and_unknown() {
        let free: Vec<[f64; 2]> = (0..5).map(|i| [0.25 + 0.5 * i as f64, 0.25]).collect();
        let r = OccupancyRaster::from_robot_map(
            [0.0, 0.0, 3.0, 2.0],
            0.1,
            &free,
            0.5,
            &[([0.0, 1.05], [3.0, 1.05])],
        )
        .unwrap();
        assert_eq!((r.width, r.height), (30, 20));
        assert_eq!(r.get(3, 2), Some(Occ::Free));
        assert_eq!(r.get(27, 4), Some(Occ::Unknown));
        assert_eq!(r.get(29, 2), Some(Occ::Unknown));
        assert_eq!(r.get(5, 10), Some(Occ::Occupied));
        assert_eq!(r.counts()[1], 30);
        assert!(OccupancyRaster::from_robot_map([0.0, 0.0, 1.0, 1.0], 0.0, &[], 1.0, &[]).is_err());
    }
}
