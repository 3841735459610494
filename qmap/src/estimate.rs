//! Single-triplet estimation: the probability of the EDC state of C in the AB frame from
//! bearing-only views taken along a camera path.
//!
//! # Model
//!
//! Everything happens in the scale-free AB frame (A = (0,0), B = (0,1)); bearings are
//! invariant under the world → frame similarity. A view at camera pose (P, θ) measures
//! the azimuths φA, φB, φC of the three landmarks (counter-clockwise from the forward
//! axis) and, once the camera moves on, the heading ψ of the move to the next pose (in
//! this camera's frame). Each measurement carries Gaussian noise (σφ, σψ).
//!
//! * **Locus.** γ = φB − φA is the inscribed angle subtending AB, so P lies on the arc of
//!   the circle through A and B on the side sign(γ) (left of A→B for γ > 0). The arc is
//!   parametrised by the angle α = ∠PAB ∈ (0, π − |γ|): by the law of sines
//!   |AP| = sin(π − |γ| − α)/sin|γ|; the heading follows as θ = dir(P→A) − φA. A uniform
//!   α is a uniform prior on the first camera's heading.
//! * **Motion chain.** The ray from Pᵢ with direction θᵢ + ψᵢ must meet the next locus:
//!   with P = Pᵢ + t·d, the condition "directed angle from P→A to P→B is γ" is
//!   cross·cos γ − dot·sin γ = 0, a quadratic in t; its roots with t > 0 on the correct
//!   side of AB are the candidate next poses (0, 1 or 2: hypotheses branch).
//! * **Triangulation.** C is the range-weighted least-squares intersection of the rays
//!   θᵢ + φCᵢ; the C-bearing likelihood is exp(−Σeᵢ²/2σ²) over the angular residuals eᵢ
//!   (a ray pointing away from C gives |eᵢ| ≈ π, i.e. weight ≈ 0). With one view, or
//!   rays within `min_ray_angle_deg` of parallel, C is spread along the first ray with an
//!   area-uniform prior out to `c_prior_radius` baselines beyond the AB midpoint.
//! * **Quadrature in α.** One view leaves one free parameter (α), two views still one,
//!   three views fix it (5 unknowns, 5 measurements). Each hypothesis is a cell of the α
//!   axis with a branch label; its mass is likelihood × cell width. From the third view
//!   on, the cells with the highest likelihood are subdivided (`refine_*`) and re-chained
//!   from the first view, so narrow likelihood peaks are integrated accurately;
//!   negligible cells are pruned (`prune_log_drop`, `max_hypotheses`).
//! * **Prior.** With `area_prior` every hypothesis is weighted by the area Jacobian of
//!   its poses (|∂P/∂(α, γ)| = r·sin α/sin²γ for the first camera, t·|∂t/∂γ| for a pose
//!   reached along a ray), i.e. a uniform prior on camera positions rather than on the
//!   measurements; this removes spurious solutions with a camera next to A or B. The full
//!   method adds a proper position prior on cameras and C (see [`Method::Full`]).
//! * **Fallbacks.** If fewer than `rebuild_below` hypotheses survive a view, all views are
//!   replayed on an 8× finer grid; if the fast method still finds no chain (the ray at
//!   the measured heading misses the next locus), the last heading is retried at
//!   ψ ± k·σψ, k = 1, 2, 3, each weighted exp(−k²/2). Only then is the view rejected.
//!
//! # Methods
//!
//! * [`Method::Full`] — sample-based with the motion model: `draws` joint noise samples
//!   perturb the A/B azimuths and headings of every view (moving each locus and each
//!   motion ray); for each draw the chain above is integrated over α, weighted by the
//!   Gaussian C-bearing likelihood (width σφ), and every hypothesis contributes
//!   `c_samples` points drawn from C's conditional Gaussian given the poses. States are
//!   summed over all draws (draws weighted by their evidence). This is importance
//!   sampling with the noise prior as proposal: the perturbed A/B azimuths and headings
//!   are *not* weighted again by their own likelihood (that would count their noise
//!   twice); the weight is the likelihood of the remaining constraints (the C bearings)
//!   times the position prior. The prior is the area prior above times a proper,
//!   heavy-tailed prior on every camera position and on C, density (1 + d²/R²)⁻²/(πR²)
//!   at distance d from the AB midpoint (`position_prior_radius` R, baselines), which
//!   keeps far-away, ill-conditioned solutions from soaking up mass; the chain prunes
//!   with this weight.
//!
//!   From the third view on the final weights are exact in two respects (both on by
//!   default, fields of [`FullParams`]):
//!   - *C integral* (`c_importance`): a hypothesis' weight must be
//!     ∫ L(C)·p(C | poses) dC, not the peak likelihood at the least-squares C. Its
//!     `c_samples` points are drawn from the Gaussian (Laplace) approximation widened
//!     1.5× and weighted by the exact C-bearing likelihood × prior / proposal density.
//!   - *Scene prior* (`scene_box`): A, B, C and every camera uniform and independent in a
//!     square (aspect W × H) of unknown position, orientation and size — in the AB frame a
//!     joint density of C and the cameras (see [`FullParams::scene_box`]) that replaces
//!     the heavy-tailed one. It is the exact prior of the bench's scenarios (up to the
//!     box's aspect 6 × 7; [1, 1] and [6, 7] give the same figures).
//!
//!   Checked against an independent reference posterior (`qmap/tests/gold.rs`:
//!   pushforward importance sampling over all 11 unknowns of the 3-view problem, every
//!   exact root of the noiseless system weighted by prior / |det J|): over the 300
//!   bench trials (2°/5°) the total-variation distance to the reference under the bench
//!   prior has median 0.040 and mean 0.067 (without these two corrections 0.077 and
//!   0.122; with `draws` = 256, 0.026 and 0.048, at the reference's own Monte-Carlo
//!   error). On the bench they lower the median DMSE from 0.399 to 0.368 and the Brier
//!   score from 0.414 to 0.383; the exact posterior itself has median DMSE 0.402 and
//!   Brier 0.370 (256 draws: 0.391 and 0.371). The result is
//!   calibrated (see [`MethodSummary::reliability`]); it is broader than the fast
//!   method's because the fast method ignores the noise propagated into C.
//! * [`Method::Fast`] — geometry only: the measured values define a single locus chain, no
//!   noise samples; the residual tolerance is the inflated width
//!   `sigma_scale·√(σφ² + σψ²)`; each hypothesis contributes its triangulated C.
//! * [`Method::Baseline`] — Padgett-style: each view alone, no motion model (camera
//!   anywhere on its locus, C anywhere on its ray, bearings perturbed by their noise),
//!   each view's posterior P(s | zᵢ) is mixed with `floor` of the uniform distribution
//!   and the views are fused as independent evidence, P(s | z₁..zₙ) ∝ π(s)·Πᵢ P(s | zᵢ)/π(s),
//!   with π the prior state distribution of C uniform in the prior disc (the prior every
//!   per-view posterior already contains, so it is counted once, not n times).
//!
//! The estimator also gives the camera's own qualitative state in the AB frame for every
//! view (qualitative localisation).
//!
//! Complexity per added view: Full O(draws·(H + refine)·n·(1 + c_samples·scene_angles)), Fast O((H + refine)·n) with
//! H ≤ `max_hypotheses` hypotheses and n views; Baseline O(samples).

// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::dist::Dist;
use crate::edc::{Frame, NUM_STATES, State, classify_frame};
use crate::error::QmapError;
use rand::rngs::ChaCha8Rng;
use rand::{Rng, RngExt, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Grid refinement factor of the fallback replay when every hypothesis died.
const REBUILD_FACTOR: usize = 8;

/// Cap on |∂t/∂γ|/(1 + t) in the area prior of a chained pose (near-tangent intersections
/// would otherwise give unbounded, spiky importance weights).
const JAC_CAP: f64 = 10.0;

/// Maximum number of views one estimator accepts (branch labels are 64-bit).
pub const MAX_VIEWS: usize = 64;

/// One camera view of a triplet: azimuths of A, B, C (radians, counter-clockwise from
/// the camera's forward axis) and the heading of the move to the next pose in this
/// camera's frame (`None` on the last view, or until the move is known).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct View {
    /// Azimuth φA of landmark A.
    pub a: f64,
    /// Azimuth φB of landmark B.
    pub b: f64,
    /// Azimuth φC of landmark C.
    pub c: f64,
    /// Heading ψ of the move to the next pose, in this camera's frame.
    #[serde(default)]
    pub heading: Option<f64>,
}

/// Measurement noise (standard deviations, radians).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Noise {
    /// Azimuth noise σφ.
    pub azimuth: f64,
    /// Heading noise σψ.
    pub heading: f64,
}

impl Noise {
    /// Noise given in degrees.
    pub fn from_deg(azimuth_deg: f64, heading_deg: f64) -> Noise {
        Noise {
            azimuth: azimuth_deg.to_radians(),
            heading: heading_deg.to_radians(),
        }
    }

    fn validate(&self) -> Result<(), QmapError> {
        for (name, v) in [
            ("azimuth noise", self.azimuth),
            ("heading noise", self.heading),
        ] {
            if !v.is_finite() {
                return Err(QmapError::NonFinite { what: name.into() });
            }
            if v < 0.0 {
                return Err(QmapError::InvalidParam {
                    name: name.into(),
                    reason: format!("must be >= 0, got {v}"),
                });
            }
        }
        Ok(())
    }
}

/// Estimation method (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Sample-based with the motion model.
    Full,
    /// Geometry-only fast approximation.
    Fast,
    /// Each view alone, product fusion (Padgett-style).
    Baseline,
}

impl Method {
    /// All methods, in the order full, fast, baseline.
    pub const ALL: [Method; 3] = [Method::Full, Method::Fast, Method::Baseline];

    /// Lower-case name (`"full"`, `"fast"`, `"baseline"`).
    pub fn name(self) -> &'static str {
        match self {
            Method::Full => "full",
            Method::Fast => "fast",
            Method::Baseline => "baseline",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = QmapError;
    fn from_str(s: &str) -> Result<Method, QmapError> {
        match s {
            "full" => Ok(Method::Full),
            "fast" => Ok(Method::Fast),
            "baseline" => Ok(Method::Baseline),
            _ => Err(QmapError::InvalidParam {
                name: "method".into(),
                reason: format!("`{s}` is not one of full, fast, baseline"),
            }),
        }
    }
}

/// Parameters of the α-quadrature chain shared by the full and fast methods.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ChainParams {
    /// Number of cells on the first locus (α axis).
    pub first_samples: usize,
    /// From the third view on: how many of the most likely cells are subdivided per level.
    pub refine_top: usize,
    /// Children per subdivided cell.
    pub refine_factor: usize,
    /// Subdivision levels per added view.
    pub refine_levels: usize,
    /// Cells whose log-likelihood is more than this below the best are dropped.
    pub prune_log_drop: f64,
    /// Cap on hypotheses kept (per noise draw); the least massive are dropped.
    pub max_hypotheses: usize,
    /// When fewer hypotheses than this survive a view (over all draws), every view is
    /// replayed on a first-locus grid 8× finer (narrow windows of α that chain).
    pub rebuild_below: usize,
}

impl Default for ChainParams {
    fn default() -> Self {
        ChainParams {
            first_samples: 128,
            refine_top: 6,
            refine_factor: 8,
            refine_levels: 2,
            prune_log_drop: 16.0,
            max_hypotheses: 512,
            rebuild_below: 16,
        }
    }
}

/// Parameters of [`Method::Full`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FullParams {
    /// Joint noise draws (each perturbs every A/B azimuth and heading).
    pub draws: usize,
    /// Points drawn per hypothesis from C's conditional Gaussian given the poses.
    pub c_samples: usize,
    /// The α-quadrature chain of each draw.
    pub chain: ChainParams,
    /// Scale R (baselines) of a proper, heavy-tailed prior on the positions of the
    /// cameras and of C: density (1 + d²/R²)⁻²/(πR²) at distance d from the AB midpoint.
    /// 0 turns it off (improper uniform prior on positions).
    pub position_prior_radius: f64,
    /// Weight every hypothesis by C's Laplace evidence ∫ L(C)·p(C) dC (volume √det Σ_C
    /// times the prior) instead of the peak C-bearing likelihood times the prior. Off by
    /// default: on the bench (300 trials, 2°/5°, seeds 0–2) it gave a slightly worse
    /// Brier score (0.44/0.40/0.43 against 0.41/0.37/0.40) — the Gaussian approximation
    /// of C is poor for the nearly parallel rays whose volume factor it inflates.
    pub c_laplace: bool,
    /// Which sampler implements the method (default [`FullSampler::Chain`]).
    pub sampler: FullSampler,
    /// Scene prior (chain sampler only): `[W, H]`, the aspect of a box in which A, B, C
    /// and every camera are a priori uniform and independent, the box itself at an
    /// unknown position, orientation and scale. In the AB frame this is the density
    /// p(C, P₁..Pₙ) ∝ ∫dρ ∫ds s^(2n+3)·(W − s·a(ρ))₊·(H − s·b(ρ))₊ with a, b the
    /// extents of all points rotated by ρ (the s-integral in closed form, the ρ-integral
    /// by `scene_angles` midpoints over [0, π)). It replaces the heavy-tailed position
    /// prior in the final weights from the third view on (the chain still prunes with
    /// the heavy-tailed one; with fewer views C lies on a ray and the chain's weights
    /// are used). `None` (default):
    /// off. With the bench's own region (`[6, 7]`) it is the bench's exact prior.
    pub scene_box: Option<[f64; 2]>,
    /// Midpoints of the ρ-quadrature of the scene prior.
    pub scene_angles: usize,
    /// Integrate C exactly (by importance sampling) in the final weights: the
    /// `c_samples` points of every hypothesis are drawn from its Gaussian approximation
    /// widened 1.5× and weighted by the exact C-bearing likelihood × prior / proposal
    /// density (parallel-ray hypotheses: points along the ray, with the ridge width
    /// √(2π)σ). From the third view on.
    pub c_importance: bool,
    /// Settings of [`FullSampler::SeedTree`] (unused by the chain sampler).
    pub tree: SeedTreeParams,
}

/// Sampler of [`Method::Full`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FullSampler {
    /// Importance sampling over joint A/B-azimuth and heading noise draws with
    /// α-quadrature along the first locus (see the module docs). The default.
    #[default]
    Chain,
    /// The seed's sampling tree, as its slides describe it: for every view draw
    /// `samples_per_view` camera poses on that view's locus (A/B azimuths perturbed by
    /// their noise, α uniform), pair every survivor of the previous views with every new
    /// pose, weight the pair by the Gaussian likelihood of the measured heading and of
    /// the C bearings of the triangulated C, drop pairs failing the consistency tests
    /// (any residual beyond `gate_sigmas`·σ), keep the `max_survivors` heaviest, and sum
    /// the weights per state of the triangulated C (a point per survivor). No position
    /// prior. Measured on the bench it is *not* better than the chain (see
    /// [`SeedTreeParams`]); 15–80 ms per 3-view triplet.
    SeedTree,
}

/// Parameters of [`FullSampler::SeedTree`].
///
/// Measured (`qexplore bench triplet --methods full`, 300 trials, 2°/5°, seed 0), median
/// DMSE / median entropy / Brier / log score / argmax accuracy:
///
/// | setting | DMSE | entropy | Brier | log | acc |
/// |---|---|---|---|---|---|
/// | chain (default sampler) | 0.368 | 0.64 | 0.383 | −0.74 | 0.72 |
/// | chain, peak C likelihood, heavy-tailed prior (before) | 0.399 | 0.64 | 0.414 | −0.84 | 0.69 |
/// | tree, defaults (300/view, 3σ, 1000) | 0.407 | 0.55 | 0.459 | −1.14 | 0.68 |
/// | tree, 100/view | 0.437 | 0.59 | 0.468 | −1.08 | 0.67 |
/// | tree, 1000/view, 3000 survivors | 0.387 | 0.56 | 0.455 | −1.15 | 0.69 |
/// | tree, 300/view, 30 survivors | 0.975 | 0.28 | 0.832 | −4.36 | 0.42 |
///
/// The tree never reaches the seed's figures (median DMSE 0.16, entropy 5·10⁻³) and is
/// worse calibrated than the chain; the Bayes posterior of the bench itself has median
/// DMSE 0.40 (the gold check in `qmap/tests/gold.rs`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SeedTreeParams {
    /// Camera poses drawn on every view's locus.
    pub samples_per_view: usize,
    /// Consistency test: a pair is dropped when its heading residual or any C-bearing
    /// residual exceeds this many standard deviations.
    pub gate_sigmas: f64,
    /// Survivors kept after each view (the heaviest).
    pub max_survivors: usize,
}

impl Default for SeedTreeParams {
    fn default() -> Self {
        SeedTreeParams {
            samples_per_view: 300,
            gate_sigmas: 3.0,
            max_survivors: 1000,
        }
    }
}

impl Default for FullParams {
    fn default() -> Self {
        FullParams {
            sampler: FullSampler::Chain,
            tree: SeedTreeParams::default(),
            scene_box: Some([1.0, 1.0]),
            scene_angles: 8,
            c_importance: true,
            position_prior_radius: 2.0,
            c_laplace: false,
            draws: 64,
            c_samples: 4,
            chain: ChainParams {
                first_samples: 96,
                refine_top: 4,
                refine_factor: 6,
                refine_levels: 2,
                prune_log_drop: 16.0,
                max_hypotheses: 256,
                rebuild_below: 16,
            },
        }
    }
}

/// Parameters of [`Method::Fast`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FastParams {
    /// Residual tolerance width = `sigma_scale`·√(σφ² + σψ²) (floored by `min_sigma_deg`).
    pub sigma_scale: f64,
    /// The α-quadrature chain.
    pub chain: ChainParams,
}

impl Default for FastParams {
    fn default() -> Self {
        FastParams {
            sigma_scale: 0.4,
            chain: ChainParams {
                first_samples: 64,
                refine_top: 4,
                refine_factor: 8,
                refine_levels: 2,
                prune_log_drop: 16.0,
                max_hypotheses: 512,
                rebuild_below: 4,
            },
        }
    }
}

/// Parameters of [`Method::Baseline`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BaselineParams {
    /// Monte-Carlo samples per view.
    pub samples: usize,
    /// Weight of the uniform distribution mixed into each view before product fusion
    /// (keeps the product from vanishing).
    pub floor: f64,
}

impl Default for BaselineParams {
    fn default() -> Self {
        BaselineParams {
            samples: 4000,
            floor: 1e-3,
        }
    }
}

/// All estimator parameters. `Default` gives the tuned values.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct EstimatorParams {
    /// [`Method::Full`].
    pub full: FullParams,
    /// [`Method::Fast`].
    pub fast: FastParams,
    /// [`Method::Baseline`].
    pub baseline: BaselineParams,
    /// Shared geometry settings.
    pub geometry: GeometryParams,
}

/// Geometry settings shared by all methods.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GeometryParams {
    /// Floor on every noise width used in likelihoods and perturbations (degrees), so
    /// noiseless input still has a finite tolerance.
    pub min_sigma_deg: f64,
    /// Rays closer than this to parallel do not triangulate C (degrees).
    pub min_ray_angle_deg: f64,
    /// Radius (baselines) of the disc around the AB midpoint in which C is a priori
    /// uniform, used when C is only known to lie on a ray (one view, parallel rays, the
    /// baseline method).
    pub c_prior_radius: f64,
    /// Points per hypothesis along a ray when C is only known to lie on it.
    pub ray_samples: usize,
    /// |γ| is clamped to [`min_gamma`, π − `min_gamma`] (radians) so a camera on the line
    /// AB still has a (very flat) locus.
    pub min_gamma: f64,
    /// Weight hypotheses by a uniform prior on camera positions (the area Jacobians
    /// |∂P/∂(α, γ)| of the first pose and |∂P/∂(ψ, γ)| of every chained pose); otherwise
    /// the implicit prior is uniform in the first camera's heading and in the
    /// measurements. Suppresses spurious solutions with cameras next to A or B.
    pub area_prior: bool,
}

impl Default for GeometryParams {
    fn default() -> Self {
        GeometryParams {
            min_sigma_deg: 0.01,
            min_ray_angle_deg: 1.0,
            c_prior_radius: 2.5,
            ray_samples: 16,
            min_gamma: 1e-6,
            area_prior: true,
        }
    }
}

impl EstimatorParams {
    /// Check every parameter's range.
    pub fn validate(&self) -> Result<(), QmapError> {
        let bad = |name: &str, reason: &str| {
            Err(QmapError::InvalidParam {
                name: name.into(),
                reason: reason.into(),
            })
        };
        for (pre, c) in [
            ("full.chain", &self.full.chain),
            ("fast.chain", &self.fast.chain),
        ] {
            if c.first_samples == 0 || c.first_samples > 1_000_000 {
                return bad(&format!("{pre}.first_samples"), "must be in 1..=1000000");
            }
            if c.refine_factor == 0 || c.refine_factor > 1000 {
                return bad(&format!("{pre}.refine_factor"), "must be in 1..=1000");
            }
            if c.refine_levels > 20 || c.refine_top > 100_000 {
                return bad(&format!("{pre}.refine_levels"), "too large");
            }
            if c.max_hypotheses == 0 {
                return bad(&format!("{pre}.max_hypotheses"), "must be >= 1");
            }
            if !(c.prune_log_drop > 0.0) {
                return bad(&format!("{pre}.prune_log_drop"), "must be > 0");
            }
        }
        if self.full.draws == 0 || self.full.draws > 100_000 {
            return bad("full.draws", "must be in 1..=100000");
        }
        let r = self.full.position_prior_radius;
        if !(r >= 0.0 && r.is_finite()) {
            return bad("full.position_prior_radius", "must be a finite number >= 0");
        }
        if let Some([w, h]) = self.full.scene_box
            && !(w > 0.0 && h > 0.0 && w.is_finite() && h.is_finite())
        {
            return bad("full.scene_box", "both sides must be finite numbers > 0");
        }
        if self.full.scene_angles < 4 || self.full.scene_angles > 100_000 {
            return bad("full.scene_angles", "must be in 4..=100000");
        }
        let t = &self.full.tree;
        if t.samples_per_view == 0 || t.samples_per_view > 100_000 {
            return bad("full.tree.samples_per_view", "must be in 1..=100000");
        }
        if t.max_survivors == 0 || t.max_survivors > 1_000_000 {
            return bad("full.tree.max_survivors", "must be in 1..=1000000");
        }
        if !(t.gate_sigmas > 0.0) {
            return bad("full.tree.gate_sigmas", "must be > 0 (may be infinite)");
        }
        if self.full.c_samples > 100_000 {
            return bad("full.c_samples", "must be <= 100000");
        }
        if !(self.fast.sigma_scale > 0.0 && self.fast.sigma_scale.is_finite()) {
            return bad("fast.sigma_scale", "must be a finite number > 0");
        }
        if self.baseline.samples == 0 || self.baseline.samples > 100_000_000 {
            return bad("baseline.samples", "must be in 1..=100000000");
        }
        if !(0.0..=1.0).contains(&self.baseline.floor) {
            return bad("baseline.floor", "must be in [0, 1]");
        }
        let g = &self.geometry;
        if !(g.min_sigma_deg > 0.0 && g.min_sigma_deg.is_finite()) {
            return bad("geometry.min_sigma_deg", "must be a finite number > 0");
        }
        if !(g.min_ray_angle_deg >= 0.0 && g.min_ray_angle_deg < 90.0) {
            return bad("geometry.min_ray_angle_deg", "must be in [0, 90)");
        }
        if !(g.c_prior_radius > 0.0 && g.c_prior_radius.is_finite()) {
            return bad("geometry.c_prior_radius", "must be a finite number > 0");
        }
        if g.ray_samples == 0 || g.ray_samples > 100_000 {
            return bad("geometry.ray_samples", "must be in 1..=100000");
        }
        if !(g.min_gamma > 0.0 && g.min_gamma < 0.1) {
            return bad("geometry.min_gamma", "must be in (0, 0.1)");
        }
        Ok(())
    }
}

/// SplitMix64-style mixing of a seed with a stream index (for per-view / per-trial seeds).
pub fn mix_seed(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Wrap an angle to (−π, π].
pub fn wrap_angle(x: f64) -> f64 {
    let mut y = x.rem_euclid(2.0 * PI);
    if y > PI {
        y -= 2.0 * PI;
    }
    y
}

#[derive(Clone, Copy, Debug)]
struct Pose {
    p: [f64; 2],
    th: f64,
    /// Log of the area Jacobian of this pose's step (uniform prior on positions).
    lj: f64,
}

/// Possibly perturbed measurements of one view used by one chain.
#[derive(Clone, Copy, Debug)]
struct Meas {
    a: f64,
    b: f64,
    c: f64,
    /// Heading to the next view (NaN until used).
    psi: f64,
}

/// Signed, clamped inscribed angle of a view.
fn gamma_of(m: &Meas, min_gamma: f64) -> f64 {
    let g = wrap_angle(m.b - m.a);
    let s = if g < 0.0 { -1.0 } else { 1.0 };
    s * g.abs().clamp(min_gamma, PI - min_gamma)
}

/// Pose on the first locus at α = u·(π − |γ|).
fn first_pose(m: &Meas, u: f64, min_gamma: f64) -> Option<Pose> {
    let g = gamma_of(m, min_gamma);
    let ag = g.abs();
    let alpha = u * (PI - ag);
    let r = (PI - ag - alpha).sin() / ag.sin();
    let s = g.signum();
    let p = [-s * r * alpha.sin(), r * alpha.cos()];
    let th = (-p[1]).atan2(-p[0]) - m.a;
    // |∂P/∂(α, γ)| = r·sin α / sin²|γ| (polar coordinates around A).
    let lj = (r * alpha.sin() / (ag.sin() * ag.sin())).ln();
    (p[0].is_finite() && p[1].is_finite() && r > 0.0 && lj.is_finite()).then_some(Pose {
        p,
        th,
        lj,
    })
}

fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// Poses on the locus of `m` along the ray from `prev` at heading `psi` (camera frame),
/// sorted by distance. Returns the number found (0..=2).
fn next_poses(prev: &Pose, psi: f64, m: &Meas, min_gamma: f64, out: &mut [Pose; 2]) -> usize {
    let g = gamma_of(m, min_gamma);
    let (sg, cg) = g.sin_cos();
    let dir = prev.th + psi;
    let d = [dir.cos(), dir.sin()];
    let a0 = [-prev.p[0], -prev.p[1]];
    let b0 = [-prev.p[0], 1.0 - prev.p[1]];
    let c0 = cross(a0, b0);
    let c1 = cross([a0[0] - b0[0], a0[1] - b0[1]], d);
    let e0 = dot(a0, b0);
    let e1 = dot([a0[0] + b0[0], a0[1] + b0[1]], d);
    let qa = -sg;
    let qb = sg * e1 - cg * c1;
    let qc = cg * c0 - sg * e0;
    let disc = qb * qb - 4.0 * qa * qc;
    if !(disc >= 0.0) {
        return 0;
    }
    let q = -0.5 * (qb + qb.signum() * disc.sqrt());
    let mut roots = [f64::NAN; 2];
    if q != 0.0 {
        roots[0] = qc / q;
    }
    if qa != 0.0 {
        roots[1] = q / qa;
    }
    if roots[1] < roots[0] {
        roots.swap(0, 1);
    }
    let scale = 1.0 + prev.p[0].abs() + prev.p[1].abs();
    let mut n = 0;
    for t in roots {
        if !(t.is_finite() && t > 1e-9 * scale) {
            continue;
        }
        let p = [prev.p[0] + t * d[0], prev.p[1] + t * d[1]];
        let side = cross([-p[0], -p[1]], [-p[0], 1.0 - p[1]]);
        if side * sg <= 0.0 {
            continue;
        }
        let th = (-p[1]).atan2(-p[0]) - m.a;
        // |∂P/∂(ψ, γ)| = t·|∂t/∂γ|, with ∂t/∂γ = −F_γ/F_t for
        // F = cos γ·cross − sin γ·dot.
        let cr = c0 - t * c1;
        let dt = e0 - t * e1 + t * t;
        let f_g = -sg * cr - cg * dt;
        let f_t = -cg * c1 - sg * (2.0 * t - e1);
        let dtdg = (f_g / f_t).abs().min(JAC_CAP * (1.0 + t));
        let lj = (t * dtdg).max(1e-300).ln();
        if p[0].is_finite() && p[1].is_finite() && th.is_finite() && lj.is_finite() {
            out[n] = Pose { p, th, lj };
            n += 1;
        }
    }
    n
}

/// Least-squares C from the rays of `poses` (bearings in `meas`).
#[derive(Clone, Copy, Debug)]
struct CFit {
    c: [f64; 2],
    /// Cholesky factor (l11, l21, l22) of the C covariance / σ²; unused in ray mode.
    chol: [f64; 3],
    /// C is only known to lie on the first ray.
    ray: bool,
    /// Log-likelihood of the C bearings.
    logl: f64,
}

struct Geo {
    min_gamma: f64,
    min_sin2: f64,
    c_prior_radius: f64,
    ray_samples: usize,
    area_prior: bool,
    /// Scale R of the proper position prior of cameras and C (0: off, improper uniform).
    pos_r: f64,
    /// Weight a triangulated C by its Laplace evidence (volume and prior) rather than by
    /// the peak likelihood.
    c_laplace: bool,
}

impl Geo {
    /// Log prior of a chain of poses: the area Jacobians (when the area prior is on) plus
    /// the position prior of every camera (when `pos_r` > 0).
    fn lprior(&self, poses: &[Pose]) -> f64 {
        let mut l = 0.0;
        if self.area_prior {
            l += poses.iter().map(|p| p.lj).sum::<f64>();
        }
        if self.pos_r > 0.0 {
            l += poses.iter().map(|p| self.lpos(p.p)).sum::<f64>();
        }
        l
    }

    /// Log density of the position prior at `x` (normalised; 0 when off): the 2-D
    /// heavy-tailed density (1 + d²/R²)⁻² / (πR²), d = distance from the AB midpoint.
    fn lpos(&self, x: [f64; 2]) -> f64 {
        if self.pos_r > 0.0 {
            let r2 = self.pos_r * self.pos_r;
            let d2 = x[0] * x[0] + (x[1] - 0.5) * (x[1] - 0.5);
            -2.0 * (d2 / r2).ln_1p() - (PI * r2).ln()
        } else {
            0.0
        }
    }
}

fn ray_ssr(c: [f64; 2], poses: &[Pose], meas: &[Meas]) -> f64 {
    poses
        .iter()
        .zip(meas)
        .map(|(q, m)| {
            let e = wrap_angle((c[1] - q.p[1]).atan2(c[0] - q.p[0]) - (q.th + m.c));
            e * e
        })
        .sum()
}

/// The chord `[t0, t1]` of the ray from `p` with direction `d` inside the prior disc of
/// radius `r` around the AB midpoint (0, 0.5); `None` if the ray misses it.
fn prior_chord(p: [f64; 2], d: [f64; 2], r: f64) -> Option<(f64, f64)> {
    let q = [p[0], p[1] - 0.5];
    let b = dot(q, d);
    let c = dot(q, q) - r * r;
    let disc = b * b - c;
    if !(disc > 0.0) {
        return None;
    }
    let s = disc.sqrt();
    let t1 = -b + s;
    let t0 = (-b - s).max(0.0);
    (t1 > t0).then_some((t0, t1))
}

/// Points along the first ray for ray mode: C uniform (area) in the prior disc, i.e.
/// density ∝ t on the chord inside it. Calls `f(C, logw)` with the log-likelihood of the
/// other rays; returns the log prior mass of the chord, ln((t1² − t0²)/(2πr²)), or −∞.
fn ray_points(
    poses: &[Pose],
    meas: &[Meas],
    geo: &Geo,
    inv2s2: f64,
    mut f: impl FnMut([f64; 2], f64),
) -> f64 {
    let p = poses[0].p;
    let w = poses[0].th + meas[0].c;
    let d = [w.cos(), w.sin()];
    let r = geo.c_prior_radius;
    let Some((t0, t1)) = prior_chord(p, d, r) else {
        return f64::NEG_INFINITY;
    };
    let k = geo.ray_samples;
    for i in 0..k {
        let v = (i as f64 + 0.5) / k as f64;
        let t = (t0 * t0 + v * (t1 * t1 - t0 * t0)).sqrt();
        let c = [p[0] + t * d[0], p[1] + t * d[1]];
        let lw = if poses.len() > 1 {
            -ray_ssr(c, poses, meas) * inv2s2
        } else {
            0.0
        };
        f(c, lw);
    }
    ((t1 * t1 - t0 * t0) / (2.0 * PI * r * r)).ln()
}

fn fit_c(poses: &[Pose], meas: &[Meas], geo: &Geo, inv2s2: f64) -> CFit {
    let ray_fit = || {
        let mut lse = LogSumExp::new();
        let prior = ray_points(poses, meas, geo, inv2s2, |_, lw| lse.add(lw));
        CFit {
            c: poses[0].p,
            chol: [0.0; 3],
            ray: true,
            logl: prior + lse.value() - (geo.ray_samples as f64).ln(),
        }
    };
    if poses.len() < 2 {
        return ray_fit();
    }
    let mut c = [0.0; 2];
    let mut m = [0.0; 3];
    for iter in 0..3 {
        m = [0.0; 3];
        let mut v = [0.0; 2];
        let mut mu = [0.0; 3];
        for (q, me) in poses.iter().zip(meas) {
            let w = q.th + me.c;
            let n = [-w.sin(), w.cos()];
            let wt = if iter == 0 {
                1.0
            } else {
                let r2 = (c[0] - q.p[0]).powi(2) + (c[1] - q.p[1]).powi(2);
                1.0 / r2.max(1e-18)
            };
            mu[0] += n[0] * n[0];
            mu[1] += n[0] * n[1];
            mu[2] += n[1] * n[1];
            m[0] += wt * n[0] * n[0];
            m[1] += wt * n[0] * n[1];
            m[2] += wt * n[1] * n[1];
            let np = n[0] * q.p[0] + n[1] * q.p[1];
            v[0] += wt * n[0] * np;
            v[1] += wt * n[1] * np;
        }
        if iter == 0 {
            let det_u = mu[0] * mu[2] - mu[1] * mu[1];
            let tr = 0.5 * (mu[0] + mu[2]);
            if !(det_u >= geo.min_sin2 * tr * tr) {
                return ray_fit();
            }
        }
        let det = m[0] * m[2] - m[1] * m[1];
        if !(det > 0.0 && det.is_finite()) {
            return ray_fit();
        }
        c = [
            (m[2] * v[0] - m[1] * v[1]) / det,
            (m[0] * v[1] - m[1] * v[0]) / det,
        ];
        if !(c[0].is_finite() && c[1].is_finite()) {
            return ray_fit();
        }
    }
    // covariance / σ² = M⁻¹
    let det = m[0] * m[2] - m[1] * m[1];
    let inv = [m[2] / det, -m[1] / det, m[0] / det];
    let l11 = inv[0].max(0.0).sqrt();
    let l21 = if l11 > 0.0 { inv[1] / l11 } else { 0.0 };
    let l22 = (inv[2] - l21 * l21).max(0.0).sqrt();
    // No Laplace volume factor (√det M⁻¹) for C: with an unbounded uniform prior it
    // favours far-away solutions, and measured on the bench it lowers accuracy; C's
    // prior is uniform in its bearings.
    let mut logl = -ray_ssr(c, poses, meas) * inv2s2;
    if geo.c_laplace {
        // ∫ L(C) p(C) dC ≈ L(Ĉ)·2πσ²·√det(M⁻¹)·p(Ĉ), σ² = 1/(2·inv2s2).
        let det_inv = inv[0] * inv[2] - inv[1] * inv[1];
        logl += (PI / inv2s2).ln() + 0.5 * det_inv.max(1e-300).ln() + geo.lpos(c);
    } else {
        logl += geo.lpos(c);
    }
    CFit {
        c,
        chol: [l11, l21, l22],
        ray: false,
        logl,
    }
}

#[derive(Clone, Copy, Debug)]
struct LogSumExp {
    max: f64,
    sum: f64,
}

impl LogSumExp {
    fn new() -> Self {
        LogSumExp {
            max: f64::NEG_INFINITY,
            sum: 0.0,
        }
    }
    fn add(&mut self, x: f64) {
        if x == f64::NEG_INFINITY || x.is_nan() {
            return;
        }
        if x > self.max {
            self.sum = self.sum * (self.max - x).exp() + 1.0;
            self.max = x;
        } else {
            self.sum += (x - self.max).exp();
        }
    }
    fn value(&self) -> f64 {
        if self.sum > 0.0 {
            self.max + self.sum.ln()
        } else {
            f64::NEG_INFINITY
        }
    }
}

/// One hypothesis: a cell of the first locus' α axis with a branch label.
#[derive(Clone, Copy, Debug)]
struct Hyp {
    u: f64,
    width: f64,
    branch: u64,
    fit: CFit,
    /// Σ of the poses' log area Jacobians (0 when the area prior is off).
    lprior: f64,
}

impl Hyp {
    /// Log posterior density at this cell (likelihood × prior Jacobian).
    fn lpost(&self) -> f64 {
        self.fit.logl + self.lprior
    }
}

/// One chain of (possibly perturbed) measurements and its hypotheses.
#[derive(Clone, Debug)]
struct Draw {
    meas: Vec<Meas>,
    hyps: Vec<Hyp>,
    /// Poses of every hypothesis, `hyps.len() × meas.len()`, row-major.
    poses: Vec<Pose>,
    /// Log weight of the draw itself (heading-tolerance fallback of the fast method).
    lw: f64,
}

impl Draw {
    /// Length of the α interval of the first view.
    fn alpha_len(&self, min_gamma: f64) -> f64 {
        PI - gamma_of(&self.meas[0], min_gamma).abs()
    }

    fn log_mass(&self, h: &Hyp, min_gamma: f64) -> f64 {
        self.lw + h.lpost() + (h.width * self.alpha_len(min_gamma)).ln()
    }
}

/// Log-mass cut of [`TripletEstimator::weighted_estimate`] below the best hypothesis.
const SCENE_CUT: f64 = 25.0;

/// Width of the importance proposal of C relative to its Laplace (Gaussian)
/// approximation ([`FullParams::c_importance`]): heavier than the target's core.
const C_IS_INFLATE: f64 = 1.5;

/// (sin ρ, cos ρ) at the `k` midpoints of [0, π) (the scene prior's quadrature).
fn scene_rotations(k: usize) -> Vec<(f64, f64)> {
    (0..k)
        .map(|j| ((j as f64 + 0.5) / k as f64 * PI).sin_cos())
        .collect()
}

/// Log density (up to a constant) of the scene prior of frame points `pts` (every point
/// but A = (0,0) and B = (0,1)): A, B and `pts` uniform and independent in a box of
/// aspect `wh` at unknown position, orientation and scale (see
/// [`FullParams::scene_box`]). Midpoint rule in the orientation ρ over [0, π) (the
/// integrand is π-periodic); `rot` holds (sin ρ, cos ρ) of the midpoints
/// ([`scene_rotations`]). O(rot.len()·pts.len()).
/// O(k·pts.len()).
fn log_scene_prior(pts: &[[f64; 2]], wh: [f64; 2], rot: &[(f64, f64)]) -> f64 {
    let [w, h] = wh;
    let e = (1 + 2 * pts.len()) as i32;
    let mut tot = 0.0;
    for &(sn, cs) in rot {
        // A = (0,0) and B = (0,1) rotated
        let (mut x0, mut x1) = ((-sn).min(0.0), (-sn).max(0.0));
        let (mut y0, mut y1) = (cs.min(0.0), cs.max(0.0));
        for p in pts {
            let (u, v) = (cs * p[0] - sn * p[1], sn * p[0] + cs * p[1]);
            x0 = x0.min(u);
            x1 = x1.max(u);
            y0 = y0.min(v);
            y1 = y1.max(v);
        }
        let (a, b) = (x1 - x0, y1 - y0);
        let m = (w / a).min(h / b);
        if !(m.is_finite() && m > 0.0) {
            continue;
        }
        // ∫₀ᵐ sᵉ (w − a s)(h − b s) ds
        let ef = e as f64;
        tot += m.powi(e + 1)
            * (w * h / (ef + 1.0) - (w * b + h * a) * m / (ef + 2.0) + a * b * m * m / (ef + 3.0));
    }
    if tot > 0.0 {
        tot.ln()
    } else {
        f64::NEG_INFINITY
    }
}

/// One survivor of the seed-tree sampler: a sampled camera path and its C fit.
#[derive(Clone, Debug)]
struct TreeHyp {
    poses: Vec<Pose>,
    /// Σ of the heading log-likelihoods along the path.
    lw_motion: f64,
    /// Triangulated C and the log-likelihood of the C bearings.
    fit: CFit,
}

impl TreeHyp {
    fn lw(&self) -> f64 {
        self.lw_motion + self.fit.logl
    }
}

/// Re-chain one hypothesis from the first view; writes `meas.len()` poses to `out`.
fn chain(meas: &[Meas], u: f64, branch: u64, min_gamma: f64, out: &mut Vec<Pose>) -> bool {
    out.clear();
    let Some(mut pose) = first_pose(&meas[0], u, min_gamma) else {
        return false;
    };
    out.push(pose);
    let mut buf = [pose; 2];
    for i in 1..meas.len() {
        let n = next_poses(&pose, meas[i - 1].psi, &meas[i], min_gamma, &mut buf);
        let k = ((branch >> (i - 1)) & 1) as usize;
        if k >= n {
            return false;
        }
        pose = buf[k];
        out.push(pose);
    }
    true
}

struct ChainCfg {
    params: ChainParams,
    inv2s2: f64,
}

/// Subdivide the most likely cells and prune (from the third view on).
fn refine_and_prune(d: &mut Draw, cfg: &ChainCfg, geo: &Geo) {
    let n = d.meas.len();
    let p = &cfg.params;
    let mut buf = Vec::with_capacity(n);
    if n >= 3 && p.refine_factor > 1 {
        for _ in 0..p.refine_levels {
            let mut order: Vec<usize> = (0..d.hyps.len()).collect();
            order.sort_by(|&i, &j| {
                d.hyps[j]
                    .lpost()
                    .total_cmp(&d.hyps[i].lpost())
                    .then(i.cmp(&j))
            });
            let chosen: Vec<usize> = order.into_iter().take(p.refine_top).collect();
            if chosen.is_empty() {
                break;
            }
            let mut split = vec![false; d.hyps.len()];
            chosen.iter().for_each(|&i| split[i] = true);
            let mut hyps = Vec::with_capacity(d.hyps.len() + chosen.len() * p.refine_factor);
            let mut poses = Vec::with_capacity(hyps.capacity() * n);
            for (i, h) in d.hyps.iter().enumerate() {
                if !split[i] {
                    hyps.push(*h);
                    poses.extend_from_slice(&d.poses[i * n..(i + 1) * n]);
                    continue;
                }
                let w = h.width / p.refine_factor as f64;
                for j in 0..p.refine_factor {
                    let u = h.u - 0.5 * h.width + (j as f64 + 0.5) * w;
                    if chain(&d.meas, u, h.branch, geo.min_gamma, &mut buf) {
                        let fit = fit_c(&buf, &d.meas, geo, cfg.inv2s2);
                        hyps.push(Hyp {
                            u,
                            width: w,
                            branch: h.branch,
                            fit,
                            lprior: geo.lprior(&buf),
                        });
                        poses.extend_from_slice(&buf);
                    }
                }
            }
            d.hyps = hyps;
            d.poses = poses;
        }
    }
    // prune
    let keep: Vec<usize> = if n >= 3 {
        let best = d
            .hyps
            .iter()
            .map(|h| h.lpost())
            .fold(f64::NEG_INFINITY, f64::max);
        let mut keep: Vec<usize> = (0..d.hyps.len())
            .filter(|&i| {
                let l = d.hyps[i].lpost();
                l.is_finite() && l >= best - p.prune_log_drop
            })
            .collect();
        if keep.len() > p.max_hypotheses {
            let lm: Vec<f64> = keep
                .iter()
                .map(|&i| d.log_mass(&d.hyps[i], geo.min_gamma))
                .collect();
            let mut idx: Vec<usize> = (0..keep.len()).collect();
            idx.sort_by(|&i, &j| lm[j].total_cmp(&lm[i]).then(i.cmp(&j)));
            idx.truncate(p.max_hypotheses);
            idx.sort_unstable();
            keep = idx.into_iter().map(|i| keep[i]).collect();
        }
        keep
    } else {
        // Before the third view the C bearings barely constrain the poses: drop only
        // chains whose rays meet behind a camera, and thin evenly if over the cap.
        let keep: Vec<usize> = (0..d.hyps.len())
            .filter(|&i| {
                let f = &d.hyps[i].fit;
                f.ray || f.logl >= -p.prune_log_drop
            })
            .collect();
        if keep.len() > p.max_hypotheses {
            let step = keep.len() as f64 / p.max_hypotheses as f64;
            (0..p.max_hypotheses)
                .map(|k| keep[((k as f64 + 0.5) * step) as usize])
                .collect()
        } else {
            keep
        }
    };
    if keep.len() != d.hyps.len() {
        let hyps: Vec<Hyp> = keep.iter().map(|&i| d.hyps[i]).collect();
        let mut poses = Vec::with_capacity(hyps.len() * n);
        for &i in &keep {
            poses.extend_from_slice(&d.poses[i * n..(i + 1) * n]);
        }
        d.hyps = hyps;
        d.poses = poses;
    }
}

/// Add one view (measurements `m`, the previous view's heading already in `meas`).
fn extend_draw(d: &mut Draw, m: Meas, cfg: &ChainCfg, geo: &Geo, offset: f64) {
    let n0 = d.meas.len();
    d.meas.push(m);
    let n = n0 + 1;
    let mut hyps = Vec::new();
    let mut poses = Vec::new();
    if n0 == 0 {
        let g = cfg.params.first_samples;
        let w = 1.0 / g as f64;
        for j in 0..g {
            let u = (j as f64 + offset) * w;
            if let Some(p) = first_pose(&m, u, geo.min_gamma) {
                let fit = fit_c(&[p], &d.meas, geo, cfg.inv2s2);
                hyps.push(Hyp {
                    u,
                    width: w,
                    branch: 0,
                    fit,
                    lprior: geo.lprior(&[p]),
                });
                poses.push(p);
            }
        }
    } else {
        let psi = d.meas[n0 - 1].psi;
        let mut buf = [Pose {
            p: [0.0; 2],
            th: 0.0,
            lj: 0.0,
        }; 2];
        let mut row: Vec<Pose> = Vec::with_capacity(n);
        for (i, h) in d.hyps.iter().enumerate() {
            let prev = &d.poses[i * n0..(i + 1) * n0];
            let k = next_poses(&prev[n0 - 1], psi, &m, geo.min_gamma, &mut buf);
            for (r, np) in buf.iter().take(k).enumerate() {
                row.clear();
                row.extend_from_slice(prev);
                row.push(*np);
                let fit = fit_c(&row, &d.meas, geo, cfg.inv2s2);
                hyps.push(Hyp {
                    u: h.u,
                    width: h.width,
                    branch: h.branch | ((r as u64) << (n0 - 1)),
                    fit,
                    lprior: geo.lprior(&row),
                });
                poses.extend_from_slice(&row);
            }
        }
    }
    d.hyps = hyps;
    d.poses = poses;
    refine_and_prune(d, cfg, geo);
}

/// Prior state distribution of C uniform (by area) in the disc of radius `r` baselines
/// around the AB midpoint (0, 0.5): the prior implied by the baseline's per-view
/// sampling. Midpoint rule on a 300×300 grid over the disc's bounding square, computed
/// once per radius. O(9·10⁴).
fn c_disc_prior(r: f64) -> [f64; NUM_STATES] {
    const N: usize = 300;
    let mut w = [0.0; NUM_STATES];
    let h = 2.0 * r / N as f64;
    for i in 0..N {
        let x = -r + (i as f64 + 0.5) * h;
        for j in 0..N {
            let y = -r + (j as f64 + 0.5) * h;
            if x * x + y * y <= r * r {
                w[classify_frame(x, y + 0.5).index()] += 1.0;
            }
        }
    }
    let tot: f64 = w.iter().sum();
    w.iter_mut().for_each(|x| *x /= tot);
    w
}

/// The result of estimating one triplet.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Estimate {
    /// P(state of C in the AB frame).
    pub distribution: Dist,
    /// The most probable state (ties to the lowest number).
    pub map_state: State,
    /// For every view, P(state of that camera position in the AB frame).
    pub camera_states: Vec<Dist>,
    /// Hypotheses (cells × branches, over all draws) behind the estimate; for the
    /// baseline, samples over all views.
    pub hypotheses: usize,
}

impl Estimate {
    /// Normalise state weights of C and of every camera into an estimate; `what` names
    /// the weighted items in the error when all weight is zero. O(20·n).
    fn from_weights(
        w: &[f64; NUM_STATES],
        cams: &[[f64; NUM_STATES]],
        hypotheses: usize,
        what: &str,
    ) -> Result<Estimate, QmapError> {
        let distribution = Dist::from_weights(w)
            .map_err(|_| QmapError::Degenerate(format!("no {what} carries probability mass")))?;
        let camera_states = cams
            .iter()
            .map(|c| Dist::from_weights(c))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|_| QmapError::Degenerate(format!("no camera {what} carries mass")))?;
        Ok(Estimate {
            map_state: distribution.argmax(),
            distribution,
            camera_states,
            hypotheses,
        })
    }
}

/// Incremental single-triplet estimator: add views one at a time; the distribution is
/// available after each. All randomness comes from a `ChaCha8Rng` seeded at construction,
/// so the same views and seed give the same output.
#[derive(Clone, Debug)]
pub struct TripletEstimator {
    method: Method,
    noise: Noise,
    params: EstimatorParams,
    seed: u64,
    views: Vec<View>,
    draws: Vec<Draw>,
    /// Seed-tree sampler: the survivors after the last view.
    tree: Vec<TreeHyp>,
    /// Baseline: per-view (C distribution, camera distribution).
    baseline_views: Vec<(Dist, Dist)>,
    /// Baseline: C's prior state distribution (uniform in the prior disc).
    c_prior: [f64; NUM_STATES],
    estimate: Estimate,
}

impl TripletEstimator {
    /// A new estimator with no views (distribution uniform).
    ///
    /// Errors: negative or non-finite noise, parameters out of range.
    pub fn new(
        method: Method,
        noise: Noise,
        params: EstimatorParams,
        seed: u64,
    ) -> Result<TripletEstimator, QmapError> {
        noise.validate()?;
        params.validate()?;
        Ok(TripletEstimator {
            method,
            noise,
            params,
            seed,
            views: Vec::new(),
            draws: Vec::new(),
            tree: Vec::new(),
            baseline_views: Vec::new(),
            c_prior: if method == Method::Baseline {
                c_disc_prior(params.geometry.c_prior_radius)
            } else {
                [1.0 / NUM_STATES as f64; NUM_STATES]
            },
            estimate: Estimate {
                distribution: Dist::uniform(),
                map_state: Dist::uniform().argmax(),
                camera_states: Vec::new(),
                hypotheses: 0,
            },
        })
    }

    /// The method in use.
    pub fn method(&self) -> Method {
        self.method
    }

    /// Views added so far.
    pub fn views(&self) -> &[View] {
        &self.views
    }

    /// Supply (or replace) the heading of the last view, once the move is known.
    pub fn set_last_heading(&mut self, heading: f64) -> Result<(), QmapError> {
        let n = self.views.len();
        if n == 0 {
            return Err(QmapError::InvalidView {
                index: 0,
                reason: "no view to attach a heading to".into(),
            });
        }
        if !heading.is_finite() {
            return Err(QmapError::NonFinite {
                what: format!("view {} heading", n - 1),
            });
        }
        self.views[n - 1].heading = Some(heading);
        Ok(())
    }

    fn sig_az(&self) -> f64 {
        self.noise
            .azimuth
            .max(self.params.geometry.min_sigma_deg.to_radians())
    }

    fn sig_hd(&self) -> f64 {
        self.noise
            .heading
            .max(self.params.geometry.min_sigma_deg.to_radians())
    }

    fn geo(&self) -> Geo {
        let g = &self.params.geometry;
        let (pos_r, c_laplace) = match self.method {
            Method::Full => (
                self.params.full.position_prior_radius,
                self.params.full.c_laplace,
            ),
            _ => (0.0, false),
        };
        Geo {
            pos_r,
            c_laplace,
            min_gamma: g.min_gamma,
            min_sin2: g.min_ray_angle_deg.to_radians().sin().powi(2),
            c_prior_radius: g.c_prior_radius,
            ray_samples: g.ray_samples,
            area_prior: g.area_prior,
        }
    }

    /// Add one view and update the estimate.
    ///
    /// The previous view must carry its heading (given in it or via
    /// [`TripletEstimator::set_last_heading`]). Errors (the estimator is then unchanged):
    /// a non-finite azimuth or heading, a missing previous heading, more than
    /// [`MAX_VIEWS`] views, or views no camera path can explain
    /// ([`QmapError::Degenerate`]).
    pub fn add_view(&mut self, v: View) -> Result<&Estimate, QmapError> {
        let idx = self.views.len();
        for (name, x) in [("a", v.a), ("b", v.b), ("c", v.c)] {
            if !x.is_finite() {
                return Err(QmapError::NonFinite {
                    what: format!("view {idx} azimuth {name}"),
                });
            }
        }
        if let Some(h) = v.heading
            && !h.is_finite()
        {
            return Err(QmapError::NonFinite {
                what: format!("view {idx} heading"),
            });
        }
        if idx >= MAX_VIEWS {
            return Err(QmapError::InvalidView {
                index: idx,
                reason: format!("at most {MAX_VIEWS} views per estimator"),
            });
        }
        let prev_heading = if idx > 0 {
            match self.views[idx - 1].heading {
                Some(h) => Some(h),
                None => {
                    return Err(QmapError::InvalidView {
                        index: idx,
                        reason: format!("view {} has no heading to chain this view", idx - 1),
                    });
                }
            }
        } else {
            None
        };
        // One generator per view, derived from (seed, view index): reproducible, and the
        // estimator is left unchanged when the view is rejected.
        let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(self.seed, idx as u64));
        let estimate = match self.method {
            Method::Baseline => {
                let one = self.baseline_view(&v, &mut rng);
                let mut bv = self.baseline_views.clone();
                bv.push(one);
                let est = self.baseline_estimate(&bv)?;
                self.baseline_views = bv;
                est
            }
            Method::Full if self.params.full.sampler == FullSampler::SeedTree => {
                let tree = self.extend_tree(&v, prev_heading, &mut rng)?;
                let est = self.tree_estimate(&tree, &v)?;
                self.tree = tree;
                est
            }
            Method::Full | Method::Fast => {
                let draws = self.extend_chains(&v, prev_heading, &mut rng)?;
                let fp = &self.params.full;
                // From the third view on (C triangulated); before, C lies on a ray and
                // the chain's own weights are used.
                let est = if self.method == Method::Full
                    && idx >= 2
                    && (fp.scene_box.is_some() || fp.c_importance)
                {
                    self.weighted_estimate(&draws, idx + 1, fp.scene_box, &mut rng)?
                } else {
                    self.chain_estimate(&draws, idx + 1, &mut rng)?
                };
                self.draws = draws;
                est
            }
        };
        self.views.push(v);
        self.estimate = estimate;
        Ok(&self.estimate)
    }

    /// Seed-tree sampler: add one view to the survivors (see [`FullSampler::SeedTree`]).
    /// O(survivors · samples_per_view · n) for the n-th view.
    fn extend_tree(
        &self,
        v: &View,
        prev_heading: Option<f64>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<TreeHyp>, QmapError> {
        let tp = self.params.full.tree;
        let mut geo = self.geo();
        geo.pos_r = 0.0;
        geo.c_laplace = false;
        let (sa, sh) = (self.sig_az(), self.sig_hd());
        let inv2s2 = 0.5 / (sa * sa);
        let gate_c = tp.gate_sigmas * sa;
        let gate_h = tp.gate_sigmas * sh;
        // New camera poses on this view's locus: A/B azimuths perturbed, α uniform.
        let mut fresh = Vec::with_capacity(tp.samples_per_view);
        for _ in 0..tp.samples_per_view {
            let m = Meas {
                a: v.a + sa * rng.sample::<f64, _>(StandardNormal),
                b: v.b + sa * rng.sample::<f64, _>(StandardNormal),
                c: v.c,
                psi: f64::NAN,
            };
            let u: f64 = rng.random();
            if let Some(p) = first_pose(&m, u, geo.min_gamma) {
                fresh.push(p);
            }
        }
        let n = self.views.len() + 1;
        let meas = self.tree_meas(v);
        let mut out: Vec<TreeHyp> = Vec::new();
        let consistent = |poses: &[Pose], fit: &CFit| {
            fit.ray
                || poses.iter().zip(&meas).all(|(q, m)| {
                    let e = (fit.c[1] - q.p[1]).atan2(fit.c[0] - q.p[0]) - (q.th + m.c);
                    wrap_angle(e).abs() <= gate_c
                })
        };
        if n == 1 {
            for p in fresh {
                let fit = fit_c(&[p], &meas, &geo, inv2s2);
                out.push(TreeHyp {
                    poses: vec![p],
                    lw_motion: 0.0,
                    fit,
                });
            }
        } else {
            let psi = prev_heading.unwrap_or(f64::NAN);
            let mut row: Vec<Pose> = Vec::with_capacity(n);
            for h in &self.tree {
                let last = h.poses[n - 2];
                for p in &fresh {
                    let dir = (p.p[1] - last.p[1]).atan2(p.p[0] - last.p[0]);
                    let e = wrap_angle(dir - last.th - psi);
                    if !(e.abs() <= gate_h) {
                        continue;
                    }
                    row.clear();
                    row.extend_from_slice(&h.poses);
                    row.push(*p);
                    let fit = fit_c(&row, &meas, &geo, inv2s2);
                    if !consistent(&row, &fit) {
                        continue;
                    }
                    out.push(TreeHyp {
                        poses: row.clone(),
                        lw_motion: h.lw_motion - 0.5 * e * e / (sh * sh),
                        fit,
                    });
                }
            }
        }
        if out.is_empty() {
            return Err(QmapError::Degenerate(format!(
                "seed tree: no sampled camera path passes the consistency tests of views 0..={}",
                n - 1
            )));
        }
        if out.len() > tp.max_survivors {
            out.sort_by(|x, y| y.lw().total_cmp(&x.lw()));
            out.truncate(tp.max_survivors);
        }
        Ok(out)
    }

    /// The seed tree's measurements of the views so far and `v`: azimuths only (its
    /// headings enter through the motion gate, not the C fit).
    fn tree_meas(&self, v: &View) -> Vec<Meas> {
        self.views
            .iter()
            .chain(std::iter::once(v))
            .map(|w| Meas {
                a: w.a,
                b: w.b,
                c: w.c,
                psi: f64::NAN,
            })
            .collect()
    }

    /// Seed-tree sampler: survivors' weights summed per state of their triangulated C
    /// (spread along the first ray when C is only known to lie on it). O(survivors · n).
    fn tree_estimate(&self, tree: &[TreeHyp], v: &View) -> Result<Estimate, QmapError> {
        let n = self.views.len() + 1;
        let mut geo = self.geo();
        geo.pos_r = 0.0;
        let sa = self.sig_az();
        let inv2s2 = 0.5 / (sa * sa);
        let meas = self.tree_meas(v);
        let best = tree
            .iter()
            .map(TreeHyp::lw)
            .fold(f64::NEG_INFINITY, f64::max);
        let mut w = [0.0; NUM_STATES];
        let mut cams = vec![[0.0; NUM_STATES]; n];
        for h in tree {
            let wt = (h.lw() - best).exp();
            if !(wt > 0.0) {
                continue;
            }
            for (k, q) in h.poses.iter().enumerate() {
                cams[k][classify_frame(q.p[0], q.p[1]).index()] += wt;
            }
            if h.fit.ray {
                let mut pts: Vec<([f64; 2], f64)> = Vec::with_capacity(geo.ray_samples);
                ray_points(&h.poses, &meas, &geo, inv2s2, |c, lw| pts.push((c, lw)));
                let mut lse = LogSumExp::new();
                pts.iter().for_each(|p| lse.add(p.1));
                let tot = lse.value();
                for (c, lw) in pts {
                    w[classify_frame(c[0], c[1]).index()] += wt * (lw - tot).exp();
                }
            } else {
                w[classify_frame(h.fit.c[0], h.fit.c[1]).index()] += wt;
            }
        }
        Estimate::from_weights(&w, &cams, tree.len(), "survivor")
    }

    fn extend_chains(
        &self,
        v: &View,
        prev_heading: Option<f64>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<Draw>, QmapError> {
        let geo = self.geo();
        let (sa, sh) = (self.sig_az(), self.sig_hd());
        let (cfg, ndraws, perturb) = match self.method {
            Method::Full => (
                ChainCfg {
                    params: self.params.full.chain,
                    inv2s2: 0.5 / (sa * sa),
                },
                self.params.full.draws,
                true,
            ),
            _ => {
                let s = self.params.fast.sigma_scale * sa.hypot(sh);
                (
                    ChainCfg {
                        params: self.params.fast.chain,
                        inv2s2: 0.5 / (s * s),
                    },
                    1,
                    false,
                )
            }
        };
        let mut draws = if self.draws.is_empty() {
            vec![
                Draw {
                    meas: Vec::new(),
                    hyps: Vec::new(),
                    poses: Vec::new(),
                    lw: 0.0,
                };
                ndraws
            ]
        } else {
            self.draws.clone()
        };
        let mut total = 0;
        for d in draws.iter_mut() {
            let mut nz = || -> f64 {
                if perturb {
                    rng.sample::<f64, _>(StandardNormal)
                } else {
                    0.0
                }
            };
            if let Some(h) = prev_heading {
                let n0 = d.meas.len();
                d.meas[n0 - 1].psi = h + sh * nz();
            }
            let m = Meas {
                a: v.a + sa * nz(),
                b: v.b + sa * nz(),
                c: v.c,
                psi: f64::NAN,
            };
            let offset = if perturb { rng.random::<f64>() } else { 0.5 };
            if d.meas.is_empty() || !d.hyps.is_empty() {
                extend_draw(d, m, &cfg, &geo, offset);
            } else {
                d.meas.push(m);
            }
            total += d.hyps.len();
        }
        if total < cfg.params.rebuild_below {
            // (Almost) every hypothesis died (a chain that exists only in a window of α narrower
            // than the grid): replay all views on a grid `REBUILD_FACTOR` times finer.
            let mut fine = cfg.params;
            fine.first_samples = fine.first_samples.saturating_mul(REBUILD_FACTOR);
            fine.max_hypotheses = fine.max_hypotheses.saturating_mul(REBUILD_FACTOR);
            let fine_cfg = ChainCfg {
                params: fine,
                inv2s2: cfg.inv2s2,
            };
            total = 0;
            for d in draws.iter_mut() {
                let meas = std::mem::take(&mut d.meas);
                *d = Draw {
                    meas: Vec::new(),
                    hyps: Vec::new(),
                    poses: Vec::new(),
                    lw: d.lw,
                };
                for m in meas {
                    let offset = if perturb { rng.random::<f64>() } else { 0.5 };
                    if d.meas.is_empty() || !d.hyps.is_empty() {
                        extend_draw(d, m, &fine_cfg, &geo, offset);
                    } else {
                        d.meas.push(m);
                    }
                }
                total += d.hyps.len();
            }
        }
        if total == 0
            && !perturb
            && let Some(h) = prev_heading
        {
            // Heading tolerance test of the fast method: the ray at the measured heading
            // meets no locus; retry the last move at ψ ± k·σψ (k = 1, 2, 3), each retry
            // weighted by its Gaussian prior exp(−k²/2).
            let m = Meas {
                a: v.a,
                b: v.b,
                c: v.c,
                psi: f64::NAN,
            };
            let mut retry = Vec::new();
            for k in [-1.0, 1.0, -2.0, 2.0, -3.0, 3.0] {
                for base in &self.draws {
                    let mut d = base.clone();
                    let n0 = d.meas.len();
                    d.meas[n0 - 1].psi = h + k * sh;
                    d.lw += -0.5 * k * k;
                    if !d.hyps.is_empty() {
                        extend_draw(&mut d, m, &cfg, &geo, 0.5);
                    }
                    total += d.hyps.len();
                    if !d.hyps.is_empty() {
                        retry.push(d);
                    }
                }
            }
            if total > 0 {
                draws = retry;
            }
        }
        if total == 0 {
            return Err(QmapError::Degenerate(format!(
                "no camera path is consistent with views 0..={}",
                self.views.len()
            )));
        }
        Ok(draws)
    }

    /// The full method's estimate with [`FullParams::scene_box`] and/or
    /// [`FullParams::c_importance`]: every hypothesis' C samples are weighted by the prior
    /// in use (the scene prior of C and the cameras in place of the heavy-tailed position
    /// prior, or the heavy-tailed prior of C) and, with `c_importance`, by the exact
    /// C-bearing likelihood over the proposal density, so the C integral
    /// ∫ L(C)·p(C | poses) dC is an importance-sampling estimate rather than the peak
    /// likelihood (or its Laplace approximation) at the least-squares C.
    /// O(H·c_samples·(n + scene_angles·n)) for H hypotheses.
    fn weighted_estimate(
        &self,
        draws: &[Draw],
        n: usize,
        scene: Option<[f64; 2]>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Estimate, QmapError> {
        let geo = self.geo();
        let sa = self.sig_az();
        let inv2s2 = 0.5 / (sa * sa);
        let cs = self.params.full.c_samples.max(1);
        let is = self.params.full.c_importance;
        let rot = scene_rotations(self.params.full.scene_angles);
        let gmin = geo.min_gamma;
        let gmax = draws
            .iter()
            .flat_map(|d| d.hyps.iter().map(move |h| d.log_mass(h, gmin)))
            .fold(f64::NEG_INFINITY, f64::max);
        // (log weight, state of C, draw, hypothesis)
        let mut items: Vec<(f64, usize, usize, usize)> = Vec::new();
        let mut pts: Vec<[f64; 2]> = Vec::with_capacity(n + 1);
        let ln_disc = (PI * geo.c_prior_radius * geo.c_prior_radius).ln();
        let ln_ridge = ((2.0 * PI).sqrt() * sa).ln();
        for (di, d) in draws.iter().enumerate() {
            for (i, h) in d.hyps.iter().enumerate() {
                let lm = d.log_mass(h, gmin);
                // Hypotheses this far below the best cannot gain it back from the prior
                // ratio of any plausible configuration.
                if !(lm > gmax - SCENE_CUT) {
                    continue;
                }
                let poses = &d.poses[i * n..(i + 1) * n];
                let cam_lpos: f64 = poses.iter().map(|q| geo.lpos(q.p)).sum();
                // log prior of C (and, for the scene prior, of the whole configuration
                // in place of the cameras' heavy-tailed prior)
                let mut lprior_c = |c: [f64; 2]| match scene {
                    Some(wh) => {
                        pts.clear();
                        pts.extend(poses.iter().map(|q| q.p));
                        pts.push(c);
                        log_scene_prior(&pts, wh, &rot) - cam_lpos
                    }
                    None => geo.lpos(c),
                };
                let mut push = |lw: f64, c: [f64; 2]| {
                    if lw.is_finite() {
                        items.push((lw, classify_frame(c[0], c[1]).index(), di, i));
                    }
                };
                if h.fit.ray {
                    let mut cp: Vec<([f64; 2], f64)> = Vec::with_capacity(geo.ray_samples);
                    let lchord = ray_points(poses, &d.meas, &geo, inv2s2, |c, lw| cp.push((c, lw)));
                    if is {
                        // ∫ L p dC = √(2π)σ·∫ t·L_other(t)·p(C(t)) dt over the chord,
                        // points area-uniform on it
                        let b =
                            lm - h.fit.logl + ln_ridge + lchord + ln_disc - (cp.len() as f64).ln();
                        for (c, lw) in cp {
                            let lp = lprior_c(c);
                            push(b + lw + lp, c);
                        }
                    } else {
                        let mut lse = LogSumExp::new();
                        cp.iter().for_each(|p| lse.add(p.1));
                        let tot = lse.value();
                        // the chain's C prior here is uniform in the prior disc: divide it out
                        for (c, lw) in cp {
                            let lp = lprior_c(c);
                            push(lm + lw - tot + ln_disc + lp, c);
                        }
                    }
                } else {
                    let [l11, l21, l22] = h.fit.chol;
                    let kappa = if is { C_IS_INFLATE } else { 1.0 };
                    // proposal N(Ĉ, (κσ)²·M⁻¹): log density normaliser
                    let ln_q0 = -(2.0 * PI * (kappa * sa).powi(2) * l11 * l22).ln();
                    let b = if is {
                        lm - h.fit.logl - (cs as f64).ln()
                    } else {
                        lm - geo.lpos(h.fit.c) - (cs as f64).ln()
                    };
                    for _ in 0..cs {
                        let z1: f64 = rng.sample(StandardNormal);
                        let z2: f64 = rng.sample(StandardNormal);
                        let c = [
                            h.fit.c[0] + kappa * sa * l11 * z1,
                            h.fit.c[1] + kappa * sa * (l21 * z1 + l22 * z2),
                        ];
                        let lp = lprior_c(c);
                        if is {
                            let ll = -ray_ssr(c, poses, &d.meas) * inv2s2;
                            let lq = ln_q0 - 0.5 * (z1 * z1 + z2 * z2);
                            push(b + ll + lp - lq, c);
                        } else {
                            push(b + lp, c);
                        }
                    }
                }
            }
        }
        let best = items.iter().map(|x| x.0).fold(f64::NEG_INFINITY, f64::max);
        let mut w = [0.0; NUM_STATES];
        let mut cams = vec![[0.0; NUM_STATES]; n];
        let mut count = 0;
        for &(lw, s, di, i) in &items {
            let wt = (lw - best).exp();
            if !(wt > 0.0) {
                continue;
            }
            count += 1;
            w[s] += wt;
            for (kk, q) in draws[di].poses[i * n..(i + 1) * n].iter().enumerate() {
                cams[kk][classify_frame(q.p[0], q.p[1]).index()] += wt;
            }
        }
        Estimate::from_weights(&w, &cams, count, "hypothesis")
    }

    fn chain_estimate(
        &self,
        draws: &[Draw],
        n: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Estimate, QmapError> {
        let geo = self.geo();
        let sa = self.sig_az();
        let (inv2s2, c_samples) = match self.method {
            Method::Full => (0.5 / (sa * sa), self.params.full.c_samples),
            _ => {
                let s = self.params.fast.sigma_scale * sa.hypot(self.sig_hd());
                (0.5 / (s * s), 0)
            }
        };
        let gmin = geo.min_gamma;
        let gmax = draws
            .iter()
            .flat_map(|d| d.hyps.iter().map(move |h| d.log_mass(h, gmin)))
            .fold(f64::NEG_INFINITY, f64::max);
        let mut w = [0.0; NUM_STATES];
        let mut cams = vec![[0.0; NUM_STATES]; n];
        let mut count = 0;
        for d in draws {
            for (i, h) in d.hyps.iter().enumerate() {
                let wt = (d.log_mass(h, gmin) - gmax).exp();
                if !(wt > 0.0) {
                    continue;
                }
                count += 1;
                let poses = &d.poses[i * n..(i + 1) * n];
                for (k, q) in poses.iter().enumerate() {
                    cams[k][classify_frame(q.p[0], q.p[1]).index()] += wt;
                }
                if h.fit.ray {
                    let mut pts: Vec<([f64; 2], f64)> = Vec::with_capacity(geo.ray_samples);
                    ray_points(poses, &d.meas, &geo, inv2s2, |c, lw| pts.push((c, lw)));
                    let mut lse = LogSumExp::new();
                    pts.iter().for_each(|p| lse.add(p.1));
                    let tot = lse.value();
                    for (c, lw) in pts {
                        w[classify_frame(c[0], c[1]).index()] += wt * (lw - tot).exp();
                    }
                } else if c_samples == 0 {
                    w[classify_frame(h.fit.c[0], h.fit.c[1]).index()] += wt;
                } else {
                    let [l11, l21, l22] = h.fit.chol;
                    let per = wt / c_samples as f64;
                    for _ in 0..c_samples {
                        let z1: f64 = rng.sample(StandardNormal);
                        let z2: f64 = rng.sample(StandardNormal);
                        let x = h.fit.c[0] + sa * l11 * z1;
                        let y = h.fit.c[1] + sa * (l21 * z1 + l22 * z2);
                        w[classify_frame(x, y).index()] += per;
                    }
                }
            }
        }
        Estimate::from_weights(&w, &cams, count, "hypothesis")
    }

    /// One view alone (baseline): (C distribution, camera distribution).
    fn baseline_view(&self, v: &View, rng: &mut ChaCha8Rng) -> (Dist, Dist) {
        let geo = self.geo();
        let sa = self.sig_az();
        let mut w = [0.0; NUM_STATES];
        let mut cw = [0.0; NUM_STATES];
        for _ in 0..self.params.baseline.samples {
            let m = Meas {
                a: v.a + sa * rng.sample::<f64, _>(StandardNormal),
                b: v.b + sa * rng.sample::<f64, _>(StandardNormal),
                c: v.c + sa * rng.sample::<f64, _>(StandardNormal),
                psi: f64::NAN,
            };
            let u: f64 = rng.random();
            let Some(p) = first_pose(&m, u, geo.min_gamma) else {
                continue;
            };
            let dir = p.th + m.c;
            let d = [dir.cos(), dir.sin()];
            // C uniform in the prior disc: density ∝ t along the chord; the pose is
            // weighted by the chord's prior mass.
            let Some((t0, t1)) = prior_chord(p.p, d, geo.c_prior_radius) else {
                continue;
            };
            let mass = t1 * t1 - t0 * t0;
            let t = (t0 * t0 + rng.random::<f64>() * mass).sqrt();
            let c = [p.p[0] + t * d[0], p.p[1] + t * d[1]];
            if c[0].is_finite() && c[1].is_finite() && mass.is_finite() {
                w[classify_frame(c[0], c[1]).index()] += mass;
                cw[classify_frame(p.p[0], p.p[1]).index()] += mass;
            }
        }
        let floor = self.params.baseline.floor;
        let u = Dist::uniform();
        let d = Dist::from_weights(&w)
            .unwrap_or_else(|_| u.clone())
            .mix(&u, floor);
        let cd = Dist::from_weights(&cw).unwrap_or_else(|_| u.clone());
        (d, cd)
    }

    fn baseline_estimate(&self, bv: &[(Dist, Dist)]) -> Result<Estimate, QmapError> {
        // Every per-view posterior P(s | zᵢ) already contains C's prior π(s) (uniform in the
        // prior disc). Independent views fuse as P(s | z₁..zₙ) ∝ π(s)·Πᵢ P(s | zᵢ)/π(s):
        // the product of per-view likelihoods times the prior once.
        let prior = self.c_prior;
        let mut w = prior;
        for (v, _) in bv {
            for (k, x) in w.iter_mut().enumerate() {
                *x = if prior[k] > 0.0 {
                    *x * v.probs()[k] / prior[k]
                } else {
                    0.0
                };
            }
            let tot: f64 = w.iter().sum();
            if !(tot > 0.0 && tot.is_finite()) {
                return Err(QmapError::Degenerate(
                    "baseline: the product of the per-view likelihoods is zero".into(),
                ));
            }
            w.iter_mut().for_each(|x| *x /= tot);
        }
        let d = Dist::from_weights(&w)?;
        Ok(Estimate {
            map_state: d.argmax(),
            distribution: d,
            camera_states: bv.iter().map(|(_, c)| c.clone()).collect(),
            hypotheses: bv.len() * self.params.baseline.samples,
        })
    }

    /// The current estimate (uniform before the first view).
    pub fn estimate(&self) -> &Estimate {
        &self.estimate
    }

    /// The current distribution of C's state.
    pub fn distribution(&self) -> &Dist {
        &self.estimate.distribution
    }

    /// P(state of camera `view` in the AB frame). Errors: no such view.
    pub fn camera_state(&self, view: usize) -> Result<&Dist, QmapError> {
        self.estimate
            .camera_states
            .get(view)
            .ok_or_else(|| QmapError::InvalidView {
                index: view,
                reason: format!("only {} views added", self.views.len()),
            })
    }
}

/// Estimate from a complete list of views (convenience over [`TripletEstimator`]).
pub fn estimate(
    views: &[View],
    method: Method,
    noise: Noise,
    params: &EstimatorParams,
    seed: u64,
) -> Result<Estimate, QmapError> {
    let mut est = TripletEstimator::new(method, noise, *params, seed)?;
    for v in views {
        est.add_view(*v)?;
    }
    Ok(est.estimate().clone())
}

/// Simulate the views of a triplet: world positions of A, B, C and camera poses
/// `[x, y, θ]` (θ = forward axis, world angle). Azimuths get N(0, σφ) noise, headings
/// N(0, σψ); the last view has no heading. Angles are wrapped to (−π, π]. O(poses).
///
/// Errors: non-finite input, coincident A and B, or a camera (within 1e-12 of the
/// baseline) on a landmark or on the next camera.
pub fn simulate_views<R: Rng + ?Sized>(
    a: [f64; 2],
    b: [f64; 2],
    c: [f64; 2],
    poses: &[[f64; 3]],
    noise: Noise,
    rng: &mut R,
) -> Result<Vec<View>, QmapError> {
    noise.validate()?;
    let frame = Frame::new(a, b)?;
    if !c[0].is_finite() || !c[1].is_finite() {
        return Err(QmapError::NonFinite {
            what: "landmark C".into(),
        });
    }
    let tol = 1e-12 * frame.baseline();
    let bearing = |from: [f64; 2], to: [f64; 2], th: f64, what: &str, i: usize| {
        let (dx, dy) = (to[0] - from[0], to[1] - from[1]);
        if !(dx.hypot(dy) > tol) {
            return Err(QmapError::Degenerate(format!(
                "camera {i} coincides with {what}"
            )));
        }
        Ok(dy.atan2(dx) - th)
    };
    let mut out = Vec::with_capacity(poses.len());
    for (i, p) in poses.iter().enumerate() {
        if p.iter().any(|v| !v.is_finite()) {
            return Err(QmapError::NonFinite {
                what: format!("camera pose {i}"),
            });
        }
        let q = [p[0], p[1]];
        let mut nz = |s: f64| s * rng.sample::<f64, _>(StandardNormal);
        let va = wrap_angle(bearing(q, a, p[2], "landmark A", i)? + nz(noise.azimuth));
        let vb = wrap_angle(bearing(q, b, p[2], "landmark B", i)? + nz(noise.azimuth));
        let vc = wrap_angle(bearing(q, c, p[2], "landmark C", i)? + nz(noise.azimuth));
        let heading = match poses.get(i + 1) {
            Some(nx) => Some(wrap_angle(
                bearing(q, [nx[0], nx[1]], p[2], "the next camera", i)? + nz(noise.heading),
            )),
            None => None,
        };
        out.push(View {
            a: va,
            b: vb,
            c: vc,
            heading,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edc::classify;

    fn scenario(seed: u64) -> ([f64; 2], [f64; 2], [f64; 2], Vec<[f64; 3]>) {
        let mut r = ChaCha8Rng::seed_from_u64(seed);
        let mut pt = || [r.random_range(-3.0..3.0), r.random_range(-3.0..4.0)];
        let (a, b, c) = (pt(), pt(), pt());
        let poses = (0..3)
            .map(|_| {
                let p = pt();
                [p[0], p[1], 0.3]
            })
            .collect();
        (a, b, c, poses)
    }

    #[test]
    fn baseline_fuses_views_as_independent_evidence() {
        let est = TripletEstimator::new(
            Method::Baseline,
            Noise::from_deg(2.0, 5.0),
            EstimatorParams::default(),
            0,
        )
        .unwrap();
        let prior = est.c_prior;
        assert!((prior.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(prior.iter().all(|&p| p > 0.0), "{prior:?}");
        let w1: Vec<f64> = (0..NUM_STATES).map(|k| 1.0 + k as f64).collect();
        let w2: Vec<f64> = (0..NUM_STATES).map(|k| 1.0 + (k % 3) as f64).collect();
        let d1 = Dist::from_weights(&w1).unwrap();
        let d2 = Dist::from_weights(&w2).unwrap();
        let cam = Dist::uniform();
        // one view: its posterior unchanged
        let one = est.baseline_estimate(&[(d1.clone(), cam.clone())]).unwrap();
        for k in 0..NUM_STATES {
            assert!((one.distribution.probs()[k] - d1.probs()[k]).abs() < 1e-12);
        }
        // two views: P1·P2/π, normalised (the prior counted once)
        let two = est
            .baseline_estimate(&[(d1.clone(), cam.clone()), (d2.clone(), cam.clone())])
            .unwrap();
        let want: Vec<f64> = (0..NUM_STATES)
            .map(|k| d1.probs()[k] * d2.probs()[k] / prior[k])
            .collect();
        let want = Dist::from_weights(&want).unwrap();
        for k in 0..NUM_STATES {
            assert!((two.distribution.probs()[k] - want.probs()[k]).abs() < 1e-12);
        }
        // a view equal to the prior carries no information
        let pd = Dist::from_weights(&prior).unwrap();
        let same = est
            .baseline_estimate(&[(d1.clone(), cam.clone()), (pd, cam)])
            .unwrap();
        for k in 0..NUM_STATES {
            assert!((same.distribution.probs()[k] - d1.probs()[k]).abs() < 1e-9);
        }
    }

    #[test]
    fn scene_prior_symmetries_and_decay() {
        let rot = scene_rotations(16);
        let pts = [[0.7, 1.9], [-1.2, 0.3], [0.4, -0.8], [-0.3, 2.2]];
        let lp = log_scene_prior(&pts, [6.0, 7.0], &rot);
        assert!(lp.is_finite());
        // mirror x → −x and the swap of A and B (x, y) → (−x, 1 − y) leave it unchanged
        let mirror: Vec<[f64; 2]> = pts.iter().map(|p| [-p[0], p[1]]).collect();
        let swap: Vec<[f64; 2]> = pts.iter().map(|p| [-p[0], 1.0 - p[1]]).collect();
        for q in [&mirror, &swap] {
            let l = log_scene_prior(q, [6.0, 7.0], &rot);
            assert!((l - lp).abs() < 1e-9, "{l} vs {lp}");
        }
        // scale invariance of the box: [6, 7] and [12, 14] differ by a constant only
        let far = [pts[0], pts[1], pts[2], [9.0, -7.0]];
        let d1 = log_scene_prior(&far, [6.0, 7.0], &rot) - lp;
        let d2 =
            log_scene_prior(&far, [12.0, 14.0], &rot) - log_scene_prior(&pts, [12.0, 14.0], &rot);
        assert!((d1 - d2).abs() < 1e-9, "{d1} vs {d2}");
        // a point far from the others is much less likely (decay ~ distance^-(2n+1))
        assert!(d1 < -5.0, "{d1}");
        let mid = [pts[0], pts[1], pts[2], [3.0, -2.0]];
        let dm = log_scene_prior(&mid, [6.0, 7.0], &rot) - lp;
        assert!(dm < 0.0 && dm > d1, "{dm} {d1}");
    }

    #[test]
    fn seed_tree_is_valid_reproducible_and_informative() {
        let cfg = BenchConfig::default();
        let noise = Noise::from_deg(2.0, 5.0);
        let mut params = EstimatorParams::default();
        params.full.sampler = FullSampler::SeedTree;
        params.full.tree.samples_per_view = 100;
        let mut p_truth = 0.0;
        let n = 16;
        for t in 0..n {
            let (a, b, c, poses) = bench_scenario(&cfg, t);
            let mut rng = ChaCha8Rng::seed_from_u64(t as u64);
            let views = simulate_views(a, b, c, &poses, noise, &mut rng).unwrap();
            let mut est = TripletEstimator::new(Method::Full, noise, params, 3).unwrap();
            let mut ok = true;
            for v in &views {
                let r = est.add_view(*v).cloned();
                match r {
                    Ok(e) => {
                        let s: f64 = e.distribution.probs().iter().sum();
                        assert!((s - 1.0).abs() < 1e-9);
                        assert_eq!(e.camera_states.len(), est.views().len());
                    }
                    Err(QmapError::Degenerate(_)) => {
                        ok = false;
                        break;
                    }
                    Err(e) => panic!("{e}"),
                }
            }
            if !ok {
                continue;
            }
            let again = estimate(&views, Method::Full, noise, &params, 3).unwrap();
            assert_eq!(&again.distribution, est.distribution());
            p_truth += est.distribution().p(classify(a, b, c).unwrap());
        }
        let mean = p_truth / n as f64;
        // uniform would give 0.05; the chain sampler gives about 0.6 on these scenarios
        assert!(mean > 0.4, "mean P(truth) {mean}");
    }

    #[test]
    fn locus_pose_reproduces_bearings() {
        let m = Meas {
            a: 0.4,
            b: 1.1,
            c: 0.0,
            psi: f64::NAN,
        };
        for u in [0.1, 0.5, 0.9] {
            let p = first_pose(&m, u, 1e-6).unwrap();
            let ba = wrap_angle((-p.p[1]).atan2(-p.p[0]) - p.th);
            let bb = wrap_angle((1.0 - p.p[1]).atan2(-p.p[0]) - p.th);
            assert!(
                (ba - 0.4).abs() < 1e-9 && (bb - 1.1).abs() < 1e-9,
                "{ba} {bb}"
            );
        }
    }

    #[test]
    fn chain_recovers_true_poses() {
        let (a, b, c, poses) = scenario(7);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let views = simulate_views(a, b, c, &poses, Noise::from_deg(0.0, 0.0), &mut rng).unwrap();
        let f = Frame::new(a, b).unwrap();
        let truth: Vec<[f64; 2]> = poses.iter().map(|p| f.to_frame([p[0], p[1]])).collect();
        // the true first pose lies on the locus of the first view
        let m0 = Meas {
            a: views[0].a,
            b: views[0].b,
            c: views[0].c,
            psi: views[0].heading.unwrap(),
        };
        let best = (0..20000)
            .filter_map(|k| first_pose(&m0, (k as f64 + 0.5) / 20000.0, 1e-6))
            .map(|p| (p.p[0] - truth[0][0]).hypot(p.p[1] - truth[0][1]))
            .fold(f64::INFINITY, f64::min);
        assert!(best < 1e-2, "true pose off the locus by {best}");
        let e = estimate(
            &views,
            Method::Fast,
            Noise::from_deg(0.0, 0.0),
            &EstimatorParams::default(),
            1,
        )
        .unwrap();
        assert_eq!(e.map_state, classify(a, b, c).unwrap());
    }
}

/// Configuration of the single-triplet experiment ([`run_bench`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BenchConfig {
    /// Number of random triplets.
    pub trials: usize,
    /// Camera poses (views) per triplet.
    pub views: usize,
    /// Azimuth noise σφ, degrees.
    pub noise_deg: f64,
    /// Heading noise σψ, degrees.
    pub heading_noise_deg: f64,
    /// Master seed; trial t uses `mix_seed(seed, t)`.
    pub seed: u64,
    /// Sampling region `[xmin, xmax, ymin, ymax]` of landmarks and cameras (metres).
    pub region: [f64; 4],
    /// Methods to run.
    pub methods: Vec<Method>,
    /// Estimator parameters.
    pub params: EstimatorParams,
}

impl Default for BenchConfig {
    fn default() -> Self {
        BenchConfig {
            trials: 300,
            views: 3,
            noise_deg: 2.0,
            heading_noise_deg: 5.0,
            seed: 0,
            region: [-3.0, 3.0, -3.0, 4.0],
            methods: Method::ALL.to_vec(),
            params: EstimatorParams::default(),
        }
    }
}

/// Quartiles `[p25, p50, p75]` (linear interpolation between order statistics).
pub fn quartiles(values: &[f64]) -> [f64; 3] {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return [f64::NAN; 3];
    }
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let h = p * (v.len() - 1) as f64;
        let lo = h.floor() as usize;
        let hi = h.ceil() as usize;
        v[lo] + (h - lo as f64) * (v[hi] - v[lo])
    };
    [q(0.25), q(0.5), q(0.75)]
}

/// Summary of one method over all trials.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MethodSummary {
    /// DMSE quartiles.
    pub dmse: [f64; 3],
    /// gmd quartiles.
    pub gmd: [f64; 3],
    /// Entropy quartiles.
    pub entropy: [f64; 3],
    /// GT rating quartiles.
    pub gt_rating: [f64; 3],
    /// GT likelihood quartiles.
    pub gt_likelihood: [f64; 3],
    /// Fraction of trials whose most probable state is the true one.
    pub map_accuracy: f64,
    /// Fraction of trials whose most probable state of the last camera is its true state.
    pub camera_accuracy: f64,
    /// Median wall time of one triplet estimate (all views), milliseconds.
    pub ms_per_triplet: f64,
    /// Trials where the estimator returned an error (scored as the uniform distribution).
    pub failures: usize,
    /// Mean Brier score Σᵢ(P(sᵢ) − [sᵢ = truth])² = mean DMSE² (a proper score: lowest in
    /// expectation for the true posterior).
    pub brier: f64,
    /// Mean ln P(truth), each floored at ln 10⁻⁶ (the log score, also proper).
    pub log_score: f64,
    /// Mean probability of the most probable state (compare with `map_accuracy`).
    pub mean_confidence: f64,
    /// Reliability table over every (trial, state) pair whose probability p ≥ 0.05, in
    /// the bins [0.05, 0.2), [0.2, 0.4), [0.4, 0.6), [0.6, 0.8), [0.8, 0.95), [0.95, 1]:
    /// `[mean p, frequency of p's state being the truth, pairs]`. Calibrated: mean p ≈
    /// frequency.
    pub reliability: Vec<[f64; 3]>,
}

/// Bin edges of [`MethodSummary::reliability`].
const RELIABILITY_EDGES: [f64; 7] = [0.05, 0.2, 0.4, 0.6, 0.8, 0.95, 1.0 + 1e-12];

fn reliability(rows: &[&TrialScore]) -> Vec<[f64; 3]> {
    let nb = RELIABILITY_EDGES.len() - 1;
    let mut acc = vec![[0.0; 3]; nb];
    for r in rows {
        for (k, &p) in r.probs.iter().enumerate() {
            if let Some(b) =
                (0..nb).find(|&b| p >= RELIABILITY_EDGES[b] && p < RELIABILITY_EDGES[b + 1])
            {
                acc[b][0] += p;
                acc[b][1] += if k == r.truth { 1.0 } else { 0.0 };
                acc[b][2] += 1.0;
            }
        }
    }
    acc.iter()
        .map(|a| {
            if a[2] > 0.0 {
                [a[0] / a[2], a[1] / a[2], a[2]]
            } else {
                [f64::NAN, f64::NAN, 0.0]
            }
        })
        .collect()
}

/// Scores of one trial and method.
#[derive(Clone, Copy, Debug)]
struct TrialScore {
    s: crate::metrics::Scores,
    map_ok: bool,
    cam_ok: bool,
    ms: f64,
    failed: bool,
    probs: [f64; NUM_STATES],
    truth: usize,
}

/// One random trial of [`run_bench`]: world positions of A, B, C and camera poses.
pub fn bench_scenario(
    cfg: &BenchConfig,
    trial: usize,
) -> ([f64; 2], [f64; 2], [f64; 2], Vec<[f64; 3]>) {
    let mut r = ChaCha8Rng::seed_from_u64(mix_seed(cfg.seed, trial as u64));
    let [x0, x1, y0, y1] = cfg.region;
    let mut pt = || {
        [
            x0 + (x1 - x0) * r.random::<f64>(),
            y0 + (y1 - y0) * r.random::<f64>(),
        ]
    };
    let (a, b, c) = (pt(), pt(), pt());
    let mut poses = Vec::with_capacity(cfg.views);
    for _ in 0..cfg.views {
        let p = pt();
        poses.push([p[0], p[1], 0.0]);
    }
    let mut r2 = ChaCha8Rng::seed_from_u64(mix_seed(cfg.seed ^ 0x5EED, trial as u64));
    for p in poses.iter_mut() {
        p[2] = -PI + 2.0 * PI * r2.random::<f64>();
    }
    (a, b, c, poses)
}

/// Run the single-triplet experiment: `trials` random triplets (landmarks and cameras
/// uniform in `region`, random headings, every pose sees A, B, C), in parallel with
/// rayon but deterministically (per-trial seeds). Returns one summary per method in the
/// order of `cfg.methods`. O(trials · cost of the estimators).
pub fn run_bench(cfg: &BenchConfig) -> Result<Vec<(Method, MethodSummary)>, QmapError> {
    use rayon::prelude::*;
    cfg.params.validate()?;
    if cfg.views == 0 || cfg.views > MAX_VIEWS {
        return Err(QmapError::InvalidParam {
            name: "views".into(),
            reason: format!("must be in 1..={MAX_VIEWS}"),
        });
    }
    let noise = Noise::from_deg(cfg.noise_deg, cfg.heading_noise_deg);
    noise.validate()?;
    let per_trial: Vec<Vec<TrialScore>> = (0..cfg.trials)
        .into_par_iter()
        .map(|t| {
            let (a, b, c, poses) = bench_scenario(cfg, t);
            let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(cfg.seed ^ 0xB1E5, t as u64));
            let views = simulate_views(a, b, c, &poses, noise, &mut rng)?;
            let truth = crate::edc::classify(a, b, c)?;
            let frame = Frame::new(a, b)?;
            let last = poses[poses.len() - 1];
            let q = frame.to_frame([last[0], last[1]]);
            let cam_truth = classify_frame(q[0], q[1]);
            let mut out = Vec::with_capacity(cfg.methods.len());
            for (mi, &m) in cfg.methods.iter().enumerate() {
                let seed = mix_seed(mix_seed(cfg.seed, t as u64), 1000 + mi as u64);
                let t0 = std::time::Instant::now();
                let res = estimate(&views, m, noise, &cfg.params, seed);
                let ms = t0.elapsed().as_secs_f64() * 1e3;
                let (d, cam, failed) = match res {
                    Ok(e) => {
                        let cam = e.camera_states.last().map(|c| c.argmax());
                        (e.distribution, cam, false)
                    }
                    Err(_) => (Dist::uniform(), None, true),
                };
                out.push(TrialScore {
                    s: crate::metrics::scores(&d, truth),
                    map_ok: !failed && d.argmax() == truth,
                    cam_ok: cam == Some(cam_truth),
                    ms,
                    failed,
                    probs: *d.probs(),
                    truth: truth.index(),
                });
            }
            Ok(out)
        })
        .collect::<Result<Vec<_>, QmapError>>()?;
    let n = cfg.trials.max(1) as f64;
    Ok(cfg
        .methods
        .iter()
        .enumerate()
        .map(|(mi, &m)| {
            let col: Vec<&TrialScore> = per_trial.iter().map(|v| &v[mi]).collect();
            let f = |g: &dyn Fn(&TrialScore) -> f64| {
                quartiles(&col.iter().map(|s| g(s)).collect::<Vec<_>>())
            };
            let summary = MethodSummary {
                dmse: f(&|s| s.s.dmse),
                gmd: f(&|s| s.s.gmd),
                entropy: f(&|s| s.s.entropy),
                gt_rating: f(&|s| s.s.gt_rating),
                gt_likelihood: f(&|s| s.s.gt_likelihood),
                map_accuracy: col.iter().filter(|s| s.map_ok).count() as f64 / n,
                camera_accuracy: col.iter().filter(|s| s.cam_ok).count() as f64 / n,
                ms_per_triplet: f(&|s| s.ms)[1],
                failures: col.iter().filter(|s| s.failed).count(),
                brier: col.iter().map(|s| s.s.dmse * s.s.dmse).sum::<f64>() / n,
                log_score: col
                    .iter()
                    .map(|s| s.s.gt_likelihood.max(1e-6).ln())
                    .sum::<f64>()
                    / n,
                mean_confidence: col
                    .iter()
                    .map(|s| s.probs.iter().copied().fold(0.0, f64::max))
                    .sum::<f64>()
                    / n,
                reliability: reliability(&col),
            };
            (m, summary)
        })
        .collect())
}
