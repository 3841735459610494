//! `qexplore bench focused`: measurement selection (greedy vs the clarabel convex bound vs
//! brute force) on random bearing-measurement instances, the timing of a 50-candidate
//! relaxation, and the collision-probability reliability table.

use super::{CliError, CliResult, emit_json};
use planner::belief::OdometryNoise;
use planner::focused::{RelaxationSettings, brute_force_select, greedy_select, relaxation_bound};
use planner::focused_bench::{Calibration, collision_calibration, random_bearing_instance};
use qmap::stats::{QuantileRule, quantiles_in_place};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use serde::Serialize;
use std::time::Instant;

/// Arguments of this subcommand.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Seed of the instance generator.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of small (enumerable) instances.
    #[arg(long, default_value_t = 120)]
    pub instances: usize,
    /// Monte Carlo trajectories per calibration scenario.
    #[arg(long, default_value_t = 2000)]
    pub mc_samples: usize,
    /// Calibration scenarios.
    #[arg(long, default_value_t = 40)]
    pub mc_scenarios: usize,
}

#[derive(Serialize)]
struct Instance {
    m: usize,
    k: usize,
    landmarks: usize,
    greedy: f64,
    bound: f64,
    brute: Option<f64>,
    solver_value: f64,
    gap_to_bound: f64,
    greedy_optimal: Option<bool>,
}

#[derive(Serialize)]
struct Out {
    instances: Vec<Instance>,
    greedy_optimal_fraction: f64,
    greedy_never_above_bound: bool,
    relaxations_not_fully_solved: usize,
    brute_never_above_bound: bool,
    gap_to_bound: [f64; 3],
    relaxation_50_ms: f64,
    relaxation_50_iterations: u32,
    relaxation_50_dense_ms: f64,
    greedy_50_ms: f64,
    calibration: Calibration,
    seed: u64,
}

/// The `q`-quantile (nearest order statistic; sorts `v`; 0 when empty).
fn pct(v: &mut [f64], q: f64) -> f64 {
    quantiles_in_place(v, [q], QuantileRule::Nearest).map_or(0.0, |[x]| x)
}

fn internal(e: planner::PlannerError) -> CliError {
    CliError::Internal(anyhow::anyhow!("{e}"))
}

/// Run the subcommand.
pub fn run(args: Args) -> CliResult {
    if args.instances == 0 || args.mc_samples == 0 {
        return Err(CliError::bad("--instances and --mc-samples must be > 0"));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let settings = RelaxationSettings::default();
    let shapes = [
        (1usize, 8usize, 2usize),
        (1, 10, 3),
        (2, 10, 3),
        (2, 12, 4),
        (3, 12, 4),
        (3, 15, 5),
        (2, 14, 6),
    ];
    let mut out = Vec::new();
    let mut unsolved = 0usize;
    for i in 0..args.instances {
        let (l, m, k) = shapes[i % shapes.len()];
        let p = random_bearing_instance(&mut rng, l, m, k, 0.5, 1f64.to_radians());
        let g = greedy_select(&p).map_err(internal)?;
        let b = brute_force_select(&p, 200_000).map_err(internal)?;
        let r = relaxation_bound(&p, &settings).map_err(internal)?;
        unsolved += usize::from(r.status != "Solved");
        out.push(Instance {
            m,
            k,
            landmarks: l,
            greedy: g.log_det,
            bound: r.bound,
            brute: b.as_ref().map(|s| s.log_det),
            solver_value: r.solver_value,
            gap_to_bound: r.bound - g.log_det,
            greedy_optimal: b.as_ref().map(|s| g.log_det >= s.log_det - 1e-9),
        });
    }
    // Larger instances (no enumeration): m = 50.
    let mut t_relax = Vec::new();
    let mut t_greedy = Vec::new();
    let mut iters = 0;
    for _ in 0..20 {
        let p = random_bearing_instance(&mut rng, 3, 50, 10, 0.5, 1f64.to_radians());
        let t0 = Instant::now();
        let g = greedy_select(&p).map_err(internal)?;
        t_greedy.push(t0.elapsed().as_secs_f64() * 1e3);
        let t0 = Instant::now();
        let r = relaxation_bound(&p, &settings).map_err(internal)?;
        unsolved += usize::from(r.status != "Solved");
        t_relax.push(t0.elapsed().as_secs_f64() * 1e3);
        iters = r.iterations;
        out.push(Instance {
            m: 50,
            k: 10,
            landmarks: 3,
            greedy: g.log_det,
            bound: r.bound,
            brute: None,
            solver_value: r.solver_value,
            gap_to_bound: r.bound - g.log_det,
            greedy_optimal: None,
        });
    }
    // The same size with a prior that couples every coordinate (one dense block).
    let mut t_dense = Vec::new();
    for _ in 0..10 {
        let mut p = random_bearing_instance(&mut rng, 3, 50, 10, 0.5, 1f64.to_radians());
        let d = p.prior.nrows();
        for r in 0..d {
            for c in 0..d {
                if r != c {
                    p.prior[(r, c)] = 0.3;
                }
            }
        }
        let t0 = Instant::now();
        relaxation_bound(&p, &settings).map_err(internal)?;
        t_dense.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    let judged: Vec<bool> = out.iter().filter_map(|i| i.greedy_optimal).collect();
    let frac = judged.iter().filter(|&&b| b).count() as f64 / judged.len().max(1) as f64;
    let never_above = out.iter().all(|i| i.greedy <= i.bound + 1e-9);
    let brute_ok = out
        .iter()
        .all(|i| i.brute.is_none_or(|b| b <= i.bound + 1e-9));
    let mut gaps: Vec<f64> = out.iter().map(|i| i.gap_to_bound).collect();
    let gap = [
        pct(&mut gaps, 0.5),
        pct(&mut gaps, 0.9),
        pct(&mut gaps, 1.0),
    ];
    let mut mc_rng = ChaCha8Rng::seed_from_u64(args.seed ^ 0xC0FFEE);
    let calibration = collision_calibration(
        &mut mc_rng,
        args.mc_scenarios,
        args.mc_samples,
        &OdometryNoise::default(),
    )
    .map_err(internal)?;
    emit_json(&Out {
        instances: out,
        greedy_optimal_fraction: frac,
        greedy_never_above_bound: never_above,
        relaxations_not_fully_solved: unsolved,
        brute_never_above_bound: brute_ok,
        gap_to_bound: gap,
        relaxation_50_ms: pct(&mut t_relax, 0.5),
        relaxation_50_iterations: iters,
        relaxation_50_dense_ms: pct(&mut t_dense, 0.5),
        greedy_50_ms: pct(&mut t_greedy, 0.5),
        calibration,
        seed: args.seed,
    })
}
