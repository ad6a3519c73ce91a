//! The CNN detector against dlib's own output (tests/reference/*.json, written by
//! tools/dlib_reference.sh): same count, the same boxes (IoU >= 0.9 when our decoded
//! pixels differ from the reference decoder's), scores within 0.02, for upsample 0 and 1.
#![allow(clippy::unwrap_used)]
mod common;

use hifihead_face::detect::{DRect, FaceDetector};

fn drect(b: &[i64]) -> DRect {
    DRect { left: b[0] as f64, top: b[1] as f64, right: b[2] as f64, bottom: b[3] as f64 }
}

fn check(name: &str, upsamples: &[u32]) {
    let Some(model) = common::dlib_model("mmod_human_face_detector") else {
        return;
    };
    let reference = common::reference(name);
    let Some(img) = common::reference_image(&reference) else {
        return;
    };
    // On the very pixels dlib saw the boxes are dlib's, exactly; after another JPEG
    // decoder only the IoU and score bounds apply.
    let strict = common::same_pixels(&reference, &img);
    let det = FaceDetector::open(&model).unwrap();
    for &up in upsamples {
        let t = std::time::Instant::now();
        let ours = det.detect(&img, up).unwrap();
        eprintln!("{name} upsample {up}: {:?} in {:?}", ours, t.elapsed());
        let theirs = reference["detections"][up.to_string()].as_array().unwrap();
        assert_eq!(ours.len(), theirs.len(), "{name} upsample {up}: count");
        for (o, t) in ours.iter().zip(theirs) {
            let tb: Vec<i64> = t["box"].as_array().unwrap().iter().map(|v| v.as_i64().unwrap()).collect();
            let iou = drect(&o.rect).iou(&drect(&tb));
            let ts = t["score"].as_f64().unwrap();
            eprintln!("  ours {:?} {:.4} dlib {:?} {:.4} IoU {:.3}", o.rect, o.score, tb, ts, iou);
            assert!(iou >= 0.9, "{name} upsample {up}: IoU {iou}");
            if strict {
                assert_eq!(o.rect.to_vec(), tb, "{name} upsample {up}: box");
            }
            assert!((o.score as f64 - ts).abs() < 0.02, "{name}: score {} vs {ts}", o.score);
        }
    }
}

#[test]
fn iphone_frame_upsample_0_and_1() {
    check("iphone_frame", &[0, 1]);
}

#[test]
fn astronaut_upsample_0() {
    check("astronaut", &[0]);
}

#[test]
#[ignore = "slow in the dev profile (1026x1025 pyramid): run with --release --ignored"]
fn astronaut_upsample_1() {
    check("astronaut", &[1]);
}

#[test]
fn small_face_needs_upsampling() {
    check("astronaut_small", &[0, 1]);
}

#[test]
fn no_face_gives_no_detection() {
    check("no_face", &[0, 1]);
}

#[test]
fn two_faces_upsample_0_and_1() {
    check("astronaut_pair", &[0, 1]);
}

#[test]
fn tiny_and_degenerate_images_give_no_faces() {
    let Some(model) = common::dlib_model("mmod_human_face_detector") else {
        return;
    };
    let det = FaceDetector::open(&model).unwrap();
    for (w, h) in [(0usize, 0usize), (1, 1), (3, 3), (7, 5), (40, 2), (90, 90)] {
        let img = hifihead_core::Image::new(w, h, 3, 200u8);
        for up in [0, 1] {
            assert!(det.detect(&img, up).unwrap().is_empty(), "{w}x{h} upsample {up}");
        }
    }
    let big = hifihead_core::Image::new(4000, 3000, 3, 0u8);
    assert!(det.detect(&big, 3).is_err());
    let grey = hifihead_core::Image::new(50, 50, 1, 0u8);
    assert!(det.detect(&grey, 0).is_err());
}
