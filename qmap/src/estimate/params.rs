//! Parameters of the single-triplet estimators, with their defaults and validation.

use crate::error::QmapError;
use serde::{Deserialize, Serialize};

/// Parameters of the α-quadrature chain shared by the full and fast methods.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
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

/// Parameters of [`Method::Full`](super::Method::Full).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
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

/// Sampler of [`Method::Full`](super::Method::Full).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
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
#[serde(default, deny_unknown_fields)]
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

/// Parameters of [`Method::Fast`](super::Method::Fast).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FastParams {
    /// Residual tolerance width of the chain = `sigma_scale`·√(σφ² + σψ²) (floored by
    /// `min_sigma_deg`).
    pub sigma_scale: f64,
    /// The α-quadrature chain.
    pub chain: ChainParams,
    /// Soft chain steps: a motion ray that misses the next locus continues to the locus
    /// point nearest its direction, penalised by the Gaussian likelihood of the heading
    /// residual (σψ), instead of ending the hypothesis. Off: exact intersections only.
    pub soft_chain: bool,
    /// From the third view on, weight every chain cell by the Laplace approximation of the
    /// joint model across the chain (every measurement's noise propagated; the scene
    /// prior) and spread its C by that Gaussian, instead of the tolerance weights and
    /// point masses of the seed's fast method (off).
    pub laplace: bool,
    /// Ridge added to the whitened information of every cell (keeps it invertible on
    /// degenerate geometry).
    pub laplace_ridge: f64,
    /// Gauss–Newton steps from each chain point toward the mode of its slice before the
    /// Laplace approximation is taken (at most; they stop once converged). 0: the Laplace
    /// approximation is linearised at the chain point of the measured values, which can
    /// lie far from the slice's mode (ill-conditioned loci, large heading noise).
    pub laplace_iterations: usize,
    /// Draws of C per cell.
    pub c_samples: usize,
    /// Scene prior of the cells' masses (see [`FullParams::scene_box`]); `None`: a flat
    /// prior on positions.
    pub scene_box: Option<[f64; 2]>,
    /// The α quadrature refined on the Laplace masses themselves: after the cells are
    /// weighted, the `mass_refine_top` heaviest are split into `mass_refine_factor`
    /// sub-cells (re-chained at their centres and weighted again), `mass_refine_levels`
    /// times. The chain's own refinement follows the C bearings only; a posterior the
    /// other measurements sharpen (move lengths, [`super::MoveLength`]) can be narrower
    /// than its cells, and one cell's midpoint then decides too much. 0: off.
    pub mass_refine_top: usize,
    /// Sub-cells per refined cell (≥ 2 when refining).
    pub mass_refine_factor: usize,
    /// Refinement rounds.
    pub mass_refine_levels: usize,
    /// Temper the Laplace weights by the fit: when the best cell's χ² (whitened
    /// residuals of all m measurements, k unknowns) exceeds its m − k degrees of freedom,
    /// every noise width is inflated by √τ, τ = χ²/(m − k) (the Birge ratio), so that
    /// views the noise model cannot explain widen the posterior instead of sharpening a
    /// wrong mode. Off: the noise widths as given.
    pub temper: bool,
}

impl Default for FastParams {
    fn default() -> Self {
        FastParams {
            sigma_scale: 2.0,
            chain: ChainParams {
                first_samples: 64,
                refine_top: 3,
                refine_factor: 6,
                refine_levels: 1,
                prune_log_drop: 16.0,
                max_hypotheses: 512,
                rebuild_below: 4,
            },
            soft_chain: true,
            laplace: true,
            laplace_ridge: 0.01,
            laplace_iterations: 10,
            c_samples: 4,
            scene_box: Some([1.0, 1.0]),
            mass_refine_top: 0,
            mass_refine_factor: 8,
            mass_refine_levels: 2,
            temper: true,
        }
    }
}

impl FastParams {
    /// The seed's fast method: exact intersections with tolerance weights and a point
    /// mass on each hypothesis' triangulated C (the defaults before the Laplace weights;
    /// overconfident, see the module docs).
    pub fn seed() -> FastParams {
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
            soft_chain: false,
            laplace: false,
            ..FastParams::default()
        }
    }
}

/// Parameters of [`Method::Baseline`](super::Method::Baseline).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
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
#[serde(default, deny_unknown_fields)]
pub struct EstimatorParams {
    /// [`Method::Full`](super::Method::Full).
    pub full: FullParams,
    /// [`Method::Fast`](super::Method::Fast).
    pub fast: FastParams,
    /// [`Method::Baseline`](super::Method::Baseline).
    pub baseline: BaselineParams,
    /// Shared geometry settings.
    pub geometry: GeometryParams,
}

/// Geometry settings shared by all methods.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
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
                field: name.into(),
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
        let f = &self.fast;
        if !(f.sigma_scale > 0.0 && f.sigma_scale.is_finite()) {
            return bad("fast.sigma_scale", "must be a finite number > 0");
        }
        if !(f.laplace_ridge >= 0.0 && f.laplace_ridge.is_finite()) {
            return bad("fast.laplace_ridge", "must be a finite number >= 0");
        }
        if f.laplace_iterations > 1000 {
            return bad("fast.laplace_iterations", "must be <= 1000");
        }
        if f.c_samples == 0 || f.c_samples > 100_000 {
            return bad("fast.c_samples", "must be in 1..=100000");
        }
        if f.mass_refine_top > 4096 || f.mass_refine_levels > 8 {
            return bad(
                "fast.mass_refine_top",
                "mass_refine_top must be <= 4096 and mass_refine_levels <= 8",
            );
        }
        if f.mass_refine_top > 0 && !(2..=64).contains(&f.mass_refine_factor) {
            return bad("fast.mass_refine_factor", "must be in 2..=64 when refining");
        }
        if let Some([w, h]) = f.scene_box
            && !(w > 0.0 && h > 0.0 && w.is_finite() && h.is_finite())
        {
            return bad("fast.scene_box", "both sides must be finite numbers > 0");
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
