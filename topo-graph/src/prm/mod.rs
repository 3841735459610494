//! A persistent probabilistic roadmap (PRM) with lazy edge checking, A* queries,
//! single-source cost maps, exact path shortcutting and local repair.
//!
//! **Roadmap.** `n` configurations are drawn uniformly (seeded ChaCha8) in a sampling
//! rectangle and kept when the [`ValidityChecker`] accepts them. Each is joined to its
//! neighbours: the `k` nearest ([`Connection::KNearest`]), PRM*'s
//! `k(n) = ⌈e·(1 + 1/d)·ln n⌉` nearest with `d = 2` ([`Connection::KPrmStar`]), or all
//! within PRM*'s radius `r(n) = γ·(ln n / n)^{1/2}`, `γ = 1.1 · 2·(1.5 · A/π)^{1/2}` for
//! sampling area `A` ([`Connection::RadiusPrmStar`]). Nearest neighbours come from a
//! uniform bucket grid (`O(k)` expected per query).
//!
//! **Lazy checking.** With [`PrmParams::lazy`] edges are inserted unchecked; a query runs
//! A* (petgraph) over edges not yet known to be invalid, checks the edges of the path it
//! found with the exact swept-disc motion test, marks failures invalid and repeats. Checked
//! edges keep their verdict, so the roadmap gets cheaper with use.
//!
//! **Queries.** Start and goal are joined to the roadmap with collision-free straight
//! segments to their nearest nodes, so the path starts and ends exactly at them. The raw
//! roadmap path is then shortened (every change passes the exact motion test, so a
//! shortened path never cuts a corner): greedy line-of-sight skipping, random partial
//! shortcuts between points on two different segments, and corner pulling (replacing a
//! vertex `v` between `u` and `w` by `v + t(u − v)`, `v + t(w − v)` for the largest
//! collision-free `t`, found by bisection), repeated until the length stops improving.
//!
//! **Many queries.** [`Prm::cost_map`] checks every edge once (in parallel) and runs
//! Dijkstra from the robot to every node; [`CostMap::cost_to`] then prices any goal by
//! its best visible nearby node, and [`CostMap::path_to`] extracts the path.
//!
//! **Repair.** [`Prm::repair`] re-checks only the nodes and edges whose boxes meet the
//! regions where the obstacles changed: newly blocked edges are dropped from use (marked
//! invalid), nodes now in collision are removed, and edges in those regions that are free
//! again are restored. The rest of the roadmap is untouched.

mod cost_map;
mod grid;
mod params;
mod shortcut;

use std::collections::BinaryHeap;

use petgraph::stable_graph::{NodeIndex, StableUnGraph};
use petgraph::visit::{EdgeFiltered, EdgeRef, IntoEdgeReferences, NodeIndexable};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub use cost_map::CostMap;
pub use params::{Connection, PrmParams};
pub use shortcut::smooth_path;

use crate::collision::{Point, ValidityChecker};
use crate::error::TopoError;
use crate::path::{Item, Path};
use grid::Grid;

/// What is known about a roadmap edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum EdgeState {
    /// Not checked yet (lazy mode).
    Unknown,
    /// Checked: collision-free.
    Valid,
    /// Checked: blocked; never used by queries.
    Invalid,
}

#[derive(Debug, Clone, Copy)]
struct Edge {
    length: f64,
    state: EdgeState,
}

/// Counters of the work a roadmap has done.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PrmStats {
    /// State validity checks.
    pub state_checks: usize,
    /// Motion (edge) checks.
    pub motion_checks: usize,
    /// A* searches run.
    pub searches: usize,
}

/// What a [`Prm::repair`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RepairReport {
    /// Edges re-checked (those whose box met a changed region).
    pub edges_rechecked: usize,
    /// Edges that were usable and are now blocked.
    pub edges_invalidated: usize,
    /// Edges that were blocked and are now free.
    pub edges_restored: usize,
    /// Nodes now in collision, removed with their edges.
    pub nodes_removed: usize,
}

/// A persistent probabilistic roadmap. See the module documentation.
#[derive(Debug, Clone)]
pub struct Prm {
    params: PrmParams,
    region: [f64; 4],
    graph: StableUnGraph<Point, Edge>,
    grid: Grid,
    /// Number of `grow` calls so far (each seeds its own sampler from the seed).
    rounds: u64,
    stats: PrmStats,
}

fn region_of(min: Point, max: Point) -> Result<[f64; 4], TopoError> {
    let r = [min.x, min.y, max.x, max.y];
    if !r.iter().all(|v| v.is_finite()) {
        return Err(TopoError::non_finite("sampling region"));
    }
    if min.x >= max.x || min.y >= max.y {
        return Err(TopoError::InvalidBounds {
            reason: format!(
                "sampling region [{}, {}, {}, {}] is empty",
                r[0], r[1], r[2], r[3]
            ),
        });
    }
    Ok(r)
}

fn check_point(p: Point, what: &str) -> Result<(), TopoError> {
    if p.x.is_finite() && p.y.is_finite() {
        Ok(())
    } else {
        Err(TopoError::non_finite(what))
    }
}

impl Prm {
    /// Sample and connect a roadmap in the rectangle `min`–`max`.
    /// `O(n·k)` neighbour work plus, unless lazy, `O(n·k)` motion checks (parallel).
    ///
    /// # Errors
    /// [`TopoError::InvalidBounds`]/[`TopoError::NonFinite`] for a bad region,
    /// [`TopoError::InvalidParam`] for bad parameters.
    pub fn build<C: ValidityChecker + ?Sized>(
        checker: &C,
        min: Point,
        max: Point,
        params: PrmParams,
    ) -> Result<Prm, TopoError> {
        params.validate()?;
        let region = region_of(min, max)?;
        let mut prm = Prm {
            grid: Grid::new(region, params.samples),
            rounds: 0,
            params,
            region,
            graph: StableUnGraph::default(),
            stats: PrmStats::default(),
        };
        let n = prm.params.samples;
        prm.grow(checker, n);
        Ok(prm)
    }

    /// The parameters in use.
    pub fn params(&self) -> &PrmParams {
        &self.params
    }

    /// Work counters.
    pub fn stats(&self) -> PrmStats {
        self.stats
    }

    /// Number of roadmap nodes.
    pub fn node_count(&self) -> usize {
        self.graph.node_count()
    }

    /// Number of roadmap edges (any state).
    pub fn edge_count(&self) -> usize {
        self.graph.edge_count()
    }

    /// Node positions, in node order.
    pub fn nodes(&self) -> Vec<Point> {
        self.graph.node_indices().map(|i| self.graph[i]).collect()
    }

    /// Edges as `(a, b, state)`, in edge order.
    pub fn edges(&self) -> Vec<(Point, Point, EdgeState)> {
        (&self.graph)
            .edge_references()
            .map(|e| {
                (
                    self.graph[e.source()],
                    self.graph[e.target()],
                    e.weight().state,
                )
            })
            .collect()
    }

    fn neighbour_rule(&self, n: usize) -> (Option<usize>, Option<f64>) {
        let nf = (n.max(2)) as f64;
        match self.params.connection {
            Connection::KNearest { k } => (Some(k), None),
            Connection::KPrmStar => (
                Some((std::f64::consts::E * 1.5 * nf.ln()).ceil() as usize),
                None,
            ),
            Connection::RadiusPrmStar => {
                let [x0, y0, x1, y1] = self.region;
                let area = (x1 - x0) * (y1 - y0);
                let gamma = 1.1 * 2.0 * (1.5 * area / std::f64::consts::PI).sqrt();
                (None, Some(gamma * (nf.ln() / nf).sqrt()))
            }
        }
    }

    fn neighbours(&self, p: Point, skip: Option<u32>, n: usize) -> Vec<(f64, u32)> {
        let pos = |i: u32| self.graph[NodeIndex::new(i as usize)];
        match self.neighbour_rule(n) {
            (Some(k), _) => self.grid.knn(p, k, &pos, skip),
            (_, Some(r)) => self.grid.within(p, r, &pos, skip),
            _ => Vec::new(),
        }
    }

    /// Add up to `extra` valid samples and connect them (and, for PRM*, re-derive `k`/`r`
    /// from the new size). Returns the number added. `O(extra·k)` plus checks.
    pub fn grow<C: ValidityChecker + ?Sized>(&mut self, checker: &C, extra: usize) -> usize {
        let [x0, y0, x1, y1] = self.region;
        let mut rng = ChaCha8Rng::seed_from_u64(
            self.params
                .seed
                .wrapping_add(self.rounds.wrapping_mul(0x9E37_79B9_7F4A_7C15)),
        );
        self.rounds += 1;
        let mut added = Vec::with_capacity(extra);
        let max_attempts = extra.saturating_mul(self.params.attempts_per_sample);
        let mut attempts = 0;
        // bridge_sigma is validated positive and finite when the roadmap is built
        let Ok(normal) = rand_distr::Normal::new(0.0, self.params.bridge_sigma) else {
            return 0;
        };
        while added.len() < extra && attempts < max_attempts {
            attempts += 1;
            let p = Point::new(rng.random_range(x0..x1), rng.random_range(y0..y1));
            let bridge = rng.random::<f64>() < self.params.bridge_fraction;
            self.stats.state_checks += 1;
            let keep = if bridge {
                // bridge test: p and a nearby q both in collision, midpoint free
                let q = Point::new(p.x + rng.sample(normal), p.y + rng.sample(normal));
                let m = Point::new(0.5 * (p.x + q.x), 0.5 * (p.y + q.y));
                let inside = m.x >= x0 && m.x <= x1 && m.y >= y0 && m.y <= y1;
                self.stats.state_checks += 2;
                if inside && !checker.is_valid(p) && !checker.is_valid(q) && checker.is_valid(m) {
                    Some(m)
                } else {
                    None
                }
            } else if checker.is_valid(p) {
                Some(p)
            } else {
                None
            };
            if let Some(p) = keep {
                let id = self.graph.add_node(p);
                self.grid.insert(id.index() as u32, p);
                added.push(id);
            }
        }
        let n = self.graph.node_count();
        let mut pairs: Vec<(u32, u32)> = Vec::new();
        for &id in &added {
            let p = self.graph[id];
            for (_, j) in self.neighbours(p, Some(id.index() as u32), n) {
                let i = id.index() as u32;
                pairs.push((i.min(j), i.max(j)));
            }
        }
        pairs.sort_unstable();
        pairs.dedup();
        let mut new_edges = Vec::new();
        for (a, b) in pairs {
            let (na, nb) = (NodeIndex::new(a as usize), NodeIndex::new(b as usize));
            if self.graph.find_edge(na, nb).is_some() {
                continue;
            }
            let length = (self.graph[na] - self.graph[nb]).norm();
            let e = self.graph.add_edge(
                na,
                nb,
                Edge {
                    length,
                    state: EdgeState::Unknown,
                },
            );
            new_edges.push(e);
        }
        if !self.params.lazy {
            self.check_edges(checker, &new_edges);
        }
        added.len()
    }

    /// Check the given edges (parallel) and record their verdicts.
    fn check_edges<C: ValidityChecker + ?Sized>(
        &mut self,
        checker: &C,
        edges: &[petgraph::stable_graph::EdgeIndex],
    ) {
        let g = &self.graph;
        let jobs: Vec<(Point, Point)> = edges
            .iter()
            .filter_map(|&e| g.edge_endpoints(e).map(|(a, b)| (g[a], g[b])))
            .collect();
        let verdicts: Vec<bool> = jobs
            .par_iter()
            .map(|(a, b)| checker.motion_valid(*a, *b))
            .collect();
        self.stats.motion_checks += jobs.len();
        for (&e, ok) in edges.iter().zip(verdicts) {
            if let Some(w) = self.graph.edge_weight_mut(e) {
                w.state = if ok {
                    EdgeState::Valid
                } else {
                    EdgeState::Invalid
                };
            }
        }
    }

    /// Check every edge not yet checked (parallel). Returns how many were checked.
    pub fn validate_all<C: ValidityChecker + ?Sized>(&mut self, checker: &C) -> usize {
        let unknown: Vec<_> = self
            .graph
            .edge_indices()
            .filter(|&e| self.graph[e].state == EdgeState::Unknown)
            .collect();
        self.check_edges(checker, &unknown);
        unknown.len()
    }

    /// Collision-free joins of `q` to nearby roadmap nodes: `(node, distance)`. Tries the
    /// `join_candidates` nearest, then four times as many if none is visible.
    fn join<C: ValidityChecker + ?Sized>(
        &mut self,
        checker: &C,
        q: Point,
    ) -> Vec<(NodeIndex, f64)> {
        let pos = |i: u32| self.graph[NodeIndex::new(i as usize)];
        let base = self.params.join_candidates;
        let mut tried = 0;
        for k in [base, base * 4, usize::MAX] {
            let k = k.min(self.graph.node_count());
            let cands = self.grid.knn(q, k, &pos, None);
            let fresh = &cands[tried.min(cands.len())..];
            let ok: Vec<bool> = fresh
                .par_iter()
                .map(|&(_, j)| checker.motion_valid(q, pos(j)))
                .collect();
            self.stats.motion_checks += fresh.len();
            let out: Vec<(NodeIndex, f64)> = fresh
                .iter()
                .zip(ok)
                .filter(|(_, ok)| *ok)
                .map(|(&(d, j), _)| (NodeIndex::new(j as usize), d))
                .collect();
            if !out.is_empty() {
                return out;
            }
            tried = cands.len();
            if k >= self.graph.node_count() {
                break;
            }
        }
        Vec::new()
    }

    /// Plan a collision-free path from `start` to `goal`: join both to the roadmap, lazy
    /// A*, then shorten. The path begins exactly at `start` and ends exactly at `goal`.
    /// `O(k)` joins + A* rounds (`O(E log V)` each) + smoothing checks.
    ///
    /// # Errors
    /// [`TopoError::NonFinite`], [`TopoError::StartInvalid`], [`TopoError::GoalInvalid`],
    /// [`TopoError::NoPath`] (not joinable, or not connected in the roadmap).
    pub fn plan<C: ValidityChecker + ?Sized>(
        &mut self,
        checker: &C,
        start: Point,
        goal: Point,
    ) -> Result<Path, TopoError> {
        let mut rounds = 0;
        // total roadmap size is capped, so repeated failing queries cannot grow it forever
        let cap = self
            .params
            .samples
            .saturating_mul(self.params.growth_rounds + 1);
        let raw = loop {
            match self.plan_raw(checker, start, goal) {
                Err(TopoError::NoPath { .. })
                    if rounds < self.params.growth_rounds && self.node_count() < cap =>
                {
                    rounds += 1;
                    let n = self.params.samples.max(1);
                    if self.grow(checker, n) == 0 {
                        // nothing more can be sampled: report the failure as it is
                        break self.plan_raw(checker, start, goal)?;
                    }
                }
                other => break other?,
            }
        };
        let pts = smooth_path(raw.points, checker, &self.params);
        Ok(Path::from_points(pts))
    }

    /// As [`Prm::plan`] but without shortening: the roadmap path itself.
    ///
    /// # Errors
    /// As [`Prm::plan`].
    pub fn plan_raw<C: ValidityChecker + ?Sized>(
        &mut self,
        checker: &C,
        start: Point,
        goal: Point,
    ) -> Result<Path, TopoError> {
        check_point(start, "start")?;
        check_point(goal, "goal")?;
        self.stats.state_checks += 2;
        if !checker.is_valid(start) {
            return Err(TopoError::StartInvalid {
                x: start.x,
                y: start.y,
            });
        }
        if !checker.is_valid(goal) {
            return Err(TopoError::GoalInvalid {
                x: goal.x,
                y: goal.y,
            });
        }
        self.stats.motion_checks += 1;
        if checker.motion_valid(start, goal) {
            return Ok(Path::from_points(vec![start, goal]));
        }
        let js = self.join(checker, start);
        if js.is_empty() {
            return Err(TopoError::NoPath {
                reason: "the start cannot be joined to the roadmap".into(),
            });
        }
        let jg = self.join(checker, goal);
        if jg.is_empty() {
            return Err(TopoError::NoPath {
                reason: "the goal cannot be joined to the roadmap".into(),
            });
        }
        let s = self.graph.add_node(start);
        let g = self.graph.add_node(goal);
        for (j, d) in js {
            self.graph.add_edge(
                s,
                j,
                Edge {
                    length: d,
                    state: EdgeState::Valid,
                },
            );
        }
        for (j, d) in jg {
            self.graph.add_edge(
                g,
                j,
                Edge {
                    length: d,
                    state: EdgeState::Valid,
                },
            );
        }
        let result = self.lazy_astar(checker, s, g);
        // remove the temporary nodes (and their edges); indices are reused later
        self.graph.remove_node(g);
        self.graph.remove_node(s);
        result
    }

    fn lazy_astar<C: ValidityChecker + ?Sized>(
        &mut self,
        checker: &C,
        s: NodeIndex,
        g: NodeIndex,
    ) -> Result<Path, TopoError> {
        let goal = self.graph[g];
        loop {
            self.stats.searches += 1;
            let found = {
                let graph = &self.graph;
                let filtered = EdgeFiltered::from_fn(
                    graph,
                    |e: petgraph::stable_graph::EdgeReference<'_, Edge>| {
                        e.weight().state != EdgeState::Invalid
                    },
                );
                petgraph::algo::astar(
                    &filtered,
                    s,
                    |n| n == g,
                    |e| e.weight().length,
                    |n| (graph[n] - goal).norm(),
                )
            };
            let Some((_, nodes)) = found else {
                return Err(TopoError::NoPath {
                    reason: "start and goal are not connected in the roadmap".into(),
                });
            };
            let mut all_valid = true;
            for w in nodes.windows(2) {
                let Some(e) = self.graph.find_edge(w[0], w[1]) else {
                    continue;
                };
                if self.graph[e].state == EdgeState::Unknown {
                    self.stats.motion_checks += 1;
                    let ok = checker.motion_valid(self.graph[w[0]], self.graph[w[1]]);
                    self.graph[e].state = if ok {
                        EdgeState::Valid
                    } else {
                        EdgeState::Invalid
                    };
                    if !ok {
                        all_valid = false;
                    }
                }
            }
            if all_valid {
                let pts = nodes.iter().map(|&n| self.graph[n]).collect();
                return Ok(Path::from_points(pts));
            }
        }
    }

    /// Single-source query: check every edge (parallel, once), join `start` and run
    /// Dijkstra to every node. Price many goals afterwards with [`CostMap::cost_to`].
    /// `O(E)` checks the first time, then `O(E log V)`.
    ///
    /// # Errors
    /// [`TopoError::NonFinite`], [`TopoError::StartInvalid`], [`TopoError::NoPath`] when the
    /// start cannot be joined to the roadmap.
    pub fn cost_map<C: ValidityChecker + ?Sized>(
        &mut self,
        checker: &C,
        start: Point,
    ) -> Result<CostMap, TopoError> {
        check_point(start, "start")?;
        self.stats.state_checks += 1;
        if !checker.is_valid(start) {
            return Err(TopoError::StartInvalid {
                x: start.x,
                y: start.y,
            });
        }
        self.validate_all(checker);
        let js = self.join(checker, start);
        if js.is_empty() && self.graph.node_count() > 0 {
            return Err(TopoError::NoPath {
                reason: "the start cannot be joined to the roadmap".into(),
            });
        }
        let bound = self.graph.node_bound();
        let mut dist = vec![f64::INFINITY; bound];
        let mut pred = vec![u32::MAX; bound];
        let mut heap = BinaryHeap::new();
        for (j, d) in js {
            if d < dist[j.index()] {
                dist[j.index()] = d;
                heap.push(Item(d, j.index() as u32));
            }
        }
        while let Some(Item(du, u)) = heap.pop() {
            if du > dist[u as usize] {
                continue;
            }
            for e in self.graph.edges(NodeIndex::new(u as usize)) {
                if e.weight().state != EdgeState::Valid {
                    continue;
                }
                let v = if e.source().index() as u32 == u {
                    e.target()
                } else {
                    e.source()
                };
                let nd = du + e.weight().length;
                if nd < dist[v.index()] {
                    dist[v.index()] = nd;
                    pred[v.index()] = u;
                    heap.push(Item(nd, v.index() as u32));
                }
            }
        }
        let mut positions = vec![Point::new(f64::NAN, f64::NAN); bound];
        for i in self.graph.node_indices() {
            positions[i.index()] = self.graph[i];
        }
        // The reachable nodes, indexed for the goals' nearest-node queries.
        let reachable = dist.iter().filter(|d| d.is_finite()).count();
        let mut grid = Grid::new(self.grid.region(), reachable);
        for (i, d) in dist.iter().enumerate() {
            if d.is_finite() {
                grid.insert(i as u32, positions[i]);
            }
        }
        Ok(CostMap {
            start,
            positions,
            dist,
            pred,
            grid,
            params: self.params.clone(),
        })
    }

    /// Costs (roadmap path lengths, before shortening) from `start` to each goal; `None`
    /// for goals that are in collision or unreachable. See [`Prm::cost_map`].
    ///
    /// # Errors
    /// As [`Prm::cost_map`].
    pub fn cost_to_go<C: ValidityChecker + ?Sized>(
        &mut self,
        checker: &C,
        start: Point,
        goals: &[Point],
    ) -> Result<Vec<Option<f64>>, TopoError> {
        let map = self.cost_map(checker, start)?;
        Ok(goals.par_iter().map(|g| map.cost_to(checker, *g)).collect())
    }

    /// Re-check the nodes and edges near regions where the obstacles changed.
    /// `changed` holds axis-aligned boxes `(min, max)`; `margin` (the robot radius, or
    /// more) grows each edge's box before the overlap test. Nodes now invalid are removed;
    /// checked edges in the regions are re-checked (blocked → invalid, free again →
    /// valid); unchecked ones stay unchecked. `O(E·B)` box tests plus the re-checks.
    pub fn repair<C: ValidityChecker + ?Sized>(
        &mut self,
        checker: &C,
        changed: &[(Point, Point)],
        margin: f64,
    ) -> RepairReport {
        let mut report = RepairReport::default();
        if changed.is_empty() {
            return report;
        }
        let m = margin.max(0.0);
        let meets = |a: Point, b: Point| {
            changed.iter().any(|(lo, hi)| {
                a.x.min(b.x) - m <= hi.x
                    && a.x.max(b.x) + m >= lo.x
                    && a.y.min(b.y) - m <= hi.y
                    && a.y.max(b.y) + m >= lo.y
            })
        };
        let doomed: Vec<NodeIndex> = self
            .graph
            .node_indices()
            .filter(|&i| {
                let p = self.graph[i];
                meets(p, p) && !checker.is_valid(p)
            })
            .collect();
        self.stats.state_checks += doomed.len();
        for i in doomed {
            let p = self.graph[i];
            self.grid.remove(i.index() as u32, p);
            self.graph.remove_node(i);
            report.nodes_removed += 1;
        }
        let jobs: Vec<_> = (&self.graph)
            .edge_references()
            .filter(|e| e.weight().state != EdgeState::Unknown)
            .filter(|e| meets(self.graph[e.source()], self.graph[e.target()]))
            .map(|e| e.id())
            .collect();
        let before: Vec<EdgeState> = jobs.iter().map(|&e| self.graph[e].state).collect();
        self.check_edges(checker, &jobs);
        report.edges_rechecked = jobs.len();
        for (&e, old) in jobs.iter().zip(before) {
            match (old, self.graph[e].state) {
                (EdgeState::Valid, EdgeState::Invalid) => report.edges_invalidated += 1,
                (EdgeState::Invalid, EdgeState::Valid) => report.edges_restored += 1,
                _ => {}
            }
        }
        report
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collision::{DiscChecker, ObstacleSet};

    fn p(x: f64, y: f64) -> Point {
        Point::new(x, y)
    }

    fn wall_world() -> ObstacleSet {
        let mut o = ObstacleSet::new();
        o.set_bounds(0.0, 0.0, 10.0, 6.0).unwrap();
        o.add_polygon(&[p(4.8, 0.0), p(5.2, 0.0), p(5.2, 4.5), p(4.8, 4.5)])
            .unwrap();
        o
    }

    #[test]
    fn plans_around_a_wall_and_joins_endpoints() {
        let o = wall_world();
        let c = DiscChecker::new(&o, 0.2).unwrap();
        let mut prm = Prm::build(&c, p(0.0, 0.0), p(10.0, 6.0), PrmParams::default()).unwrap();
        let (s, g) = (p(1.0, 1.0), p(9.0, 1.0));
        let path = prm.plan(&c, s, g).unwrap();
        assert_eq!(path.points[0], s);
        assert_eq!(*path.points.last().unwrap(), g);
        assert!(path.is_valid(&c));
        // optimum is a little above 2 * hypot(4, 3.7) ≈ 10.9
        assert!(path.length < 11.6, "{}", path.length);
        assert!(prm.stats().motion_checks > 0);
    }

    #[test]
    fn same_seed_same_path() {
        let o = wall_world();
        let c = DiscChecker::new(&o, 0.2).unwrap();
        let run = || {
            let mut prm = Prm::build(&c, p(0.0, 0.0), p(10.0, 6.0), PrmParams::default()).unwrap();
            prm.plan(&c, p(1.0, 1.0), p(9.0, 2.0)).unwrap()
        };
        assert_eq!(run(), run());
    }

    #[test]
    fn cost_map_agrees_with_reachability() {
        let o = wall_world();
        let c = DiscChecker::new(&o, 0.2).unwrap();
        let mut prm = Prm::build(&c, p(0.0, 0.0), p(10.0, 6.0), PrmParams::default()).unwrap();
        let goals = [p(9.0, 1.0), p(5.0, 2.0), p(2.0, 2.0)];
        let costs = prm.cost_to_go(&c, p(1.0, 1.0), &goals).unwrap();
        assert!(costs[0].unwrap() > 10.0);
        assert!(costs[1].is_none()); // inside the wall
        assert!(
            (costs[2].unwrap() - p(1.0, 1.0).coords.metric_distance(&p(2.0, 2.0).coords)).abs()
                < 1e-12
        );
        let map = prm.cost_map(&c, p(1.0, 1.0)).unwrap();
        let path = map.path_to(&c, goals[0]).unwrap();
        assert!(path.is_valid(&c));
        assert!(path.length <= costs[0].unwrap() + 1e-9);
    }

    #[test]
    fn repair_drops_blocked_edges_only() {
        let o = wall_world();
        let c = DiscChecker::new(&o, 0.2).unwrap();
        let params = PrmParams {
            lazy: false,
            ..PrmParams::default()
        };
        let mut prm = Prm::build(&c, p(0.0, 0.0), p(10.0, 6.0), params).unwrap();
        let before = prm.plan(&c, p(1.0, 1.0), p(9.0, 1.0)).unwrap();
        // close the gap above the wall
        let mut o2 = o.clone();
        o2.add_segment(p(5.0, 4.5), p(5.0, 6.0)).unwrap();
        let c2 = DiscChecker::new(&o2, 0.2).unwrap();
        let rep = prm.repair(&c2, &[(p(5.0, 4.5), p(5.0, 6.0))], 0.2);
        assert!(rep.edges_invalidated > 0);
        assert!(rep.edges_rechecked < prm.edge_count() / 2);
        assert!(before.length > 0.0);
        assert!(matches!(
            prm.plan(&c2, p(1.0, 1.0), p(9.0, 1.0)),
            Err(TopoError::NoPath { .. })
        ));
        // and reopen it: edges are restored
        let rep = prm.repair(&c, &[(p(5.0, 4.5), p(5.0, 6.0))], 0.2);
        assert!(rep.edges_restored > 0);
        assert!(prm.plan(&c, p(1.0, 1.0), p(9.0, 1.0)).is_ok());
    }

    #[test]
    fn params_validate_names_the_field() {
        assert!(PrmParams::default().validate().is_ok());
        let name_of = |q: PrmParams| match q.validate() {
            Err(TopoError::InvalidParam { field: name, .. }) => name,
            other => panic!("expected InvalidParam, got {other:?}"),
        };
        let d = PrmParams::default;
        assert_eq!(name_of(PrmParams { samples: 0, ..d() }), "samples");
        assert_eq!(
            name_of(PrmParams {
                samples: 10_000_000,
                ..d()
            }),
            "samples"
        );
        assert_eq!(
            name_of(PrmParams {
                join_candidates: 0,
                ..d()
            }),
            "join_candidates"
        );
        assert_eq!(
            name_of(PrmParams {
                growth_rounds: 1000,
                ..d()
            }),
            "growth_rounds"
        );
        assert_eq!(
            name_of(PrmParams {
                bridge_fraction: f64::NAN,
                ..d()
            }),
            "bridge_fraction"
        );
        assert_eq!(
            name_of(PrmParams {
                bridge_sigma: -1.0,
                ..d()
            }),
            "bridge_sigma"
        );
        assert_eq!(
            name_of(PrmParams {
                connection: Connection::KNearest { k: 0 },
                ..d()
            }),
            "connection.k"
        );
        // Prm::build refuses them too, without panicking.
        let o = wall_world();
        let c = DiscChecker::new(&o, 0.2).unwrap();
        let bad = PrmParams {
            attempts_per_sample: 0,
            ..d()
        };
        assert!(matches!(
            Prm::build(&c, p(0.0, 0.0), p(10.0, 6.0), bad),
            Err(TopoError::InvalidParam { .. })
        ));
    }
}
