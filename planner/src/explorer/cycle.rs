//! What one cycle takes from the host and gives back.

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};
use topo_graph::scan::RangeScan;

use super::{ReplanReason, StopReason};
use crate::belief::{Observation, Odometry};
use crate::geom::Pose2;

/// How the robot moved since the last cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Motion {
    /// Nothing to report (the first cycle, or a host without odometry this cycle).
    None,
    /// Odometry for the built-in EKF.
    Odometry(Odometry),
    /// The host's own pose estimate and covariance (replaces the EKF pose).
    Pose(Pose2, Matrix3<f64>),
}

/// One cycle's input.
#[derive(Debug, Clone, Copy)]
pub struct CycleInput<'a> {
    /// Motion since the last cycle.
    pub motion: Motion,
    /// Landmark detections of this cycle.
    pub observations: &'a [Observation],
    /// This cycle's range scan, if any.
    pub scan: Option<&'a RangeScan>,
    /// Cycle time (s).
    pub dt: f64,
}

/// A velocity command.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Velocity {
    /// Forward speed (m/s).
    pub v: f64,
    /// Yaw rate (rad/s).
    pub omega: f64,
}

/// What the core is doing after a cycle.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// Driving to the goal of [`Explorer::plan`](super::Explorer::plan).
    Driving,
    /// Backing away from a surface before planning again.
    Recovering,
    /// Suggest-only mode: a goal is out, the host drives.
    Waiting,
    /// Finished.
    Done(StopReason),
}

/// One cycle's output.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleOutput {
    /// The command to execute until the next cycle.
    pub command: Velocity,
    /// What the core is doing.
    pub status: Status,
    /// Set when a new goal was planned this cycle (the last reason if several).
    pub replanned: Option<ReplanReason>,
}
