//! Finds the default model's landmark embedding automatically and draws it.
//!
//! `cargo run --release -p hifihead-builder --example auto_embedding -- OUT_DIR [MODEL]`
//! writes `OUT_DIR/embedding.png` (mean head, frontal and 30° yaw: green = detected,
//! red = the model's current embedding; jaw candidate lines small cyan / orange),
//! `OUT_DIR/detections.png` (one rendered view with the detector box and the 68
//! predicted points) and prints the report.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use hifihead_assets::{AssetStore, DlibModel};
use hifihead_builder::embedding_auto::{detect_embedding, face_pose, render_face, AutoEmbeddingOptions};
use hifihead_core::{Camera, Image};
use hifihead_face::{detect::FaceDetector, shape::ShapePredictor};
use hifihead_morph::{LandmarkEmbedding, MorphableModel};

fn disc(img: &mut Image<f32>, x: f64, y: f64, r: f64, c: [f32; 3]) {
    let (w, h) = img.dims();
    let ri = r.ceil() as i64;
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            let (px, py) = (x.round() as i64 + dx, y.round() as i64 + dy);
            if px >= 0 && py >= 0 && (px as usize) < w && (py as usize) < h && ((dx * dx + dy * dy) as f64) <= r * r {
                for (ch, v) in c.iter().enumerate() {
                    img.set(px as usize, py as usize, ch, *v);
                }
            }
        }
    }
}

fn to_linear(img: &Image<u8>) -> Image<f32> {
    img.map(|v| hifihead_core::colour::linear_from_srgb(v as f32 / 255.0))
}

fn draw_embedding(
    model: &MorphableModel,
    yaw: f64,
    emb: &[(&LandmarkEmbedding, [f32; 3], [f32; 3], f64)],
    lines: bool,
    zoom: f64,
) -> Image<f32> {
    let mean: Vec<[f32; 3]> = model.mean.to_vec();
    let cam = Camera::new(1300.0 * zoom, 1300.0 * zoom, 319.5, 319.5, 640, 640);
    let pose = face_pose(model, &mean, yaw, 0.0, 0.5);
    let albedo = match std::env::var("PROCEDURAL").ok().and_then(|s| s.parse::<u64>().ok()) {
        Some(k) => {
            let store = AssetStore::open(None).unwrap();
            let tpl = hifihead_builder::HeadTemplate::load(&store.anny_data().unwrap()).unwrap();
            let g = hifihead_builder::albedo::ProceduralAlbedo::new(&tpl, &model.mean, &model.regions, 512).unwrap();
            Some(g.sample(1 << 33, k, None))
        }
        None => model.sample_albedo(&hifihead_morph::SampleOptions { mean: true, ..Default::default() }),
    };
    let r = render_face(model, &mean, albedo.as_ref(), &cam, pose).unwrap();
    let mut img = to_linear(&r.image);
    for (e, col, line_col, rad) in emb {
        let src = hifihead_morph::ModelSource::Imported { format: "view".into(), files: vec![] };
        let mut m = MorphableModel::new("view", src, Vec::new(), Vec::new());
        m.landmarks = (*e).clone();
        for line in e.jaw_candidates.iter().filter(|_| lines) {
            for &v in line {
                let q = cam.project(pose.transform_point(mean[v as usize].map(|x| x as f64)));
                if let Some(q) = q {
                    disc(&mut img, q[0], q[1], 1.2, *line_col);
                }
            }
        }
        for p in m.landmarks_3d(&mean, Some(&pose)) {
            if let Some(q) = cam.project(pose.transform_point(p.map(|x| x as f64))) {
                disc(&mut img, q[0], q[1], *rad, *col);
            }
        }
    }
    img
}

/// A comma-separated list of numbers from an environment variable.
fn list(var: &str) -> Option<Vec<f64>> {
    std::env::var(var).ok().map(|v| v.split(',').filter_map(|x| x.trim().parse().ok()).collect())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let out = std::path::PathBuf::from(args.get(1).cloned().unwrap_or_else(|| ".".into()));
    std::fs::create_dir_all(&out).unwrap();
    let t_load = std::time::Instant::now();
    let store = AssetStore::open(None).unwrap();
    let path = args
        .get(2)
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| hifihead_builder::ensure_default_model(&store).unwrap());
    let model = MorphableModel::load(&path).unwrap();
    let det = FaceDetector::open(store.dlib_model(DlibModel::FaceDetector).unwrap()).unwrap();
    let sp = ShapePredictor::open(store.dlib_model(DlibModel::Landmarks68).unwrap()).unwrap();
    let d = AutoEmbeddingOptions::default();
    let opts = AutoEmbeddingOptions {
        projected_box: std::env::var("AUTO_PROJECTED_BOX").is_ok(),
        refine_box: std::env::var("AUTO_REFINE").ok().and_then(|v| v.parse().ok()).unwrap_or(0),
        yaws_deg: list("AUTO_YAWS").unwrap_or(d.yaws_deg.clone()),
        pitches_deg: list("AUTO_PITCHES").unwrap_or(d.pitches_deg.clone()),
        identities: std::env::var("AUTO_IDS").ok().and_then(|v| v.parse().ok()).unwrap_or(d.identities),
        ..d
    };
    eprintln!("loaded in {:.1} s", t_load.elapsed().as_secs_f64());
    let (emb, rep) = detect_embedding(&model, &det, &sp, &opts).unwrap();
    println!(
        "views {} detected {} | spread 17-67 mean {:.2} mm | dist to previous mean {:.2} mm | reprojection detected {:.2} px previous {:.2} px (jaw {:.2} / {:.2}) | {:.1} s",
        rep.views.len(),
        rep.detected_views,
        rep.mean_spread_mm,
        rep.mean_distance_to_previous_mm,
        rep.reprojection_px_detected,
        rep.reprojection_px_previous,
        rep.reprojection_jaw_px_detected,
        rep.reprojection_jaw_px_previous,
        rep.seconds
    );
    for l in 0..68 {
        println!(
            "  {l:2}: spread {:5.2} mm  to previous {:5.2} mm  jaw line {}",
            rep.spread_mm[l],
            rep.distance_to_previous_mm[l],
            emb.jaw_candidates.get(l).map_or(0, |v| v.len())
        );
    }
    let both = [
        (&model.landmarks, [1.0f32, 0.0, 0.0], [1.0f32, 0.5, 0.0], 4.5),
        (&emb, [0.0f32, 1.0, 0.0], [0.0f32, 0.9, 1.0], 3.0),
    ];
    let det_only = [(&emb, [0.0f32, 1.0, 0.0], [0.0f32, 0.9, 1.0], 3.0)];
    let prev_only = [(&model.landmarks, [1.0f32, 0.0, 0.0], [1.0f32, 0.5, 0.0], 3.0)];
    let sheet = hifihead_render::preview::contact_sheet(
        &[
            draw_embedding(&model, 0.0, &both, false, 1.0),
            draw_embedding(&model, 0.0, &det_only, true, 1.0),
            draw_embedding(&model, 30.0, &det_only, true, 1.0),
            draw_embedding(&model, 0.0, &prev_only, true, 1.0),
            draw_embedding(&model, 30.0, &prev_only, true, 1.0),
            draw_embedding(&model, -30.0, &det_only, true, 1.0),
        ],
        3,
        [0.0; 3],
    );
    hifihead_core::io::write_srgb(out.join("embedding.png"), &sheet).unwrap();
    let zoom = hifihead_render::preview::contact_sheet(
        &[draw_embedding(&model, 0.0, &both, false, 1.8), draw_embedding(&model, 0.0, &det_only, true, 1.8)],
        2,
        [0.0; 3],
    );
    hifihead_core::io::write_srgb(out.join("embedding_zoom.png"), &zoom).unwrap();
    // Detections on one frame: identity 1 at yaw 15°, pitch 0 (or the first view).
    let v =
        rep.views.iter().find(|v| v.identity == 1 && v.yaw_deg == 15.0 && v.pitch_deg == 0.0).unwrap_or(&rep.views[0]);
    let shape = model.shape(&model.sample_coefficients(opts.seed + v.identity as u64, opts.sigma));
    let so =
        hifihead_morph::SampleOptions { seed: opts.seed + v.identity as u64, sigma: opts.sigma, ..Default::default() };
    let s = opts.size as f64;
    let cam = Camera::new(opts.focal_px, opts.focal_px, (s - 1.0) / 2.0, (s - 1.0) / 2.0, opts.size, opts.size);
    let r = render_face(&model, &shape, model.sample_albedo(&so).as_ref(), &cam, v.camera_from_head).unwrap();
    let mut img = to_linear(&r.image);
    let [l, t, rr, b] = v.rect;
    for x in l..=rr {
        for y in [t, b] {
            disc(&mut img, x as f64, y as f64, 0.5, if v.detected { [0.0, 0.6, 1.0] } else { [1.0, 1.0, 0.0] });
        }
    }
    for y in t..=b {
        for x in [l, rr] {
            disc(&mut img, x as f64, y as f64, 0.5, if v.detected { [0.0, 0.6, 1.0] } else { [1.0, 1.0, 0.0] });
        }
    }
    for p in &v.points_2d {
        disc(&mut img, p[0] as f64, p[1] as f64, 1.5, [0.0, 1.0, 0.0]);
    }
    let big = img.resize_bilinear(2 * opts.size, 2 * opts.size);
    hifihead_core::io::write_srgb(out.join("detections.png"), &big).unwrap();
    println!("wrote {} ({:.1} s in all)", out.display(), t_load.elapsed().as_secs_f64());
}
