//! `hifihead model info|sample|import-hifi3d|import-bfm` on the toy model and on
//! synthetic MAT fixtures written by our MAT writer. Runs the built binary.
#![allow(clippy::unwrap_used)]

use std::path::Path;
mod common;

use std::process::{Command, Output};

use common::{code, json};

use hifihead_morph::mat5::{write, MatArray, NumData};
use hifihead_morph::MorphableModel;

fn hifihead(args: &[&str], home: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hifihead")).args(args).env("HIFIHEAD_HOME", home).output().unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `model info` prints the cache key of a built model, and says when it is the key
/// of the current default model.
#[test]
fn info_prints_the_cache_key() {
    let dir = tempfile::tempdir().unwrap();
    let home = dir.path().join("home");
    let current = hifihead_builder::current_default_key();
    let keyed = dir.path().join("keyed.safetensors");
    let mut m = MorphableModel::toy();
    m.metadata = serde_json::json!({"cache_key": current.hex(), "builder_version": hifihead_builder::BUILDER_VERSION});
    m.save(&keyed).unwrap();
    let plain = dir.path().join("plain.safetensors");
    MorphableModel::toy().save(&plain).unwrap();

    let o = hifihead(&["model", "info", s(&keyed)], &home);
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains(&format!("cache key: {current} (the current default model)")), "{text}");
    let j = json(&hifihead(&["model", "info", s(&keyed), "--json"], &home));
    assert_eq!(j["cache_key"], current.hex());
    assert_eq!(j["builder_version"], hifihead_builder::BUILDER_VERSION);

    let o = hifihead(&["model", "info", s(&plain)], &home);
    assert!(String::from_utf8_lossy(&o.stdout).contains("cache key: none"), "{}", String::from_utf8_lossy(&o.stdout));
    let j = json(&hifihead(&["model", "info", s(&plain), "--json"], &home));
    assert!(j["cache_key"].is_null(), "{j}");
}

#[test]
fn info_and_sample_on_a_model_file() {
    let dir = tempfile::tempdir().unwrap();
    let home = dir.path().join("home");
    let model = dir.path().join("toy.safetensors");
    MorphableModel::toy().save(&model).unwrap();

    let o = hifihead(&["model", "info", s(&model), "--json"], &home);
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let j = json(&o);
    for key in [
        "name",
        "source",
        "vertices",
        "triangles",
        "shape_components",
        "albedo_components",
        "landmarks",
        "expressions",
        "regions",
        "uv_size",
    ] {
        assert!(j.get(key).is_some(), "model info lacks {key}: {j}");
    }
    assert_eq!(j["vertices"], 210);
    // The UV layout's figures (issue 11 point 0): the toy's UVs cover part of the square.
    let head = &j["uv_layout"]["head"];
    let frac = head["area_fraction"].as_f64().unwrap_or(f64::NAN);
    assert!(frac > 0.0 && frac <= 1.0, "{head}");
    assert!(head["texels_per_mm_2048"].as_f64().is_some_and(|t| t > 0.0), "{head}");
    assert!(head["angle_mean"].as_f64().is_some_and(|a| a >= 1.0), "{head}");
    assert_eq!(j["expressions"].as_array().unwrap().len(), 52);
    assert!(j["source"].as_str().unwrap().contains("MakeHuman"), "{}", j["source"]);
    let o = hifihead(&["model", "info", s(&model)], &home);
    assert!(String::from_utf8_lossy(&o.stdout).contains("210 vertices"));

    for ext in ["obj", "ply", "glb"] {
        let out = dir.path().join(format!("face.{ext}"));
        let o = hifihead(
            &[
                "model",
                "sample",
                "--model",
                s(&model),
                "--seed",
                "4",
                "--sigma",
                "2",
                "--expression",
                "jawOpen=0.5",
                "-o",
                s(&out),
                "--json",
            ],
            &home,
        );
        assert_eq!(code(&o), 0, "{ext}: {}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(json(&o)["vertices"], 210);
        let mesh = hifihead_export::read_mesh(&out).unwrap();
        assert_eq!(mesh.triangle_count(), MorphableModel::toy().triangle_count());
    }
    // The same seed gives the same file; the mean face is the mean.
    let a = dir.path().join("a.ply");
    let b = dir.path().join("b.ply");
    for p in [&a, &b] {
        assert_eq!(code(&hifihead(&["model", "sample", "--model", s(&model), "--seed", "9", "-o", s(p)], &home)), 0);
    }
    assert!(std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(), "sampling is not deterministic");
    let mean = dir.path().join("mean.obj");
    assert_eq!(code(&hifihead(&["model", "sample", "--model", s(&model), "--mean", "-o", s(&mean)], &home)), 0);

    // Bad usage: existing output, unknown expression, bad weight, unknown extension,
    // corrupt or missing model.
    let exists = hifihead(&["model", "sample", "--model", s(&model), "-o", s(&a)], &home);
    assert_eq!(code(&exists), 2);
    assert!(json(&hifihead(&["--json", "model", "sample", "--model", s(&model), "-o", s(&a)], &home))["error"]
        .as_str()
        .unwrap()
        .contains("--force"));
    let x_obj = dir.path().join("x.obj");
    let x_stl = dir.path().join("x.stl");
    for (args, says) in [
        (vec!["model", "sample", "--model", s(&model), "--expression", "smile=1", "-o", "/nonexistent/x.obj"], "smile"),
        (vec!["model", "sample", "--model", s(&model), "--expression", "jawOpen", "-o", s(&x_obj)], "NAME=WEIGHT"),
        (vec!["model", "sample", "--model", s(&model), "-o", s(&x_stl)], "x.stl"),
    ] {
        let mut args = args;
        args.push("--json");
        let o = hifihead(&args, &home);
        assert_eq!(code(&o), 2, "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        let msg = json(&o)["error"].as_str().unwrap().to_string();
        assert!(msg.contains(says), "{args:?}: {msg}");
    }
    assert!(!x_obj.exists() && !x_stl.exists());
    let bad = dir.path().join("bad.safetensors");
    std::fs::write(&bad, b"garbage garbage garbage").unwrap();
    let o = hifihead(&["model", "info", s(&bad), "--json"], &home);
    assert_eq!(code(&o), 2);
    assert!(json(&o)["error"].as_str().unwrap().contains("not a valid model file"));
    assert_eq!(code(&hifihead(&["model", "info", s(&dir.path().join("missing"))], &home)), 2);
}

fn col_major_f64(name: &str, rows: usize, cols: usize, row_major: &[f64]) -> MatArray {
    let mut cm = vec![0.0; rows * cols];
    for i in 0..rows {
        for j in 0..cols {
            cm[j * rows + i] = row_major[i * cols + j];
        }
    }
    MatArray::f64_matrix(name, rows, cols, cm)
}

#[test]
fn import_commands() {
    let dir = tempfile::tempdir().unwrap();
    let home = dir.path().join("home");
    let toy = MorphableModel::toy();
    let n = toy.vertex_count();
    let k = toy.shape.components();
    // HiFi3D layout: cm, K × 3N σ-scaled rows, 0-based int32 triangles, keypoints.
    let mu: Vec<f64> = toy.mean.iter().flatten().map(|&x| x as f64 * 100.0).collect();
    let mut rows = vec![0.0; k * 3 * n];
    for c in 0..k {
        for r in 0..3 * n {
            rows[c * 3 * n + r] = (toy.shape.basis[r * k + c] * toy.shape.sigma[c]) as f64 * 100.0;
        }
    }
    let t = toy.triangle_count();
    let tri_cm: Vec<i32> = (0..3).flat_map(|c| toy.topology.triangles.iter().map(move |tr| tr[c] as i32)).collect();
    let kp: Vec<i32> = (0..86).map(|i| (i % n) as i32).collect();
    let shape = dir.path().join("AI-NExT-Shape.mat");
    write(
        &shape,
        &[
            col_major_f64("mu_shape", 1, 3 * n, &mu),
            col_major_f64("basis_shape", k, 3 * n, &rows),
            MatArray::numeric("tri", vec![t, 3], NumData::I32(tri_cm)),
            MatArray::numeric("keypoints", vec![1, 86], NumData::I32(kp)),
        ],
        true,
    )
    .unwrap();
    let out = dir.path().join("hifi3d.safetensors");
    let o = hifihead(&["model", "import-hifi3d", "--shape", s(&shape), "-o", s(&out), "--json"], &home);
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let j = json(&o);
    assert_eq!(j["vertices"], n);
    assert_eq!(j["shape_components"], k);
    assert!(j["source"].as_str().unwrap().starts_with("imported: hifi3d"));
    let m = MorphableModel::load(&out).unwrap();
    assert!((m.mean[5][1] - toy.mean[5][1]).abs() < 1e-6);
    // Existing output needs --force; a broken input is bad usage.
    assert_eq!(code(&hifihead(&["model", "import-hifi3d", "--shape", s(&shape), "-o", s(&out)], &home)), 2);
    assert_eq!(code(&hifihead(&["model", "import-hifi3d", "--shape", s(&shape), "-o", s(&out), "--force"], &home)), 0);
    assert_eq!(code(&hifihead(&["model", "import-hifi3d", "--shape", s(&out), "-o", "/tmp/never.hhm"], &home)), 2);

    // BFM 2009 layout: mm, 3N × K unit columns, σ in mm, 1-based double triangles.
    let pc: Vec<f64> = toy.shape.basis.iter().map(|&x| x as f64).collect();
    let ev: Vec<f64> = toy.shape.sigma.iter().map(|&x| x as f64 * 1000.0).collect();
    let tl: Vec<f64> = toy.topology.triangles.iter().flat_map(|tr| tr.map(|i| i as f64 + 1.0)).collect();
    let bfm = dir.path().join("01_MorphableModel.mat");
    write(
        &bfm,
        &[
            col_major_f64("shapeMU", 3 * n, 1, &mu.iter().map(|x| x * 10.0).collect::<Vec<_>>()),
            col_major_f64("shapePC", 3 * n, k, &pc),
            col_major_f64("shapeEV", k, 1, &ev),
            col_major_f64("tl", t, 3, &tl),
        ],
        false,
    )
    .unwrap();
    let out = dir.path().join("bfm.safetensors");
    let o = hifihead(&["model", "import-bfm", s(&bfm), "-o", s(&out), "--json"], &home);
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(json(&o)["triangles"], t);
    let c = [1.0f32, -0.5, 0.2, 0.0, 2.0];
    let got = MorphableModel::load(&out).unwrap().shape(&c);
    let want = toy.shape(&c);
    assert!(got.iter().zip(&want).all(|(a, b)| (0..3).all(|i| (a[i] - b[i]).abs() < 1e-6)));
    assert_eq!(code(&hifihead(&["model", "import-bfm", s(&bfm), "--units", "furlong", "-o", "/tmp/x.hhm"], &home)), 2);
}

/// `model build-reflectance --dataset` on the toy model (16² UV regions): a label map
/// that is not the dataset's 512² is exit 2; bad datasets are exit 2 naming the file;
/// `model info` says when a model has no regional bases.
#[test]
fn build_reflectance_refuses_bad_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let home = dir.path().join("home");
    let toy = dir.path().join("toy.safetensors");
    MorphableModel::toy().save(&toy).unwrap();
    let data = dir.path().join("data");
    std::fs::create_dir_all(&data).unwrap();
    let out = dir.path().join("out.rpb.safetensors");
    let run = |args: &[&str]| hifihead(args, &home);
    let o = run(&["model", "build-reflectance", "--dataset", s(&data), "--model", s(&toy), "-o", s(&out)]);
    assert_eq!(code(&o), 2, "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("UV regions are 16²"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // A 512² label map: now the empty folder is the problem.
    let mut m = MorphableModel::toy();
    if let Some(uv) = m.regions.uv.as_mut() {
        uv.size = 512;
        uv.labels = (0..512 * 512).map(|t| ((t % 512) / 64) as u8).collect();
    }
    let big = dir.path().join("big.safetensors");
    m.save(&big).unwrap();
    let o = run(&["model", "build-reflectance", "--dataset", s(&data), "--model", s(&big), "-o", s(&out)]);
    assert_eq!(code(&o), 2);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no dataset maps") && err.contains("data"), "{err}");
    std::fs::write(data.join("a.albedo512.png"), b"x").unwrap();
    let o = run(&["model", "build-reflectance", "--dataset", s(&data), "--model", s(&big), "-o", s(&out)]);
    assert_eq!(code(&o), 2);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("a.albedo2048.png") && err.contains("missing"), "{err}");
    assert!(!out.exists());
    let o = run(&["model", "info", s(&toy)]);
    assert_eq!(code(&o), 0);
    assert!(String::from_utf8_lossy(&o.stdout).contains("regional pyramid bases: none"));
}
