//! The planner's error type.

use thiserror::Error;

/// Every way a planner call can fail. Messages name the offending field or id.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum PlannerError {
    /// An input number was NaN or infinite.
    #[error("{field} is not a finite number")]
    NonFinite {
        /// Name of the offending field.
        field: String,
    },
    /// A parameter or input was out of its allowed range.
    #[error("invalid {field}: {reason}")]
    InvalidParam {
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
    Topo(#[from] topo_graph::TopoError),
    /// A failure reported by the qualitative-map layer.
    #[error("qualitative map: {0}")]
    Qmap(#[from] qmap::error::QmapError),
}

impl PlannerError {
    /// Shorthand for [`PlannerError::InvalidParam`].
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        PlannerError::InvalidParam {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

/// Check that every value is finite, naming `field` otherwise.
pub(crate) fn check_finite(field: &str, values: &[f64]) -> Result<(), PlannerError> {
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(PlannerError::NonFinite {
            field: format!("{field}[{i}]"),
        });
    }
    Ok(())
}

/// Check that `v` is finite and in `[lo, hi]` (`hi` may be infinite), naming `field`.
pub(crate) fn check_range(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), PlannerError> {
    if !v.is_finite() {
        return Err(PlannerError::NonFinite {
            field: field.to_string(),
        });
    }
    if v < lo || v > hi {
        // A tiny positive `lo` stands for "strictly positive".
        let open = lo > 0.0 && lo <= 1e-6;
        let want = match (open, hi.is_infinite()) {
            (true, true) => "must be > 0".to_string(),
            (true, false) => format!("must be in (0, {hi}]"),
            (false, true) => format!("must be >= {lo}"),
            (false, false) => format!("must be in [{lo}, {hi}]"),
        };
        return Err(PlannerError::invalid(field, format!("{v} {want}")));
    }
    Ok(())
}

/// Check that `v` is finite and strictly positive, naming `field`.
pub(crate) fn check_positive(field: &str, v: f64) -> Result<(), PlannerError> {
    if !v.is_finite() {
        return Err(PlannerError::NonFinite {
            field: field.to_string(),
        });
    }
    if v <= 0.0 {
        return Err(PlannerError::invalid(field, format!("{v} must be > 0")));
    }
    Ok(())
}

/// Check that the count `v` is in `lo..=hi`, naming `field`.
pub(crate) fn check_count(field: &str, v: usize, lo: usize, hi: usize) -> Result<(), PlannerError> {
    if v < lo || v > hi {
        return Err(PlannerError::invalid(
            field,
            format!("{v} is not in {lo}..={hi}"),
        ));
    }
    Ok(())
}

/// Prefix the field named by a parameter error with `prefix.` (errors of nested parameter
/// structs name their field relative to the outer struct); other errors pass unchanged.
pub(crate) fn within(prefix: &str, e: PlannerError) -> PlannerError {
    match e {
        PlannerError::InvalidParam { field, reason } => PlannerError::InvalidParam {
            field: format!("{prefix}.{field}"),
            reason,
        },
        PlannerError::NonFinite { field } => PlannerError::NonFinite {
            field: format!("{prefix}.{field}"),
        },
        other => other,
    }
}

/// A parameter error of a nested `topo_graph` struct as a planner error naming the field
/// `prefix.field`; other faults are kept as their source ([`PlannerError::Topo`]).
pub(crate) fn topo_within(prefix: &str, e: topo_graph::TopoError) -> PlannerError {
    match e.within(prefix) {
        topo_graph::TopoError::InvalidParam { field, reason } => {
            PlannerError::InvalidParam { field, reason }
        }
        topo_graph::TopoError::NonFinite { field } => PlannerError::NonFinite { field },
        other => PlannerError::Topo(other),
    }
}

/// A parameter error of a nested `qmap` struct as a planner error naming the field
/// `prefix.field`; other faults are kept as their source ([`PlannerError::Qmap`]).
pub(crate) fn qmap_within(prefix: &str, e: qmap::error::QmapError) -> PlannerError {
    match e.within(prefix) {
        qmap::error::QmapError::InvalidParam { field, reason } => {
            PlannerError::InvalidParam { field, reason }
        }
        qmap::error::QmapError::NonFinite { field } => PlannerError::NonFinite { field },
        other => PlannerError::Qmap(other),
    }
}
