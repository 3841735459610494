//! The policy benchmark: policies × worlds × seeds explored in parallel (rayon), with the
//! aggregate figures of `qexplore bench explore`.
//!
//! Per run it keeps the scores, the collision count recomputed from the trajectory by the
//! independent audit ([`crate::sim::audit_collisions`]), and the curves of mean ISC and
//! map accuracy against path length (the run's planning decisions, starting at (0, 0) and
//! held at the final value after the run ends). **ISC at equal path length**: for a pair
//! of runs on the same world and seed, both curves are read at the shorter of the two
//! final path lengths; the ratio is nbv over the other policy.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::explore::{ExploreParams, PolicyKind, run_exploration};
use crate::plot::Series;
use crate::record::{RunRecord, StepRecord, isc_at_length};
use crate::sim::audit_collisions;
use crate::world::World;

/// One run's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchRun {
    /// World name.
    pub world: String,
    /// Policy name.
    pub policy: String,
    /// Seed.
    pub seed: u64,
    /// Metres driven.
    pub path_length: f64,
    /// Colliding ticks counted by the simulator.
    pub collisions: usize,
    /// Colliding ticks recomputed from the trajectory (independent exact geometry).
    pub audited_collisions: usize,
    /// Landmarks seen.
    pub landmarks_observed: usize,
    /// Landmarks in the world.
    pub landmarks_total: usize,
    /// Landmarks some reachable pose sees (`reach::reachable_landmarks`, 0.1 m grid).
    pub landmarks_reachable: usize,
    /// Of those, the fraction seen (1 when none is reachable).
    pub reachable_seen_fraction: f64,
    /// Canonical triplets observed.
    pub triplets_observed: usize,
    /// Canonical triplets with any estimate.
    pub triplets_estimated: usize,
    /// Canonical triplets in the world.
    pub triplets_total: usize,
    /// Fraction of observed canonical triplets with argmax = truth.
    pub observed_accuracy: f64,
    /// Fraction of estimated canonical triplets with argmax = truth.
    pub map_accuracy: f64,
    /// Mean ISC over the world's canonical triplets.
    pub mean_isc: f64,
    /// Median planning decision (ms).
    pub planning_median_ms: f64,
    /// Slowest planning decision (ms).
    pub planning_max_ms: f64,
    /// Planning decisions.
    pub decisions: usize,
    /// Why the run stopped.
    pub stop_reason: String,
    /// Wall time of the run (ms).
    pub elapsed_ms: f64,
    /// `(path length, mean ISC, map accuracy)` at every decision and at the end.
    pub curve: Vec<(f64, f64, f64)>,
    /// Proper scores of the observed estimates at the end.
    pub observed: crate::record::SourceScore,
    /// Proper scores of the composed estimates at the end.
    pub composed: crate::record::SourceScore,
    /// Proper scores of the metric-only estimates at the end.
    #[serde(default)]
    pub metric: crate::record::SourceScore,
    /// Proper scores of the fused estimates at the end.
    #[serde(default)]
    pub fused: crate::record::SourceScore,
    /// Proper scores of every predicted estimate at the end.
    #[serde(default)]
    pub predicted: crate::record::SourceScore,
    /// Anchor "metric only": the same map's predictions from the metric belief alone.
    #[serde(default)]
    pub anchor_metric_only: crate::record::SourceScore,
    /// Anchor "composition only": the same map's predictions by composition alone.
    #[serde(default)]
    pub anchor_composition_only: crate::record::SourceScore,
}

impl BenchRun {
    /// Figures of a finished run.
    pub fn from_record(world: &World, rec: &RunRecord) -> BenchRun {
        let traj = rec.trajectory_poses();
        let f = &rec.final_score;
        let reachable =
            crate::reach::reachable_landmarks(world, world.robot.radius, 0.1).unwrap_or_default();
        let seen_reachable = reachable
            .iter()
            .filter(|id| rec.landmarks_observed.contains(id))
            .count();
        let mut curve: Vec<(f64, f64, f64)> = rec
            .steps
            .iter()
            .map(|s| (s.path_length, s.mean_isc, s.map_accuracy))
            .collect();
        curve.push((rec.path_length, f.mean_isc, f.map_accuracy));
        BenchRun {
            world: rec.world.clone(),
            policy: rec.policy.clone(),
            seed: rec.seed,
            path_length: rec.path_length,
            collisions: rec.collisions,
            audited_collisions: audit_collisions(world, &traj).len(),
            landmarks_observed: rec.landmarks_observed.len(),
            landmarks_total: world.landmarks.len(),
            landmarks_reachable: reachable.len(),
            reachable_seen_fraction: if reachable.is_empty() {
                1.0
            } else {
                seen_reachable as f64 / reachable.len() as f64
            },
            triplets_observed: f.triplets_observed,
            triplets_estimated: f.triplets_estimated,
            triplets_total: f.triplets_total,
            observed_accuracy: f.observed_accuracy,
            map_accuracy: f.map_accuracy,
            mean_isc: f.mean_isc,
            planning_median_ms: rec.planning_ms.median,
            planning_max_ms: rec.planning_ms.max,
            decisions: rec.steps.len(),
            observed: f.observed,
            composed: f.composed,
            metric: f.metric,
            fused: f.fused,
            predicted: f.predicted,
            anchor_metric_only: rec.anchors.metric_only,
            anchor_composition_only: rec.anchors.composition_only,
            stop_reason: rec.stop_reason.clone(),
            elapsed_ms: rec.elapsed_ms,
            curve,
        }
    }

    fn steps(&self) -> Vec<StepRecord> {
        self.curve
            .iter()
            .map(|&(l, i, a)| StepRecord {
                t: 0.0,
                tick: 0,
                path_length: l,
                landmarks_observed: 0,
                triplets_estimated: 0,
                triplets_observed: 0,
                mean_isc: i,
                map_accuracy: a,
                goal: None,
                score: None,
                reason: String::new(),
                planning_ms: 0.0,
            })
            .collect()
    }

    /// Mean ISC at path length `l` (linear interpolation, held after the end).
    pub fn isc_at(&self, l: f64) -> f64 {
        isc_at_length(&self.steps(), self.path_length, self.mean_isc, l)
    }

    /// Map accuracy at path length `l` (same reading rule).
    pub fn accuracy_at(&self, l: f64) -> f64 {
        let steps: Vec<StepRecord> = self
            .steps()
            .into_iter()
            .map(|mut s| {
                s.mean_isc = s.map_accuracy;
                s
            })
            .collect();
        isc_at_length(&steps, self.path_length, self.map_accuracy, l)
    }
}

/// ISC ratio of two runs at equal path length (the shorter final length). `None` when
/// the other run has zero ISC there.
pub fn isc_ratio_at_equal_length(nbv: &BenchRun, other: &BenchRun) -> Option<f64> {
    let l = nbv.path_length.min(other.path_length);
    let (a, b) = (nbv.isc_at(l), other.isc_at(l));
    if b > 0.0 { Some(a / b) } else { None }
}

/// Median of a sample (`None` when empty). `O(n log n)`.
pub fn median(v: &[f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    Some(if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    })
}

/// A run of the bench that failed, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchFailure {
    /// World name.
    pub world: String,
    /// Policy name.
    pub policy: String,
    /// Seed.
    pub seed: u64,
    /// The error.
    pub error: String,
}

/// Run every `(world, policy, seed)` in parallel, keeping going past a failed run: the
/// finished runs and the failures, each in a deterministic order (world, policy, seed as
/// given).
pub fn run_bench_all(
    worlds: &[World],
    policies: &[PolicyKind],
    seeds: &[u64],
    params: &ExploreParams,
) -> (Vec<BenchRun>, Vec<BenchFailure>) {
    let mut jobs = Vec::new();
    for (wi, _) in worlds.iter().enumerate() {
        for &p in policies {
            for &s in seeds {
                jobs.push((wi, p, s));
            }
        }
    }
    let results: Vec<Result<BenchRun, BenchFailure>> = jobs
        .par_iter()
        .map(|&(wi, p, s)| {
            let w = &worlds[wi];
            run_exploration(w, p, s, params, &mut |_| {})
                .map(|rec| BenchRun::from_record(w, &rec))
                .map_err(|e| BenchFailure {
                    world: w.name.clone(),
                    policy: p.name().to_string(),
                    seed: s,
                    error: e.to_string(),
                })
        })
        .collect();
    let mut runs = Vec::new();
    let mut failures = Vec::new();
    for r in results {
        match r {
            Ok(b) => runs.push(b),
            Err(f) => failures.push(f),
        }
    }
    (runs, failures)
}

/// Run every `(world, policy, seed)` in parallel. Results in a deterministic order
/// (world, policy, seed as given). The first failing run's error is returned.
pub fn run_bench(
    worlds: &[World],
    policies: &[PolicyKind],
    seeds: &[u64],
    params: &ExploreParams,
) -> Result<Vec<BenchRun>, EvalError> {
    let mut jobs = Vec::new();
    for (wi, _) in worlds.iter().enumerate() {
        for &p in policies {
            for &s in seeds {
                jobs.push((wi, p, s));
            }
        }
    }
    jobs.par_iter()
        .map(|&(wi, p, s)| {
            let w = &worlds[wi];
            let rec = run_exploration(w, p, s, params, &mut |_| {})?;
            Ok(BenchRun::from_record(w, &rec))
        })
        .collect()
}

/// Mean curves per policy on a common path-length grid of `points` samples from 0 to the
/// longest run, for the benchmark plot.
pub fn mean_curves(runs: &[BenchRun], policies: &[PolicyKind], points: usize) -> Vec<Series> {
    let lmax = runs.iter().map(|r| r.path_length).fold(0.0, f64::max);
    let n = points.max(2);
    policies
        .iter()
        .map(|p| {
            let mine: Vec<&BenchRun> = runs.iter().filter(|r| r.policy == p.name()).collect();
            let pts = (0..n)
                .map(|k| {
                    let l = lmax * k as f64 / (n - 1) as f64;
                    let m = mine.len().max(1) as f64;
                    (
                        l,
                        mine.iter().map(|r| r.isc_at(l)).sum::<f64>() / m,
                        mine.iter().map(|r| r.accuracy_at(l)).sum::<f64>() / m,
                    )
                })
                .collect();
            Series {
                name: p.name().to_string(),
                points: pts,
            }
        })
        .collect()
}
