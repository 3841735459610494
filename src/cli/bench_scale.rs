//! `qexplore bench scale`: exploration cost and map quality against the number of
//! landmarks (`eval::scale`). Generated worlds of each kind at each landmark count, a
//! fixed density and a fixed decision budget, policy nbv, each run in a process of its
//! own, one after the other (so that each run's peak memory is its own). With
//! `--dense-up-to N` the counts up to N are also run with the frontier policy twice, with the default (local) graph and with the
//! seed's dense triplet graph (`qualmap.dense`, no incremental propagation): frontier does
//! not read the map, so both see the same run and their map quality differs only by the
//! graph.
//! Prints one JSON document on stdout; writes `DIR/bench_scale.json`,
//! `DIR/bench_scale.md` (the table, also on stderr) and `DIR/bench_scale.svg` (decision
//! time and memory against n, log axes, with the fitted exponents).

use std::path::PathBuf;

use super::explore::{load_params, prepare_out_dir};
use super::{CliError, CliResult, emit_json};
use eval::plot::{ScaleSeries, scale_svg};
use eval::scale::{ScaleRun, fit_exponent, run_scale, world_for};
use eval::worldgen::WorldKind;
use serde::Serialize;

/// Arguments of this subcommand.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Kinds of generated worlds.
    #[arg(long, value_delimiter = ',', default_value = "open,clutter")]
    pub kinds: Vec<String>,
    /// Landmark counts.
    #[arg(long, value_delimiter = ',', default_value = "15,30,60,100,200")]
    pub landmarks: Vec<usize>,
    /// Free area per landmark (m²).
    #[arg(long, default_value_t = 10.0)]
    pub density: f64,
    /// Planning decisions per run.
    #[arg(long, default_value_t = 40)]
    pub decisions: usize,
    /// Run seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// World seed of the generated worlds.
    #[arg(long, default_value_t = 100)]
    pub world_seed: u64,
    /// Canonical triplets sampled to score each map.
    #[arg(long, default_value_t = 2000)]
    pub sample: usize,
    /// Also run the counts up to this with the dense triplet graph (0: never).
    #[arg(long, default_value_t = 30)]
    pub dense_up_to: usize,
    /// Worker threads (0: rayon's default, one per core; 1: single-threaded figures).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// JSON file of exploration parameters (`eval::explore::ExploreParams`).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "qexplore-out/bench-scale")]
    pub out: PathBuf,
    /// Internal: run the one row `GRAPH:POLICY` (`local:nbv`, `local:frontier`,
    /// `dense:frontier`) of the one kind and count given, print its JSON and write
    /// nothing. The command runs every row this way, in a process of its own, so that
    /// each row's peak memory is its own.
    #[arg(long, hide = true)]
    pub row: Option<String>,
}

#[derive(Serialize)]
struct Row {
    mode: &'static str,
    #[serde(flatten)]
    run: ScaleRun,
}

#[derive(Serialize)]
struct Fit {
    kind: String,
    /// Exponent of the decision median in n over 30 ≤ n ≤ 200.
    decision_median: Option<f64>,
    /// Exponent of the decision max.
    decision_max: Option<f64>,
    /// Exponent of the peak memory.
    memory: Option<f64>,
}

#[derive(Serialize)]
struct Report {
    density: f64,
    decisions: usize,
    threads: usize,
    sample: usize,
    rows: Vec<Row>,
    fits: Vec<Fit>,
    machine: String,
}

/// Run the subcommand.
pub fn run(args: Args) -> CliResult {
    let kinds: Vec<WorldKind> = args
        .kinds
        .iter()
        .map(|k| {
            k.parse::<WorldKind>()
                .map_err(|e| CliError::bad(format!("--kinds: {e}")))
        })
        .collect::<Result<_, _>>()?;
    if args.landmarks.is_empty() || args.landmarks.iter().any(|&n| !(4..=500).contains(&n)) {
        return Err(CliError::bad("--landmarks: each count must be in 4..=500"));
    }
    if !(args.density.is_finite() && (1.0..=1000.0).contains(&args.density)) {
        return Err(CliError::bad(
            "--density: must be in [1, 1000] m² per landmark",
        ));
    }
    if !(1..=10_000).contains(&args.decisions) {
        return Err(CliError::bad("--decisions: must be in 1..=10000"));
    }
    if args.sample == 0 || args.sample > 1_000_000 {
        return Err(CliError::bad("--sample: must be in 1..=1000000"));
    }
    if args.threads > 256 {
        return Err(CliError::bad("--threads: at most 256"));
    }
    let mut params = load_params(args.params.as_deref())?;
    params.core.max_steps = Some(args.decisions);
    let mut dense = params.clone();
    dense.core.qualmap.dense = true;
    dense.core.qualmap.incremental = false;
    for p in [&params, &dense] {
        p.validate()
            .map_err(|e| CliError::bad(format!("parameters: {e}")))?;
    }
    // Worlds first: a bad combination is an input fault, before any run.
    let mut worlds = Vec::new();
    for &kind in &kinds {
        for &n in &args.landmarks {
            let w = world_for(kind, n, args.world_seed, args.density)
                .map_err(|e| CliError::bad(format!("--landmarks {n} ({}): {e}", kind.name())))?;
            worlds.push((kind, n, w));
        }
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .map_err(|e| CliError::Internal(anyhow::anyhow!("thread pool: {e}")))?;
    if let Some(row) = &args.row {
        use eval::explore::PolicyKind;
        let (graph, policy) = row
            .split_once(':')
            .ok_or_else(|| CliError::bad("--row: expected GRAPH:POLICY"))?;
        let policy: PolicyKind = policy
            .parse()
            .map_err(|e| CliError::bad(format!("--row: {e}")))?;
        let p = match graph {
            "local" => &params,
            "dense" => &dense,
            other => return Err(CliError::bad(format!("--row: unknown graph `{other}`"))),
        };
        let [(kind, _, world)] = worlds.as_slice() else {
            return Err(CliError::bad("--row needs exactly one kind and one count"));
        };
        let r = pool
            .install(|| run_scale(world, *kind, policy, p, args.seed, args.sample))
            .map_err(|e| CliError::Internal(anyhow::anyhow!("{e}")))?;
        return emit_json(&r);
    }
    prepare_out_dir(&args.out)?;
    let exe = std::env::current_exe()
        .map_err(|e| CliError::Internal(anyhow::anyhow!("locating the executable: {e}")))?;
    // One row in a process of its own (so that its peak memory is its own).
    let run_row =
        |kind: WorldKind, n: usize, graph: &str, policy: &str| -> Result<ScaleRun, CliError> {
            let mut cmd = std::process::Command::new(&exe);
            cmd.args(["bench", "scale", "--kinds", kind.name()])
                .args(["--landmarks", &n.to_string()])
                .args(["--density", &args.density.to_string()])
                .args(["--decisions", &args.decisions.to_string()])
                .args(["--seed", &args.seed.to_string()])
                .args(["--world-seed", &args.world_seed.to_string()])
                .args(["--sample", &args.sample.to_string()])
                .args(["--threads", &args.threads.to_string()])
                .args(["--row", &format!("{graph}:{policy}")]);
            if let Some(p) = &args.params {
                cmd.arg("--params").arg(p);
            }
            let out = cmd
                .output()
                .map_err(|e| CliError::Internal(anyhow::anyhow!("running a row: {e}")))?;
            if !out.status.success() {
                return Err(CliError::Internal(anyhow::anyhow!(
                    "{} n={n} {graph}:{policy}: {}",
                    kind.name(),
                    String::from_utf8_lossy(&out.stderr).trim()
                )));
            }
            serde_json::from_slice(&out.stdout)
                .map_err(|e| CliError::Internal(anyhow::anyhow!("reading a row's output: {e}")))
        };
    let mut rows: Vec<Row> = Vec::new();
    let mut table = String::from(
        "| kind | n | graph | policy | decisions | decision median (ms) | max (ms) | peak memory (MB) | wall (s) | seen | kept triplets | observed | observed acc | sample acc | sample Brier | answered |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (kind, n, _) in &worlds {
        let mut modes: Vec<(&'static str, &'static str)> = vec![("local", "nbv")];
        if *n <= args.dense_up_to {
            // The frontier policy does not read the qualitative map: both graphs see the
            // same run, so their quality differs only by the graph.
            modes.push(("local", "frontier"));
            modes.push(("dense", "frontier"));
        }
        for (mode, policy) in modes {
            let r = run_row(*kind, *n, mode, policy)?;
            let line = format!(
                "| {} | {} | {} | {} | {} | {:.1} | {:.1} | {} | {:.1} | {} | {} | {} | {:.3} | {:.3} | {:.3} | {}/{} |\n",
                r.kind,
                r.n,
                mode,
                r.policy,
                r.decisions,
                r.decision_median_ms,
                r.decision_max_ms,
                r.peak_memory_mb.map_or("-".into(), |m| if r.peak_reset {
                    format!("{m:.0}")
                } else {
                    format!("≤ {m:.0}")
                }),
                r.wall_s,
                r.landmarks_seen,
                r.kept_triplets,
                r.observed_triplets,
                r.observed_accuracy,
                r.accuracy,
                r.brier,
                r.sample_answered,
                r.sample,
            );
            eprint!("{line}");
            table.push_str(&line);
            rows.push(Row { mode, run: r });
        }
    }
    let mut fits = Vec::new();
    let mut time_series = Vec::new();
    let mut mem_series = Vec::new();
    let mut title = String::from("bench scale (nbv, local graph):");
    for &kind in &kinds {
        let local: Vec<&ScaleRun> = rows
            .iter()
            .filter(|r| r.mode == "local" && r.run.policy == "nbv" && r.run.kind == kind.name())
            .map(|r| &r.run)
            .collect();
        let pts = |f: &dyn Fn(&ScaleRun) -> f64| -> Vec<(f64, f64)> {
            local
                .iter()
                .filter(|r| (30..=200).contains(&r.n))
                .map(|r| (r.n as f64, f(r)))
                .collect()
        };
        let fit = Fit {
            kind: kind.name().to_string(),
            decision_median: fit_exponent(&pts(&|r| r.decision_median_ms)),
            decision_max: fit_exponent(&pts(&|r| r.decision_max_ms)),
            // Only peaks measured per run have a growth rate.
            memory: if local.iter().all(|r| r.peak_reset) {
                fit_exponent(&pts(&|r| r.peak_memory_mb.unwrap_or(0.0)))
            } else {
                None
            },
        };
        let show = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2}"));
        title.push_str(&format!(
            " {} time n^{} mem n^{};",
            kind.name(),
            show(fit.decision_median),
            show(fit.memory)
        ));
        let all = |f: &dyn Fn(&ScaleRun) -> f64| -> Vec<(f64, f64)> {
            local.iter().map(|r| (r.n as f64, f(r))).collect()
        };
        time_series.push(ScaleSeries {
            name: format!("{} median", kind.name()),
            points: all(&|r| r.decision_median_ms),
        });
        time_series.push(ScaleSeries {
            name: format!("{} max", kind.name()),
            points: all(&|r| r.decision_max_ms),
        });
        mem_series.push(ScaleSeries {
            name: kind.name().to_string(),
            points: all(&|r| r.peak_memory_mb.unwrap_or(0.0)),
        });
        fits.push(fit);
    }
    table.push_str("\nFitted exponents (30 ≤ n ≤ 200):");
    for f in &fits {
        table.push_str(&format!(
            " {}: decision median {}, max {}, memory {};",
            f.kind,
            f.decision_median.map_or("-".into(), |v| format!("{v:.2}")),
            f.decision_max.map_or("-".into(), |v| format!("{v:.2}")),
            f.memory.map_or("-".into(), |v| format!("{v:.2}")),
        ));
    }
    table.push('\n');
    eprintln!("{}", table.lines().last().unwrap_or_default());
    let svg = scale_svg(&time_series, &mem_series, title.trim_end_matches(';'))
        .map_err(|e| CliError::Internal(anyhow::anyhow!("{e}")))?;
    let report = Report {
        density: args.density,
        decisions: args.decisions,
        threads: pool.current_num_threads(),
        sample: args.sample,
        rows,
        fits,
        machine: super::bench_explore::machine(),
    };
    let write = |name: &str, text: &str| {
        std::fs::write(args.out.join(name), text)
            .map_err(|e| CliError::Internal(anyhow::anyhow!("writing {name}: {e}")))
    };
    write("bench_scale.md", &table)?;
    write("bench_scale.svg", &svg)?;
    write(
        "bench_scale.json",
        &serde_json::to_string_pretty(&report)
            .map_err(|e| CliError::Internal(anyhow::anyhow!("{e}")))?,
    )?;
    emit_json(&report)
}
