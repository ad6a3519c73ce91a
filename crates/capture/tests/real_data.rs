//! The readers against the real files in `../shared/data` (skipped when absent;
//! failing under `CI=true`, `hifihead_assets::skip_or_fail`).
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use hifihead_capture::{open_capture, CaptureFormat, OpenOptions};

fn data(name: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(name);
    if p.exists() {
        Some(p)
    } else {
        hifihead_assets::skip_or_fail(format_args!("{} not present", p.display()));
        None
    }
}

#[test]
fn iphone_truedepth_single_frame() {
    let Some(dir) = data("iphone-truedepth-frame") else { return };
    for path in [dir.clone(), dir.join("image_0.jpg")] {
        let cap = open_capture(&path, &OpenOptions::default()).unwrap();
        assert_eq!(cap.format, CaptureFormat::SingleFrame);
        assert_eq!(cap.len(), 1);
        let k = cap.intrinsics;
        assert_eq!((k.width, k.height), (192, 256));
        assert!((k.fx - 195.8).abs() < 0.5 && (k.fy - 195.8).abs() < 0.5, "{k:?}");
        assert!((k.cx - 96.4).abs() < 0.5 && (k.cy - 124.3).abs() < 0.5, "{k:?}");
        let f = cap.load_frame(0).unwrap();
        assert_eq!(f.color.dims(), (192, 256));
        assert_eq!(f.depth.dims(), (192, 256));
        // The face is at 0.31–0.38 m: the image centre must be in that range.
        let z = f.depth.get(96, 128, 0);
        assert!(z > 0.28 && z < 0.42, "centre depth {z}");
        let valid = f.depth.data().iter().filter(|z| z.is_finite()).count();
        assert!(valid > 192 * 256 / 2);
    }
}

#[test]
fn truedepth_png_folder() {
    let Some(dir) = data("truedepth-depth-sample") else { return };
    let cap = open_capture(&dir, &OpenOptions::default()).unwrap();
    assert_eq!(cap.format, CaptureFormat::TrueDepthPng);
    assert_eq!(cap.len(), 1);
    let k = cap.intrinsics;
    assert_eq!((k.width, k.height), (640, 480));
    assert!((k.fx - 436.78).abs() < 0.01 && (k.cx - 321.61).abs() < 0.01 && (k.cy - 239.48).abs() < 0.01, "{k:?}");
    let f = cap.load_frame(0).unwrap();
    assert_eq!(f.color.dims(), (640, 480));
    let valid: Vec<f32> = f.depth.data().iter().copied().filter(|z| z.is_finite()).collect();
    assert!(valid.len() > 10_000);
    let mean = valid.iter().sum::<f32>() / valid.len() as f32;
    // 0.1 mm codes: a calibration board at arm's length.
    assert!(mean > 0.15 && mean < 2.0, "mean depth {mean} m");
}
