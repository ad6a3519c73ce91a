//! The automatic landmark embedding on the current cached default model (the one
//! `hifihead setup` builds, found through its cache key). Locally the tests skip when
//! the model or the dlib files are absent; under CI=true they fail.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use hifihead_assets::{dlib_model_or_skip, skip_or_fail, AssetStore, DlibModel};
use hifihead_builder::embedding_auto::{detect_embedding, AutoEmbeddingOptions, AutoEmbeddingReport};
use hifihead_face::{detect::FaceDetector, shape::ShapePredictor};
use hifihead_morph::{LandmarkEmbedding, LandmarkProvenance, MorphableModel};

fn setup() -> Option<(MorphableModel, FaceDetector, ShapePredictor)> {
    let store = AssetStore::open(None).expect("asset home");
    let path = hifihead_builder::default_model_path(&store);
    if !path.exists() {
        skip_or_fail(format_args!("the current default model {} is not built; run `hifihead setup`", path.display()));
        return None;
    }
    let model = MorphableModel::load(&path).expect("the current default model loads");
    assert_eq!(
        model.metadata["cache_key"],
        hifihead_builder::current_default_key().hex(),
        "{} holds another key",
        path.display()
    );
    let det = dlib_model_or_skip(DlibModel::FaceDetector)?;
    let sp = dlib_model_or_skip(DlibModel::Landmarks68)?;
    Some((model, FaceDetector::open(det).unwrap(), ShapePredictor::open(sp).unwrap()))
}

/// Runs the embedding with `opts` and checks that it is sane; returns the model (with
/// its shipped embedding), the fresh one and the report.
fn check(
    opts: &AutoEmbeddingOptions,
    max_spread_mm: f32,
) -> Option<(MorphableModel, LandmarkEmbedding, AutoEmbeddingReport)> {
    let (model, det, sp) = setup()?;
    let (emb, rep) = detect_embedding(&model, &det, &sp, opts).unwrap();
    eprintln!(
        "{} views ({} detected): spread {:.2} mm, to the model's embedding {:.2} mm, reprojection {:.2} px (model's {:.2}), {:.1} s",
        rep.views.len(),
        rep.detected_views,
        rep.mean_spread_mm,
        rep.mean_distance_to_previous_mm,
        rep.reprojection_px_detected,
        rep.reprojection_px_previous,
        rep.seconds
    );
    assert!(rep.detected_views * 2 >= rep.views.len(), "detector found too few faces");
    assert_sane(&model, &emb);
    assert!(rep.mean_spread_mm < max_spread_mm, "views disagree: {:.2} mm", rep.mean_spread_mm);
    assert!(rep.reprojection_px_detected.is_finite());
    assert_eq!(rep.summary_json()["views"], rep.views.len());
    Some((model, emb, rep))
}

/// A detected 68-point embedding that makes sense on the model's (symmetric) mean head.
fn assert_sane(model: &MorphableModel, emb: &LandmarkEmbedding) {
    assert_eq!(emb.provenance, LandmarkProvenance::DetectorVoted);
    assert_eq!(emb.points.len(), 68);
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
}

/// The bounded form of the full check, for CI in the dev profile (about 6 s here):
/// the shipped embedding (90 views, voted) passes the sanity checks, and agrees with
/// fresh detections on 10 of the 90 views (the mean head and one identity, the 5 yaws
/// at pitch 0): the fresh points 17–67 lie within STATED_TOLERANCE_MM (2 mm) of the
/// shipped ones on average and within 3× that each (measured: 1.0 mm / 3.8 mm), and
/// the shipped embedding reprojects onto the fresh detections about as well as the
/// fresh embedding does (at most 1.5 px worse on average; measured: 0.35 px better).
#[test]
fn shipped_embedding_agrees_with_fresh_detections() {
    const STATED_TOLERANCE_MM: f32 = 2.0;
    let opts = AutoEmbeddingOptions {
        yaws_deg: vec![-30.0, -15.0, 0.0, 15.0, 30.0],
        pitches_deg: vec![0.0],
        identities: 1,
        ..AutoEmbeddingOptions::default()
    };
    let t = std::time::Instant::now();
    let Some((model, _fresh, rep)) = check(&opts, 10.0) else { return };
    assert_eq!(rep.views.len(), 10);
    assert_eq!(
        model.landmarks.provenance,
        LandmarkProvenance::DetectorVoted,
        "the shipped embedding is the detected one"
    );
    // `distance_to_previous_mm`: fresh point to the model's current (shipped) point.
    let inner = &rep.distance_to_previous_mm[17..68];
    let mean = inner.iter().sum::<f32>() / inner.len() as f32;
    let (worst, at) = inner.iter().enumerate().fold((0.0f32, 0), |b, (i, &d)| if d > b.0 { (d, i + 17) } else { b });
    eprintln!(
        "bounded check: {} views in {:.1} s; shipped vs fresh 17-67 mean {mean:.2} mm, worst {worst:.2} mm (point {at}); \
         reprojection shipped {:.2} px, fresh {:.2} px",
        rep.views.len(),
        t.elapsed().as_secs_f64(),
        rep.reprojection_px_previous,
        rep.reprojection_px_detected
    );
    assert!(mean < STATED_TOLERANCE_MM, "shipped and fresh embeddings differ by {mean:.2} mm on average (17-67)");
    assert!(worst < 3.0 * STATED_TOLERANCE_MM, "point {at}: shipped and fresh differ by {worst:.2} mm");
    assert!(
        rep.reprojection_px_previous <= rep.reprojection_px_detected + 1.5,
        "the shipped embedding reprojects {:.2} px from the fresh detections, the fresh one {:.2} px",
        rep.reprojection_px_previous,
        rep.reprojection_px_detected
    );
}

/// The default procedure (90 views) that produced the shipped embedding: about
/// 10–20 s in release, much more in dev (the bounded test above runs in CI).
#[test]
#[ignore = "90 renders + detections: slow in the dev profile (run with --release)"]
fn detected_embedding_is_sane_full() {
    // Skipped (locally) or checked inside `check`.
    let _ = check(&AutoEmbeddingOptions::default(), 12.0);
}
