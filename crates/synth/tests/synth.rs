//! End-to-end: a toy model subject rendered to a capture that the capture crate reads
//! back, byte-identical for the same seed.
#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::sync::Arc;

use hifihead_synth::{synthesize, Subject, SynthOptions};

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
    let model = Arc::new(hifihead_synth::toy::toy_model());
    let tmp = tempfile::tempdir().unwrap();
    let opts = SynthOptions { seed: 5, frames: 24, width: 96, height: 72, lighting: 2, preview: true };
    let s1 = Subject::random_from_model(model.clone(), 5).unwrap();
    let s2 = Subject::random_from_model(model, 5).unwrap();
    assert!(s1.notes.iter().any(|n| n.contains("eyeBlinkLeft")), "missing blink blendshape is said");
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let r = synthesize(&s1, &opts, &a).unwrap();
    synthesize(&s2, &opts, &b).unwrap();
    assert_eq!(r.blink_frames, 0, "no blink blendshape: no blinks");
    assert!(r.mouth_open_frames > 0 && r.blur_frames > 0);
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
    // Ground truth reads back.
    let gt = hifihead_synth::read_ground_truth(&a).unwrap();
    assert_eq!(gt.frames.len(), 24);
    assert!(gt.frames.iter().map(|t| t.yaw_deg).fold(f64::MIN, f64::max) > 30.0);
    assert!(!gt.face.is_empty());
    // A different seed gives a different capture.
    let c = tmp.path().join("c");
    synthesize(&s1, &SynthOptions { seed: 6, ..opts }, &c).unwrap();
    assert_ne!(files(&c)[3].1, fa[3].1);
}

#[test]
fn broken_ground_truth_fails_cleanly() {
    let model = Arc::new(hifihead_synth::toy::toy_model());
    let tmp = tempfile::tempdir().unwrap();
    let s = Subject::random_from_model(model, 1).unwrap();
    let dir = tmp.path().join("cap");
    synthesize(&s, &SynthOptions { frames: 2, width: 32, height: 24, ..Default::default() }, &dir).unwrap();
    assert!(hifihead_synth::read_ground_truth(&dir).is_ok());
    for (file, bytes) in [
        ("face_mask.json", &b"{\"vertices\": [1, 2"[..]),
        ("frames.json", &b"[{\"frame\": \"x\"}]"[..]),
        ("landmarks3d.json", &b"[[1, 2]]"[..]),
        ("mesh.obj", &b"v 0 0 0\nf 1 2 3\n"[..]),
    ] {
        let p = dir.join("gt").join(file);
        let good = std::fs::read(&p).unwrap();
        std::fs::write(&p, bytes).unwrap();
        let e = hifihead_synth::read_ground_truth(&dir).unwrap_err().to_string();
        assert!(e.contains(file), "{file}: {e}");
        std::fs::write(&p, good).unwrap();
    }
    let e = hifihead_synth::read_ground_truth(tmp.path()).unwrap_err().to_string();
    assert!(e.contains("gt/"), "{e}");
}
