//! Replays the committed fuzz corpora (`fuzz/corpus/<target>/`) through the same parse
//! entry points as the fuzz targets (`fuzz/entries.rs`), on the stable toolchain: every
//! input must return (Ok or a typed error) without a panic, so `cargo test --workspace`
//! guards what fuzzing found. Fuzzing itself needs nightly (`fuzz/README.md`).

#[path = "../../../fuzz/entries.rs"]
mod entries;

use std::path::PathBuf;

fn corpus_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus")
}

#[test]
fn every_target_has_a_committed_corpus_and_every_input_parses_without_panic() {
    let root = corpus_root();
    let mut total = 0;
    for target in entries::TARGETS {
        let dir = root.join(target);
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e} (every fuzz target commits its corpus)", dir.display()))
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file())
            .collect();
        files.sort();
        assert!(!files.is_empty(), "{}: empty corpus", dir.display());
        for f in &files {
            let data = std::fs::read(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            let r = std::panic::catch_unwind(|| entries::run(target, &data));
            assert!(
                r.is_ok(),
                "{target}: {} panicked (replay: cargo +nightly fuzz run {target} {})",
                f.display(),
                f.display()
            );
        }
        total += files.len();
    }
    // The readers that take paths wrote into this process's scratch folder.
    let _ = std::fs::remove_dir_all(entries::scratch_root());
    // The fuzz targets in fuzz/Cargo.toml are exactly entries::TARGETS.
    let manifest = std::fs::read_to_string(root.join("../Cargo.toml")).expect("fuzz/Cargo.toml");
    let bins: Vec<&str> = manifest
        .lines()
        .filter_map(|l| l.strip_prefix("name = \"")?.strip_suffix('"'))
        .filter(|n| *n != "hifihead-fuzz")
        .collect();
    let mut a = bins.clone();
    let mut b = entries::TARGETS.to_vec();
    a.sort();
    b.sort();
    assert_eq!(a, b, "fuzz/Cargo.toml's [[bin]]s and fuzz/entries.rs's TARGETS differ");
    assert!(total > 0);
}
