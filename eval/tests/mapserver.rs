//! map_server maps: a built-in world survives world → raster → files → raster → world
//! with the same obstacle cells, plans on the result are collision-free in the original
//! world, the three modes and both image formats read as Nav2 reads them, and every
//! fault names its file.

use std::path::{Path, PathBuf};

use eval::mapserver::{
    Occ, OccupancyRaster, landmarks_json, load_landmarks, map_world, read_map_server,
    world_from_raster, write_map_server,
};
use eval::world::{Pose, World};
use topo_graph::collision::{DiscChecker, Point, ValidityChecker};
use topo_graph::prm::{Prm, PrmParams};

/// A fresh, empty scratch folder for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("qexplore-mapserver-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn obstacle_cells(r: &OccupancyRaster) -> Vec<bool> {
    r.cells.iter().map(|c| c.is_obstacle()).collect()
}

#[test]
fn office_round_trip_keeps_the_cells_and_plans_safely() {
    let world = World::builtin("office").unwrap();
    let raster = OccupancyRaster::from_world(&world, 0.05).unwrap();
    assert_eq!((raster.width, raster.height), (320, 200));
    let dir = scratch("office");
    let yaml = dir.join("office.yaml");
    write_map_server(&yaml, &raster).unwrap();
    assert!(dir.join("office.pgm").exists());
    std::fs::write(dir.join("landmarks.json"), landmarks_json(&world)).unwrap();

    let (meta, back) = read_map_server(&yaml).unwrap();
    assert_eq!(meta.resolution, 0.05);
    assert_eq!(back.origin, raster.origin);
    assert_eq!(back.cells, raster.cells);

    let w2 = map_world(&yaml, Some(&dir.join("landmarks.json")), world.start).unwrap();
    assert_eq!(w2.landmarks, world.landmarks);
    assert_eq!(w2.bounds, [0.0, 0.0, 16.0, 10.0]);
    // The polygons are the raster: rasterising them again gives the same cells.
    let again = OccupancyRaster::from_world(&w2, 0.05).unwrap();
    let (a, b) = (obstacle_cells(&again), obstacle_cells(&raster));
    let diff: Vec<(usize, usize)> = (0..a.len())
        .filter(|&k| a[k] != b[k])
        .map(|k| (k % raster.width, k / raster.width))
        .collect();
    assert!(
        diff.is_empty(),
        "{} cells differ, first {:?}",
        diff.len(),
        &diff[..diff.len().min(8)]
    );
    // Conservative: every point of an original obstacle is inside a map polygon.
    for o in &world.obstacles {
        let pts = o.points();
        for k in 0..pts.len() {
            let p = pts[k] + (pts[(k + 1) % pts.len()] - pts[k]) * 0.37;
            assert!(
                w2.clearance(&p) <= 1e-9,
                "{p} of an obstacle is free in the map"
            );
        }
    }
    // A plan on the map world (landmarks included, as `qexplore plan` does) is
    // collision-free against the original polygons.
    let set = w2.obstacle_set(true).unwrap();
    let checker = DiscChecker::new(&set, w2.robot.radius).unwrap();
    let b = w2.bounds;
    let mut prm = Prm::build(
        &checker,
        Point::new(b[0], b[1]),
        Point::new(b[2], b[3]),
        PrmParams::default(),
    )
    .unwrap();
    let path = prm
        .plan(&checker, Point::new(1.0, 5.0), Point::new(14.5, 8.5))
        .expect("a path through the office map");
    for s in path.points.windows(2) {
        assert!(world.segment_clearance(&s[0], &s[1]) >= world.robot.radius - 1e-9);
        assert!(checker.motion_valid(s[0], s[1]));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_robot_map_written_and_read_back_plans() {
    // Free scanned band, a surface along its top, unknown beyond.
    let free: Vec<[f64; 2]> = (0..40)
        .flat_map(|i| (0..8).map(move |j| [0.1 + 0.2 * i as f64, 0.1 + 0.2 * j as f64]))
        .collect();
    let r = OccupancyRaster::from_robot_map(
        [0.0, 0.0, 8.0, 3.0],
        0.05,
        &free,
        0.2,
        &[([0.0, 1.62], [8.0, 1.62])],
    )
    .unwrap();
    let dir = scratch("robot");
    let yaml = dir.join("map.yaml");
    write_map_server(&yaml, &r).unwrap();
    let (_, back) = read_map_server(&yaml).unwrap();
    assert_eq!(back.cells, r.cells);
    let start = Pose {
        x: 0.5,
        y: 0.8,
        theta: 0.0,
    };
    let w = map_world(&yaml, None, start).unwrap();
    let set = w.obstacle_set(true).unwrap();
    let checker = DiscChecker::new(&set, w.robot.radius).unwrap();
    let mut prm = Prm::build(
        &checker,
        Point::new(0.0, 0.0),
        Point::new(8.0, 3.0),
        PrmParams::default(),
    )
    .unwrap();
    let path = prm.plan(&checker, Point::new(0.5, 0.8), Point::new(7.5, 0.8));
    assert!(path.is_ok(), "{path:?}");
    // Nothing passes through the unknown part.
    assert!(!checker.is_valid(Point::new(4.0, 2.5)));
    let _ = std::fs::remove_dir_all(&dir);
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

const YAML: &str = "image: m.pgm\nresolution: 0.5\norigin: [-1.0, 2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

#[test]
fn ascii_pgm_with_sixteen_bit_values_reads_top_row_as_highest() {
    let dir = scratch("p2");
    // 3 × 2, maxval 1000: top row free / unknown / occupied, bottom row all free.
    write(
        &dir,
        "m.pgm",
        b"P2\n# comment\n3 2\n1000\n1000 700 0\n999 1000 1000\n",
    );
    let y = write(&dir, "m.yaml", YAML.as_bytes());
    let (_, r) = read_map_server(&y).unwrap();
    assert_eq!(r.origin, [-1.0, 2.0]);
    assert_eq!(r.get(0, 1), Some(Occ::Free));
    assert_eq!(r.get(1, 1), Some(Occ::Unknown));
    assert_eq!(r.get(2, 1), Some(Occ::Occupied));
    assert_eq!(r.get(0, 0), Some(Occ::Free));
    assert_eq!(r.bounds(), [-1.0, 2.0, 0.5, 3.0]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn negate_scale_and_raw_modes() {
    let dir = scratch("modes");
    write(&dir, "m.pgm", b"P5\n3 1\n255\n\x00\xcd\xfe");
    let y = write(
        &dir,
        "m.yaml",
        YAML.replace("negate: 0", "negate: 1").as_bytes(),
    );
    let (_, r) = read_map_server(&y).unwrap();
    assert_eq!(r.cells, vec![Occ::Free, Occ::Occupied, Occ::Occupied]);

    // PNG, grey + alpha, scale mode: the translucent pixel is unknown.
    let img = image::GrayAlphaImage::from_raw(3, 1, vec![0, 255, 254, 255, 254, 100]).unwrap();
    img.save(dir.join("s.png")).unwrap();
    let y = write(
        &dir,
        "s.yaml",
        YAML.replace("m.pgm", "s.png")
            .replace("free_thresh: 0.196", "free_thresh: 0.196\nmode: scale")
            .as_bytes(),
    );
    let (_, r) = read_map_server(&y).unwrap();
    assert_eq!(r.cells, vec![Occ::Occupied, Occ::Free, Occ::Unknown]);

    // Raw: values are percentages; above 100 unknown.
    write(&dir, "r.pgm", b"P5\n4 1\n255\n\x00\x64\x28\xff");
    let y = write(
        &dir,
        "r.yaml",
        YAML.replace("m.pgm", "r.pgm")
            .replace("negate: 0", "negate: 0\nmode: raw")
            .as_bytes(),
    );
    let (_, r) = read_map_server(&y).unwrap();
    assert_eq!(
        r.cells,
        vec![Occ::Free, Occ::Occupied, Occ::Unknown, Occ::Unknown]
    );

    // RGB PNG averages the channels (not luminance): (255, 255, 0) → shade 2/3 → p 1/3.
    let img = image::RgbImage::from_raw(1, 1, vec![255, 255, 0]).unwrap();
    img.save(dir.join("c.png")).unwrap();
    let y = write(&dir, "c.yaml", YAML.replace("m.pgm", "c.png").as_bytes());
    let (_, r) = read_map_server(&y).unwrap();
    assert_eq!(r.cells, vec![Occ::Unknown]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn faults_name_the_file() {
    let dir = scratch("faults");
    let y = write(&dir, "m.yaml", YAML.as_bytes());
    let e = read_map_server(&y).unwrap_err().to_string();
    assert!(
        e.contains("m.pgm: image not found") && e.contains("m.yaml"),
        "{e}"
    );

    write(&dir, "m.pgm", b"P5\n3 1\n255\n\x00");
    let e = read_map_server(&y).unwrap_err().to_string();
    assert!(e.contains("m.pgm: unreadable image"), "{e}");

    let bad = write(&dir, "b.yaml", YAML.replace("0.5", "0").as_bytes());
    let e = read_map_server(&bad).unwrap_err().to_string();
    assert!(
        e.contains("b.yaml: resolution: must be a positive number"),
        "{e}"
    );

    let e = read_map_server(&dir.join("none.yaml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("none.yaml: cannot read"), "{e}");

    // Start in an occupied cell, named as an image pixel.
    write(&dir, "m.pgm", b"P5\n3 1\n255\n\x00\xfe\xfe");
    let e = map_world(
        &y,
        None,
        Pose {
            x: -0.8,
            y: 2.2,
            theta: 0.0,
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains(
            "m.yaml: start (-0.8, 2.2) is in an occupied cell (image pixel (column 0, row 0"
        ),
        "{e}"
    );

    // Landmark files.
    let l = write(&dir, "l.json", b"[{\"id\": 1, \"x\": 0.0, \"y\": 2.2}]");
    let e = load_landmarks(&l).unwrap_err().to_string();
    assert!(
        e.contains("l.json: expected a JSON list") && e.contains("radius"),
        "{e}"
    );
    let l = write(
        &dir,
        "l.json",
        b"[{\"id\": 1, \"x\": 0.0, \"y\": 2.2, \"radius\": -1}]",
    );
    let lms = load_landmarks(&l).unwrap();
    let (_, r) = read_map_server(&y).unwrap();
    let e = world_from_raster(
        &r,
        "m",
        lms,
        Pose {
            x: 0.25,
            y: 2.25,
            theta: 0.0,
        },
        "m.yaml",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("m.yaml: landmarks[0]"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn landmarks_drawn_into_a_map_hide_them_until_cleared() {
    // A robot-made map shows a landmark's outline as occupied cells, which hide the
    // cylinder from the camera; clearing the known cylinders first makes it visible.
    let mut r = OccupancyRaster::new([0.0, 0.0], 0.05, 100, 100, Occ::Free).unwrap();
    for row in 0..100 {
        for col in 0..100 {
            let m = r.cell_centre(col, row);
            let d = (m[0] - 2.5).hypot(m[1] - 2.5);
            if (d - 0.1).abs() < 0.04 {
                r.set(col, row, Occ::Occupied);
            }
        }
    }
    let lm = eval::world::Landmark {
        id: 7,
        x: 2.5,
        y: 2.5,
        radius: 0.1,
    };
    let start = Pose {
        x: 1.0,
        y: 2.5,
        theta: 0.0,
    };
    let seen = |r: &OccupancyRaster| {
        let w = world_from_raster(r, "m", vec![lm], start, "m").unwrap();
        let mut sim = eval::sim::Sim::new(&w, eval::sim::SimParams::default(), 1).unwrap();
        (sim.observe_landmarks().len(), w.obstacles.len())
    };
    assert_eq!(seen(&r).0, 0);
    r.clear_discs(&[([2.5, 2.5], 0.1)], 0.05);
    assert_eq!(seen(&r), (1, 0));
    // A landmark centred in an obstacle cell is refused, naming it.
    r.set(50, 50, Occ::Unknown);
    let e = world_from_raster(&r, "m", vec![lm], start, "m.yaml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("m.yaml: landmarks[0] (id 7): centre (2.5, 2.5) is in an unknown cell"),
        "{e}"
    );
}

/// Explore a map_server map made from built-in world `name` at 0.05 m cells and the
/// JSON world itself with the same seeds: the map run has 0 collisions, audited with exact
/// geometry against the JSON world's *original* polygons (not the raster the run drove
/// in), and sees the same landmarks as the JSON world's run, within one.
fn explore_map_like_world(names: &[&str], seeds: &[u64], max_steps: Option<usize>) {
    use eval::explore::{ExploreParams, PolicyKind, run_exploration};
    use eval::sim::audit_collisions;
    let mut params = ExploreParams::default();
    params.core.max_steps = max_steps;
    for &name in names {
        let json = World::builtin(name).unwrap();
        let dir = scratch(&format!("accept-{name}"));
        let yaml = dir.join("map.yaml");
        write_map_server(&yaml, &OccupancyRaster::from_world(&json, 0.05).unwrap()).unwrap();
        let lms = dir.join("landmarks.json");
        std::fs::write(&lms, landmarks_json(&json)).unwrap();
        let map = map_world(&yaml, Some(&lms), json.start).unwrap();
        for &seed in seeds {
            let on_map =
                run_exploration(&map, PolicyKind::Nbv, seed, &params, &mut |_| {}).unwrap();
            let audited = audit_collisions(&json, &on_map.trajectory_poses());
            assert!(
                audited.is_empty() && on_map.collisions == 0,
                "{name} seed {seed}: {} colliding ticks against the polygons (first {:?}), {} in the raster",
                audited.len(),
                audited.first(),
                on_map.collisions
            );
            let on_json =
                run_exploration(&json, PolicyKind::Nbv, seed, &params, &mut |_| {}).unwrap();
            let (a, b) = (
                on_map.landmarks_observed.len(),
                on_json.landmarks_observed.len(),
            );
            assert!(
                a.abs_diff(b) <= 1,
                "{name} seed {seed}: {a} landmarks seen on the map, {b} in the JSON world"
            );
            eprintln!(
                "{name} seed {seed}: map run {:.1} m, {a} landmarks, 0 collisions (audited on the polygons); JSON run {:.1} m, {b} landmarks",
                on_map.path_length, on_json.path_length
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// The faults of both formats not covered above, one case each: a YAML syntax error
/// (named with its line), a PNG that is not one, an unsupported image kind, an empty
/// image field, a non-finite origin, a threshold outside [0, 1], a start whose robot disc
/// overlaps an occupied cell, and a landmark centre in an occupied cell.
#[test]
fn every_other_fault_names_the_file_and_the_fault() {
    let dir = scratch("faults2");
    let read = |name: &str, text: &str| {
        read_map_server(&write(&dir, name, text.as_bytes()))
            .unwrap_err()
            .to_string()
    };
    // YAML syntax: the parser's position (line 2) is in the message.
    let e = read(
        "syntax.yaml",
        "image: m.pgm\nresolution: [0.05\norigin: [0, 0, 0]\n",
    );
    assert!(
        e.contains("syntax.yaml: not a map_server YAML") && e.contains("line"),
        "{e}"
    );
    // A PNG that is not one.
    write(&dir, "bad.png", b"\x89PNG\r\n\x1a\nnot really");
    let e = read("png.yaml", &YAML.replace("m.pgm", "bad.png"));
    assert!(e.contains("bad.png: unreadable image"), "{e}");
    // An image format that is neither PGM nor PNG.
    write(&dir, "m.bmp", b"BM not an image");
    let e = read("bmp.yaml", &YAML.replace("m.pgm", "m.bmp"));
    assert!(
        e.contains("m.bmp: unreadable image (PGM P2/P5 or PNG)"),
        "{e}"
    );
    // Empty image field, non-finite origin, threshold out of range.
    let e = read("empty.yaml", &YAML.replace("image: m.pgm", "image: \"\""));
    assert!(e.contains("empty.yaml: image: is empty"), "{e}");
    let e = read("origin.yaml", &YAML.replace("[-1.0, 2.0", "[.nan, 2.0"));
    assert!(e.contains("origin.yaml: ") && e.contains("line 3"), "{e}");
    let e = read("origin2.yaml", &YAML.replace("[-1.0, 2.0", "[west, 2.0"));
    assert!(
        e.contains("origin2.yaml: origin[0]: expected a finite number"),
        "{e}"
    );
    let e = read(
        "thresh.yaml",
        &YAML.replace("occupied_thresh: 0.65", "occupied_thresh: 1.5"),
    );
    assert!(
        e.contains("thresh.yaml: occupied_thresh: must be in [0, 1]"),
        "{e}"
    );
    // 4 × 1 cells of 0.5 m: occupied, free, free, free (x from -1 to 1, y 2 to 2.5).
    write(&dir, "m.pgm", b"P5\n4 1\n255\n\x00\xfe\xfe\xfe");
    let y = write(&dir, "m.yaml", YAML.as_bytes());
    // The start is in a free cell but the robot disc (0.2 m) reaches the occupied one.
    let e = map_world(
        &y,
        None,
        Pose {
            x: -0.4,
            y: 2.25,
            theta: 0.0,
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("m.yaml: start") && e.contains("pixel"), "{e}");
    // A landmark centred in the occupied cell.
    let l = write(
        &dir,
        "l.json",
        b"[{\"id\": 1, \"x\": -0.75, \"y\": 2.25, \"radius\": 0.05}]",
    );
    let e = map_world(
        &y,
        Some(&l),
        Pose {
            x: 0.75,
            y: 2.25,
            theta: 0.0,
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("m.yaml: landmarks[0]") && e.contains("pixel"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// [`explore_map_like_world`] on one short run (the full acceptance below is heavy).
#[test]
fn a_map_of_a_builtin_world_explores_like_the_world() {
    explore_map_like_world(&["office"], &[1], Some(4));
}

/// The acceptance, whole runs on office, arena and field, seeds 1–3; run with
/// `cargo test --release -p eval map_acceptance -- --ignored --nocapture`.
#[test]
#[ignore = "whole explorations: minutes in a debug build"]
fn map_acceptance_on_the_builtin_worlds() {
    explore_map_like_world(&["office", "arena", "field"], &[1, 2, 3], None);
}
