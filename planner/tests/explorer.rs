//! The exploration core in closed loops with a hand-written robot (no simulator crate):
//! exact unicycle kinematics, noiseless odometry, a ray-cast range scanner and an
//! omnidirectional range–bearing camera against a small two-room world.

use nalgebra::Matrix3;
use planner::Pose2;
use planner::belief::{Observation, Odometry};
use planner::explorer::{
    CycleInput, DecisionContext, Explorer, ExplorerParams, ExplorerSetup, Motion, Outcome, Plan,
    Policy, PolicyKind, ReplanReason, Status, StopReason,
};
use planner::geom::wrap_angle;
use planner::pursuit::unicycle_step;
use topo_graph::scan::RangeScan;
use topo_graph::{ObstacleSet, Point, Vector};

/// Two 5 × 6 m rooms side by side, joined by a 1 m door in the wall at x = 5.
struct Robot {
    walls: ObstacleSet,
    landmarks: Vec<(u32, [f64; 2])>,
    truth: Pose2,
}

impl Robot {
    fn new(start: Pose2) -> Robot {
        let mut walls = ObstacleSet::new();
        walls.set_bounds(0.0, 0.0, 10.0, 6.0).unwrap();
        let rect = |x0: f64, y0: f64, x1: f64, y1: f64| {
            [
                Point::new(x0, y0),
                Point::new(x1, y0),
                Point::new(x1, y1),
                Point::new(x0, y1),
            ]
        };
        walls.add_polygon(&rect(4.9, 0.0, 5.1, 2.5)).unwrap();
        walls.add_polygon(&rect(4.9, 3.5, 5.1, 6.0)).unwrap();
        let landmarks = vec![
            (1, [1.0, 1.0]),
            (2, [3.5, 5.0]),
            (3, [1.5, 4.5]),
            (4, [7.0, 1.0]),
            (5, [9.0, 5.0]),
            (6, [8.0, 3.0]),
        ];
        Robot {
            walls,
            landmarks,
            truth: start,
        }
    }

    fn scan(&self) -> RangeScan {
        let angles: Vec<f64> = (0..180)
            .map(|k| k as f64 * std::f64::consts::TAU / 180.0)
            .collect();
        let o = Point::new(self.truth.x, self.truth.y);
        let ranges = angles
            .iter()
            .map(|a| {
                let th = self.truth.theta + a;
                self.walls
                    .ray_cast(o, Vector::new(th.cos(), th.sin()), 5.0)
                    .map(|h| h.distance)
            })
            .collect();
        RangeScan {
            angles,
            ranges,
            max_range: 5.0,
        }
    }

    fn sense(&self) -> Vec<Observation> {
        let o = Point::new(self.truth.x, self.truth.y);
        self.landmarks
            .iter()
            .filter_map(|&(id, l)| {
                let (dx, dy) = (l[0] - self.truth.x, l[1] - self.truth.y);
                let r = dx.hypot(dy);
                let blocked = self.walls.ray_cast(o, Vector::new(dx, dy), r).is_some();
                (r <= 6.0 && !blocked).then(|| Observation {
                    id,
                    bearing: wrap_angle(dy.atan2(dx) - self.truth.theta),
                    range: Some(r),
                })
            })
            .collect()
    }

    /// Execute a command for `dt`; the odometry of the motion.
    fn act(&mut self, v: f64, omega: f64, dt: f64) -> Odometry {
        let next = unicycle_step(self.truth, v, omega, dt);
        let ds = (next.x - self.truth.x).hypot(next.y - self.truth.y) * v.signum();
        let odo = Odometry {
            ds,
            dtheta: wrap_angle(next.theta - self.truth.theta),
        };
        self.truth = next;
        odo
    }

    fn collides(&self, radius: f64) -> bool {
        self.walls
            .disc_collides(Point::new(self.truth.x, self.truth.y), radius)
    }
}

fn setup(start: Pose2) -> ExplorerSetup {
    ExplorerSetup {
        bounds: [0.0, 0.0, 10.0, 6.0],
        start,
        ..Default::default()
    }
}

/// Drive `ex` with `robot` for at most `cycles`; returns the stop reason (if any), the
/// decisions and whether the disc ever touched a wall.
fn drive(ex: &mut Explorer, robot: &mut Robot, cycles: usize) -> (Option<StopReason>, usize, bool) {
    let mut motion = Motion::None;
    let mut hit = false;
    for _ in 0..cycles {
        let obs = robot.sense();
        let scan = robot.scan();
        let out = ex
            .step(CycleInput {
                motion,
                observations: &obs,
                scan: Some(&scan),
                dt: 0.1,
            })
            .unwrap();
        assert!(out.command.v.is_finite() && out.command.omega.is_finite());
        if let Status::Done(r) = out.status {
            return (Some(r), ex.decisions(), hit);
        }
        motion = Motion::Odometry(robot.act(out.command.v, out.command.omega, 0.1));
        hit |= robot.collides(0.2);
    }
    (None, ex.decisions(), hit)
}

#[test]
fn frontier_and_nbv_explore_both_rooms_through_a_one_metre_door() {
    for kind in [PolicyKind::Frontier, PolicyKind::Nbv] {
        let start = Pose2::new(1.5, 3.0, 0.0);
        let mut robot = Robot::new(start);
        let params = ExplorerParams::default();
        let mut ex = Explorer::new(setup(start), params.clone(), kind.build(&params), 3).unwrap();
        let (stop, decisions, hit) = drive(&mut ex, &mut robot, 6000);
        assert!(!hit, "{kind:?}: the robot touched a wall");
        assert_eq!(
            ex.landmarks_seen().len(),
            6,
            "{kind:?}: saw {:?} in {decisions} decisions, stop {stop:?}",
            ex.landmarks_seen()
        );
        let stop = stop.expect("the run ends by itself");
        assert!(
            StopReason::CODES.contains(&stop.code()),
            "{kind:?}: {stop:?}"
        );
        // It stopped because nothing reachable was left, not on a budget.
        assert!(
            matches!(
                stop,
                StopReason::Complete | StopReason::FrontiersBlacklisted { .. }
            ),
            "{kind:?}: {stop}"
        );
        assert!(ex.coverage().explored_fraction() > 0.8, "{kind:?}");
        assert!(!ex.qualmap().observed().is_empty());
    }
}

#[test]
fn budgets_stop_with_their_name_and_done_is_sticky() {
    let start = Pose2::new(1.5, 3.0, 0.0);
    let mut robot = Robot::new(start);
    let params = ExplorerParams {
        max_steps: Some(2),
        ..Default::default()
    };
    let mut ex = Explorer::new(
        setup(start),
        params.clone(),
        PolicyKind::Frontier.build(&params),
        0,
    )
    .unwrap();
    let (stop, decisions, _) = drive(&mut ex, &mut robot, 6000);
    assert_eq!(stop, Some(StopReason::DecisionBudget { decisions: 2 }));
    assert_eq!(decisions, 2);
    let again = ex
        .step(CycleInput {
            motion: Motion::None,
            observations: &[],
            scan: None,
            dt: 0.1,
        })
        .unwrap();
    assert_eq!(
        again.status,
        Status::Done(StopReason::DecisionBudget { decisions: 2 })
    );
    // The default budget scales with the map.
    let p = ExplorerParams::default();
    assert_eq!(p.budget([0.0, 0.0, 10.0, 6.0]).0, 40);
    assert_eq!(p.budget([0.0, 0.0, 30.0, 30.0]).0, 600);
    assert!(p.budget([0.0, 0.0, 30.0, 30.0]).1 > p.budget([0.0, 0.0, 10.0, 6.0]).1);
}

#[test]
fn suggest_only_hands_out_goals_and_the_host_drives() {
    let start = Pose2::new(1.5, 3.0, 0.0);
    let mut robot = Robot::new(start);
    let params = ExplorerParams {
        suggest_only: true,
        ..Default::default()
    };
    let mut ex = Explorer::new(
        setup(start),
        params.clone(),
        PolicyKind::Frontier.build(&params),
        1,
    )
    .unwrap();
    let mut motion = Motion::None;
    let mut reached = 0;
    let mut waypoint = 0usize;
    for _ in 0..4000 {
        let obs = robot.sense();
        let scan = robot.scan();
        let out = ex
            .step(CycleInput {
                motion,
                observations: &obs,
                scan: Some(&scan),
                dt: 0.1,
            })
            .unwrap();
        assert_eq!(out.command.v, 0.0, "suggest-only never drives");
        if out.replanned == Some(ReplanReason::GoalReached) {
            reached += 1;
        }
        if out.replanned.is_some() {
            waypoint = 0;
        }
        match out.status {
            Status::Done(_) => break,
            Status::Waiting => {}
            s => panic!("unexpected status {s:?}"),
        }
        // The host's own stack: walk along the suggested path at 0.4 m/s, with the
        // host's pose (exact) given to the core.
        let plan = ex.plan().unwrap().clone();
        while waypoint + 1 < plan.path.len()
            && (plan.path[waypoint][0] - robot.truth.x)
                .hypot(plan.path[waypoint][1] - robot.truth.y)
                < 0.05
        {
            waypoint += 1;
        }
        let next = plan.path[waypoint];
        let (dx, dy) = (next[0] - robot.truth.x, next[1] - robot.truth.y);
        let d = dx.hypot(dy).max(1e-9);
        let step = d.min(0.04);
        robot.truth = Pose2::new(
            robot.truth.x + dx / d * step,
            robot.truth.y + dy / d * step,
            dy.atan2(dx),
        );
        motion = Motion::Pose(robot.truth, Matrix3::identity() * 1e-6);
    }
    assert!(
        reached >= 1 && ex.decisions() >= 2,
        "reached {reached}, {} decisions, stop {:?}, seen {:?}, at {:?}",
        ex.decisions(),
        ex.stop_reason(),
        ex.landmarks_seen(),
        robot.truth
    );
    assert_eq!(ex.landmarks_seen().len(), 6);
    assert_eq!(ex.stop_reason(), Some(&StopReason::Complete));
}

/// A policy written outside the crate: head 1.5 m ahead through the core's planner;
/// stop (as the host would ask) after two decisions.
struct Ahead(usize);

impl Policy for Ahead {
    fn name(&self) -> &str {
        "ahead"
    }
    fn decide(&mut self, ctx: &mut DecisionContext<'_>) -> Result<Outcome, planner::PlannerError> {
        self.0 += 1;
        if self.0 > 2 {
            return Ok(Outcome::Stop(StopReason::HostRequest));
        }
        let p = ctx.pose;
        let goal = [p.x + 1.5 * p.theta.cos(), p.y + 1.5 * p.theta.sin()];
        Ok(match ctx.path_to(goal) {
            Some(path) => Outcome::Goal(Plan {
                goal,
                path,
                score: 0.0,
                kind: planner::explorer::GoalKind::Viewpoint,
            }),
            None => Outcome::Stop(StopReason::Complete),
        })
    }
}

/// A policy that forwards only [`Policy::decide`] (its `prepare` is the trait's no-op),
/// so the wrapped nbv policy computes its candidates inside the decision.
struct DecideOnly(Box<dyn Policy>);

impl Policy for DecideOnly {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn decide(&mut self, ctx: &mut DecisionContext<'_>) -> Result<Outcome, planner::PlannerError> {
        self.0.decide(ctx)
    }
}

#[test]
fn preparing_beside_the_propagation_drives_the_same_run() {
    let start = Pose2::new(1.5, 3.0, 0.0);
    let params = ExplorerParams::default();
    let mut runs = Vec::new();
    for prepared in [true, false] {
        let policy = PolicyKind::Nbv.build(&params);
        let policy: Box<dyn Policy> = if prepared {
            policy
        } else {
            Box::new(DecideOnly(policy))
        };
        let mut robot = Robot::new(start);
        let mut ex = Explorer::new(setup(start), params.clone(), policy, 5).unwrap();
        let (stop, decisions, _) = drive(&mut ex, &mut robot, 1500);
        runs.push((stop, decisions, robot.truth, ex.landmarks_seen().clone()));
    }
    assert!(runs[0].1 >= 3, "{runs:?}");
    assert_eq!(runs[0], runs[1]);
}

#[test]
fn a_policy_from_outside_the_crate_and_host_requests() {
    let start = Pose2::new(1.5, 3.0, 0.0);
    let mut robot = Robot::new(start);
    let params = ExplorerParams::default();
    let mut ex = Explorer::new(setup(start), params.clone(), Box::new(Ahead(0)), 0).unwrap();
    let (stop, decisions, hit) = drive(&mut ex, &mut robot, 2000);
    assert_eq!(stop, Some(StopReason::HostRequest));
    assert_eq!(decisions, 3);
    assert!(!hit);
    assert!(robot.truth.x > 2.5, "{:?}", robot.truth);
    // request_stop ends a run at the next cycle.
    let mut ex = Explorer::new(
        setup(start),
        params.clone(),
        PolicyKind::Nbv.build(&params),
        0,
    )
    .unwrap();
    ex.request_stop();
    let out = ex
        .step(CycleInput {
            motion: Motion::None,
            observations: &[],
            scan: None,
            dt: 0.1,
        })
        .unwrap();
    assert_eq!(out.status, Status::Done(StopReason::HostRequest));
}

#[test]
fn bad_input_names_the_field() {
    let start = Pose2::new(1.5, 3.0, 0.0);
    let params = ExplorerParams::default();
    let mk = |p: ExplorerParams| {
        Explorer::new(setup(start), p.clone(), PolicyKind::Frontier.build(&p), 0)
    };
    let field = |e: planner::PlannerError| match e {
        planner::PlannerError::InvalidParam { field, .. }
        | planner::PlannerError::NonFinite { field } => field,
        other => format!("{other}"),
    };
    let mut ex = mk(params.clone()).unwrap();
    let e = ex
        .step(CycleInput {
            motion: Motion::None,
            observations: &[],
            scan: None,
            dt: 0.0,
        })
        .unwrap_err();
    assert_eq!(field(e), "dt");
    let bad = [Observation {
        id: 1,
        bearing: f64::NAN,
        range: None,
    }];
    let e = ex
        .step(CycleInput {
            motion: Motion::None,
            observations: &bad,
            scan: None,
            dt: 0.1,
        })
        .unwrap_err();
    assert_eq!(field(e), "observations[0].bearing");
    let e = ex
        .step(CycleInput {
            motion: Motion::Odometry(Odometry {
                ds: 1e308,
                dtheta: 1e308,
            }),
            observations: &[],
            scan: None,
            dt: 0.1,
        })
        .unwrap_err();
    assert_eq!(field(e), "odometry");
    for (p, want) in [
        (
            ExplorerParams {
                max_steps: Some(0),
                ..params.clone()
            },
            "max_steps",
        ),
        (
            ExplorerParams {
                reach_cell: 0.0,
                ..params.clone()
            },
            "reach_cell",
        ),
        (
            ExplorerParams {
                escape_speed: f64::NAN,
                ..params.clone()
            },
            "escape_speed",
        ),
    ] {
        assert_eq!(field(mk(p).unwrap_err()), want);
    }
    let mut bad_setup = setup(start);
    bad_setup.bounds = [1.0, 0.0, 0.0, 1.0];
    assert!(Explorer::new(bad_setup, params.clone(), PolicyKind::Nbv.build(&params), 0).is_err());
}
