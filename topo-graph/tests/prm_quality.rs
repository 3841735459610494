//! PRM path quality against the visibility-graph optimum on the built-in worlds.

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use topo_graph::collision::{DiscChecker, Point, ValidityChecker};
use topo_graph::prm::{Prm, PrmParams};
use topo_graph::visibility::{VisibilityGraph, VisibilityParams};

use crate::worlds::{TestWorld, builtin_worlds};

fn random_free(w: &TestWorld, c: &DiscChecker<'_>, rng: &mut ChaCha8Rng) -> Point {
    loop {
        let b = w.bounds;
        let p = Point::new(rng.random_range(b[0]..b[2]), rng.random_range(b[1]..b[3]));
        if c.is_valid(p) {
            return p;
        }
    }
}

/// Ratios PRM / visibility optimum for `pairs` random start/goal pairs per world
/// (fresh roadmap per query, as `qexplore plan` does).
pub fn ratios(pairs: usize, params: &PrmParams) -> Vec<(String, Vec<f64>)> {
    let mut out = Vec::new();
    for w in builtin_worlds() {
        let c = DiscChecker::new(&w.obstacles, w.radius).unwrap();
        let vg =
            VisibilityGraph::build(&w.obstacles, w.radius, &VisibilityParams::default()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut rs = Vec::new();
        let mut tries = 0;
        while rs.len() < pairs && tries < pairs * 5 {
            tries += 1;
            let s = random_free(&w, &c, &mut rng);
            let g = random_free(&w, &c, &mut rng);
            let Ok(opt) = vg.shortest_path(s, g) else {
                continue;
            };
            let b = w.bounds;
            let mut prm = Prm::build(
                &c,
                Point::new(b[0], b[1]),
                Point::new(b[2], b[3]),
                PrmParams {
                    seed: rs.len() as u64,
                    ..params.clone()
                },
            )
            .unwrap();
            let path = prm
                .plan(&c, s, g)
                .unwrap_or_else(|e| panic!("{}: {s} -> {g}: {e} (optimum {})", w.name, opt.length));
            assert!(path.is_valid(&c), "{}: PRM path not collision-free", w.name);
            assert!(opt.is_valid(&c));
            assert_eq!(path.points[0], s);
            assert_eq!(*path.points.last().unwrap(), g);
            // pairs joined by a straight line are trivially optimal: flag them
            let straight = opt.points.len() == 2;
            rs.push(if straight {
                -(path.length / opt.length)
            } else {
                path.length / opt.length
            });
        }
        out.push((w.name.clone(), rs));
    }
    out
}

/// The upper median `v[n/2]`. The workspace's quantile helper is `qmap::stats`; topo-graph
/// depends on no other workspace member (not even for tests), so it keeps this copy.
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn prm_is_near_optimal_on_builtin_worlds() {
    for (name, rs) in ratios(6, &PrmParams::default()) {
        let mut rs: Vec<f64> = rs.iter().map(|r| r.abs()).collect();
        let m = median(&mut rs);
        let worst = rs.iter().cloned().fold(0.0, f64::max);
        assert!(
            rs.iter().all(|&r| r >= 1.0 - 1e-3),
            "{name}: below optimum {rs:?}"
        );
        assert!(m <= 1.10, "{name}: median ratio {m}");
        assert!(worst <= 1.3, "{name}: worst ratio {worst}");
    }
}

/// Full measurement (run with `cargo test --release -p topo-graph -- --ignored --nocapture`).
#[test]
#[ignore]
fn prm_quality_report() {
    let mut all = Vec::new();
    let mut bent = Vec::new();
    for (name, rs) in ratios(100, &PrmParams::default()) {
        let mut b: Vec<f64> = rs.iter().copied().filter(|r| *r > 0.0).collect();
        bent.extend_from_slice(&b);
        let mut rs: Vec<f64> = rs.iter().map(|r| r.abs()).collect();
        all.extend_from_slice(&rs);
        let m = median(&mut rs);
        let worst = rs.iter().cloned().fold(0.0, f64::max);
        let mb = if b.is_empty() {
            f64::NAN
        } else {
            median(&mut b)
        };
        println!(
            "{name}: n={} median {m:.4} worst {worst:.4}; non-straight n={} median {mb:.4}",
            rs.len(),
            b.len()
        );
    }
    let m = median(&mut all);
    let worst = all.iter().cloned().fold(0.0, f64::max);
    let mb = median(&mut bent);
    println!(
        "all: n={} median {m:.4} worst {worst:.4}; non-straight n={} median {mb:.4}",
        all.len(),
        bent.len()
    );
}
