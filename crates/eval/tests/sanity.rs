//! The protocol's sanity checks: ground truth against itself ≈ 0; the model's mean
//! face against a random subject clearly > 0.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::sync::Arc;

use hifihead_eval::{evaluate_geometry, EvalOptions, GroundTruth, Prediction};
use hifihead_morph::MorphableModel;
use hifihead_synth::{synthesize, Subject, SynthOptions};

fn gt_of(s: &Subject) -> GroundTruth {
    let lm = s.model.as_ref().filter(|m| m.landmarks.points.len() >= 68).map(|m| {
        m.landmark_points(&s.mesh.positions, None)
            .iter()
            .map(|p| {
                let q = p.eval(&s.mesh.positions);
                [q[0] as f64, q[1] as f64, q[2] as f64]
            })
            .collect()
    });
    GroundTruth { mesh: s.mesh.clone(), face: s.face.clone(), landmarks: lm, albedo: None }
}

fn mean_face(m: &MorphableModel) -> Prediction {
    let mean = m.mean.to_vec();
    Prediction { mesh: m.to_trimesh(&mean), landmarks: None, albedo: None }
}

fn check(model: Arc<MorphableModel>, seeds: &[u64], label: &str) -> Vec<f64> {
    let mut out = vec![];
    for &seed in seeds {
        let s = Subject::random_from_model(model.clone(), seed).unwrap();
        let gt = gt_of(&s);
        let own = Prediction { mesh: s.mesh.clone(), landmarks: None, albedo: None };
        let r = evaluate_geometry(&gt, &own, &EvalOptions::default()).unwrap();
        assert!(r.report.mean_mm < 0.05, "{label}: GT vs itself {:?}", r.report);
        let r = evaluate_geometry(&gt, &mean_face(&model), &EvalOptions::default()).unwrap();
        eprintln!(
            "{label} seed {seed}: mean face vs subject: mean {:.3} median {:.3} std {:.3} mm; nose {:.3} mouth {:.3} forehead {:.3} cheek {:.3}",
            r.report.mean_mm, r.report.median_mm, r.report.std_mm,
            r.report.regions.nose, r.report.regions.mouth, r.report.regions.forehead, r.report.regions.cheek
        );
        assert!(r.report.mean_mm > 0.8, "{label}: mean face vs subject {:?}", r.report);
        out.push(r.report.mean_mm);
    }
    out
}

#[test]
fn toy_model_sanity() {
    check(Arc::new(hifihead_synth::toy::toy_model()), &[1, 2], "toy");
}

#[test]
fn through_the_files() {
    // synth → gt/ files → eval loaders: GT against its own OBJ is ~0.
    let tmp = tempfile::tempdir().unwrap();
    let s = Subject::random_from_model(Arc::new(hifihead_synth::toy::toy_model()), 3).unwrap();
    let dir = tmp.path().join("cap");
    synthesize(&s, &SynthOptions { frames: 2, width: 64, height: 48, ..Default::default() }, &dir).unwrap();
    let gt = hifihead_eval::io::load_ground_truth(&dir).unwrap();
    let pred = hifihead_eval::io::load_prediction(&dir.join("gt/mesh.obj")).unwrap();
    let r = evaluate_geometry(&gt, &pred, &EvalOptions::default()).unwrap();
    assert!(r.report.mean_mm < 0.05, "{:?}", r.report);
    let doc = hifihead_eval::io::report_json(&r, None, None);
    assert!(doc["geometry"]["regions"]["nose"].is_number() || doc["geometry"]["regions"]["nose"].is_null());
    assert!(doc["geometry"]["mean_mm"].as_f64().unwrap() < 0.05);
}

/// The real default model (or the quick build) when one is installed: set
/// `HIFIHEAD_MODEL=/path/model.safetensors`, else `$HIFIHEAD_HOME/models/default-v1.safetensors`.
#[test]
fn default_model_sanity() {
    let path = std::env::var_os("HIFIHEAD_MODEL").map(PathBuf::from).or_else(|| {
        let home = std::env::var_os("HIFIHEAD_HOME")
            .map(PathBuf::from)
            .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/hifihead")))?;
        Some(home.join("models/default-v1.safetensors"))
    });
    let Some(path) = path.filter(|p| p.is_file()) else {
        eprintln!("skipping: no default model installed (set HIFIHEAD_MODEL or run `hifihead setup`)");
        return;
    };
    let model = Arc::new(MorphableModel::load(&path).unwrap());
    check(model, &[11, 12, 13], "default");
}
