//! Triplet-graph documents and their propagation.
//!
//! A graph document ([`GraphInput`]) lists nodes — a triplet id `[a, b, c]` (AB:C, three
//! distinct landmark ids) and an optional prior over the 20 EDC states — and optional
//! composition factors `(p1, p2, t)` = (AB:C, BC:D, AB:D). Without `factors`, every
//! composition factor among the listed nodes is used. The model's joint is proportional
//! to the product of the priors and, per factor, the composition table's entry
//! `T[s_p1][s_p2][s_t]`; [`propagate`] returns its marginals exactly (variable
//! elimination, refused above a size limit), by the ISC-ordered greedy pass, or by damped
//! loopy belief propagation.

use std::collections::HashSet;

use qmap::dist::Dist;
use qmap::error::QmapError;
use qmap::graph::{GraphParams, Method, TripletGraph, TripletId};
use serde::{Deserialize, Serialize};

use super::{CommandError, check_finite};

/// One node of a graph document.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeInput {
    /// Triplet id `[a, b, c]`.
    pub id: Vec<u32>,
    /// Prior over the 20 states, if observed.
    #[serde(default)]
    pub prior: Option<Vec<f64>>,
}

/// One factor of a graph document.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FactorInput {
    /// AB:C.
    pub p1: Vec<u32>,
    /// BC:D.
    pub p2: Vec<u32>,
    /// AB:D.
    pub t: Vec<u32>,
}

/// A graph document: `{"nodes": [{"id", "prior"}], "factors": [{"p1", "p2", "t"}]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraphInput {
    /// Nodes.
    pub nodes: Vec<NodeInput>,
    /// Factors; `None` uses every composition factor among the nodes.
    #[serde(default)]
    pub factors: Option<Vec<FactorInput>>,
}

/// One marginal of the output document.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MarginalOutput {
    /// Triplet id.
    pub id: TripletId,
    /// Marginal over the 20 states.
    pub p: Vec<f64>,
}

/// The output document of `qexplore propagate`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PropagateOutput {
    /// Method name (`exact`, `greedy`, `bp`).
    pub method: &'static str,
    /// Marginals in node order.
    pub marginals: Vec<MarginalOutput>,
    /// The order in which the method settled the nodes.
    pub order: Vec<TripletId>,
    /// Number of nodes.
    pub nodes: usize,
    /// Number of factors.
    pub factors: usize,
    /// Belief propagation: iterations run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iterations: Option<usize>,
    /// Belief propagation: whether it converged.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub converged: Option<bool>,
    /// Wall time of the propagation (ms).
    pub elapsed_ms: f64,
}

/// A triplet id from a list of three distinct landmark ids, named `field` on failure.
///
/// # Errors
/// [`CommandError::BadInput`] for a wrong length or two equal ids.
pub fn triplet_id(v: &[u32], field: &str) -> Result<TripletId, CommandError> {
    if v.len() != 3 {
        return Err(CommandError::bad(format!(
            "{field} must be three landmark ids [a, b, c], got {} values",
            v.len()
        )));
    }
    let id = [v[0], v[1], v[2]];
    if id[0] == id[1] || id[0] == id[2] || id[1] == id[2] {
        return Err(CommandError::bad(format!(
            "{field} {id:?} is degenerate: the three landmarks must be distinct"
        )));
    }
    Ok(id)
}

/// A distribution given as 20 numbers: finite, non-negative, summing to 1 (±1e-9).
///
/// # Errors
/// [`CommandError::BadInput`] naming `field` and the fault.
pub fn check_distribution(field: &str, p: &[f64]) -> Result<Dist, CommandError> {
    if p.len() != 20 {
        return Err(CommandError::bad(format!(
            "{field} has {} values, expected 20",
            p.len()
        )));
    }
    check_finite(field, p)?;
    if let Some(i) = p.iter().position(|&x| x < 0.0) {
        return Err(CommandError::bad(format!("{field}[{i}] is negative")));
    }
    let s: f64 = p.iter().sum();
    if (s - 1.0).abs() > 1e-9 {
        return Err(CommandError::bad(format!(
            "{field} sums to {s}, not 1 (±1e-9)"
        )));
    }
    Dist::from_weights(p).map_err(|e| CommandError::bad(format!("{field}: {e}")))
}

/// Validate a graph document into a [`TripletGraph`]. `O(nodes + factors)`.
///
/// # Errors
/// [`CommandError::BadInput`] naming the node or factor at fault.
pub fn build_graph(g: &GraphInput) -> Result<TripletGraph, CommandError> {
    let mut graph = TripletGraph::new(GraphParams {
        auto_factors: g.factors.is_none(),
        perm_links: false,
    });
    let mut seen = HashSet::new();
    for (n, node) in g.nodes.iter().enumerate() {
        let id = triplet_id(&node.id, &format!("nodes[{n}].id"))?;
        if !seen.insert(id) {
            return Err(CommandError::bad(format!(
                "nodes[{n}].id {id:?} is listed twice"
            )));
        }
        let prior = match &node.prior {
            None => None,
            Some(p) => Some(check_distribution(&format!("nodes[{n}].prior"), p)?),
        };
        graph
            .observe(id, prior)
            .map_err(|e| CommandError::bad(format!("nodes[{n}]: {e}")))?;
    }
    if let Some(fs) = &g.factors {
        for (f, fac) in fs.iter().enumerate() {
            let p1 = triplet_id(&fac.p1, &format!("factors[{f}].p1"))?;
            let p2 = triplet_id(&fac.p2, &format!("factors[{f}].p2"))?;
            let t = triplet_id(&fac.t, &format!("factors[{f}].t"))?;
            graph
                .add_factor(p1, p2, t)
                .map_err(|e| CommandError::bad(format!("factors[{f}]: {e}")))?;
        }
    }
    Ok(graph)
}

/// Propagate `graph` with `method` (named `name` in the output); `source` names the
/// graph in the errors of a graph too large for exact elimination or inconsistent.
/// Cost: see [`TripletGraph::propagate`].
///
/// # Errors
/// [`CommandError::BadInput`] for a graph too large to eliminate exactly or with no
/// consistent assignment; [`CommandError::Internal`] for other faults.
pub fn propagate(
    graph: &TripletGraph,
    method: &Method,
    name: &'static str,
    source: &str,
) -> Result<PropagateOutput, CommandError> {
    let t0 = std::time::Instant::now();
    let out = graph.propagate(method).map_err(|e| match e {
        QmapError::TooLarge { .. } | QmapError::Inconsistent(_) => {
            CommandError::bad(format!("{source}: {e}"))
        }
        e => CommandError::Internal(e.to_string()),
    })?;
    let elapsed_ms = t0.elapsed().as_secs_f64() * 1e3;
    let is_bp = matches!(method, Method::LoopyBp(_));
    Ok(PropagateOutput {
        method: name,
        marginals: out
            .ids
            .iter()
            .zip(&out.dists)
            .map(|(&id, d)| MarginalOutput {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distributions_are_checked_in_order() {
        let u = vec![0.05; 20];
        assert!(check_distribution("p", &u).is_ok());
        let e = |p: &[f64]| check_distribution("p", p).unwrap_err().to_string();
        assert_eq!(e(&u[..19]), "p has 19 values, expected 20");
        let mut nan = u.clone();
        nan[2] = f64::NAN;
        assert_eq!(e(&nan), "p[2] is not a finite number");
        let mut neg = u.clone();
        neg[1] = -0.05;
        neg[3] = 0.15;
        assert_eq!(e(&neg), "p[1] is negative");
        assert!(e(&[0.1; 20]).starts_with("p sums to 2"));
    }

    #[test]
    fn graphs_name_the_faulty_node() {
        let doc = |nodes: &str| -> GraphInput {
            serde_json::from_str(&format!("{{\"nodes\": {nodes}}}")).unwrap()
        };
        let err = |g: &GraphInput| build_graph(g).unwrap_err().to_string();
        assert_eq!(
            err(&doc(r#"[{"id": [1, 1, 2]}]"#)),
            "nodes[0].id [1, 1, 2] is degenerate: the three landmarks must be distinct"
        );
        assert_eq!(
            err(&doc(r#"[{"id": [1, 2, 3]}, {"id": [1, 2, 3]}]"#)),
            "nodes[1].id [1, 2, 3] is listed twice"
        );
        let g = build_graph(&doc(
            r#"[{"id": [1, 2, 3]}, {"id": [2, 3, 4]}, {"id": [1, 2, 4]}]"#,
        ))
        .unwrap();
        let out = propagate(&g, &Method::Greedy, "greedy", "g").unwrap();
        assert_eq!((out.nodes, out.factors, out.marginals.len()), (3, 1, 3));
        assert_eq!(out.iterations, None);
    }
}
