//! `hifihead select`: exit codes (2 unreadable capture naming the file, 1 no face) and
//! the JSON document + contact sheet on a short synthetic capture.
#![allow(clippy::unwrap_used)]

mod common;

use std::process::{Command, Output};

use common::{code, installed_home, json};

fn hifihead(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hifihead")).args(args).output().unwrap()
}

#[test]
fn an_unreadable_capture_exits_2_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("nope.r3d");
    let o = hifihead(&["--json", "select", missing.to_str().unwrap()]);
    assert_eq!(code(&o), 2);
    assert!(json(&o)["error"].as_str().unwrap().contains("nope.r3d"));
    let bad = tmp.path().join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::write(bad.join("capture.json"), b"{ not json").unwrap();
    let o = hifihead(&["--json", "select", bad.to_str().unwrap()]);
    assert_eq!(code(&o), 2, "{}", String::from_utf8_lossy(&o.stderr));
    assert!(json(&o)["error"].as_str().unwrap().contains("capture.json"));
    let o = hifihead(&["select", bad.to_str().unwrap(), "--intrinsics", "1,2,3"]);
    assert_eq!(code(&o), 2);
}

#[test]
fn a_capture_without_a_face_exits_1_saying_what_was_tried() {
    let Some(home) = installed_home() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("blank");
    let cam = hifihead_core::Camera::new(300.0, 300.0, 159.5, 119.5, 320, 240);
    let w = hifihead_capture::CaptureWriter::create(&dir, cam, 0.001, Some(90)).unwrap();
    let rgb = hifihead_core::Image::new(320, 240, 3, 120u8);
    let depth = hifihead_core::DepthMap::new(320, 240, 1, 0.5);
    let entries = vec![w.write_frame(0, &rgb, &depth, 0.0).unwrap(), w.write_frame(1, &rgb, &depth, 0.033).unwrap()];
    w.finish(entries).unwrap();
    let o = hifihead(&["--json", "--home", &home, "select", dir.to_str().unwrap()]);
    assert_eq!(code(&o), 1, "{}", String::from_utf8_lossy(&o.stderr));
    let msg = json(&o)["error"].as_str().unwrap().to_string();
    assert!(msg.contains("no face") && msg.contains("detector"), "{msg}");
}

#[test]
fn json_document_and_contact_sheet_on_a_synthetic_capture() {
    let Some(home) = installed_home() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let cap = tmp.path().join("cap");
    let o = hifihead(&["--home", &home, "synth", "-o", cap.to_str().unwrap(), "--seed", "3", "--frames", "60"]);
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let dbg = tmp.path().join("dbg");
    let o =
        hifihead(&["--json", "--home", &home, "select", cap.to_str().unwrap(), "--debug-dir", dbg.to_str().unwrap()]);
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let doc = json(&o);
    let sel = doc["selected"].as_array().unwrap();
    assert!(!sel.is_empty() && sel[0]["group"] == "front", "{doc}");
    for key in ["frame", "group", "yaw_deg", "pitch_deg", "blur", "inliers"] {
        assert!(sel.iter().all(|s| !s[key].is_null()), "{key} missing: {doc}");
    }
    for key in ["extreme_pose", "eyes_closed", "mouth_open", "non_rigid", "blurred", "no_face"] {
        assert!(doc["screened"][key].is_u64(), "screened.{key} missing: {doc}");
    }
    assert!(doc["warnings"].is_array() && doc["timings_s"]["total"].is_f64());
    let sheet = dbg.join("select_sheet.png");
    assert!(sheet.is_file() && std::fs::metadata(&sheet).unwrap().len() > 10_000);
}
