//! # qmap — the probabilistic qualitative map
//!
//! For landmarks A, B, C, `qmap` keeps a probability over the 20 qualitative states of C
//! relative to the baseline A→B: the Extended Double Cross (EDC).
//!
//! **Frame and states** ([`edc`]). Translate, rotate and scale so that A = (0,0) and
//! B = (0,1) ([`edc::Frame`]). Three bands split by y = 0, ½, 1, the side of the line AB
//! (x < 0 is left; x = 0 counts as right) and the unit circles around A and B ("near" is
//! a distance ≤ 1 baseline) give states 1..=20; a boundary value of y belongs to the band
//! above it. Mirroring x → −x and swapping A, B (s → 21 − s) permute the states; the
//! state is invariant under rotation, translation and positive scaling.
//!
//! **Geometry** ([`geometry`]). Inside the box x∈[−2,2], y∈[−2,3] every state has an
//! exact area (states 3, 4, 17, 18: π/4; all twenty: 20) and centroid, and can be
//! sampled uniformly.
//!
//! **Distributions and scores** ([`dist`], [`metrics`]). [`dist::Dist`] is always
//! finite, non-negative and normalised. Entropy H uses the natural log (uniform: ln 20);
//! ISC = 1 − H/ln 20. Against a true state g: DMSE = √Σ(Pᵢ − [i=g])², gmd = Σ Pᵢ‖cᵢ − c_g‖
//! over box centroids, GT rating = rank of g by probability (ties share the mean rank),
//! GT likelihood = P_g. Product fusion reports an all-zero product as an error.
//!
//! **Single-triplet estimation** ([`estimate`]). A camera measures azimuths φA, φB, φC
//! and the heading ψ of its move to the next pose. γ = φB − φA is the inscribed angle
//! over AB, so the camera lies on a circle arc through A and B; its heading follows from
//! φA; the ray at ψ must meet the next camera's arc (a quadratic); C is triangulated from
//! the φC rays and scored by their Gaussian likelihood. The posterior is integrated over
//! the position on the first arc (adaptively refined cells, branching at every
//! intersection) — under joint noise draws for the *full* method, on the measured values
//! for the *fast* one; the *baseline* takes each view alone and fuses by product. The
//! estimator is incremental: add views one at a time, read the distribution after each.
//!
//! **Joint refinement** ([`refine`]). With many views along a path (a moving robot), the
//! chain above drifts: each pose is carried forward from the previous one. [`refine`]
//! instead minimises the whitened residuals of every azimuth and heading over all camera
//! poses and C at once (Levenberg–Marquardt in the AB frame, started from rough poses such
//! as odometry), and reads the state distribution off the Laplace posterior of C, its
//! covariance inflated by the variance factor χ²/dof when that exceeds 1. When the host
//! knows its camera poses metrically (a filter's estimate with covariance),
//! [`refine::refine_triplet_posed`] uses them as priors — the whole relative motion
//! instead of only the heading of each move — and, from a depth camera, each view's range
//! to A, B and C; it solves for the poses and the three landmarks in the host's frame and
//! samples the joint Laplace posterior of (A, B, C).
//!
//! ```
//! use qmap::estimate::{EstimatorParams, Method, Noise, TripletEstimator, simulate_views};
//! use rand::{SeedableRng, rngs::ChaCha8Rng};
//!
//! // A, B, C and three camera poses [x, y, heading] in world coordinates.
//! let (a, b, c) = ([0.0, 0.0], [2.0, 0.0], [0.7, 0.5]);
//! let poses = [[1.0, -3.0, 1.5], [3.0, -2.0, 2.0], [4.0, 1.0, 3.0]];
//! let truth = qmap::edc::classify(a, b, c)?;
//! let noise = Noise::from_deg(0.0, 0.0);
//! let views = simulate_views(a, b, c, &poses, noise, &mut ChaCha8Rng::seed_from_u64(1))?;
//! let mut est = TripletEstimator::new(Method::Fast, noise, EstimatorParams::default(), 7)?;
//! for v in views {
//!     let e = est.add_view(v)?; // a distribution after every view
//!     assert!((e.distribution.probs().iter().sum::<f64>() - 1.0).abs() < 1e-9);
//! }
//! assert_eq!(est.distribution().argmax(), truth);
//! # Ok::<(), qmap::error::QmapError>(())
//! ```
//!
//! ## Composition and propagation
//!
//! **Composition table** ([`compose`]). For triplets AB:C and BC:D the table
//! `T[i][j][k] = P(AB:D = k | AB:C = i, BC:D = j)` takes C uniform in state `i` of the
//! AB frame and D uniform in state `j` of the BC frame, both inside the box
//! x∈[−2,2], y∈[−2,3] (in baselines), maps D into the AB frame and classifies it. It is
//! estimated by Monte Carlo (each state pair its own seeded stream, rayon over pairs,
//! counts of mirrored cells pooled so that `T[m(i)][m(j)][m(k)] = T[i][j][k]` exactly)
//! and shipped as integer counts (`data/compose_table.bin`, 2 000 000 samples per pair);
//! [`compose::default_table`] decodes it on first use. Composing two estimates is
//! `P(t = k) = Σ_ij P1(i)·P2(j)·T[i][j][k]`. [`perm`] holds the analogous tables from
//! AB:C to the other orderings (BA:C exactly `s → 21 − s`).
//!
//! **Triplet graph** ([`graph`]). Ordered triplets are variables; each ordered
//! `(a, b, c, d)` with AB:C, BC:D and AB:D present is a factor with potential
//! `T[s_AB:C][s_BC:D][s_AB:D]`; observed triplets carry their estimate as a prior. The
//! joint is `∝ Π priors · Π T`.
//!
//! **Propagation** ([`propagate`], generic over the number of states): *exact* marginals
//! by variable elimination on the bucket tree (min-fill order, refuses past a size
//! limit); the seed's *greedy* pass (commit the single candidate of highest information
//! score `ISC = 1 − H/ln 20`, never revisit; incremental with a lazy priority queue); the
//! *decay model* (composition level: `(1−α)·CL` from one finished neighbour,
//! `(1−α²)·mean` from two, α = 0.5); and damped *loopy belief propagation*, which uses
//! every factor and revises observed triplets too, and is much closer to exact than
//! greedy (`qexplore bench propagation`).

pub mod compose;
pub mod dist;
pub mod edc;
pub mod error;
pub mod estimate;
pub mod geometry;
pub mod gold;
pub mod graph;
pub mod graph_bench;
pub mod metrics;
pub mod perm;
pub mod propagate;
pub mod qualmap;
pub mod refine;
pub mod stats;
#[cfg(feature = "testing")]
pub mod testing;
pub mod triplet_bench;
