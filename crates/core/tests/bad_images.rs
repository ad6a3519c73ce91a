//! Every file in `tests/bad/` must fail to read with a typed error naming it, never a
//! panic or a huge allocation (docs/DESIGN.md §10). Each entry came from fuzzing
//! (`fuzz/`, target `core_image`).
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use hifihead_core::{io, CoreError};

fn bad(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/bad").join(name)
}

#[test]
fn exr_with_a_huge_data_window_is_refused_before_decoding() {
    // The header declares a data window of ~2^31 × 2^31: the exr decoder would
    // allocate every channel for it (120 GB) before reading a pixel.
    let p = bad("exr_huge_data_window.exr");
    match io::read_depth_exr(&p) {
        Err(e @ (CoreError::Limit { .. } | CoreError::Decode { .. })) => {
            assert!(e.to_string().contains("exr_huge_data_window.exr"), "{e}");
        }
        other => panic!("expected a limit or decode error, got {other:?}"),
    }
}

#[test]
fn every_bad_file_fails_naming_it() {
    let mut n = 0;
    for e in std::fs::read_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/bad")).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let res = match p.extension().and_then(|x| x.to_str()) {
            Some("exr") => io::read_depth_exr(&p).map(|_| ()),
            _ => io::read_rgb8(&p).map(|_| ()),
        };
        let e = res.expect_err(&name).to_string();
        assert!(e.contains(&name), "{name}: {e}");
        n += 1;
    }
    assert!(n >= 1);
}
