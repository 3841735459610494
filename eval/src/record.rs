//! The run record (`run.json`, field by field in `docs/cli.md`) and scoring on canonical
//! triplets.
//!
//! **Canonical triplets.** For the landmark ids of a world sorted ascending, every
//! `a < b < c` gives the triplet `[a, b, c]`, read as AB:C (C in the frame of the
//! baseline A→B); there are `n(n−1)(n−2)/6`. Its true state is
//! `qmap::edc::classify(A, B, C)` with the landmarks' true centres.
//!
//! **Scores** ([`score_estimates`]): `triplets_estimated` counts canonical triplets with
//! any estimate (observed or composed); `map_accuracy` is the fraction of those whose
//! most probable state is the truth (0 when none is estimated); `mean_isc` is the mean of
//! ISC = 1 − H/ln 20 over *all* canonical triplets, 0 where unknown; `mean_dmse` is the
//! mean DMSE = √Σ(Pᵢ − [i = g])² over the estimated ones (0 when none). Per source
//! (observed, composed), [`SourceScore`] gives the proper scores: accuracy, Brier
//! `Σᵢ (Pᵢ − [i = g])²` (uniform = 0.95), log score `ln max(P_g, 10⁻⁶)`, and the expected
//! calibration error over 10 bins of the top probability with its reliability diagram.
//! The sources are observed, composed, metric and fused; `predicted` pools the last
//! three (every estimate not observed), and the two anchors score the predictions of the
//! same map by the metric belief alone and by composition alone.

use std::collections::BTreeMap;

use qmap::dist::Dist;
use qmap::edc::State;
use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::world::{Pose, World};

pub use qmap::qualmap::{Estimate, Source};

/// Scores on the canonical triplets.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FinalScore {
    /// Canonical triplets with any estimate.
    pub triplets_estimated: usize,
    /// `n(n−1)(n−2)/6`.
    pub triplets_total: usize,
    /// Fraction of estimated canonical triplets whose argmax is the truth.
    pub map_accuracy: f64,
    /// Mean ISC over all canonical triplets (0 where unknown).
    pub mean_isc: f64,
    /// Mean DMSE over the estimated canonical triplets.
    pub mean_dmse: f64,
    /// Canonical triplets with an *observed* estimate.
    pub triplets_observed: usize,
    /// Fraction of observed canonical triplets whose argmax is the truth.
    pub observed_accuracy: f64,
    /// Proper scores of the observed estimates.
    #[serde(default)]
    pub observed: SourceScore,
    /// Proper scores of the estimates composition alone predicted (`Source::Composed`).
    #[serde(default)]
    pub composed: SourceScore,
    /// Proper scores of the estimates the metric belief alone predicted
    /// (`Source::Metric`).
    #[serde(default)]
    pub metric: SourceScore,
    /// Proper scores of the estimates composition and the metric belief predicted
    /// together (`Source::Fused`).
    #[serde(default)]
    pub fused: SourceScore,
    /// Proper scores of every predicted (not observed) estimate, whatever its source.
    #[serde(default)]
    pub predicted: SourceScore,
}

/// The anchors of a run's map: the proper scores of the predicted (not observed)
/// estimates the same map, on the same views, gives by one ingredient alone.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Anchors {
    /// Every kept unobserved triplet classified from the metric belief alone.
    pub metric_only: SourceScore,
    /// Composition alone with the shipped table and the greedy pass (the seed's map).
    pub composition_only: SourceScore,
}

/// Proper scores of the estimates of one source against the truth.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SourceScore {
    /// Estimates scored.
    pub triplets: usize,
    /// Fraction whose most probable state is the truth.
    pub accuracy: f64,
    /// Mean Brier score `Σᵢ (pᵢ − [i = truth])²` (uniform = 0.95).
    pub brier: f64,
    /// Mean log score `ln max(p(truth), 10⁻⁶)` (0 perfect, ≈ −3.0 uniform).
    pub log_score: f64,
    /// Expected calibration error over 10 bins of the top probability.
    pub ece: f64,
    /// The reliability diagram behind `ece`.
    pub reliability: qmap::metrics::Reliability,
}

impl SourceScore {
    /// Scores of `(estimate, truth)` pairs. `O(20·m)`.
    pub fn of<'a>(pairs: impl IntoIterator<Item = (&'a Dist, State)>) -> SourceScore {
        let mut s = SourceScore::default();
        for (d, g) in pairs {
            s.triplets += 1;
            s.accuracy += f64::from(u8::from(d.argmax() == g));
            s.brier += qmap::metrics::brier(d, g);
            s.log_score += qmap::metrics::log_score(d, g);
            s.reliability.add(d, g);
        }
        if s.triplets > 0 {
            let n = s.triplets as f64;
            s.accuracy /= n;
            s.brier /= n;
            s.log_score /= n;
        }
        s.ece = s.reliability.ece();
        s
    }

    /// Pool several scores (means weighted by their counts, diagrams merged). `O(k)`.
    pub fn pool<'a>(parts: impl IntoIterator<Item = &'a SourceScore>) -> SourceScore {
        let mut s = SourceScore::default();
        for p in parts {
            let n = p.triplets as f64;
            s.triplets += p.triplets;
            s.accuracy += p.accuracy * n;
            s.brier += p.brier * n;
            s.log_score += p.log_score * n;
            s.reliability.merge(&p.reliability);
        }
        if s.triplets > 0 {
            let n = s.triplets as f64;
            s.accuracy /= n;
            s.brier /= n;
            s.log_score /= n;
        }
        s.ece = s.reliability.ece();
        s
    }
}

/// Median and maximum wall time of a planning decision (ms).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PlanningMs {
    /// Median (ms).
    pub median: f64,
    /// Maximum (ms).
    pub max: f64,
}

impl PlanningMs {
    /// Median and maximum of the samples (0 when empty). `O(n log n)`.
    pub fn from_samples(samples: &[f64]) -> PlanningMs {
        if samples.is_empty() {
            return PlanningMs::default();
        }
        let mut s = samples.to_vec();
        s.sort_by(f64::total_cmp);
        let n = s.len();
        let median = if n % 2 == 1 {
            s[n / 2]
        } else {
            0.5 * (s[n / 2 - 1] + s[n / 2])
        };
        PlanningMs {
            median,
            max: s[n - 1],
        }
    }
}

/// The state of the run at one planning decision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Simulated time (s).
    pub t: f64,
    /// Simulator tick index.
    pub tick: usize,
    /// Metres driven so far.
    pub path_length: f64,
    /// Number of landmarks seen so far.
    pub landmarks_observed: usize,
    /// Canonical triplets with any estimate.
    pub triplets_estimated: usize,
    /// Canonical triplets with an observed estimate.
    pub triplets_observed: usize,
    /// Mean ISC over all canonical triplets.
    pub mean_isc: f64,
    /// Fraction of estimated canonical triplets with argmax = truth.
    pub map_accuracy: f64,
    /// The goal chosen at this decision (`None` when the run stopped here).
    pub goal: Option<[f64; 2]>,
    /// The policy's score of that goal (policy-specific units).
    pub score: Option<f64>,
    /// Why a re-plan happened: `start`, `goal_reached`, `path_blocked`, `period`, `stuck`.
    pub reason: String,
    /// Wall time of this decision (ms).
    pub planning_ms: f64,
}

/// A TFG edge (an obstacle surface) for the record and the map plot.
pub type TfgEdge = topo_graph::surfaces::SurfaceEdge;

/// Everything `qexplore explore` writes to `run.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// World name.
    pub world: String,
    /// Policy name (`nbv`, `frontier`, `random`).
    pub policy: String,
    /// Run seed.
    pub seed: u64,
    /// Simulator tick (s).
    pub dt: f64,
    /// Number of simulator ticks executed; `trajectory` has `ticks + 1` poses.
    pub ticks: usize,
    /// True pose `[x, y, theta]` at time 0 and after every tick.
    pub trajectory: Vec<[f64; 3]>,
    /// Ticks whose motion made the robot disc overlap an obstacle, landmark or wall.
    pub collisions: usize,
    /// Metres driven.
    pub path_length: f64,
    /// Sorted ids of the landmarks seen at least once.
    pub landmarks_observed: Vec<u32>,
    /// The final qualitative map on canonical triplets.
    pub estimates: Vec<Estimate>,
    /// Scores of the final map.
    #[serde(rename = "final")]
    pub final_score: FinalScore,
    /// Planning-decision wall time.
    pub planning_ms: PlanningMs,
    /// One record per planning decision.
    pub steps: Vec<StepRecord>,
    /// Why the run stopped: the code of the core's `planner::explorer::StopReason`
    /// (`decision_budget`, `cycle_budget`, `complete`, `frontiers_blacklisted`,
    /// `host_request`).
    pub stop_reason: String,
    /// The stop reason in words.
    #[serde(default)]
    pub stop_detail: String,
    /// The final TFG's obstacle surfaces.
    pub tfg_edges: Vec<TfgEdge>,
    /// Number of TFG vertices at the end.
    pub tfg_vertices: usize,
    /// Wall time of the whole run (ms).
    pub elapsed_ms: f64,
    /// The map's anchors at the end of the run.
    #[serde(default)]
    pub anchors: Anchors,
}

impl RunRecord {
    /// The true trajectory as poses (for the collision audit and path length). O(ticks).
    pub fn trajectory_poses(&self) -> Vec<Pose> {
        self.trajectory
            .iter()
            .map(|p| Pose {
                x: p[0],
                y: p[1],
                theta: p[2],
            })
            .collect()
    }
}

/// All canonical triplets `[a, b, c]`, `a < b < c`, of the world's landmark ids, in
/// lexicographic order. `O(n³)`.
pub fn canonical_triplets(world: &World) -> Vec<[u32; 3]> {
    let ids = world.landmark_ids();
    let n = ids.len();
    let mut out = Vec::with_capacity(n * n.saturating_sub(1) * n.saturating_sub(2) / 6);
    for i in 0..n {
        for j in (i + 1)..n {
            for k in (j + 1)..n {
                out.push([ids[i], ids[j], ids[k]]);
            }
        }
    }
    out
}

/// The true EDC state of triplet `[a, b, c]` from the world's landmark centres.
pub fn true_state(world: &World, id: [u32; 3]) -> Result<State, EvalError> {
    let pos = |k: u32| {
        world
            .landmark(k)
            .map(|l| [l.x, l.y])
            .ok_or_else(|| EvalError::param("triplet", format!("unknown landmark id {k}")))
    };
    qmap::edc::classify(pos(id[0])?, pos(id[1])?, pos(id[2])?).map_err(EvalError::Qmap)
}

/// True states of all canonical triplets (keyed by id). `O(n³)`.
pub fn truth_table(world: &World) -> Result<BTreeMap<[u32; 3], State>, EvalError> {
    canonical_triplets(world)
        .into_iter()
        .map(|id| Ok((id, true_state(world, id)?)))
        .collect()
}

/// DMSE of a distribution against the true state `g`: `√Σ(Pᵢ − [i = g])²`
/// (re-exported from `qmap::metrics`). `O(20)`.
pub use qmap::metrics::dmse;

/// Score a qualitative map on the canonical triplets (see the module documentation).
/// Estimates whose id is not canonical are ignored; a canonical id listed twice is an
/// error. `O(n³ + m log m)` for `n` landmarks and `m` estimates.
pub fn score_estimates(
    truth: &BTreeMap<[u32; 3], State>,
    estimates: &[Estimate],
) -> Result<FinalScore, EvalError> {
    let mut by_id: BTreeMap<[u32; 3], (&Estimate, Dist)> = BTreeMap::new();
    for e in estimates {
        if !truth.contains_key(&e.id) {
            continue;
        }
        let d = Dist::from_weights(&e.p).map_err(|source| EvalError::QmapAt {
            what: format!("estimate {:?}", e.id),
            source,
        })?;
        if by_id.insert(e.id, (e, d)).is_some() {
            return Err(EvalError::param(
                format!("estimate {:?}", e.id),
                "listed twice",
            ));
        }
    }
    let total = truth.len();
    let mut s = FinalScore {
        triplets_total: total,
        ..Default::default()
    };
    let (mut correct, mut obs_correct, mut isc_sum, mut dmse_sum) = (0usize, 0usize, 0.0, 0.0);
    let mut observed: Vec<(&Dist, State)> = Vec::new();
    let mut composed: Vec<(&Dist, State)> = Vec::new();
    let mut metric: Vec<(&Dist, State)> = Vec::new();
    let mut fused: Vec<(&Dist, State)> = Vec::new();
    let mut predicted: Vec<(&Dist, State)> = Vec::new();
    for (id, g) in truth {
        let Some((e, d)) = by_id.get(id) else {
            continue;
        };
        match e.source {
            Source::Observed => observed.push((d, *g)),
            Source::Metric => metric.push((d, *g)),
            Source::Fused => fused.push((d, *g)),
            _ => composed.push((d, *g)),
        }
        if e.source != Source::Observed {
            predicted.push((d, *g));
        }
        s.triplets_estimated += 1;
        let ok = d.argmax() == *g;
        correct += ok as usize;
        if e.source == Source::Observed {
            s.triplets_observed += 1;
            obs_correct += ok as usize;
        }
        isc_sum += d.isc();
        dmse_sum += dmse(d, *g);
    }
    if s.triplets_estimated > 0 {
        s.map_accuracy = correct as f64 / s.triplets_estimated as f64;
        s.mean_dmse = dmse_sum / s.triplets_estimated as f64;
    }
    if s.triplets_observed > 0 {
        s.observed_accuracy = obs_correct as f64 / s.triplets_observed as f64;
    }
    if total > 0 {
        s.mean_isc = isc_sum / total as f64;
    }
    s.observed = SourceScore::of(observed);
    s.composed = SourceScore::of(composed);
    s.metric = SourceScore::of(metric);
    s.fused = SourceScore::of(fused);
    s.predicted = SourceScore::of(predicted);
    Ok(s)
}

/// Linear interpolation of a run's `mean_isc` against path length at `length`
/// (the curve starts at (0, 0); beyond the last step it stays at the last value).
/// `O(steps)`.
pub fn isc_at_length(steps: &[StepRecord], final_length: f64, final_isc: f64, length: f64) -> f64 {
    let mut pts: Vec<(f64, f64)> = vec![(0.0, 0.0)];
    pts.extend(steps.iter().map(|s| (s.path_length, s.mean_isc)));
    pts.push((final_length, final_isc));
    let mut prev = pts[0];
    for &p in &pts[1..] {
        if length <= p.0 {
            if p.0 - prev.0 <= 1e-12 {
                return p.1;
            }
            let t = (length - prev.0) / (p.0 - prev.0);
            return prev.1 + t * (p.1 - prev.1);
        }
        prev = p;
    }
    prev.1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planning_ms_median() {
        let p = PlanningMs::from_samples(&[3.0, 1.0, 2.0, 10.0]);
        assert_eq!(p.median, 2.5);
        assert_eq!(p.max, 10.0);
        assert_eq!(PlanningMs::from_samples(&[]).max, 0.0);
    }

    #[test]
    fn dmse_of_uniform() {
        let g = State::new(1).unwrap();
        assert!((dmse(&Dist::uniform(), g) - 0.9747).abs() < 1e-3);
        assert_eq!(dmse(&Dist::one_hot(g), g), 0.0);
    }
}
