//! Placing the start and the landmarks in a layout, and the final check: the world
//! validates and every landmark is reachable.

use nalgebra::Point2;
use rand::RngExt;
use rand::rngs::ChaCha8Rng;

use super::layout::{Box2, Layout, boxes_near, round_mm, uni};
use super::{GRID_CELL, GenParams};
use crate::error::EvalError;
use crate::reach::{self, ClearanceGrid};
use crate::world::{Landmark, Obstacle, Pose, RobotSpec, SensorSpec, World};

/// Place the start and the landmarks in `layout` and check the result; `Ok(Err(why))`
/// asks for another layout.
pub(super) fn finish(
    p: &GenParams,
    size: f64,
    layout: &Layout,
    rng: &mut ChaCha8Rng,
) -> Result<Result<World, String>, EvalError> {
    let obstacles: Vec<Obstacle> = layout
        .polys
        .iter()
        .map(|poly| Obstacle {
            polygon: poly
                .iter()
                .map(|v| [round_mm(v.x), round_mm(v.y)])
                .collect(),
        })
        .collect();
    let mut world = World {
        name: format!("{}-s{}-{}m", p.kind, p.seed, size),
        bounds: [0.0, 0.0, round_mm(layout.w), round_mm(layout.h)],
        landmarks: Vec::new(),
        obstacles,
        start: Pose {
            x: layout.w / 2.0,
            y: layout.h / 2.0,
            theta: 0.0,
        },
        robot: RobotSpec {
            radius: p.robot_radius,
            ..RobotSpec::default()
        },
        sensor: SensorSpec::default(),
    };
    let lm_clear = p.landmark_radius + p.landmark_clearance;
    let rho = p.min_passage / 2.0 - 0.6 * GRID_CELL;
    let cap = p.start_clearance.max(lm_clear).max(rho) + 0.05;
    let grid = ClearanceGrid::new(&world, GRID_CELL, cap, false)?;
    let (nx, ny) = grid.dims();
    let (label, sizes) = grid.components(rho);
    let Some(main) = (0..sizes.len()).max_by_key(|&k| (sizes[k], usize::MAX - k)) else {
        return Ok(Err("no free space at the passage radius".into()));
    };
    let main = main as u32;
    let in_main = |k: usize| label[k] == main;
    // Start.
    let starts: Vec<usize> = (0..nx * ny)
        .filter(|&k| in_main(k) && grid.clearance(k % nx, k / nx) >= p.start_clearance)
        .collect();
    if starts.is_empty() {
        return Ok(Err("no start position with the required clearance".into()));
    }
    let k = starts[rng.random_range(0..starts.len())];
    let s = grid.centre(k % nx, k / nx);
    world.start = Pose {
        x: round_mm(s.x),
        y: round_mm(s.y),
        theta: round_mm(uni(rng, -std::f64::consts::PI, std::f64::consts::PI)),
    };
    let start = Point2::new(world.start.x, world.start.y);
    // Landmarks.
    let free_cells = (0..ny)
        .flat_map(|j| (0..nx).map(move |i| (i, j)))
        .filter(|&(i, j)| grid.free(i, j, p.robot_radius))
        .count();
    let free_area = free_cells as f64 * GRID_CELL * GRID_CELL;
    let n =
        ((free_area / p.landmark_area).round() as usize).clamp(p.min_landmarks, p.max_landmarks);
    let cands: Vec<usize> = (0..nx * ny)
        .filter(|&k| in_main(k) && grid.clearance(k % nx, k / nx) >= lm_clear)
        .collect();
    let near_wall = lm_clear + 0.4;
    // Clearance of a point to the walls and obstacles, exact up to `near_wall` (larger
    // values are reported as `near_wall`): only obstacles whose boxes come that close
    // are visited.
    let rings: Vec<(Box2, &[[f64; 2]])> = world
        .obstacles
        .iter()
        .map(|o| (reach::bbox(&o.points()), o.polygon.as_slice()))
        .collect();
    let b = world.bounds;
    let clearance = |q: &Point2<f64>| {
        let mut d = (q.x - b[0])
            .min(b[2] - q.x)
            .min(q.y - b[1])
            .min(b[3] - q.y)
            .min(near_wall);
        let qb = (*q, *q);
        for (bb, ring) in &rings {
            if boxes_near(&qb, bb, d) {
                d = d.min(reach::polygon_distance_xy(q.x, q.y, ring));
            }
        }
        d
    };
    let min_spacing = 2.0 * p.landmark_radius + p.landmark_clearance;
    let mut spacing = (0.6 * (free_area / n.max(1) as f64).sqrt()).clamp(1.0, 4.0);
    let mut pts: Vec<Point2<f64>> = Vec::new();
    if !cands.is_empty() {
        'rounds: loop {
            for _ in 0..60 * n {
                if pts.len() >= n {
                    break 'rounds;
                }
                let k = cands[rng.random_range(0..cands.len())];
                let c = grid.centre(k % nx, k / nx);
                let q = Point2::new(
                    round_mm(c.x + uni(rng, -0.5, 0.5) * GRID_CELL),
                    round_mm(c.y + uni(rng, -0.5, 0.5) * GRID_CELL),
                );
                let clear = clearance(&q);
                if clear < lm_clear
                    || (q - start).norm() < lm_clear + p.robot_radius
                    || pts.iter().any(|o| (q - o).norm() < spacing)
                {
                    continue;
                }
                if clear >= near_wall && rng.random_bool(0.5) {
                    continue;
                }
                pts.push(q);
            }
            if spacing <= min_spacing {
                break;
            }
            spacing = (spacing * 0.8).max(min_spacing);
        }
    }
    if pts.len() < p.min_landmarks {
        return Ok(Err(format!(
            "room for only {} of {} landmarks",
            pts.len(),
            p.min_landmarks
        )));
    }
    world.landmarks = pts
        .iter()
        .enumerate()
        .map(|(k, q)| Landmark {
            id: k as u32 + 1,
            x: q.x,
            y: q.y,
            radius: p.landmark_radius,
        })
        .collect();
    world.validate()?;
    let reachable = reach::reachable_landmarks(&world, p.robot_radius, GRID_CELL)?;
    if reachable.len() != world.landmarks.len() {
        return Ok(Err(format!(
            "{} of {} landmarks reachable",
            reachable.len(),
            world.landmarks.len()
        )));
    }
    Ok(Ok(world))
}
