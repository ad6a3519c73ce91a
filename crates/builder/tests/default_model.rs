//! The default-model builder on the real anny assets (skipped locally when they are
//! absent, failing under CI=true), and the golden hash that ties [`BUILDER_VERSION`]
//! to the builder's output.
#![allow(clippy::unwrap_used)]

use hifihead_builder::{build_default_model, BuildOptions, BUILDER_VERSION};
use sha2::Digest;

/// sha256 of the saved bytes of `build_default_model(anny, &BuildOptions::quick(7))`
/// with the pinned assets, one row per [`BUILDER_VERSION`] and SIMD level
/// ([`simd_level`]: it picks the kernels of faer/gemm, which round differently), oldest
/// version first. When the builder's output changes, bump `BUILDER_VERSION` and append
/// a row for the level of the machine at hand (a machine of another level adds its own
/// row when it first runs the new version): never edit an old row.
const QUICK_BUILD_SHA256: &[(u32, &str, &str)] = &[
    (5, "avx512", "8d0e04082e46e6baa715b51382b452c07833c05648965dfc4f6be2c1a9186671"),
    (6, "avx512", "f7084fb024a999ff5a12409c88b16d74184a73115b01e7d4c01f553cbbadaef4"),
    (7, "avx512", "ed9c159903cd6b9b27ff901c75d6e33908c28ffb383413aa9cc3f637d1c4f159"),
    // The same code on x86-64 with AVX2 + FMA and no AVX-512 (stop 26's machine).
    (7, "avx2", "306f04a6d883ca7acf41c4a7d81891901030804fa3d9f41a31874a541335b4a9"),
];

/// The SIMD level that picks the numeric kernels: "avx512", "avx2" (with FMA) or
/// "other".
fn simd_level() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return "avx512";
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            return "avx2";
        }
    }
    "other"
}

fn sha256_hex(bytes: &[u8]) -> String {
    sha2::Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
fn golden_rows_are_well_formed() {
    assert!(QUICK_BUILD_SHA256.windows(2).all(|w| w[0].0 <= w[1].0), "versions must not decrease row by row");
    for (i, (v, level, h)) in QUICK_BUILD_SHA256.iter().enumerate() {
        assert!(h.len() == 64 && h.bytes().all(|b| b.is_ascii_hexdigit()), "row {v}: {h} is not a sha256");
        assert!(["avx512", "avx2", "other"].contains(level), "row {v}: unknown SIMD level {level}");
        assert!(
            !QUICK_BUILD_SHA256[..i].iter().any(|(w, l, _)| w == v && l == level),
            "two rows for version {v} at {level}"
        );
    }
    let (newest, _, _) = QUICK_BUILD_SHA256.last().unwrap();
    assert_eq!(
        *newest, BUILDER_VERSION,
        "BUILDER_VERSION is {BUILDER_VERSION} but the newest golden row of QUICK_BUILD_SHA256 is for version \
         {newest}: bump BUILDER_VERSION (crates/builder/src/default_model.rs) and append its golden row \
         (crates/builder/tests/default_model.rs) together"
    );
}

#[test]
fn quick_build_is_valid_and_deterministic() {
    let Some(a) = hifihead_assets::anny_data_or_skip() else { return };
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
    uv_layout_is_face_first(&m);
    // Capacity curves: finite, non-increasing.
    let r = hifihead_builder::capacity::eval_capacity(&m, &a, 6).unwrap();
    let aug: Vec<f64> = r.augmented_mm.iter().flatten().copied().collect();
    assert!(aug.len() >= 4 && aug.windows(2).all(|w| w[1] <= w[0] + 1e-9), "{aug:?}");
    let img = hifihead_builder::capacity::plot(&r);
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
    let scans = hifihead_builder::build_from_meshes_with(dir.path(), true, &params, Some(10)).unwrap();
    assert_eq!(scans.vertex_count(), m.vertex_count());
    assert!(scans.shape_components() >= 3 && scans.shape_plain.as_ref().unwrap().components() == 3);
    assert!(scans.source.describe().contains("4 registered meshes"));
    // Deterministic per seed: a second build writes the same bytes.
    let tmp = tempfile::tempdir().unwrap();
    m.save(&tmp.path().join("a.safetensors")).unwrap();
    build_default_model(&a, &BuildOptions::quick(7)).unwrap().save(&tmp.path().join("b.safetensors")).unwrap();
    let bytes = std::fs::read(tmp.path().join("a.safetensors")).unwrap();
    assert!(bytes == std::fs::read(tmp.path().join("b.safetensors")).unwrap(), "two quick builds differ");
    // The golden hash: cached default models are keyed by BUILDER_VERSION, so output
    // that changes without a version bump would let a stale cached model through.
    let sha = sha256_hex(&bytes);
    let level = simd_level();
    let Some((version, _, golden)) =
        QUICK_BUILD_SHA256.iter().rev().find(|(v, l, _)| *l == level && *v <= BUILDER_VERSION)
    else {
        eprintln!("no golden quick-build hash for SIMD level {level}: sha256 {sha} not compared");
        return;
    };
    if *version < BUILDER_VERSION && QUICK_BUILD_SHA256.iter().any(|(v, _, _)| *v == BUILDER_VERSION) {
        // The version was recorded on another level only: this level's row is due.
        panic!(
            "no golden quick-build hash for BUILDER_VERSION {BUILDER_VERSION} at SIMD level {level}: append \
             ({BUILDER_VERSION}, \"{level}\", \"{sha}\") to QUICK_BUILD_SHA256 (if the builder did not change \
             since the version's other rows)"
        );
    }
    assert!(
        sha == *golden && *version == BUILDER_VERSION,
        "the quick build's bytes changed: sha256 {sha}, golden {golden} (row for BUILDER_VERSION {version}, \
         the code says {BUILDER_VERSION}). The builder's output changed, so cached default models built by the \
         old code would go stale: bump BUILDER_VERSION in crates/builder/src/default_model.rs to {next} and \
         append ({next}, \"{level}\", \"{sha}\") to QUICK_BUILD_SHA256 in crates/builder/tests/default_model.rs, \
         together (this machine's SIMD level is {level}).",
        next = BUILDER_VERSION.max(*version) + 1
    );
    if let Ok(dir) = std::env::var("MORPH_DUMP") {
        std::fs::create_dir_all(&dir).unwrap();
        m.save(&std::path::Path::new(&dir).join("quick.safetensors")).unwrap();
    }
}

/// Issue 11 point 0: the face region holds ≥ 50 % of the UV square at ≥ 7 texels/mm
/// at 2048², nothing is folded, and no texel of a 1024² map is covered by two
/// triangles (charts do not overlap).
fn uv_layout_is_face_first(m: &hifihead_morph::MorphableModel) {
    let topo = &m.topology;
    let face = m.regions.get(hifihead_morph::model::region::FACE).unwrap();
    let keep: Vec<bool> = topo.triangles.iter().map(|t| t.iter().all(|&v| face.weights[v as usize] > 0.5)).collect();
    let s = hifihead_geometry::uv_layout::measure(&m.mean, &topo.triangles, &topo.uvs, &topo.uv_triangles, &keep);
    eprintln!("face UV: {s:?}, {:.2} texels/mm at 2048²", s.texels_per_mm(2048));
    assert!(s.area_fraction >= 0.5 && s.texels_per_mm(2048) >= 7.0, "{s:?}");
    assert!(s.angle_mean < 1.5 && s.density_p10 > 0.7 && s.density_p90 < 1.3, "{s:?}");
    let all = vec![true; topo.triangles.len()];
    let h = hifihead_geometry::uv_layout::measure(&m.mean, &topo.triangles, &topo.uvs, &topo.uv_triangles, &all);
    assert_eq!(h.flipped, 0, "{h:?}");
    let n = 1024usize;
    let mut owner = vec![u32::MAX; n * n];
    for (ti, t) in topo.uv_triangles.iter().enumerate() {
        let p: Vec<[f64; 2]> = t
            .iter()
            .map(|&i| [topo.uvs[i as usize][0] as f64 * n as f64, topo.uvs[i as usize][1] as f64 * n as f64])
            .collect();
        let den = (p[1][1] - p[2][1]) * (p[0][0] - p[2][0]) + (p[2][0] - p[1][0]) * (p[0][1] - p[2][1]);
        if den.abs() < 1e-12 {
            continue;
        }
        let x0 = p.iter().map(|q| q[0]).fold(f64::INFINITY, f64::min).floor().max(0.0) as usize;
        let x1 = (p.iter().map(|q| q[0]).fold(f64::NEG_INFINITY, f64::max).ceil() as usize).min(n - 1);
        let y0 = p.iter().map(|q| q[1]).fold(f64::INFINITY, f64::min).floor().max(0.0) as usize;
        let y1 = (p.iter().map(|q| q[1]).fold(f64::NEG_INFINITY, f64::max).ceil() as usize).min(n - 1);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let l0 = ((p[1][1] - p[2][1]) * (px - p[2][0]) + (p[2][0] - p[1][0]) * (py - p[2][1])) / den;
                let l1 = ((p[2][1] - p[0][1]) * (px - p[2][0]) + (p[0][0] - p[2][0]) * (py - p[2][1])) / den;
                // Strictly inside (texel centres on a shared edge belong to both).
                if l0 > 1e-6 && l1 > 1e-6 && l0 + l1 < 1.0 - 1e-6 {
                    let o = &mut owner[y * n + x];
                    assert!(*o == u32::MAX, "UV triangles {} and {ti} overlap at texel ({x}, {y})", *o);
                    *o = ti as u32;
                }
            }
        }
    }
}
