//! Criterion benchmarks of `topo-graph`: exact collision queries, `plan` (roadmap build +
//! query, as `qexplore plan` runs it) on the built-in worlds (read from the same JSON files
//! `eval` embeds) and on synthetic cluttered worlds, many-goal cost maps, the visibility
//! graph, and TFG scan integration.
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use topo_graph::collision::{DiscChecker, ObstacleSet, Point, ValidityChecker, Vector};
use topo_graph::prm::{Prm, PrmParams};
use topo_graph::tfg::{Tfg, TfgParams};
use topo_graph::visibility::{VisibilityGraph, VisibilityParams};

#[path = "../tests/worlds.rs"]
mod worlds;
use worlds::{TestWorld as World, builtin_worlds as builtin};

fn synthetic(n: usize, seed: u64) -> World {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut o = ObstacleSet::new();
    o.set_bounds(0.0, 0.0, 20.0, 20.0).unwrap();
    for i in 0..n {
        let (x, y) = (rng.random_range(0.5..19.0), rng.random_range(0.5..19.0));
        if i % 3 == 0 {
            o.add_circle(Point::new(x, y), rng.random_range(0.1..0.4))
                .unwrap();
        } else {
            let (w, h) = (rng.random_range(0.2..1.2), rng.random_range(0.2..1.2));
            o.add_polygon(&[
                Point::new(x, y),
                Point::new(x + w, y),
                Point::new(x + w, y + h),
                Point::new(x, y + h),
            ])
            .unwrap();
        }
    }
    World {
        name: format!("synthetic{n}"),
        obstacles: o,
        radius: 0.2,
        bounds: [0.0, 0.0, 20.0, 20.0],
    }
}

fn free_pairs(w: &World, n: usize, seed: u64) -> Vec<(Point, Point)> {
    let c = DiscChecker::new(&w.obstacles, w.radius).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let b = w.bounds;
    let mut draw = || loop {
        let p = Point::new(rng.random_range(b[0]..b[2]), rng.random_range(b[1]..b[3]));
        if c.is_valid(p) {
            return p;
        }
    };
    (0..n).map(|_| (draw(), draw())).collect()
}

fn bench_plan(c: &mut Criterion) {
    let mut worlds = builtin();
    worlds.push(synthetic(60, 1));
    worlds.push(synthetic(200, 2));
    let mut g = c.benchmark_group("plan");
    for w in &worlds {
        let checker = DiscChecker::new(&w.obstacles, w.radius).unwrap();
        let vg =
            VisibilityGraph::build(&w.obstacles, w.radius, &VisibilityParams::default()).unwrap();
        // only connected pairs (the sealed case is a different measurement)
        let pairs: Vec<_> = free_pairs(w, 200, 3)
            .into_iter()
            .filter(|(s, t)| vg.shortest_path(*s, *t).is_ok())
            .take(50)
            .collect();
        let b = w.bounds;
        let mut k = 0usize;
        g.bench_function(format!("{}/build+query", w.name), |bch| {
            bch.iter(|| {
                let (s, t) = pairs[k % pairs.len()];
                k += 1;
                let mut prm = Prm::build(
                    &checker,
                    Point::new(b[0], b[1]),
                    Point::new(b[2], b[3]),
                    PrmParams {
                        seed: k as u64,
                        ..PrmParams::default()
                    },
                )
                .unwrap();
                black_box(prm.plan(&checker, s, t).map(|p| p.length).ok())
            })
        });
        let mut prm = Prm::build(
            &checker,
            Point::new(b[0], b[1]),
            Point::new(b[2], b[3]),
            PrmParams::default(),
        )
        .unwrap();
        let mut k = 0usize;
        g.bench_function(format!("{}/query-persistent", w.name), |bch| {
            bch.iter(|| {
                let (s, t) = pairs[k % pairs.len()];
                k += 1;
                black_box(prm.plan(&checker, s, t).map(|p| p.length).ok())
            })
        });
        let goals: Vec<Point> = pairs.iter().map(|p| p.1).collect();
        g.bench_function(format!("{}/cost_to_go-50-goals", w.name), |bch| {
            bch.iter(|| black_box(prm.cost_to_go(&checker, pairs[0].0, &goals).unwrap()))
        });
        let mut k = 0usize;
        g.bench_function(format!("{}/visibility-query", w.name), |bch| {
            bch.iter(|| {
                let (s, t) = pairs[k % pairs.len()];
                k += 1;
                black_box(vg.shortest_path(s, t).unwrap().length)
            })
        });
    }
    g.finish();
}

fn bench_collision(c: &mut Criterion) {
    let mut g = c.benchmark_group("collision");
    for w in [builtin().remove(1), synthetic(200, 2)] {
        let segs = free_pairs(&w, 1000, 9);
        g.bench_function(format!("{}/segment_clear-1000", w.name), |b| {
            b.iter(|| {
                segs.iter()
                    .filter(|(a, q)| w.obstacles.segment_clear(*a, *q, w.radius))
                    .count()
            })
        });
        g.bench_function(format!("{}/ray_cast-1000", w.name), |b| {
            b.iter(|| {
                segs.iter()
                    .filter_map(|(a, q)| {
                        w.obstacles
                            .ray_cast(*a, (q - a) + Vector::new(1e-9, 0.0), 6.0)
                    })
                    .count()
            })
        });
    }
    g.finish();
}

fn bench_tfg(c: &mut Criterion) {
    let w = builtin().remove(1);
    let n = 180;
    let scans: Vec<(Point, Vec<f64>, Vec<Option<f64>>)> = free_pairs(&w, 20, 4)
        .into_iter()
        .map(|(p, _)| {
            let angles: Vec<f64> = (0..n)
                .map(|i| std::f64::consts::TAU * i as f64 / n as f64)
                .collect();
            let ranges = angles
                .iter()
                .map(|a| {
                    w.obstacles
                        .ray_cast(p, Vector::new(a.cos(), a.sin()), 6.0)
                        .map(|h| h.distance)
                })
                .collect();
            (p, angles, ranges)
        })
        .collect();
    c.bench_function("tfg/office-20-scans", |b| {
        b.iter(|| {
            let mut t = Tfg::new(TfgParams::default()).unwrap();
            for (p, a, r) in &scans {
                t.integrate_scan(*p, 0.0, a, r, 6.0).unwrap();
            }
            black_box(t.to_obstacles().unwrap().len())
        })
    });
}

criterion_group!(benches, bench_collision, bench_plan, bench_tfg);
criterion_main!(benches);
