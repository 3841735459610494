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
//! * **Rebuild.** If fewer than `rebuild_below` hypotheses survive a view, all views are
//!   replayed on an 8× finer grid; if the fast method still finds no chain, the last
//!   heading is retried at ψ ± k·σψ, k = 1, 2, 3, each weighted exp(−k²/2).
//!
//! # Fallbacks: every valid input gets a distribution
//!
//! Valid input is finite azimuths, at least one view, a heading on every view that has a
//! successor; errors are for malformed input only. Views the method cannot explain as
//! given — A and B a fraction of a degree apart, noise that pushes the chain off the
//! loci, contradictory headings — are answered by a ladder, and the [`Estimate`] says
//! which step it took ([`Estimate::fallback`], [`Estimate::views_used`],
//! [`Estimate::widened`]):
//! 1. replay the run of views with every noise width and the C prior's radius widened
//!    4×, 16×, 64× (a broader, honest distribution: "the views fit only if the noise is
//!    larger than stated");
//! 2. else explain only a later run of views — all but the first of the run, the last
//!    three, the last two, the new view alone —, each as given and at every widening;
//!    the earlier views are left out, their camera states uniform, and later views extend
//!    the new run;
//! 3. else the prior (uniform; for the baseline its disc prior), and a fresh run from the
//!    next view on.
//!
//! `qexplore bench triplet` counts the refusals (`failures`) and fallbacks of each
//! method.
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
//!   Checked against an independent reference posterior ([`crate::gold`]: pushforward
//!   importance sampling over all 11 unknowns of the 3-view problem, every exact root of
//!   the noiseless system weighted by prior / |det J|; `qmap/tests/gold.rs`, and the
//!   `gold` row of `qexplore bench triplet`, which reports each method's total-variation
//!   distance to it). The result is calibrated (see [`crate::triplet_bench::MethodSummary::reliability`]).
//! * [`Method::Fast`] — one chain of the measured values, no noise samples; the chain's
//!   tolerance is the inflated width `sigma_scale·√(σφ² + σψ²)`, and a motion ray that
//!   misses the next locus continues to the locus point nearest its direction, penalised
//!   by the heading's Gaussian likelihood (`soft_chain`). The seed's version
//!   ([`FastParams::seed`]) stops there, with exact intersections only, and counts each
//!   hypothesis as a point mass on its triangulated C: it takes the
//!   measured azimuths and headings as exact and is overconfident (its ECE and Brier
//!   score in `qexplore bench triplet` are far above the default's). From the third view
//!   on (`laplace`, the
//!   default) every chain cell is instead weighted by the Laplace approximation of the
//!   joint model across the chain and spreads C by that Gaussian. With x*(α) the cell's
//!   point of the chain curve in the space of all unknowns (every pose and C), t = dx*/dα
//!   its tangent, J the Jacobian of all whitened residuals r (azimuths and headings),
//!   H = JᵀJ and g = Jᵀr: the Gauss–Newton step on the slice tᵀη = 0 is
//!   η̂ = H⁻¹t·(tᵀH⁻¹g)/(tᵀH⁻¹t) − H⁻¹g, the slice's χ² is |r|² + gᵀη̂, its information
//!   det H⊥ = det H·(tᵀH⁻¹t)/|t|², and the cell's mass is
//!   p(x* + η̂)·e^(−χ²/2)·|t|·det(H⊥)^(−½)·Δα (p the scene prior), with C Gaussian on the
//!   slice (covariance: the C block of H⁻¹ − H⁻¹ttᵀH⁻¹/(tᵀH⁻¹t)). Because x*(α) holds
//!   the measured values, it can lie far from its slice's mode; the Gauss–Newton step is
//!   iterated (damped) to that mode first (`laplace_iterations`) and the approximation
//!   taken there. The α quadrature keeps what a single Gaussian cannot (folds, long
//!   valleys where the prior decides, near-solutions that noise turns into solutions), at
//!   a small constant factor over the seed version's cost.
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
//! Complexity per added view: Full O(draws·(H + refine)·n·(1 + c_samples·scene_angles)),
//! Fast O((H + refine)·n) plus, from the third view on, O(H·(n + k³)) for the Laplace
//! weights (k = 3n + 2), with H ≤ `max_hypotheses` hypotheses and n views; Baseline
//! O(samples). A fallback replays the run: at most 19 replays of at most n views.

// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::dist::Dist;
use crate::edc::{Frame, NUM_STATES, State};
use crate::error::QmapError;
use rand::rngs::ChaCha8Rng;
use rand::{Rng, RngExt, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

mod baseline;
mod chain;
mod laplace;
mod locus;
mod params;
mod tree;

pub use params::{
    BaselineParams, ChainParams, EstimatorParams, FastParams, FullParams, FullSampler,
    GeometryParams, SeedTreeParams,
};

use chain::Draw;
use locus::{Geo, c_disc_prior};
use tree::TreeHyp;

/// Maximum number of views one estimator accepts (branch labels are 64-bit).
pub const MAX_VIEWS: usize = 64;

/// The fields of view `idx` on their own: finite azimuths and heading, a move length and
/// its relative error finite and positive. O(1).
fn check_view(v: &View, idx: usize) -> Result<(), QmapError> {
    for (name, x) in [("a", v.a), ("b", v.b), ("c", v.c)] {
        if !x.is_finite() {
            return Err(QmapError::NonFinite {
                field: format!("view {idx} azimuth {name}"),
            });
        }
    }
    if let Some(h) = v.heading
        && !h.is_finite()
    {
        return Err(QmapError::NonFinite {
            field: format!("view {idx} heading"),
        });
    }
    // a field that must be finite and positive: `name` as the errors name it
    let positive = |name: &str, x: f64| {
        if !x.is_finite() {
            return Err(QmapError::NonFinite {
                field: format!("view {idx} {name}"),
            });
        }
        if !(x > 0.0) {
            return Err(QmapError::InvalidView {
                index: idx,
                reason: format!("{name} must be positive, got {x}"),
            });
        }
        Ok(())
    };
    if let Some(sd) = v.heading_sd {
        positive("heading_sd", sd)?;
    }
    if let Some(ml) = v.move_length {
        positive("move_length length", ml.length)?;
        positive("move_length rel_sd", ml.rel_sd)?;
    }
    Ok(())
}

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
    /// Length of the move to the next pose, where the robot measures it (odometry):
    /// only the ratios between the moves of one estimator are used, so any unit will do
    /// if it is the same for every view. Only [`Method::Fast`]'s Laplace weights use it,
    /// and only when every move of the views has one (see [`MoveLength`]).
    #[serde(default)]
    pub move_length: Option<MoveLength>,
    /// Standard deviation of `heading` for this move alone (radians, > 0), where the
    /// robot knows it (the odometry's uncertainty over the move). Only
    /// [`Method::Fast`]'s Laplace weights use it, in place of the heading noise of
    /// [`Noise`] (which still sets the chain's tolerance), and only when every move of
    /// the views has one.
    #[serde(default)]
    pub heading_sd: Option<f64>,
}

/// A measured move length and its relative noise.
///
/// The fast method's joint model then holds one more unknown, the scale s from the AB
/// frame to the unit of the lengths, and one more whitened residual per move:
/// (ln|Pᵢ₊₁ − Pᵢ| + ln s − ln ℓᵢ)/σᵢ with σᵢ = `rel_sd`. With a flat prior on ln s
/// this is the same as scoring the ratios of successive moves; it needs two moves
/// (three views) to say anything.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MoveLength {
    /// Length ℓ of the move (> 0).
    pub length: f64,
    /// Standard deviation of ln ℓ, i.e. the relative error of the length (> 0).
    pub rel_sd: f64,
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

    pub(crate) fn validate(&self) -> Result<(), QmapError> {
        for (name, v) in [
            ("azimuth noise", self.azimuth),
            ("heading noise", self.heading),
        ] {
            if !v.is_finite() {
                return Err(QmapError::NonFinite { field: name.into() });
            }
            if v < 0.0 {
                return Err(QmapError::InvalidParam {
                    field: name.into(),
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
#[non_exhaustive]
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
                field: "method".into(),
                reason: format!("`{s}` is not one of full, fast, baseline"),
            }),
        }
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
    /// Indices of the views the distribution rests on (all views added, unless a
    /// fallback had to leave some out).
    pub views_used: Vec<usize>,
    /// Whether the tolerances had to be widened to explain the views.
    pub widened: bool,
    /// The fallback taken, if the method could not explain the views as given.
    pub fallback: Option<Fallback>,
    /// How well the joint model explains the views ([`Method::Fast`]'s Laplace weights
    /// from the third view on; `None` otherwise).
    pub fit: Option<Fit>,
}

/// The fit of [`Method::Fast`]'s joint model to the views: the smallest whitened χ² over
/// the α quadrature's cells (the best explanation of all m measurements by the k
/// unknowns), its m − k degrees of freedom, and the tempering factor τ applied (see
/// [`FastParams::temper`]; 1: none).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    /// Smallest χ² over the cells, before tempering.
    pub chi2: f64,
    /// Degrees of freedom m − k.
    pub dof: usize,
    /// The factor τ every noise variance was multiplied by.
    pub temper: f64,
}

/// How an estimate departs from its method's plain answer (see the module docs,
/// "Fallbacks"): the most severe step taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fallback {
    /// Every view is used, with widened tolerances.
    Widened,
    /// Some views could not be explained together; the estimate rests on
    /// [`Estimate::views_used`].
    FewerViews,
    /// No view could be used: the prior distribution of C's state.
    Prior,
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
            views_used: (0..cams.len()).collect(),
            widened: false,
            fallback: None,
            distribution,
            camera_states,
            hypotheses,
            fit: None,
        })
    }
}

/// One method's estimator over a run of consecutive views, without fallbacks: a view it
/// cannot explain is an error and leaves it unchanged. [`TripletEstimator`] wraps it.
#[derive(Clone, Debug)]
struct Core {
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
    /// Factor on every noise width and on the C prior's radius (1: as given; larger after
    /// a widening fallback).
    widen: f64,
    estimate: Estimate,
}

impl Core {
    /// A new core with no views; parameters already validated.
    fn new(method: Method, noise: Noise, params: EstimatorParams, seed: u64, widen: f64) -> Core {
        Core {
            widen,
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
                views_used: Vec::new(),
                widened: false,
                fallback: None,
                fit: None,
            },
        }
    }

    fn sig_az(&self) -> f64 {
        self.widen
            * self
                .noise
                .azimuth
                .max(self.params.geometry.min_sigma_deg.to_radians())
    }

    fn sig_hd(&self) -> f64 {
        self.widen
            * self
                .noise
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
        let soft = if self.method == Method::Fast && self.params.fast.soft_chain {
            0.5 / self.sig_hd().powi(2)
        } else {
            0.0
        };
        // the fast method's cells are refined by their Laplace step: one reweighting
        let c_fit_iterations = if self.method == Method::Fast && self.params.fast.laplace {
            2
        } else {
            3
        };
        Geo {
            pos_r,
            c_laplace,
            soft,
            c_fit_iterations,
            min_gamma: g.min_gamma,
            min_sin2: g.min_ray_angle_deg.to_radians().sin().powi(2),
            c_prior_radius: g.c_prior_radius * self.widen,
            ray_samples: g.ray_samples,
            area_prior: g.area_prior,
        }
    }

    /// Add one view (already validated; the previous view carries its heading) and update
    /// the estimate. Errors (the core is then unchanged): views no camera path can
    /// explain ([`QmapError::Degenerate`]).
    fn add_view(&mut self, v: View) -> Result<&Estimate, QmapError> {
        let idx = self.views.len();
        check_view(&v, idx)?;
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
                } else if self.method == Method::Fast && idx >= 2 && self.params.fast.laplace {
                    match self.laplace_estimate(&draws, idx + 1, &mut rng) {
                        Ok(e) => e,
                        Err(_) => self.chain_estimate(&draws, idx + 1, &mut rng)?,
                    }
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
}

/// Widening factors tried, in order, when the views cannot be explained as given.
const WIDEN: [f64; 3] = [4.0, 16.0, 64.0];

/// Incremental single-triplet estimator: add views one at a time; the distribution is
/// available after each. All randomness comes from a `ChaCha8Rng` seeded at construction,
/// so the same views and seed give the same output.
///
/// Every valid view gets an answer (see the module docs, "Fallbacks"): when the method
/// cannot explain the views as given, the tolerances are widened, then later runs of
/// views are tried alone, and as a last resort the prior is returned; the estimate says
/// which ([`Estimate::fallback`], [`Estimate::views_used`], [`Estimate::widened`]).
#[derive(Clone, Debug)]
pub struct TripletEstimator {
    method: Method,
    noise: Noise,
    params: EstimatorParams,
    seed: u64,
    views: Vec<View>,
    /// The method's estimator over views `start..`.
    core: Core,
    /// First view of the run the core explains (`views.len()` after the prior fallback).
    start: usize,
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
        let core = Core::new(method, noise, params, seed, 1.0);
        Ok(TripletEstimator {
            method,
            noise,
            params,
            seed,
            views: Vec::new(),
            estimate: core.estimate.clone(),
            core,
            start: 0,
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
                field: format!("view {} heading", n - 1),
            });
        }
        self.views[n - 1].heading = Some(heading);
        if let Some(last) = self.core.views.last_mut()
            && self.start < n
        {
            last.heading = Some(heading);
        }
        Ok(())
    }

    /// Add one view and update the estimate.
    ///
    /// The previous view must carry its heading (given in it or via
    /// [`TripletEstimator::set_last_heading`]). Errors (the estimator is then unchanged)
    /// are for malformed input only: a non-finite azimuth or heading, a missing previous
    /// heading, more than [`MAX_VIEWS`] views. Views the method cannot explain get a
    /// broader answer instead (see the module docs, "Fallbacks").
    pub fn add_view(&mut self, v: View) -> Result<&Estimate, QmapError> {
        let idx = self.views.len();
        check_view(&v, idx)?;
        if idx >= MAX_VIEWS {
            return Err(QmapError::InvalidView {
                index: idx,
                reason: format!("at most {MAX_VIEWS} views per estimator"),
            });
        }
        if idx > 0 && self.views[idx - 1].heading.is_none() {
            return Err(QmapError::InvalidView {
                index: idx,
                reason: format!("view {} has no heading to chain this view", idx - 1),
            });
        }
        if self.core.add_view(v).is_err() {
            self.fall_back(v, idx);
        }
        self.views.push(v);
        self.estimate = self.wrap();
        Ok(&self.estimate)
    }

    /// The fallback ladder for view `idx` (`v`), which the core could not explain:
    /// widen the tolerances of the whole run; else explain only a later run of views
    /// (all but the first of the run, the last three, the last two, `v` alone), each at
    /// every widening; else the prior. O(attempts · views).
    fn fall_back(&mut self, v: View, idx: usize) {
        let replay = |start: usize, level: usize, widen: f64| -> Option<Core> {
            let seed = mix_seed(self.seed, 0xFA11_0000 + (start as u64) * 8 + level as u64);
            let mut c = Core::new(self.method, self.noise, self.params, seed, widen);
            for w in &self.views[start..idx] {
                c.add_view(*w).ok()?;
            }
            c.add_view(v).ok()?;
            Some(c)
        };
        let cur = self.core.widen;
        for (level, &w) in WIDEN.iter().enumerate() {
            if w > cur
                && let Some(c) = replay(self.start, level + 1, w)
            {
                self.core = c;
                return;
            }
        }
        let mut starts = vec![
            self.start + 1,
            idx.saturating_sub(2),
            idx.saturating_sub(1),
            idx,
        ];
        starts.retain(|&s| s > self.start && s <= idx);
        starts.dedup();
        for s in starts {
            for (level, w) in std::iter::once(1.0).chain(WIDEN).enumerate() {
                if let Some(c) = replay(s, level, w) {
                    self.core = c;
                    self.start = s;
                    return;
                }
            }
        }
        // nothing explains even this view alone: the prior, and a fresh run from the
        // next view on
        self.core = Core::new(
            self.method,
            self.noise,
            self.params,
            mix_seed(self.seed, 0xFA11_FFFF + idx as u64),
            1.0,
        );
        self.start = idx + 1;
    }

    /// The public estimate of all `views` from the core's (which covers `start..`):
    /// unused views get uniform camera states. O(20·n).
    fn wrap(&self) -> Estimate {
        let n = self.views.len();
        let mut e = if self.start >= n {
            let d = Dist::from_weights(&self.core.c_prior).unwrap_or_else(|_| Dist::uniform());
            Estimate {
                map_state: d.argmax(),
                distribution: d,
                camera_states: Vec::new(),
                hypotheses: 0,
                views_used: Vec::new(),
                widened: false,
                fallback: None,
                fit: None,
            }
        } else {
            self.core.estimate.clone()
        };
        let mut cams = vec![Dist::uniform(); self.start.min(n)];
        cams.append(&mut e.camera_states);
        e.camera_states = cams;
        e.views_used = (self.start.min(n)..n).collect();
        e.widened = self.start < n && self.core.widen > 1.0;
        e.fallback = if self.start >= n {
            Some(Fallback::Prior)
        } else if self.start > 0 {
            Some(Fallback::FewerViews)
        } else if e.widened {
            Some(Fallback::Widened)
        } else {
            None
        };
        e
    }

    /// The current estimate (uniform before the first view).
    pub fn estimate(&self) -> &Estimate {
        &self.estimate
    }

    /// The current distribution of C's state.
    pub fn distribution(&self) -> &Dist {
        &self.estimate.distribution
    }

    /// P(state of camera `view` in the AB frame) (uniform for a view the estimate does
    /// not use). Errors: no such view.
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
///
/// Errors: invalid noise or parameters, or malformed views (non-finite values, a missing
/// heading on a view that has a successor, more than [`MAX_VIEWS`] views); views the
/// method cannot explain get a fallback answer (see the module docs).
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
            field: "landmark C".into(),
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
                field: format!("camera pose {i}"),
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
            move_length: None,
            heading_sd: None,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::locus::*;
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
        let prior = est.core.c_prior;
        assert!((prior.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(prior.iter().all(|&p| p > 0.0), "{prior:?}");
        let w1: Vec<f64> = (0..NUM_STATES).map(|k| 1.0 + k as f64).collect();
        let w2: Vec<f64> = (0..NUM_STATES).map(|k| 1.0 + (k % 3) as f64).collect();
        let d1 = Dist::from_weights(&w1).unwrap();
        let d2 = Dist::from_weights(&w2).unwrap();
        let cam = Dist::uniform();
        // one view: its posterior unchanged
        let one = est
            .core
            .baseline_estimate(&[(d1.clone(), cam.clone())])
            .unwrap();
        for k in 0..NUM_STATES {
            assert!((one.distribution.probs()[k] - d1.probs()[k]).abs() < 1e-12);
        }
        // two views: P1·P2/π, normalised (the prior counted once)
        let two = est
            .core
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
            .core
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
