//! Criterion benchmarks of `eval`: one simulator tick with full sensing, and one
//! qualitative-map keyframe (15 landmarks in view, every canonical triplet updated).
#![allow(missing_docs)]
use std::collections::BTreeMap;

use criterion::{Criterion, criterion_group, criterion_main};
use eval::sim::{Command, Sim, SimParams};
use eval::world::World;
use qmap::qualmap::{QualMap, QualMapParams};

fn sim_tick(c: &mut Criterion) {
    let w = World::builtin("arena").unwrap();
    let mut sim = Sim::new(&w, SimParams::default(), 0).unwrap();
    let mut k = 0u64;
    c.bench_function("sim tick + camera + 180-beam scan (arena)", |b| {
        b.iter(|| {
            k += 1;
            let omega = if (k / 50).is_multiple_of(2) {
                0.4
            } else {
                -0.4
            };
            sim.step(Command { v: 0.2, omega });
            let o = sim.observe_landmarks();
            let s = sim.scan();
            (o.len(), s.ranges.len())
        })
    });
}

fn keyframe(c: &mut Criterion) {
    let w = World::builtin("arena").unwrap();
    // Views from poses on a short arc near the start: azimuths of all 15 landmarks.
    let poses: Vec<[f64; 3]> = (0..8)
        .map(|i| {
            let t = i as f64 * 0.15;
            [2.5 + 0.7 * i as f64, 3.0 + 0.3 * t.sin(), 0.2 * t]
        })
        .collect();
    let az = |p: &[f64; 3]| -> BTreeMap<u32, f64> {
        w.landmarks
            .iter()
            .map(|l| {
                (
                    l.id,
                    eval::sim::wrap_angle((l.y - p[1]).atan2(l.x - p[0]) - p[2]),
                )
            })
            .collect()
    };
    let mut base = QualMap::new(QualMapParams::default(), 0).unwrap();
    for p in &poses[..4] {
        base.add_keyframe(*p, &az(p)).unwrap();
    }
    let next = poses[4];
    let next_az = az(&next);
    c.bench_function(
        "qualmap keyframe, 455 triplets with 4 prior views (fast)",
        |b| {
            b.iter_batched(
                || base.clone(),
                |mut m| m.add_keyframe(next, &next_az).unwrap().len(),
                criterion::BatchSize::LargeInput,
            )
        },
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = sim_tick, keyframe
}
criterion_main!(benches);
