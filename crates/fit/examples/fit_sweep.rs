//! Sweeps the refinement's options on synthetic captures with ground truth (issue 10):
//! selection once per capture, then the fit for each setting, evaluated with
//! `hifihead_eval::evaluate` exactly as `hifihead eval` does.
//!
//! `cargo run --release -p hifihead-fit --example fit_sweep -- CAPTURE...`
//! (env `SWEEP=smooth:0.5,1,2,4` or `SWEEP=maxres:3,6,10` or `SWEEP=rounds:1,3,5`).

use std::path::PathBuf;

use hifihead_assets::{AssetStore, DlibModel};
use hifihead_capture::select::{select_frames, FaceModels, SelectOptions};
use hifihead_face::detect::FaceDetector;
use hifihead_face::shape::ShapePredictor;
use hifihead_fit::{fit, FitOptions, Losses, Refine};
use hifihead_morph::MorphableModel;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let captures: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    let sweep = std::env::var("SWEEP").unwrap_or_else(|_| "smooth:1,4".into());
    let (what, values) = sweep.split_once(':').ok_or("SWEEP=name:v1,v2")?;
    let values: Vec<f64> = values.split(',').map(|v| v.parse()).collect::<Result<_, _>>()?;
    let store = AssetStore::open(None)?;
    let model = MorphableModel::load(&hifihead_builder::default_model_path(&store))?;
    let detector = FaceDetector::open(store.dlib_model(DlibModel::FaceDetector)?)?;
    let predictor = ShapePredictor::open(store.dlib_model(DlibModel::Landmarks68)?)?;
    let faces = FaceModels { detector: &detector, predictor: &predictor };
    let descriptor =
        Some(hifihead_face::descriptor::FaceDescriptor::load(store.dlib_model(DlibModel::FaceRecognition)?)?);
    let tmp = tempfile::tempdir()?;
    println!("| capture | {} |", values.iter().map(|v| format!("{what} {v}")).collect::<Vec<_>>().join(" | "));
    for cap in &captures {
        let capture = hifihead_capture::open_capture(cap, &Default::default())?;
        let sel = select_frames(&capture, &capture.intrinsics, &faces, &model, &SelectOptions::default())?;
        let mut row = Vec::new();
        for &v in &values {
            // `plain:1` fits the non-augmented basis (refine none, to compare the bases).
            let plain_model;
            let model = if what == "plain" && v > 0.0 {
                let mut m = model.clone();
                m.shape = m.shape_plain.clone().ok_or("the model has no plain basis")?;
                plain_model = m;
                &plain_model
            } else {
                &model
            };
            let mut o = FitOptions { losses: Losses { id: false, ..Default::default() }, ..Default::default() };
            match what {
                "smooth" => o.refine_smoothness = v,
                "maxres" => o.refine_max_residual_mm = v,
                "rounds" => o.refine_rounds = v as usize,
                "shape" => o.weights.shape = v,
                "dep" => o.weights.dep = v,
                "lan" => o.weights.lan = v,
                "none" => o.refine = Refine::None,
                "front" => o.refine_whole_front = v > 0.0,
                "coarse" => o.coarse_iterations = v as usize,
                "eyes" => o.refine_eye_data = v > 0.0,
                "initicp" => o.initial_depth_icp = v > 0.0,
                "noinit" => {
                    o.initial_fit = false;
                    o.initial_depth_icp = v > 0.0;
                }
                "idevery" => {
                    o.id_every = v as usize;
                    o.losses.id = true;
                }
                "noise" => o.initial_landmark_noise_mm = v,
                "plain" => o.refine = Refine::None,
                other => return Err(format!("unknown sweep {other}").into()),
            }
            let t = std::time::Instant::now();
            let r = fit(
                model,
                &sel.views,
                &capture.intrinsics,
                descriptor.as_ref().filter(|_| o.losses.id),
                &o,
                |_, _| {},
            )?;
            let secs = t.elapsed().as_secs_f64();
            let out = tmp.path().join(format!("r{v}"));
            std::fs::create_dir_all(&out)?;
            hifihead_export::write_mesh(out.join("avatar.obj"), &model.to_trimesh(&r.vertices))?;
            std::fs::write(out.join("landmarks3d.json"), serde_json::to_string(&r.landmarks_3d)?)?;
            let e = hifihead_eval::evaluate(&hifihead_eval::EvalRequest::new(&out, cap))?;
            row.push(format!("{:.3} ({:.1} s)", e.geometry.report.mean_mm, secs));
        }
        println!("| {} | {} |", cap.display(), row.join(" | "));
    }
    Ok(())
}
