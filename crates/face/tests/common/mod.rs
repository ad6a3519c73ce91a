//! Shared helpers of the face tests: locate the dlib models and test data.
#![allow(dead_code)]

use std::path::PathBuf;

/// `$HIFIHEAD_HOME/dlib/<name>.dat` through the assets crate (installing it when
/// possible), or None after [`hifihead_assets::skip_or_fail`] (a skip locally, a
/// failure under CI).
pub fn dlib_model(name: &str) -> Option<PathBuf> {
    use hifihead_assets::DlibModel;
    let model = DlibModel::ALL
        .into_iter()
        .find(|m| m.file_name() == format!("{name}.dat"))
        .unwrap_or_else(|| panic!("{name}.dat is not one of the pinned dlib models"));
    hifihead_assets::dlib_model_or_skip(model)
}

/// A file of the shared real test data (`../shared/data` beside the repository), or
/// None after [`hifihead_assets::skip_or_fail`] (a skip locally, a failure under CI).
#[track_caller]
pub fn shared_data(rel: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(rel);
    if p.is_file() {
        Some(p)
    } else {
        hifihead_assets::skip_or_fail(format_args!("shared test data {} absent", p.display()));
        None
    }
}

/// A committed test file under `crates/face/tests/`.
pub fn test_file(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests").join(rel)
}

/// The committed reference JSON `tests/reference/<name>.json` (written by
/// tools/dlib_reference.sh). It is part of the repository: absent or unreadable is a
/// failure, never a skip.
#[track_caller]
pub fn reference(name: &str) -> serde_json::Value {
    let p = test_file(&format!("reference/{name}.json"));
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| {
        panic!("committed reference {} unreadable: {e} (regenerate: tools/dlib_reference.sh)", p.display())
    });
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("reference {} is not JSON: {e}", p.display()))
}

/// The path of the image a reference JSON was computed on (its `image` field, relative
/// to the repository root). Images in the repository must be there (a failure
/// otherwise); images of the shared data (`../shared/data/...`) may be absent: None
/// after [`hifihead_assets::skip_or_fail`].
#[track_caller]
pub fn reference_image_path(reference: &serde_json::Value) -> Option<PathBuf> {
    let rel = reference["image"].as_str().unwrap_or_else(|| panic!("reference without an \"image\" field"));
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..").join(rel);
    if p.is_file() {
        return Some(p);
    }
    if rel.starts_with("../shared/data/") {
        hifihead_assets::skip_or_fail(format_args!("shared test image {} absent", p.display()));
        return None;
    }
    panic!("committed test image {} absent", p.display());
}

/// The image a reference JSON was computed on, decoded to 8-bit RGB (see
/// [`reference_image_path`] for when it is None).
#[track_caller]
pub fn reference_image(reference: &serde_json::Value) -> Option<hifihead_core::Image<u8>> {
    let p = reference_image_path(reference)?;
    Some(hifihead_core::io::read_rgb8(&p).unwrap_or_else(|e| panic!("cannot decode {}: {e}", p.display())))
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
