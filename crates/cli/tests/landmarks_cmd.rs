//! `hifihead landmarks`: an unreadable image exits 2 naming it; on the test photo the
//! face, its 68 points and a head pose by PnP against the default model's own
//! landmarks (`"from": "model"`).
#![allow(clippy::unwrap_used)]

mod common;

use std::path::Path;
use std::process::{Command, Output};

use common::{code, installed_home, json};

fn hifihead(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hifihead")).args(args).output().unwrap()
}

#[test]
fn an_unreadable_image_exits_2_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("not-a-photo.png");
    std::fs::write(&bad, b"\x89PNG truncated").unwrap();
    let o = hifihead(&["--json", "landmarks", bad.to_str().unwrap()]);
    assert_eq!(code(&o), 2, "{}", String::from_utf8_lossy(&o.stderr));
    assert!(json(&o)["error"].as_str().unwrap().contains("not-a-photo.png"));
}

#[test]
fn the_pose_of_a_frontal_photo_comes_from_the_model_landmarks() {
    let Some(home) = installed_home() else { return };
    let photo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../face/tests/data/astronaut.png");
    let o = hifihead(&["--json", "--home", &home, "landmarks", photo.to_str().unwrap()]);
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let doc = json(&o);
    let faces = doc["images"][0]["faces"].as_array().unwrap();
    assert_eq!(faces.len(), 1, "{doc}");
    assert_eq!(faces[0]["landmarks"].as_array().unwrap().len(), 68);
    let pose = &faces[0]["pose"];
    assert_eq!(pose["from"], "model", "{pose}");
    // The astronaut faces the camera, head slightly turned: a sane, finite pose.
    for k in ["yaw_deg", "pitch_deg", "roll_deg"] {
        let v = pose[k].as_f64().unwrap();
        assert!(v.is_finite() && v.abs() < 30.0, "{k} = {v}");
    }
}
