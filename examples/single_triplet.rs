//! Single-triplet estimation as the explorer does it: drive the simulator past three
//! landmarks of the default world, take a view every 0.6 m (azimuths and the depth
//! camera's ranges), feed the incremental estimator, and compare its distribution with
//! the truth. This triplet is a hard one: C lies 0.5% of |AB| outside A's circle, on the
//! boundary between states 17 and 19, so watch P(truth) rather than the argmax alone.
//! Run with `cargo run --release --example single_triplet`.

use std::collections::BTreeMap;

use eval::record::true_state;
use eval::sim::{Command, Sim, SimParams};
use eval::world::World;
use qmap::qualmap::{QualMap, QualMapParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let world = World::default_world();
    let mut sim = Sim::new(&world, SimParams::default(), 1)?;
    let mut map = QualMap::new(QualMapParams::default(), 1)?;
    let id = [1, 2, 6];
    let truth = true_state(&world, id)?;
    let mut last = sim.pose();
    let mut printed = 0;
    for tick in 0..400 {
        // A gentle S-curve through the lower-left part of the arena.
        let omega = 0.25 * ((tick as f64) * 0.02).sin();
        sim.step(Command { v: 0.3, omega });
        let p = sim.pose();
        if ((p.x - last.x).powi(2) + (p.y - last.y).powi(2)).sqrt() >= 0.6 {
            last = p;
            let seen: Vec<_> = sim
                .observe_landmarks()
                .into_iter()
                .filter(|o| id.contains(&o.id))
                .collect();
            let az: BTreeMap<u32, f64> = seen.iter().map(|o| (o.id, o.azimuth)).collect();
            let ranges: BTreeMap<u32, f64> = seen
                .iter()
                .filter_map(|o| o.range.map(|r| (o.id, r)))
                .collect();
            // True pose here for simplicity, known to 1 mm and 0.06°; the explorer passes
            // its EKF estimate and covariance.
            let cov = [[1e-6, 0.0, 0.0], [0.0, 1e-6, 0.0], [0.0, 0.0, 1e-6]];
            map.add_keyframe_with_covariance([p.x, p.y, p.theta], cov, &az, &ranges)?;
            if let Some((d, _)) = map.get(id)
                && map.views(id) > printed
            {
                printed = map.views(id);
                println!(
                    "after {} views: most probable state {} (P {:.2}), P(truth) {:.2}, ISC {:.3}",
                    map.views(id),
                    d.argmax(),
                    d.p(d.argmax()),
                    d.p(truth),
                    d.isc()
                );
            }
        }
    }
    println!("truth: state {truth}");
    Ok(())
}
