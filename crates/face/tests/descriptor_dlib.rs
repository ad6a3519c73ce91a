//! Agreement with dlib 20.0.1 (reference JSON + chips written by tools/dlib_reference.py):
//! chip geometry, chip pixels, descriptors (cosine ≥ 0.9999).
#![allow(clippy::unwrap_used)]
mod common;

use std::path::{Path, PathBuf};

use hifihead_assets::{dlib_model_or_skip, DlibModel};
use hifihead_core::Image;
use hifihead_face::chip::ChipDetails;
use hifihead_face::descriptor::face_chip_map;
use hifihead_face::descriptor::{cosine, FaceDescriptor};

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests")
}

/// An 8-bit RGB file as f32 in dlib units (0..255, no colour conversion).
fn read_rgb8(path: &Path) -> Option<Image<f32>> {
    let img = image::open(path).ok()?.to_rgb8();
    let (w, h) = img.dimensions();
    Image::from_vec(w as usize, h as usize, 3, img.into_raw().into_iter().map(f32::from).collect()).ok()
}

struct Case {
    json: serde_json::Value,
    image: Image<f32>,
}

/// The reference faces whose image is here. The JSON files are committed (absent is a
/// failure); the iPhone frame lives in the shared data and may be skipped
/// (`skip_or_fail`). At least the committed astronaut is always compared.
fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    for name in ["astronaut", "iphone_frame"] {
        let json = common::reference(name);
        let Some(ip) = common::reference_image_path(&json) else {
            continue;
        };
        let image = read_rgb8(&ip).unwrap_or_else(|| panic!("cannot decode {}", ip.display()));
        out.push(Case { json, image });
    }
    assert!(!out.is_empty(), "no reference case to compare");
    out
}

fn points(v: &serde_json::Value) -> Vec<[f64; 2]> {
    v.as_array().unwrap().iter().map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()]).collect()
}

fn floats(v: &serde_json::Value) -> Vec<f32> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect()
}

/// dlib's landmarks for the descriptor's box (the JSON keeps them per box).
fn landmarks_for(case: &Case, b: &serde_json::Value) -> Vec<[f64; 2]> {
    let l = case.json["landmarks"].as_array().unwrap().iter().find(|l| &l["box"] == b).unwrap();
    points(&l["landmarks68"])
}

#[test]
fn chip_details_match_dlib() {
    for case in cases() {
        for d in case.json["descriptors"].as_array().unwrap() {
            let lm = landmarks_for(&case, &d["box"]);
            let det = ChipDetails::from_landmarks(&lm, 150, 0.25).unwrap();
            let want: Vec<f64> = d["chip_rect"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            // dlib computes in double from the same (float-printed) landmarks: 1e-6 px.
            for k in 0..4 {
                assert!((det.rect[k] - want[k]).abs() < 1e-6, "rect {:?} vs {want:?}", det.rect);
            }
            assert!((det.angle - d["chip_angle"].as_f64().unwrap()).abs() < 1e-9);
            assert!(!det.needs_pyramid());
        }
    }
}

#[test]
fn chip_pixels_match_dlib() {
    for case in cases() {
        for d in case.json["descriptors"].as_array().unwrap() {
            let lm = landmarks_for(&case, &d["box"]);
            let map = face_chip_map(&lm, case.image.width(), case.image.height()).unwrap();
            let ours = map.extract(&case.image).unwrap();
            let theirs = read_rgb8(&dir().join("reference").join(d["chip_png"].as_str().unwrap())).unwrap();
            // dlib truncates the bilinear sample to an 8-bit pixel (mean difference 0.5 on
            // the PNG), so ours, the exact float, is within 1 of dlib's. A JPEG is decoded
            // by PIL's libjpeg there and by the `image` crate here: pixels differ by a few
            // levels before sampling (seen: max 3.5, mean 0.7), hence 4 / 1 for JPEGs.
            let jpeg = case.json["image"].as_str().unwrap().ends_with(".jpg");
            let (max_tol, mean_tol) = if jpeg { (4.0, 1.0) } else { (1.0, 0.6) };
            let diffs: Vec<f32> = ours.data().iter().zip(theirs.data()).map(|(a, b)| (a - b).abs()).collect();
            let worst = diffs.iter().fold(0.0f32, |a, &b| a.max(b));
            let mean = diffs.iter().sum::<f32>() / diffs.len() as f32;
            eprintln!("{}: chip vs dlib: max {worst}, mean {mean}", case.json["image"]);
            assert!(worst <= max_tol && mean <= mean_tol, "chip differs from dlib's by {worst} (mean {mean})");
        }
    }
}

#[test]
fn descriptors_match_dlib() {
    let Some(path) = dlib_model_or_skip(DlibModel::FaceRecognition) else { return };
    let fd = FaceDescriptor::load(path).unwrap();
    let mut n = 0;
    for case in cases() {
        for d in case.json["descriptors"].as_array().unwrap() {
            // Same chip (dlib's own 8-bit chip) → same descriptor.
            let chip = read_rgb8(&dir().join("reference").join(d["chip_png"].as_str().unwrap())).unwrap();
            let ours = fd.compute(&chip).unwrap();
            let c = cosine(&ours, &floats(&d["descriptor_of_chip"]));
            eprintln!("{}: cosine(chip descriptor) = {c:.8}", case.json["image"]);
            assert!(c >= 0.9999, "cosine {c}");
            // Whole pipeline from dlib's landmarks: our float chip vs dlib's 8-bit one.
            let lm = landmarks_for(&case, &d["box"]);
            let ours = fd.compute_from_image(&case.image, &lm).unwrap();
            let c = cosine(&ours, &floats(&d["descriptor68"]));
            eprintln!("{}: cosine(image+landmarks descriptor) = {c:.8}", case.json["image"]);
            assert!(c >= 0.9999, "cosine {c}");
            n += 1;
        }
    }
    eprintln!("{n} faces compared");
}

/// A face large enough that dlib takes its chip from a pyramid level
/// (tools/dlib_descriptor_reference.py: astronaut.png with every pixel repeated 3×3).
#[test]
fn pyramid_chips_match_dlib() {
    // Committed (tools/dlib_descriptor_reference.py wrote it): absent is a failure.
    let json = common::reference("astronaut_x3");
    let small = read_rgb8(&dir().join("data/astronaut.png")).unwrap();
    let (w, h) = (small.width() * 3, small.height() * 3);
    let mut big = Image::new(w, h, 3, 0.0f32);
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                big.set(x, y, c, small.get(x / 3, y / 3, c));
            }
        }
    }
    let lm = points(&json["landmarks68"]);
    let det = ChipDetails::from_landmarks(&lm, 150, 0.25).unwrap();
    let want: Vec<f64> = json["chip_rect"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    for k in 0..4 {
        assert!((det.rect[k] - want[k]).abs() < 1e-6, "rect {:?} vs {want:?}", det.rect);
    }
    assert!(det.needs_pyramid());
    let map = face_chip_map(&lm, w, h).unwrap();
    assert_eq!(map.levels, 1);
    let ours = map.extract(&big).unwrap();
    let theirs = read_rgb8(&dir().join("reference/astronaut_x3_chip.png")).unwrap();
    // For a look: HIFIHEAD_WRITE_CHIPS=DIR writes ours beside dlib's.
    if let Ok(out) = std::env::var("HIFIHEAD_WRITE_CHIPS") {
        let bytes: Vec<u8> = ours.data().iter().chain(theirs.data()).map(|&v| v.clamp(0.0, 255.0) as u8).collect();
        // ours on top, dlib's below
        let img = image::RgbImage::from_raw(150, 300, bytes).unwrap();
        img.save(Path::new(&out).join("pyramid_chip_ours_over_dlib.png")).unwrap();
    }
    let diffs: Vec<f32> = ours.data().iter().zip(theirs.data()).map(|(a, b)| (a - b).abs()).collect();
    let worst = diffs.iter().fold(0.0f32, |a, &b| a.max(b));
    let mean = diffs.iter().sum::<f32>() / diffs.len() as f32;
    eprintln!("pyramid chip vs dlib: max {worst}, mean {mean}");
    // dlib truncates the pyramid level and the bilinear sample to 8 bits (each loses
    // up to 1, 0.5 on average): max 2, mean ≤ 1.2.
    assert!(worst <= 2.0 && mean <= 1.2, "max {worst} mean {mean}");
    let Some(path) = dlib_model_or_skip(DlibModel::FaceRecognition) else { return };
    let fd = FaceDescriptor::load(path).unwrap();
    let c = cosine(&fd.compute(&theirs).unwrap(), &floats(&json["descriptor_of_chip"]));
    assert!(c >= 0.9999, "chip descriptor cosine {c}");
    let c = cosine(&fd.compute_from_image(&big, &lm).unwrap(), &floats(&json["descriptor68"]));
    eprintln!("pyramid: cosine(image+landmarks descriptor) = {c:.8}");
    assert!(c >= 0.9999, "image descriptor cosine {c}");
}
