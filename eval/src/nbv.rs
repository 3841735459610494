//! The `nbv` policy: the planner's next-best-view decision inside the exploration loop.

use crate::error::EvalError;
use crate::explore::{Decision, DecisionContext, ExploreParams, Policy};

/// Next-best view by expected ISC gain (wraps `planner::nbv`).
#[derive(Debug, Clone)]
pub struct NbvPolicy {
    stop: String,
}

impl NbvPolicy {
    /// A policy with the loop's parameters.
    pub fn new(_params: &ExploreParams) -> Result<NbvPolicy, EvalError> {
        Ok(NbvPolicy {
            stop: String::new(),
        })
    }
}

impl Policy for NbvPolicy {
    fn name(&self) -> &str {
        "nbv"
    }

    fn decide(&mut self, _ctx: DecisionContext<'_>) -> Result<Option<Decision>, EvalError> {
        Err(EvalError::Upstream(
            "the nbv policy needs planner::nbv, which this build does not have yet".into(),
        ))
    }

    fn stop_reason(&self) -> String {
        self.stop.clone()
    }
}
