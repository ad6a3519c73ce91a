//! Shared by the selection tests, the selection bench and the `select_eval` example:
//! the assets (or a skip), synthetic captures, and the one ground-truth reader.
#![allow(dead_code, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::sync::Arc;

use hifihead_capture::select::FaceModels;
use hifihead_face::detect::FaceDetector;
use hifihead_face::shape::ShapePredictor;
use hifihead_morph::MorphableModel;

/// What selection needs from the asset cache.
pub struct Assets {
    pub model: Arc<MorphableModel>,
    pub detector: FaceDetector,
    pub predictor: ShapePredictor,
    pub anny: Option<PathBuf>,
}

impl Assets {
    pub fn faces(&self) -> FaceModels<'_> {
        FaceModels { detector: &self.detector, predictor: &self.predictor }
    }
}

/// The assets, or `None` after `skip_or_fail` (fails under CI=true).
pub fn assets() -> Option<Assets> {
    use hifihead_assets::DlibModel;
    let det = hifihead_assets::dlib_model_or_skip(DlibModel::FaceDetector)?;
    let sp = hifihead_assets::dlib_model_or_skip(DlibModel::Landmarks68)?;
    let store = match hifihead_assets::AssetStore::open(None) {
        Ok(s) => s,
        Err(e) => {
            hifihead_assets::skip_or_fail(format_args!("asset store unavailable: {e}"));
            return None;
        }
    };
    let mp = hifihead_builder::default_model_path(&store);
    if !mp.is_file() {
        hifihead_assets::skip_or_fail(format_args!("no default model at {} (run `hifihead setup`)", mp.display()));
        return None;
    }
    let model = Arc::new(MorphableModel::load(&mp).unwrap());
    let anny = store.anny_data().ok();
    Some(Assets {
        model,
        detector: FaceDetector::open(det).unwrap(),
        predictor: ShapePredictor::open(sp).unwrap(),
        anny,
    })
}

/// Synthesises a capture of the default model's source generator into `dir`.
pub fn synth(a: &Assets, seed: u64, frames: usize, dir: &Path) {
    synth_with(a, seed, frames, hifihead_synth::SynthOptions::default().supersample, dir);
}

/// [`synth`] with `supersample` colour samples per pixel side (1: fastest).
pub fn synth_with(a: &Assets, seed: u64, frames: usize, supersample: usize, dir: &Path) {
    let subject = hifihead_synth::Subject::default_random(a.model.clone(), a.anny.as_deref(), seed).unwrap();
    let opts = hifihead_synth::SynthOptions { seed, frames, supersample, ..Default::default() };
    hifihead_synth::synthesize(&subject, &opts, dir).unwrap();
}

/// Per-frame ground truth of a synthetic capture.
pub fn ground_truth(dir: &Path) -> Vec<hifihead_capture::gt::FrameTruth> {
    hifihead_capture::gt::read_ground_truth(dir).unwrap().frames
}

/// Rewrites `capture.json` of `dir` to hold only the frames `keep` says (the files stay).
pub fn keep_frames(dir: &Path, keep: impl Fn(usize) -> bool) {
    let p = dir.join("capture.json");
    let mut m: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
    let frames: Vec<serde_json::Value> =
        m["frames"].as_array().unwrap().iter().enumerate().filter(|(i, _)| keep(*i)).map(|(_, f)| f.clone()).collect();
    m["frames"] = serde_json::Value::Array(frames);
    std::fs::write(&p, serde_json::to_vec_pretty(&m).unwrap()).unwrap();
}
