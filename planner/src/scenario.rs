//! Synthetic planning scenarios (for `qexplore bench nbv`, the criterion benches, the
//! tests and the example): a known map state from which one decision is timed.

use crate::belief::{Belief, BeliefParams, Observation};
use crate::candidates::Frontier;
use crate::error::PlannerError;
use crate::gain::TripletMap;
use crate::geom::{Pose2, dist, wrap_angle};
use crate::nbv::{NbvParams, PlanContext};
use nalgebra::Matrix3;
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use topo_graph::prm::Prm;
use topo_graph::{DiscChecker, ObstacleSet, Point};

/// A map state to plan from.
pub struct Scenario {
    /// Metric belief (robot + landmarks).
    pub belief: Belief,
    /// Triplet views and ISCs.
    pub map: TripletMap,
    /// Known obstacles (with the bounds walls).
    pub obstacles: ObstacleSet,
    /// Frontiers.
    pub frontiers: Vec<Frontier>,
    /// Region.
    pub bounds: [f64; 4],
    /// True landmark positions.
    pub landmarks: Vec<(u32, [f64; 2])>,
}

impl Scenario {
    /// The planning context of the scenario (its belief, triplet map, obstacles,
    /// frontiers and bounds). O(1).
    pub fn context(&self) -> PlanContext<'_> {
        PlanContext {
            belief: &self.belief,
            map: &self.map,
            obstacles: &self.obstacles,
            frontiers: &self.frontiers,
            bounds: self.bounds,
        }
    }

    /// A roadmap over the scenario's bounds for a robot disc of `params.robot_radius`,
    /// built with `params.prm`. Cost of [`Prm::build`].
    pub fn roadmap(&self, params: &NbvParams) -> Result<Prm, PlannerError> {
        let topo = PlannerError::from;
        let checker = DiscChecker::new(&self.obstacles, params.robot_radius).map_err(topo)?;
        let b = self.bounds;
        Prm::build(
            &checker,
            Point::new(b[0], b[1]),
            Point::new(b[2], b[3]),
            params.prm.clone(),
        )
        .map_err(topo)
    }
}

/// Build a scenario from given landmarks and obstacle polygons: the robot at `start` has
/// seen every landmark once with a range (the belief holds them all), triplets within
/// sensor range of three earlier poses have views and an ISC in [0.2, 0.8], and four
/// frontiers lie at random free positions. Deterministic in `seed`.
pub fn scenario_from(
    bounds: [f64; 4],
    landmarks: Vec<(u32, [f64; 2])>,
    polygons: &[Vec<[f64; 2]>],
    start: Pose2,
    seed: u64,
) -> Result<Scenario, PlannerError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut obstacles = ObstacleSet::new();
    obstacles
        .set_bounds(bounds[0], bounds[1], bounds[2], bounds[3])
        .map_err(PlannerError::from)?;
    for poly in polygons {
        let pts: Vec<Point> = poly.iter().map(|p| Point::new(p[0], p[1])).collect();
        obstacles.add_polygon(&pts).map_err(PlannerError::from)?;
    }
    let params = BeliefParams::default();
    let mut belief = Belief::new(
        start,
        Matrix3::from_diagonal(&nalgebra::Vector3::new(0.01, 0.01, 0.001)),
        params.clone(),
    )?;
    let obs: Vec<Observation> = landmarks
        .iter()
        .map(|&(id, l)| Observation {
            id,
            bearing: wrap_angle((l[1] - start.y).atan2(l[0] - start.x) - start.theta),
            range: Some(dist(start.xy(), l).max(0.05)),
        })
        .collect();
    belief.update(&obs)?;
    let mut map = TripletMap::new(0.3);
    let range = params.sensor.max_range;
    for _ in 0..3 {
        let p = [
            rng.random_range(bounds[0] + 1.0..bounds[2] - 1.0),
            rng.random_range(bounds[1] + 1.0..bounds[3] - 1.0),
        ];
        let seen: Vec<u32> = landmarks
            .iter()
            .filter(|l| dist(l.1, p) <= range)
            .map(|l| l.0)
            .collect();
        map.record_view(p, &seen);
    }
    let keys: Vec<[u32; 3]> = map.records.keys().copied().collect();
    for k in keys {
        map.set_isc(k, rng.random_range(0.2..0.8))?;
    }
    let mut frontiers = Vec::new();
    let mut tries = 0;
    while frontiers.len() < 4 && tries < 400 {
        tries += 1;
        let p = [
            rng.random_range(bounds[0] + 0.5..bounds[2] - 0.5),
            rng.random_range(bounds[1] + 0.5..bounds[3] - 0.5),
        ];
        if obstacles.distance(Point::new(p[0], p[1])) > 0.5 {
            frontiers.push(Frontier {
                position: p,
                size: rng.random_range(0.5..3.0),
            });
        }
    }
    Ok(Scenario {
        belief,
        map,
        obstacles,
        frontiers,
        bounds,
        landmarks,
    })
}

/// A random 20 m × 20 m scenario with `n` landmarks and five box obstacles.
pub fn random_scenario(n: usize, seed: u64) -> Result<Scenario, PlannerError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(0x5EED));
    let bounds = [0.0, 0.0, 20.0, 20.0];
    let mut boxes: Vec<Vec<[f64; 2]>> = Vec::new();
    for _ in 0..5 {
        let cx = rng.random_range(3.0..17.0);
        let cy = rng.random_range(3.0..17.0);
        if dist([cx, cy], [10.0, 10.0]) < 3.0 {
            continue;
        }
        let w = rng.random_range(0.5..1.5);
        let h = rng.random_range(0.5..1.5);
        boxes.push(vec![
            [cx - w, cy - h],
            [cx + w, cy - h],
            [cx + w, cy + h],
            [cx - w, cy + h],
        ]);
    }
    let inside_box = |p: [f64; 2]| {
        boxes.iter().any(|b| {
            p[0] > b[0][0] - 0.4
                && p[0] < b[1][0] + 0.4
                && p[1] > b[0][1] - 0.4
                && p[1] < b[2][1] + 0.4
        })
    };
    let mut landmarks = Vec::new();
    let mut id = 1;
    while landmarks.len() < n {
        let p = [rng.random_range(1.0..19.0), rng.random_range(1.0..19.0)];
        if inside_box(p) || dist(p, [10.0, 10.0]) < 1.0 {
            continue;
        }
        landmarks.push((id, p));
        id += 1;
    }
    scenario_from(bounds, landmarks, &boxes, Pose2::new(10.0, 10.0, 0.0), seed)
}
