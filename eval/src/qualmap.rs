//! The explorer's qualitative map: one incremental single-triplet estimator per canonical
//! triplet fed with keyframe views as they arrive, and composition to the triplets never
//! seen together, on a `qmap::graph::TripletGraph`.
//!
//! **Views.** A keyframe is the robot's pose estimate and the azimuths of every landmark
//! the camera saw there. A canonical triplet `[a, b, c]` (`a < b < c`, AB:C) gets a view
//! at every keyframe that sees all three; when its next view arrives, the heading of the
//! previous one is set to the direction of the move between the two keyframe poses, in
//! the earlier pose's camera frame (`atan2` of the later position in that frame). Each
//! triplet keeps at most `max_views` views (later ones are ignored once it has them)
//! and only takes a view whose pose is at least `min_baseline` from its previous one.
//!
//! **Composition.** Every landmark seen gets its canonical triplet nodes in the graph;
//! observed triplets carry their estimate; the graph's automatic composition factors
//! (AB:C, BC:D → AB:D) join them, and the greedy single pass (or another
//! `qmap::graph::Method`) gives a marginal for every node: nodes not reached by any factor
//! chain from an observed one stay unknown (no estimate).

use std::collections::{BTreeMap, BTreeSet};

use qmap::dist::Dist;
use qmap::estimate::{EstimatorParams, Method as EstMethod, Noise, TripletEstimator, View};
use qmap::graph::{GraphParams, Method as PropMethod, TripletGraph, TripletId};
use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::record::{Estimate, Source};
use crate::sim::wrap_angle;

/// Parameters of the qualitative map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct QualMapParams {
    /// Single-triplet method used live.
    pub method: EstMethod,
    /// Azimuth noise assumed by the estimator (degrees).
    pub azimuth_noise_deg: f64,
    /// Heading noise assumed by the estimator (degrees).
    pub heading_noise_deg: f64,
    /// Views kept per triplet at most.
    pub max_views: usize,
    /// Minimum distance between a triplet's consecutive view poses (m).
    pub min_baseline: f64,
    /// Views a triplet needs before its estimate counts as observed (three views
    /// determine C; fewer leave a one-parameter family).
    pub min_views: usize,
    /// Whether to compose unseen triplets.
    pub compose: bool,
    /// Residual tolerance scale of the fast method (`qmap` `fast.sigma_scale`).
    pub fast_sigma_scale: f64,
}

impl Default for QualMapParams {
    fn default() -> Self {
        QualMapParams {
            method: EstMethod::Fast,
            azimuth_noise_deg: 1.0,
            heading_noise_deg: 3.0,
            max_views: 12,
            min_baseline: 0.6,
            min_views: 4,
            compose: true,
            fast_sigma_scale: 1.0,
        }
    }
}

#[derive(Debug, Clone)]
struct TripletTrack {
    est: TripletEstimator,
    last_pose: [f64; 3],
    views: usize,
}

/// The qualitative map (see the module documentation).
#[derive(Debug, Clone)]
pub struct QualMap {
    params: QualMapParams,
    est_params: EstimatorParams,
    seed: u64,
    tracks: BTreeMap<TripletId, TripletTrack>,
    observed: BTreeMap<TripletId, Dist>,
    composed: BTreeMap<TripletId, Dist>,
    landmarks: BTreeSet<u32>,
    graph: TripletGraph,
    failures: usize,
    keyframes: Vec<([f64; 3], Vec<u32>)>,
}

impl QualMap {
    /// An empty map. `seed` seeds the estimators (each triplet derives its own).
    pub fn new(params: QualMapParams, seed: u64) -> Result<QualMap, EvalError> {
        if params.max_views < 1 || params.max_views > qmap::estimate::MAX_VIEWS {
            return Err(EvalError::param("qualmap.max_views", "must be in 1..=64"));
        }
        let mut est_params = EstimatorParams::default();
        est_params.fast.sigma_scale = params.fast_sigma_scale;
        est_params
            .validate()
            .map_err(|e| EvalError::param("qualmap.fast_sigma_scale", e.to_string()))?;
        Ok(QualMap {
            params,
            est_params,
            seed,
            tracks: BTreeMap::new(),
            observed: BTreeMap::new(),
            composed: BTreeMap::new(),
            landmarks: BTreeSet::new(),
            graph: TripletGraph::new(GraphParams::default()),
            failures: 0,
            keyframes: Vec::new(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &QualMapParams {
        &self.params
    }

    /// Add one keyframe: the camera pose estimate `[x, y, θ]` and the measured azimuth
    /// of every landmark seen there (id → rad). Returns the triplets whose estimate
    /// changed. `O(k³ · estimator)` for `k` landmarks seen.
    pub fn add_keyframe(
        &mut self,
        pose: [f64; 3],
        azimuths: &BTreeMap<u32, f64>,
    ) -> Result<Vec<TripletId>, EvalError> {
        let up = |e: qmap::error::QmapError| EvalError::Upstream(e.to_string());
        self.keyframes
            .push((pose, azimuths.keys().copied().collect()));
        for &id in azimuths.keys() {
            if self.landmarks.insert(id) {
                self.graph.add_landmark(id);
                if self.params.compose {
                    // Canonical nodes among the landmarks known so far.
                    let known: Vec<u32> = self.landmarks.iter().copied().collect();
                    for i in 0..known.len() {
                        for j in (i + 1)..known.len() {
                            let mut t = [known[i], known[j], id];
                            t.sort_unstable();
                            if t[0] != t[1] && t[1] != t[2] && !self.graph.contains(t) {
                                self.graph.add_node(t).map_err(up)?;
                            }
                        }
                    }
                }
            }
        }
        let ids: Vec<u32> = azimuths.keys().copied().collect();
        let noise = Noise::from_deg(self.params.azimuth_noise_deg, self.params.heading_noise_deg);
        let mut changed = Vec::new();
        for i in 0..ids.len() {
            for j in (i + 1)..ids.len() {
                for k in (j + 1)..ids.len() {
                    let t = [ids[i], ids[j], ids[k]];
                    let view = View {
                        a: azimuths[&t[0]],
                        b: azimuths[&t[1]],
                        c: azimuths[&t[2]],
                        heading: None,
                    };
                    let track = match self.tracks.get_mut(&t) {
                        Some(tr) => tr,
                        None => {
                            let s = self.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
                                ^ ((t[0] as u64) << 42 | (t[1] as u64) << 21 | t[2] as u64);
                            let est = TripletEstimator::new(
                                self.params.method,
                                noise,
                                self.est_params,
                                s,
                            )
                            .map_err(up)?;
                            self.tracks.entry(t).or_insert(TripletTrack {
                                est,
                                last_pose: pose,
                                views: 0,
                            })
                        }
                    };
                    if track.views >= self.params.max_views {
                        continue;
                    }
                    if track.views > 0 {
                        let lp = track.last_pose;
                        let (dx, dy) = (pose[0] - lp[0], pose[1] - lp[1]);
                        if (dx * dx + dy * dy).sqrt() < self.params.min_baseline {
                            continue;
                        }
                        let heading = wrap_angle(dy.atan2(dx) - lp[2]);
                        if track.est.set_last_heading(heading).is_err() {
                            continue;
                        }
                    }
                    // A degenerate view (e.g. the camera on the line AB) is skipped: the
                    // estimator stays unchanged and the triplet waits for a better view.
                    let mut trial = track.est.clone();
                    match trial.add_view(view) {
                        Ok(_) => {
                            track.est = trial;
                            track.views += 1;
                            track.last_pose = pose;
                            if track.views >= self.params.min_views {
                                self.observed.insert(t, track.est.distribution().clone());
                                changed.push(t);
                            }
                        }
                        Err(_) => self.failures += 1,
                    }
                }
            }
        }
        Ok(changed)
    }

    /// Recompute the composed estimates of the unobserved triplets with `method`.
    /// `O(propagation)`.
    pub fn propagate(&mut self, method: &PropMethod) -> Result<(), EvalError> {
        self.composed.clear();
        if !self.params.compose || self.observed.is_empty() {
            return Ok(());
        }
        let up = |e: qmap::error::QmapError| EvalError::Upstream(e.to_string());
        for (id, d) in &self.observed {
            self.graph.observe(*id, Some(d.clone())).map_err(up)?;
        }
        let m = self.graph.propagate(method).map_err(up)?;
        for (v, id) in m.ids.iter().enumerate() {
            if !m.observed[v] && m.reached[v] && !self.observed.contains_key(id) {
                self.composed.insert(*id, m.dists[v].clone());
            }
        }
        Ok(())
    }

    /// The estimate of a triplet (observed first, else composed).
    pub fn get(&self, id: TripletId) -> Option<(&Dist, Source)> {
        if let Some(d) = self.observed.get(&id) {
            return Some((d, Source::Observed));
        }
        self.composed.get(&id).map(|d| (d, Source::Composed))
    }

    /// Number of views a triplet has.
    pub fn views(&self, id: TripletId) -> usize {
        self.tracks.get(&id).map_or(0, |t| t.views)
    }

    /// Observed triplets and their distributions.
    pub fn observed(&self) -> &BTreeMap<TripletId, Dist> {
        &self.observed
    }

    /// Composed triplets and their distributions.
    pub fn composed(&self) -> &BTreeMap<TripletId, Dist> {
        &self.composed
    }

    /// The triplet graph (canonical nodes of the landmarks seen, observed estimates set
    /// as of the last [`QualMap::propagate`]).
    pub fn graph(&self) -> &TripletGraph {
        &self.graph
    }

    /// Landmarks seen at least once, sorted.
    pub fn landmarks(&self) -> Vec<u32> {
        self.landmarks.iter().copied().collect()
    }

    /// Every keyframe so far: pose estimate and the landmark ids seen.
    pub fn keyframes(&self) -> &[([f64; 3], Vec<u32>)] {
        &self.keyframes
    }

    /// Views the estimator rejected as degenerate so far.
    pub fn rejected_views(&self) -> usize {
        self.failures
    }

    /// All estimates, canonical ids in lexicographic order.
    pub fn estimates(&self) -> Vec<Estimate> {
        let mut out: Vec<Estimate> = self
            .observed
            .iter()
            .map(|(id, d)| Estimate {
                id: *id,
                p: d.probs().to_vec(),
                source: Source::Observed,
            })
            .chain(self.composed.iter().map(|(id, d)| Estimate {
                id: *id,
                p: d.probs().to_vec(),
                source: Source::Composed,
            }))
            .collect();
        out.sort_by_key(|e| e.id);
        out
    }
}
