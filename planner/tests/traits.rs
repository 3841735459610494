//! The planner's public traits implemented from outside the crate, and the focused-mapping
//! pipeline driven through them.

use nalgebra::{DMatrix, Matrix3};
use planner::Pose2;
use planner::belief::{Belief, BeliefParams, Observation, OdometryNoise, SensorNoise};
use planner::focused::{
    CollisionModel, FocusParams, LandmarkPrior, NearestObstacle, RelaxationSettings,
    brute_force_select, greedy_select, path_collision_probabilities, predict_path_covariance,
    relaxation_bound, select_focused_landmarks,
};
use planner::focused_bench::random_bearing_instance;
use planner::pursuit::{Clearance, NoObstacles, PurePursuit, PursuitParams};
use proptest::prelude::*;
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;

/// A corridor wall at y = `y` (below the robot), implemented outside the crate.
struct Wall {
    y: f64,
}

impl Clearance for Wall {
    fn clearance(&self, p: [f64; 2]) -> f64 {
        p[1] - self.y
    }
}

impl NearestObstacle for Wall {
    fn nearest_obstacle(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        Some([p[0], self.y])
    }
}

#[test]
fn external_clearance_slows_the_controller() {
    let mut free = PurePursuit::new(PursuitParams::default()).unwrap();
    let mut near = free.clone();
    free.set_path(&[[0.0, 0.0], [5.0, 0.0]]).unwrap();
    near.set_path(&[[0.0, 0.0], [5.0, 0.0]]).unwrap();
    let wall = Wall { y: -0.1 };
    let mut pose = Pose2::new(0.0, 0.0, 0.0);
    let (mut vf, mut vn) = (0.0, 0.0);
    for _ in 0..30 {
        vf = free.step(pose, 0.1, &NoObstacles).unwrap().v;
        vn = near.step(pose, 0.1, &wall).unwrap().v;
        pose.x += 0.02;
    }
    assert!(vn < 0.5 * vf, "near {vn} free {vf}");
}

#[test]
fn focused_landmarks_lower_the_worst_collision_probability() {
    // A 6 m corridor run along y = 0 next to a wall at y = −0.45; landmarks beside it.
    let path: Vec<Pose2> = (0..=60)
        .map(|i| Pose2::new(i as f64 * 0.1, 0.0, 0.0))
        .collect();
    let mut b = Belief::new(
        Pose2::default(),
        Matrix3::from_diagonal(&nalgebra::Vector3::new(4e-4, 4e-4, 1e-4)),
        BeliefParams::default(),
    )
    .unwrap();
    let truth: [(u32, [f64; 2]); 3] = [(1, [2.0, 1.5]), (2, [4.0, 1.5]), (3, [6.0, -2.0])];
    let obs: Vec<Observation> = truth
        .iter()
        .map(|&(id, l)| Observation {
            id,
            bearing: l[1].atan2(l[0]),
            range: Some(l[0].hypot(l[1])),
        })
        .collect();
    b.update(&obs).unwrap();
    let ids: Vec<u32> = truth.iter().map(|t| t.0).collect();
    let joint = b.joint_covariance(&ids).unwrap();
    let lms: Vec<LandmarkPrior> = ids
        .iter()
        .map(|&id| LandmarkPrior {
            id,
            position: b.landmark(id).unwrap().0,
        })
        .collect();
    let wall = Wall { y: -0.45 };
    let noisy = OdometryNoise {
        trans_per_m: 4e-3,
        rot_per_m: 2e-3,
        ..OdometryNoise::default()
    };
    let params = FocusParams {
        model: CollisionModel::HalfPlane,
        ..FocusParams::default()
    };
    let sel = select_focused_landmarks(
        &joint,
        &lms,
        &path,
        &wall,
        &noisy,
        &SensorNoise::default(),
        &params,
    )
    .unwrap();
    assert!(!sel.landmarks.is_empty(), "{sel:?}");
    assert!(
        *sel.worst_after.last().unwrap() < sel.worst_without,
        "{sel:?}"
    );
    // The covariance prediction without landmarks grows along the path.
    let p0 = DMatrix::from_column_slice(3, 3, b.pose_covariance().as_slice());
    let covs = predict_path_covariance(&p0, &[], &path, &noisy, &SensorNoise::default()).unwrap();
    assert!(covs.last().unwrap()[(1, 1)] > covs[0][(1, 1)]);
    let (probs, worst) =
        path_collision_probabilities(&path, &covs, &wall, 0.2, CollisionModel::SeedExp);
    assert_eq!(probs.len(), path.len());
    assert!(worst > 0.0 && worst <= 1.0);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]
    #[test]
    fn greedy_never_beats_brute_and_bound_dominates(seed in 0u64..1000, l in 1usize..3, k in 1usize..4) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let p = random_bearing_instance(&mut rng, l, 8, k, 0.5, 0.02);
        let g = greedy_select(&p).unwrap();
        let bf = brute_force_select(&p, 10_000).unwrap().unwrap();
        let r = relaxation_bound(&p, &RelaxationSettings::default()).unwrap();
        prop_assert!(g.log_det <= bf.log_det + 1e-9);
        prop_assert!(bf.log_det <= r.bound + 1e-9);
        prop_assert_eq!(g.chosen.len(), k);
    }
}
