//! CNN face detector (640×480, upsample 0) and 68-point landmarks, side by side with
//! dlib in the same run: when `tools/.venv-dlib` exists (made by
//! `tools/dlib_reference.sh`), `tools/dlib_speed.py` times dlib on the same image first
//! and the ratios are printed (lines starting with `RATIO`).
//!
//! `cargo bench -p hifihead-face --bench detect -- --warm-up-time 1 --measurement-time 3`

use std::path::{Path, PathBuf};
use std::time::Instant;

use criterion::Criterion;
use hifihead_assets::{dlib_model_or_skip, DlibModel};
use hifihead_core::Image;
use hifihead_face::detect::FaceDetector;
use hifihead_face::shape::ShapePredictor;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The committed 640×480 test image (absent or undecodable is a failure).
fn image() -> Image<u8> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/astronaut_640x480.png");
    hifihead_core::io::read_rgb8(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn median_ms(runs: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..runs)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1000.0
        })
        .collect();
    t.sort_by(|a, b| a.total_cmp(b));
    t[runs / 2]
}

/// dlib's timings from tools/dlib_speed.py, when its virtualenv is there.
fn dlib_times() -> Option<serde_json::Value> {
    let venv = root().join("tools/.venv-dlib/bin/python");
    if !venv.exists() {
        eprintln!("RATIO: tools/.venv-dlib absent (run tools/dlib_reference.sh): no dlib baseline");
        return None;
    }
    let out = std::process::Command::new(venv).arg(root().join("tools/dlib_speed.py")).output().ok()?;
    let s = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(s.trim()).ok()
}

fn main() {
    // The models through the asset locator (installed when possible); missing models
    // skip locally and fail under CI=true.
    let (Some(det_path), Some(sp_path)) =
        (dlib_model_or_skip(DlibModel::FaceDetector), dlib_model_or_skip(DlibModel::Landmarks68))
    else {
        return;
    };
    let img = image();
    let det = FaceDetector::open(&det_path).expect("detector");
    let sp = ShapePredictor::open(&sp_path).expect("shape predictor");
    let faces = det.detect(&img, 0).expect("detect");
    // The astronaut's face: a bench of a detector that finds nothing measures nothing.
    assert_eq!(faces.len(), 1, "the bench image has one face: {faces:?}");
    let bx = faces[0].rect;

    // Side by side: dlib first, then ours, in the same process run.
    if let Some(d) = dlib_times() {
        let ours_det = median_ms(3, || {
            det.detect(&img, 0).ok();
        });
        let ours_lm = median_ms(3, || {
            for _ in 0..100 {
                sp.predict(&img, bx).ok();
            }
        }) / 100.0;
        let dd = d["detector_ms_upsample0"].as_f64().unwrap_or(f64::NAN);
        let dl = d["landmarks68_ms"].as_f64().unwrap_or(f64::NAN);
        eprintln!(
            "RATIO detector 640x480 upsample0: dlib {dd:.1} ms, ours {ours_det:.1} ms, speed-up {:.2}x",
            dd / ours_det
        );
        eprintln!("RATIO landmarks68 per face: dlib {dl:.3} ms, ours {ours_lm:.3} ms, speed-up {:.2}x", dl / ours_lm);
    }

    let mut c = Criterion::default().configure_from_args();
    c.bench_function("detector_640x480_upsample0", |b| b.iter(|| det.detect(&img, 0).ok()));
    c.bench_function("landmarks68_one_face", |b| b.iter(|| sp.predict(&img, bx).ok()));
    c.final_summary();
}
