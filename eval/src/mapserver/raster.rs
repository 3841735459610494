//! The occupancy raster: cells, rasterising a world or a robot's map, and the
//! rectangles whose union is exactly the obstacle cells.

use super::*;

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

    pub(super) fn name(self) -> &'static str {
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
    pub(super) fn pixel_name(&self, col: usize, row: usize) -> String {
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
    pub(super) fn cell_range(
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
    pub(super) fn traverse(&self, a: [f64; 2], b: [f64; 2]) -> Vec<(usize, usize)> {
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
