//! `qexplore bench propagation [--seed N]`: approximate propagation methods against the
//! exact marginals on random small triplet graphs, plus scaling tables.
//!
//! Graphs: 8–16 random ordered triplets of 4 landmarks at random positions, each observed
//! with probability 0.4 by an estimate peaked at its true state. Statistics cover the
//! triplets that belong to at least one factor (`nodes_compared`): `max_abs` per graph
//! (largest |P_exact − P_method| over its triplets and states), `kl` = KL(exact ‖ method)
//! per triplet (`kl_unobserved`: unobserved triplets only), `argmax_agree` the fraction of
//! triplets whose most probable state matches, `ms` the median time per graph.

use std::time::Instant;

use qmap::edc::NUM_STATES;
use qmap::graph::{Method, TripletGraph, TripletId};
use qmap::graph_bench::{self, Peak, RandomGraph};
use qmap::propagate::{BpParams, ExactParams, exact_cost, kl_divergence};
use qmap::stats::{QuantileRule, quantiles_in_place};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::Serialize;
use std::collections::BTreeMap;

use super::{CliError, CliResult, emit_json};

/// Arguments of `qexplore bench propagation`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Seed of the random graphs.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of random graphs compared against exact.
    #[arg(long, default_value_t = 40)]
    pub graphs: usize,
    /// Largest landmark count of the greedy scaling table (all ordered triplets).
    #[arg(long, default_value_t = 15)]
    pub max_landmarks: u32,
    /// Largest 4-landmark graph (in ordered triplets) of the exact timing table.
    #[arg(long, default_value_t = 22)]
    pub max_exact_nodes: usize,
    /// Loopy BP damping (new = (1−λ)·computed + λ·old).
    #[arg(long, default_value_t = BpParams::default().damping)]
    pub bp_damping: f64,
    /// Loopy BP iteration cap.
    #[arg(long, default_value_t = BpParams::default().max_iters)]
    pub bp_iters: usize,
}

#[derive(Serialize)]
struct MethodStats {
    max_abs: [f64; 3],
    kl: [f64; 3],
    kl_unobserved: [f64; 3],
    argmax_agree: f64,
    ms: f64,
}

#[derive(Serialize)]
struct ScalingRow {
    landmarks: u32,
    nodes: usize,
    factors: usize,
    observed: usize,
    greedy_ms: f64,
    decay_ms: f64,
}

#[derive(Serialize)]
struct ExactRow {
    landmarks: u32,
    nodes: usize,
    factors: usize,
    largest_cluster_vars: usize,
    exact_ms: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    refused: Option<String>,
}

#[derive(Serialize)]
struct Out {
    seed: u64,
    graphs: usize,
    nodes_compared: usize,
    methods: BTreeMap<String, MethodStats>,
    exact_ms: f64,
    scaling: Vec<ScalingRow>,
    exact_scaling: Vec<ExactRow>,
}

/// Median, p90 and maximum (nearest order statistic; sorts `v`; zeros when empty).
fn pct(v: &mut [f64]) -> [f64; 3] {
    quantiles_in_place(v, [0.5, 0.9, 1.0], QuantileRule::Nearest).unwrap_or([0.0; 3])
}

fn median(v: &mut [f64]) -> f64 {
    pct(v)[0]
}

/// A bench graph over landmarks `1..=l` with `nodes` random ordered triplets, each
/// observed with probability `p_obs` (noise 0.3, a peak drawn in [0.5, 3) per observation).
fn random_graph(rng: &mut ChaCha8Rng, l: u32, nodes: usize, p_obs: f64) -> TripletGraph {
    graph_bench::random_graph(
        rng,
        &RandomGraph {
            landmarks: l,
            nodes,
            p_obs,
            noise: 0.3,
            peak: Peak::Uniform(0.5, 3.0),
        },
    )
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Run the subcommand.
pub fn run(args: Args) -> CliResult {
    if args.graphs == 0 {
        return Err(CliError::bad("--graphs must be at least 1"));
    }
    if !(4..=30).contains(&args.max_landmarks) {
        return Err(CliError::bad("--max-landmarks must be in 4..=30"));
    }
    if !(0.0..1.0).contains(&args.bp_damping) || args.bp_iters == 0 {
        return Err(CliError::bad(
            "--bp-damping must be in [0, 1) and --bp-iters at least 1",
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let exact_params = ExactParams::default();
    let methods: [(&str, Method); 2] = [
        ("greedy", Method::Greedy),
        (
            "bp",
            Method::LoopyBp(BpParams {
                damping: args.bp_damping,
                max_iters: args.bp_iters,
                ..BpParams::default()
            }),
        ),
    ];
    struct Acc {
        max_abs: Vec<f64>,
        kl: Vec<f64>,
        kl_un: Vec<f64>,
        agree: usize,
        ms: Vec<f64>,
    }
    let mut accs: Vec<Acc> = methods
        .iter()
        .map(|_| Acc {
            max_abs: Vec::new(),
            kl: Vec::new(),
            kl_un: Vec::new(),
            agree: 0,
            ms: Vec::new(),
        })
        .collect();
    let mut exact_ms = Vec::new();
    let mut compared = 0usize;
    let mut done = 0usize;
    let mut attempts = 0usize;
    while done < args.graphs {
        attempts += 1;
        if attempts > args.graphs * 20 {
            return Err(CliError::Internal(anyhow::anyhow!(
                "could not draw enough consistent random graphs"
            )));
        }
        let nodes = rng.random_range(8..=16);
        let g = random_graph(&mut rng, 4, nodes, 0.4);
        if g.num_factors() == 0 {
            continue;
        }
        let t = Instant::now();
        let ex = match g.propagate(&Method::Exact(exact_params)) {
            Ok(e) => e,
            Err(_) => continue, // inconsistent or too large: draw another
        };
        exact_ms.push(ms_since(t));
        done += 1;
        // only triplets in some factor: the others are the same under every method
        let in_factor: std::collections::HashSet<TripletId> = g
            .factors()
            .into_iter()
            .flat_map(|(a, b, c)| [a, b, c])
            .collect();
        let cmp: Vec<usize> = (0..ex.ids.len())
            .filter(|&v| in_factor.contains(&ex.ids[v]))
            .collect();
        compared += cmp.len();
        for (acc, (_, m)) in accs.iter_mut().zip(&methods) {
            let t = Instant::now();
            let ap = g
                .propagate(m)
                .map_err(|e| CliError::Internal(anyhow::anyhow!(e)))?;
            acc.ms.push(ms_since(t));
            let mut worst: f64 = 0.0;
            for &v in &cmp {
                let (pe, pa) = (ex.dists[v].probs(), ap.dists[v].probs());
                for k in 0..NUM_STATES {
                    worst = worst.max((pe[k] - pa[k]).abs());
                }
                let kl = kl_divergence(pe, pa);
                acc.kl.push(kl);
                if !ex.observed[v] {
                    acc.kl_un.push(kl);
                }
                if ex.dists[v].argmax() == ap.dists[v].argmax() {
                    acc.agree += 1;
                }
            }
            acc.max_abs.push(worst);
        }
    }
    let mut out_methods = BTreeMap::new();
    for (acc, (name, _)) in accs.iter_mut().zip(&methods) {
        out_methods.insert(
            name.to_string(),
            MethodStats {
                max_abs: pct(&mut acc.max_abs),
                kl: pct(&mut acc.kl),
                kl_unobserved: pct(&mut acc.kl_un),
                argmax_agree: acc.agree as f64 / compared.max(1) as f64,
                ms: median(&mut acc.ms),
            },
        );
    }
    // greedy / decay scaling: all ordered triplets of L landmarks, 30 % observed
    let mut scaling = Vec::new();
    let mut ls: Vec<u32> = [5, 8, 10, 12, 15, 20, 25, 30]
        .into_iter()
        .filter(|&l| l <= args.max_landmarks)
        .collect();
    if !ls.contains(&args.max_landmarks) {
        ls.push(args.max_landmarks);
    }
    for l in ls {
        let n = (l * (l - 1) * (l - 2)) as usize;
        let g = random_graph(&mut rng, l, n, 0.3);
        let observed = g
            .node_ids()
            .iter()
            .filter(|&&id| matches!(g.estimate(id), Ok(Some(_))))
            .count();
        let mut gms = Vec::new();
        let mut dms = Vec::new();
        for _ in 0..3 {
            let t = Instant::now();
            g.propagate(&Method::Greedy)
                .map_err(|e| CliError::Internal(anyhow::anyhow!(e)))?;
            gms.push(ms_since(t));
            let t = Instant::now();
            g.decay(0.5, &[])
                .map_err(|e| CliError::Internal(anyhow::anyhow!(e)))?;
            dms.push(ms_since(t));
        }
        scaling.push(ScalingRow {
            landmarks: l,
            nodes: g.num_nodes(),
            factors: g.num_factors(),
            observed,
            greedy_ms: median(&mut gms),
            decay_ms: median(&mut dms),
        });
    }
    // exact on 4-landmark graphs of growing size (the GTSAM comparison: 20 nodes)
    let mut exact_scaling = Vec::new();
    for nodes in [8usize, 12, 16, 18, 20, 22, 24]
        .into_iter()
        .filter(|&k| k <= args.max_exact_nodes)
    {
        for _ in 0..3 {
            let g = random_graph(&mut rng, 4, nodes, 0.4);
            let m = g
                .model()
                .map_err(|e| CliError::Internal(anyhow::anyhow!(e)))?;
            let big = ExactParams {
                max_factor_entries: u64::MAX,
                max_cluster_entries: u64::MAX,
            };
            let (w, _) = exact_cost(&m, &big).unwrap_or((0, 0));
            let t = Instant::now();
            let r = g.propagate(&Method::Exact(exact_params));
            let ms = ms_since(t);
            exact_scaling.push(ExactRow {
                landmarks: 4,
                nodes: g.num_nodes(),
                factors: g.num_factors(),
                largest_cluster_vars: w,
                exact_ms: r.as_ref().ok().map(|_| ms),
                refused: r.as_ref().err().map(|e| e.to_string()),
            });
        }
    }
    emit_json(&Out {
        seed: args.seed,
        graphs: args.graphs,
        nodes_compared: compared,
        methods: out_methods,
        exact_ms: median(&mut exact_ms),
        scaling,
        exact_scaling,
    })
}
