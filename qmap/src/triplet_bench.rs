//! The single-triplet experiment of `qexplore bench triplet`: random scenarios, every
//! method, scores.

use crate::dist::Dist;
use crate::edc::{Frame, State, classify_frame};
use crate::error::QmapError;
use crate::estimate::*;
use crate::gold::{GoldParams, gold_posterior, tv};
use crate::metrics::{Reliability, brier, log_score};
use crate::stats::{QuantileRule, quantiles_in_place};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::f64::consts::PI;

/// Configuration of the single-triplet experiment ([`run_bench`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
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
    /// Trials (the first ones, 3 views only) also scored against the exact posterior of
    /// [`crate::gold`]; 0: none.
    pub gold_trials: usize,
    /// Settings of the exact posterior (its scene box should be the region's size).
    pub gold: GoldParams,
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
            gold_trials: 0,
            gold: GoldParams::default(),
        }
    }
}

/// Quartiles `[p25, p50, p75]` of the finite values (linear interpolation between order
/// statistics, [`QuantileRule::Linear`]); NaN when none is finite. `O(n log n)`.
pub fn quartiles(values: &[f64]) -> [f64; 3] {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    quantiles_in_place(&mut v, [0.25, 0.5, 0.75], QuantileRule::Linear).unwrap_or([f64::NAN; 3])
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
    /// The same as `map_accuracy` (the name of the proper-score yardstick).
    pub accuracy: f64,
    /// Fraction of trials whose most probable state of the last camera is its true state.
    pub camera_accuracy: f64,
    /// Median wall time of one triplet estimate (all views), milliseconds.
    pub ms_per_triplet: f64,
    /// Trials where the estimator returned an error (a refusal; scored as the uniform
    /// distribution).
    pub failures: usize,
    /// Trials whose estimate needed a fallback ([`Estimate::fallback`]): widened
    /// tolerances, fewer views, or the prior.
    pub fallbacks: usize,
    /// Trials whose estimate rests on fewer views than given ([`Estimate::views_used`]).
    pub fewer_views: usize,
    /// Mean Brier score Σᵢ(P(sᵢ) − [sᵢ = truth])² = mean DMSE² (a proper score: lowest in
    /// expectation for the true posterior).
    pub brier: f64,
    /// Mean ln P(truth), each floored at ln 10⁻⁶ (the log score, also proper).
    pub log_score: f64,
    /// Expected calibration error over 10 bins of the top probability
    /// ([`crate::metrics::Reliability`]).
    pub ece: f64,
    /// The reliability diagram behind `ece`: per non-empty bin `[mean top probability,
    /// accuracy, trials]`.
    pub ece_bins: Vec<[f64; 3]>,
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
        for (k, &p) in r.dist.probs().iter().enumerate() {
            if let Some(b) =
                (0..nb).find(|&b| p >= RELIABILITY_EDGES[b] && p < RELIABILITY_EDGES[b + 1])
            {
                acc[b][0] += p;
                acc[b][1] += if k == r.truth.index() { 1.0 } else { 0.0 };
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
#[derive(Clone, Debug)]
struct TrialScore {
    s: crate::metrics::Scores,
    cam_ok: bool,
    ms: f64,
    failed: bool,
    fallback: bool,
    fewer_views: bool,
    dist: Dist,
    truth: State,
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

/// The simulated views of trial `trial` of [`run_bench`] and the true state of C.
///
/// Errors: a degenerate scenario (see [`simulate_views`]).
pub fn bench_views(cfg: &BenchConfig, trial: usize) -> Result<(Vec<View>, State), QmapError> {
    let noise = Noise::from_deg(cfg.noise_deg, cfg.heading_noise_deg);
    let (a, b, c, poses) = bench_scenario(cfg, trial);
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(cfg.seed ^ 0xB1E5, trial as u64));
    let views = simulate_views(a, b, c, &poses, noise, &mut rng)?;
    Ok((views, crate::edc::classify(a, b, c)?))
}

fn summarise(col: &[&TrialScore]) -> MethodSummary {
    let n = col.len().max(1) as f64;
    let f =
        |g: &dyn Fn(&TrialScore) -> f64| quartiles(&col.iter().map(|s| g(s)).collect::<Vec<_>>());
    let mut rel = Reliability::new();
    col.iter().for_each(|s| rel.add(&s.dist, s.truth));
    let acc = col
        .iter()
        .filter(|s| !s.failed && s.dist.argmax() == s.truth)
        .count() as f64
        / n;
    MethodSummary {
        dmse: f(&|s| s.s.dmse),
        gmd: f(&|s| s.s.gmd),
        entropy: f(&|s| s.s.entropy),
        gt_rating: f(&|s| s.s.gt_rating),
        gt_likelihood: f(&|s| s.s.gt_likelihood),
        map_accuracy: acc,
        accuracy: acc,
        camera_accuracy: col.iter().filter(|s| s.cam_ok).count() as f64 / n,
        ms_per_triplet: f(&|s| s.ms)[1],
        failures: col.iter().filter(|s| s.failed).count(),
        fallbacks: col.iter().filter(|s| s.fallback).count(),
        fewer_views: col.iter().filter(|s| s.fewer_views).count(),
        brier: col.iter().map(|s| brier(&s.dist, s.truth)).sum::<f64>() / n,
        log_score: col.iter().map(|s| log_score(&s.dist, s.truth)).sum::<f64>() / n,
        ece: rel.ece(),
        ece_bins: rel.bins(),
        mean_confidence: col.iter().map(|s| s.dist.p(s.dist.argmax())).sum::<f64>() / n,
        reliability: reliability(col),
    }
}

/// The exact posterior's row of [`run_bench_report`], on the first `trials` trials.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GoldSummary {
    /// Trials scored (the first ones of the bench).
    pub trials: usize,
    /// Pushforward draws per trial.
    pub draws: usize,
    /// Trials where no draw had an exact solution (scored as the uniform distribution).
    pub no_solution: usize,
    /// Median split-half total-variation distance of the reference (its Monte-Carlo
    /// error).
    pub split_tv: f64,
    /// The exact posterior's scores (its `failures` count trials without a solution);
    /// flattened into this row when serialised.
    #[serde(flatten)]
    pub summary: MethodSummary,
    /// Every method's scores on the same trials, and its median / mean total-variation
    /// distance to the exact posterior (`tv_median`, `tv_mean`).
    pub methods: BTreeMap<String, GoldComparison>,
}

/// A method on the gold trials ([`GoldSummary::methods`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GoldComparison {
    /// Argmax accuracy.
    pub accuracy: f64,
    /// Mean Brier score.
    pub brier: f64,
    /// Mean log score.
    pub log_score: f64,
    /// Expected calibration error (10 bins of the top probability).
    pub ece: f64,
    /// Median total-variation distance to the exact posterior.
    pub tv_median: f64,
    /// Mean total-variation distance to the exact posterior.
    pub tv_mean: f64,
}

/// Everything [`run_bench_report`] measures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BenchReport {
    /// One summary per method, in the order of [`BenchConfig::methods`].
    pub methods: Vec<(Method, MethodSummary)>,
    /// The exact posterior's row (when [`BenchConfig::gold_trials`] > 0).
    pub gold: Option<GoldSummary>,
}

/// Run the single-triplet experiment: `trials` random triplets (landmarks and cameras
/// uniform in `region`, random headings, every pose sees A, B, C), in parallel with
/// rayon but deterministically (per-trial seeds). Returns one summary per method in the
/// order of `cfg.methods`. O(trials · cost of the estimators).
pub fn run_bench(cfg: &BenchConfig) -> Result<Vec<(Method, MethodSummary)>, QmapError> {
    let cfg = BenchConfig {
        gold_trials: 0,
        ..cfg.clone()
    };
    Ok(run_bench_report(&cfg)?.methods)
}

/// [`run_bench`] plus, on the first [`BenchConfig::gold_trials`] trials, the exact
/// posterior of [`crate::gold`] (seeded per trial) scored the same way and compared with
/// every method. Errors: invalid parameters, `gold_trials` > `trials`, or gold trials
/// with other than 3 views. O(trials · cost of the estimators + gold_trials · draws ·
/// grid).
pub fn run_bench_report(cfg: &BenchConfig) -> Result<BenchReport, QmapError> {
    use rayon::prelude::*;
    cfg.params.validate()?;
    cfg.gold.validate()?;
    if cfg.views == 0 || cfg.views > MAX_VIEWS {
        return Err(QmapError::InvalidParam {
            field: "views".into(),
            reason: format!("must be in 1..={MAX_VIEWS}"),
        });
    }
    if cfg.gold_trials > 0 && (cfg.views != 3 || cfg.gold_trials > cfg.trials) {
        return Err(QmapError::InvalidParam {
            field: "gold_trials".into(),
            reason: "the exact posterior needs 3 views and at most `trials` trials".into(),
        });
    }
    let noise = Noise::from_deg(cfg.noise_deg, cfg.heading_noise_deg);
    noise.validate()?;
    let rows: Vec<TrialRow> = (0..cfg.trials)
        .into_par_iter()
        .map(|t| trial_row(cfg, noise, t))
        .collect::<Result<Vec<_>, QmapError>>()?;
    let methods = cfg
        .methods
        .iter()
        .enumerate()
        .map(|(mi, &m)| {
            let col: Vec<&TrialScore> = rows.iter().map(|r| &r.scores[mi]).collect();
            (m, summarise(&col))
        })
        .collect();
    let gold = (cfg.gold_trials > 0).then(|| {
        let g: Vec<(&TrialRow, &GoldRow)> = rows[..cfg.gold_trials]
            .iter()
            .filter_map(|r| r.gold.as_ref().map(|g| (r, g)))
            .collect();
        let col: Vec<&TrialScore> = g.iter().map(|(_, g)| &g.score).collect();
        let compare = cfg
            .methods
            .iter()
            .enumerate()
            .map(|(mi, &m)| {
                let col: Vec<&TrialScore> = g.iter().map(|(r, _)| &r.scores[mi]).collect();
                let s = summarise(&col);
                let tvs: Vec<f64> = g
                    .iter()
                    .map(|(r, gr)| tv(&r.scores[mi].dist, &gr.score.dist))
                    .collect();
                let c = GoldComparison {
                    accuracy: s.accuracy,
                    brier: s.brier,
                    log_score: s.log_score,
                    ece: s.ece,
                    tv_median: quartiles(&tvs)[1],
                    tv_mean: tvs.iter().sum::<f64>() / tvs.len().max(1) as f64,
                };
                (m.name().to_string(), c)
            })
            .collect();
        let split: Vec<f64> = g.iter().map(|(_, gr)| gr.split_tv).collect();
        GoldSummary {
            trials: cfg.gold_trials,
            draws: cfg.gold.draws,
            no_solution: col.iter().filter(|s| s.failed).count(),
            split_tv: quartiles(&split)[1],
            summary: summarise(&col),
            methods: compare,
        }
    });
    Ok(BenchReport { methods, gold })
}

/// The exact posterior of one trial ([`run_bench_report`]).
struct GoldRow {
    score: TrialScore,
    split_tv: f64,
}

/// Every method's scores on one trial, and the exact posterior's on gold trials.
struct TrialRow {
    scores: Vec<TrialScore>,
    gold: Option<GoldRow>,
}

/// Run every method (and on gold trials the exact posterior) on trial `t`.
fn trial_row(cfg: &BenchConfig, noise: Noise, t: usize) -> Result<TrialRow, QmapError> {
    let (a, b, _, poses) = bench_scenario(cfg, t);
    let (views, truth) = bench_views(cfg, t)?;
    let frame = Frame::new(a, b)?;
    let last = poses[poses.len() - 1];
    let q = frame.to_frame([last[0], last[1]]);
    let cam_truth = classify_frame(q[0], q[1]);
    let mut scores = Vec::with_capacity(cfg.methods.len());
    for (mi, &m) in cfg.methods.iter().enumerate() {
        let seed = mix_seed(mix_seed(cfg.seed, t as u64), 1000 + mi as u64);
        let t0 = std::time::Instant::now();
        let res = estimate(&views, m, noise, &cfg.params, seed);
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let score = match res {
            Ok(e) => TrialScore {
                s: crate::metrics::scores(&e.distribution, truth),
                cam_ok: e.camera_states.last().map(|c| c.argmax()) == Some(cam_truth),
                ms,
                failed: false,
                fallback: e.fallback.is_some(),
                fewer_views: e.views_used.len() < views.len(),
                dist: e.distribution,
                truth,
            },
            Err(_) => TrialScore {
                s: crate::metrics::scores(&Dist::uniform(), truth),
                cam_ok: false,
                ms,
                failed: true,
                fallback: false,
                fewer_views: false,
                dist: Dist::uniform(),
                truth,
            },
        };
        scores.push(score);
    }
    let gold = if t < cfg.gold_trials {
        let seed = mix_seed(mix_seed(cfg.seed, t as u64), 0x601D);
        let t0 = std::time::Instant::now();
        let g = gold_posterior(&views, noise, &cfg.gold, seed)?;
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        Some(GoldRow {
            score: TrialScore {
                s: crate::metrics::scores(&g.distribution, truth),
                cam_ok: false,
                ms,
                failed: !g.found,
                fallback: false,
                fewer_views: false,
                dist: g.distribution,
                truth,
            },
            split_tv: g.split_tv[0],
        })
    } else {
        None
    };
    Ok(TrialRow { scores, gold })
}
