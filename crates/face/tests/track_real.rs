//! The tracker with the real detector and predictor on a simulated video: the iPhone
//! frame shifted by a few pixels per frame. One detection, then landmarks that follow
//! the shift.
#![allow(clippy::unwrap_used)]
mod common;

use hifihead_assets::{dlib_model_or_skip, DlibModel};
use hifihead_core::Image;
use hifihead_face::detect::FaceDetector;
use hifihead_face::shape::ShapePredictor;
use hifihead_face::track::{DetectorWithUpsample, Tracker, TrackerOptions};

#[test]
fn follows_a_shifting_face_with_one_detection() {
    let Some(p) = common::shared_data("iphone-truedepth-frame/image_0.jpg") else {
        return;
    };
    let img = image::open(&p).unwrap_or_else(|e| panic!("cannot decode {}: {e}", p.display()));
    let (Some(dp), Some(sp)) =
        (dlib_model_or_skip(DlibModel::FaceDetector), dlib_model_or_skip(DlibModel::Landmarks68))
    else {
        return;
    };
    let rgb = img.to_rgb8();
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    let src = rgb.into_raw();
    // Frame i = the photo moved right by 2i and down by i pixels (edge pixels repeated).
    let frame = |i: usize| {
        let mut f = Image::new(w, h, 3, 0u8);
        for y in 0..h {
            for x in 0..w {
                let (sx, sy) = (x.saturating_sub(2 * i), y.saturating_sub(i));
                for c in 0..3 {
                    f.set(x, y, c, src[(sy * w + sx) * 3 + c]);
                }
            }
        }
        f
    };
    let det = DetectorWithUpsample { detector: FaceDetector::open(dp).unwrap(), upsample: 0 };
    let mut t = Tracker::new(det, ShapePredictor::open(sp).unwrap(), TrackerOptions::default());
    let first = t.track(&frame(0)).unwrap().expect("a face in the first frame");
    for i in 1..8 {
        let f = t.track(&frame(i)).unwrap().expect("tracked");
        assert!(f.detected.is_none(), "frame {i} re-detected: {:?}", f.detected);
        // The nose tip (30) and eye corners (36, 45) follow the motion within 1.5 px
        // (the predictor is not exactly shift-invariant: its box is rounded to pixels).
        for k in [30, 36, 45] {
            let dx = f.landmarks[k][0] - first.landmarks[k][0];
            let dy = f.landmarks[k][1] - first.landmarks[k][1];
            assert!(
                (dx - 2.0 * i as f32).abs() < 1.5 && (dy - i as f32).abs() < 1.5,
                "frame {i} point {k}: moved {dx},{dy}"
            );
        }
    }
    assert_eq!(t.detections(), 1);
}

/// Head pose of dlib's landmarks on real faces (reference JSON), against the stand-in
/// mean face with a guessed camera: a fit with a small residual and a plausible pose.
#[test]
fn pose_of_real_landmarks_is_plausible() {
    use hifihead_core::Camera;
    use hifihead_face::openness::{openness, OpennessThresholds};
    use hifihead_face::pose::estimate_pose_68;
    // The landmarks are in the committed reference JSON: no image needed, nothing skips.
    for name in ["astronaut", "iphone_frame"] {
        let json = common::reference(name);
        let (w, h) = (json["width"].as_u64().unwrap() as usize, json["height"].as_u64().unwrap() as usize);
        let lm: Vec<[f64; 2]> = json["landmarks"][0]["landmarks68"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
            .collect();
        let pose = estimate_pose_68(&lm, &Camera::default_for_size(w, h)).unwrap();
        let o = openness(&lm, &OpennessThresholds::default()).unwrap();
        eprintln!("{name}: {pose:?}\n  {o:?}");
        // Outer eye corners are ≈ 40 px apart on these faces: a generic template fits
        // a real face to a few pixels.
        let eye = ((lm[45][0] - lm[36][0]).powi(2) + (lm[45][1] - lm[36][1]).powi(2)).sqrt();
        assert!(pose.rms_px < 0.1 * eye, "rms {} for eye distance {eye}", pose.rms_px);
        assert!(pose.yaw_deg.abs() < 30.0 && pose.pitch_deg.abs() < 30.0 && pose.roll_deg.abs() < 20.0);
        assert!(!o.eyes_closed);
    }
}
