//! The error type of `eval`.

/// Everything that can go wrong in `eval`: an invalid or unreadable world, a bad
/// parameter, or a failure reported by another qexplore crate.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvalError {
    /// A world failed validation; `field` names the offending part
    /// (for example `obstacles[2].polygon`).
    #[error("{field}: {msg}")]
    InvalidWorld {
        /// Path of the faulty field inside the world file.
        field: String,
        /// What is wrong with it.
        msg: String,
    },
    /// The world text is not valid JSON for the world format (serde's message,
    /// with line and column).
    #[error("world JSON: {0}")]
    Parse(String),
    /// A world file exists but could not be read.
    #[error("cannot read world file {path}: {msg}")]
    Io {
        /// The path given.
        path: String,
        /// The operating system's message.
        msg: String,
    },
    /// Neither a built-in world name nor an existing file.
    #[error("unknown world `{name}`: not a built-in world ({known}) and no such file")]
    UnknownWorld {
        /// The name or path given.
        name: String,
        /// The built-in names, comma separated.
        known: String,
    },
    /// A parameter (of the simulator, a run, a policy) is out of range.
    #[error("invalid parameter {field}: {reason}")]
    InvalidParam {
        /// The parameter's name.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A parameter that must be finite is NaN or infinite.
    #[error("invalid parameter {field}: must be a finite number")]
    NonFinite {
        /// The field at fault.
        field: String,
    },
    /// A fault of the qualitative map about one named input (`what`: an estimate, a
    /// triplet).
    #[error("{what}: {source}")]
    QmapAt {
        /// The input at fault.
        what: String,
        /// The fault.
        #[source]
        source: qmap::error::QmapError,
    },
    /// A failure inside another qexplore crate, with its message.
    #[error("{0}")]
    Upstream(String),
    /// A fault of the exploration core or the planner.
    #[error(transparent)]
    Planner(#[from] planner::PlannerError),
    /// A fault of the qualitative map.
    #[error(transparent)]
    Qmap(#[from] qmap::error::QmapError),
    /// A fault of the topological layer.
    #[error(transparent)]
    Topo(#[from] topo_graph::TopoError),
    /// A map, landmark or log file is missing, unreadable or wrong; `msg` names the
    /// field or the fault (for example `resolution: must be a positive number`).
    #[error("{file}: {msg}")]
    File {
        /// The file's path as given (or as resolved from another file).
        file: String,
        /// What is wrong with it.
        msg: String,
    },
    /// A malformed line of a text log (MRCLAM): `FILE:LINE: msg`.
    #[error("{file}:{line}: {msg}")]
    Line {
        /// The file's path.
        file: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong with the line.
        msg: String,
    },
}

/// The error returned by world loading and validation (an alias of [`EvalError`]).
pub type WorldError = EvalError;

impl EvalError {
    /// Shorthand for [`EvalError::InvalidWorld`].
    pub fn world(field: impl Into<String>, msg: impl Into<String>) -> Self {
        EvalError::InvalidWorld {
            field: field.into(),
            msg: msg.into(),
        }
    }

    /// Shorthand for [`EvalError::File`].
    pub fn file(file: impl std::fmt::Display, msg: impl Into<String>) -> Self {
        EvalError::File {
            file: file.to_string(),
            msg: msg.into(),
        }
    }

    /// Shorthand for [`EvalError::InvalidParam`].
    pub fn param(field: impl Into<String>, reason: impl Into<String>) -> Self {
        EvalError::InvalidParam {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

impl EvalError {
    /// A `qmap` fault of a parameter struct nested at `prefix` as an [`EvalError`]: its
    /// parameter faults become [`EvalError::InvalidParam`] / [`EvalError::NonFinite`]
    /// naming `prefix.field`; other faults keep their source ([`EvalError::Qmap`]).
    pub fn from_qmap_within(prefix: &str, e: qmap::error::QmapError) -> Self {
        match e.within(prefix) {
            qmap::error::QmapError::InvalidParam { field, reason } => {
                EvalError::InvalidParam { field, reason }
            }
            qmap::error::QmapError::NonFinite { field } => EvalError::NonFinite { field },
            other => EvalError::Qmap(other),
        }
    }
}
