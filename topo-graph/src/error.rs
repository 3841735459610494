//! The crate's one error type.

use thiserror::Error;

/// Everything that can go wrong in `topo-graph`. Each variant names the fault.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum TopoError {
    /// A number that must be finite was NaN or infinite.
    #[error("{field} is not a finite number")]
    NonFinite {
        /// The field at fault.
        field: String,
    },
    /// A polygon is degenerate (fewer than 3 vertices, zero area, repeated vertices)
    /// or self-intersecting.
    #[error("invalid polygon: {reason}")]
    InvalidPolygon {
        /// What is wrong with it.
        reason: String,
    },
    /// A circle with a non-positive or non-finite radius.
    #[error("invalid circle: {reason}")]
    InvalidCircle {
        /// What is wrong with it.
        reason: String,
    },
    /// A segment of zero length or with non-finite endpoints.
    #[error("invalid segment: {reason}")]
    InvalidSegment {
        /// What is wrong with it.
        reason: String,
    },
    /// Bounds with `min >= max` on an axis, or non-finite bounds.
    #[error("invalid bounds: {reason}")]
    InvalidBounds {
        /// What is wrong with them.
        reason: String,
    },
    /// A parameter outside its admissible range.
    #[error("invalid parameter {field}: {reason}")]
    InvalidParam {
        /// The parameter's name.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The query's start configuration is in collision (or outside the bounds).
    #[error("start {x}, {y} is in collision or outside the free space")]
    StartInvalid {
        /// Start x.
        x: f64,
        /// Start y.
        y: f64,
    },
    /// The query's goal configuration is in collision (or outside the bounds).
    #[error("goal {x}, {y} is in collision or outside the free space")]
    GoalInvalid {
        /// Goal x.
        x: f64,
        /// Goal y.
        y: f64,
    },
    /// No collision-free path was found between start and goal.
    #[error("no path found: {reason}")]
    NoPath {
        /// Why (for example: start and goal in different components of the roadmap).
        reason: String,
    },
    /// A scan whose lengths disagree or which has no beams.
    #[error("invalid scan: {reason}")]
    InvalidScan {
        /// What is wrong with it.
        reason: String,
    },
    /// A vertex, landmark or shape id that does not exist.
    #[error("unknown {what} id {id}")]
    UnknownId {
        /// What kind of id.
        what: String,
        /// The id.
        id: u64,
    },
}

impl TopoError {
    /// Shorthand for [`TopoError::NonFinite`].
    pub(crate) fn non_finite(field: impl Into<String>) -> Self {
        TopoError::NonFinite {
            field: field.into(),
        }
    }

    /// Shorthand for [`TopoError::InvalidParam`].
    pub(crate) fn param(field: impl Into<String>, reason: impl Into<String>) -> Self {
        TopoError::InvalidParam {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

impl TopoError {
    /// The same error with its field named relative to an outer struct: `prefix.field`
    /// for [`TopoError::InvalidParam`] and [`TopoError::NonFinite`] (a nested parameter
    /// struct names its fields relative to itself); other errors pass unchanged.
    pub fn within(self, prefix: &str) -> Self {
        match self {
            TopoError::InvalidParam { field, reason } => TopoError::InvalidParam {
                field: format!("{prefix}.{field}"),
                reason,
            },
            TopoError::NonFinite { field } => TopoError::NonFinite {
                field: format!("{prefix}.{field}"),
            },
            other => other,
        }
    }
}

/// Check that `v` is finite and in `[lo, hi]`, naming `field`.
pub(crate) fn check_range(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), TopoError> {
    if !v.is_finite() {
        return Err(TopoError::non_finite(field));
    }
    if v < lo || v > hi {
        return Err(TopoError::param(
            field,
            format!("{v} is not in [{lo}, {hi}]"),
        ));
    }
    Ok(())
}
