//! The one error type of `qmap`.

use thiserror::Error;

/// Every fault `qmap` reports instead of panicking. Each variant names the offending
/// input so that a command-line layer can print it as a single clear line.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum QmapError {
    /// An EDC state number outside `1..=20`.
    #[error("EDC state number {0} is outside 1..=20")]
    InvalidStateNumber(u8),
    /// An EDC state index outside `0..=19`.
    #[error("EDC state index {0} is outside 0..=19")]
    InvalidStateIndex(usize),
    /// A number that must be finite is NaN or infinite.
    #[error("{field} is not a finite number")]
    NonFinite {
        /// The field or quantity at fault.
        field: String,
    },
    /// Degenerate geometry: coincident landmarks, a camera on the baseline, parallel rays.
    #[error("degenerate geometry: {0}")]
    Degenerate(String),
    /// A slice or list of the wrong length.
    #[error("{what} has length {got}, expected {expected}")]
    WrongLength {
        /// The field or quantity at fault.
        what: String,
        /// The length required.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// A probability weight below zero.
    #[error("weight {index} is negative ({value})")]
    NegativeWeight {
        /// Position of the weight (0-based; index 0 = state 1 for distributions).
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// Weights (or a fused product) with no mass at all: nothing to normalise.
    #[error("no probability mass: {0}")]
    ZeroMass(String),
    /// An estimator or algorithm parameter outside its valid range.
    #[error("invalid parameter {field}: {reason}")]
    InvalidParam {
        /// The parameter's field name.
        field: String,
        /// Why it is invalid.
        reason: String,
    },
    /// A measurement (view) that cannot be used.
    #[error("view {index}: {reason}")]
    InvalidView {
        /// 0-based index of the view.
        index: usize,
        /// Why it is invalid.
        reason: String,
    },
    // --- composition, triplet graph, propagation (H2) ---
    /// A propagation model or triplet graph that is malformed (wrong arity, unknown
    /// variable, bad prior ...); the message names the fault.
    #[error("invalid propagation model: {0}")]
    InvalidModel(String),
    /// Exact inference would need an intermediate factor above the configured limit.
    #[error(
        "exact elimination needs an intermediate factor of {needed} entries (over {vars} variables), above the limit of {limit}; use an approximate method"
    )]
    TooLarge {
        /// Entries of the largest intermediate factor (or joint assignments).
        needed: u128,
        /// Variables in that factor.
        vars: usize,
        /// The configured limit.
        limit: u128,
    },
    /// Priors and factors that admit no joint assignment.
    #[error("inconsistent model: {0}")]
    Inconsistent(String),
    /// A triplet id that is not a node of the triplet graph.
    #[error("unknown triplet [{}, {}, {}]", .0[0], .0[1], .0[2])]
    UnknownTriplet([u32; 3]),
    /// A triplet with two equal landmark ids.
    #[error("degenerate triplet [{}, {}, {}]: the three landmarks must be distinct", .0[0], .0[1], .0[2])]
    DegenerateTriplet([u32; 3]),
    /// A composition or permutation table that cannot be built or decoded.
    #[error("composition table: {0}")]
    Table(String),
}

impl QmapError {
    /// Shorthand for [`QmapError::InvalidParam`].
    pub fn param(field: impl Into<String>, reason: impl Into<String>) -> Self {
        QmapError::InvalidParam {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

impl QmapError {
    /// The same error with its field named relative to an outer struct: `prefix.field`
    /// for [`QmapError::InvalidParam`] and [`QmapError::NonFinite`] (an empty `prefix`
    /// changes nothing); other errors pass unchanged.
    pub fn within(self, prefix: &str) -> Self {
        if prefix.is_empty() {
            return self;
        }
        match self {
            QmapError::InvalidParam { field, reason } => QmapError::InvalidParam {
                field: format!("{prefix}.{field}"),
                reason,
            },
            QmapError::NonFinite { field } => QmapError::NonFinite {
                field: format!("{prefix}.{field}"),
            },
            other => other,
        }
    }
}
