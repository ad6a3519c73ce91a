//! The default-model builder on the real anny assets (skipped when absent).
#![allow(clippy::unwrap_used)]

use hifihead_morph::default_model::{build_default_model, BuildOptions};

fn anny() -> Option<std::path::PathBuf> {
    if let Ok(p) = std::env::var("HIFIHEAD_ANNY_DATA") {
        return Some(p.into());
    }
    let p = hifihead_assets::anny_data_or_skip();
    if p.is_none() {
        eprintln!("SKIP: anny assets not installed (run `hifihead setup`)");
    }
    p
}

#[test]
fn quick_build_is_valid_and_deterministic() {
    let Some(a) = anny() else { return };
    let t = std::time::Instant::now();
    let m = build_default_model(&a, &BuildOptions::quick(7)).unwrap();
    eprintln!("quick build {:.1} s", t.elapsed().as_secs_f64());
    m.validate().unwrap();
    assert!(m.vertex_count() >= 15_000, "{}", m.vertex_count());
    assert_eq!(m.expressions.len(), 52);
    assert!(m.shape.components() > 5);
    assert!(m.albedo.as_ref().unwrap().synthetic);
    // Head-frame axes: the nose tip (landmark 30) is the front-most, at x = 0.
    let tip = m.landmarks.points[30].eval(&m.mean);
    assert!(tip[0].abs() < 1e-3 && tip[2] > 0.05, "{tip:?}");
    let le = m.accessories.left_eye.unwrap();
    assert!(le.centre[0] > 0.0 && (0.008..0.02).contains(&le.radius), "{le:?}");
    // Head height is plausible in metres.
    let ys: Vec<f32> = m.mean.iter().map(|p| p[1]).collect();
    let h = ys.iter().copied().fold(f32::NEG_INFINITY, f32::max) - ys.iter().copied().fold(f32::INFINITY, f32::min);
    assert!((0.2..0.45).contains(&h), "head height {h}");
    eprintln!("{}", serde_json::to_string_pretty(&m.metadata).unwrap());
    // Capacity curves: finite, non-increasing.
    let r = hifihead_morph::capacity::eval_capacity(&m, &a, 6).unwrap();
    let aug: Vec<f64> = r.augmented_mm.iter().flatten().copied().collect();
    assert!(aug.len() >= 4 && aug.windows(2).all(|w| w[1] <= w[0] + 1e-9), "{aug:?}");
    let img = hifihead_morph::capacity::plot(&r);
    assert_eq!(img.dims(), (800, 500));
    // `model build --meshes`: the same code path on registered meshes.
    let dir = tempfile::tempdir().unwrap();
    for seed in 0..4u64 {
        let mesh = m.to_trimesh(&m.shape(&m.sample_coefficients(seed, 1.0)));
        hifihead_export::write_mesh(dir.path().join(format!("s{seed}.ply")), &mesh).unwrap();
    }
    let params = hifihead_morph::pca::Algorithm1Params {
        n: 20,
        m: 3,
        max_working: 20,
        working_samples: 20,
        max_outer: Some(2),
        ..Default::default()
    };
    let scans = hifihead_morph::default_model::build_from_meshes_with(dir.path(), true, &params, Some(10)).unwrap();
    assert_eq!(scans.vertex_count(), m.vertex_count());
    assert!(scans.shape_components() >= 3 && scans.shape_plain.as_ref().unwrap().components() == 3);
    assert!(scans.source.describe().contains("4 registered meshes"));
    // Deterministic per seed: a second build writes the same bytes.
    let tmp = tempfile::tempdir().unwrap();
    m.save(&tmp.path().join("a.safetensors")).unwrap();
    build_default_model(&a, &BuildOptions::quick(7)).unwrap().save(&tmp.path().join("b.safetensors")).unwrap();
    assert_eq!(
        std::fs::read(tmp.path().join("a.safetensors")).unwrap(),
        std::fs::read(tmp.path().join("b.safetensors")).unwrap()
    );
    if let Ok(dir) = std::env::var("MORPH_DUMP") {
        std::fs::create_dir_all(&dir).unwrap();
        m.save(&std::path::Path::new(&dir).join("quick.safetensors")).unwrap();
    }
}
