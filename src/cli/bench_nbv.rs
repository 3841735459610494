//! `qexplore bench nbv`: wall time of one next-best-view decision at several map sizes
//! (two-stage gain: surrogate for all candidates, the fast single-triplet estimator for the
//! `gain.rescore_top` shortlist; `--params` can change K, M, S).

use super::{CliError, CliResult, emit_json};
use planner::Pose2;
use planner::gain::GainStage;
use planner::nbv::{NbvParams, decide};
use planner::scenario::{Scenario, random_scenario, scenario_from};
use qmap::stats::{QuantileRule, quantiles_in_place};
use serde::Serialize;
use std::path::PathBuf;

/// Arguments of this subcommand.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A world file (or built-in name): time decisions on its landmarks and obstacles
    /// instead of the random maps.
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Seed of the scenarios.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// JSON file with `NbvParams` overrides (any subset of fields).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Decisions timed per row (the median is reported).
    #[arg(long, default_value_t = 9)]
    pub repeats: usize,
}

#[derive(Serialize)]
struct Row {
    landmarks: usize,
    triplets: usize,
    candidates: usize,
    reachable: usize,
    ms_per_decision: f64,
    ms_max: f64,
    goal: [f64; 2],
    goal_score: f64,
    /// Which stage of the two-stage gain scored the goal (`estimator` or `surrogate`).
    goal_stage: GainStage,
    /// Triplets of the goal whose posterior came from the single-triplet estimator.
    goal_triplets_estimated: usize,
    /// Candidates re-scored with the estimator (stage B shortlist size).
    rescored: usize,
}

#[derive(Serialize)]
struct Out {
    rows: Vec<Row>,
    threads: usize,
    seed: u64,
}

fn internal(e: impl std::fmt::Display) -> CliError {
    CliError::Internal(anyhow::anyhow!("{e}"))
}

/// A failed decision: no candidate is exit 3, bad input exit 2, anything else exit 1.
fn no_decision(e: planner::PlannerError) -> CliError {
    use planner::PlannerError as P;
    match e {
        P::NoCandidate(_) | P::NothingToExplore => CliError::NoSolution(format!("{e}")),
        P::NonFinite { .. } | P::InvalidParam { .. } => CliError::BadInput(format!("{e}")),
        other => CliError::Internal(other.into()),
    }
}

fn time_row(sc: &Scenario, repeats: usize, params: &NbvParams) -> Result<Row, CliError> {
    let params = params.clone();
    let mut prm = sc.roadmap(&params).map_err(internal)?;
    let ctx = sc.context();
    // Warm-up (validates the PRM edges once, as a running planner would have).
    let first = decide(&ctx, &mut prm, &params).map_err(no_decision)?;
    let mut times = Vec::new();
    for _ in 0..repeats.max(1) {
        let d = decide(&ctx, &mut prm, &params).map_err(no_decision)?;
        times.push(d.elapsed_ms);
    }
    let [median_ms, max_ms] =
        quantiles_in_place(&mut times, [0.5, 1.0], QuantileRule::Upper).unwrap_or([0.0; 2]);
    Ok(Row {
        landmarks: sc.landmarks.len(),
        triplets: first.triplets,
        candidates: first.candidates,
        reachable: first.reachable,
        ms_per_decision: median_ms,
        ms_max: max_ms,
        goal: first.goal.pose.xy(),
        goal_score: first.goal.score,
        goal_stage: first.goal.gain.stage,
        goal_triplets_estimated: first.goal.gain.triplets_estimated,
        rescored: params.gain.rescore_top.min(first.reachable),
    })
}

/// Run the subcommand.
pub fn run(args: Args) -> CliResult {
    let params: NbvParams = match &args.params {
        Some(p) => super::parse_json(&super::read_file(p)?, &p.to_string_lossy())?,
        None => NbvParams::default(),
    };
    if let Some(p) = &args.params {
        params
            .validate()
            .map_err(|e| CliError::bad(format!("--params {}: {e}", p.to_string_lossy())))?;
    }
    let mut rows = Vec::new();
    if let Some(path) = &args.world {
        let name = path.to_string_lossy().to_string();
        let w = eval::worldgen::load(&name)
            .map_err(|e| CliError::bad(format!("--world {name}: {e}")))?;
        let polys: Vec<Vec<[f64; 2]>> = w.obstacles.iter().map(|o| o.polygon.clone()).collect();
        let lms: Vec<(u32, [f64; 2])> = w.landmarks.iter().map(|l| (l.id, [l.x, l.y])).collect();
        let b = w.bounds;
        let sc = scenario_from(
            b,
            lms,
            &polys,
            Pose2::new(w.start.x, w.start.y, w.start.theta),
            args.seed,
        )
        .map_err(|e| CliError::bad(format!("--world {name}: {e}")))?;
        rows.push(time_row(&sc, args.repeats, &params)?);
    } else {
        for n in [5, 10, 20, 30] {
            let sc = random_scenario(n, args.seed).map_err(internal)?;
            rows.push(time_row(&sc, args.repeats, &params)?);
        }
    }
    emit_json(&Out {
        rows,
        threads: rayon::current_num_threads(),
        seed: args.seed,
    })
}
