//! Errors of the export crate, split by cause. Every variant that concerns a file names it.

use std::path::PathBuf;

/// Result alias for mesh and scene I/O.
pub type Result<T, E = ExportError> = std::result::Result<T, E>;

/// Why a mesh or scene could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file was read but its contents are malformed (`line` is 1-based when known).
    #[error("{path}{}: {reason}", line.map(|l| format!(":{l}")).unwrap_or_default())]
    Parse { path: PathBuf, line: Option<usize>, reason: String },
    /// A count or size exceeds a limit (DESIGN §10) or what the file can hold.
    #[error("{path}: {what} exceeds the limit ({value} > {limit})")]
    Limit { path: PathBuf, what: String, value: u64, limit: u64 },
    /// The file uses a feature this reader does not support.
    #[error("{path}: unsupported: {what}")]
    Unsupported { path: PathBuf, what: String },
    /// The scene to write is inconsistent (bad indices, delta counts, ...).
    #[error("{path}: cannot write: {reason}")]
    Invalid { path: PathBuf, reason: String },
}

impl ExportError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        ExportError::Io { path: path.into(), source }
    }
    pub(crate) fn parse(path: impl Into<PathBuf>, line: Option<usize>, reason: impl std::fmt::Display) -> Self {
        ExportError::Parse { path: path.into(), line, reason: reason.to_string() }
    }
    pub(crate) fn invalid(path: impl Into<PathBuf>, reason: impl std::fmt::Display) -> Self {
        ExportError::Invalid { path: path.into(), reason: reason.to_string() }
    }
    pub(crate) fn limit(path: impl Into<PathBuf>, what: impl Into<String>, value: u64, limit: u64) -> Self {
        ExportError::Limit { path: path.into(), what: what.into(), value, limit }
    }
}
