//! The demo end to end on a short capture, when the assets and the default model are
//! installed (`hifihead setup`); skipped with a message otherwise, and failing under
//! `CI=true` (`hifihead_assets::skip_or_fail`).

use hifihead_assets::{skip_or_fail, AssetStore};

#[test]
fn demo_runs_end_to_end_and_reports_measurements() {
    let store = match AssetStore::open(None) {
        Ok(s) => s,
        Err(e) => return skip_or_fail(format_args!("no asset home: {e}")),
    };
    let model = hifihead_builder::default_model_path(&store);
    if !store.is_installed() || !model.is_file() {
        return skip_or_fail(format_args!(
            "assets or default model {} not installed (run `hifihead setup`)",
            model.display()
        ));
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("demo");
    let mut inputs = hifihead_pipeline::demo::DemoInputs::new(&store, &model, &out);
    inputs.frames = 40;
    let report = hifihead_pipeline::demo::run_demo(&inputs).expect("demo");
    for f in [
        "report.json",
        "avatar.glb",
        "avatar.obj",
        "albedo.png",
        "preview.png",
        "eval_heatmap.png",
        "capture/capture.json",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let j = &report.json;
    assert_eq!(j["synth"]["frames"], 40);
    // The synthetic face is found in most frames and the landmarks land on it. Forty
    // frames sweep the whole head turn quickly, so this is a gross-failure bound (a
    // box on the wrong place is off by > 100 px on a face ~120 px wide); the 250-frame
    // demo measures ~14 px, reported in report.json.
    let lm = &j["landmarks"];
    assert!(lm["frames_with_face"].as_u64().unwrap_or(0) >= 30, "{lm}");
    assert!(lm["inner_mean_error_px"].as_f64().unwrap_or(f64::MAX) < 45.0, "{lm}");
    // The mean head is a few millimetres from a random subject: neither 0 nor absurd.
    let base_mm = j["baseline"]["eval"]["geometry"]["mean_mm"].as_f64().unwrap_or(f64::NAN);
    assert!(base_mm > 0.3 && base_mm < 10.0, "baseline error {base_mm} mm");
    // The fitted head beats it (40 frames still give front and side views).
    let mean_mm = j["eval"]["geometry"]["mean_mm"].as_f64().unwrap_or(f64::NAN);
    assert!(mean_mm < 0.6 * base_mm, "fitted {mean_mm} mm vs baseline {base_mm} mm");
    assert!(out.join("baseline/avatar.obj").is_file() && out.join("landmarks3d.json").is_file());
    assert!(out.join("debug/view_front.png").is_file());
    // The rig: the head carries the 52 ARKit blendshapes, and eyes and teeth are nodes.
    let scene = hifihead_export::read_scene(out.join("avatar.glb")).expect("avatar.glb");
    let head = scene.node("head").expect("a head node");
    assert_eq!(head.morph_targets.len(), 52);
    assert!(head.morph_targets.iter().any(|t| t.name == "jawOpen" && t.position_deltas.iter().any(|d| d[1] < -0.005)));
    for part in ["eye_left", "eye_right", "teeth_upper", "teeth_lower"] {
        assert!(scene.node(part).is_some(), "{part} missing");
    }
    assert!(out.join("debug/rig_expressions.png").is_file());
    // The texture stage: 2048² maps, the MTL naming them, the unwrap's debug pictures,
    // and its report section (the default method; some of the face seen).
    for f in ["normal.png", "avatar.mtl", "debug/texture_unwrap.png", "debug/texture_confidence.png"] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let albedo = hifihead_core::io::read_rgb8(out.join("albedo.png")).expect("albedo.png");
    assert_eq!(albedo.dims(), (2048, 2048));
    let tex = &j["build"]["texture"];
    assert_eq!(tex["method"], "full", "{tex}");
    assert_eq!(tex["output_size"], 2048, "{tex}");
    assert!(tex["mean_confidence"].as_f64().is_some_and(|c| c > 0.05 && c <= 1.0), "{tex}");
    assert!(j["build"]["timings_s"]["texture"].as_f64().is_some_and(|t| t > 0.0), "{}", j["build"]);
    // The same evaluation as `hifihead eval`: the fitted albedo against the subject's,
    // one UV layout, so a PSNR that is neither identical (> 100 dB) nor noise.
    let eval = &j["eval"];
    let psnr = eval["albedo"]["psnr_db"].as_f64().unwrap_or(f64::NAN);
    assert!(psnr > 12.0 && psnr < 100.0, "albedo PSNR {psnr}: {eval}");
    // And on the surface: the same maps compared where the two surfaces meet, within a
    // few dB of the texel-by-texel figure, nearly every face texel matched.
    let surface = eval["albedo"]["surface_psnr_db"].as_f64().unwrap_or(f64::NAN);
    assert!((surface - psnr).abs() < 5.0, "surface PSNR {surface} against {psnr}: {eval}");
    assert!(eval["albedo"]["surface_matched_fraction"].as_f64().is_some_and(|f| f > 0.9), "{eval}");
    assert_eq!(eval["heatmap"], "eval_heatmap.png");
    assert!(eval["geometry"]["regions"]["nose"].as_f64().is_some_and(|v| v > 0.0), "{eval}");
    assert!(j["build"]["optimize"]["loss_final"].as_f64() < j["build"]["optimize"]["loss_initial"].as_f64());
    // The output rule: OUT now exists, so a second run needs force.
    let again = hifihead_pipeline::demo::run_demo(&inputs).expect_err("existing OUT without force");
    assert!(again.is_usage(), "{again}");
    assert!(j["not_implemented"].as_array().is_some_and(|a| !a.is_empty()));
    // Nothing is left under a temporary name.
    let leftovers: Vec<_> = std::fs::read_dir(dir.path()).expect("read_dir").flatten().collect();
    assert_eq!(leftovers.len(), 1, "only OUT remains");
}
