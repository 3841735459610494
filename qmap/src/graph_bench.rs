//! Random triplet graphs for the propagation benches (`qexplore bench propagation` and
//! the criterion benches of this crate), built in one place.
//!
//! Landmarks `1..=l` get random positions in `[−1, 1)²`; `nodes` distinct ordered
//! triplets are drawn uniformly (a Fisher–Yates shuffle of all `l(l−1)(l−2)` triplets,
//! truncated); each node is observed with probability `p_obs` by a noisy estimate peaked
//! at the true state of its landmarks' positions (weight `noise·U(0, 1)` on every state,
//! plus the peak on the true one), so priors and factors are consistent. Every draw comes
//! from the given `ChaCha8Rng`, in this order.

use rand::RngExt;
use rand::rngs::ChaCha8Rng;

use crate::dist::Dist;
use crate::edc::{NUM_STATES, classify};
use crate::graph::{GraphParams, TripletGraph, TripletId};

/// The extra weight an observation puts on the true state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Peak {
    /// Always this weight.
    Fixed(f64),
    /// A fresh uniform draw in `[lo, hi)` per observation.
    Uniform(f64, f64),
}

/// What [`random_graph`] draws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomGraph {
    /// Landmarks `1..=landmarks`.
    pub landmarks: u32,
    /// Number of triplet nodes (at most every ordered triplet).
    pub nodes: usize,
    /// Probability that a node is observed.
    pub p_obs: f64,
    /// Scale of the uniform weight on every state of an observation.
    pub noise: f64,
    /// Weight added on the true state.
    pub peak: Peak,
}

/// Every ordered triplet of distinct landmarks `1..=l`. `O(l³)`.
pub fn all_triplets(l: u32) -> Vec<TripletId> {
    let mut out = Vec::new();
    for a in 1..=l {
        for b in 1..=l {
            for c in 1..=l {
                if a != b && a != c && b != c {
                    out.push([a, b, c]);
                }
            }
        }
    }
    out
}

/// A random triplet graph (see the module docs). Observations whose triplet is
/// degenerate (collinear positions) are skipped. `O(l³ + nodes)` plus the graph's own
/// insertion cost.
pub fn random_graph(rng: &mut ChaCha8Rng, spec: &RandomGraph) -> TripletGraph {
    let pos: Vec<[f64; 2]> = (0..spec.landmarks)
        .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
        .collect();
    let mut ids = all_triplets(spec.landmarks);
    for i in (1..ids.len()).rev() {
        let j = rng.random_range(0..=i);
        ids.swap(i, j);
    }
    ids.truncate(spec.nodes);
    let mut g = TripletGraph::new(GraphParams::default());
    for &id in &ids {
        // ids are distinct landmarks: add_node cannot fail
        let _ = g.add_node(id);
    }
    for &id in &ids {
        if rng.random::<f64>() < spec.p_obs {
            let p = |x: u32| pos[x as usize - 1];
            let Ok(s) = classify(p(id[0]), p(id[1]), p(id[2])) else {
                continue;
            };
            let peak = match spec.peak {
                Peak::Fixed(w) => w,
                Peak::Uniform(lo, hi) => rng.random_range(lo..hi),
            };
            let w: Vec<f64> = (0..NUM_STATES)
                .map(|k| rng.random::<f64>() * spec.noise + if k == s.index() { peak } else { 0.0 })
                .collect();
            if let Ok(d) = Dist::from_weights(&w) {
                let _ = g.observe(id, Some(d));
            }
        }
    }
    g
}
