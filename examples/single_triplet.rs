//! Single-triplet estimation as the explorer does it: drive the simulator past three
//! landmarks of the default world, take a view every 0.6 m, feed the incremental
//! estimator, and compare its most probable EDC state with the truth.
//! Run with `cargo run --release --example single_triplet`.

use std::collections::BTreeMap;

use eval::qualmap::{QualMap, QualMapParams};
use eval::record::true_state;
use eval::sim::{Command, Sim, SimParams};
use eval::world::World;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let world = World::default_world();
    let mut sim = Sim::new(&world, SimParams::default(), 1)?;
    let mut map = QualMap::new(QualMapParams::default(), 1)?;
    let id = [1, 2, 6];
    let mut last = sim.pose();
    let mut printed = 0;
    for tick in 0..400 {
        // A gentle S-curve through the lower-left part of the arena.
        let omega = 0.25 * ((tick as f64) * 0.02).sin();
        sim.step(Command { v: 0.3, omega });
        let p = sim.pose();
        if ((p.x - last.x).powi(2) + (p.y - last.y).powi(2)).sqrt() >= 0.6 {
            last = p;
            let az: BTreeMap<u32, f64> = sim
                .observe_landmarks()
                .into_iter()
                .filter(|o| id.contains(&o.id))
                .map(|o| (o.id, o.azimuth))
                .collect();
            // True pose here for simplicity; the explorer uses its EKF estimate.
            map.add_keyframe([p.x, p.y, p.theta], &az)?;
            if let Some((d, _)) = map.get(id)
                && map.views(id) > printed
            {
                printed = map.views(id);
                println!(
                    "after {} views: most probable state {}, ISC {:.3}",
                    map.views(id),
                    d.argmax(),
                    d.isc()
                );
            }
        }
    }
    println!("truth: state {}", true_state(&world, id)?);
    Ok(())
}
