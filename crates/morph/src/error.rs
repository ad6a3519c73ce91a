//! Errors of the morph crate, split by cause: I/O, a file that cannot be decoded
//! (corrupt, truncated, wrong layout), limits, and inconsistent model contents.

use std::path::PathBuf;

/// Result alias for morph operations.
pub type Result<T, E = MorphError> = std::result::Result<T, E>;

/// An error of the morphable-model code. Variants that concern a file name it.
#[derive(Debug, thiserror::Error)]
pub enum MorphError {
    /// The file could not be opened, read, written or renamed.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The model file is not a valid hifihead model file (bad header, bad JSON,
    /// missing tensor, wrong dtype or shape, truncated data, checksum mismatch).
    #[error("{path}: not a valid model file: {reason}")]
    Corrupt { path: PathBuf, reason: String },
    /// The model file was written by a newer or unknown format version.
    #[error("{path}: unsupported model format version {found} (this build reads {supported})")]
    Version { path: PathBuf, found: u32, supported: u32 },
    /// The model's contents are inconsistent (lengths, indices, non-finite values).
    #[error("invalid model: {0}")]
    Invalid(String),
    /// A MAT file could not be read.
    #[error(transparent)]
    Mat(#[from] Mat5Error),
    /// An imported file lacks a variable or has one of the wrong size or kind.
    #[error("{path}: {reason}")]
    Import { path: PathBuf, reason: String },
    /// A name (expression, region) that the model does not have.
    #[error("unknown {kind} '{name}'")]
    UnknownName { kind: &'static str, name: String },
}

impl MorphError {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        MorphError::Io { path: path.into(), source }
    }
    /// A corrupt-file error for `path`.
    pub fn corrupt(path: impl Into<PathBuf>, reason: impl std::fmt::Display) -> Self {
        MorphError::Corrupt { path: path.into(), reason: reason.to_string() }
    }
    /// An import error for `path`.
    pub fn import(path: impl Into<PathBuf>, reason: impl std::fmt::Display) -> Self {
        MorphError::Import { path: path.into(), reason: reason.to_string() }
    }
}

/// An error of the MAT-file v5 reader/writer. Every variant names the file (or
/// `<memory>` for a byte buffer) and, where it applies, the byte offset.
#[derive(Debug, thiserror::Error)]
pub enum Mat5Error {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The bytes are not a valid MAT v5 file.
    #[error("{path}: invalid MAT v5 data at byte {offset}: {reason}")]
    Decode { path: PathBuf, offset: u64, reason: String },
    /// The file ends before an element does.
    #[error("{path}: truncated MAT file: element at byte {offset} needs {needed} bytes, {available} left")]
    Truncated { path: PathBuf, offset: u64, needed: u64, available: u64 },
    /// A size exceeds the reader's limits (DESIGN §10).
    #[error("{path}: {what} exceeds the limit ({value} > {limit})")]
    Limit { path: PathBuf, what: &'static str, value: u64, limit: u64 },
    /// Valid MAT data that this reader does not support (v7.3/HDF5, sparse, objects...).
    #[error("{path}: unsupported MAT content: {what}")]
    Unsupported { path: PathBuf, what: String },
}
