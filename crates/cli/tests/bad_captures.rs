//! Every broken capture of `crates/capture/tests/bad/` (missing files, wrong sizes,
//! NaN / negative / zero depth, truncated archives, zip paths with `..` or absolute,
//! huge declared sizes, a capture.json that lies about its frames; docs/DESIGN.md §10)
//! through the command line: `hifihead build BAD -o OUT` exits 2 with a message naming
//! the file and the problem, creates no OUT and leaves the input as it was. The capture
//! is refused before any asset is needed, so this runs without `hifihead setup`.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use common::{code, json};

/// Every file under `p` with its bytes (the whole input, to see that nothing changed).
fn snapshot(p: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    if p.is_file() {
        out.insert(p.to_path_buf(), std::fs::read(p).unwrap());
    } else {
        for e in std::fs::read_dir(p).unwrap() {
            out.extend(snapshot(&e.unwrap().path()));
        }
    }
    out
}

/// What each broken capture's message must say (beside its name), by entry.
fn problem(name: &str) -> &'static str {
    match name {
        "empty.r3d" | "not_a_zip.r3d" | "truncated.r3d" => "zip",
        "path_traversal.r3d" | "folder_escape" => "..",
        "absolute_path.r3d" => "absolute",
        "huge_entry.r3d" => "512 MiB",
        "huge_depth_dims.r3d" | "folder_huge_image" => "> 8192",
        "folder_lying_frames" => "frame 1 colour",
        "folder_missing_color" => "missing",
        "folder_wrong_size" => "8×6",
        "folder_zero_depth" | "single_nan_depth" | "single_negative_depth" => "no valid pixel",
        "no_frames.r3d" => "frame",
        _ => "",
    }
}

#[test]
fn every_bad_capture_exits_2_naming_the_file_and_the_problem() {
    let bad = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../capture/tests/bad");
    let mut entries: Vec<PathBuf> = std::fs::read_dir(&bad).unwrap().map(|e| e.unwrap().path()).collect();
    entries.sort();
    let tmp = tempfile::tempdir().unwrap();
    let home = tmp.path().join("no-home"); // nothing installed: the capture is refused first
    let mut n = 0;
    for p in entries {
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if name.ends_with(".md") || name.ends_with(".py") {
            continue;
        }
        n += 1;
        let before = snapshot(&p);
        let out = tmp.path().join(format!("out-{name}"));
        let o = Command::new(env!("CARGO_BIN_EXE_hifihead"))
            .args(["--json", "--home"])
            .arg(&home)
            .arg("build")
            .arg(&p)
            .arg("-o")
            .arg(&out)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(code(&o), 2, "{name}: exit {} ({stderr})", code(&o));
        let msg = json(&o)["error"].as_str().unwrap().to_string();
        assert!(msg.contains(&name), "{name}: the message does not name the file: {msg}");
        assert!(msg.contains(problem(&name)), "{name}: the message does not say {:?}: {msg}", problem(&name));
        assert!(!out.exists(), "{name}: {} was created", out.display());
        assert!(snapshot(&p) == before, "{name}: the input was modified");
    }
    assert!(n >= 25, "the bad corpus has {n} entries");
}
