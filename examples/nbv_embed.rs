//! Embedding the exploration core in a host loop: the first thing an integrator reads.
//!
//! The core (`planner::explorer::Explorer`) is a per-cycle state machine. Your host owns
//! the robot; every cycle it hands the core what the robot sensed and executes the
//! velocity command it gets back:
//!
//! ```text
//! loop {
//!     detections, scan = robot.sense()
//!     out = core.step(CycleInput { motion: odometry since last cycle, observations, scan, dt })
//!     if out.status is Done(reason): stop
//!     if out.replanned: core.plan() holds the new goal and path (publish them)
//!     robot.drive(out.command.v, out.command.omega)
//! }
//! ```
//!
//! Here the "robot" is the project's 2D simulator standing in for your drivers: replace
//! `Sim::observe_landmarks`, `Sim::scan` and `Sim::step` with your camera, your laser and
//! your base controller. A host with its own localisation passes `Motion::Pose(pose,
//! covariance)` instead of odometry; a host whose own stack drives (Nav2, move_base)
//! sets `suggest_only` and sends `core.plan()`'s goal to it, calling `core.fail_goal()`
//! when its stack gives up.
//!
//! This loop and `qexplore explore` run the same core with the same inputs, so for the
//! same world and seed they make the same decisions (a test checks it).
//!
//! Run: `cargo run --release --example nbv_embed [world] [seed]`

use planner::belief::{Observation, Odometry};
use planner::explorer::{CycleInput, Explorer, Motion, PolicyKind, ReplanReason, Status};

use eval::explore::{ExploreParams, core_params, setup_for};
use eval::sim::{Command, Sim};
use eval::world::World;

/// One planning decision as this host saw it.
#[derive(Debug, Clone, PartialEq)]
pub struct HostDecision {
    /// Simulator tick at the decision.
    pub tick: usize,
    /// Why the core planned.
    pub reason: ReplanReason,
    /// The goal it chose.
    pub goal: [f64; 2],
}

/// Run the core on `world` with the nbv policy and `seed` until it stops; returns the
/// decisions and the stop reason's code.
pub fn host_loop(
    world: &World,
    seed: u64,
    params: &ExploreParams,
) -> Result<(Vec<HostDecision>, String), Box<dyn std::error::Error>> {
    // The robot (here: the simulator, seeded like `qexplore explore`).
    let mut robot = Sim::new(world, params.sim, seed)?;
    // The core: the map's extent, the start, the robot's body and camera; parameters;
    // a policy; a seed.
    let core = core_params(params);
    let policy = PolicyKind::Nbv.build(&core);
    let mut explorer = Explorer::new(setup_for(world), core, policy, seed)?;

    let dt = params.sim.dt;
    let mut motion = Motion::None;
    let mut decisions = Vec::new();
    loop {
        // Sense.
        let detections: Vec<Observation> = robot
            .observe_landmarks()
            .iter()
            .map(|d| Observation {
                id: d.id,
                bearing: d.azimuth,
                range: d.range,
            })
            .collect();
        let scan = robot.scan();
        // Think.
        let out = explorer.step(CycleInput {
            motion,
            observations: &detections,
            scan: Some(&scan),
            dt,
        })?;
        if let Some(reason) = out.replanned
            && let Some(plan) = explorer.plan()
        {
            decisions.push(HostDecision {
                tick: robot.ticks(),
                reason,
                goal: plan.goal,
            });
        }
        if let Status::Done(reason) = out.status {
            return Ok((decisions, reason.code().to_string()));
        }
        // Act, and measure the odometry of the motion.
        let step = robot.step(Command {
            v: out.command.v,
            omega: out.command.omega,
        });
        motion = Motion::Odometry(Odometry {
            ds: step.odometry.ds,
            dtheta: step.odometry.dtheta,
        });
    }
}

#[allow(dead_code)]
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let world = match args.next() {
        Some(w) => eval::worldgen::load(&w)?,
        None => World::default_world(),
    };
    let seed: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(0);
    let (decisions, stop) = host_loop(&world, seed, &ExploreParams::default())?;
    for d in &decisions {
        eprintln!(
            "tick {:>5}: {:<12} goal ({:5.2}, {:5.2})",
            d.tick,
            d.reason.code(),
            d.goal[0],
            d.goal[1]
        );
    }
    println!(
        "{}: {} decisions with a goal, stopped: {stop}",
        world.name,
        decisions.len()
    );
    Ok(())
}
