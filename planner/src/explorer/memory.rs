//! The memory of places where goals failed (the goal blacklist).

use serde::{Deserialize, Serialize};

/// A place where goals failed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FailedGoal {
    /// Where (the first failed goal there).
    pub position: [f64; 2],
    /// Failures within `failed_goal_radius` of it.
    pub count: usize,
    /// The decision count at the last failure.
    pub decision: usize,
}

/// Failed and reached goals: the blacklist and the revisit memory.
///
/// A place whose goal failed (blocked, stuck, no progress, revisited, or reported by the
/// host) is avoided while other goals exist; after `blacklist_after` failures there it
/// is blacklisted for good. Frontier goals fall back to the places avoided but not yet
/// blacklisted before the core reports
/// [`StopReason::FrontiersBlacklisted`](super::StopReason::FrontiersBlacklisted).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GoalMemory {
    /// Places where goals failed.
    pub failed: Vec<FailedGoal>,
    /// Goals reached.
    pub reached: Vec<[f64; 2]>,
}

impl GoalMemory {
    /// Record a failure at `g` (merged with a place within `radius`). `O(failed)`.
    pub fn fail(&mut self, g: [f64; 2], radius: f64, decision: usize) {
        match self
            .failed
            .iter_mut()
            .find(|f| (f.position[0] - g[0]).hypot(f.position[1] - g[1]) < radius)
        {
            Some(f) => {
                f.count += 1;
                f.decision = decision;
            }
            None => self.failed.push(FailedGoal {
                position: g,
                count: 1,
                decision,
            }),
        }
    }

    /// Whether `g` lies within `radius` of a place where a goal failed at least
    /// `min_count` times. `O(failed)`.
    pub fn is_failed(&self, g: [f64; 2], radius: f64, min_count: usize) -> bool {
        self.failed.iter().any(|f| {
            f.count >= min_count && (f.position[0] - g[0]).hypot(f.position[1] - g[1]) < radius
        })
    }
}
