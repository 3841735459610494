//! One core: the embedding example's hand-written host loop and the `explore` host
//! (`eval::explore::run_exploration`) run the same core on the same world and seed, and
//! make the same decisions.

#[path = "../examples/nbv_embed.rs"]
mod nbv_embed;

use eval::explore::{ExploreParams, PolicyKind, run_exploration};
use eval::world::World;
use planner::explorer::ExplorerParams;

#[test]
fn the_embedding_example_and_the_explore_host_make_the_same_decisions() {
    for (world, seed, steps) in [("arena", 0, 6), ("office", 2, 5)] {
        let params = ExploreParams {
            core: ExplorerParams {
                max_steps: Some(steps),
                ..Default::default()
            },
            ..Default::default()
        };
        let w = World::builtin(world).unwrap();
        let (host, stop) = nbv_embed::host_loop(&w, seed, &params).unwrap();
        let rec = run_exploration(&w, PolicyKind::Nbv, seed, &params, &mut |_| {}).unwrap();
        // The host sees one plan per cycle: when a goal is reached right at a decision
        // the core decides again in the same cycle, and the later plan is the one out.
        let mut explore: Vec<(usize, String, [f64; 2])> = Vec::new();
        for s in &rec.steps {
            let Some(g) = s.goal else { continue };
            if explore.last().is_some_and(|l| l.0 == s.tick) {
                explore.pop();
            }
            explore.push((s.tick, s.reason.clone(), g));
        }
        let embed: Vec<(usize, String, [f64; 2])> = host
            .iter()
            .map(|d| (d.tick, d.reason.code().to_string(), d.goal))
            .collect();
        assert!(explore.len() >= 4, "{world}: {} decisions", explore.len());
        assert_eq!(embed, explore, "{world}");
        assert_eq!(stop, rec.stop_reason, "{world}");
    }
}
