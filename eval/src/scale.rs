//! The scale experiment behind `qexplore bench scale`: what one exploration costs, and
//! what its qualitative map is worth, as the number of landmarks grows at a fixed density.
//!
//! **Worlds.** For each kind (open and clutter by default) and landmark count `n`, a
//! generated world ([`crate::worldgen`]) with exactly `n` landmarks, its side chosen so
//! that the free area per landmark is `density` m² (`side = √(n·density / f)`, `f` the
//! kind's usual free fraction), capped at the generator's largest side.
//!
//! **Run.** The exploration host of [`crate::explore`] (the simulator drives the core),
//! with a fixed decision budget and an observer that only records each decision's time;
//! the map is not scored while the robot explores (the dense truth table of `n³/6`
//! triplets would dominate both time and memory at `n = 200`). Reported per run: the
//! decision median and max, the peak resident memory of the process during the run
//! (Linux: the `VmHWM` of `/proc/self/status`, reset before the run through
//! `/proc/self/clear_refs` where the kernel allows it — `peak_reset` says whether it did;
//! where it does not, the figure is the process's peak so far, an upper bound; runs go
//! one after the other so that each peak is its own),
//! the wall time, the triplets the qualitative map keeps (graph nodes) and observes, and
//! its quality.
//!
//! **Quality.** On a random sample (seeded, without replacement) of *all* canonical
//! triplets of the world's landmarks: each sampled triplet is answered by
//! [`planner::explorer::Explorer::query`] — the kept estimate, else (with the default
//! `qualmap.prediction`) the filter's classification of the three landmarks, else a
//! composition on demand ([`qmap::qualmap::QualMap::query_with`]) —
//! and a triplet it cannot answer (a landmark never seen, or no chain) counts as the
//! uniform distribution. Accuracy (argmax = truth) and the Brier score
//! `Σᵢ (pᵢ − [i = truth])²` (uniform = 0.95) over the sample; observed-triplet accuracy
//! over every observed triplet.
//!
//! **Growth.** [`fit_exponent`] is the least-squares slope of `log y` against `log n`.

use std::time::Instant;

use planner::explorer::{DecisionEvent, Explorer, ExplorerObserver};
use qmap::dist::Dist;
use qmap::qualmap::Source;
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rand::seq::index::sample as sample_indices;
use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::explore::{ExploreParams, core_params, param_error, setup_for};
use crate::record::true_state;
use crate::sim::Sim;
use crate::world::World;
use crate::worldgen::{GenParams, MAX_SIZE, MIN_SIZE, WorldKind, generate_with};

/// One run of the scale experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScaleRun {
    /// World kind.
    pub kind: String,
    /// Landmarks in the world.
    pub n: usize,
    /// World name.
    pub world: String,
    /// Side of the world (m).
    pub size: f64,
    /// Run seed.
    pub seed: u64,
    /// Policy.
    pub policy: String,
    /// Planning decisions made.
    pub decisions: usize,
    /// Median decision time (ms).
    pub decision_median_ms: f64,
    /// Slowest decision (ms).
    pub decision_max_ms: f64,
    /// Peak resident memory of the process (MB; `None` off Linux): during this run when
    /// `peak_reset`, else since the process started (an upper bound on the run's own).
    pub peak_memory_mb: Option<f64>,
    /// Whether the peak was reset before the run (the kernel allowed it).
    pub peak_reset: bool,
    /// Resident memory when the run started (MB): memory the allocator kept from earlier
    /// runs of the same process counts in `peak_memory_mb`; a run alone in its process
    /// starts near 0.
    pub rss_before_mb: Option<f64>,
    /// Wall time of the run (s).
    pub wall_s: f64,
    /// Landmarks seen.
    pub landmarks_seen: usize,
    /// Triplets the qualitative map keeps (graph nodes).
    pub kept_triplets: usize,
    /// Observed triplets.
    pub observed_triplets: usize,
    /// Composed triplets kept.
    pub composed_triplets: usize,
    /// Kept co-visibility pairs.
    pub kept_pairs: usize,
    /// All canonical triplets of the world.
    pub canonical_triplets: u64,
    /// Triplets in the quality sample.
    pub sample: usize,
    /// Sampled triplets the map answered (kept or on demand).
    pub sample_answered: usize,
    /// Accuracy on the sample (unanswered = uniform, wrong).
    pub accuracy: f64,
    /// Brier score on the sample (unanswered = uniform, 0.95).
    pub brier: f64,
    /// Accuracy of the observed triplets.
    pub observed_accuracy: f64,
    /// Time to answer the sample (ms).
    pub query_ms: f64,
    /// Why the run stopped (a stop-reason code).
    pub stop_reason: String,
}

/// The free fraction assumed when sizing a world of `kind` for a density.
fn free_fraction(kind: WorldKind) -> f64 {
    match kind {
        WorldKind::Open => 0.9,
        WorldKind::Clutter => 0.7,
        WorldKind::Maze | WorldKind::Rooms | WorldKind::Loop | WorldKind::Corridor => 0.5,
    }
}

/// A generated world of `kind` with exactly `n` landmarks at `density` m² of free space
/// each (see the module documentation).
///
/// # Errors
/// A density outside [1, 1000] or a world the generator cannot build.
pub fn world_for(kind: WorldKind, n: usize, seed: u64, density: f64) -> Result<World, EvalError> {
    if !(density.is_finite() && (1.0..=1000.0).contains(&density)) {
        return Err(EvalError::param(
            "density",
            format!("must be in [1, 1000] m² per landmark, got {density}"),
        ));
    }
    let side = ((n as f64) * density / free_fraction(kind))
        .sqrt()
        .clamp(MIN_SIZE, MAX_SIZE);
    let p = GenParams {
        kind,
        seed,
        size: Some((side * 10.0).round() / 10.0),
        min_landmarks: n,
        max_landmarks: n,
        landmark_area: density,
        ..GenParams::default()
    };
    generate_with(&p)
}

/// Decision times, and nothing else: the scale runs do not score the map while exploring.
struct Timer {
    ms: Vec<f64>,
}

impl ExplorerObserver for Timer {
    fn on_decision(&mut self, _: &Explorer, ev: &DecisionEvent) {
        self.ms.push(ev.planning_ms);
    }
}

/// Peak resident memory of this process so far (MB), from `/proc/self/status`.
pub fn peak_memory_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Resident memory of this process now (MB), from `/proc/self/status`.
fn resident_memory_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Reset the peak resident memory to the current one (Linux `clear_refs` 5); whether it
/// worked (some kernels accept the write and keep the old peak: then the peak is checked
/// against the resident memory and `false` returned).
pub fn reset_peak_memory() -> bool {
    if std::fs::write("/proc/self/clear_refs", "5").is_err() {
        return false;
    }
    match (peak_memory_mb(), resident_memory_mb()) {
        (Some(peak), Some(rss)) => peak <= rss + 1.0,
        _ => false,
    }
}

/// The textbook median (mean of the two middle values for even counts; 0 when empty).
fn median(v: &[f64]) -> f64 {
    qmap::stats::median(v, qmap::stats::QuantileRule::Midpoint).unwrap_or(0.0)
}

/// Explore `world` with `policy` and `params` (its `max_steps` budget) and measure the run
/// (see the module documentation); `sample` canonical triplets score the map.
///
/// # Errors
/// Invalid parameters or world, or a fault of the core.
pub fn run_scale(
    world: &World,
    kind: WorldKind,
    policy: crate::explore::PolicyKind,
    params: &ExploreParams,
    seed: u64,
    sample: usize,
) -> Result<ScaleRun, EvalError> {
    params.validate()?;
    world.validate()?;
    let policy_name = policy.name().to_string();
    let policy = policy.build(&core_params(params));
    let reset = reset_peak_memory();
    let rss_before_mb = resident_memory_mb();
    let started = Instant::now();
    let mut sim = Sim::new(world, params.sim, seed)?;
    let mut ex =
        Explorer::new(setup_for(world), core_params(params), policy, seed).map_err(param_error)?;
    let mut timer = Timer { ms: Vec::new() };
    let stop = crate::explore::drive(
        &mut sim,
        &mut ex,
        &mut timer,
        params.sim.dt,
        |_, _| {},
        |_| Ok(()),
    )?;
    ex.propagate()?;
    let wall_s = started.elapsed().as_secs_f64();
    let peak = peak_memory_mb();
    let qm = ex.qualmap();
    // Observed accuracy over every observed triplet.
    let mut obs_ok = 0usize;
    for (id, d) in qm.observed() {
        obs_ok += usize::from(d.argmax() == true_state(world, *id)?);
    }
    let observed_accuracy = if qm.observed().is_empty() {
        0.0
    } else {
        obs_ok as f64 / qm.observed().len() as f64
    };
    // Quality on a sample of all canonical triplets.
    let ids = world.landmark_ids();
    let nl = ids.len() as u64;
    let total = nl * nl.saturating_sub(1) * nl.saturating_sub(2) / 6;
    let k = (sample as u64).min(total) as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5CA1_E000);
    let mut picks: Vec<[u32; 3]> = if total <= 4 * k as u64 || total <= 50_000 {
        let all = crate::record::canonical_triplets(world);
        let idx = sample_indices(&mut rng, all.len(), k);
        idx.iter().map(|i| all[i]).collect()
    } else {
        // Rejection sampling of distinct sorted triples (k ≪ total).
        let mut set = std::collections::BTreeSet::new();
        use rand::RngExt;
        while set.len() < k {
            let mut t = [
                ids[rng.random_range(0..ids.len())],
                ids[rng.random_range(0..ids.len())],
                ids[rng.random_range(0..ids.len())],
            ];
            t.sort_unstable();
            if t[0] < t[1] && t[1] < t[2] {
                set.insert(t);
            }
        }
        set.into_iter().collect()
    };
    picks.sort_unstable();
    let q0 = Instant::now();
    let uniform = Dist::uniform();
    let (mut ok, mut brier, mut answered) = (0usize, 0.0, 0usize);
    for id in &picks {
        let truth = true_state(world, *id)?;
        let d = match ex.query(*id).map_err(param_error)? {
            Some((d, _)) => {
                answered += 1;
                d
            }
            None => uniform.clone(),
        };
        ok += usize::from(d.argmax() == truth);
        brier += qmap::metrics::brier(&d, truth);
    }
    let query_ms = q0.elapsed().as_secs_f64() * 1000.0;
    let nk = picks.len().max(1) as f64;
    let composed = qm
        .estimates()
        .iter()
        .filter(|e| e.source == Source::Composed)
        .count();
    Ok(ScaleRun {
        kind: kind.name().to_string(),
        n: ids.len(),
        world: world.name.clone(),
        size: world.bounds[2] - world.bounds[0],
        seed,
        policy: policy_name,
        decisions: timer.ms.len(),
        decision_median_ms: median(&timer.ms),
        decision_max_ms: timer.ms.iter().copied().fold(0.0, f64::max),
        peak_memory_mb: peak,
        peak_reset: reset,
        rss_before_mb,
        wall_s,
        landmarks_seen: ex.landmarks_seen().len(),
        kept_triplets: qm.graph().num_nodes(),
        observed_triplets: qm.observed().len(),
        composed_triplets: composed,
        kept_pairs: qm.kept_pairs(),
        canonical_triplets: total,
        sample: picks.len(),
        sample_answered: answered,
        accuracy: ok as f64 / nk,
        brier: brier / nk,
        observed_accuracy,
        query_ms,
        stop_reason: stop.code().to_string(),
    })
}

/// Least-squares slope of `ln y` against `ln x` over the points with both positive;
/// `None` with fewer than two distinct `x`. `O(points)`.
pub fn fit_exponent(points: &[(f64, f64)]) -> Option<f64> {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    let n = pts.len() as f64;
    if pts.len() < 2 {
        return None;
    }
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx <= 1e-12 {
        return None;
    }
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    Some(sxy / sxx)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exponent_of_a_power_law() {
        let pts: Vec<(f64, f64)> = [15.0, 30.0, 60.0, 100.0, 200.0]
            .iter()
            .map(|&n: &f64| (n, 3.0 * n.powf(1.3)))
            .collect();
        assert!((fit_exponent(&pts).unwrap() - 1.3).abs() < 1e-9);
        assert_eq!(fit_exponent(&pts[..1]), None);
        assert_eq!(fit_exponent(&[(2.0, 1.0), (2.0, 5.0)]), None);
    }

    #[test]
    fn worlds_have_the_asked_landmark_count() {
        let w = world_for(WorldKind::Open, 15, 3, 10.0).unwrap();
        assert_eq!(w.landmarks.len(), 15);
        assert!(world_for(WorldKind::Open, 15, 3, 0.0).is_err());
    }
}
