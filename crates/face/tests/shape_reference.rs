//! The 68- and 5-point predictors against dlib's output (tests/reference/*.json).
//! dlib returns integer points: ours, rounded, must be equal to them, and unrounded
//! within 0.5 px (+0.05 tolerance) of them.
#![allow(clippy::unwrap_used)]
mod common;

use hifihead_face::shape::{round_points, ShapePredictor};

fn check(model_name: &str, key: &str) {
    let Some(model) = common::dlib_model(model_name) else {
        return;
    };
    let t = std::time::Instant::now();
    let sp = ShapePredictor::open(&model).unwrap();
    eprintln!("{model_name}: loaded in {:?}", t.elapsed());
    let mut failures = Vec::new();
    for name in ["astronaut", "iphone_frame", "astronaut_small", "astronaut_pair", "no_face"] {
        let reference = common::reference(name);
        let Some(img) = common::reference_image(&reference) else {
            continue;
        };
        let strict = common::same_pixels(&reference, &img);
        for entry in reference["landmarks"].as_array().unwrap() {
            let b: Vec<i64> = entry["box"].as_array().unwrap().iter().map(|v| v.as_i64().unwrap()).collect();
            let theirs: Vec<[f64; 2]> = entry[key]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
                .collect();
            let ours = sp.predict(&img, [b[0], b[1], b[2], b[3]]).unwrap();
            assert_eq!(ours.len(), theirs.len());
            let rounded = round_points(&ours);
            let mut same = 0;
            let mut worst = 0f64;
            let mut mean = 0f64;
            for ((o, r), t) in ours.iter().zip(&rounded).zip(&theirs) {
                if r[0] as f64 == t[0] && r[1] as f64 == t[1] {
                    same += 1;
                }
                let e = (o[0] as f64 - t[0]).abs().max((o[1] as f64 - t[1]).abs());
                worst = worst.max(e);
                mean += e / ours.len() as f64;
            }
            eprintln!(
                "{name} {key} box {b:?}: {same}/{} rounded points equal, |ours - dlib| mean {mean:.3} worst {worst:.3} px",
                ours.len()
            );
            let ok = if strict { same == ours.len() && worst <= 0.55 } else { mean <= 1.5 && worst <= 5.0 };
            if !ok {
                failures.push(format!("{name} {key} {b:?}: {same} equal, worst {worst}"));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
}

#[test]
fn landmarks68_match_dlib() {
    check("shape_predictor_68_face_landmarks", "landmarks68");
}

#[test]
fn landmarks5_match_dlib() {
    check("shape_predictor_5_face_landmarks", "landmarks5");
}

#[test]
fn degenerate_boxes_and_images() {
    let Some(model) = common::dlib_model("shape_predictor_5_face_landmarks") else {
        return;
    };
    let sp = ShapePredictor::open(&model).unwrap();
    let img = hifihead_core::Image::new(20, 10, 3, 90u8);
    assert!(sp.predict(&img, [5, 5, 4, 9]).is_err());
    assert!(sp.predict(&img, [i64::MIN, 0, i64::MAX, 5]).is_err());
    // Boxes partly or fully outside the image still give finite points.
    for b in [[-50, -50, 200, 200], [1000, 1000, 1100, 1100], [3, 3, 3, 3]] {
        let p = sp.predict(&img, b).unwrap();
        assert!(p.iter().flatten().all(|v| v.is_finite()));
    }
    let empty = hifihead_core::Image::new(0, 0, 1, 0u8);
    assert_eq!(sp.predict(&empty, [0, 0, 10, 10]).unwrap().len(), 5);
    let rgba = hifihead_core::Image::new(4, 4, 4, 0u8);
    assert!(sp.predict(&rgba, [0, 0, 3, 3]).is_err());
}
