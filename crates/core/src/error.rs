//! Errors of the core crate, split by cause (I/O, decoding, limits, parameters).

use std::path::PathBuf;

/// Result alias for core operations.
pub type Result<T, E = CoreError> = std::result::Result<T, E>;

/// An error from a core operation. Every variant that concerns a file names it.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file was read but its contents could not be decoded.
    #[error("{path}: cannot decode: {reason}")]
    Decode { path: PathBuf, reason: String },
    /// The input exceeds a limit of DESIGN §10.
    #[error("{path}: {what} exceeds the limit ({value} > {limit})")]
    Limit { path: PathBuf, what: &'static str, value: u64, limit: u64 },
    /// A parameter is out of range or inconsistent.
    #[error("invalid parameter: {0}")]
    Param(String),
}

impl CoreError {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        CoreError::Io { path: path.into(), source }
    }
    /// A decoding error for `path`.
    pub fn decode(path: impl Into<PathBuf>, reason: impl std::fmt::Display) -> Self {
        CoreError::Decode { path: path.into(), reason: reason.to_string() }
    }
}
