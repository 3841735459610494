//! The single-triplet experiment of `qexplore bench triplet`: random scenarios, every
//! method, scores.

use super::*;
use crate::dist::Dist;
use crate::edc::{Frame, NUM_STATES, classify_frame};
use crate::error::QmapError;
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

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
