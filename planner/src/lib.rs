//! # planner — next-best-view planning over a qualitative map
//!
//! The planner decides where a robot mapping landmark triplets qualitatively should look
//! next, and drives it there.
//!
//! - [`belief`]: an EKF over the robot pose and landmark positions (odometry as chord
//!   length + rotation with variances linear in the motion; range–bearing updates with a
//!   χ² gate; bearing-only with delayed initialisation by triangulation), or a pose
//!   supplied by the host's navigation stack.
//! - [`candidates`]: viewpoints on rings around landmarks whose triplets still lack views
//!   and at frontiers, kept if collision-free and reachable on the PRM.
//! - [`gain`]: the expected ISC gain of a viewpoint (ISC = 1 − H/ln 20), by a two-stage
//!   scorer. Stage A ranks every candidate cheaply: for each triplet it would see (range,
//!   field of view, line of sight through the known obstacles), a view-geometry surrogate
//!   of the single-triplet estimator (bearing-only triangulation information of the views,
//!   EDC-state histogram of samples) evaluated over draws of the landmarks from the belief,
//!   its predicted reduction of the residual uncertainty 1 − ISC applied to the map's
//!   present ISC. Stage B re-scores the best few with the real single-triplet estimator
//!   (qmap, fast method): for the least-known triplets each sees, measurements of the
//!   recorded views plus the candidate's view are simulated at a few landmark draws from
//!   the belief and fed to the estimator; the mean posterior ISC minus the present ISC is
//!   the gain. Composition carries the raised ISCs to unseen triplets by one step of the
//!   decay model, ISC_t = (1 − α²)(ISC₁ + ISC₂)/2 with α = 0.5.
//! - [`focused`]: the collision probability along a path,
//!   P(x) ≈ exp(−δᵀ Σ(x)⁻¹ δ) (δ the clearance vector to the nearest obstacle point, Σ(x)
//!   the pose covariance predicted along the path) or the half-plane tail Φ(−c/σₙ);
//!   stage 1 picks the landmarks whose upkeep lowers the worst P; stage 2 picks ≤ k of m
//!   measurements maximising log det(Λ₀ + Σ AᵢAᵢᵀ) greedily (determinant lemma) and bounds
//!   every selection by the convex relaxation solved with clarabel using second-order and
//!   exponential cones only (a D-optimal-design SOCP), with a certificate from concavity.
//! - [`nbv`]: score = gain − w_c·P_max(path) − w_p·path cost; the stage-B shortlist is
//!   ranked ahead of the stage-A-only rest; the best reachable candidate is the goal, the
//!   PRM gives the path.
//! - [`explorer`]: the exploration core, the per-cycle state machine a host calls every
//!   cycle (odometry or its own pose, detections and a range scan in; a velocity command,
//!   a new goal and path, or `Done(StopReason)` out), running the policies `nbv`,
//!   `frontier` and `random` (see `docs/core.md`).
//! - [`pursuit`]: regulated pure pursuit (arc-length look-ahead, κ = 2 sin α / L, speed
//!   regulated by curvature, obstacle proximity and the remaining distance, goal
//!   hysteresis, rotate in place).
//!
//! ```
//! use planner::focused::{SelectionProblem, greedy_select, relaxation_bound, RelaxationSettings};
//! use nalgebra::DMatrix;
//! // Three bearing-like measurements of a 2-D landmark, budget 2.
//! let p = SelectionProblem {
//!     prior: DMatrix::identity(2, 2),
//!     factors: vec![
//!         DMatrix::from_column_slice(2, 1, &[3.0, 0.0]),
//!         DMatrix::from_column_slice(2, 1, &[2.9, 0.3]),
//!         DMatrix::from_column_slice(2, 1, &[0.0, 2.0]),
//!     ],
//!     k: 2,
//! };
//! let g = greedy_select(&p).unwrap();
//! assert_eq!(g.chosen, vec![0, 2]); // the orthogonal pair
//! let r = relaxation_bound(&p, &RelaxationSettings::default()).unwrap();
//! assert!(g.log_det <= r.bound + 1e-9);
//! ```

pub mod belief;
pub mod candidates;
pub mod error;
pub mod explorer;
pub mod focused;
pub mod focused_bench;
pub mod gain;
pub mod geom;
pub mod nbv;
pub mod pursuit;
pub mod scenario;

pub use error::PlannerError;
pub use geom::Pose2;
