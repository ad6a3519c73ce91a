//! `hifihead demo`: what the built stages do today, end to end on a synthetic capture.
//!
//! 1. **synth** — a 250-frame 640×480 RGB-D selfie of a subject from the default
//!    model's source generator (DESIGN §8), with ground truth, into `OUT/capture/`
//!    (contact sheet `OUT/capture/preview.png`).
//! 2. **landmarks** — the tracker (CNN detection on the first frame and when the fit
//!    degrades, 68-point ERT landmarks seeded from the previous frame) over every
//!    frame, head pose by EPnP against the model's own 3-D landmarks; compared with the projected
//!    ground-truth landmarks and poses.
//! 3. **build** — the main job on that capture (`crate::build::build_into`, what
//!    `hifihead build OUT/capture -o OUT` does): selection, fit, refinement, the
//!    avatar (`OUT/avatar.glb`, `OUT/avatar.obj` + `albedo.png`, `preview.png`,
//!    `landmarks3d.json`, `params.json`, `debug/`).
//! 4. **baseline** — the model's mean head with the mean albedo in `OUT/baseline/`:
//!    what the fit must beat.
//! 5. **eval** — the evaluation of `hifihead eval OUT --gt OUT/capture`
//!    (`hifihead_eval::evaluate`) of the fitted head and of the baseline: NoW-style
//!    geometry error, albedo PSNR over the face, heat-maps.
//!
//! OUT follows the output rule of [`crate::output`] (existing OUT needs `force`) and
//! is written under a temporary name, renamed when complete. Everything goes to
//! `OUT/report.json`. The parts not built yet (of the reflectance stage) are listed under
//! `"not_implemented"`.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use hifihead_assets::{AssetStore, DlibModel};
use hifihead_core::{io, Image};
use hifihead_face::detect::FaceDetector;
use hifihead_face::shape::ShapePredictor;
use hifihead_face::track::{DetectorWithUpsample, Tracker, TrackerOptions};
use hifihead_morph::MorphableModel;
use serde::Serialize;
use serde_json::json;

use crate::output::OutputDir;
use crate::Result;

/// What the demo needs.
#[derive(Clone, Debug)]
pub struct DemoInputs<'a> {
    pub store: &'a AssetStore,
    pub model_path: &'a Path,
    /// The output folder; written under a temporary name and renamed when complete.
    pub out: &'a Path,
    /// Replace an existing OUT ([`crate::output::check_output`]).
    pub force: bool,
    pub seed: u64,
    pub frames: usize,
}

impl<'a> DemoInputs<'a> {
    pub fn new(store: &'a AssetStore, model_path: &'a Path, out: &'a Path) -> Self {
        DemoInputs { store, model_path, out, force: false, seed: 7, frames: 250 }
    }
}

/// Face-analysis accuracy over the synthetic frames.
#[derive(Clone, Debug, Serialize)]
pub struct LandmarkSummary {
    pub frames: usize,
    pub frames_with_face: usize,
    pub detector_runs: usize,
    /// Mean over frames of the mean 68-point distance to the ground truth (pixels).
    pub mean_error_px: f64,
    /// The same for the inner points 17–67 (brows, eyes, nose, mouth).
    pub inner_mean_error_px: f64,
    /// Mean absolute yaw / pitch error of the PnP pose against the ground truth (degrees).
    pub yaw_error_deg: f64,
    pub pitch_error_deg: f64,
    pub seconds_per_frame: f64,
}

/// The demo's outcome: the JSON of `report.json` and a summary for people.
#[derive(Clone, Debug)]
pub struct DemoReport {
    pub json: serde_json::Value,
    pub text: String,
}

/// Runs the demo into `inputs.out` ([`crate::output`]: refused when OUT holds
/// something and `inputs.force` is not set; written under a temporary name).
pub fn run_demo(inputs: &DemoInputs) -> Result<DemoReport> {
    let t_all = Instant::now();
    let out = OutputDir::begin(inputs.out, inputs.force)?;
    let mut report = run_into(inputs, out.path(), t_all)?;
    report.text = report.text.replace(&out.path().display().to_string(), &inputs.out.display().to_string());
    out.commit()?;
    Ok(report)
}

fn run_into(inputs: &DemoInputs, dir: &Path, t_all: Instant) -> Result<DemoReport> {
    let mut timings = serde_json::Map::new();
    let mut tick = |name: &str, t: Instant| {
        timings.insert(name.to_string(), json!((t.elapsed().as_secs_f64() * 1000.0).round() / 1000.0));
    };

    // 1. synth
    let t = Instant::now();
    tracing::info!("demo: loading the model {}", inputs.model_path.display());
    let model = Arc::new(MorphableModel::load(inputs.model_path)?);
    let anny = inputs.store.anny_data_path();
    let subject = hifihead_synth::Subject::default_random(model.clone(), Some(&anny), inputs.seed)?;
    let capture_dir = dir.join("capture");
    tracing::info!("demo: synthesising {} frames into {}", inputs.frames, capture_dir.display());
    let opts =
        hifihead_synth::SynthOptions { seed: inputs.seed, frames: inputs.frames, preview: true, ..Default::default() };
    let synth = hifihead_synth::synthesize(&subject, &opts, &capture_dir)?;
    tick("synth", t);

    // 2. landmarks over every frame, against the ground truth
    let t = Instant::now();
    let truth = hifihead_capture::gt::read_ground_truth(&capture_dir)?;
    let landmarks = track_capture(inputs.store, &model, &capture_dir, &truth.frames)?;
    tick("landmarks", t);

    // 3. the main job on the capture: `hifihead build OUT/capture -o OUT`.
    let t = Instant::now();
    let build_inputs = crate::build::BuildInputs::new(inputs.store, inputs.model_path, &capture_dir, dir);
    let built = crate::build::build_into(&build_inputs, dir, Instant::now(), &mut |p| {
        if let crate::build::Progress::Stage { message, .. } = p {
            tracing::info!("demo: build: {message}")
        }
    })?;
    tick("build", t);

    // 4. the baseline: the model's mean head, written to OUT/baseline/.
    let t = Instant::now();
    let baseline_dir = dir.join("baseline");
    std::fs::create_dir_all(&baseline_dir).map_err(|e| crate::PipelineError::io("baseline", &baseline_dir, e))?;
    let mean: Vec<[f32; 3]> = model.mean.to_vec();
    let albedo = model.albedo.as_ref().map(|a| a.linear_image(&[]));
    crate::avatar::write_avatar(
        &baseline_dir,
        vec![crate::avatar::head_node(&model.to_trimesh(&mean), albedo.as_ref(), None)],
    )?;
    tick("baseline", t);

    // 5. eval of both, the evaluation of `hifihead eval OUT --gt OUT/capture`
    // (heat-maps: OUT/eval_heatmap.png, OUT/baseline/eval_heatmap.png).
    let t = Instant::now();
    let evaluation = hifihead_eval::evaluate(&hifihead_eval::EvalRequest::new(dir, &capture_dir))?;
    let mut eval_json = evaluation.json.clone();
    eval_json["heatmap"] = json!("eval_heatmap.png");
    let base_eval = hifihead_eval::evaluate(&hifihead_eval::EvalRequest::new(&baseline_dir, &capture_dir))?;
    let mut base_json = base_eval.json.clone();
    base_json["heatmap"] = json!("baseline/eval_heatmap.png");
    tick("eval", t);
    timings.insert("total".into(), json!((t_all.elapsed().as_secs_f64() * 1000.0).round() / 1000.0));

    let not_implemented = crate::build::NOT_IMPLEMENTED;
    let mut warnings = built.json["warnings"].as_array().cloned().unwrap_or_default();
    warnings.push(json!("the capture is synthetic (DESIGN §8): its shading is the fitter's own image model, so these errors flatter the fit (issue 15)"));
    let report = json!({
        "demo": "hifihead build on a synthetic capture, evaluated against its ground truth",
        "timings_s": timings,
        "synth": {
            "capture": "capture",
            "frames": synth.frames,
            "subject": synth.subject,
            "blink_frames": synth.blink_frames,
            "mouth_open_frames": synth.mouth_open_frames,
            "blur_frames": synth.blur_frames,
            "notes": synth.notes,
        },
        "landmarks": landmarks,
        "build": built.json,
        "eval": eval_json,
        "baseline": {
            "what": "the default model's mean head with the mean albedo (what the fit must beat)",
            "avatar": ["baseline/avatar.glb", "baseline/avatar.obj", "baseline/albedo.png"],
            "preview": "baseline/preview.png",
            "eval": base_json,
        },
        "not_implemented": not_implemented,
        "warnings": warnings,
    });
    crate::avatar::write_json(&dir.join("report.json"), &report, "report")?;

    let r = &evaluation.geometry.report;
    let rb = &base_eval.geometry.report;
    let albedo_text = match (evaluation.albedo_psnr_db, &evaluation.surface_albedo) {
        (Some(p), Some(s)) => format!("albedo PSNR {p:.2} dB ({:.2} dB on the surface)", s.psnr_db),
        (Some(p), None) => format!("albedo PSNR {p:.2} dB"),
        (None, Some(s)) => format!("albedo PSNR {:.2} dB on the surface", s.psnr_db),
        (None, None) => "albedo not compared".to_string(),
    };
    let fit = &built.fit;
    let text = format!(
        "demo written to {dir}\n\
         synth:     {} frames of a synthetic subject ({} blink, {} mouth-open, {} blurred) -> capture/ (contact sheet capture/preview.png)\n\
         landmarks: face in {}/{} frames, {} detector runs, mean error {:.2} px (inner points {:.2} px), pose error yaw {:.1}° pitch {:.1}°, {:.1} ms/frame\n\
         build:     {} views ({}), {} iterations, refined, 2048² maps, rigged (52 blendshapes, eyes, teeth; hair from the photo) -> avatar.glb, avatar.obj, albedo.png, normal.png, preview.png, report.html, debug/\n\
         eval:      fitted head vs ground truth: mean {:.2} mm, median {:.2} mm, {} (eval_heatmap.png)\n\
         baseline:  the model's mean head: mean {:.2} mm (baseline/)\n\
         not implemented yet: {}\n\
         total {:.1} s; details in report.json",
        synth.frames,
        synth.blink_frames,
        synth.mouth_open_frames,
        synth.blur_frames,
        landmarks.frames_with_face,
        landmarks.frames,
        landmarks.detector_runs,
        landmarks.mean_error_px,
        landmarks.inner_mean_error_px,
        landmarks.yaw_error_deg,
        landmarks.pitch_error_deg,
        landmarks.seconds_per_frame * 1000.0,
        fit.views.len(),
        fit.views.iter().map(|v| v.group.name()).collect::<Vec<_>>().join(", "),
        fit.curve.len().saturating_sub(1),
        r.mean_mm,
        r.median_mm,
        albedo_text,
        rb.mean_mm,
        not_implemented.join(", "),
        t_all.elapsed().as_secs_f64(),
        dir = dir.display(),
    );
    Ok(DemoReport { json: report, text })
}

/// Tracks the face through every frame of a synthetic capture and compares with `truth`.
pub fn track_capture(
    store: &AssetStore,
    model: &MorphableModel,
    capture_dir: &Path,
    truth: &[hifihead_capture::gt::FrameTruth],
) -> Result<LandmarkSummary> {
    let detector = FaceDetector::open(store.dlib_model(DlibModel::FaceDetector)?)?;
    let predictor = ShapePredictor::open(store.dlib_model(DlibModel::Landmarks68)?)?;
    let capture = hifihead_capture::open_capture(capture_dir, &Default::default())?;
    let camera = capture.intrinsics;
    // Head pose by PnP against the model's own 68 landmarks (jaw contour slid to the
    // pose's silhouette), as frame selection's first estimate (no depth refinement).
    let pnp = hifihead_capture::select::ModelPnp::new(model)?;
    let mut tracker =
        Tracker::new(DetectorWithUpsample { detector, upsample: 0 }, predictor, TrackerOptions::default());
    let t = Instant::now();
    let (mut with_face, mut n_err, mut sum_err, mut sum_inner, mut n_pose, mut yaw_err, mut pitch_err) =
        (0usize, 0usize, 0.0, 0.0, 0usize, 0.0, 0.0);
    for i in 0..capture.frames.len() {
        let colour = capture.load_color(i)?;
        let rgb8: Image<u8> = io::rgb8_from_linear(&colour);
        let Some(face) = tracker.track(&rgb8)? else { continue };
        with_face += 1;
        let lm: Vec<[f64; 2]> = face.landmarks.iter().map(|p| [p[0] as f64, p[1] as f64]).collect();
        let Some(ft) = truth.iter().find(|f| f.frame == i) else { continue };
        if let Some(gt) = &ft.landmarks {
            if gt.len() == 68 && lm.len() == 68 {
                let d = |k: usize| ((lm[k][0] - gt[k][0]).powi(2) + (lm[k][1] - gt[k][1]).powi(2)).sqrt();
                sum_err += (0..68).map(d).sum::<f64>() / 68.0;
                sum_inner += (17..68).map(d).sum::<f64>() / 51.0;
                n_err += 1;
            }
        }
        if let Ok(pose) = pnp.estimate(&lm, &camera) {
            yaw_err += (pose.yaw_deg - ft.yaw_deg).abs();
            pitch_err += (pose.pitch_deg - ft.pitch_deg).abs();
            n_pose += 1;
        }
    }
    let frames = capture.frames.len();
    let mean = |s: f64, n: usize| if n > 0 { s / n as f64 } else { f64::NAN };
    Ok(LandmarkSummary {
        frames,
        frames_with_face: with_face,
        detector_runs: tracker.detections(),
        mean_error_px: mean(sum_err, n_err),
        inner_mean_error_px: mean(sum_inner, n_err),
        yaw_error_deg: mean(yaw_err, n_pose),
        pitch_error_deg: mean(pitch_err, n_pose),
        seconds_per_frame: t.elapsed().as_secs_f64() / frames.max(1) as f64,
    })
}

/// Where the demo puts the capture inside OUT.
pub fn capture_dir(out: &Path) -> PathBuf {
    out.join("capture")
}
