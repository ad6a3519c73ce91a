//! Shared helpers of the face tests: locate the dlib models and test data.
#![allow(dead_code)]

use std::path::PathBuf;

/// `$HIFIHEAD_HOME/dlib/<name>.dat` through the assets crate (installing it when
/// possible), or None with a message saying the test is skipped.
pub fn dlib_model(name: &str) -> Option<PathBuf> {
    use hifihead_assets::DlibModel;
    let model = DlibModel::ALL.into_iter().find(|m| m.file_name() == format!("{name}.dat"))?;
    hifihead_assets::dlib_model_or_skip(model)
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

/// The reference JSON `tests/reference/<name>.json`, or None (skip) when absent.
pub fn reference(name: &str) -> Option<serde_json::Value> {
    let p = test_file(&format!("reference/{name}.json"));
    match std::fs::read_to_string(&p) {
        Ok(s) => serde_json::from_str(&s).ok(),
        Err(_) => {
            eprintln!("SKIP: reference {} absent (run tools/dlib_reference.sh)", p.display());
            None
        }
    }
}

/// The image a reference JSON was computed on (path relative to the repository root),
/// or None (skip) when it is not available here.
pub fn reference_image(reference: &serde_json::Value) -> Option<hifihead_core::Image<u8>> {
    let rel = reference["image"].as_str()?;
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..").join(rel);
    if !p.is_file() {
        eprintln!("SKIP: test image {} absent", p.display());
        return None;
    }
    hifihead_core::io::read_rgb8(&p).ok()
}

/// Whether our decoded pixels are exactly those dlib's reference was computed on (JPEG
/// decoders differ by a few grey levels; the agreement tests are strict only then).
pub fn same_pixels(reference: &serde_json::Value, img: &hifihead_core::Image<u8>) -> bool {
    use sha2::Digest;
    let ours = format!("{:x}", sha2::Sha256::digest(img.data()));
    let same = reference["pixels_sha256"].as_str() == Some(ours.as_str());
    if !same {
        eprintln!(
            "NOTE: decoded pixels of {} differ from the reference decoder's: loose tolerances",
            reference["image"]
        );
    }
    same
}
