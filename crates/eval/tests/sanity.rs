//! The protocol's sanity checks: ground truth against itself ≈ 0; the model's mean
//! face against a random face of the model clearly > 0 and no worse than the raw
//! vertex displacement between them; the same through the `gt/` files of the capture
//! format and the one evaluation routine ([`hifihead_eval::evaluate`]).
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use hifihead_eval::{evaluate, evaluate_geometry, EvalOptions, EvalRequest, GroundTruth, Prediction};
use hifihead_morph::{MorphableModel, SampleOptions};

/// The path of the current default model in the default asset store. The one place
/// this test names the crate that owns the default model.
fn current_default_model_path(store: &hifihead_assets::AssetStore) -> PathBuf {
    hifihead_builder::default_model_path(store)
}

/// A face of `model` at `sigma` standard deviations with the model's face region and
/// its 68 landmarks (head frame).
fn subject(model: &MorphableModel, seed: u64, sigma: f32) -> GroundTruth {
    let opts = SampleOptions { seed, mean: false, sigma, expressions: vec![] };
    let (mesh, _) = model.sample(&opts).unwrap();
    let face_w = model.regions.get(hifihead_morph::model::region::FACE).map(|m| m.weights.clone()).unwrap();
    let face: Vec<u32> = (0..mesh.positions.len() as u32).filter(|&i| face_w[i as usize] > 0.5).collect();
    let landmarks = (model.landmarks.points.len() >= 68).then(|| {
        model
            .landmark_points(&mesh.positions, None)
            .iter()
            .map(|p| {
                let q = p.eval(&mesh.positions);
                [q[0] as f64, q[1] as f64, q[2] as f64]
            })
            .collect()
    });
    GroundTruth { mesh, face, landmarks, albedo: None }
}

fn mean_face(m: &MorphableModel) -> Prediction {
    let mean = m.mean.to_vec();
    Prediction { mesh: m.to_trimesh(&mean), landmarks: None, albedo: None }
}

/// Mean distance (mm) between the subject's face vertices and the same vertices of the mean.
fn raw_displacement_mm(gt: &GroundTruth, pred: &Prediction) -> f64 {
    let d: f64 = gt
        .face
        .iter()
        .map(|&v| {
            let (a, b) = (gt.mesh.positions[v as usize], pred.mesh.positions[v as usize]);
            (0..3).map(|k| ((a[k] - b[k]) as f64).powi(2)).sum::<f64>().sqrt()
        })
        .sum();
    1000.0 * d / gt.face.len() as f64
}

fn check(model: &MorphableModel, seeds: &[u64], sigma: f32, label: &str) {
    for &seed in seeds {
        let gt = subject(model, seed, sigma);
        assert!(gt.face.len() >= 3, "{label}: the model has no face region");
        let own = Prediction { mesh: gt.mesh.clone(), landmarks: None, albedo: None };
        let r = evaluate_geometry(&gt, &own, &EvalOptions::default()).unwrap();
        assert!(r.report.mean_mm < 0.05, "{label}: GT vs itself {:?}", r.report);
        let mean = mean_face(model);
        let raw = raw_displacement_mm(&gt, &mean);
        let r = evaluate_geometry(&gt, &mean, &EvalOptions::default()).unwrap();
        eprintln!(
            "{label} seed {seed}: mean face vs subject: mean {:.3} median {:.3} std {:.3} mm (raw vertex displacement {raw:.3} mm); nose {:.3} mouth {:.3} forehead {:.3} cheek {:.3}",
            r.report.mean_mm, r.report.median_mm, r.report.std_mm,
            r.report.regions.nose, r.report.regions.mouth, r.report.regions.forehead, r.report.regions.cheek
        );
        assert!(raw > 1.0, "{label}: the sampled face is too close to the mean to test anything ({raw} mm)");
        // Alignment and closest-point distance remove part of the difference (the
        // default model's basis holds the augmentation's rigid ±1° / ±1 % moves,
        // which ICP takes out: ~0.17–0.3 of the raw displacement at 1σ), not all.
        assert!(r.report.mean_mm > 0.5, "{label}: mean face vs subject {:?}, raw {raw} mm", r.report);
        assert!(r.report.mean_mm > 0.1 * raw, "{label}: mean face vs subject {:?}, raw {raw} mm", r.report);
        assert!(r.report.mean_mm <= 1.05 * raw, "{label}: mean face vs subject {:?}, raw {raw} mm", r.report);
    }
}

#[test]
fn toy_model_sanity() {
    check(&MorphableModel::toy(), &[1, 2], 3.0, "toy");
}

#[test]
fn through_the_files() {
    // gt/ written in the capture format → the one evaluation routine: the ground truth
    // against its own mesh is ~0, against the mean face clearly not; the albedo of the
    // same UV layout is compared (PSNR) and the heat-map written.
    let model = MorphableModel::toy();
    let tmp = tempfile::tempdir().unwrap();
    let cap = tmp.path().join("cap");
    // Without landmarks (the toy's are not anatomical) the regions are the
    // millimetre boxes around the nose tip, which the toy head fills.
    let gt = GroundTruth { landmarks: None, ..subject(&model, 3, 3.0) };
    let albedo = model.albedo.as_ref().unwrap().linear_image(&[]);
    let w = hifihead_capture::gt::GroundTruthWriter::create(&cap).unwrap();
    w.write_mesh(&gt.mesh).unwrap();
    w.write_face_mask(&gt.face).unwrap();
    w.write_landmarks3d(gt.landmarks.as_deref()).unwrap();
    w.write_albedo(&albedo).unwrap();

    let e = evaluate(&EvalRequest::new(cap.join("gt/mesh.obj"), &cap)).unwrap();
    assert!(e.geometry.report.mean_mm < 0.05, "{:?}", e.geometry.report);
    assert!(e.json["geometry"]["mean_mm"].as_f64().unwrap() < 0.05);
    assert_eq!(e.json["geometry"]["points"], gt.face.len());
    // The albedo beside gt/mesh.obj is gt/albedo.png itself.
    assert!(e.albedo_psnr_db.is_some_and(|p| p > 100.0), "{:?}", e.albedo_psnr_db);

    let out = tmp.path().join("result");
    std::fs::create_dir(&out).unwrap();
    let mean = mean_face(&model);
    hifihead_export::write_mesh(out.join("avatar.obj"), &mean.mesh).unwrap();
    hifihead_core::io::write_srgb(out.join("albedo.png"), &albedo).unwrap();
    let e = evaluate(&EvalRequest::new(&out, &cap)).unwrap();
    let doc = &e.json;
    let r = &e.geometry.report;
    for (name, want) in [
        ("nose", r.regions.nose),
        ("mouth", r.regions.mouth),
        ("forehead", r.regions.forehead),
        ("cheek", r.regions.cheek),
    ] {
        let got = doc["geometry"]["regions"][name].as_f64();
        assert!(got.is_some_and(|v| v > 0.0 && v == want), "{name}: {got:?} vs {want}: {doc}");
    }
    assert!(doc["geometry"]["mean_mm"].as_f64().unwrap() > 0.2, "{doc}");
    // The mean albedo against itself in one layout: identical 8-bit files.
    let psnr = doc["albedo"]["psnr_db"].as_f64().unwrap();
    assert!(psnr > 100.0, "{psnr}");
    assert_eq!(e.heatmap, out.join("eval_heatmap.png"));
    assert!(e.heatmap.is_file());
    assert!(e.text.contains("PSNR"), "{}", e.text);
}

#[test]
fn errors_say_which_input() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("missing");
    let e = evaluate(&EvalRequest::new(&missing, &missing)).unwrap_err();
    assert!(matches!(e, hifihead_eval::EvalError::GroundTruth(_)) && e.is_bad_input(), "{e}");
    assert!(e.to_string().contains("missing"), "{e}");
    assert!(std::error::Error::source(&e).is_some(), "the capture error is kept");
}

/// The current default model when one is installed (`hifihead setup`); under
/// `CI=true` its absence fails the test.
#[test]
fn default_model_sanity() {
    let path = match hifihead_assets::AssetStore::open(None) {
        Ok(store) => current_default_model_path(&store),
        Err(e) => return hifihead_assets::skip_or_fail(format_args!("no asset home: {e}")),
    };
    if !path.is_file() {
        return hifihead_assets::skip_or_fail(format_args!(
            "no default model at {} (run `hifihead setup`)",
            path.display()
        ));
    }
    let model = MorphableModel::load(&path).unwrap();
    check(&model, &[11, 12, 13], 1.5, "default");
}
