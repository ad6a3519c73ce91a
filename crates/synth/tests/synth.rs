//! End-to-end: a toy model subject rendered to a capture that the capture crate reads
//! back, byte-identical for the same seed; its ground truth is what `hifihead-eval`
//! reads.
#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::sync::Arc;

use hifihead_capture::gt::read_ground_truth;
use hifihead_morph::MorphableModel;
use hifihead_synth::{synthesize, Subject, SynthError, SynthOptions};

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = vec![];
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((p.strip_prefix(dir).unwrap().display().to_string(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn same_seed_same_bytes_and_readable() {
    let model = Arc::new(MorphableModel::toy());
    let tmp = tempfile::tempdir().unwrap();
    let opts =
        SynthOptions { seed: 5, frames: 24, width: 96, height: 72, lighting: 2, preview: true, ..Default::default() };
    let s1 = Subject::random_from_model(model.clone(), 5).unwrap();
    let s2 = Subject::random_from_model(model, 5).unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let r = synthesize(&s1, &opts, &a).unwrap();
    synthesize(&s2, &opts, &b).unwrap();
    // The toy model has the ARKit blendshapes: 24 frames get one blink (3 frames).
    assert!(r.blink_frames > 0 && r.mouth_open_frames > 0 && r.blur_frames > 0, "{r:?}");
    let (fa, fb) = (files(&a), files(&b));
    assert!(fa.len() > 2 * 24 + 5);
    assert_eq!(fa.len(), fb.len());
    for ((na, ba), (nb, bb)) in fa.iter().zip(&fb) {
        assert_eq!(na, nb);
        assert!(ba == bb, "{na} differs between two runs with one seed");
    }
    // The capture crate reads it back; depth is valid on the face at 0.35–0.6 m.
    let cap = hifihead_capture::open_capture(&a, &Default::default()).unwrap();
    assert_eq!(cap.len(), 24);
    let f = cap.load_frame(0).unwrap();
    let z = f.depth.get(48, 36, 0);
    assert!(z > 0.3 && z < 0.65, "centre depth {z}");
    // Ground truth reads back: the model's face mask and landmarks, every frame.
    let gt = read_ground_truth(&a).unwrap();
    assert_eq!(gt.frames.len(), 24);
    assert!(gt.frames.iter().map(|t| t.yaw_deg).fold(f64::MIN, f64::max) > 30.0);
    assert_eq!(gt.face.as_ref(), s1.face.as_ref());
    assert!(gt.face.as_ref().is_some_and(|f| !f.is_empty()));
    assert_eq!(gt.landmarks3d.as_ref().map(Vec::len), Some(68));
    assert!(gt.frames.iter().all(|t| t.landmarks.as_ref().is_some_and(|l| l.len() == 68)));
    assert!(gt.albedo.is_some(), "the toy model has an albedo basis: gt/albedo.png");
    // A different seed gives a different capture.
    let c = tmp.path().join("c");
    synthesize(&s1, &SynthOptions { seed: 6, ..opts }, &c).unwrap();
    assert_ne!(files(&c)[3].1, fa[3].1);
}

#[test]
fn missing_blendshapes_are_said_and_skipped() {
    let mut m = MorphableModel::toy();
    m.expressions.retain(|e| !e.name.starts_with("eyeBlink"));
    let s = Subject::random_from_model(Arc::new(m), 2).unwrap();
    assert!(s.notes.iter().any(|n| n.contains("no eyeBlinkLeft")), "{:?}", s.notes);
    let tmp = tempfile::tempdir().unwrap();
    let opts = SynthOptions { seed: 2, frames: 24, width: 48, height: 36, ..Default::default() };
    let r = synthesize(&s, &opts, &tmp.path().join("cap")).unwrap();
    assert_eq!(r.blink_frames, 0, "no blink blendshape: no blinks");
    assert!(r.mouth_open_frames > 0, "jawOpen is still there");
}

#[test]
fn ground_truth_against_itself_through_eval_is_zero() {
    // synth → gt/ files → the eval loaders: the ground truth against its own OBJ is ~0.
    let tmp = tempfile::tempdir().unwrap();
    let s = Subject::random_from_model(Arc::new(MorphableModel::toy()), 3).unwrap();
    let dir = tmp.path().join("cap");
    synthesize(&s, &SynthOptions { frames: 2, width: 64, height: 48, ..Default::default() }, &dir).unwrap();
    let gt = hifihead_eval::io::load_ground_truth(&dir).unwrap();
    assert_eq!(Some(&gt.face), s.face.as_ref(), "the model's face mask is the region");
    let pred = hifihead_eval::io::load_prediction(&dir.join("gt/mesh.obj")).unwrap();
    let r = hifihead_eval::evaluate_geometry(&gt, &pred, &hifihead_eval::EvalOptions::default()).unwrap();
    assert!(r.report.mean_mm < 0.05, "{:?}", r.report);
    // gt/landmarks3d.json sits beside gt/mesh.obj, so the "result" carries landmarks
    // and the alignment starts from them.
    assert_eq!(r.report.alignment, "landmarks+icp");
}

#[test]
fn external_mesh_leaves_the_face_region_to_eval() {
    // A mesh subject has no face mask in gt/: eval's NoW-like crop defines the region.
    let head = MorphableModel::toy();
    let mesh = head.to_trimesh(&head.mean);
    // The toy head is an ellipsoid-like blob without a nose: its axes are given.
    assert!(matches!(Subject::from_mesh(mesh.clone(), None, 1), Err(SynthError::Orientation(_))));
    let frame = hifihead_synth::MeshFrameOptions {
        up: Some("+y".parse().unwrap()),
        forward: Some("+z".parse().unwrap()),
        unit: Some(hifihead_synth::Unit::M),
    };
    let s = Subject::from_mesh_with(mesh, None, 1, &frame).unwrap();
    assert!(s.face.is_none());
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("cap");
    synthesize(&s, &SynthOptions { frames: 2, width: 64, height: 48, ..Default::default() }, &dir).unwrap();
    assert!(!dir.join("gt/face_mask.json").exists());
    let files = read_ground_truth(&dir).unwrap();
    assert!(files.face.is_none() && files.landmarks3d.is_none());
    let gt = hifihead_eval::io::load_ground_truth(&dir).unwrap();
    let crop = hifihead_eval::external_face_region(&gt.mesh.positions, hifihead_eval::regions::NOW_CROP_RADIUS_M);
    assert!(!crop.is_empty());
    assert_eq!(gt.face, crop);
}

#[test]
fn bad_options_are_bad_input() {
    let s = Subject::random_from_model(Arc::new(MorphableModel::toy()), 1).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    for opts in
        [SynthOptions { frames: 0, ..Default::default() }, SynthOptions { frames: 2, width: 8, ..Default::default() }]
    {
        let e = synthesize(&s, &opts, &tmp.path().join("x")).unwrap_err();
        assert!(matches!(e, SynthError::InvalidOptions(_)), "{e}");
        assert!(e.is_bad_input());
    }
    let missing = tmp.path().join("missing.obj");
    let e = hifihead_synth::read_subject(&missing).unwrap_err();
    assert!(matches!(e, SynthError::ReadMesh(_)) && e.is_bad_input(), "{e}");
    assert!(e.to_string().contains("missing.obj"), "{e}");
    assert!(std::error::Error::source(&e).is_some(), "the export error is kept as the source");
}
