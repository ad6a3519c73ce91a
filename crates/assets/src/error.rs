//! Errors of the assets crate, split by cause. Every variant that concerns a file names it.

use std::path::PathBuf;

/// Result alias for asset operations.
pub type Result<T, E = AssetError> = std::result::Result<T, E>;

/// Why the assets could not be located or installed.
#[derive(Debug, thiserror::Error)]
pub enum AssetError {
    /// Neither `--home`, `HIFIHEAD_HOME` nor `HOME` says where the cache lives.
    #[error("no asset cache folder: pass --home DIR or set HIFIHEAD_HOME (or HOME)")]
    NoHome,
    /// No working pip was found.
    #[error(
        "pip not found (tried: {tried}); hifihead setup downloads its pinned assets with pip once. \
         Install it, e.g. `apt-get install python3-pip` or `python3 -m ensurepip --upgrade`, \
         or point HIFIHEAD_PIP at a pip executable"
    )]
    PipNotFound { tried: String },
    /// pip ran but did not deliver the package file (no network, registry down, ...).
    #[error(
        "pip could not download {package}=={version}: {detail}\n\
         hifihead setup needs the Python package registry (PyPI) once; after that everything runs offline"
    )]
    Download { package: String, version: String, detail: String },
    /// The downloaded file is not the pinned one. The file has been removed.
    #[error(
        "{path}: sha256 mismatch for {package}=={version}: expected {expected}, got {actual} (the file was removed)"
    )]
    Checksum { path: PathBuf, package: String, version: String, expected: String, actual: String },
    /// The archive could not be read or holds an unsafe or missing entry.
    #[error("{path}: {reason}")]
    Archive { path: PathBuf, reason: String },
    /// An archive entry exceeds a limit of DESIGN §10.
    #[error("{path}: {what} exceeds the limit ({value} > {limit})")]
    Limit { path: PathBuf, what: String, value: u64, limit: u64 },
    /// A file or folder could not be read, written or renamed.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Another `setup` holds the cache lock for too long.
    #[error("{path}: another hifihead setup is running (lock held for more than {waited_s} s); remove the lock file if it is stale")]
    Locked { path: PathBuf, waited_s: u64 },
}

impl AssetError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        AssetError::Io { path: path.into(), source }
    }
    pub(crate) fn archive(path: impl Into<PathBuf>, reason: impl std::fmt::Display) -> Self {
        AssetError::Archive { path: path.into(), reason: reason.to_string() }
    }
}
