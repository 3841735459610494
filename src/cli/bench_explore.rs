//! `qexplore bench explore`: the policies (nbv, frontier, random) over built-in worlds and
//! seeds, in parallel. Prints one JSON document on stdout (every run, the per-policy and
//! per-world means, the nbv/frontier ISC ratio at equal path length); writes
//! `DIR/bench_explore.md` (the table), `DIR/bench_explore.svg` (mean ISC and map accuracy
//! against path length per policy) and `DIR/bench_explore.json`; the table also goes to
//! stderr.

use std::path::PathBuf;
use std::time::Instant;

use super::explore::{load_params, load_world, parse_policy, prepare_out_dir, write_outputs};
use super::{CliError, CliResult, emit_json};
use eval::bench::{
    BenchFailure, BenchRun, isc_ratio_at_equal_length, mean_curves, median, run_bench_all,
};
use eval::explore::PolicyKind;
use eval::plot::bench_svg;
use eval::world::World;
use serde::Serialize;

/// Arguments of this subcommand.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Comma-separated worlds (built-in names, files or `gen:KIND:SEED[:SIZE]`).
    /// Default: every built-in world (unless `--generated` or `--world` is given).
    #[arg(long, value_delimiter = ',')]
    pub worlds: Option<Vec<String>>,
    /// One more world: `--world` (any world spec or a map_server `.yaml`) with
    /// `--landmarks` and `--start`.
    #[command(flatten)]
    pub world: super::world_arg::WorldArgs,
    /// Generated worlds: N per kind (world seeds `--world-seed` .. +N, sizes spread
    /// evenly over `--sizes`).
    #[arg(long)]
    pub generated: Option<u64>,
    /// Kinds of generated worlds (default: all six).
    #[arg(long, value_delimiter = ',')]
    pub kinds: Option<Vec<String>>,
    /// Sizes of generated worlds: MIN,MAX (m).
    #[arg(long, value_delimiter = ',', default_value = "10,30")]
    pub sizes: Vec<f64>,
    /// First world seed of the generated worlds.
    #[arg(long, default_value_t = 100)]
    pub world_seed: u64,
    /// Number of seeds per world and policy (seeds 0..N).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Comma-separated policies. Default: nbv,frontier,random.
    #[arg(long, value_delimiter = ',')]
    pub policies: Option<Vec<String>>,
    /// Budget of planning decisions per run.
    #[arg(long)]
    pub max_steps: Option<usize>,
    /// JSON file of exploration parameters (`eval::explore::ExploreParams`; missing
    /// fields keep their defaults; the other flags override it).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Landmark sensor: `range-bearing` (a depth camera) or `bearing` (a monocular
    /// camera: no range is used for landmarks anywhere; the scanner still maps obstacles).
    #[arg(long, default_value = "range-bearing")]
    pub sensor: String,
    /// Output directory of the table and the plot.
    #[arg(long, default_value = "qexplore-out/bench")]
    pub out: PathBuf,
    /// Print the full parameters as JSON (the defaults, with `--params` applied when
    /// given) and exit: the file to copy and edit for `--params`.
    #[arg(long)]
    pub print_params: bool,
}

#[derive(Serialize)]
struct Group {
    policy: String,
    world: String,
    runs: usize,
    path_length: f64,
    collisions: usize,
    audited_collisions: usize,
    landmarks_observed_fraction: f64,
    reachable_seen_median: f64,
    reachable_seen_min: f64,
    triplets_observed: f64,
    observed_accuracy: f64,
    map_accuracy: f64,
    mean_isc: f64,
    planning_median_ms: f64,
    /// Proper scores of the observed estimates, pooled over the runs.
    observed_scores: eval::record::SourceScore,
    /// Proper scores of the composed estimates, pooled over the runs.
    composed_scores: eval::record::SourceScore,
    /// Proper scores of the metric-only estimates, pooled over the runs.
    metric_scores: eval::record::SourceScore,
    /// Proper scores of the fused estimates, pooled over the runs.
    fused_scores: eval::record::SourceScore,
    /// Proper scores of every predicted estimate, pooled over the runs.
    predicted_scores: eval::record::SourceScore,
    /// Anchor "metric only", pooled over the runs.
    anchor_metric_only: eval::record::SourceScore,
    /// Anchor "composition only", pooled over the runs.
    anchor_composition_only: eval::record::SourceScore,
}

#[derive(Serialize)]
struct Ratio {
    world: String,
    seed: u64,
    path_length: f64,
    isc_nbv: f64,
    isc_frontier: f64,
    ratio: Option<f64>,
}

#[derive(Serialize)]
struct Output {
    seeds: u64,
    worlds: Vec<String>,
    policies: Vec<String>,
    groups: Vec<Group>,
    nbv_vs_frontier: Vec<Ratio>,
    nbv_vs_frontier_median_ratio: Option<f64>,
    planning_median_ms_all_nbv: Option<f64>,
    runs: Vec<BenchRun>,
    failures: Vec<BenchFailure>,
    machine: String,
    elapsed_ms: f64,
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { 0.0 } else { s / n as f64 }
}

pub(crate) fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    format!(
        "{cpu}, {} threads",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    )
}

/// The generated worlds of `--generated N`: per kind, world seeds `world_seed..+N` with
/// sizes spread evenly over `--sizes`.
fn generated_worlds(args: &Args, n: u64) -> Result<Vec<World>, CliError> {
    use eval::worldgen::{WorldKind, generate};
    if n == 0 {
        return Err(CliError::bad("--generated: must be at least 1"));
    }
    let kinds: Vec<WorldKind> = match &args.kinds {
        None => WorldKind::ALL.to_vec(),
        Some(list) => list
            .iter()
            .map(|k| {
                k.parse()
                    .map_err(|e| CliError::bad(format!("--kinds: {e}")))
            })
            .collect::<Result<_, _>>()?,
    };
    let (lo, hi) = match args.sizes.as_slice() {
        [a, b] if a.is_finite() && b.is_finite() && a <= b => (*a, *b),
        _ => return Err(CliError::bad("--sizes: expected MIN,MAX with MIN <= MAX")),
    };
    let mut out = Vec::new();
    for k in kinds {
        for i in 0..n {
            let size = if n == 1 {
                lo
            } else {
                lo + (hi - lo) * i as f64 / (n - 1) as f64
            };
            let seed = args.world_seed + i;
            out.push(
                generate(k, seed, Some(size))
                    .map_err(|e| CliError::bad(format!("--generated ({k} seed {seed}): {e}")))?,
            );
        }
    }
    Ok(out)
}

/// The group a world's runs are summarised under: a generated world's kind, else the
/// world itself.
fn group_of(world: &str) -> String {
    match world.split_once("-s") {
        Some((k, _)) if k.parse::<eval::worldgen::WorldKind>().is_ok() => {
            format!("{k} (generated)")
        }
        _ => world.to_string(),
    }
}

/// Run the subcommand.
pub fn run(args: Args) -> CliResult {
    if args.print_params {
        return super::explore::print_params(args.params.as_deref());
    }
    let mut worlds: Vec<World> = match &args.worlds {
        None if args.generated.is_some() || args.world.world.is_some() => Vec::new(),
        None => World::builtin_names()
            .iter()
            .map(|n| load_world(Some(n)))
            .collect::<Result<_, _>>()?,
        Some(list) => list
            .iter()
            .map(|n| load_world(Some(n)))
            .collect::<Result<_, _>>()?,
    };
    if args.world.world.is_some() {
        worlds.push(args.world.load()?);
    }
    if let Some(n) = args.generated {
        worlds.extend(generated_worlds(&args, n)?);
    }
    if worlds.is_empty() {
        return Err(CliError::bad("--worlds: no world given"));
    }
    let policies: Vec<PolicyKind> = match &args.policies {
        None => PolicyKind::ALL.to_vec(),
        Some(list) => list
            .iter()
            .map(|p| parse_policy(p))
            .collect::<Result<_, _>>()?,
    };
    if args.seeds == 0 {
        return Err(CliError::bad("--seeds: must be at least 1"));
    }
    let mut params = load_params(args.params.as_deref())?;
    args.sensor
        .parse::<eval::explore::SensorMode>()
        .map_err(|e| CliError::bad(format!("--sensor: {e}")))?
        .apply(&mut params);
    if let Some(m) = args.max_steps {
        if m == 0 {
            return Err(CliError::bad("--max-steps: must be at least 1"));
        }
        params.core.max_steps = Some(m);
    }
    // The overrides are checked too, before anything is written.
    params.validate()?;
    prepare_out_dir(&args.out)?;
    let seeds: Vec<u64> = (0..args.seeds).collect();
    let started = Instant::now();
    // A failed run is reported (and makes the command exit 1 at the end), not a reason
    // to throw away the others.
    let (runs, failures) = run_bench_all(&worlds, &policies, &seeds, &params);

    let mut groups = Vec::new();
    for p in &policies {
        let mut names: Vec<String> = Vec::new();
        for w in &worlds {
            let g = group_of(&w.name);
            if !names.contains(&g) {
                names.push(g);
            }
        }
        for w in names.into_iter().chain(["all".to_string()]) {
            let g: Vec<&BenchRun> = runs
                .iter()
                .filter(|r| r.policy == p.name() && (w == "all" || group_of(&r.world) == w))
                .collect();
            if g.is_empty() {
                continue;
            }
            groups.push(Group {
                policy: p.name().into(),
                world: w.clone(),
                runs: g.len(),
                path_length: mean(g.iter().map(|r| r.path_length)),
                collisions: g.iter().map(|r| r.collisions).sum(),
                audited_collisions: g.iter().map(|r| r.audited_collisions).sum(),
                landmarks_observed_fraction: mean(
                    g.iter()
                        .map(|r| r.landmarks_observed as f64 / r.landmarks_total.max(1) as f64),
                ),
                reachable_seen_median: median(
                    &g.iter()
                        .map(|r| r.reachable_seen_fraction)
                        .collect::<Vec<_>>(),
                )
                .unwrap_or(0.0),
                reachable_seen_min: g
                    .iter()
                    .map(|r| r.reachable_seen_fraction)
                    .fold(f64::INFINITY, f64::min),
                triplets_observed: mean(g.iter().map(|r| r.triplets_observed as f64)),
                observed_accuracy: mean(g.iter().map(|r| r.observed_accuracy)),
                map_accuracy: mean(g.iter().map(|r| r.map_accuracy)),
                mean_isc: mean(g.iter().map(|r| r.mean_isc)),
                planning_median_ms: median(
                    &g.iter().map(|r| r.planning_median_ms).collect::<Vec<_>>(),
                )
                .unwrap_or(0.0),
                observed_scores: eval::record::SourceScore::pool(g.iter().map(|r| &r.observed)),
                composed_scores: eval::record::SourceScore::pool(g.iter().map(|r| &r.composed)),
                metric_scores: eval::record::SourceScore::pool(g.iter().map(|r| &r.metric)),
                fused_scores: eval::record::SourceScore::pool(g.iter().map(|r| &r.fused)),
                predicted_scores: eval::record::SourceScore::pool(g.iter().map(|r| &r.predicted)),
                anchor_metric_only: eval::record::SourceScore::pool(
                    g.iter().map(|r| &r.anchor_metric_only),
                ),
                anchor_composition_only: eval::record::SourceScore::pool(
                    g.iter().map(|r| &r.anchor_composition_only),
                ),
            });
        }
    }
    let mut ratios = Vec::new();
    for n in runs.iter().filter(|r| r.policy == "nbv") {
        if let Some(f) = runs
            .iter()
            .find(|r| r.policy == "frontier" && r.world == n.world && r.seed == n.seed)
        {
            let l = n.path_length.min(f.path_length);
            ratios.push(Ratio {
                world: n.world.clone(),
                seed: n.seed,
                path_length: l,
                isc_nbv: n.isc_at(l),
                isc_frontier: f.isc_at(l),
                ratio: isc_ratio_at_equal_length(n, f),
            });
        }
    }
    let finite: Vec<f64> = ratios.iter().filter_map(|r| r.ratio).collect();
    let nbv_planning: Vec<f64> = runs
        .iter()
        .filter(|r| r.policy == "nbv")
        .map(|r| r.planning_median_ms)
        .collect();

    let mut table = String::new();
    for f in &failures {
        table.push_str(&format!(
            "FAILED: {} / {} / seed {}: {}\n",
            f.world, f.policy, f.seed, f.error
        ));
    }
    table.push_str(&format!(
        "qexplore bench explore — {} world(s) × {} seed(s), machine: {}\n\n",
        worlds.len(),
        args.seeds,
        machine()
    ));
    table.push_str("| policy | world | runs | path (m) | collisions (audited) | landmarks seen | of reachable: median (min) | observed triplets | observed acc. | map acc. | mean ISC | planning median (ms) |\n");
    table.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for g in &groups {
        table.push_str(&format!(
            "| {} | {} | {} | {:.1} | {} ({}) | {:.0}% | {:.3} ({:.3}) | {:.0} | {:.3} | {:.3} | {:.3} | {:.1} |\n",
            g.policy,
            g.world,
            g.runs,
            g.path_length,
            g.collisions,
            g.audited_collisions,
            100.0 * g.landmarks_observed_fraction,
            g.reachable_seen_median,
            g.reachable_seen_min,
            g.triplets_observed,
            g.observed_accuracy,
            g.map_accuracy,
            g.mean_isc,
            g.planning_median_ms
        ));
    }
    table.push_str(&format!("\nProper scores per source (pooled over the runs; Brier: uniform = 0.95; ECE over 10 bins of the top probability; sensor {}): triplets / accuracy / Brier / ECE\n\n| policy | world | observed | composed | metric | fused |\n|---|---|---|---|---|---|\n", args.sensor));
    let cell = |s: &eval::record::SourceScore| {
        format!(
            "{} / {:.3} / {:.3} / {:.3}",
            s.triplets, s.accuracy, s.brier, s.ece
        )
    };
    for g in &groups {
        table.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            g.policy,
            g.world,
            cell(&g.observed_scores),
            cell(&g.composed_scores),
            cell(&g.metric_scores),
            cell(&g.fused_scores)
        ));
    }
    table.push_str("\nPredicted (not observed) triplets of the same maps: the configured map beside the anchors (triplets / accuracy / Brier / ECE):\n\n| policy | world | configured | metric only | composition only |\n|---|---|---|---|---|\n");
    for g in &groups {
        table.push_str(&format!(
            "| {} | {} | {} | {} | {} |\n",
            g.policy,
            g.world,
            cell(&g.predicted_scores),
            cell(&g.anchor_metric_only),
            cell(&g.anchor_composition_only)
        ));
    }
    if !ratios.is_empty() {
        table.push_str("\nnbv / frontier mean ISC at equal path length:\n\n| world | seed | length (m) | ISC nbv | ISC frontier | ratio |\n|---|---|---|---|---|---|\n");
        for r in &ratios {
            table.push_str(&format!(
                "| {} | {} | {:.1} | {:.3} | {:.3} | {} |\n",
                r.world,
                r.seed,
                r.path_length,
                r.isc_nbv,
                r.isc_frontier,
                r.ratio.map_or("n/a".into(), |x| format!("{x:.2}"))
            ));
        }
        table.push_str(&format!(
            "\nmedian ratio: {}\n",
            median(&finite).map_or("n/a".into(), |x| format!("{x:.2}"))
        ));
    }
    let series = mean_curves(&runs, &policies, 60);
    let svg = bench_svg(
        &series,
        &format!(
            "mean over {} world(s) × {} seed(s)",
            worlds.len(),
            args.seeds
        ),
    )
    .map_err(|e| CliError::Internal(e.into()))?;
    let reliability: Vec<(String, eval::record::SourceScore, eval::record::SourceScore)> = groups
        .iter()
        .filter(|g| g.world == "all")
        .map(|g| (g.policy.clone(), g.observed_scores, g.predicted_scores))
        .collect();
    let reliability_svg =
        eval::plot::reliability_svg(&reliability).map_err(|e| CliError::Internal(e.into()))?;
    let out = Output {
        seeds: args.seeds,
        worlds: worlds.iter().map(|w| w.name.clone()).collect(),
        policies: policies.iter().map(|p| p.name().to_string()).collect(),
        groups,
        nbv_vs_frontier_median_ratio: median(&finite),
        nbv_vs_frontier: ratios,
        planning_median_ms_all_nbv: median(&nbv_planning),
        runs,
        failures: failures.clone(),
        machine: machine(),
        elapsed_ms: started.elapsed().as_secs_f64() * 1000.0,
    };
    let json = serde_json::to_vec_pretty(&out).map_err(|e| CliError::Internal(e.into()))?;
    write_outputs(
        &args.out,
        &[
            ("bench_explore.md", table.clone().into_bytes()),
            ("bench_explore.svg", svg.into_bytes()),
            ("bench_reliability.svg", reliability_svg.into_bytes()),
            ("bench_explore.json", json),
        ],
    )?;
    eprint!("{table}");
    emit_json(&out)?;
    if let Some(f) = failures.first() {
        return Err(CliError::Internal(anyhow::anyhow!(
            "{} run(s) failed; first: {} / {} / seed {}: {}",
            failures.len(),
            f.world,
            f.policy,
            f.seed,
            f.error
        )));
    }
    Ok(())
}
