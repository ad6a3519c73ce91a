//! Shared helpers of the face tests: locate the dlib models and test data.
#![allow(dead_code)]

use std::path::PathBuf;

/// `$HIFIHEAD_HOME/dlib/<name>.dat` (default home `~/.cache/hifihead`), or None with a
/// message saying the test is skipped.
pub fn dlib_model(name: &str) -> Option<PathBuf> {
    let home = std::env::var_os("HIFIHEAD_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/hifihead")))?;
    let p = home.join("dlib").join(format!("{name}.dat"));
    if p.is_file() {
        Some(p)
    } else {
        eprintln!("SKIP: dlib model {} not installed (run `hifihead setup`)", p.display());
        None
    }
}

/// A file of `/work/shared/data` style test data relative to the crate, or None (skip).
pub fn shared_data(rel: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(rel);
    if p.is_file() {
        Some(p)
    } else {
        eprintln!("SKIP: shared test data {} absent", p.display());
        None
    }
}

/// A committed test file under `crates/face/tests/`.
pub fn test_file(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests").join(rel)
}
