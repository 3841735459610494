//! `qexplore propagate --graph FILE [--method exact|greedy|bp]`.

use std::collections::HashSet;
use std::path::PathBuf;

use qmap::dist::Dist;
use qmap::graph::{GraphParams, Method, TripletGraph, TripletId};
use qmap::propagate::{BpParams, ExactParams};
use serde::{Deserialize, Serialize};

use super::{CliError, CliResult, emit_json, parse_json, read_file};

/// Propagation method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MethodArg {
    /// Exact marginals by variable elimination (refuses graphs too large).
    Exact,
    /// The seed's ISC-ordered greedy single pass.
    Greedy,
    /// Damped loopy belief propagation.
    Bp,
}

/// Arguments of `qexplore propagate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Graph file: {"nodes": [{"id": [a,b,c], "prior": [20] | null}], "factors": [...]}.
    #[arg(long)]
    pub graph: PathBuf,
    /// Method.
    #[arg(long, value_enum, default_value_t = MethodArg::Greedy)]
    pub method: MethodArg,
    /// Largest intermediate factor exact elimination may build, in entries.
    #[arg(long, default_value_t = ExactParams::default().max_factor_entries)]
    pub max_factor_entries: u64,
    /// Largest cluster exact elimination may enumerate, in joint assignments.
    #[arg(long, default_value_t = ExactParams::default().max_cluster_entries)]
    pub max_cluster_entries: u64,
}

/// One node of the input file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct NodeIn {
    id: Vec<u32>,
    #[serde(default)]
    prior: Option<Vec<f64>>,
}

/// One factor of the input file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FactorIn {
    p1: Vec<u32>,
    p2: Vec<u32>,
    t: Vec<u32>,
}

/// The input file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GraphIn {
    nodes: Vec<NodeIn>,
    #[serde(default)]
    factors: Option<Vec<FactorIn>>,
}

#[derive(Serialize)]
struct MarginalOut {
    id: TripletId,
    p: Vec<f64>,
}

#[derive(Serialize)]
struct Out {
    method: &'static str,
    marginals: Vec<MarginalOut>,
    order: Vec<TripletId>,
    nodes: usize,
    factors: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    iterations: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    converged: Option<bool>,
    elapsed_ms: f64,
}

fn triplet(v: &[u32], field: &str) -> Result<TripletId, CliError> {
    if v.len() != 3 {
        return Err(CliError::bad(format!(
            "{field} must be three landmark ids [a, b, c], got {} values",
            v.len()
        )));
    }
    let id = [v[0], v[1], v[2]];
    if id[0] == id[1] || id[0] == id[2] || id[1] == id[2] {
        return Err(CliError::bad(format!(
            "{field} {id:?} is degenerate: the three landmarks must be distinct"
        )));
    }
    Ok(id)
}

/// Parse and validate a graph file into a [`TripletGraph`] (exit 2 naming the fault).
pub fn load_graph(text: &str, source: &str) -> Result<TripletGraph, CliError> {
    let g: GraphIn = parse_json(text, source)?;
    let mut graph = TripletGraph::new(GraphParams {
        auto_factors: g.factors.is_none(),
        perm_links: false,
    });
    let mut seen = HashSet::new();
    for (n, node) in g.nodes.iter().enumerate() {
        let id = triplet(&node.id, &format!("nodes[{n}].id"))?;
        if !seen.insert(id) {
            return Err(CliError::bad(format!(
                "nodes[{n}].id {id:?} is listed twice"
            )));
        }
        let prior = match &node.prior {
            None => None,
            Some(p) => {
                let field = format!("nodes[{n}].prior");
                if p.len() != 20 {
                    return Err(CliError::bad(format!(
                        "{field} has {} values, expected 20",
                        p.len()
                    )));
                }
                super::check_finite(&field, p)?;
                if let Some(i) = p.iter().position(|&x| x < 0.0) {
                    return Err(CliError::bad(format!("{field}[{i}] is negative")));
                }
                let s: f64 = p.iter().sum();
                if (s - 1.0).abs() > 1e-9 {
                    return Err(CliError::bad(format!("{field} sums to {s}, not 1 (±1e-9)")));
                }
                Some(Dist::from_weights(p).map_err(|e| CliError::bad(format!("{field}: {e}")))?)
            }
        };
        graph
            .observe(id, prior)
            .map_err(|e| CliError::bad(format!("nodes[{n}]: {e}")))?;
    }
    if let Some(fs) = &g.factors {
        for (f, fac) in fs.iter().enumerate() {
            let p1 = triplet(&fac.p1, &format!("factors[{f}].p1"))?;
            let p2 = triplet(&fac.p2, &format!("factors[{f}].p2"))?;
            let t = triplet(&fac.t, &format!("factors[{f}].t"))?;
            graph
                .add_factor(p1, p2, t)
                .map_err(|e| CliError::bad(format!("factors[{f}]: {e}")))?;
        }
    }
    Ok(graph)
}

/// Run the subcommand.
pub fn run(args: Args) -> CliResult {
    let text = read_file(&args.graph)?;
    let graph = load_graph(&text, &args.graph.display().to_string())?;
    let (method, name) = match args.method {
        MethodArg::Exact => (
            Method::Exact(ExactParams {
                max_factor_entries: args.max_factor_entries,
                max_cluster_entries: args.max_cluster_entries,
            }),
            "exact",
        ),
        MethodArg::Greedy => (Method::Greedy, "greedy"),
        MethodArg::Bp => (Method::LoopyBp(BpParams::default()), "bp"),
    };
    let t0 = std::time::Instant::now();
    let out = graph.propagate(&method).map_err(|e| match e {
        qmap::error::QmapError::TooLarge { .. } | qmap::error::QmapError::Inconsistent(_) => {
            CliError::bad(format!("{}: {e}", args.graph.display()))
        }
        e => CliError::Internal(anyhow::anyhow!(e)),
    })?;
    let elapsed_ms = t0.elapsed().as_secs_f64() * 1e3;
    let is_bp = args.method == MethodArg::Bp;
    emit_json(&Out {
        method: name,
        marginals: out
            .ids
            .iter()
            .zip(&out.dists)
            .map(|(&id, d)| MarginalOut {
                id,
                p: d.probs().to_vec(),
            })
            .collect(),
        order: out.order.clone(),
        nodes: graph.num_nodes(),
        factors: graph.num_factors(),
        iterations: is_bp.then_some(out.raw.iterations),
        converged: is_bp.then_some(out.raw.converged),
        elapsed_ms,
    })
}
