//! The automatic landmark embedding on the cached default model (skipped when the
//! model or the dlib files are absent).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use hifihead_assets::{dlib_model_or_skip, AssetStore, DlibModel};
use hifihead_face::{detect::FaceDetector, shape::ShapePredictor};
use hifihead_morph::embedding_auto::{detect_embedding, AutoEmbeddingOptions};
use hifihead_morph::{LandmarkProvenance, MorphableModel};

fn setup() -> Option<(MorphableModel, FaceDetector, ShapePredictor)> {
    let store = AssetStore::open(None).ok()?;
    let mut path = hifihead_morph::default_model::default_model_path(&store);
    if !path.exists() {
        // Any other cached default model (an older version or seed) will do for a sanity check.
        let dir = path.parent()?.to_path_buf();
        let mut others: Vec<std::path::PathBuf> = std::fs::read_dir(&dir)
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("default-v")))
            .filter(|p| p.extension().is_some_and(|e| e == "safetensors"))
            .collect();
        others.sort();
        let Some(other) = others.pop() else {
            eprintln!("skipping: default model not built ({}); run `hifihead model build-default`", path.display());
            return None;
        };
        eprintln!("default model {} not built; using {}", path.display(), other.display());
        path = other;
    }
    let Ok(model) = MorphableModel::load(&path) else {
        eprintln!("skipping: {} does not load with this build", path.display());
        return None;
    };
    let det = dlib_model_or_skip(DlibModel::FaceDetector)?;
    let sp = dlib_model_or_skip(DlibModel::Landmarks68)?;
    Some((model, FaceDetector::open(det).unwrap(), ShapePredictor::open(sp).unwrap()))
}

fn check(opts: &AutoEmbeddingOptions, max_spread_mm: f32) {
    let Some((model, det, sp)) = setup() else { return };
    let (emb, rep) = detect_embedding(&model, &det, &sp, opts).unwrap();
    eprintln!(
        "{} views ({} detected): spread {:.2} mm, to hand-picked {:.2} mm, reprojection {:.2} px (hand-picked {:.2}), {:.1} s",
        rep.views.len(),
        rep.detected_views,
        rep.mean_spread_mm,
        rep.mean_distance_to_previous_mm,
        rep.reprojection_px_detected,
        rep.reprojection_px_previous,
        rep.seconds
    );
    assert_eq!(emb.provenance, LandmarkProvenance::DetectorVoted);
    assert_eq!(emb.points.len(), 68);
    assert!(rep.detected_views * 2 >= rep.views.len(), "detector found too few faces");
    let mean: Vec<[f32; 3]> = model.mean.to_vec();
    let p: Vec<[f32; 3]> = emb.points.iter().map(|s| s.eval(&mean)).collect();
    // Left/right symmetry on the (symmetric) mean head: iBUG mirror pairs.
    let pairs = [(36, 45), (39, 42), (37, 44), (31, 35), (48, 54), (17, 26), (21, 22), (3, 13), (0, 16)];
    for (a, b) in pairs {
        let (pa, pb) = (p[a], p[b]);
        assert!(pa[0] < 0.0 && pb[0] > 0.0, "{a} must be on the subject's right (−X), {b} on the left: {pa:?} {pb:?}");
        // Jaw points lie near the silhouette, where depth is ill-defined: compare x, y.
        let dz = if a < 17 { 0.0 } else { pa[2] - pb[2] };
        let asym = ((pa[0] + pb[0]).powi(2) + (pa[1] - pb[1]).powi(2) + dz * dz).sqrt();
        eprintln!("pair {a}/{b}: asymmetry {:.1} mm (3D {:.1} mm)", asym * 1000.0, {
            let d = [pa[0] + pb[0], pa[1] - pb[1], pa[2] - pb[2]];
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() * 1000.0
        });
        assert!(asym < 0.012, "pair {a}/{b} asymmetric by {:.1} mm", asym * 1000.0);
    }
    // Eyes above the mouth, brows above the eyes, chin lowest.
    let max_y = |r: std::ops::Range<usize>| r.map(|i| p[i][1]).fold(f32::MIN, f32::max);
    let min_y = |r: std::ops::Range<usize>| r.map(|i| p[i][1]).fold(f32::MAX, f32::min);
    assert!(min_y(36..48) > max_y(48..68), "eye points must lie above the mouth points");
    assert!(min_y(17..27) > max_y(36..48) - 0.004, "brows must lie above the eyes");
    assert!(p[8][1] < min_y(17..68), "the chin must be below every inner point");
    // Nose tip most forward of the inner points.
    for (i, q) in p.iter().enumerate().skip(17) {
        assert!(i == 30 || q[2] <= p[30][2] + 0.002, "point {i} ({:?}) in front of the nose tip {:?}", q, p[30]);
    }
    // Jaw candidate lines for 0–16 except the chin.
    for l in (0..17).filter(|&l| l != 8) {
        assert!(emb.jaw_candidates[l].len() >= 2, "jaw {l}: no candidate line");
    }
    assert!(rep.mean_spread_mm < max_spread_mm, "views disagree: {:.2} mm", rep.mean_spread_mm);
    assert!(rep.reprojection_px_detected.is_finite());
    assert_eq!(rep.summary_json()["views"], rep.views.len());
}

/// Three views of the mean head: quick enough for the dev profile.
#[test]
fn detected_embedding_is_sane_on_three_views() {
    let opts = AutoEmbeddingOptions {
        yaws_deg: vec![-20.0, 0.0, 20.0],
        pitches_deg: vec![0.0],
        identities: 0,
        ..AutoEmbeddingOptions::default()
    };
    check(&opts, 10.0);
}

/// The default procedure (90 views): about 10–20 s in release, much more in dev.
#[test]
#[ignore = "90 renders + detections: slow in the dev profile (run with --release)"]
fn detected_embedding_is_sane_full() {
    check(&AutoEmbeddingOptions::default(), 12.0);
}
