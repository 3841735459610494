//! End-to-end exploration: invariants of the run record, determinism, a policy
//! implemented outside the crate.

use eval::explore::{ExploreParams, Policy, PolicyKind, run_exploration, run_with_policy};
use eval::record::{RunRecord, Source, score_estimates, truth_table};
use eval::sim::audit_collisions;
use eval::world::World;
use planner::explorer::{DecisionContext, ExplorerParams, GoalKind, Outcome, Plan, StopReason};

fn short() -> ExploreParams {
    core(ExplorerParams {
        max_steps: Some(3),
        max_ticks: Some(500),
        ..Default::default()
    })
}

fn core(core: ExplorerParams) -> ExploreParams {
    ExploreParams {
        core,
        ..Default::default()
    }
}

fn check_invariants(world: &World, rec: &RunRecord) {
    assert_eq!(
        rec.trajectory.len(),
        rec.ticks + 1,
        "trajectory = ticks + 1 poses"
    );
    assert_eq!(rec.world, world.name);
    let traj = rec.trajectory_poses();
    assert_eq!(audit_collisions(world, &traj).len(), rec.collisions);
    let driven = eval::sim::trajectory_length(&traj);
    assert!((driven - rec.path_length).abs() < 1e-6 * (1.0 + driven));
    // Speed limit: no tick moves farther than max_speed·dt.
    for w in traj.windows(2) {
        let d = ((w[1].x - w[0].x).powi(2) + (w[1].y - w[0].y).powi(2)).sqrt();
        assert!(d <= world.robot.max_speed * rec.dt + 1e-9);
    }
    let mut sorted = rec.landmarks_observed.clone();
    sorted.sort_unstable();
    sorted.dedup();
    assert_eq!(sorted, rec.landmarks_observed);
    for e in &rec.estimates {
        assert_eq!(e.p.len(), 20);
        assert!(e.p.iter().all(|p| *p >= 0.0 && p.is_finite()));
        assert!((e.p.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{:?}", e.id);
        assert!(e.id[0] < e.id[1] && e.id[1] < e.id[2]);
        for k in e.id {
            assert!(rec.landmarks_observed.contains(&k));
        }
    }
    // The final scores are recomputable from the estimates and the world.
    let truth = truth_table(world).unwrap();
    let again = score_estimates(&truth, &rec.estimates).unwrap();
    assert_eq!(again, rec.final_score);
    let n = world.landmarks.len();
    assert_eq!(rec.final_score.triplets_total, n * (n - 1) * (n - 2) / 6);
    let observed = rec
        .estimates
        .iter()
        .filter(|e| e.source == Source::Observed)
        .count();
    assert_eq!(observed, rec.final_score.triplets_observed);
    assert!(!rec.steps.is_empty() && rec.steps.len() <= 3);
    assert!(
        StopReason::CODES.contains(&rec.stop_reason.as_str()),
        "{}",
        rec.stop_reason
    );
    assert!(!rec.stop_detail.is_empty());
    for w in rec.steps.windows(2) {
        assert!(w[1].t >= w[0].t && w[1].path_length >= w[0].path_length);
    }
    assert!(rec.planning_ms.max >= rec.planning_ms.median);
}

fn strip_ms(mut r: RunRecord) -> RunRecord {
    r.elapsed_ms = 0.0;
    r.planning_ms = Default::default();
    for s in &mut r.steps {
        s.planning_ms = 0.0;
    }
    r
}

#[test]
fn short_nbv_run_keeps_the_record_invariants_and_is_deterministic() {
    let w = World::builtin("arena").unwrap();
    let a = run_exploration(&w, PolicyKind::Nbv, 4, &short(), &mut |_| {}).unwrap();
    check_invariants(&w, &a);
    assert_eq!(a.policy, "nbv");
    assert!(a.path_length > 0.5, "it moved: {}", a.path_length);
    let b = run_exploration(&w, PolicyKind::Nbv, 4, &short(), &mut |_| {}).unwrap();
    assert_eq!(strip_ms(a), strip_ms(b));
}

#[test]
fn frontier_and_random_runs_keep_the_invariants() {
    let w = World::builtin("field").unwrap();
    for p in [PolicyKind::Frontier, PolicyKind::Random] {
        let mut calls = 0;
        let r = run_exploration(&w, p, 1, &short(), &mut |_| calls += 1).unwrap();
        check_invariants(&w, &r);
        assert_eq!(calls, r.steps.len());
        assert_eq!(r.policy, p.name());
    }
}

/// A policy written outside the crate: always head 1.5 m ahead of the robot, through
/// the core's path planner; stop after two decisions.
struct Ahead {
    calls: usize,
}

impl Policy for Ahead {
    fn name(&self) -> &str {
        "ahead"
    }
    fn decide(&mut self, ctx: &mut DecisionContext<'_>) -> Result<Outcome, planner::PlannerError> {
        self.calls += 1;
        if self.calls > 2 {
            return Ok(Outcome::Stop(StopReason::HostRequest));
        }
        let p = ctx.pose;
        let goal = [p.x + 1.5 * p.theta.cos(), p.y + 1.5 * p.theta.sin()];
        Ok(match ctx.path_to(goal) {
            Some(path) => Outcome::Goal(Plan {
                goal,
                path,
                score: 0.0,
                kind: GoalKind::Viewpoint,
            }),
            None => Outcome::Stop(StopReason::Complete),
        })
    }
}

#[test]
fn a_policy_from_outside_the_crate_drives_the_loop() {
    let w = World::builtin("arena").unwrap();
    let pol = Box::new(Ahead { calls: 0 });
    let r = run_with_policy(&w, pol, 0, &short(), &mut |_| {}).unwrap();
    assert_eq!(r.policy, "ahead");
    assert_eq!(r.stop_reason, "host_request");
    assert_eq!(r.steps.len(), 3);
    assert!(r.path_length > 1.0);
    check_invariants(&w, &r);
}

#[test]
fn bad_parameters_are_rejected() {
    let w = World::default_world();
    let p = core(ExplorerParams {
        max_steps: Some(0),
        ..Default::default()
    });
    let e = run_exploration(&w, PolicyKind::Frontier, 0, &p, &mut |_| {}).unwrap_err();
    assert!(e.to_string().contains("max_steps"));
    for (p, field) in [
        (
            core(ExplorerParams {
                escape_distance: 0.0,
                ..Default::default()
            }),
            "escape_distance",
        ),
        (
            core(ExplorerParams {
                escape_speed: f64::NAN,
                ..Default::default()
            }),
            "escape_speed",
        ),
        (
            core(ExplorerParams {
                escape_ticks: 1_000_000,
                ..Default::default()
            }),
            "escape_ticks",
        ),
    ] {
        let e = run_exploration(&w, PolicyKind::Frontier, 0, &p, &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains(field), "{e}");
    }
    assert!("greedy".parse::<PolicyKind>().is_err());
}

#[test]
fn a_goal_that_does_not_deliver_is_not_revisited_forever() {
    // Office, seed 6: two goals in the first room promise views their places do not
    // give; before the revisit rule the robot shuttled between them (7 of 15 landmarks
    // after 20 decisions, 28 m); now it leaves the room.
    let w = World::builtin("office").unwrap();
    let params = core(ExplorerParams {
        max_steps: Some(20),
        ..Default::default()
    });
    let rec = run_exploration(&w, PolicyKind::Nbv, 6, &params, &mut |_| {}).unwrap();
    let traj = rec.trajectory_poses();
    assert!(audit_collisions(&w, &traj).is_empty());
    assert!(
        rec.landmarks_observed.len() >= 13,
        "{} landmarks, {:.1} m",
        rec.landmarks_observed.len(),
        rec.path_length
    );
    // The goals reached twice are in the run's memory as failed places (the core's
    // progress timeout and blacklist also break such shuttles, so the rule alone no
    // longer decides the outcome).
    assert!(
        rec.steps
            .iter()
            .filter(|s| s.reason == "goal_reached")
            .count()
            >= 2
    );
}
