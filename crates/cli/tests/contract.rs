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
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let o = hifihead(&["--json", "demo", "-o", out]);
    assert_eq!(code(&o), 2);
    assert!(json(&o)["error"].as_str().unwrap().contains("--force"));
}

#[test]
fn unbuilt_stages_exit_1_and_say_so() {
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().to_str().unwrap();
    let out = dir.path().join("out");
    for args in [&["--json", "bench"][..], &["--json", "build", cap, "-o", out.to_str().unwrap()]] {
        let o = hifihead(args);
        let c = code(&o);
        if c == 1 {
            let doc = json(&o);
            assert_eq!(doc["exit_code"], 1);
            assert!(doc["error"].as_str().unwrap().contains("not implemented yet"), "{doc}");
        } else {
            // Once a stage exists this test no longer applies to it.
            assert_ne!(c, 101, "{args:?} panicked");
        }
    }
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
    if !store.is_installed() || !hifihead_morph::default_model::default_model_path(&store).exists() {
        eprintln!(
            "skipping: assets or default model not installed in {} (run `hifihead setup`)",
            store.home().display()
        );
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
    assert!(secs < 1.0, "cached setup took {secs} s");
}
