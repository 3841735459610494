//! The triplet graph: ordered landmark triplets and the composition factors between them,
//! on a petgraph factor graph.
//!
//! Nodes of the petgraph graph are either triplets (`[a, b, c]` = AB:C, with an optional
//! own estimate when observed) or factors; an undirected edge joins a factor to each of
//! its triplets, weighted by the triplet's position (composition: 0 = AB:C, 1 = BC:D,
//! 2 = AB:D; permutation link: 0 = AB:C, 1 = the permuted triplet). With
//! [`GraphParams::auto_factors`] every ordered `(a, b, c, d)` of distinct landmarks whose
//! AB:C, BC:D and AB:D are all nodes gets its composition factor as soon as the last of
//! the three is added (`O(L)` hash look-ups per added node, `L` landmarks). With
//! [`GraphParams::perm_links`] each pair of orderings of the same three landmarks is
//! joined once by its permutation table.
//!
//! [`TripletGraph::model`] turns the graph into a generic [`Model`] (variable `v` = the
//! `v`-th triplet added) for the methods of [`crate::propagate`];
//! [`TripletGraph::propagate`] and [`TripletGraph::decay`] wrap that.
//!
//! ```
//! use qmap::dist::Dist;
//! use qmap::edc::State;
//! use qmap::graph::{Method, TripletGraph};
//!
//! let mut g = TripletGraph::default(); // composition factors added automatically
//! g.observe([1, 2, 3], Some(Dist::one_hot(State::new(3)?)))?;
//! g.observe([2, 3, 4], Some(Dist::one_hot(State::new(5)?)))?;
//! g.add_node([1, 2, 4])?; // completes the factor of (1, 2, 3, 4)
//! assert_eq!(g.num_factors(), 1);
//!
//! let m = g.propagate(&Method::Greedy)?;
//! let composed = m.get([1, 2, 4]).unwrap();
//! assert!(composed.isc() > 0.0);
//!
//! // composition levels (decay model, α = 0.5): two certain parents give 0.75
//! assert_eq!(g.decay(0.5, &[])?, vec![1.0, 1.0, 0.75]);
//! # Ok::<(), qmap::error::QmapError>(())
//! ```

use std::collections::{BTreeSet, HashMap, HashSet};
use std::sync::Arc;

use petgraph::graph::{NodeIndex, UnGraph};
use serde::{Deserialize, Serialize};

use crate::compose::default_table;
use crate::dist::Dist;
use crate::edc::NUM_STATES;
use crate::error::QmapError;
use crate::perm::{Perm, default_perm_tables};
use crate::propagate::{
    BpParams, ExactParams, Marginals, Model, Potential, decay, exact, greedy, loopy_bp,
};

/// A triplet id `[a, b, c]`: landmark `c` in the frame of `a → b` (AB:C).
pub type TripletId = [u32; 3];

/// Options of a [`TripletGraph`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GraphParams {
    /// Add every composition factor among present nodes automatically. Default true.
    pub auto_factors: bool,
    /// Join orderings of the same three landmarks by permutation tables. Default false.
    pub perm_links: bool,
}

impl Default for GraphParams {
    fn default() -> Self {
        GraphParams {
            auto_factors: true,
            perm_links: false,
        }
    }
}

/// A node of the petgraph factor graph.
#[derive(Debug, Clone, PartialEq)]
pub enum GNode {
    /// An ordered triplet with its variable index and optional own estimate.
    Triplet {
        /// The triplet.
        id: TripletId,
        /// Variable index (insertion order).
        var: u32,
        /// Own estimate when observed.
        estimate: Option<Dist>,
    },
    /// A composition factor over the variables (AB:C, BC:D, AB:D).
    Composition {
        /// Variable indices in factor order.
        vars: [u32; 3],
    },
    /// A permutation link between AB:C (`vars[0]`) and its permutation `perm` (`vars[1]`).
    PermLink {
        /// Variable indices.
        vars: [u32; 2],
        /// The permutation.
        perm: Perm,
    },
}

/// Which propagation method to run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Method {
    /// Exact marginals ([`crate::propagate::exact`]).
    Exact(ExactParams),
    /// The seed's greedy single pass ([`crate::propagate::greedy`]).
    Greedy,
    /// Damped loopy belief propagation ([`crate::propagate::loopy_bp`]).
    LoopyBp(BpParams),
}

/// Marginals per triplet, from [`TripletGraph::propagate`].
#[derive(Debug, Clone, PartialEq)]
pub struct TripletMarginals {
    /// Triplets in insertion order.
    pub ids: Vec<TripletId>,
    /// One distribution per triplet (uniform where nothing reached it).
    pub dists: Vec<Dist>,
    /// Whether the triplet had an own estimate.
    pub observed: Vec<bool>,
    /// Whether the triplet is observed or connected to an observed one.
    pub reached: Vec<bool>,
    /// Greedy commit order / exact elimination order (empty for loopy BP).
    pub order: Vec<TripletId>,
    /// The raw output of the generic method.
    pub raw: Marginals,
    index: HashMap<TripletId, usize>,
}

impl TripletMarginals {
    /// The marginal of one triplet. `O(1)`.
    pub fn get(&self, id: TripletId) -> Option<&Dist> {
        self.index.get(&id).map(|&v| &self.dists[v])
    }

    /// Mean ISC over all triplets (0 for an empty graph).
    pub fn mean_isc(&self) -> f64 {
        if self.dists.is_empty() {
            0.0
        } else {
            self.dists.iter().map(Dist::isc).sum::<f64>() / self.dists.len() as f64
        }
    }
}

/// The triplet graph (see the module docs).
#[derive(Debug, Clone)]
pub struct TripletGraph {
    params: GraphParams,
    graph: UnGraph<GNode, u8>,
    index: HashMap<TripletId, NodeIndex>,
    triplets: Vec<NodeIndex>,
    landmarks: BTreeSet<u32>,
    factor_keys: HashSet<[u32; 3]>,
    factors: Vec<NodeIndex>,
    link_keys: HashSet<[u32; 2]>,
    links: Vec<NodeIndex>,
    /// The composition table of the factors (`None`: the default table).
    table: Option<&'static crate::compose::CompositionTable>,
}

impl Default for TripletGraph {
    fn default() -> Self {
        TripletGraph::new(GraphParams::default())
    }
}

fn check_id(id: TripletId) -> Result<(), QmapError> {
    if id[0] == id[1] || id[0] == id[2] || id[1] == id[2] {
        Err(QmapError::DegenerateTriplet(id))
    } else {
        Ok(())
    }
}

impl TripletGraph {
    /// An empty graph.
    pub fn new(params: GraphParams) -> Self {
        TripletGraph {
            params,
            graph: UnGraph::default(),
            index: HashMap::new(),
            triplets: Vec::new(),
            landmarks: BTreeSet::new(),
            factor_keys: HashSet::new(),
            factors: Vec::new(),
            link_keys: HashSet::new(),
            links: Vec::new(),
            table: None,
        }
    }

    /// Use `table` for every composition factor from now on (`None`: the default table,
    /// [`crate::compose::default_table`]). `O(1)`.
    pub fn set_table(&mut self, table: Option<&'static crate::compose::CompositionTable>) {
        self.table = table;
    }

    /// The options.
    pub fn params(&self) -> GraphParams {
        self.params
    }

    /// Register a landmark id (returns whether it was new). Nodes add their landmarks
    /// automatically; this only matters for [`TripletGraph::add_all_triplets`].
    pub fn add_landmark(&mut self, id: u32) -> bool {
        self.landmarks.insert(id)
    }

    /// Landmark ids, ascending.
    pub fn landmarks(&self) -> impl Iterator<Item = u32> + '_ {
        self.landmarks.iter().copied()
    }

    /// Whether `id` is a node.
    pub fn contains(&self, id: TripletId) -> bool {
        self.index.contains_key(&id)
    }

    /// Number of triplet nodes.
    pub fn num_nodes(&self) -> usize {
        self.triplets.len()
    }

    /// Number of composition factors.
    pub fn num_factors(&self) -> usize {
        self.factors.len()
    }

    /// Number of permutation links.
    pub fn num_links(&self) -> usize {
        self.links.len()
    }

    /// Triplet ids in insertion (variable) order.
    pub fn node_ids(&self) -> Vec<TripletId> {
        self.triplets.iter().map(|&n| self.triplet(n).0).collect()
    }

    /// The underlying petgraph factor graph (read-only).
    pub fn petgraph(&self) -> &UnGraph<GNode, u8> {
        &self.graph
    }

    fn triplet(&self, n: NodeIndex) -> (TripletId, u32, Option<&Dist>) {
        match &self.graph[n] {
            GNode::Triplet { id, var, estimate } => (*id, *var, estimate.as_ref()),
            _ => ([0; 3], 0, None),
        }
    }

    fn var(&self, id: TripletId) -> Option<u32> {
        self.index.get(&id).map(|&n| self.triplet(n).1)
    }

    /// Add a triplet node (no-op if present) and, per the options, the factors and links
    /// it completes. Returns its variable index. `O(L)` expected.
    ///
    /// Errors: [`QmapError::DegenerateTriplet`] when two ids are equal.
    pub fn add_node(&mut self, id: TripletId) -> Result<usize, QmapError> {
        check_id(id)?;
        if let Some(v) = self.var(id) {
            return Ok(v as usize);
        }
        let var = self.triplets.len() as u32;
        let n = self.graph.add_node(GNode::Triplet {
            id,
            var,
            estimate: None,
        });
        self.index.insert(id, n);
        self.triplets.push(n);
        for l in id {
            self.landmarks.insert(l);
        }
        if self.params.auto_factors {
            let [x, y, z] = id;
            let ws: Vec<u32> = self
                .landmarks
                .iter()
                .copied()
                .filter(|w| !id.contains(w))
                .collect();
            for w in ws {
                // as p1 (A=x, B=y, C=z, D=w); as p2 (A=w, B=x, C=y, D=z); as t (A=x, B=y, C=w, D=z)
                let cands = [
                    ([x, y, z], [y, z, w], [x, y, w]),
                    ([w, x, y], [x, y, z], [w, x, z]),
                    ([x, y, w], [y, w, z], [x, y, z]),
                ];
                for (p1, p2, t) in cands {
                    if self.contains(p1) && self.contains(p2) && self.contains(t) {
                        self.insert_factor(p1, p2, t);
                    }
                }
            }
        }
        if self.params.perm_links {
            for p in Perm::ALL {
                let other = p.apply(id);
                if let Some(&on) = self.index.get(&other) {
                    let ov = self.triplet(on).1;
                    let key = [var.min(ov), var.max(ov)];
                    if self.link_keys.insert(key) {
                        // orient the link as (other, p⁻¹(other)) = (other, id)
                        let f = self.graph.add_node(GNode::PermLink {
                            vars: [ov, var],
                            perm: p.inverse(),
                        });
                        self.graph.add_edge(f, on, 0);
                        self.graph.add_edge(f, n, 1);
                        self.links.push(f);
                    }
                }
            }
        }
        Ok(var as usize)
    }

    fn insert_factor(&mut self, p1: TripletId, p2: TripletId, t: TripletId) -> bool {
        let (Some(&n1), Some(&n2), Some(&nt)) =
            (self.index.get(&p1), self.index.get(&p2), self.index.get(&t))
        else {
            return false;
        };
        let vars = [self.triplet(n1).1, self.triplet(n2).1, self.triplet(nt).1];
        if !self.factor_keys.insert(vars) {
            return false;
        }
        let f = self.graph.add_node(GNode::Composition { vars });
        self.graph.add_edge(f, n1, 0);
        self.graph.add_edge(f, n2, 1);
        self.graph.add_edge(f, nt, 2);
        self.factors.push(f);
        true
    }

    /// Add every ordered triplet of distinct landmarks among the known landmarks and
    /// `extra`. Returns how many nodes were new. `O(L³)`.
    pub fn add_all_triplets(&mut self, extra: &[u32]) -> Result<usize, QmapError> {
        self.landmarks.extend(extra.iter().copied());
        let ls: Vec<u32> = self.landmarks.iter().copied().collect();
        let before = self.num_nodes();
        for &a in &ls {
            for &b in &ls {
                for &c in &ls {
                    if a != b && a != c && b != c {
                        self.add_node([a, b, c])?;
                    }
                }
            }
        }
        Ok(self.num_nodes() - before)
    }

    /// Add an explicit composition factor (AB:C, BC:D → AB:D). Returns false when it
    /// already exists. Errors: ids not of the shape `[a,b,c]`, `[b,c,d]`, `[a,b,d]` with
    /// distinct a, b, c, d, or a triplet that is not a node.
    pub fn add_factor(
        &mut self,
        p1: TripletId,
        p2: TripletId,
        t: TripletId,
    ) -> Result<bool, QmapError> {
        let [a, b, c] = p1;
        let d = p2[2];
        if p2 != [b, c, d] || t != [a, b, d] || d == a || d == b || d == c {
            return Err(QmapError::InvalidModel(format!(
                "factor p1 {p1:?}, p2 {p2:?}, t {t:?} is not of the form AB:C, BC:D, AB:D with distinct A, B, C, D"
            )));
        }
        for id in [p1, p2, t] {
            check_id(id)?;
            if !self.contains(id) {
                return Err(QmapError::UnknownTriplet(id));
            }
        }
        Ok(self.insert_factor(p1, p2, t))
    }

    /// The composition factors as `(p1, p2, t)` ids, in insertion order.
    pub fn factors(&self) -> Vec<(TripletId, TripletId, TripletId)> {
        let ids = self.node_ids();
        self.factors
            .iter()
            .filter_map(|&f| match &self.graph[f] {
                GNode::Composition { vars } => Some((
                    ids[vars[0] as usize],
                    ids[vars[1] as usize],
                    ids[vars[2] as usize],
                )),
                _ => None,
            })
            .collect()
    }

    /// Set (or with `None` clear) the own estimate of a triplet, adding the node if
    /// needed. `O(L)` when the node is new, else `O(1)`.
    pub fn observe(&mut self, id: TripletId, estimate: Option<Dist>) -> Result<(), QmapError> {
        self.add_node(id)?;
        let n = self.index[&id];
        if let GNode::Triplet { estimate: e, .. } = &mut self.graph[n] {
            *e = estimate;
        }
        Ok(())
    }

    /// The triplets within `hops` factor steps of `seeds` (a factor step joins the
    /// triplets of one composition factor or permutation link), seeds included; unknown
    /// seeds are skipped. Sorted. `O(visited · degree)`.
    pub fn neighbourhood(&self, seeds: &[TripletId], hops: usize) -> Vec<TripletId> {
        // Visited marks by node index (triplet and factor nodes share the index space).
        let mut seen = vec![false; self.graph.node_count()];
        let mut visited: Vec<NodeIndex> = Vec::new();
        let mut frontier: Vec<NodeIndex> = Vec::new();
        for id in seeds {
            if let Some(&n) = self.index.get(id)
                && !std::mem::replace(&mut seen[n.index()], true)
            {
                frontier.push(n);
            }
        }
        visited.extend_from_slice(&frontier);
        for _ in 0..hops {
            let mut next = Vec::new();
            for &n in &frontier {
                for f in self.graph.neighbors(n) {
                    for m in self.graph.neighbors(f) {
                        if !std::mem::replace(&mut seen[m.index()], true) {
                            next.push(m);
                        }
                    }
                }
            }
            if next.is_empty() {
                break;
            }
            visited.extend_from_slice(&next);
            frontier = next;
        }
        let mut out: Vec<TripletId> = visited.into_iter().map(|n| self.triplet(n).0).collect();
        out.sort_unstable();
        out
    }

    /// The own estimate of a triplet. Errors when it is not a node.
    pub fn estimate(&self, id: TripletId) -> Result<Option<&Dist>, QmapError> {
        let n = self.index.get(&id).ok_or(QmapError::UnknownTriplet(id))?;
        Ok(self.triplet(*n).2)
    }

    /// The generic model: variable `v` = the `v`-th triplet, priors = own estimates,
    /// potential 0 = the default composition table, then one per permutation used.
    /// `O(V + F)`.
    pub fn model(&self) -> Result<Model, QmapError> {
        self.model_with(&[])
    }

    /// Add the composition table (the default one unless [`TripletGraph::set_table`] chose
    /// another) as a potential of `m` and one factor per composition node among `nodes`
    /// (in their order), its variables mapped by `local` (the identity for the whole
    /// graph's model). `O(F)`.
    fn add_compositions(
        &self,
        m: &mut Model,
        nodes: &[NodeIndex],
        local: impl Fn(u32) -> usize,
    ) -> Result<(), QmapError> {
        let table = self.table.unwrap_or_else(default_table);
        let comp = m.add_potential(table.potential())?;
        for &f in nodes {
            if let GNode::Composition { vars } = &self.graph[f] {
                m.add_factor(&[local(vars[0]), local(vars[1]), local(vars[2])], comp)?;
            }
        }
        Ok(())
    }

    /// One factor per permutation link among `nodes` (in their order), its variables
    /// mapped by `local`, with one potential per permutation used (added on first use).
    /// `O(L)`.
    fn add_links(
        &self,
        m: &mut Model,
        nodes: &[NodeIndex],
        local: impl Fn(u32) -> usize,
    ) -> Result<(), QmapError> {
        let mut pot_of: HashMap<Perm, u32> = HashMap::new();
        for &f in nodes {
            if let GNode::PermLink { vars, perm } = &self.graph[f] {
                let pid = match pot_of.get(perm) {
                    Some(&p) => p,
                    None => {
                        let pot: Arc<Potential> = default_perm_tables().get(*perm).potential();
                        let p = m.add_potential(pot)?;
                        pot_of.insert(*perm, p);
                        p
                    }
                };
                m.add_factor(&[local(vars[0]), local(vars[1])], pid)?;
            }
        }
        Ok(())
    }

    fn model_with(&self, extra: &[(TripletId, Dist)]) -> Result<Model, QmapError> {
        let mut m = Model::new(NUM_STATES);
        for &n in &self.triplets {
            m.add_var(self.triplet(n).2.map(|d| &d.probs()[..]))?;
        }
        for (id, d) in extra {
            let v = self.var(*id).ok_or(QmapError::UnknownTriplet(*id))?;
            m.set_prior(v as usize, Some(&d.probs()[..]))?;
        }
        self.add_compositions(&mut m, &self.factors, |v| v as usize)?;
        self.add_links(&mut m, &self.links, |v| v as usize)?;
        Ok(m)
    }

    /// Run a propagation method over the graph. Cost: that of the method
    /// (greedy: `O(F·nnz)`, see [`crate::propagate`]).
    pub fn propagate(&self, method: &Method) -> Result<TripletMarginals, QmapError> {
        self.propagate_with(method, &[])
    }

    /// [`TripletGraph::propagate`] with some estimates replaced or added for this run
    /// only (e.g. the planner's hypothetical observations). Errors on unknown ids.
    pub fn propagate_with(
        &self,
        method: &Method,
        extra: &[(TripletId, Dist)],
    ) -> Result<TripletMarginals, QmapError> {
        let m = self.model_with(extra)?;
        solve(method, &m, self.node_ids())
    }

    /// [`TripletGraph::propagate_with`] on the part of the graph that `region` can change:
    /// the variables of `region`, every factor or link touching one of them, and the
    /// variables of those factors (the boundary). A boundary variable is fixed at its own
    /// estimate, else at `fixed(id)`; one with neither stays free. The result holds the
    /// region and boundary triplets only (ascending insertion order).
    ///
    /// When every triplet outside `region` is observed or fixed — the case of an
    /// incremental pass, which re-propagates a neighbourhood of what changed and pins the
    /// rest at its previous marginals — the region's marginals equal those of
    /// `propagate_with` over the whole graph with the same fixed values: factors with no
    /// region variable propose nothing to it, and the sub-model keeps the variables' and
    /// factors' relative order, so greedy breaks ties as it would on the whole graph.
    /// Errors on an unknown id in `region`. `O(R·d + method on the sub-model)` for `R`
    /// region triplets of degree `d`.
    pub fn propagate_region<'d>(
        &self,
        method: &Method,
        region: &BTreeSet<TripletId>,
        fixed: impl Fn(TripletId) -> Option<&'d Dist>,
    ) -> Result<TripletMarginals, QmapError> {
        // The factor nodes touching the region and the variables of the region and those
        // factors, each marked once and then listed in index order (insertion order).
        let mut is_touching = vec![false; self.graph.node_count()];
        let mut is_var = vec![false; self.triplets.len()];
        for id in region {
            let n = *self.index.get(id).ok_or(QmapError::UnknownTriplet(*id))?;
            is_var[self.triplet(n).1 as usize] = true;
            for f in self.graph.neighbors(n) {
                is_touching[f.index()] = true;
            }
        }
        let touching: Vec<NodeIndex> = (0..is_touching.len())
            .filter(|&i| is_touching[i])
            .map(NodeIndex::new)
            .collect();
        for &f in &touching {
            let v: &[u32] = match &self.graph[f] {
                GNode::Composition { vars: v } => v,
                GNode::PermLink { vars: v, .. } => v,
                GNode::Triplet { .. } => &[],
            };
            for &x in v {
                is_var[x as usize] = true;
            }
        }
        let vars: Vec<u32> = (0..is_var.len() as u32)
            .filter(|&v| is_var[v as usize])
            .collect();
        let local = |v: u32| vars.binary_search(&v).unwrap_or(usize::MAX);
        let mut m = Model::new(NUM_STATES);
        let mut ids = Vec::with_capacity(vars.len());
        for &v in &vars {
            let (id, _, own) = self.triplet(self.triplets[v as usize]);
            let prior = match own {
                Some(d) => Some(d),
                None if !region.contains(&id) => fixed(id),
                None => None,
            };
            m.add_var(prior.map(|d| &d.probs()[..]))?;
            ids.push(id);
        }
        // Compositions first, then links, each in insertion order (as `model_with`).
        self.add_compositions(&mut m, &touching, local)?;
        self.add_links(&mut m, &touching, local)?;
        solve(method, &m, ids)
    }

    /// Composition levels (decay model, [`crate::propagate::decay`]) per triplet in
    /// insertion order: observed triplets start at their ISC, `extra` adds or overrides
    /// starting levels (hypothetical observations). Errors on unknown ids or a level
    /// outside [0, 1]. `O(V + F log F)`.
    pub fn decay(&self, alpha: f64, extra: &[(TripletId, f64)]) -> Result<Vec<f64>, QmapError> {
        let mut init: Vec<Option<f64>> = self
            .triplets
            .iter()
            .map(|&n| self.triplet(n).2.map(Dist::isc))
            .collect();
        for &(id, l) in extra {
            let v = self.var(id).ok_or(QmapError::UnknownTriplet(id))?;
            if !(0.0..=1.0).contains(&l) {
                return Err(QmapError::InvalidModel(format!(
                    "composition level of {id:?} must be in [0, 1], got {l}"
                )));
            }
            init[v as usize] = Some(l);
        }
        let mut m = Model::new(NUM_STATES);
        for _ in &self.triplets {
            m.add_var(None)?;
        }
        self.add_compositions(&mut m, &self.factors, |v| v as usize)?;
        Ok(decay(&m, &init, alpha)?.level)
    }
}

/// Run `method` on `m` and label its marginals with `ids` (the triplet of each model
/// variable, in variable order). Cost: that of the method.
fn solve(method: &Method, m: &Model, ids: Vec<TripletId>) -> Result<TripletMarginals, QmapError> {
    let raw = match method {
        Method::Exact(p) => exact(m, p)?,
        Method::Greedy => greedy(m)?,
        Method::LoopyBp(p) => loopy_bp(m, p)?,
    };
    let dists = raw
        .marginals
        .iter()
        .map(|p| Dist::from_weights(p))
        .collect::<Result<Vec<_>, _>>()?;
    let observed = (0..ids.len()).map(|v| m.prior(v).is_some()).collect();
    let order = raw.order.iter().map(|&v| ids[v]).collect();
    let index = ids.iter().enumerate().map(|(v, &id)| (id, v)).collect();
    Ok(TripletMarginals {
        reached: raw.reached.clone(),
        ids,
        dists,
        observed,
        order,
        raw,
        index,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edc::State;

    #[test]
    fn auto_factors_count_all_ordered_quadruples() {
        let mut g = TripletGraph::default();
        g.add_all_triplets(&[1, 2, 3, 4, 5]).unwrap();
        assert_eq!(g.num_nodes(), 60);
        assert_eq!(g.num_factors(), 120); // 5·4·3·2 ordered (a,b,c,d)
        assert!(matches!(
            g.add_node([1, 1, 2]),
            Err(QmapError::DegenerateTriplet(_))
        ));
        assert!(!g.add_factor([1, 2, 3], [2, 3, 4], [1, 2, 4]).unwrap());
        assert!(g.add_factor([1, 2, 3], [2, 4, 4], [1, 2, 4]).is_err());
    }

    #[test]
    fn greedy_one_factor_two_parents_is_the_composition() {
        let mut g = TripletGraph::default();
        let p1 = Dist::from_weights(&(1..=20).map(|x| x as f64).collect::<Vec<_>>()).unwrap();
        let p2 = Dist::one_hot(State::new(7).unwrap()).mix(&Dist::uniform(), 0.5);
        g.observe([1, 2, 3], Some(p1.clone())).unwrap();
        g.observe([2, 3, 4], Some(p2.clone())).unwrap();
        g.add_node([1, 2, 4]).unwrap();
        assert_eq!(g.num_factors(), 1);
        let m = g.propagate(&Method::Greedy).unwrap();
        let want = default_table().compose(&p1, &p2);
        let got = m.get([1, 2, 4]).unwrap();
        for k in 0..20 {
            assert!((got.probs()[k] - want.probs()[k]).abs() < 1e-12);
        }
    }

    #[test]
    fn perm_links_carry_observations_to_other_orderings() {
        let mut g = TripletGraph::new(GraphParams {
            auto_factors: true,
            perm_links: true,
        });
        let s = State::new(6).unwrap();
        g.observe([1, 2, 3], Some(Dist::one_hot(s))).unwrap();
        g.add_node([2, 1, 3]).unwrap();
        g.add_node([1, 3, 2]).unwrap();
        let m = g.propagate(&Method::Greedy).unwrap();
        assert_eq!(m.get([2, 1, 3]).unwrap(), &Dist::one_hot(s.swap()));
        let ac = m.get([1, 3, 2]).unwrap();
        let want = default_perm_tables()
            .get(Perm::AcB)
            .forward(&Dist::one_hot(s));
        for k in 0..20 {
            assert!((ac.probs()[k] - want.probs()[k]).abs() < 1e-12);
        }
        // exact agrees with brute force with the pairwise links in the model
        let model = g.model().unwrap();
        let e = exact(&model, &ExactParams::default()).unwrap();
        let b = crate::propagate::brute_force(&model, 10_000).unwrap();
        for v in 0..3 {
            for k in 0..20 {
                assert!((e.marginals[v][k] - b.marginals[v][k]).abs() < 1e-12);
            }
        }
    }

    /// The region pass equals the whole-graph pass with the rest pinned, on graphs with
    /// ties (one-hot observations) and permutation links.
    #[test]
    fn region_pass_equals_the_pinned_whole_graph_pass() {
        use rand::rngs::ChaCha8Rng;
        use rand::{RngExt, SeedableRng};
        for seed in 0..6u64 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut g = TripletGraph::new(GraphParams {
                auto_factors: true,
                perm_links: seed % 2 == 1,
            });
            let lms: Vec<u32> = (1..=6).collect();
            g.add_all_triplets(&lms).unwrap();
            let ids = g.node_ids();
            for id in &ids {
                if rng.random::<f64>() < 0.2 {
                    let d = if rng.random::<f64>() < 0.5 {
                        Dist::one_hot(State::new(rng.random_range(1..=20)).unwrap())
                    } else {
                        let w: Vec<f64> = (0..20).map(|_| rng.random::<f64>()).collect();
                        Dist::from_weights(&w).unwrap()
                    };
                    g.observe(*id, Some(d)).unwrap();
                }
            }
            let before = g.propagate(&Method::Greedy).unwrap();
            let seeds = [ids[rng.random_range(0..ids.len())]];
            let region: BTreeSet<TripletId> = g.neighbourhood(&seeds, 1).into_iter().collect();
            let pinned: Vec<(TripletId, Dist)> = ids
                .iter()
                .filter(|id| !region.contains(*id) && g.estimate(**id).unwrap().is_none())
                .map(|id| (*id, before.get(*id).unwrap().clone()))
                .collect();
            let whole = g.propagate_with(&Method::Greedy, &pinned).unwrap();
            let lookup: HashMap<TripletId, Dist> = pinned.iter().cloned().collect();
            let part = g
                .propagate_region(&Method::Greedy, &region, |id| lookup.get(&id))
                .unwrap();
            assert!(part.ids.len() <= ids.len());
            for id in &region {
                assert_eq!(part.get(*id), whole.get(*id), "seed {seed}, {id:?}");
                let (v, w) = (part.index[id], whole.index[id]);
                assert_eq!(part.reached[v], whole.reached[w]);
            }
        }
        let g = TripletGraph::default();
        let bad: BTreeSet<TripletId> = [[1, 2, 3]].into_iter().collect();
        assert!(matches!(
            g.propagate_region(&Method::Greedy, &bad, |_| None),
            Err(QmapError::UnknownTriplet(_))
        ));
    }

    #[test]
    fn perm_links_join_each_pair_once() {
        let mut g = TripletGraph::new(GraphParams {
            auto_factors: false,
            perm_links: true,
        });
        g.add_all_triplets(&[1, 2, 3]).unwrap();
        assert_eq!(g.num_nodes(), 6);
        assert_eq!(g.num_links(), 15);
    }
}
