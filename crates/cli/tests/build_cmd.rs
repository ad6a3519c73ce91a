//! `hifihead build` hardening (issue 13): two builds of the same capture write
//! byte-identical avatar files, and a build needs no network — the second build runs in
//! a fresh network namespace (`unshare -n`) where the machine allows one, so any
//! attempt to reach the network fails there. Uses the real one-frame TrueDepth capture
//! in `../shared/data` and the installed assets; skips (fails under CI=true) without
//! them.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;

use common::installed_home;

fn real_frame() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/iphone-truedepth-frame");
    if p.is_dir() {
        Some(p)
    } else {
        hifihead_assets::skip_or_fail(format_args!("{} not present", p.display()));
        None
    }
}

/// `unshare -n true` works here (util-linux present and allowed to make namespaces).
fn can_cut_network() -> bool {
    Command::new("unshare").args(["-n", "true"]).output().map(|o| o.status.success()).unwrap_or(false)
}

fn build(home: &str, capture: &Path, out: &Path, offline: bool) -> Output {
    let exe = env!("CARGO_BIN_EXE_hifihead");
    let args = ["--home", home, "build", capture.to_str().unwrap(), "-o", out.to_str().unwrap(), "--no-debug"];
    let mut cmd = if offline {
        let mut c = Command::new("unshare");
        c.args(["-n", exe]).args(args);
        c
    } else {
        let mut c = Command::new(exe);
        c.args(args);
        c
    };
    cmd.output().unwrap()
}

#[test]
fn two_builds_are_byte_identical_and_the_second_needs_no_network() {
    let (Some(home), Some(capture)) = (installed_home(), real_frame()) else { return };
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let o = build(&home, &capture, &a, false);
    assert!(o.status.success(), "first build: {}", String::from_utf8_lossy(&o.stderr));
    let offline = can_cut_network();
    if !offline {
        eprintln!("note: `unshare -n` is not allowed here; the second build runs with the network");
    }
    let o = build(&home, &capture, &b, offline);
    assert!(o.status.success(), "second build (offline: {offline}): {}", String::from_utf8_lossy(&o.stderr));
    for name in
        ["avatar.glb", "avatar.obj", "avatar.mtl", "albedo.png", "normal.png", "preview.png", "landmarks3d.json"]
    {
        let (x, y) = (std::fs::read(a.join(name)).unwrap(), std::fs::read(b.join(name)).unwrap());
        assert!(!x.is_empty(), "{name} is empty");
        assert!(x == y, "{name} differs between two builds of the same capture");
    }
}
