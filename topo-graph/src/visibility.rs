//! Visibility-graph planner: the reference shortest path for a disc robot.
//!
//! **What "optimum" means here.** The true shortest path of a disc of radius `r` among
//! obstacles is the shortest path of a point among the obstacles grown by `r` (their
//! Minkowski sums with the disc); it consists of straight segments tangent to the grown
//! obstacles and arcs of radius `r` (or `ρ + r` around a circle of radius `ρ`) around
//! convex corners. This planner replaces every such arc by the circumscribed polygon of
//! that circle (radius `R = r + margin`, corners at `R / cos(δ/2)`, arc step `δ ≤`
//! [`VisibilityParams::arc_step_deg`]), which lies *outside* the grown set, so every edge
//! it returns also passes the exact swept-disc test. Shortest paths among polygons bend
//! only at convex corners and use only edges that are tangent at both ends (bitangents),
//! so the graph has one node per circumscribed-arc corner and one edge per collision-free
//! bitangent pair. The result is an upper bound `L_vis` on the true optimum `L*` with
//! `L_vis − L* ≤ (tan(δ/2)/(δ/2) − 1) · (arc length of L*) + O(margin)`: with the default
//! 10° step the arcs are over-estimated by 0.25 %, and arcs are a small part of a path, so
//! ratios against `L_vis` are ratios against `L*` to within a few tenths of a percent.
//!
//! Build is `O(N²)` bitangent tests and up to `O(N²)` exact segment checks for `N` nodes
//! (parallel with rayon); a query is `O(N)` checks to join start and goal plus
//! `O(E log N)` A*.

use std::collections::BinaryHeap;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::collision::{Obstacle, ObstacleSet, Point, Vector};
use crate::error::TopoError;
use crate::path::{Item, Path};

/// Parameters of the visibility graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VisibilityParams {
    /// Largest angle (degrees) subtended by one side of a circumscribed arc polygon.
    pub arc_step_deg: f64,
    /// Extra clearance added to the robot radius for node placement (metres).
    pub margin: f64,
}

impl Default for VisibilityParams {
    fn default() -> Self {
        VisibilityParams {
            arc_step_deg: 10.0,
            margin: 1e-6,
        }
    }
}

impl VisibilityParams {
    /// Check every field: `arc_step_deg` in (0, 90], `margin` finite and ≥ 0. O(1).
    ///
    /// # Errors
    /// [`TopoError::InvalidParam`] naming the field.
    pub fn validate(&self) -> Result<(), TopoError> {
        if !(self.arc_step_deg > 0.0 && self.arc_step_deg <= 90.0) {
            return Err(TopoError::param("arc_step_deg", "must be in (0, 90]"));
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err(TopoError::param("margin", "must be >= 0"));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy)]
struct Node {
    p: Point,
    /// Unit directions of the two boundary sides of the grown obstacle meeting at `p`.
    e_prev: Vector,
    e_next: Vector,
}

impl Node {
    /// Is the line through `p` towards `q` a supporting line of the grown obstacle at `p`?
    fn tangent_towards(&self, q: Point) -> bool {
        let u = q - self.p;
        let l2 = u.norm_squared();
        if l2 == 0.0 {
            return false;
        }
        let s1 = u.perp(&self.e_prev);
        let s2 = u.perp(&self.e_next);
        s1 * s2 >= -1e-12 * l2
    }
}

/// A visibility graph over the circumscribed grown obstacles of an [`ObstacleSet`].
#[derive(Debug, Clone)]
pub struct VisibilityGraph {
    obstacles: ObstacleSet,
    radius: f64,
    nodes: Vec<Node>,
    adj: Vec<Vec<(u32, f64)>>,
}

fn dir(theta: f64) -> Vector {
    Vector::new(theta.cos(), theta.sin())
}

/// Corner nodes of the circumscribed polygon of the arc of radius `big_r` around `c`,
/// from angle `phi0` sweeping `alpha > 0` counter-clockwise.
fn arc_nodes(c: Point, big_r: f64, phi0: f64, alpha: f64, step: f64, out: &mut Vec<Node>) {
    let k = ((alpha / step).ceil() as usize).max(1);
    let delta = alpha / k as f64;
    let rr = big_r / (delta / 2.0).cos();
    for j in 0..k {
        let a0 = phi0 + j as f64 * delta;
        let a1 = a0 + delta;
        let p = c + dir(a0 + delta / 2.0) * rr;
        let t0 = c + dir(a0) * big_r;
        let t1 = c + dir(a1) * big_r;
        let (e_prev, e_next) = ((t0 - p).normalize(), (t1 - p).normalize());
        out.push(Node { p, e_prev, e_next });
    }
}

fn ring_nodes(ring: &[Point], big_r: f64, step: f64, out: &mut Vec<Node>) {
    let n = ring.len();
    let area2: f64 = (0..n)
        .map(|i| ring[i].coords.perp(&ring[(i + 1) % n].coords))
        .sum();
    let pts: Vec<Point> = if area2 >= 0.0 {
        ring.to_vec()
    } else {
        ring.iter().rev().copied().collect()
    };
    for i in 0..n {
        let u = pts[(i + n - 1) % n];
        let v = pts[i];
        let w = pts[(i + 1) % n];
        let e1 = v - u;
        let e2 = w - v;
        let turn = e1.perp(&e2).atan2(e1.dot(&e2));
        if turn <= 1e-9 {
            continue; // reflex or straight: never on a shortest path
        }
        let n1 = Vector::new(e1.y, -e1.x);
        arc_nodes(v, big_r, n1.y.atan2(n1.x), turn, step, out);
    }
}

impl VisibilityGraph {
    /// Build the graph for a disc of `radius` among `obstacles` (polygons, circles and
    /// segments; the bounds are walls whose corners are never on a shortest path).
    ///
    /// # Errors
    /// [`TopoError::InvalidParam`] for a negative radius, a step outside (0°, 90°] or a
    /// negative margin.
    pub fn build(
        obstacles: &ObstacleSet,
        radius: f64,
        params: &VisibilityParams,
    ) -> Result<Self, TopoError> {
        if !(radius.is_finite() && radius >= 0.0) {
            return Err(TopoError::param("radius", format!("{radius} must be >= 0")));
        }
        params.validate()?;
        let step = params.arc_step_deg.to_radians();
        let big_r = radius + params.margin.max(1e-9);
        let mut raw = Vec::new();
        for shape in obstacles.shapes() {
            match shape {
                Obstacle::Polygon(ring) => ring_nodes(ring, big_r, step, &mut raw),
                Obstacle::Circle {
                    center,
                    radius: rho,
                } => arc_nodes(
                    *center,
                    big_r + rho,
                    0.0,
                    std::f64::consts::TAU,
                    step,
                    &mut raw,
                ),
                Obstacle::Segment(a, b) => {
                    let e = b - a;
                    let nr = Vector::new(e.y, -e.x);
                    let pi = std::f64::consts::PI;
                    // around b: from the right normal, half a turn counter-clockwise
                    arc_nodes(*b, big_r, nr.y.atan2(nr.x), pi, step, &mut raw);
                    arc_nodes(*a, big_r, (-nr.y).atan2(-nr.x), pi, step, &mut raw);
                }
            }
        }
        let nodes: Vec<Node> = raw
            .into_iter()
            .filter(|n| !obstacles.disc_collides(n.p, radius))
            .collect();
        let adj: Vec<Vec<(u32, f64)>> = (0..nodes.len())
            .into_par_iter()
            .map(|i| {
                let ni = nodes[i];
                let mut out = Vec::new();
                for (j, nj) in nodes.iter().enumerate() {
                    if j == i || !ni.tangent_towards(nj.p) || !nj.tangent_towards(ni.p) {
                        continue;
                    }
                    if obstacles.segment_clear(ni.p, nj.p, radius) {
                        out.push((j as u32, (nj.p - ni.p).norm()));
                    }
                }
                out
            })
            .collect();
        Ok(VisibilityGraph {
            obstacles: obstacles.clone(),
            radius,
            nodes,
            adj,
        })
    }

    /// Number of nodes (circumscribed-arc corners in free space).
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Number of undirected edges.
    pub fn edge_count(&self) -> usize {
        self.adj.iter().map(Vec::len).sum::<usize>() / 2
    }

    /// The robot radius the graph was built for.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Shortest collision-free path from `start` to `goal` in this graph (see the module
    /// documentation for how close that is to the true optimum). `O(N)` joins plus A*.
    ///
    /// # Errors
    /// [`TopoError::StartInvalid`] / [`TopoError::GoalInvalid`] when the disc collides
    /// there; [`TopoError::NoPath`] when the goal is unreachable.
    pub fn shortest_path(&self, start: Point, goal: Point) -> Result<Path, TopoError> {
        let o = &self.obstacles;
        let r = self.radius;
        if o.disc_collides(start, r) {
            return Err(TopoError::StartInvalid {
                x: start.x,
                y: start.y,
            });
        }
        if o.disc_collides(goal, r) {
            return Err(TopoError::GoalInvalid {
                x: goal.x,
                y: goal.y,
            });
        }
        if o.segment_clear(start, goal, r) {
            return Ok(Path::from_points(vec![start, goal]));
        }
        let join = |q: Point| -> Vec<(u32, f64)> {
            self.nodes
                .par_iter()
                .enumerate()
                .filter(|(_, n)| n.tangent_towards(q) && o.segment_clear(q, n.p, r))
                .map(|(j, n)| (j as u32, (n.p - q).norm()))
                .collect()
        };
        let from_start = join(start);
        let to_goal = join(goal);
        let n = self.nodes.len();
        // node ids: 0..n graph nodes, n = start, n + 1 = goal
        let (s_id, g_id) = (n as u32, n as u32 + 1);
        let mut goal_edge = vec![f64::INFINITY; n];
        for &(j, d) in &to_goal {
            goal_edge[j as usize] = d;
        }
        let h = |id: u32| -> f64 {
            if id == g_id {
                0.0
            } else if id == s_id {
                (goal - start).norm()
            } else {
                (goal - self.nodes[id as usize].p).norm()
            }
        };
        let mut dist = vec![f64::INFINITY; n + 2];
        let mut pred = vec![u32::MAX; n + 2];
        let mut heap = BinaryHeap::new();
        dist[s_id as usize] = 0.0;
        heap.push(Item(h(s_id), s_id));
        while let Some(Item(_, u)) = heap.pop() {
            if u == g_id {
                break;
            }
            let du = dist[u as usize];
            let mut relax = |v: u32, w: f64, heap: &mut BinaryHeap<Item>| {
                let nd = du + w;
                if nd < dist[v as usize] {
                    dist[v as usize] = nd;
                    pred[v as usize] = u;
                    heap.push(Item(nd + h(v), v));
                }
            };
            if u == s_id {
                for &(v, w) in &from_start {
                    relax(v, w, &mut heap);
                }
            } else {
                for &(v, w) in &self.adj[u as usize] {
                    relax(v, w, &mut heap);
                }
                let ge = goal_edge[u as usize];
                if ge.is_finite() {
                    relax(g_id, ge, &mut heap);
                }
            }
        }
        if !dist[g_id as usize].is_finite() {
            return Err(TopoError::NoPath {
                reason: "goal not reachable in the visibility graph".into(),
            });
        }
        let mut pts = vec![goal];
        let mut cur = pred[g_id as usize];
        while cur != s_id {
            pts.push(self.nodes[cur as usize].p);
            cur = pred[cur as usize];
        }
        pts.push(start);
        pts.reverse();
        Ok(Path::from_points(pts))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64) -> Point {
        Point::new(x, y)
    }

    #[test]
    fn around_a_square_matches_the_analytic_optimum() {
        // Square [-1,1]², disc r = 0.5, from (-3,0) to (3,0). Optimum: tangent lines to
        // the grown square's rounded corners; by symmetry it passes over the top.
        let mut o = ObstacleSet::new();
        o.add_polygon(&[p(-1., -1.), p(1., -1.), p(1., 1.), p(-1., 1.)])
            .unwrap();
        let r = 0.5;
        let vg = VisibilityGraph::build(&o, r, &VisibilityParams::default()).unwrap();
        let path = vg.shortest_path(p(-3.0, 0.0), p(3.0, 0.0)).unwrap();
        // analytic: from S=(-3,0) tangent to circle c=(-1,1) radius r, arc, straight top
        // of length 2, arc, tangent to G.
        let c = p(-1.0, 1.0);
        let d = (c - p(-3.0, 0.0)).norm();
        let tangent = (d * d - r * r).sqrt();
        // angle of tangent point seen from c, then arc up to angle pi/2
        let beta = (r / d).acos(); // angle at c between c->S and c->T
        let ang_cs = (p(-3.0, 0.0) - c).y.atan2((p(-3.0, 0.0) - c).x);
        let ang_t = ang_cs - beta + std::f64::consts::TAU; // upper-left tangent point
        let arc = (ang_t - std::f64::consts::FRAC_PI_2).abs() * r;
        let optimum = 2.0 * (tangent + arc) + 2.0;
        assert!(
            path.length >= optimum - 1e-6,
            "{} < {}",
            path.length,
            optimum
        );
        assert!(
            path.length <= optimum * 1.003,
            "{} vs {}",
            path.length,
            optimum
        );
        for w in path.points.windows(2) {
            assert!(o.segment_clear(w[0], w[1], r));
        }
    }

    #[test]
    fn sealed_room_has_no_path() {
        let mut o = ObstacleSet::new();
        o.set_bounds(0.0, 0.0, 10.0, 10.0).unwrap();
        // ring of four walls around (5,5)
        o.add_polygon(&[p(3., 3.), p(7., 3.), p(7., 3.2), p(3., 3.2)])
            .unwrap();
        o.add_polygon(&[p(3., 6.8), p(7., 6.8), p(7., 7.), p(3., 7.)])
            .unwrap();
        o.add_polygon(&[p(3., 3.), p(3.2, 3.), p(3.2, 7.), p(3., 7.)])
            .unwrap();
        o.add_polygon(&[p(6.8, 3.), p(7., 3.), p(7., 7.), p(6.8, 7.)])
            .unwrap();
        let vg = VisibilityGraph::build(&o, 0.2, &VisibilityParams::default()).unwrap();
        assert!(matches!(
            vg.shortest_path(p(5.0, 5.0), p(1.0, 1.0)),
            Err(TopoError::NoPath { .. })
        ));
        assert!(matches!(
            vg.shortest_path(p(3.1, 5.0), p(1.0, 1.0)),
            Err(TopoError::StartInvalid { .. })
        ));
    }
}
