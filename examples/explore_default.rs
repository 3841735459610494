//! The default exploration from the library: the built-in default world, policy `nbv`,
//! seed 0 — what `qexplore explore` runs — with a per-decision progress line and the
//! final scores. Run with `cargo run --release --example explore_default [policy] [world]`.

use eval::explore::{ExploreParams, PolicyKind, run_exploration};
use eval::world::World;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let policy: PolicyKind = args.next().as_deref().unwrap_or("nbv").parse()?;
    let world = match args.next() {
        Some(w) => eval::worldgen::load(&w)?,
        None => World::default_world(),
    };
    let params = ExploreParams::default();
    let rec = run_exploration(&world, policy, 0, &params, &mut |p| {
        eprintln!(
            "decision {:>3}/{}: t {:>6.1} s, {:>6.1} m, {:>2} landmarks, mean ISC {:.3}",
            p.step, p.max_steps, p.t, p.path_length, p.landmarks_observed, p.mean_isc
        );
    })?;
    let f = rec.final_score;
    println!(
        "{} / {}: {} — {:.1} m, {} collisions, {} of {} triplets known ({} observed), \
         accuracy {:.3} (observed {:.3}), mean ISC {:.3}, planning median {:.1} ms",
        rec.world,
        rec.policy,
        rec.stop_reason,
        rec.path_length,
        rec.collisions,
        f.triplets_estimated,
        f.triplets_total,
        f.triplets_observed,
        f.map_accuracy,
        f.observed_accuracy,
        f.mean_isc,
        rec.planning_ms.median
    );
    Ok(())
}
