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

mod raster;
mod read;
mod world;
mod write;

pub use raster::*;
pub use read::*;
pub use world::*;
pub use write::*;

#[cfg(test)]
mod tests {
    use super::world::check_start;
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
