//! How well a 68-landmark embedding agrees with dlib on synthetic frames: the
//! installed default model's embedding against embeddings found afresh by
//! `detect_embedding` with other render settings, all scored on the same frontal
//! frames (the ground truth of each embedding is re-projected from the capture's
//! `gt/mesh` and per-frame pose, so the images stay fixed).
//!
//! `cargo run --release -p hifihead-synth --example embedding_check -- CAPTURE...`
//! (captures of model subjects written by `hifihead synth`).
#![allow(clippy::unwrap_used)]

#[path = "../tests/support/realism.rs"]
mod realism;

use std::path::PathBuf;

use hifihead_builder::embedding_auto::{detect_embedding, AutoEmbeddingOptions};
use hifihead_face::detect::FaceDetector;
use hifihead_face::shape::ShapePredictor;
use hifihead_morph::{LandmarkEmbedding, MorphableModel};

const GROUPS: [(&str, std::ops::Range<usize>); 5] =
    [("jaw", 0..17), ("brows", 17..27), ("nose", 27..36), ("eyes", 36..48), ("mouth", 48..68)];

struct Frame {
    pose: hifihead_core::Pose,
    found: Vec<[f32; 2]>,
}

struct Cap {
    name: String,
    mesh: Vec<[f32; 3]>,
    cam: hifihead_core::Camera,
    frames: Vec<Frame>,
}

fn score(model: &MorphableModel, emb: &LandmarkEmbedding, caps: &[Cap]) -> String {
    let mut m = model.clone();
    m.landmarks = emb.clone();
    let (mut all, mut n) = (0.0, 0usize);
    let mut groups = [0.0f64; 5];
    let mut per = Vec::new();
    for c in caps {
        let mut cap_sum = 0.0;
        for f in &c.frames {
            let truth: Vec<[f64; 2]> = m
                .landmark_points(&c.mesh, Some(&f.pose))
                .iter()
                .map(|sp| {
                    let p = sp.eval(&c.mesh);
                    c.cam.project(f.pose.transform_point(p.map(|v| v as f64))).unwrap_or([f64::NAN; 2])
                })
                .collect();
            let d: Vec<f64> =
                f.found.iter().zip(&truth).map(|(p, q)| (p[0] as f64 - q[0]).hypot(p[1] as f64 - q[1])).collect();
            let mean = d.iter().sum::<f64>() / 68.0;
            cap_sum += mean;
            all += mean;
            n += 1;
            for (g, (_, r)) in groups.iter_mut().zip(GROUPS.iter()) {
                *g += d[r.clone()].iter().sum::<f64>() / r.len() as f64;
            }
        }
        per.push(format!("{} {:.2}", c.name, cap_sum / c.frames.len().max(1) as f64));
    }
    let n = n.max(1) as f64;
    let g: Vec<String> = GROUPS.iter().zip(groups).map(|((name, _), v)| format!("{name} {:.2}", v / n)).collect();
    format!("mean {:.2} px | {} | {}", all / n, g.join(", "), per.join(", "))
}

fn main() {
    let caps_args: Vec<String> = std::env::args().skip(1).collect();
    let store = hifihead_assets::AssetStore::open(None).unwrap();
    let det = FaceDetector::open(store.dlib_model(hifihead_assets::DlibModel::FaceDetector).unwrap()).unwrap();
    let sp = ShapePredictor::open(store.dlib_model(hifihead_assets::DlibModel::Landmarks68).unwrap()).unwrap();
    let model = MorphableModel::load(&hifihead_builder::default_model_path(&store)).unwrap();
    let mut caps = Vec::new();
    for c in &caps_args {
        let dir = PathBuf::from(c);
        let gt = hifihead_capture::gt::read_ground_truth(&dir).unwrap();
        let cap = hifihead_capture::open_capture(&dir, &Default::default()).unwrap();
        let mut frames = Vec::new();
        for t in gt.frames.iter().filter(|t| realism::is_frontal(t)) {
            if let Some(f) = realism::detect(&det, &sp, &realism::colour(&dir, t.frame)) {
                frames.push(Frame { pose: t.camera_from_head, found: f.points });
            }
        }
        let mesh = gt.mesh.positions.clone();
        let name = dir.file_name().unwrap().to_string_lossy().into_owned();
        caps.push(Cap { name, mesh, cam: cap.intrinsics, frames });
    }
    println!("installed: {}", score(&model, &model.landmarks, &caps));
    let base = AutoEmbeddingOptions::default();
    let n = base.identities + 1;
    let tpl = hifihead_builder::HeadTemplate::load(&store.anny_data().unwrap()).unwrap();
    let size = model.albedo.as_ref().map_or(512, |a| a.size as usize);
    let g = hifihead_builder::albedo::ProceduralAlbedo::new(&tpl, &model.mean, &model.regions, size).unwrap();
    let draws =
        |k: usize| -> Vec<hifihead_core::Image<f32>> { (0..k as u64).map(|i| g.sample(1 << 33, i, None)).collect() };
    let variants: Vec<(&str, AutoEmbeddingOptions)> = vec![
        ("basis albedo samples", base.clone()),
        ("procedural albedo draws (the default build)", AutoEmbeddingOptions { albedos: draws(n), ..base.clone() }),
        (
            "procedural, pitch 0 only",
            AutoEmbeddingOptions { albedos: draws(n), pitches_deg: vec![0.0], ..base.clone() },
        ),
        ("procedural, 12 heads", AutoEmbeddingOptions { albedos: draws(12), identities: 11, ..base.clone() }),
    ];
    for (name, o) in variants {
        let (emb, _) = detect_embedding(&model, &det, &sp, &o).unwrap();
        println!("{name}: {}", score(&model, &emb, &caps));
    }
}
