//! `hifihead train-detail` and `build --detail-model`: exit codes, the checkpoint and its
//! loss log, resuming, and bad datasets named in the error (DESIGN §7).

use std::path::Path;
use std::process::{Command, Output};

fn hifihead(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hifihead")).args(args).output().expect("run hifihead")
}

fn json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stdout)))
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

#[test]
fn trains_writes_a_checkpoint_and_resumes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let data = dir.path().join("data");
    hifihead_texture::detail_net::dataset::write_synthetic(&data, 3, 32).expect("dataset");
    let ck = dir.path().join("detail.safetensors");
    let o = hifihead(&["--json", "train-detail", "--dataset", s(&data), "-o", s(&ck), "--steps", "4", "--crop", "32"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let doc = json(&o);
    assert_eq!(
        (doc["steps"].as_u64(), doc["resumed_from"].as_u64(), doc["pairs"].as_u64()),
        (Some(4), Some(0), Some(3))
    );
    assert!(ck.is_file());
    let csv = std::fs::read_to_string(dir.path().join("detail.safetensors.losses.csv")).expect("losses.csv");
    assert_eq!(csv.lines().count(), 5, "{csv}");
    assert!(csv.starts_with("step,albedo_l1,"));
    // Resumes up to --steps, appending to the log.
    let o = hifihead(&["--json", "train-detail", "--dataset", s(&data), "-o", s(&ck), "--steps", "6", "--crop", "32"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let doc = json(&o);
    assert_eq!((doc["steps"].as_u64(), doc["resumed_from"].as_u64()), (Some(6), Some(4)));
    let csv = std::fs::read_to_string(dir.path().join("detail.safetensors.losses.csv")).expect("losses.csv");
    assert_eq!(csv.lines().count(), 7, "{csv}");
}

#[test]
fn bad_datasets_and_models_exit_2_naming_the_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let data = dir.path().join("data");
    hifihead_texture::detail_net::dataset::write_synthetic(&data, 2, 32).expect("dataset");
    std::fs::remove_file(data.join("normal").join("pair01.png")).expect("remove");
    let ck = dir.path().join("d.safetensors");
    let o = hifihead(&["--json", "train-detail", "--dataset", s(&data), "-o", s(&ck), "--steps", "1"]);
    assert_eq!(o.status.code(), Some(2));
    let e = json(&o)["error"].as_str().unwrap_or_default().to_string();
    assert!(e.contains("pair01.png") && e.contains("normal"), "{e}");
    // A checkpoint that is not ours.
    hifihead_texture::detail_net::dataset::write_synthetic(&data, 2, 32).expect("dataset");
    std::fs::write(&ck, b"junk").expect("write");
    let o = hifihead(&["--json", "train-detail", "--dataset", s(&data), "-o", s(&ck), "--steps", "1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(json(&o)["error"].as_str().unwrap_or_default().contains("d.safetensors"));
    // Bad options.
    let o = hifihead(&["train-detail", "--dataset", s(&data), "--crop", "30"]);
    assert_eq!(o.status.code(), Some(2));
    // build --detail-model with a missing file fails before any work.
    let missing = dir.path().join("missing.safetensors");
    let o = hifihead(&["--json", "build", s(&data), "-o", s(&dir.path().join("out")), "--detail-model", s(&missing)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(json(&o)["error"].as_str().unwrap_or_default().contains("missing.safetensors"));
}
