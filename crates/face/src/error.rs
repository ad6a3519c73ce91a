//! The error type of `hifihead-face`.

use std::path::PathBuf;

/// What is wrong inside a dlib-serialised byte stream (no file name: see
/// [`FaceError::Malformed`], which adds it).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FormatProblem {
    /// The data ends before `what` is complete.
    #[error("unexpected end of data while reading {what}")]
    Truncated { what: &'static str },
    /// An integer's leading byte announces more bytes than its type holds, or a
    /// negative value where only non-negative ones are allowed.
    #[error("bad integer encoding (leading byte {byte:#04x}) for {what}")]
    BadInteger { what: &'static str, byte: u8 },
    /// A value that is well encoded but out of the range that makes sense.
    #[error("{what} = {value} is out of range ({limit})")]
    OutOfRange { what: &'static str, value: i128, limit: &'static str },
    /// A version tag (string or integer) that this reader does not know.
    #[error("unexpected version {found:?} for {what}")]
    Version { what: &'static str, found: String },
    /// Anything else: inconsistent sizes, bad booleans, non-finite numbers...
    #[error("{what}: {detail}")]
    Invalid { what: &'static str, detail: String },
    /// Bytes left after the last object.
    #[error("{count} trailing bytes after the end of the object")]
    Trailing { count: usize },
}

/// A [`FormatProblem`] with the byte offset where it was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("at byte {offset}: {problem}")]
pub struct DlibFormatError {
    pub offset: u64,
    pub problem: FormatProblem,
}

/// Errors of the face-analysis crate.
#[derive(Debug, thiserror::Error)]
pub enum FaceError {
    /// A file could not be read at all.
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A dlib model file is malformed (truncated, wrong magic/version, absurd sizes...).
    #[error("{path}: malformed dlib {kind} file at byte {offset}: {problem}")]
    Malformed {
        path: PathBuf,
        /// Which reader: "dnn", "shape predictor".
        kind: &'static str,
        offset: u64,
        problem: FormatProblem,
    },
    /// The file is well-formed but holds a network/model this crate cannot run
    /// (e.g. a detector file given to the descriptor).
    #[error("{path}: unsupported {kind}: {detail}")]
    Unsupported { path: PathBuf, kind: &'static str, detail: String },
    /// Bad arguments to an API call (empty image, box outside the image...).
    #[error("invalid input: {what}: {detail}")]
    InvalidInput { what: &'static str, detail: String },
}

impl FaceError {
    /// Attach a file name to a format error.
    pub fn malformed(path: impl Into<PathBuf>, kind: &'static str, e: DlibFormatError) -> Self {
        FaceError::Malformed { path: path.into(), kind, offset: e.offset, problem: e.problem }
    }
}

/// Result alias of this crate.
pub type Result<T, E = FaceError> = std::result::Result<T, E>;
