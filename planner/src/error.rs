//! The planner's error type.

use thiserror::Error;

/// Every way a planner call can fail. Messages name the offending field or id.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PlannerError {
    /// An input number was NaN or infinite.
    #[error("{field} is not a finite number")]
    NotFinite {
        /// Name of the offending field.
        field: String,
    },
    /// A parameter or input was out of its allowed range.
    #[error("invalid {field}: {reason}")]
    Invalid {
        /// Name of the offending field.
        field: String,
        /// Why it is invalid.
        reason: String,
    },
    /// A landmark id the belief does not know.
    #[error("unknown landmark id {0}")]
    UnknownLandmark(u32),
    /// A matrix that must be positive definite was not (a covariance or information matrix).
    #[error("{0} is not positive definite")]
    NotPositiveDefinite(String),
    /// The convex solver did not reach an optimal solution.
    #[error("convex solver failed: {0}")]
    Solver(String),
    /// No reachable candidate viewpoint exists.
    #[error("no reachable candidate viewpoint: {0}")]
    NoCandidate(String),
    /// No candidate viewpoint was generated at all: every known triplet already has the
    /// views candidates are generated for, and no frontier remains. Exploration is complete.
    #[error(
        "nothing left to explore: no candidate viewpoint generated (every known triplet has its views, no frontier remains)"
    )]
    NothingToExplore,
    /// A failure reported by the topological graph / PRM layer.
    #[error("topological layer: {0}")]
    Topo(String),
    /// A failure reported by the qualitative-map layer.
    #[error("qualitative map: {0}")]
    Qmap(String),
}

impl PlannerError {
    /// Shorthand for [`PlannerError::Invalid`].
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        PlannerError::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

/// Check that every value is finite, naming `field` otherwise.
pub(crate) fn check_finite(field: &str, values: &[f64]) -> Result<(), PlannerError> {
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(PlannerError::NotFinite {
            field: format!("{field}[{i}]"),
        });
    }
    Ok(())
}
