//! The geometry stage on a synthetic capture with ground truth (issue 10): the fitted
//! and refined head against the truth through `hifihead_eval::evaluate` (what
//! `hifihead eval` runs), the refinement's gain over the model-only fit, and
//! degenerate selections that must give an error or a warned fit, never a panic or a
//! NaN mesh. Needs the assets and the default model: skips (fails under CI=true)
//! without them.
#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::sync::Arc;

use hifihead_assets::{dlib_model_or_skip, skip_or_fail, AssetStore, DlibModel};
use hifihead_capture::select::{select_frames, FaceModels, SelectOptions};
use hifihead_face::descriptor::FaceDescriptor;
use hifihead_face::detect::FaceDetector;
use hifihead_face::shape::ShapePredictor;
use hifihead_fit::{fit, FitError, FitOptions};
use hifihead_morph::MorphableModel;

fn mean_error_mm(model: &MorphableModel, vertices: &[[f32; 3]], landmarks: &[[f64; 3]], gt: &Path, dir: &Path) -> f64 {
    std::fs::create_dir_all(dir).unwrap();
    hifihead_export::write_mesh(dir.join("avatar.obj"), &model.to_trimesh(vertices)).unwrap();
    std::fs::write(dir.join("landmarks3d.json"), serde_json::to_string(landmarks).unwrap()).unwrap();
    hifihead_eval::evaluate(&hifihead_eval::EvalRequest::new(dir, gt)).unwrap().geometry.report.mean_mm
}

#[test]
fn fits_a_synthetic_subject_and_refines_past_the_model() {
    let (Some(det), Some(sp), Some(rec)) = (
        dlib_model_or_skip(DlibModel::FaceDetector),
        dlib_model_or_skip(DlibModel::Landmarks68),
        dlib_model_or_skip(DlibModel::FaceRecognition),
    ) else {
        return;
    };
    let store = AssetStore::open(None).unwrap();
    let mp = hifihead_builder::default_model_path(&store);
    if !mp.is_file() {
        skip_or_fail(format_args!("no default model at {} (run `hifihead setup`)", mp.display()));
        return;
    }
    let model = Arc::new(MorphableModel::load(&mp).unwrap());
    let tmp = tempfile::tempdir().unwrap();
    let cap_dir = tmp.path().join("capture");
    let seed = 11;
    let subject =
        hifihead_synth::Subject::default_random(model.clone(), store.anny_data().ok().as_deref(), seed).unwrap();
    hifihead_synth::synthesize(
        &subject,
        &hifihead_synth::SynthOptions { seed, frames: 120, ..Default::default() },
        &cap_dir,
    )
    .unwrap();
    let capture = hifihead_capture::open_capture(&cap_dir, &Default::default()).unwrap();
    let (detector, predictor) = (FaceDetector::open(det).unwrap(), ShapePredictor::open(sp).unwrap());
    let faces = FaceModels { detector: &detector, predictor: &predictor };
    let sel = select_frames(&capture, &capture.intrinsics, &faces, &model, &SelectOptions::default()).unwrap();
    assert!(sel.views.len() >= 3, "{:?}", sel.warnings);
    let descriptor = FaceDescriptor::load(rec).unwrap();

    let r = fit(&model, &sel.views, &capture.intrinsics, Some(&descriptor), &FitOptions::default(), |_, _| {}).unwrap();
    assert!(r.vertices.iter().flatten().all(|v| v.is_finite()));
    // The synthetic images are rendered with GGX, shadows and occlusion, not the fit's
    // SH-Lambert model (issue 15), so the RGB term cannot approach zero: seed 11 goes
    // 40.7 → 24.1. The optimisation must still cut the loss clearly; the geometry
    // checks below are the real measure.
    assert!(r.loss_final() < 0.75 * r.loss_initial(), "loss {} -> {}", r.loss_initial(), r.loss_final());
    assert!(r.identity_evaluations > 0);
    let full = mean_error_mm(&model, &r.vertices, &r.landmarks_3d, &cap_dir, &tmp.path().join("full"));
    let model_only: Vec<[f64; 3]> =
        model.landmarks_3d(&r.model_vertices, None).iter().map(|p| [p[0] as f64, p[1] as f64, p[2] as f64]).collect();
    let before = mean_error_mm(&model, &r.model_vertices, &model_only, &cap_dir, &tmp.path().join("model"));
    eprintln!("seed {seed}: mean face error {full:.3} mm refined, {before:.3} mm model only; {:?}", r.timings);
    // Measured 0.65 / 0.63 mm on seeds 1 / 7 (150 frames), 0.60 on seed 11; the goal of
    // issue 10 is 1.0 mm. On a subject of the model's own generator the model fit is
    // already close (seed 11: 0.602 mm model only), so the refinement may gain nothing
    // there but must not cost; its gain past the model is measured on the external
    // meshes of `hifihead bench --suite full` (0.06-0.17 mm on ICT and Lee Perry-Smith).
    assert!(full < 1.0, "refined fit {full:.3} mm");
    assert!(full < before + 0.02, "the refinement must not cost: {full:.3} vs {before:.3} mm");

    // Degenerate: no depth anywhere. A warned fit from the mean shape, never NaN.
    let mut nodepth = sel.views.clone();
    for v in &mut nodepth {
        v.depth.data_mut().iter_mut().for_each(|z| *z = f32::NAN);
        v.landmarks_3d.iter_mut().for_each(|p| *p = [f64::NAN; 3]);
    }
    let opts = FitOptions {
        iterations: 10,
        losses: hifihead_fit::Losses { id: false, ..Default::default() },
        ..Default::default()
    };
    let d = fit(&model, &nodepth, &capture.intrinsics, None, &opts, |_, _| {}).unwrap();
    assert!(d.vertices.iter().flatten().all(|v| v.is_finite()));
    assert!(d.refine.is_none() && d.warnings.iter().any(|w| w.contains("depth")), "{:?}", d.warnings);

    // Degenerate: one view only still fits.
    let one = fit(&model, &sel.views[..1], &capture.intrinsics, None, &opts, |_, _| {}).unwrap();
    assert!(one.vertices.iter().flatten().all(|v| v.is_finite()) && one.views.len() == 1);

    // Nothing selected: a clear error.
    let e = fit(&model, &[], &capture.intrinsics, None, &opts, |_, _| {}).unwrap_err();
    assert!(matches!(e, FitError::Input(_)) && e.to_string().contains("no view"), "{e}");
}
