//! The next-best-view decision.
//!
//! **Score** of a candidate = `w_info·(observed + composed + explore)` − `w_collision·P_max`
//! − `w_path·cost`, with the gain terms of [`crate::gain`] from its two-stage scorer: stage
//! A (the view-geometry surrogate) for every candidate, then stage B (the fast
//! single-triplet estimator) for the `gain.rescore_top` best by stage A. The re-scored
//! shortlist is ranked by its stage-B scores ahead of the rest (ranked by stage A);
//! `gain.stage` of each ranked candidate says which stage scored it. P_max the worst collision
//! probability along its PRM path ([`crate::focused`]: pose covariance predicted along the
//! path with the odometry noise and the range–bearing measurements of visible landmarks,
//! whose own covariance is added to the measurement noise; nearest obstacle point from the
//! known obstacles), and the PRM path cost. The collision term needs the path, so it is
//! evaluated for the `collision_top` best candidates by the other terms (lazy evaluation:
//! the penalty only lowers scores); the best of those becomes the goal.
//!
//! **Where it runs.** [`decide`] is one decision on the data a host hands it; the
//! exploration core ([`crate::explorer::Explorer`], through its
//! [`crate::explorer::NbvPolicy`]) calls it at every decision with the qualitative map,
//! the known obstacles, the frontiers and the persistent roadmap.

use crate::belief::{Belief, BeliefParams, Odometry, SensorNoise, range_bearing};
use crate::candidates::{
    Candidate, CandidateKind, CandidateParams, Frontier, generate, price, visible_landmarks,
};
use crate::error::{PlannerError, check_count, check_range, within};
use crate::focused::{CollisionModel, NearestObstacle, collision_probability};
use crate::gain::{
    GainContext, GainParams, GainStage, GainTerms, LandmarkGauss, TripletMap, belief_landmarks,
};
use crate::geom::{Pose2, dist, wrap_angle};
use nalgebra::{Matrix2, Matrix3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;
use topo_graph::prm::{Prm, PrmParams};
use topo_graph::{DiscChecker, ObstacleSet, Point};

/// Weights and switches of the decision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NbvParams {
    /// Candidate generation.
    pub candidates: CandidateParams,
    /// Gain model.
    pub gain: GainParams,
    /// Weight of the information gain.
    pub info_weight: f64,
    /// Exploration value of a frontier per metre of its size.
    pub explore_weight: f64,
    /// Weight of the worst collision probability along the path.
    pub collision_weight: f64,
    /// Weight of the path cost (per metre).
    pub path_weight: f64,
    /// Collision model.
    pub collision_model: CollisionModel,
    /// Candidates (best by the other terms) whose path collision risk is evaluated.
    pub collision_top: usize,
    /// Path discretisation for the collision prediction (m).
    pub path_step: f64,
    /// Robot radius (m).
    pub robot_radius: f64,
    /// Line-of-sight margin at a landmark (its cylinder radius, m).
    pub landmark_clearance: f64,
    /// Alternatives reported with a decision.
    pub report_top: usize,
    /// PRM parameters.
    pub prm: PrmParams,
    /// When fewer than this fraction of the generated candidates are reachable, the PRM
    /// is grown by `grow_samples` and searched again, at most `grow_rounds` times.
    pub min_reachable_fraction: f64,
    /// Samples added per growth round.
    pub grow_samples: usize,
    /// Growth rounds per decision at most (0 turns growth off).
    pub grow_rounds: usize,
    /// Landmark-view candidates scored per decision at most: the reachable ones with the
    /// lowest path cost (ties in generation order); frontier candidates are all kept. A
    /// planning horizon that bounds a decision's cost as the map grows (0 = no bound).
    pub max_candidates: usize,
    /// Of two landmark-view candidates closer than this (m) that would see the same
    /// landmarks, only the one with the lower path cost is scored (generation order on
    /// ties): ring points of neighbouring landmarks often fall a few centimetres apart,
    /// and their gains differ by next to nothing (a view within the map's view spacing of
    /// another adds nothing to a triplet). 0 keeps every candidate.
    pub dedup_distance: f64,
}

impl Default for NbvParams {
    fn default() -> Self {
        NbvParams {
            candidates: CandidateParams::default(),
            gain: GainParams::default(),
            info_weight: 1.0,
            explore_weight: 2.0,
            collision_weight: 5.0,
            path_weight: 0.05,
            collision_model: CollisionModel::HalfPlane,
            collision_top: 12,
            path_step: 0.25,
            robot_radius: 0.2,
            landmark_clearance: 0.3,
            report_top: 10,
            prm: PrmParams::default(),
            min_reachable_fraction: 0.5,
            grow_samples: 300,
            grow_rounds: 2,
            max_candidates: 400,
            dedup_distance: 0.25,
        }
    }
}

impl NbvParams {
    /// Check every field's range, the nested ones included; [`decide`] and the
    /// exploration core call this. Ranges: `candidates` by
    /// [`CandidateParams::validate`], `gain` by [`GainParams::validate`], `prm` by
    /// [`PrmParams::validate`] (their fields named `candidates.<field>`, `gain.<field>`,
    /// `prm.<field>`); `info_weight`, `explore_weight`, `collision_weight`, `path_weight`,
    /// `robot_radius`, `landmark_clearance` and `dedup_distance` finite and ≥ 0; `collision_top` in
    /// 1..=100 000; `path_step` finite and ≥ 0.01 m; `report_top` ≥ 1 (no upper bound: it
    /// is a cap); `min_reachable_fraction` in [0, 1]; `grow_rounds` ≤ 100; `grow_samples`
    /// ≤ 100 000 and ≥ 1 when `grow_rounds` > 0. O(R) for R candidate rings.
    ///
    /// # Errors
    /// [`PlannerError::InvalidParam`] / [`PlannerError::NonFinite`] naming the first bad field.
    pub fn validate(&self) -> Result<(), PlannerError> {
        self.candidates
            .validate()
            .map_err(|e| within("candidates", e))?;
        self.gain.validate().map_err(|e| within("gain", e))?;
        for (f, v) in [
            ("info_weight", self.info_weight),
            ("explore_weight", self.explore_weight),
            ("collision_weight", self.collision_weight),
            ("path_weight", self.path_weight),
            ("robot_radius", self.robot_radius),
            ("landmark_clearance", self.landmark_clearance),
            ("dedup_distance", self.dedup_distance),
        ] {
            check_range(f, v, 0.0, f64::INFINITY)?;
        }
        check_count("collision_top", self.collision_top, 1, 100_000)?;
        check_range("path_step", self.path_step, 0.01, f64::INFINITY)?;
        check_count("report_top", self.report_top, 1, usize::MAX)?;
        self.prm
            .validate()
            .map_err(|e| crate::error::topo_within("prm", e))?;
        check_range(
            "min_reachable_fraction",
            self.min_reachable_fraction,
            0.0,
            1.0,
        )?;
        check_count("grow_rounds", self.grow_rounds, 0, 100)?;
        let min_grow = usize::from(self.grow_rounds > 0);
        check_count("grow_samples", self.grow_samples, min_grow, 100_000).map_err(|e| {
            if self.grow_samples == 0 {
                PlannerError::invalid(
                    "grow_samples",
                    "must be >= 1 while grow_rounds > 0 (set grow_rounds to 0 to turn growth off)",
                )
            } else {
                e
            }
        })
    }
}

/// A scored candidate with its score terms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScoredCandidate {
    /// The viewpoint.
    pub pose: Pose2,
    /// Why it was generated.
    pub kind: CandidateKind,
    /// Landmarks it would see.
    pub visible: Vec<u32>,
    /// Gain terms.
    pub gain: GainTerms,
    /// PRM path cost (m).
    pub path_cost: f64,
    /// Worst collision probability along its path (`None` if not evaluated).
    pub collision: Option<f64>,
    /// The score (with the collision term only when evaluated).
    pub score: f64,
}

/// One planning decision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    /// The chosen viewpoint.
    pub goal: ScoredCandidate,
    /// Its PRM path from the robot (shortened).
    pub path: Vec<[f64; 2]>,
    /// Ranked alternatives (the goal first), at most `report_top`.
    pub ranked: Vec<ScoredCandidate>,
    /// Candidates generated (valid).
    pub candidates: usize,
    /// Of those, reachable on the PRM.
    pub reachable: usize,
    /// Triplets the map knows.
    pub triplets: usize,
    /// Wall time of the decision (ms).
    pub elapsed_ms: f64,
}

/// Everything a decision reads.
pub struct PlanContext<'a> {
    /// The metric belief.
    pub belief: &'a Belief,
    /// Triplet views and ISCs.
    pub map: &'a TripletMap,
    /// Known obstacles (TFG edges, walls).
    pub obstacles: &'a ObstacleSet,
    /// Frontiers.
    pub frontiers: &'a [Frontier],
    /// Region [xmin, ymin, xmax, ymax].
    pub bounds: [f64; 4],
}

/// Predict the worst collision probability along a polyline path from the belief's pose:
/// pose-only EKF (odometry noise per leg; range–bearing updates from visible landmarks
/// with their covariance added to the measurement noise). O(T·L). `params` should have
/// passed [`NbvParams::validate`] (as in [`decide`]).
pub fn path_collision_risk(
    path: &[[f64; 2]],
    belief: &Belief,
    landmarks: &BTreeMap<u32, LandmarkGauss>,
    lm_cov: &BTreeMap<u32, Matrix2<f64>>,
    obstacles: &dyn NearestObstacle,
    params: &NbvParams,
) -> f64 {
    let bp: &BeliefParams = belief.params();
    let sensor: SensorNoise = bp.sensor;
    let mut pose = belief.pose();
    let mut p: Matrix3<f64> = belief.pose_covariance();
    let mut worst: f64 = 0.0;
    // Valid parameters have path_step >= 0.01 (see NbvParams::validate); the floor only
    // keeps a direct call with an unchecked step from looping without end.
    let step = params.path_step.max(1e-3);
    let mut pts: Vec<Pose2> = Vec::new();
    for w in path.windows(2) {
        let seg = dist(w[0], w[1]);
        let n = (seg / step).ceil().max(1.0) as usize;
        let th = (w[1][1] - w[0][1]).atan2(w[1][0] - w[0][0]);
        for k in 1..=n {
            let t = k as f64 / n as f64;
            pts.push(Pose2::new(
                w[0][0] + t * (w[1][0] - w[0][0]),
                w[0][1] + t * (w[1][1] - w[0][1]),
                th,
            ));
        }
    }
    for q in pts {
        let ds = dist(pose.xy(), q.xy());
        let odo = Odometry {
            ds,
            dtheta: wrap_angle(q.theta - pose.theta),
        };
        let (_, f, g) = crate::belief::motion_model(pose, odo);
        p = f * p * f.transpose() + g * bp.odometry.covariance(odo) * g.transpose();
        pose = q;
        for (id, l) in landmarks {
            if !crate::focused::visible(&pose, l.mean, &sensor) {
                continue;
            }
            let Some((_, hp, hl)) = range_bearing(pose, l.mean) else {
                continue;
            };
            let lc = lm_cov.get(id).copied().unwrap_or_else(Matrix2::zeros);
            let r = Matrix2::new(
                sensor.range_noise.powi(2),
                0.0,
                0.0,
                sensor.azimuth_noise_deg.to_radians().powi(2),
            ) + hl * lc * hl.transpose();
            let s = hp * p * hp.transpose() + r;
            if let Some(si) = s.try_inverse() {
                let k = p * hp.transpose() * si;
                p -= k * hp * p;
                p = (p + p.transpose()) * 0.5;
            }
        }
        if let Some(o) = obstacles.nearest_obstacle(q.xy()) {
            let c2 = p.fixed_view::<2, 2>(0, 0).into_owned();
            worst = worst.max(collision_probability(
                q.xy(),
                &c2,
                o,
                params.robot_radius,
                params.collision_model,
            ));
        }
    }
    worst
}

/// Which candidates to score: a landmark-view candidate is dropped when one kept before
/// it — in the order of path cost, then index — lies closer than `distance` and would see
/// the same landmarks; frontier candidates are all kept (`distance` 0 keeps everything).
/// Deterministic. O(C·k) with a grid of cell `distance` (k candidates per neighbourhood).
fn dedup_candidates(cands: &[Candidate], visible: &[Vec<u32>], distance: f64) -> Vec<bool> {
    let mut keep = vec![true; cands.len()];
    if distance <= 0.0 {
        return keep;
    }
    let mut order: Vec<usize> = (0..cands.len())
        .filter(|&i| matches!(cands[i].kind, CandidateKind::Landmark(_)))
        .collect();
    order.sort_by(|&a, &b| {
        cands[a]
            .path_cost
            .total_cmp(&cands[b].path_cost)
            .then(a.cmp(&b))
    });
    let cell = |p: [f64; 2]| {
        [
            (p[0] / distance).floor() as i64,
            (p[1] / distance).floor() as i64,
        ]
    };
    let mut grid: BTreeMap<[i64; 2], Vec<usize>> = BTreeMap::new();
    for i in order {
        let p = cands[i].pose.xy();
        let [cx, cy] = cell(p);
        let dup = (-1..=1).any(|dx| {
            (-1..=1).any(|dy| {
                grid.get(&[cx + dx, cy + dy]).is_some_and(|list| {
                    list.iter().any(|&j| {
                        dist(cands[j].pose.xy(), p) < distance && visible[j] == visible[i]
                    })
                })
            })
        });
        if dup {
            keep[i] = false;
        } else {
            grid.entry([cx, cy]).or_default().push(i);
        }
    }
    keep
}

/// One planning decision over a context and a PRM (grown/validated lazily in place):
/// [`prepare`] then [`score`]. O(C·T_v·S) for C candidates, plus the PRM search. The
/// parameters are checked first ([`NbvParams::validate`]).
pub fn decide(
    ctx: &PlanContext<'_>,
    prm: &mut Prm,
    params: &NbvParams,
) -> Result<Decision, PlannerError> {
    let prepared = prepare(ctx, prm, params)?;
    score(ctx, prepared, params)
}

/// The geometric half of a decision ([`prepare`]): the reachable candidates that survive
/// the dedup, with the landmarks each would see, and the roadmap costs from the robot.
/// It reads the belief, the obstacles, the frontiers and the recorded view positions,
/// never an ISC, so it may be computed while the qualitative map propagates.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// Candidates to score, each with the landmark ids in view (ascending).
    work: Vec<(Candidate, Vec<u32>)>,
    /// Roadmap costs from the robot (paths to the best candidates).
    cost_map: topo_graph::prm::CostMap,
    /// Candidates generated (valid).
    candidates: usize,
    /// Of those, reachable on the PRM.
    reachable: usize,
    /// Wall time spent (ms).
    elapsed_ms: f64,
}

impl Prepared {
    /// Candidates left to score.
    pub fn len(&self) -> usize {
        self.work.len()
    }

    /// Whether no candidate is left to score.
    pub fn is_empty(&self) -> bool {
        self.work.is_empty()
    }
}

/// The first half of [`decide`]: generate the candidates ([`generate`]), price them on
/// the roadmap (growing it when it reaches too few), keep the `max_candidates` cheapest
/// landmark views, find the landmarks each would see and drop near-duplicates. Reads
/// `ctx.map` only for its recorded view positions. Errors as [`decide`] does when nothing
/// is generated or reachable. O(C·(L + PRM join)) for C candidates and L landmarks.
pub fn prepare(
    ctx: &PlanContext<'_>,
    prm: &mut Prm,
    params: &NbvParams,
) -> Result<Prepared, PlannerError> {
    let t0 = Instant::now();
    params.validate()?;
    let checker =
        DiscChecker::new(ctx.obstacles, params.robot_radius).map_err(PlannerError::from)?;
    let robot = ctx.belief.pose();
    let landmarks = ctx.belief.landmarks();
    let cands = generate(
        robot,
        &landmarks,
        ctx.map,
        ctx.frontiers,
        &checker,
        ctx.bounds,
        &params.candidates,
    );
    let n_generated = cands.len();
    if n_generated == 0 {
        return Err(PlannerError::NothingToExplore);
    }
    let mut cost_map = prm
        .cost_map(&checker, Point::new(robot.x, robot.y))
        .map_err(PlannerError::from)?;
    let mut priced = price(&cands, &cost_map, &checker);
    // A roadmap that reaches few of the candidates (e.g. a room whose doorway lost its
    // edges when new surfaces appeared) is grown and searched again.
    for _ in 0..params.grow_rounds {
        if priced.len() as f64 >= params.min_reachable_fraction * n_generated as f64 {
            break;
        }
        if prm.grow(&checker, params.grow_samples) == 0 {
            break;
        }
        cost_map = prm
            .cost_map(&checker, Point::new(robot.x, robot.y))
            .map_err(PlannerError::from)?;
        priced = price(&cands, &cost_map, &checker);
    }
    let mut cands = priced;
    let landmark_views = cands
        .iter()
        .filter(|c| matches!(c.kind, CandidateKind::Landmark(_)))
        .count();
    if params.max_candidates > 0 && landmark_views > params.max_candidates {
        // The cheapest landmark-view candidates by path cost, generation order on ties.
        let mut costs: Vec<(f64, usize)> = cands
            .iter()
            .enumerate()
            .filter(|(_, c)| matches!(c.kind, CandidateKind::Landmark(_)))
            .map(|(i, c)| (c.path_cost, i))
            .collect();
        costs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let keep: BTreeSet<usize> = costs[..params.max_candidates].iter().map(|c| c.1).collect();
        let mut i = 0;
        cands.retain(|c| {
            let k = !matches!(c.kind, CandidateKind::Landmark(_)) || keep.contains(&i);
            i += 1;
            k
        });
    }
    if cands.is_empty() {
        return Err(PlannerError::NoCandidate(format!(
            "{n_generated} candidates generated, none reachable on the PRM"
        )));
    }
    let sensor = ctx.belief.params().sensor;
    let visible: Vec<Vec<u32>> = cands
        .par_iter()
        .map(|c| {
            visible_landmarks(
                c.pose,
                &landmarks,
                ctx.obstacles,
                sensor.max_range,
                sensor.fov_deg.to_radians(),
                params.landmark_clearance,
            )
        })
        .collect();
    let keep = dedup_candidates(&cands, &visible, params.dedup_distance);
    let work: Vec<(Candidate, Vec<u32>)> = cands
        .iter()
        .zip(visible)
        .zip(keep)
        .filter_map(|((c, v), k)| k.then_some((*c, v)))
        .collect();
    Ok(Prepared {
        work,
        cost_map,
        candidates: n_generated,
        reachable: cands.len(),
        elapsed_ms: t0.elapsed().as_secs_f64() * 1e3,
    })
}

/// The second half of [`decide`]: score the [`prepare`]d candidates with the map's ISCs
/// (stage A for all, stage B for the `gain.rescore_top` best), evaluate the collision risk
/// of the `collision_top` best and pick the best one with a roadmap path. `ctx` must be the
/// context the candidates were prepared with, its map's ISCs now up to date.
/// O(C·T_v·S + collision_top·path).
pub fn score(
    ctx: &PlanContext<'_>,
    prepared: Prepared,
    params: &NbvParams,
) -> Result<Decision, PlannerError> {
    let t0 = Instant::now();
    params.validate()?;
    let Prepared {
        work,
        cost_map,
        candidates: n_generated,
        reachable,
        elapsed_ms: prep_ms,
    } = prepared;
    let checker =
        DiscChecker::new(ctx.obstacles, params.robot_radius).map_err(PlannerError::from)?;
    let gauss = belief_landmarks(ctx.belief);
    let lm_cov: BTreeMap<u32, Matrix2<f64>> = ctx
        .belief
        .landmark_ids()
        .into_iter()
        .filter_map(|id| ctx.belief.landmark(id).map(|(_, c)| (id, c)))
        .collect();
    let sensor = ctx.belief.params().sensor;
    let gctx = GainContext::new(&gauss, ctx.map, &params.gain, sensor.max_range);
    let requests: Vec<([f64; 2], &[u32])> = work
        .iter()
        .map(|(c, v)| (c.pose.xy(), v.as_slice()))
        .collect();
    let gains = gctx.gain_batch(&requests);
    let mut scored: Vec<ScoredCandidate> = work
        .into_iter()
        .zip(gains)
        .map(|((c, visible), mut gain)| {
            if let CandidateKind::Frontier(i) = c.kind {
                gain.explore = params.explore_weight
                    * ctx.frontiers.get(i).map(|f| f.size.max(0.0)).unwrap_or(0.0);
            }
            let score = params.info_weight * gain.total() - params.path_weight * c.path_cost;
            ScoredCandidate {
                pose: c.pose,
                kind: c.kind,
                visible,
                gain,
                path_cost: c.path_cost,
                collision: None,
                score,
            }
        })
        .collect();
    let by_score = |a: &ScoredCandidate, b: &ScoredCandidate| {
        b.score
            .total_cmp(&a.score)
            .then(a.pose.x.total_cmp(&b.pose.x))
            .then(a.pose.y.total_cmp(&b.pose.y))
    };
    scored.sort_by(by_score);
    // Stage B: the best `rescore_top` by stage A are re-scored with the single-triplet
    // estimator; they form the shortlist and stay ahead of the stage-A-only rest.
    let k = params.gain.rescore_top.min(scored.len());
    if k > 0 {
        let requests: Vec<([f64; 3], &[u32])> = scored[..k]
            .iter()
            .map(|s| ([s.pose.x, s.pose.y, s.pose.theta], s.visible.as_slice()))
            .collect();
        let terms = gctx.rescore(&requests);
        for (s, mut g) in scored[..k].iter_mut().zip(terms) {
            g.explore = s.gain.explore;
            s.gain = g;
            s.score = params.info_weight * s.gain.total() - params.path_weight * s.path_cost;
        }
    }
    let tier = |s: &ScoredCandidate| u8::from(s.gain.stage != GainStage::Estimator);
    let order =
        |a: &ScoredCandidate, b: &ScoredCandidate| tier(a).cmp(&tier(b)).then(by_score(a, b));
    scored.sort_by(order);
    // Lazy collision evaluation of the best few.
    let top = params.collision_top.max(1).min(scored.len());
    let paths: Vec<Option<Vec<[f64; 2]>>> = scored[..top]
        .par_iter()
        .map(|s| {
            cost_map
                .path_to(&checker, Point::new(s.pose.x, s.pose.y))
                .map(|p| p.points.iter().map(|q| [q.x, q.y]).collect())
        })
        .collect();
    let risks: Vec<Option<f64>> = paths
        .par_iter()
        .map(|p| {
            p.as_ref()
                .map(|p| path_collision_risk(p, ctx.belief, &gauss, &lm_cov, ctx.obstacles, params))
        })
        .collect();
    let mut head: Vec<(ScoredCandidate, Option<Vec<[f64; 2]>>)> =
        scored.drain(..top).zip(paths).collect();
    for ((s, _), r) in head.iter_mut().zip(&risks) {
        s.collision = *r;
        s.score -= params.collision_weight * r.unwrap_or(1.0);
    }
    head.sort_by(|a, b| order(&a.0, &b.0));
    let Some(best_idx) = head.iter().position(|h| h.1.is_some()) else {
        return Err(PlannerError::NoCandidate(
            "no path to the best candidates".into(),
        ));
    };
    let (goal, path) = head[best_idx].clone();
    let path = path.unwrap_or_default();
    let mut ranked: Vec<ScoredCandidate> = head.into_iter().map(|h| h.0).collect();
    ranked.extend(scored);
    ranked.truncate(params.report_top.max(1));
    Ok(Decision {
        goal,
        path,
        ranked,
        candidates: n_generated,
        reachable,
        triplets: ctx.map.records.len(),
        elapsed_ms: prep_ms + t0.elapsed().as_secs_f64() * 1e3,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field_of(r: Result<(), PlannerError>) -> String {
        match r {
            Err(PlannerError::InvalidParam { field, .. })
            | Err(PlannerError::NonFinite { field }) => field,
            other => panic!("expected a parameter error, got {other:?}"),
        }
    }

    #[test]
    fn validate_accepts_defaults_and_names_bad_fields() {
        assert!(NbvParams::default().validate().is_ok());
        // The exploration loop reports every candidate.
        let all = NbvParams {
            report_top: usize::MAX,
            ..NbvParams::default()
        };
        assert!(all.validate().is_ok());
        // Growth off with no growth samples is fine.
        let off = NbvParams {
            grow_rounds: 0,
            grow_samples: 0,
            ..NbvParams::default()
        };
        assert!(off.validate().is_ok());
        type Case = (fn(&mut NbvParams), &'static str);
        let cases: Vec<Case> = vec![
            (|p| p.info_weight = -1.0, "info_weight"),
            (|p| p.explore_weight = f64::NAN, "explore_weight"),
            (|p| p.collision_weight = f64::INFINITY, "collision_weight"),
            (|p| p.path_weight = -0.05, "path_weight"),
            (|p| p.collision_top = 0, "collision_top"),
            (|p| p.collision_top = 1 << 40, "collision_top"),
            (|p| p.path_step = 0.0, "path_step"),
            (|p| p.path_step = 1e-9, "path_step"),
            (|p| p.robot_radius = -0.2, "robot_radius"),
            (|p| p.landmark_clearance = f64::NAN, "landmark_clearance"),
            (|p| p.dedup_distance = -0.1, "dedup_distance"),
            (|p| p.report_top = 0, "report_top"),
            (|p| p.min_reachable_fraction = 1.5, "min_reachable_fraction"),
            (
                |p| p.min_reachable_fraction = -0.1,
                "min_reachable_fraction",
            ),
            (|p| p.grow_samples = 0, "grow_samples"),
            (|p| p.grow_samples = usize::MAX, "grow_samples"),
            (|p| p.grow_rounds = 1_000_000, "grow_rounds"),
            (|p| p.candidates.ring_radii.clear(), "candidates.ring_radii"),
            (
                |p| p.candidates.ring_radii[2] = -3.0,
                "candidates.ring_radii[2]",
            ),
            (|p| p.gain.alpha = f64::NAN, "gain.alpha"),
            (|p| p.gain.outer_samples = 1 << 30, "gain.outer_samples"),
            (
                |p| p.gain.estimator.fast.sigma_scale = 0.0,
                "gain.estimator.fast.sigma_scale",
            ),
            (|p| p.prm.samples = 0, "prm.samples"),
            (|p| p.prm.bridge_fraction = 2.0, "prm.bridge_fraction"),
        ];
        for (set, want) in cases {
            let mut p = NbvParams::default();
            set(&mut p);
            assert_eq!(field_of(p.validate()), want);
        }
    }

    #[test]
    fn dedup_keeps_the_cheapest_of_near_identical_views() {
        let c = |x: f64, cost: f64, kind| Candidate {
            pose: Pose2::new(x, 0.0, 0.0),
            kind,
            path_cost: cost,
        };
        let lm = CandidateKind::Landmark(1);
        let cands = vec![
            c(0.0, 2.0, lm),
            c(0.1, 1.0, lm), // near 0, same view, cheaper: kept
            c(0.2, 0.5, lm), // near 1 but sees other landmarks
            c(0.05, 3.0, CandidateKind::Frontier(0)), // frontiers are all kept
            c(1.0, 0.1, lm), // far from all
        ];
        let vis = vec![vec![1, 2], vec![1, 2], vec![1, 3], vec![1, 2], vec![1, 2]];
        assert_eq!(
            dedup_candidates(&cands, &vis, 0.25),
            vec![false, true, true, true, true]
        );
        assert!(dedup_candidates(&cands, &vis, 0.0).iter().all(|&k| k));
    }
}
