//! The one error type of the capture readers and writers: every variant names the file.

use std::path::PathBuf;

use hifihead_core::CoreError;

/// What went wrong reading or writing a capture, with the file it concerns.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// The file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The bytes are not what the format says (truncated, corrupt, wrong syntax).
    #[error("{}: cannot decode: {reason}", path.display())]
    Decode { path: PathBuf, reason: String },
    /// Decodable but unusable (missing field, wrong shape, inconsistent sizes).
    #[error("{}: invalid capture: {reason}", path.display())]
    Invalid { path: PathBuf, reason: String },
    /// A DESIGN §10 limit is exceeded (frames, unpacked entry size, image size, paths).
    #[error("{}: limit exceeded: {reason}", path.display())]
    Limit { path: PathBuf, reason: String },
    /// A format or variant that this reader does not handle.
    #[error("{}: unsupported: {reason}", path.display())]
    Unsupported { path: PathBuf, reason: String },
    /// An image/depth codec error from `hifihead-core` (it names the file itself).
    #[error(transparent)]
    Core(#[from] CoreError),
    /// A mesh of the ground truth (`gt/mesh.obj`) could not be read or written
    /// (`hifihead-export` names the file itself).
    #[error(transparent)]
    Mesh(#[from] hifihead_export::ExportError),
}

/// Results of this crate.
pub type Result<T, E = CaptureError> = std::result::Result<T, E>;

impl CaptureError {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        CaptureError::Io { path: path.into(), source }
    }
    pub fn decode(path: impl Into<PathBuf>, reason: impl std::fmt::Display) -> Self {
        CaptureError::Decode { path: path.into(), reason: reason.to_string() }
    }
    pub fn invalid(path: impl Into<PathBuf>, reason: impl std::fmt::Display) -> Self {
        CaptureError::Invalid { path: path.into(), reason: reason.to_string() }
    }
    pub fn limit(path: impl Into<PathBuf>, reason: impl std::fmt::Display) -> Self {
        CaptureError::Limit { path: path.into(), reason: reason.to_string() }
    }
    pub fn unsupported(path: impl Into<PathBuf>, reason: impl std::fmt::Display) -> Self {
        CaptureError::Unsupported { path: path.into(), reason: reason.to_string() }
    }
}
