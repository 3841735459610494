//! Why the core re-plans or stops, and the observer hooks a host can attach.

use serde::{Deserialize, Serialize};

use super::{Explorer, Plan};

/// Why the core stopped. Every variant has a stable code ([`StopReason::code`], written
/// to run records) and a human message (`Display`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "code", rename_all = "snake_case")]
#[non_exhaustive]
pub enum StopReason {
    /// `decision_budget`: the budget of planning decisions is spent.
    DecisionBudget {
        /// The budget.
        decisions: usize,
    },
    /// `cycle_budget`: the budget of cycles is spent.
    CycleBudget {
        /// The budget.
        cycles: usize,
    },
    /// `complete`: no reachable frontier is left and no viewpoint carries gain.
    Complete,
    /// `frontiers_blacklisted`: frontiers remain, but every reachable one lies near a goal
    /// that failed before.
    FrontiersBlacklisted {
        /// How many frontier clusters are blacklisted.
        frontiers: usize,
    },
    /// `host_request`: the host asked the core to stop.
    HostRequest,
}

impl StopReason {
    /// Every code, in documentation order.
    pub const CODES: [&'static str; 5] = [
        "decision_budget",
        "cycle_budget",
        "complete",
        "frontiers_blacklisted",
        "host_request",
    ];

    /// The stable code of this reason.
    pub fn code(&self) -> &'static str {
        match self {
            StopReason::DecisionBudget { .. } => "decision_budget",
            StopReason::CycleBudget { .. } => "cycle_budget",
            StopReason::Complete => "complete",
            StopReason::FrontiersBlacklisted { .. } => "frontiers_blacklisted",
            StopReason::HostRequest => "host_request",
        }
    }
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StopReason::DecisionBudget { decisions } => {
                write!(
                    f,
                    "decision budget reached ({decisions} planning decisions)"
                )
            }
            StopReason::CycleBudget { cycles } => {
                write!(f, "cycle budget reached ({cycles} cycles)")
            }
            StopReason::Complete => write!(
                f,
                "exploration complete: no reachable frontier left and no viewpoint with expected gain"
            ),
            StopReason::FrontiersBlacklisted { frontiers } => write!(
                f,
                "every reachable frontier ({frontiers}) lies near a goal that failed before"
            ),
            StopReason::HostRequest => write!(f, "the host asked to stop"),
        }
    }
}

/// Why the core planned a new goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum ReplanReason {
    /// The first decision.
    Start,
    /// The goal was reached.
    GoalReached,
    /// New surfaces block the rest of the path.
    PathBlocked,
    /// The reactive check on the scan refused the motion three cycles in a row.
    SafetyStop,
    /// `replan_period` passed.
    Period,
    /// The robot barely moved for `stuck_time`.
    Stuck,
    /// The robot came no closer to the goal for `progress_timeout`.
    NoProgress,
    /// A recovery manoeuvre ended.
    Recovered,
    /// The host reported the goal failed.
    GoalFailed,
    /// The host asked for a new goal.
    HostRequest,
}

impl ReplanReason {
    /// The stable code (as serialised).
    pub fn code(self) -> &'static str {
        match self {
            ReplanReason::Start => "start",
            ReplanReason::GoalReached => "goal_reached",
            ReplanReason::PathBlocked => "path_blocked",
            ReplanReason::SafetyStop => "safety_stop",
            ReplanReason::Period => "period",
            ReplanReason::Stuck => "stuck",
            ReplanReason::NoProgress => "no_progress",
            ReplanReason::Recovered => "recovered",
            ReplanReason::GoalFailed => "goal_failed",
            ReplanReason::HostRequest => "host_request",
        }
    }
}

impl std::fmt::Display for ReplanReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.code())
    }
}

/// One planning decision as reported to an observer.
#[derive(Debug, Clone, PartialEq)]
pub struct DecisionEvent {
    /// Decisions so far, this one included.
    pub index: usize,
    /// The decision budget in force.
    pub budget: usize,
    /// Core time (s, the sum of `dt`).
    pub t: f64,
    /// Cycle count.
    pub cycle: usize,
    /// Why it was made.
    pub reason: ReplanReason,
    /// The plan, or `None` when the policy stopped.
    pub plan: Option<Plan>,
    /// Wall time of the decision (ms).
    pub planning_ms: f64,
}

/// Hooks a host can attach to the core (factrs-style observers): called after every
/// planning decision and once at the stop.
pub trait ExplorerObserver {
    /// After a decision; `explorer` shows the state it was made on.
    fn on_decision(&mut self, explorer: &Explorer, event: &DecisionEvent) {
        let _ = (explorer, event);
    }
    /// When the core stops.
    fn on_stop(&mut self, explorer: &Explorer, reason: &StopReason) {
        let _ = (explorer, reason);
    }
}

/// An observer that does nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;
impl ExplorerObserver for NoObserver {}
