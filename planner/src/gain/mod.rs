//! Expected ISC gain of a viewpoint, by a two-stage scorer.
//!
//! **Two stages** (the usual cheap-surrogate-then-exact re-ranking of next-best-view
//! planners). Stage A ([`GainContext::gain`]) scores every candidate with the
//! view-geometry surrogate below (microseconds per triplet). Stage B
//! ([`GainContext::rescore`]) re-scores the `rescore_top` best candidates by stage A with
//! the real single-triplet estimator (qmap, fast method): for each such candidate, the
//! `rescore_triplets` least-known triplets it sees (lowest present ISC first) get
//!
//! `E[ISC_post] = (1/S) Σₛ ISC(estimator fed the recorded views + the candidate's view,
//! measurements simulated at landmark draw s from the belief)`,
//!
//! with S = `rescore_samples` draws of (A, B, C) from the metric belief (so the expectation
//! is over the belief, not at its mean), at most `rescore_max_views` recorded views (evenly
//! spaced), bearings and move headings simulated with their noise by
//! [`qmap::estimate::simulate_views`], and views the estimator rejects skipped, as a host
//! map skips them. The camera's direction at a recorded view is a gauge (every measurement
//! is relative to it): it faces the triplet. Gain = Σ max(0, E\[ISC_post\] − present ISC)
//! over those triplets (present = the host's ISC, else the estimator's after the recorded
//! views), plus the stage-A gain of the other triplets it sees, plus the composition term
//! recomputed from the new posteriors. Draws, simulated noise and estimator seeds depend
//! only on the decision seed and the triplet ids (common random numbers: candidates differ
//! only by their own view); the (candidate, triplet) jobs run in parallel with rayon and
//! are collected in order, so a decision is deterministic. [`GainTerms::stage`] tells
//! which stage scored a candidate. Stage A is a cheap shortlist filter: its composition,
//! frontier and path terms carry most of its ranking (the README quotes how the two
//! stages rank viewpoints against an independent run of the estimator).
//!
//! **Stage A: triplet record and surrogate.**
//! **Triplet record.** For every canonical triplet (a < b < c, read AB:C) the planner keeps
//! the camera positions from which all three landmarks were seen together (the views the
//! single-triplet estimator has), and the triplet's present ISC from the qualitative map
//! (when the host supplies it).
//!
//! **View-geometry model of the estimator.** The single-triplet estimator triangulates the
//! three landmarks from bearing views linked by the motion (`qmap::estimate`; docs/design.md); its certainty grows
//! with the number of views and their parallax. The planner predicts it with a metric
//! surrogate: each landmark's position gets the bearing-only Fisher information of the
//! views, `Λ = Λ_prior + Σᵥ nᵥnᵥᵀ / (σφ² rᵥ²)` (nᵥ ⟂ the ray, rᵥ its length), with the
//! covariance inflated by `few_view_inflation` while fewer than three views exist (the
//! estimator needs three to fix the scale-free geometry). The state distribution is the
//! histogram of EDC states of `inner_samples` draws of (A, B, C) from those Gaussians, and
//! the surrogate ISC is 1 − H/ln 20 of it.
//!
//! **Expected posterior.** The landmark means themselves are uncertain: the expectation is
//! taken over `outer_samples` draws of (A, B, C) from the metric belief (not only at its
//! mean); for each draw the views (past + the candidate's) give the posterior surrogate
//! ISC. The residual uncertainty 1 − ISC that the surrogate predicts the view removes is
//! applied to the map's present ISC: `post = 1 − (1 − present)·(1 − s_post)/(1 − s_pre)`,
//! gain = post − present (≥ 0).
//!
//! **Composition.** One step of the decay model (α = 0.5) over unordered triplets: an
//! unseen triplet {x, y, z} receives from every fourth landmark w and every choice of the
//! shared landmark b ∈ {x, y, z} (sources {a, b, w} and {b, w, d}, {a, d} = the other two)
//! the level `(1 − α²)·(ISC₁ + ISC₂)/2`, and keeps the best. The composed gain of a
//! candidate is the increase of these levels (over unseen triplets) that its predicted
//! posteriors cause.
//!
//! **Storage.** Everything is kept per triplet that the map knows (hash maps keyed by the
//! sorted landmark indices, and the known triplets indexed by landmark pair), never as
//! dense n³ arrays: memory and the per-decision set-up grow with the known triplets, and
//! the composed gain of a candidate touches only the triplets that share a pair with one
//! it sees.
//!
//! Cost per candidate: stage A O(T_v·S_o·S_i) classifications for T_v triplets in view,
//! plus O(T_v·m) for composition (m known triplets per landmark pair); stage B O(M·S·V)
//! estimator steps (fast method) for M triplets, S draws and V views. Both stages run in parallel (rayon).
//!
//! **Layout.** [`record`]: the triplet record ([`TripletMap`]); [`params`]: [`GainParams`];
//! [`surrogate`]: the view-geometry surrogate; [`composition`]: the decay-model
//! composition levels; [`terms`]: a candidate's [`GainTerms`]; [`context`]: the
//! per-decision [`GainContext`] and stage A; [`estimator`]: stage B.

pub mod composition;
pub mod context;
pub mod estimator;
pub mod params;
pub mod record;
pub mod surrogate;
pub mod terms;

pub use composition::composition_levels;
pub use context::GainContext;
pub use params::GainParams;
pub use record::{TripletKey, TripletMap, TripletRecord, canonical};
pub use surrogate::{
    LandmarkGauss, NoiseBank, belief_landmarks, expected_triplet_posterior, fast_state,
};
pub use terms::{GainStage, GainTerms};

#[cfg(test)]
mod tests;
