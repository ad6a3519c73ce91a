//! Installing from local archives: checksum, selection, limits, atomicity. No network.
#![allow(clippy::unwrap_used)]

use std::io::Write;
use std::path::Path;

use hifihead_assets::{sha256_file, ArchiveKind, AssetError, AssetStore, Package};

fn leak(s: String) -> &'static str {
    Box::leak(s.into_boxed_str())
}

fn tar_pkg(sha: &'static str) -> Package {
    Package {
        name: "fake_models",
        version: "1.0",
        file_name: "fake_models-1.0.tar.gz",
        sha256: sha,
        kind: ArchiveKind::TarGz,
        pip_args: &[],
        root: "fake",
        prefixes: &[("fake_models-1.0/models/", "fake/")],
        required: &["fake/a.dat"],
    }
}

fn zip_pkg(sha: &'static str) -> Package {
    Package {
        name: "fakewheel",
        version: "2.0",
        file_name: "fakewheel-2.0-py3-none-any.whl",
        sha256: sha,
        kind: ArchiveKind::Zip,
        pip_args: &[],
        root: "fw",
        prefixes: &[("fw/data/keep/", "fw/data/keep/")],
        required: &["fw/data/keep/x.txt"],
    }
}

/// A tar.gz with the given (raw path, contents) entries; raw paths are written into the
/// header bytes unchecked so unsafe names can be produced.
fn write_tar_gz(path: &Path, entries: &[(&str, &[u8])]) {
    let f = std::fs::File::create(path).unwrap();
    let gz = flate2::write::GzEncoder::new(f, flate2::Compression::fast());
    let mut b = tar::Builder::new(gz);
    for (name, data) in entries {
        let mut h = tar::Header::new_old();
        let bytes = name.as_bytes();
        h.as_old_mut().name[..bytes.len()].copy_from_slice(bytes);
        h.set_size(data.len() as u64);
        h.set_mode(0o644);
        h.set_entry_type(tar::EntryType::Regular);
        h.set_cksum();
        b.append(&h, *data).unwrap();
    }
    b.into_inner().unwrap().finish().unwrap();
}

fn write_zip(path: &Path, entries: &[(&str, &[u8])]) {
    let f = std::fs::File::create(path).unwrap();
    let mut z = zip::ZipWriter::new(f);
    for (name, data) in entries {
        z.start_file(*name, zip::write::SimpleFileOptions::default()).unwrap();
        z.write_all(data).unwrap();
    }
    z.finish().unwrap();
}

/// Only dot-free names remain at the top of `home` besides the manifest: no staging
/// or download leftovers.
fn leftovers(home: &Path) -> Vec<String> {
    std::fs::read_dir(home)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with('.'))
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn installs_selected_tar_entries_and_records_them() {
    let dir = tempfile::tempdir().unwrap();
    let archive = dir.path().join("fake_models-1.0.tar.gz");
    write_tar_gz(
        &archive,
        &[
            ("fake_models-1.0/setup.py", b"print()"),
            ("fake_models-1.0/models/a.dat", b"AAAA"),
            ("fake_models-1.0/models/sub/b.dat", b"BB"),
        ],
    );
    let pkg = tar_pkg(leak(sha256_file(&archive).unwrap()));
    let home = dir.path().join("home");
    let store = AssetStore::open(Some(home.clone())).unwrap();
    let rec = store.install_from_file(&pkg, &archive).unwrap();
    assert_eq!(rec.files, vec!["fake/a.dat".to_string(), "fake/sub/b.dat".to_string()]);
    assert_eq!(std::fs::read(home.join("fake/a.dat")).unwrap(), b"AAAA");
    assert!(!home.join("fake/setup.py").exists());
    let manifest: serde_json::Value = serde_json::from_slice(&std::fs::read(store.manifest_path()).unwrap()).unwrap();
    assert_eq!(manifest["assets"]["fake_models"]["version"], "1.0");
    assert_eq!(manifest["assets"]["fake_models"]["files"][0], "fake/a.dat");
    assert!(manifest["home"].is_string());
    assert!(leftovers(&home).is_empty(), "{:?}", leftovers(&home));
    // Reinstalling replaces the tree as a whole.
    std::fs::write(home.join("fake/stale.txt"), b"x").unwrap();
    store.install_from_file(&pkg, &archive).unwrap();
    assert!(!home.join("fake/stale.txt").exists());
}

#[test]
fn checksum_mismatch_removes_the_file_and_installs_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let archive = dir.path().join("fake_models-1.0.tar.gz");
    write_tar_gz(&archive, &[("fake_models-1.0/models/a.dat", b"AAAA")]);
    let pkg = tar_pkg("0000000000000000000000000000000000000000000000000000000000000000");
    let home = dir.path().join("home");
    let store = AssetStore::open(Some(home.clone())).unwrap();
    let err = store.install_from_file(&pkg, &archive).unwrap_err();
    assert!(matches!(err, AssetError::Checksum { .. }), "{err}");
    assert!(err.to_string().contains("sha256 mismatch"), "{err}");
    assert!(!archive.exists(), "bad file must be removed");
    assert!(!home.join("fake").exists());
    assert!(!store.manifest_path().exists());
}

#[test]
fn unsafe_entry_fails_and_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let archive = dir.path().join("fakewheel-2.0-py3-none-any.whl");
    write_zip(
        &archive,
        &[("fw/data/keep/x.txt", b"ok"), ("fw/data/keep/../../../../evil.txt", b"evil"), ("fw/code.py", b"")],
    );
    let pkg = zip_pkg(leak(sha256_file(&archive).unwrap()));
    let home = dir.path().join("home");
    let store = AssetStore::open(Some(home.clone())).unwrap();
    let err = store.install_from_file(&pkg, &archive).unwrap_err();
    assert!(matches!(err, AssetError::Archive { .. }), "{err}");
    assert!(!home.join("fw").exists());
    assert!(!dir.path().join("evil.txt").exists());
    assert!(leftovers(&home).is_empty(), "{:?}", leftovers(&home));

    // The same with a tar.gz.
    let archive = dir.path().join("fake_models-1.0.tar.gz");
    write_tar_gz(&archive, &[("fake_models-1.0/models/a.dat", b"A"), ("fake_models-1.0/models/../../../x", b"x")]);
    let pkg = tar_pkg(leak(sha256_file(&archive).unwrap()));
    assert!(store.install_from_file(&pkg, &archive).is_err());
    assert!(!home.join("fake").exists());
}

#[test]
fn zip_selection_and_missing_required_entry() {
    let dir = tempfile::tempdir().unwrap();
    let archive = dir.path().join("fakewheel-2.0-py3-none-any.whl");
    write_zip(&archive, &[("fw/data/keep/x.txt", b"ok"), ("fw/data/skip/y.txt", b"no"), ("fw/code.py", b"")]);
    let pkg = zip_pkg(leak(sha256_file(&archive).unwrap()));
    let home = dir.path().join("home");
    let store = AssetStore::open(Some(home.clone())).unwrap();
    let rec = store.install_from_file(&pkg, &archive).unwrap();
    assert_eq!(rec.files, vec!["fw/data/keep/x.txt".to_string()]);

    let archive2 = dir.path().join("other.whl");
    write_zip(&archive2, &[("fw/data/keep/z.txt", b"ok")]);
    let pkg = zip_pkg(leak(sha256_file(&archive2).unwrap()));
    let err = store.install_from_file(&pkg, &archive2).unwrap_err();
    assert!(err.to_string().contains("missing"), "{err}");
    // The earlier install is untouched.
    assert!(home.join("fw/data/keep/x.txt").exists());
}

#[test]
fn garbage_archives_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let home = dir.path().join("home");
    let store = AssetStore::open(Some(home.clone())).unwrap();
    for (i, bytes) in
        [&b""[..], b"PK\x03\x04garbage", b"\x1f\x8b\x08\x00truncated", &[0u8; 1024][..]].iter().enumerate()
    {
        let a = dir.path().join(format!("g{i}"));
        std::fs::write(&a, bytes).unwrap();
        let sha = leak(sha256_file(&a).unwrap());
        assert!(store.install_from_file(&tar_pkg(sha), &a).is_err());
        assert!(store.install_from_file(&zip_pkg(sha), &a).is_err());
    }
    assert!(!home.join("fake").exists() && !home.join("fw").exists());
}

/// The real cache: when installed, a second `ensure` is a no-op well under a second.
#[test]
fn installed_cache_is_a_fast_no_op() {
    let store = AssetStore::open(None).unwrap();
    if !store.is_installed() {
        hifihead_assets::skip_or_fail(format_args!(
            "assets not installed in {} (run `hifihead setup`)",
            store.home().display()
        ));
        return;
    }
    let t = std::time::Instant::now();
    let r = store.ensure().unwrap();
    assert!(r.fetched.is_empty());
    assert!(t.elapsed().as_secs_f64() < 1.0);
    assert_eq!(r.assets["face_recognition_models"].files.len(), 4);
    for m in hifihead_assets::DlibModel::ALL {
        assert!(store.dlib_model(m).unwrap().is_file());
    }
    assert!(store.anny_data().unwrap().join("faceunits01").is_dir());
}

/// Truncated and byte-mutated archives (checksum matching, so the unpackers see them)
/// fail or succeed cleanly, never panic, and never write outside the home.
#[test]
fn mutated_archives_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let tgz = dir.path().join("valid.tar.gz");
    write_tar_gz(&tgz, &[("fake_models-1.0/models/a.dat", &[7u8; 3000][..]), ("fake_models-1.0/x", b"y")]);
    let whl = dir.path().join("valid.whl");
    write_zip(&whl, &[("fw/data/keep/x.txt", &[9u8; 3000][..]), ("fw/code.py", b"")]);
    let home = dir.path().join("home");
    let store = AssetStore::open(Some(home.clone())).unwrap();
    let mut state = 0x1234_5678_9abc_def0u64;
    let mut rnd = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for (i, (valid, is_zip)) in [(tgz, false), (whl, true)].iter().enumerate() {
        let bytes = std::fs::read(valid).unwrap();
        for k in 0..150 {
            let mut v = bytes.clone();
            if k % 2 == 0 {
                v.truncate((rnd() as usize) % (bytes.len() + 1));
            } else {
                for _ in 0..1 + rnd() % 6 {
                    let at = (rnd() as usize) % v.len();
                    v[at] = rnd() as u8;
                }
            }
            let a = dir.path().join(format!("m{i}-{k}"));
            std::fs::write(&a, &v).unwrap();
            let sha = leak(sha256_file(&a).unwrap());
            let pkg = if *is_zip { zip_pkg(sha) } else { tar_pkg(sha) };
            let _ = store.install_from_file(&pkg, &a);
        }
    }
    assert!(leftovers(&home).is_empty(), "{:?}", leftovers(&home));
    let outside: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with('m') && !n.starts_with("valid") && n != "home")
        .collect();
    assert!(outside.is_empty(), "{outside:?}");
}
