//! Criterion benchmarks of `qmap` (one bench binary; one module per area).
#![allow(missing_docs)]

#[path = "qmap/compose.rs"]
mod compose;
#[path = "qmap/estimate.rs"]
mod estimate;
#[path = "qmap/refine.rs"]
mod refine;

criterion::criterion_main!(estimate::benches, compose::benches, refine::benches);
