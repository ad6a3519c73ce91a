//! Issue 15, point 6: realism measured, not asserted. On frontal frames of synthetic
//! captures of the default model (seeds 1–8, 6 frames each: 1–3 frontal frames per
//! subject), dlib's 68 points against the ground truth: ≤ 4 px on the eyes (points
//! 36–47) per subject and over all, and ≤ 4 px over all 68 points and all subjects
//! (measured 3.64 / 1.80 px; per subject the mean ranges 2.9–4.5 px, so one subject
//! alone is not asserted: see DESIGN §8), and the detector's score on them no lower
//! than 0.9 × its score on the real iPhone frame and photo of `../shared/data` (when
//! present). Skips without the assets.
#![allow(clippy::unwrap_used)]

mod support;

use std::path::Path;
use std::sync::Arc;

use hifihead_face::detect::FaceDetector;
use hifihead_face::shape::ShapePredictor;
use hifihead_morph::MorphableModel;
use support::realism;

#[test]
fn dlib_finds_the_synthetic_landmarks_and_scores_them_like_real_faces() {
    use hifihead_assets::DlibModel;
    let Some(det) = hifihead_assets::dlib_model_or_skip(DlibModel::FaceDetector) else { return };
    let Some(sp) = hifihead_assets::dlib_model_or_skip(DlibModel::Landmarks68) else { return };
    let store = hifihead_assets::AssetStore::open(None).unwrap();
    let mp = hifihead_builder::default_model_path(&store);
    if !mp.is_file() {
        hifihead_assets::skip_or_fail(format_args!("no default model at {} (run `hifihead setup`)", mp.display()));
        return;
    }
    let model = Arc::new(MorphableModel::load(&mp).unwrap());
    let anny = store.anny_data().ok();
    let (det, sp) = (FaceDetector::open(det).unwrap(), ShapePredictor::open(sp).unwrap());
    let tmp = tempfile::tempdir().unwrap();
    let (mut mean, mut eyes, mut score, mut frames) = (0.0, 0.0, 0.0, 0usize);
    for seed in 1..=8u64 {
        let subject = hifihead_synth::Subject::default_random(model.clone(), anny.as_deref(), seed).unwrap();
        let dir = tmp.path().join(format!("s{seed}"));
        // 6 frames: the trajectory's frontal stretches (start, t ≈ 0.7, end).
        let opts = hifihead_synth::SynthOptions { seed, frames: 6, ..Default::default() };
        hifihead_synth::synthesize(&subject, &opts, &dir).unwrap();
        let e = realism::frontal_errors(&dir, &det, &sp);
        eprintln!(
            "seed {seed}: {} frontal frames, {} without a face, mean {:.2} px, eyes {:.2} px, score {:.3}",
            e.frames, e.missed, e.mean_px, e.eyes_px, e.score_mean
        );
        assert!(e.frames >= 1 && e.missed == 0, "seed {seed}: {e:?}");
        assert!(e.eyes_px <= 4.0, "seed {seed}: eyes {:.2} px", e.eyes_px);
        mean += e.mean_px * e.frames as f64;
        eyes += e.eyes_px * e.frames as f64;
        score += e.score_mean * e.frames as f64;
        frames += e.frames;
    }
    let n = frames as f64;
    let (mean, eyes, score) = (mean / n, eyes / n, score / n);
    eprintln!("all: {frames} frontal frames, mean {mean:.2} px, eyes {eyes:.2} px, score {score:.3}");
    assert!(eyes <= 4.0, "eyes {eyes:.2} px");
    assert!(mean <= 4.0, "mean {mean:.2} px");
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    let astronaut = Path::new(env!("CARGO_MANIFEST_DIR")).join("../face/tests/data/astronaut.png");
    let reals = [data.join("iphone-truedepth-frame/image_0.jpg"), astronaut];
    let mut real_scores = Vec::new();
    for r in reals.iter().filter(|p| p.is_file()) {
        let img = hifihead_core::io::read_rgb8(r).unwrap();
        let f = realism::detect(&det, &sp, &img).unwrap();
        eprintln!("real {}: score {:.3}", r.display(), f.score);
        real_scores.push(f.score as f64);
    }
    match real_scores.iter().copied().reduce(f64::min) {
        Some(lo) => assert!(score >= 0.9 * lo, "synthetic score {score:.3} vs real {lo:.3}"),
        None => eprintln!("skipping the score comparison: no real frames (../shared/data, face/tests/data)"),
    }
}
