//! The command-line contract of DESIGN §7: exit codes 0/1/2 and `--json` printing
//! exactly one JSON document on stdout. Runs the built binary; needs no network.
#![allow(clippy::unwrap_used)]

mod common;

use std::process::{Command, Output};

use common::{code, json};

fn hifihead(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hifihead")).args(args).output().unwrap()
}

#[test]
fn help_and_version_succeed() {
    let o = hifihead(&["--help"]);
    assert_eq!(code(&o), 0);
    let text = String::from_utf8_lossy(&o.stdout);
    for cmd in ["setup", "demo", "build", "synth", "eval", "landmarks", "select", "model", "render", "bench"] {
        assert!(text.contains(cmd), "--help lacks {cmd}");
    }
    assert_eq!(code(&hifihead(&["--version"])), 0);
    assert_eq!(code(&hifihead(&["model", "--help"])), 0);
}

#[test]
fn bad_usage_exits_2() {
    for args in [
        &[][..],
        &["bogus"],
        &["setup", "--bogus-flag"],
        &["build"],
        &["build", "capture-only"],
        &["bench", "--suite", "medium"],
        &["model"],
        &["render"],
    ] {
        let o = hifihead(args);
        assert_eq!(code(&o), 2, "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        assert!(o.stdout.is_empty(), "{args:?} printed on stdout without --json");
    }
}

#[test]
fn bad_usage_with_json_prints_one_error_document() {
    for args in [&["--json", "bogus"][..], &["bench", "--json", "--suite", "medium"], &["build", "--json"]] {
        let o = hifihead(args);
        assert_eq!(code(&o), 2, "{args:?}");
        let doc = json(&o);
        assert_eq!(doc["exit_code"], 2);
        assert!(doc["error"].is_string());
    }
}

#[test]
fn unreadable_input_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing");
    let out = dir.path().join("out");
    let (m, o) = (missing.to_str().unwrap(), out.to_str().unwrap());
    for args in [&["build", m, "-o", o][..], &["select", m], &["--json", "select", m]] {
        let r = hifihead(args);
        assert_eq!(code(&r), 2, "{args:?}");
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert!(stderr.contains("missing"), "{args:?}: message names the file: {stderr}");
        if args.contains(&"--json") {
            assert_eq!(json(&r)["exit_code"], 2);
        }
    }
}

#[test]
fn existing_output_needs_force() {
    // The one output rule: an OUT holding something (here one file) is refused with
    // exit 2 and the advice, before any work starts (demo would run setup first).
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("keep.txt"), b"mine").unwrap();
    let out = dir.path().to_str().unwrap();
    let cap = tempfile::tempdir().unwrap();
    let cap = cap.path().to_str().unwrap();
    for args in [
        &["--json", "demo", "-o", out][..],
        &["--json", "synth", "-o", out, "--model", "/nonexistent/model.safetensors"],
        &["--json", "build", cap, "-o", out],
        &["--json", "model", "build", "--meshes", cap, "-o", out],
    ] {
        let o = hifihead(args);
        assert_eq!(code(&o), 2, "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        let msg = json(&o)["error"].as_str().unwrap().to_string();
        assert!(msg.contains("--force") && msg.contains(out), "{args:?}: {msg}");
    }
    assert_eq!(std::fs::read(dir.path().join("keep.txt")).unwrap(), b"mine", "OUT is untouched");
}

#[test]
fn eval_exit_codes() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing");
    let m = missing.to_str().unwrap();
    // Unreadable ground truth or result: exit 2, naming the path.
    let o = hifihead(&["--json", "eval", m, "--gt", m]);
    assert_eq!(code(&o), 2, "{}", String::from_utf8_lossy(&o.stderr));
    let msg = json(&o)["error"].as_str().unwrap().to_string();
    assert!(msg.contains("ground truth") && msg.contains("missing"), "{msg}");
    // A readable ground truth whose result folder holds no mesh: exit 2 too.
    let cap = dir.path().join("cap");
    let w = hifihead_capture::gt::GroundTruthWriter::create(&cap).unwrap();
    let tri = hifihead_core::TriMesh::new(vec![[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.05, 0.0]], vec![[0, 1, 2]]);
    w.write_mesh(&tri).unwrap();
    w.write_face_mask(&[0, 1, 2]).unwrap();
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let o = hifihead(&["--json", "eval", empty.to_str().unwrap(), "--gt", cap.to_str().unwrap()]);
    assert_eq!(code(&o), 2);
    assert!(json(&o)["error"].as_str().unwrap().contains("avatar.obj"));
    // The mesh against itself: exit 0, the eval document with numbers in it.
    let mesh = cap.join("gt/mesh.obj");
    let o = hifihead(&["--json", "eval", mesh.to_str().unwrap(), "--gt", cap.to_str().unwrap()]);
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let doc = json(&o);
    assert!(doc["geometry"]["mean_mm"].as_f64().unwrap() < 1e-3, "{doc}");
    assert_eq!(doc["geometry"]["points"], 3);
    assert!(doc["geometry"]["area_weighted_mean_mm"].as_f64().unwrap() < 1e-3, "{doc}");
    assert!(doc["geometry"]["reverse"]["mean_mm"].as_f64().unwrap() < 1e-3, "{doc}");
    assert_eq!(doc["geometry"]["reverse"]["points"], 3);
    assert!(doc["heatmap"].as_str().is_some_and(|p| std::path::Path::new(p).is_file()), "{doc}");
}

#[test]
fn eval_refuses_a_capture_as_the_result() {
    // Today's trap: the capture itself as RESULT would score its own ground truth (0 mm).
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("cap");
    let w = hifihead_capture::gt::GroundTruthWriter::create(&cap).unwrap();
    let tri = hifihead_core::TriMesh::new(vec![[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.05, 0.0]], vec![[0, 1, 2]]);
    w.write_mesh(&tri).unwrap();
    w.write_face_mask(&[0, 1, 2]).unwrap();
    std::fs::write(cap.join("capture.json"), b"{}").unwrap();
    let c = cap.to_str().unwrap();
    let o = hifihead(&["--json", "eval", c, "--gt", c]);
    assert_eq!(code(&o), 2, "{}", String::from_utf8_lossy(&o.stderr));
    let msg = json(&o)["error"].as_str().unwrap().to_string();
    assert!(msg.contains(c) && msg.contains("capture folder") && msg.contains("a result is"), "{msg}");
    assert!(!cap.join("eval_heatmap.png").exists(), "nothing is written");
    // Text mode: the same exit code, the message on stderr.
    let o = hifihead(&["eval", c, "--gt", c]);
    assert_eq!(code(&o), 2);
    assert!(String::from_utf8_lossy(&o.stderr).contains("capture folder"));
}

#[test]
fn synth_bad_options_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("toy.safetensors");
    hifihead_morph::MorphableModel::toy().save(&model).unwrap();
    let out = dir.path().join("cap");
    let (m, o) = (model.to_str().unwrap(), out.to_str().unwrap());
    for args in [
        &["--json", "synth", "-o", o, "--model", m, "--frames", "0"][..],
        &["--json", "synth", "-o", o, "--model", m, "--resolution", "8x8"],
    ] {
        let r = hifihead(args);
        assert_eq!(code(&r), 2, "{args:?}: {}", String::from_utf8_lossy(&r.stderr));
        assert!(json(&r)["error"].as_str().unwrap().contains("invalid options"), "{args:?}");
    }
    assert!(!out.exists(), "nothing written, not even a temporary folder");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    // A good run writes OUT in one piece.
    let r = hifihead(&["--json", "synth", "-o", o, "--model", m, "--frames", "2", "--resolution", "48x36"]);
    assert_eq!(code(&r), 0, "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(json(&r)["frames"], 2);
    assert!(out.join("capture.json").is_file() && out.join("gt/mesh.obj").is_file());
}

#[test]
fn synth_mesh_that_cannot_be_oriented_exits_2_with_the_flags() {
    let dir = tempfile::tempdir().unwrap();
    // A sphere: no plane of symmetry stands out, no nose.
    let mut obj = String::new();
    let (n_lat, n_lon) = (12usize, 24usize);
    for j in 0..=n_lat {
        let th = std::f64::consts::PI * j as f64 / n_lat as f64;
        for i in 0..n_lon {
            let ph = std::f64::consts::TAU * i as f64 / n_lon as f64;
            obj += &format!("v {} {} {}\n", 0.1 * th.sin() * ph.cos(), 0.1 * th.cos(), 0.1 * th.sin() * ph.sin());
        }
    }
    for j in 0..n_lat {
        for i in 0..n_lon {
            let (a, b) = (j * n_lon + i + 1, j * n_lon + (i + 1) % n_lon + 1);
            obj += &format!("f {a} {} {b}\nf {b} {} {}\n", a + n_lon, a + n_lon, b + n_lon);
        }
    }
    let mesh = dir.path().join("ball.obj");
    std::fs::write(&mesh, obj).unwrap();
    let out = dir.path().join("cap");
    let (m, o) = (mesh.to_str().unwrap(), out.to_str().unwrap());
    let r = hifihead(&["--json", "synth", "-o", o, "--subject", m, "--frames", "2", "--resolution", "48x36"]);
    assert_eq!(code(&r), 2, "{}", String::from_utf8_lossy(&r.stderr));
    let err = json(&r)["error"].as_str().unwrap().to_string();
    assert!(err.contains("cannot orient") && err.contains("--up") && err.contains("--forward"), "{err}");
    assert!(!out.exists());
    // Bad flag values are usage errors; given axes and unit, the sphere renders.
    let bad = hifihead(&["--json", "synth", "-o", o, "--subject", m, "--up", "w"]);
    assert_eq!(code(&bad), 2);
    let r = hifihead(&[
        "--json",
        "synth",
        "-o",
        o,
        "--subject",
        m,
        "--frames",
        "2",
        "--resolution",
        "48x36",
        "--up",
        "+y",
        "--forward",
        "-z",
        "--unit",
        "m",
    ]);
    assert_eq!(code(&r), 0, "{}", String::from_utf8_lossy(&r.stderr));
    let subject = std::fs::read_to_string(out.join("gt/subject.json")).unwrap();
    assert!(subject.contains("given by --unit") && subject.contains("given by --up/--forward"), "{subject}");
}

#[test]
fn bench_refuses_bad_options_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    let out = out.to_str().unwrap();
    for (args, says) in [
        (vec!["--json", "bench", "-o", out, "--variants", "full,bogus"], "unknown variant"),
        (vec!["--json", "bench", "-o", out, "--mesh", "/nonexistent/head.obj"], "head.obj"),
    ] {
        let o = hifihead(&args);
        assert_eq!(code(&o), 2, "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        let msg = json(&o)["error"].as_str().unwrap().to_string();
        assert!(msg.contains(says), "{args:?}: {msg}");
    }
    assert!(!std::path::Path::new(out).exists(), "nothing is written for bad options");
}

#[test]
fn build_refuses_bad_input_with_exit_2() {
    // An empty folder is no capture; bad options are refused before any work starts.
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("empty");
    std::fs::create_dir(&cap).unwrap();
    let cap = cap.to_str().unwrap();
    let out = dir.path().join("out");
    let out = out.to_str().unwrap();
    for (args, says) in [
        (vec!["--json", "build", cap, "-o", out], "cannot read capture"),
        (vec!["--json", "build", cap, "-o", out, "--losses", "reg"], "no data term"),
        (vec!["--json", "build", cap, "-o", out, "--losses", "rgb,bogus"], "unknown loss"),
        (vec!["--json", "build", cap, "-o", out, "--refine", "x"], "--refine"),
        (vec!["--json", "build", cap, "-o", out, "--views", "0"], "--views"),
        (vec!["--json", "build", cap, "-o", out, "--hair", "mohawk"], "--hair"),
        (vec!["--json", "build", cap, "-o", out, "--texture", "best"], "--texture: unknown method \"best\""),
    ] {
        let o = hifihead(&args);
        assert_eq!(code(&o), 2, "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        let msg = json(&o)["error"].as_str().unwrap().to_string();
        assert!(msg.contains(says), "{args:?}: {msg}");
    }
    assert!(!std::path::Path::new(out).exists(), "nothing is written for bad input");
}

#[test]
fn setup_without_pip_fails_with_advice() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_hifihead"))
        .args(["--json", "setup"])
        .env("HIFIHEAD_HOME", dir.path().join("home"))
        .env("PATH", dir.path())
        .env_remove("HIFIHEAD_PIP")
        .output()
        .unwrap();
    assert_eq!(code(&o), 1);
    let doc = json(&o);
    let msg = doc["error"].as_str().unwrap();
    assert!(msg.contains("pip not found") && msg.contains("apt-get install python3-pip"), "{msg}");
}

/// With the assets installed (CI runs `hifihead setup` first), a second setup is a
/// no-op that prints the manifest document.
#[test]
fn setup_json_shape_when_installed() {
    let store = hifihead_assets::AssetStore::open(None).unwrap();
    if !store.is_installed() || !hifihead_builder::default_model_path(&store).exists() {
        hifihead_assets::skip_or_fail(format_args!(
            "assets or default model not installed in {} (run `hifihead setup`)",
            store.home().display()
        ));
        return;
    }
    let t = std::time::Instant::now();
    let o = hifihead(&["--json", "--home", store.home().to_str().unwrap(), "setup"]);
    let secs = t.elapsed().as_secs_f64();
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let doc = json(&o);
    assert!(doc["home"].is_string());
    for name in ["face_recognition_models", "anny"] {
        let a = &doc["assets"][name];
        assert!(a["version"].is_string() && a["sha256"].is_string() && a["files"].is_array(), "{name}: {a}");
    }
    assert_eq!(doc["fetched"], serde_json::json!([]));
    assert_eq!(doc["default_model"]["built"], false);
    assert_eq!(doc["default_model"]["cache_key"], hifihead_builder::current_default_key().hex());
    assert!(doc["default_model"]["removed"].is_array(), "{}", doc["default_model"]);
    assert!(secs < 1.0, "cached setup took {secs} s");
}
