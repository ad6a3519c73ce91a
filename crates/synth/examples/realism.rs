//! Issue 15, point 6: dlib against the ground truth on the frontal frames of
//! synthetic captures, the detector's score on them and on real photos, and a contact
//! sheet of synthetic frontal crops (ground truth yellow, dlib red) beside the real
//! photos (dlib red).
//!
//! `cargo run --release -p hifihead-synth --example realism -- OUT.png CAPTURE... [--real IMAGE...]`
#![allow(clippy::unwrap_used)]

#[path = "../tests/support/realism.rs"]
mod realism;

use std::path::PathBuf;

use hifihead_face::detect::FaceDetector;
use hifihead_face::shape::ShapePredictor;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = PathBuf::from(&args[0]);
    let split = args.iter().position(|a| a == "--real").unwrap_or(args.len());
    let caps = &args[1..split];
    let reals = if split < args.len() { &args[split + 1..] } else { &[][..] };
    let store = hifihead_assets::AssetStore::open(None).unwrap();
    let det = FaceDetector::open(store.dlib_model(hifihead_assets::DlibModel::FaceDetector).unwrap()).unwrap();
    let sp = ShapePredictor::open(store.dlib_model(hifihead_assets::DlibModel::Landmarks68).unwrap()).unwrap();
    let side: usize = std::env::var("REALISM_SIDE").ok().and_then(|s| s.parse().ok()).unwrap_or(240);
    let mut views = Vec::new();
    println!("| capture | frontal frames | no face | mean px | eyes px | score mean | score min |");
    println!("|---|---|---|---|---|---|---|");
    for c in caps {
        let dir = PathBuf::from(c);
        let e = realism::frontal_errors(&dir, &det, &sp);
        println!(
            "| {c} | {} | {} | {:.2} | {:.2} | {:.3} | {:.3} |",
            e.frames, e.missed, e.mean_px, e.eyes_px, e.score_mean, e.score_min
        );
        let gt = hifihead_capture::gt::read_ground_truth(&dir).unwrap();
        if std::env::var_os("REALISM_POINTS").is_some() {
            // Mean signed offset dlib − truth per point (px), over the frontal frames.
            let mut off = vec![[0.0f64; 2]; 68];
            for (frame, f) in &e.found {
                let truth = gt.frames[*frame].landmarks.as_ref().unwrap();
                for (o, (p, q)) in off.iter_mut().zip(f.points.iter().zip(truth)) {
                    o[0] += (p[0] as f64 - q[0]) / e.found.len() as f64;
                    o[1] += (p[1] as f64 - q[1]) / e.found.len() as f64;
                }
            }
            for (i, o) in off.iter().enumerate() {
                println!("point {i:2}: dx {:+6.2} dy {:+6.2} |d| {:5.2}", o[0], o[1], o[0].hypot(o[1]));
            }
        }
        let k = e.found.len();
        for (frame, f) in [0, k / 2, k.saturating_sub(1)].iter().filter_map(|&j| e.found.get(j)) {
            let img = realism::colour(&dir, *frame);
            let truth = gt.frames[*frame].landmarks.clone().unwrap();
            let pts: Vec<[f64; 2]> = f.points.iter().map(|p| [p[0] as f64, p[1] as f64]).collect();
            views.push(realism::crop(&img, f.rect, &[(&truth, [255, 230, 0]), (&pts, [230, 30, 30])], side));
        }
    }
    for r in reals {
        let img = hifihead_core::io::read_rgb8(r).unwrap();
        match realism::detect(&det, &sp, &img) {
            Some(f) => {
                println!("real {r}: score {:.3}, box {:?}", f.score, f.rect);
                let pts: Vec<[f64; 2]> = f.points.iter().map(|p| [p[0] as f64, p[1] as f64]).collect();
                views.push(realism::crop(&img, f.rect, &[(&pts, [230, 30, 30])], side));
            }
            None => println!("real {r}: no face"),
        }
    }
    if !views.is_empty() {
        hifihead_core::io::write_u8(&out, &realism::tile(&views, 4)).unwrap();
        println!("wrote {}", out.display());
    }
}
