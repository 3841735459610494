//! Generated worlds: every kind on many seeds validates, and an independent flood fill
//! (its own rasterisation: crossing-number point-in-polygon and point–segment distance
//! written here, not the crate's geometry) proves that the start and every landmark are
//! in one free component — at the robot's clearance with the landmark cylinders as
//! obstacles, and at a disc of radius 0.55 m (1.1 m across) against the walls and
//! obstacles, which is what the kinds' promise of passages of at least 1.2 m allows to
//! prove on a grid. Determinism: same seed, same JSON; different seeds, different worlds.

use std::collections::VecDeque;

use eval::world::World;
use eval::worldgen::{GenParams, WorldKind, generate, generate_with};
use rayon::prelude::*;

const SEEDS: u64 = 40;

/// Sizes 10 to 30 m (and a fractional one) spread over the seeds.
fn size_for(seed: u64) -> f64 {
    [10.0, 14.0, 18.0, 22.0, 26.0, 30.0, 12.5][(seed % 7) as usize]
}

/// Distance from `(px, py)` to the segment `(ax, ay)–(bx, by)`.
fn seg_dist(px: f64, py: f64, ax: f64, ay: f64, bx: f64, by: f64) -> f64 {
    let (ux, uy) = (bx - ax, by - ay);
    let (vx, vy) = (px - ax, py - ay);
    let l = ux * ux + uy * uy;
    let s = if l == 0.0 {
        0.0
    } else {
        ((vx * ux + vy * uy) / l).clamp(0.0, 1.0)
    };
    let (dx, dy) = (vx - s * ux, vy - s * uy);
    (dx * dx + dy * dy).sqrt()
}

/// Crossing number: a horizontal ray to +x from `(px, py)` crosses the boundary an odd
/// number of times.
fn inside(px: f64, py: f64, poly: &[[f64; 2]]) -> bool {
    let mut crossings = 0;
    for k in 0..poly.len() {
        let [x1, y1] = poly[k];
        let [x2, y2] = poly[(k + 1) % poly.len()];
        if (y1 <= py && y2 > py) || (y2 <= py && y1 > py) {
            let x = x1 + (py - y1) / (y2 - y1) * (x2 - x1);
            if x > px {
                crossings += 1;
            }
        }
    }
    crossings % 2 == 1
}

/// Distance from a point to a filled polygon (0 inside).
fn poly_dist(px: f64, py: f64, poly: &[[f64; 2]]) -> f64 {
    if inside(px, py, poly) {
        return 0.0;
    }
    (0..poly.len())
        .map(|k| {
            let [ax, ay] = poly[k];
            let [bx, by] = poly[(k + 1) % poly.len()];
            seg_dist(px, py, ax, ay, bx, by)
        })
        .fold(f64::INFINITY, f64::min)
}

/// Free cells for a disc of radius `r` at the cell centres.
struct Raster {
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    free: Vec<bool>,
}

impl Raster {
    fn new(w: &World, r: f64, landmarks: bool, cell: f64) -> Raster {
        let [x0, y0, x1, y1] = w.bounds;
        let nx = ((x1 - x0) / cell) as usize;
        let ny = ((y1 - y0) / cell) as usize;
        let mut g = Raster {
            x0,
            y0,
            cell,
            nx,
            ny,
            free: vec![false; nx * ny],
        };
        for j in 0..ny {
            for i in 0..nx {
                let (x, y) = g.centre(i, j);
                g.free[j * nx + i] = x - x0 >= r && x1 - x >= r && y - y0 >= r && y1 - y >= r;
            }
        }
        let mut block = |lo: [f64; 2], hi: [f64; 2], d: &dyn Fn(f64, f64) -> f64| {
            let i0 = (((lo[0] - r - x0) / cell).floor().max(0.0) as usize).min(nx);
            let i1 = (((hi[0] + r - x0) / cell).ceil().max(0.0) as usize + 1).min(nx);
            let j0 = (((lo[1] - r - y0) / cell).floor().max(0.0) as usize).min(ny);
            let j1 = (((hi[1] + r - y0) / cell).ceil().max(0.0) as usize + 1).min(ny);
            for j in j0..j1 {
                for i in i0..i1 {
                    let x = x0 + (i as f64 + 0.5) * cell;
                    let y = y0 + (j as f64 + 0.5) * cell;
                    if g.free[j * nx + i] && d(x, y) < r {
                        g.free[j * nx + i] = false;
                    }
                }
            }
        };
        for o in &w.obstacles {
            let mut lo = [f64::INFINITY; 2];
            let mut hi = [f64::NEG_INFINITY; 2];
            for v in &o.polygon {
                for a in 0..2 {
                    lo[a] = lo[a].min(v[a]);
                    hi[a] = hi[a].max(v[a]);
                }
            }
            block(lo, hi, &|x, y| poly_dist(x, y, &o.polygon));
        }
        if landmarks {
            for l in &w.landmarks {
                block(
                    [l.x - l.radius, l.y - l.radius],
                    [l.x + l.radius, l.y + l.radius],
                    &|x, y| ((x - l.x).powi(2) + (y - l.y).powi(2)).sqrt() - l.radius,
                );
            }
        }
        g
    }

    fn centre(&self, i: usize, j: usize) -> (f64, f64) {
        (
            self.x0 + (i as f64 + 0.5) * self.cell,
            self.y0 + (j as f64 + 0.5) * self.cell,
        )
    }

    /// Free cells whose centre is within `d` of `(x, y)`.
    fn near(&self, x: f64, y: f64, d: f64) -> Vec<usize> {
        let span = |c: f64, o: f64, n: usize| {
            let a = ((c - d - o) / self.cell).floor().max(0.0) as usize;
            let b = (((c + d - o) / self.cell).ceil().max(0.0) as usize + 1).min(n);
            (a.min(n), b)
        };
        let (i0, i1) = span(x, self.x0, self.nx);
        let (j0, j1) = span(y, self.y0, self.ny);
        let mut out = Vec::new();
        for j in j0..j1 {
            for i in i0..i1 {
                let (cx, cy) = self.centre(i, j);
                if self.free[j * self.nx + i] && (cx - x).hypot(cy - y) <= d {
                    out.push(j * self.nx + i);
                }
            }
        }
        out
    }

    /// 4-connected flood fill of the free cells from `seeds`.
    fn flood(&self, seeds: &[usize]) -> Vec<bool> {
        let mut seen = vec![false; self.free.len()];
        let mut q: VecDeque<usize> = VecDeque::new();
        for &s in seeds {
            if self.free[s] && !seen[s] {
                seen[s] = true;
                q.push_back(s);
            }
        }
        while let Some(k) = q.pop_front() {
            let (i, j) = (k % self.nx, k / self.nx);
            let mut nb = Vec::with_capacity(4);
            if i > 0 {
                nb.push(k - 1);
            }
            if i + 1 < self.nx {
                nb.push(k + 1);
            }
            if j > 0 {
                nb.push(k - self.nx);
            }
            if j + 1 < self.ny {
                nb.push(k + self.nx);
            }
            for m in nb {
                if self.free[m] && !seen[m] {
                    seen[m] = true;
                    q.push_back(m);
                }
            }
        }
        seen
    }
}

/// Check one world; `Err` says what failed. Returns the fraction of the free cells at the
/// robot's clearance that lie in the start's component.
fn check(kind: WorldKind, seed: u64) -> Result<f64, String> {
    let size = size_for(seed);
    let w = generate(kind, seed, Some(size)).map_err(|e| format!("generate: {e}"))?;
    let text = serde_json::to_string(&w).unwrap();
    let back = World::from_json(&text).map_err(|e| format!("invalid: {e}"))?;
    if back != w {
        return Err("JSON round trip changed the world".into());
    }
    let [x0, y0, x1, y1] = w.bounds;
    if ((x1 - x0).max(y1 - y0) - size).abs() > 1e-9 {
        return Err(format!("bounds {:?} for size {size}", w.bounds));
    }
    let n = w.landmarks.len();
    if !(10..=40).contains(&n) {
        return Err(format!("{n} landmarks"));
    }
    let mut ids: Vec<u32> = w.landmarks.iter().map(|l| l.id).collect();
    ids.sort_unstable();
    if ids != (1..=n as u32).collect::<Vec<_>>() {
        return Err(format!("ids {ids:?}"));
    }
    // Clear space: start ≥ 0.5 m from walls and obstacles; landmark cylinders ≥ 0.449 m
    // (0.45 less the millimetre rounding) from walls, obstacles, each other and the
    // start disc.
    let (sx, sy) = (w.start.x, w.start.y);
    let wall = |x: f64, y: f64| (x - x0).min(x1 - x).min(y - y0).min(y1 - y);
    let obstacle = |x: f64, y: f64| {
        w.obstacles
            .iter()
            .map(|o| poly_dist(x, y, &o.polygon))
            .fold(wall(x, y), f64::min)
    };
    if obstacle(sx, sy) < 0.5 {
        return Err(format!("start clearance {}", obstacle(sx, sy)));
    }
    for (k, l) in w.landmarks.iter().enumerate() {
        let mut gap = obstacle(l.x, l.y) - l.radius;
        gap = gap.min((l.x - sx).hypot(l.y - sy) - l.radius - w.robot.radius);
        for m in &w.landmarks[k + 1..] {
            gap = gap.min((l.x - m.x).hypot(l.y - m.y) - l.radius - m.radius);
        }
        if gap < 0.449 {
            return Err(format!(
                "landmark {} has only {gap:.3} m of clear space",
                l.id
            ));
        }
    }
    // Connectivity at the robot's clearance, landmarks as obstacles: the start's
    // component reaches a cell next to every landmark.
    let r = w.robot.radius;
    let g = Raster::new(&w, r, true, 0.1);
    let seeds = g.near(sx, sy, 0.1);
    if seeds.is_empty() {
        return Err("no free cell at the start".into());
    }
    let comp = g.flood(&seeds);
    for l in &w.landmarks {
        let d = l.radius + r + 0.25;
        if !g.near(l.x, l.y, d).into_iter().any(|k| comp[k]) {
            return Err(format!("landmark {} not reachable at r = {r}", l.id));
        }
    }
    let free = g.free.iter().filter(|&&f| f).count();
    let inside = comp.iter().filter(|&&f| f).count();
    // Passages: a disc of radius 0.55 m still joins the start and every landmark
    // (walls and obstacles only; a landmark stands ≥ 0.45 m from them, so its own
    // centre has ≥ 0.55 m of clearance).
    let g = Raster::new(&w, 0.55, false, 0.08);
    let seeds = g.near(sx, sy, 0.3);
    if seeds.is_empty() {
        return Err("no cell near the start fits a 0.55 m disc".into());
    }
    let comp = g.flood(&seeds);
    for l in &w.landmarks {
        if !g.near(l.x, l.y, 0.3).into_iter().any(|k| comp[k]) {
            return Err(format!(
                "landmark {} is cut off for a 0.55 m disc (passage < 1.1 m)",
                l.id
            ));
        }
    }
    Ok(inside as f64 / free as f64)
}

#[test]
fn every_kind_is_valid_and_connected_on_many_seeds() {
    let cases: Vec<(WorldKind, u64)> = WorldKind::ALL
        .into_iter()
        .flat_map(|k| (0..SEEDS).map(move |s| (k, s)))
        .collect();
    let results: Vec<(WorldKind, u64, Result<f64, String>)> = cases
        .par_iter()
        .map(|&(k, s)| (k, s, check(k, s)))
        .collect();
    let failures: Vec<String> = results
        .iter()
        .filter_map(|(k, s, r)| r.as_ref().err().map(|e| format!("{k} seed {s}: {e}")))
        .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // Almost all free space is one component (the rest: grid-sized slivers behind
    // landmarks near corners).
    for kind in WorldKind::ALL {
        let worst = results
            .iter()
            .filter(|r| r.0 == kind)
            .map(|r| *r.2.as_ref().unwrap())
            .fold(1.0, f64::min);
        eprintln!("{kind}: worst reachable fraction of free cells {worst:.5}");
    }
    for (k, s, r) in &results {
        let frac = *r.as_ref().unwrap();
        assert!(
            frac >= 0.999,
            "{k} seed {s}: {frac:.5} of the free cells reachable"
        );
    }
}

#[test]
fn the_flood_fill_sees_a_cut() {
    // Negative control of the checker: a wall across a generated open world cuts the
    // landmarks on the far side off, at both radii.
    let mut w = generate(WorldKind::Open, 1, Some(12.0)).unwrap();
    w.obstacles.clear();
    let [x0, y0, x1, y1] = w.bounds;
    let xm = (x0 + x1) / 2.0;
    w.obstacles.push(eval::world::Obstacle {
        polygon: vec![
            [xm - 0.05, y0],
            [xm + 0.05, y0],
            [xm + 0.05, y1],
            [xm - 0.05, y1],
        ],
    });
    let far: Vec<_> = w
        .landmarks
        .iter()
        .filter(|l| (l.x < xm) != (w.start.x < xm) && (l.x - xm).abs() > 0.5)
        .collect();
    assert!(!far.is_empty());
    for (r, cell) in [(0.2, 0.1), (0.55, 0.08)] {
        let g = Raster::new(&w, r, r < 0.5, cell);
        let comp = g.flood(&g.near(w.start.x, w.start.y, 0.3));
        for l in &far {
            assert!(
                !g.near(l.x, l.y, 0.6).into_iter().any(|k| comp[k]),
                "r = {r}"
            );
        }
    }
}

#[test]
fn same_seed_same_world_different_seeds_different_worlds() {
    for kind in WorldKind::ALL {
        let a = serde_json::to_string(&generate(kind, 7, Some(16.0)).unwrap()).unwrap();
        let b = serde_json::to_string(&generate(kind, 7, Some(16.0)).unwrap()).unwrap();
        assert_eq!(a, b, "{kind}");
        let mut seen = vec![a];
        for seed in 0..4 {
            let mut w = generate(kind, seed, Some(16.0)).unwrap();
            w.name.clear();
            let mut v = generate(kind, 7, Some(16.0)).unwrap();
            v.name.clear();
            assert_ne!(w, v, "{kind}: seeds {seed} and 7 give the same world");
            seen.push(serde_json::to_string(&w).unwrap());
        }
        seen.sort();
        seen.dedup();
        assert_eq!(seen.len(), 5, "{kind}");
    }
}

#[test]
fn generated_worlds_load_by_name() {
    let w = eval::worldgen::load("gen:maze:3:20").unwrap();
    assert_eq!(w.name, "maze-s3-20m");
    assert_eq!(w, generate(WorldKind::Maze, 3, Some(20.0)).unwrap());
    let d = eval::worldgen::load("gen:corridor:1").unwrap();
    assert_eq!(d.name, "corridor-s1-24m");
    for (spec, needle) in [
        ("gen:cave:1", "cave"),
        ("gen:maze:-1", "seed"),
        ("gen:maze:1:5", "size"),
        ("gen:maze", "gen:KIND:SEED"),
    ] {
        let e = eval::worldgen::load(spec).unwrap_err().to_string();
        assert!(e.contains(needle) && e.contains(spec), "{spec}: {e}");
    }
}

#[test]
fn a_wider_passage_is_kept() {
    // min_passage 2 m: a disc of radius 0.9 m still joins every landmark to the start.
    for kind in WorldKind::ALL {
        let p = GenParams {
            kind,
            seed: 4,
            size: Some(24.0),
            min_passage: 2.0,
            start_clearance: 1.0,
            ..Default::default()
        };
        let w = generate_with(&p).unwrap_or_else(|e| panic!("{kind}: {e}"));
        let g = Raster::new(&w, 0.9, false, 0.08);
        let comp = g.flood(&g.near(w.start.x, w.start.y, 0.3));
        for l in &w.landmarks {
            assert!(
                g.near(l.x, l.y, 0.7).into_iter().any(|k| comp[k]),
                "{kind}: landmark {} cut off for a 1.8 m disc",
                l.id
            );
        }
    }
}
