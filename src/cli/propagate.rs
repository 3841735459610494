//! `qexplore propagate --graph FILE [--method exact|greedy|bp]`.

use std::path::PathBuf;

use qexplore::commands::propagate::{GraphInput, build_graph, propagate};
use qmap::graph::{Method, TripletGraph};
use qmap::propagate::{BpParams, ExactParams};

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

/// Parse and validate a graph file into a [`TripletGraph`] (exit 2 naming the fault).
pub fn load_graph(text: &str, source: &str) -> Result<TripletGraph, CliError> {
    let g: GraphInput = parse_json(text, source)?;
    build_graph(&g).map_err(CliError::from)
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
    let out = propagate(&graph, &method, name, &args.graph.display().to_string())
        .map_err(CliError::from)?;
    emit_json(&out)
}
