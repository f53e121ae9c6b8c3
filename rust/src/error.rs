//! Errors of fsto's core, both stages. Every message says what was wrong and how to fix it, because the
//! bindings pass it to Python users unchanged.

use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// An argument is malformed: NaN, out of range, wrong shape.
    InvalidInput { field: &'static str, message: String },
    /// The grid would need more memory than the caller allowed.
    GridTooLarge { nodes: u64, bytes: u64, limit: u64 },
    /// The start node is occupied, so no collision-free path can leave it.
    StartBlocked { x: f64, y: f64, t: f64 },
}

impl Error {
    pub(crate) fn invalid(field: &'static str, message: impl Into<String>) -> Self {
        Error::InvalidInput { field, message: message.into() }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidInput { field, message } => write!(f, "{field}: {message}"),
            Error::GridTooLarge { nodes, bytes, limit } => write!(
                f,
                "grid of {nodes} nodes needs {bytes} bytes for occupancy and search state, \
                 over the limit of {limit} bytes; use a coarser resolution or raise max_memory_bytes"
            ),
            Error::StartBlocked { x, y, t } => write!(
                f,
                "start node at x={x}, y={y}, t={t} is occupied by an obstacle (ego radius and sweep \
                 included); no collision-free path can leave it"
            ),
        }
    }
}

impl std::error::Error for Error {}

pub type Result<T> = std::result::Result<T, Error>;

/// Rejects NaN and infinities with a message naming the field.
pub(crate) fn finite(field: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(Error::invalid(field, format!("must be a finite number, got {value}")))
    }
}

/// Rejects values that are not finite and strictly positive.
pub(crate) fn positive(field: &'static str, value: f64) -> Result<f64> {
    if finite(field, value)? > 0.0 {
        Ok(value)
    } else {
        Err(Error::invalid(field, format!("must be > 0, got {value}")))
    }
}
