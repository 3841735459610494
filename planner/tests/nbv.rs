//! The embeddable planner in a closed loop with a hand-written robot (no simulator crate).

use nalgebra::Matrix3;
use planner::Pose2;
use planner::belief::{Observation, Odometry};
use planner::candidates::{CandidateParams, Frontier};
use planner::geom::wrap_angle;
use planner::nbv::{CycleInput, NbvPlanner, PlannerParams};
use planner::pursuit::unicycle_step;

fn sense(truth: Pose2, landmarks: &[(u32, [f64; 2])]) -> Vec<Observation> {
    landmarks
        .iter()
        .filter_map(|&(id, l)| {
            let (dx, dy) = (l[0] - truth.x, l[1] - truth.y);
            let r = dx.hypot(dy);
            (r <= 6.0).then(|| Observation {
                id,
                bearing: wrap_angle(dy.atan2(dx) - truth.theta),
                range: Some(r),
            })
        })
        .collect()
}

#[test]
fn closed_loop_plans_drives_and_records_views() {
    let landmarks = [
        (1, [2.0, 2.0]),
        (2, [6.0, 2.0]),
        (3, [6.0, 6.0]),
        (4, [2.0, 6.0]),
        (5, [9.0, 4.0]),
    ];
    let start = Pose2::new(1.0, 4.0, 0.0);
    let mut p = NbvPlanner::new(
        start,
        Matrix3::identity() * 1e-4,
        [0.0, 0.0, 10.0, 8.0],
        PlannerParams::default(),
    )
    .unwrap();
    // The host's frontier: the unexplored east side (cleared once the robot is near it).
    let frontier = [8.0, 4.0];
    p.set_frontiers(vec![Frontier {
        position: frontier,
        size: 2.0,
    }])
    .unwrap();
    let mut frontier_open = true;
    let mut truth = start;
    let mut odo = None;
    let mut replans = 0;
    let mut moved = 0.0;
    for _ in 0..400 {
        if frontier_open && (truth.x - frontier[0]).hypot(truth.y - frontier[1]) < 1.5 {
            p.set_frontiers(Vec::new()).unwrap();
            frontier_open = false;
        }
        let obs = sense(truth, &landmarks);
        let out = p
            .cycle(CycleInput {
                odometry: odo,
                observations: &obs,
                host_pose: None,
                dt: 0.1,
            })
            .unwrap();
        assert!(out.command.v.is_finite() && out.command.omega.is_finite());
        replans += usize::from(out.replanned);
        if out.replanned {
            assert!(!out.ranked.is_empty());
            let d = p.decision().unwrap();
            assert!(
                d.ranked
                    .windows(2)
                    .all(|w| w[0].score >= w[1].score - 1e-12)
                    || d.ranked[0].collision.is_some()
            );
        }
        if out.done {
            break;
        }
        let next = unicycle_step(truth, out.command.v, out.command.omega, 0.1);
        let ds = (next.x - truth.x).hypot(next.y - truth.y);
        moved += ds;
        odo = Some(Odometry {
            ds,
            dtheta: wrap_angle(next.theta - truth.theta),
        });
        truth = next;
    }
    // Either it replanned on arrival, or its first trip already gave every triplet the
    // views candidates are generated for (then no candidate is left and it reports done).
    let complete = p
        .triplets()
        .records
        .values()
        .all(|r| r.views.len() >= CandidateParams::default().views_wanted);
    assert!(
        replans >= 2 || (complete && p.is_done() && p.last_failure().is_none()),
        "replans {replans}, failure {:?}",
        p.last_failure()
    );
    assert!(moved > 1.0, "moved {moved}");
    assert_eq!(p.belief().landmark_count(), 5);
    assert!(p.triplets().records.values().any(|r| r.views.len() >= 2));
    let e = p.belief().pose();
    assert!((e.x - truth.x).hypot(e.y - truth.y) < 0.2);
}

#[test]
fn host_pose_and_bad_input() {
    let mut p = NbvPlanner::new(
        Pose2::default(),
        Matrix3::identity() * 1e-4,
        [-5.0, -5.0, 5.0, 5.0],
        PlannerParams::default(),
    )
    .unwrap();
    let out = p
        .cycle(CycleInput {
            odometry: None,
            observations: &[],
            host_pose: Some((Pose2::new(1.0, 1.0, 0.3), Matrix3::identity() * 0.01)),
            dt: 0.1,
        })
        .unwrap();
    assert_eq!(out.pose, Pose2::new(1.0, 1.0, 0.3));
    assert!(
        p.cycle(CycleInput {
            dt: 0.0,
            ..CycleInput::default()
        })
        .is_err()
    );
    assert!(p.set_triplet_isc([1, 2, 2], 0.5).is_err());
    assert!(
        NbvPlanner::new(
            Pose2::default(),
            Matrix3::identity(),
            [1.0, 0.0, 0.0, 1.0],
            PlannerParams::default()
        )
        .is_err()
    );
}

/// The two-stage scorer in a decision: the `rescore_top` best by stage A are re-scored by
/// the estimator and ranked first; the rest are marked as stage-A only; a decision is
/// deterministic; with stage B off every candidate is stage A.
#[test]
fn decision_marks_the_stage_of_each_ranked_candidate() {
    use planner::gain::GainStage;
    use planner::nbv::{NbvParams, decide};
    use planner::scenario::random_scenario;
    let sc = random_scenario(10, 3).unwrap();
    let mut params = NbvParams::default();
    params.gain.rescore_top = 4;
    params.report_top = 12;
    let mut prm = sc.roadmap(&params).unwrap();
    let ctx = sc.context();
    let d = decide(&ctx, &mut prm, &params).unwrap();
    assert!(d.ranked.len() > 4);
    let stages: Vec<GainStage> = d.ranked.iter().map(|c| c.gain.stage).collect();
    assert!(
        stages[..4].iter().all(|s| *s == GainStage::Estimator),
        "{stages:?}"
    );
    assert!(
        stages[4..].iter().all(|s| *s == GainStage::Surrogate),
        "{stages:?}"
    );
    assert_eq!(d.goal.gain.stage, GainStage::Estimator);
    assert!(
        d.ranked[..4].iter().any(|c| c.gain.triplets_estimated > 0),
        "{:?}",
        d.ranked[..4].iter().map(|c| &c.gain).collect::<Vec<_>>()
    );
    let again = decide(&ctx, &mut prm, &params).unwrap();
    assert_eq!(again.goal.pose, d.goal.pose);
    assert_eq!(
        again.ranked.iter().map(|c| c.score).collect::<Vec<_>>(),
        d.ranked.iter().map(|c| c.score).collect::<Vec<_>>()
    );
    params.gain.rescore_top = 0;
    let a_only = decide(&ctx, &mut prm, &params).unwrap();
    assert!(
        a_only
            .ranked
            .iter()
            .all(|c| c.gain.stage == GainStage::Surrogate)
    );
}

#[test]
fn nothing_to_explore_is_done_not_a_failure() {
    // No landmark in sight and no frontier: no candidate can be generated, so the
    // planner reports exploration complete instead of a planning failure.
    let mut p = NbvPlanner::new(
        Pose2::new(0.0, 0.0, 0.0),
        Matrix3::identity() * 1e-4,
        [-5.0, -5.0, 5.0, 5.0],
        PlannerParams::default(),
    )
    .unwrap();
    let out = p
        .cycle(CycleInput {
            odometry: None,
            observations: &[],
            host_pose: None,
            dt: 0.1,
        })
        .unwrap();
    assert!(out.done, "planner should report done");
    assert!(p.is_done());
    assert!(p.last_failure().is_none(), "{:?}", p.last_failure());
    assert_eq!(out.command.v, 0.0);
    // With a frontier it is not done any more.
    p.set_frontiers(vec![Frontier {
        position: [3.0, 0.0],
        size: 2.0,
    }])
    .unwrap();
    assert!(!p.is_done());
}
