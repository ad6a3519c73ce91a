//! `hifihead animate` (issue 12): an ARKit recording becomes a glTF animation of an
//! avatar's morph-target weights; malformed recordings exit 2 naming the line.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{code, json};
use hifihead_core::TriMesh;
use hifihead_export::{MorphTarget, Node, Scene};

fn hifihead(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hifihead")).args(args).output().unwrap()
}

fn sample_csv() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../rig/tests/data/arkit_sample.csv")
}

/// A tetrahedron "head" with jawOpen and eyeBlinkLeft, and a node without targets.
fn avatar(dir: &Path) -> PathBuf {
    let mut mesh = TriMesh::new(
        vec![[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]],
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    );
    mesh.compute_normals();
    let target = |name: &str, dy: f32| MorphTarget {
        name: name.into(),
        position_deltas: vec![[0.0, dy, 0.0]; 4],
        normal_deltas: Vec::new(),
    };
    let mut head = Node::new("head", mesh.clone());
    head.morph_targets = vec![target("jawOpen", -0.01), target("eyeBlinkLeft", 0.002), target("notArkit", 0.5)];
    let path = dir.join("avatar.glb");
    hifihead_export::write_scene(
        &path,
        &Scene { nodes: vec![head, Node::new("eye_left", mesh)], ..Default::default() },
    )
    .unwrap();
    path
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn animates_an_avatar_from_a_live_link_face_csv() {
    let dir = tempfile::tempdir().unwrap();
    let glb = avatar(dir.path());
    let out = dir.path().join("anim.glb");
    let o = hifihead(&["--json", "animate", s(&glb), "--arkit", s(&sample_csv()), "-o", s(&out)]);
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let doc = json(&o);
    assert_eq!(doc["keys"], 121);
    assert!(doc["warnings"].to_string().contains("HeadYaw"), "{doc}");
    let scene = hifihead_export::read_scene(&out).unwrap();
    assert_eq!(scene.animations.len(), 1);
    let ch = &scene.animations[0].channels;
    assert_eq!(ch.len(), 1, "only the head has ARKit targets");
    assert_eq!(ch[0].node, "head");
    assert_eq!(ch[0].times_s.len(), 121);
    assert_eq!(ch[0].weights.len(), 121 * 3);
    // jawOpen peaks at 0.6 near 0.9 s; the non-ARKit target stays 0.
    let jaw_max = (0..121).map(|k| ch[0].weights[3 * k]).fold(0.0f32, f32::max);
    assert!((jaw_max - 0.6).abs() < 0.01, "jawOpen max {jaw_max}");
    assert!((0..121).all(|k| ch[0].weights[3 * k + 2] == 0.0));
    assert!(dir.path().join("anim.png").is_file(), "no preview strip");
    // OUT exists now: --force is needed.
    let o = hifihead(&["animate", s(&glb), "--arkit", s(&sample_csv()), "-o", s(&out)]);
    assert_eq!(code(&o), 2);
}

#[test]
fn malformed_recordings_exit_2_naming_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let glb = avatar(dir.path());
    let cases = [
        ("short.csv", "Timecode,JawOpen,EyeBlinkLeft\n00:00:00:00.000,0.1,0.2\n00:00:00:01.000,0.3\n", "line 3"),
        ("nan.csv", "Timecode,JawOpen\n00:00:00:00.000,0.1\n00:00:00:01.000,oops\n", "line 3"),
        ("names.csv", "Timecode,Foo,Bar\n0,1,2\n", "line 1"),
        ("time.csv", "Frame,JawOpen\n0,1\n", "line 1"),
    ];
    for (name, text, line) in cases {
        let csv = dir.path().join(name);
        std::fs::write(&csv, text).unwrap();
        let out = dir.path().join(format!("{name}.glb"));
        let o = hifihead(&["animate", s(&glb), "--arkit", s(&csv), "-o", s(&out)]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(code(&o), 2, "{name}: {err}");
        assert!(err.contains(name) && err.contains(line), "{name}: {err}");
        assert!(!out.exists(), "{name}: an output was written");
    }
    // A missing avatar, and an avatar without ARKit targets.
    let o = hifihead(&["animate", "/nonexistent.glb", "--arkit", s(&sample_csv()), "-o", s(&dir.path().join("x.glb"))]);
    assert_eq!(code(&o), 2);
    let plain = dir.path().join("plain.glb");
    let mesh = TriMesh::new(vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], vec![[0, 1, 2]]);
    hifihead_export::write_scene(&plain, &Scene { nodes: vec![Node::new("head", mesh)], ..Default::default() })
        .unwrap();
    let o = hifihead(&["animate", s(&plain), "--arkit", s(&sample_csv()), "-o", s(&dir.path().join("y.glb"))]);
    assert_eq!(code(&o), 2, "{}", String::from_utf8_lossy(&o.stderr));
}
