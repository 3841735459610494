//! The metric unary factor: kept triplets never seen together classified from samples of
//! the filter's joint Gaussian of their three landmarks ([`MetricBelief`],
//! [`classify_gaussian`]), and its fusion with the composed marginal.

use std::collections::BTreeSet;

use rayon::prelude::*;

use super::params::{Prediction, QualMapParams};
use super::{QualMap, Source};
use crate::dist::Dist;
use crate::error::QmapError;
use crate::graph::TripletId;

/// The metric belief as the qualitative map reads it: the filter's Gaussian over the
/// positions of three landmarks, and how consistent the filter has been.
pub trait MetricBelief {
    /// Mean `[xa, ya, xb, yb, xc, yc]` and covariance (row-major 6×6) of the positions of
    /// landmarks `ids`, `None` when any of them is not in the filter.
    fn landmarks_gaussian(&self, ids: [u32; 3]) -> Option<([f64; 6], [[f64; 6]; 6])>;
    /// The filter's own consistency: the mean normalised innovation squared per degree of
    /// freedom of its recent updates (1 for a consistent filter, above 1 when its
    /// covariance is too small for the innovations it sees). Default 1.
    fn consistency(&self) -> f64 {
        1.0
    }
    /// The mean position of one landmark, `None` when it is not in the filter (used to
    /// estimate the scene's spread, [`super::QualMapParams::table_scale_from_spread`]). Default
    /// `None`.
    fn landmark_position(&self, id: u32) -> Option<[f64; 2]> {
        let _ = id;
        None
    }
}

/// The mean and covariance of three landmarks' positions.
type Gaussian6 = ([f64; 6], [[f64; 6]; 6]);

/// One metric classification to run: triplet, mean, covariance, σ, seed.
type MetricJob = (TripletId, [f64; 6], [[f64; 6]; 6], [f64; 6], u64);

/// One metric classification run: triplet, mean, σ, result.
type MetricDone = (TripletId, [f64; 6], [f64; 6], Option<Dist>);

/// The metric classifications one prediction step will run ([`QualMap::metric_plan`]):
/// the kept unobserved triplets to answer, the stale ones to classify again, and the
/// covariance factor they are drawn with.
#[derive(Debug, Default)]
pub(super) struct MetricPlan {
    targets: Vec<TripletId>,
    jobs: Vec<MetricJob>,
    inflation: f64,
}

/// Run a plan's classifications ([`classify_gaussian`] of each stale triplet's Gaussian,
/// its covariance scaled by the plan's factor), in parallel and collected in job order.
/// A pure function of the plan, so it may run beside the composition pass.
/// `O(jobs · metric_samples)`.
pub(super) fn run_metric_jobs(plan: &MetricPlan, p: &QualMapParams) -> Vec<MetricDone> {
    let inflation = plan.inflation;
    plan.jobs
        .par_iter()
        .map(|(t, mean, cov, sd, seed)| {
            let scaled: [[f64; 6]; 6] =
                std::array::from_fn(|r| std::array::from_fn(|c| cov[r][c] * inflation));
            let d = classify_gaussian(mean, &scaled, p.metric_samples, p.metric_pseudocount, *seed);
            (*t, *mean, *sd, d)
        })
        .collect()
}

/// The seed of triplet `t`'s metric classification in a map seeded with `seed`.
fn metric_seed(seed: u64, t: TripletId) -> u64 {
    seed.wrapping_mul(0xD1B5_4A32_D192_ED03)
        ^ ((t[0] as u64) << 42 | (t[1] as u64) << 21 | t[2] as u64)
}

/// What [`plan_metric`] reads ([`QualMap::metric_input`]): each kept unobserved triplet
/// with its landmarks' Gaussian (`None`: the filter lacks one of them), the covariance
/// factor, the refresh bound, the map's seed; `active` is false with
/// `Prediction::Composition` (nothing to plan).
#[derive(Debug, Default)]
pub(super) struct MetricInput {
    targets: Vec<(TripletId, Option<Gaussian6>)>,
    inflation: f64,
    refresh: usize,
    seed: u64,
    active: bool,
}

/// The second step of [`QualMap::metric_plan`], on the metric cache alone (so it runs
/// beside the composition pass): drop the classifications of triplets no longer kept or
/// whose landmarks the filter lost, and list the stale ones — at most `refresh` (0: all),
/// the stalest first, ties to the lower id. `O(targets · log)`.
pub(super) fn plan_metric(
    metric: &mut std::collections::BTreeMap<TripletId, MetricEntry>,
    input: MetricInput,
) -> MetricPlan {
    let MetricInput {
        targets,
        inflation,
        refresh,
        seed,
        active,
    } = input;
    if !active {
        return MetricPlan::default();
    }
    let keep: BTreeSet<TripletId> = targets.iter().map(|(t, _)| *t).collect();
    metric.retain(|id, _| keep.contains(id));
    let mut stale: Vec<(f64, MetricJob)> = Vec::new();
    for (t, g) in &targets {
        let Some((mean, cov)) = g else {
            metric.remove(t);
            continue;
        };
        let sd: [f64; 6] = std::array::from_fn(|i| cov[i][i].max(0.0).sqrt());
        let staleness = metric
            .get(t)
            .map_or(f64::INFINITY, |e| e.staleness(mean, &sd, inflation));
        if staleness <= 1.0 {
            continue;
        }
        stale.push((staleness, (*t, *mean, *cov, sd, metric_seed(seed, *t))));
    }
    let jobs = if refresh > 0 && stale.len() > refresh {
        // The stalest first (new triplets are infinitely stale), ties to the lower id; the
        // order is sorted by index, not by moving the jobs.
        let mut order: Vec<usize> = (0..stale.len()).collect();
        order.sort_by(|&x, &y| {
            stale[y]
                .0
                .total_cmp(&stale[x].0)
                .then(stale[x].1.0.cmp(&stale[y].1.0))
        });
        order.truncate(refresh);
        let mut slots: Vec<Option<MetricJob>> = stale.into_iter().map(|(_, j)| Some(j)).collect();
        order.into_iter().filter_map(|i| slots[i].take()).collect()
    } else {
        stale.into_iter().map(|(_, j)| j).collect()
    };
    MetricPlan {
        targets: targets.into_iter().map(|(t, _)| t).collect(),
        jobs,
        inflation,
    }
}

/// One cached metric classification: the Gaussian's mean and standard deviations, the
/// covariance factor it was drawn with, the result.
#[derive(Debug, Clone)]
pub(super) struct MetricEntry {
    pub(super) mean: [f64; 6],
    pub(super) sd: [f64; 6],
    pub(super) inflation: f64,
    pub(super) dist: Dist,
}

impl MetricEntry {
    /// How far a Gaussian with `mean`, `sd` and `inflation` is from this one, in units of
    /// the freshness tolerances (≤ 1: it classifies as this one did, up to the Monte Carlo
    /// error, and is not recomputed): the largest of the
    /// inflation's relative change over 5 %, each mean's shift over 0.1 σ and each σ's
    /// relative change over 5 %. `O(1)`.
    fn staleness(&self, mean: &[f64; 6], sd: &[f64; 6], inflation: f64) -> f64 {
        let mut s = (inflation / self.inflation - 1.0).abs() / 0.05;
        for i in 0..6 {
            s = s.max((mean[i] - self.mean[i]).abs() / (0.1 * sd[i]).max(1e-300));
            s = s.max((sd[i] / self.sd[i].max(1e-300) - 1.0).abs() / 0.05);
        }
        if s.is_nan() { f64::INFINITY } else { s }
    }
}

/// Classify `samples` draws of the 6-D Gaussian `mean`, `cov` of the positions
/// `[xa, ya, xb, yb, xc, yc]` of three landmarks into the 20 states of AB:C
/// ([`crate::edc::classify_direct`]); the counts plus `pseudocount` per state, normalised.
/// The draws come from a `ChaCha8Rng` seeded with `seed` (the same input gives the same
/// answer). A covariance that is not positive definite gets a growing diagonal jitter;
/// `None` when it still fails, when the input is not finite, or when every draw is
/// degenerate (A on B). `O(samples)`.
pub fn classify_gaussian(
    mean: &[f64; 6],
    cov: &[[f64; 6]; 6],
    samples: usize,
    pseudocount: f64,
    seed: u64,
) -> Option<Dist> {
    use nalgebra::Matrix6;
    use rand::rngs::ChaCha8Rng;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;
    if !mean
        .iter()
        .chain(cov.iter().flatten())
        .all(|v| v.is_finite())
    {
        return None;
    }
    let m = Matrix6::from_fn(|r, c| 0.5 * (cov[r][c] + cov[c][r]));
    let scale = (m.trace() / 6.0).abs().max(1e-12);
    let l = (0..8).find_map(|k| {
        let jitter = if k == 0 {
            0.0
        } else {
            scale * 10f64.powi(2 * k - 14)
        };
        (m + Matrix6::identity() * jitter).cholesky().map(|c| c.l())
    })?;
    // The lower triangle of the factor, row by row: a draw is `mean + L·z`.
    let lower: [[f64; 6]; 6] = std::array::from_fn(|r| std::array::from_fn(|c| l[(r, c)]));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut counts = [0.0f64; crate::edc::NUM_STATES];
    let mut valid = 0usize;
    for _ in 0..samples {
        let z: [f64; 6] = std::array::from_fn(|_| rng.sample::<f64, _>(StandardNormal));
        let x: [f64; 6] = std::array::from_fn(|r| {
            let mut s = 0.0;
            for c in 0..=r {
                s += lower[r][c] * z[c];
            }
            mean[r] + s
        });
        if let Ok(st) = crate::edc::classify_direct([x[0], x[1]], [x[2], x[3]], [x[4], x[5]]) {
            counts[st.index()] += 1.0;
            valid += 1;
        }
    }
    if valid == 0 {
        return None;
    }
    for c in counts.iter_mut() {
        *c += pseudocount;
    }
    Dist::from_weights(&counts).ok()
}

/// `p ∝ c^w · m` over the 20 states; `m` alone when the product vanishes. `O(20)`.
fn fuse(c: &Dist, m: &Dist, w: f64) -> Dist {
    let mut out = [0.0; crate::edc::NUM_STATES];
    for (k, o) in out.iter_mut().enumerate() {
        let ck = c.probs()[k];
        *o = if w == 0.0 { 1.0 } else { ck.powf(w) } * m.probs()[k];
    }
    Dist::from_weights(&out).unwrap_or_else(|_| m.clone())
}

impl QualMap {
    /// Refresh the metric classifications (at most `refresh` of them, the stalest first;
    /// 0: every stale one) and the predictions (see [`QualMap::propagate_with_metric`]):
    /// [`QualMap::metric_plan`], [`run_metric_jobs`], [`QualMap::apply_predictions`].
    /// `O(kept triplets · log + samples · refreshed)`.
    pub(super) fn predict(&mut self, belief: &dyn MetricBelief, refresh: usize) {
        let plan = self.metric_plan(belief, refresh);
        let done = run_metric_jobs(&plan, &self.params);
        self.apply_predictions(plan, done);
    }

    /// The first step of [`QualMap::predict`]: drop the metric classifications of triplets
    /// no longer kept (or whose landmarks the filter lost), and list the stale ones to
    /// classify again — at most `refresh` (0: all), the stalest first. It reads the graph's
    /// nodes, the observed set and the metric cache only, so it may run before the
    /// composition pass and its jobs beside it ([`QualMap::metric_input`] then
    /// [`plan_metric`], the second beside the pass). `O(kept triplets · log)`.
    pub(super) fn metric_plan(&mut self, belief: &dyn MetricBelief, refresh: usize) -> MetricPlan {
        let input = self.metric_input(belief, refresh);
        plan_metric(&mut self.metric, input)
    }

    /// What a metric plan reads from the map and the filter: the kept unobserved triplets
    /// with their landmarks' Gaussians, the covariance factor, the refresh bound and the
    /// seed. Resets the predictions; with `Prediction::Composition` it drops every metric
    /// classification and plans nothing. `O(kept triplets · log)`.
    pub(super) fn metric_input(
        &mut self,
        belief: &dyn MetricBelief,
        refresh: usize,
    ) -> MetricInput {
        self.predicted.clear();
        self.metric_active = self.params.prediction != Prediction::Composition;
        if self.params.prediction == Prediction::Composition {
            self.metric.clear();
            return MetricInput::default();
        }
        let targets = self
            .graph
            .node_ids()
            .into_iter()
            .filter(|id| !self.observed.contains_key(id))
            .map(|t| (t, belief.landmarks_gaussian(t)))
            .collect();
        MetricInput {
            targets,
            inflation: self.metric_factor(belief),
            refresh,
            seed: self.seed,
            active: true,
        }
    }

    /// The last step of [`QualMap::predict`]: store the fresh classifications and answer
    /// every kept unobserved triplet from its metric classification and (fused) its
    /// composed marginal. `O(targets + refreshed)`.
    pub(super) fn apply_predictions(&mut self, plan: MetricPlan, done: Vec<MetricDone>) {
        let p = self.params;
        for (t, mean, sd, d) in done {
            match d {
                Some(dist) => {
                    self.metric.insert(
                        t,
                        MetricEntry {
                            mean,
                            sd,
                            inflation: plan.inflation,
                            dist,
                        },
                    );
                }
                None => {
                    self.metric.remove(&t);
                }
            }
        }
        for t in plan.targets {
            let m = self.metric.get(&t).map(|e| &e.dist);
            let c = self.composed.get(&t);
            let answer = match (p.prediction, c, m) {
                (Prediction::Metric, _, Some(m)) => Some((m.clone(), Source::Metric)),
                (Prediction::Fused, Some(c), Some(m)) => {
                    Some((fuse(c, m, p.compose_weight), Source::Fused))
                }
                (Prediction::Fused, None, Some(m)) => Some((m.clone(), Source::Metric)),
                _ => None,
            };
            if let Some(a) = answer {
                self.predicted.insert(t, a);
            }
        }
    }

    /// The factor on a landmark covariance before the metric classification:
    /// `metric_inflation`, times (with `metric_temper`) the filter's consistency when
    /// above 1. `O(1)`.
    pub(super) fn metric_factor(&self, belief: &dyn MetricBelief) -> f64 {
        self.params.metric_inflation
            * if self.params.metric_temper {
                let c = belief.consistency();
                if c.is_finite() { c.max(1.0) } else { 1.0 }
            } else {
                1.0
            }
    }

    /// The seed of one triplet's metric classification (the same triplet gets the same
    /// draws in the kept graph and on demand).
    pub(super) fn metric_seed(&self, t: TripletId) -> u64 {
        metric_seed(self.seed, t)
    }

    /// [`QualMap::query`] with the metric belief: a triplet outside the kept graph whose
    /// three landmarks the filter holds is classified from the filter's joint Gaussian
    /// (as the kept ones are, [`QualMap::propagate_with_metric`]; `Source::Metric`) unless
    /// `prediction` is `Composition`; where the filter lacks one of them there is no
    /// answer unless `compose_fallback`; with `Composition`, or without `belief`, it is
    /// composed on demand as [`QualMap::query`] does. Not cached. `O(metric_samples)`
    /// for a metric answer.
    pub fn query_with(
        &self,
        id: TripletId,
        belief: Option<&dyn MetricBelief>,
    ) -> Result<Option<(Dist, Source)>, QmapError> {
        if let (Some(b), true) = (belief, self.params.prediction != Prediction::Composition) {
            if !(id[0] < id[1] && id[1] < id[2]) {
                return Err(QmapError::param(
                    format!("triplet {id:?}"),
                    "must be canonical: three distinct ids in ascending order",
                ));
            }
            if let Some((d, s)) = self.get(id) {
                return Ok(Some((d.clone(), s)));
            }
            if let Some((mean, cov)) = b.landmarks_gaussian(id) {
                let f = self.metric_factor(b);
                let scaled: [[f64; 6]; 6] =
                    std::array::from_fn(|r| std::array::from_fn(|c| cov[r][c] * f));
                let p = &self.params;
                if let Some(d) = classify_gaussian(
                    &mean,
                    &scaled,
                    p.metric_samples,
                    p.metric_pseudocount,
                    self.metric_seed(id),
                ) {
                    return Ok(Some((d, Source::Metric)));
                }
            }
            if !self.params.compose_fallback {
                return Ok(None);
            }
        }
        self.query(id)
    }
}
