//! Criterion benchmarks of `planner` (one bench binary; one group per area).
#![allow(missing_docs)]
use criterion::{Criterion, criterion_group, criterion_main};
use planner::focused::{RelaxationSettings, greedy_select, relaxation_bound};
use planner::focused_bench::random_bearing_instance;
use planner::gain::{GainContext, belief_landmarks};
use planner::nbv::{NbvParams, decide};
use planner::scenario::random_scenario;
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use std::hint::black_box;

fn nbv_decision(c: &mut Criterion) {
    for n in [10usize, 20] {
        let sc = random_scenario(n, 0).unwrap();
        let params = NbvParams::default();
        let mut prm = sc.roadmap(&params).unwrap();
        let ctx = sc.context();
        let d = decide(&ctx, &mut prm, &params).unwrap();
        eprintln!(
            "nbv {n} landmarks: {} candidates, {} reachable",
            d.candidates, d.reachable
        );
        c.bench_function(&format!("nbv_decision_{n}_landmarks"), |bch| {
            bch.iter(|| black_box(decide(&ctx, &mut prm, &params).unwrap()))
        });
        // Stage B alone: the estimator re-scoring of the decision's shortlist.
        let gauss = belief_landmarks(&sc.belief);
        let gctx = GainContext::new(
            &gauss,
            &sc.map,
            &params.gain,
            sc.belief.params().sensor.max_range,
        );
        let req: Vec<([f64; 3], &[u32])> = d
            .ranked
            .iter()
            .map(|s| ([s.pose.x, s.pose.y, s.pose.theta], s.visible.as_slice()))
            .collect();
        c.bench_function(
            &format!("gain_stage_b_{}_candidates_{n}_landmarks", req.len()),
            |bch| bch.iter(|| black_box(gctx.rescore(&req))),
        );
    }
}

fn focused(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let p = random_bearing_instance(&mut rng, 3, 50, 10, 0.5, 1f64.to_radians());
    let mut dense = p.clone();
    for r in 0..6 {
        for q in 0..6 {
            if r != q {
                dense.prior[(r, q)] = 0.3;
            }
        }
    }
    let s = RelaxationSettings::default();
    c.bench_function("relaxation_50_candidates_blocks", |b| {
        b.iter(|| black_box(relaxation_bound(&p, &s).unwrap()))
    });
    c.bench_function("relaxation_50_candidates_dense", |b| {
        b.iter(|| black_box(relaxation_bound(&dense, &s).unwrap()))
    });
    c.bench_function("greedy_50_candidates", |b| {
        b.iter(|| black_box(greedy_select(&p).unwrap()))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = nbv_decision, focused
}
criterion_main!(benches);
