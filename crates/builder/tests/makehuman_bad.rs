//! The MakeHuman readers fail cleanly on bad files and random bytes.
#![allow(clippy::unwrap_used)]

use std::path::Path;

use hifihead_builder::makehuman::{parse_base_obj, parse_label_yaml, parse_mirror, read_mirror, read_target};
use rand::{Rng, SeedableRng};

fn bad_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad/makehuman")
}

#[test]
fn bad_corpus_fails_cleanly() {
    let mut n = 0;
    for e in std::fs::read_dir(bad_dir()).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        let r: Result<(), String> = if name.ends_with(".target") || name.ends_with(".target.gz") {
            read_target(&p, 100).map(|_| ()).map_err(|e| e.to_string())
        } else if name.ends_with(".mirror") {
            read_mirror(&p, 3).map(|_| ()).map_err(|e| e.to_string())
        } else if name.ends_with(".obj") {
            parse_base_obj(&std::fs::read_to_string(&p).unwrap(), &p).map(|_| ()).map_err(|e| e.to_string())
        } else if name.ends_with(".yaml") {
            parse_label_yaml(&std::fs::read_to_string(&p).unwrap(), &p).map(|_| ()).map_err(|e| e.to_string())
        } else {
            continue;
        };
        let e = r.expect_err(&name);
        assert!(e.contains(&name), "error names the file: {e}");
        n += 1;
    }
    assert!(n >= 9);
}

#[test]
fn random_bytes_never_panic() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let p = Path::new("<random>");
    let alphabet = b"0123456789 .-e\nfvtg/#lrm";
    for _ in 0..2000 {
        let len = rng.gen_range(0..200);
        let s: String = (0..len).map(|_| alphabet[rng.gen_range(0..alphabet.len())] as char).collect();
        let _ = hifihead_builder::makehuman::parse_target(&s, 50, p);
        let _ = parse_mirror(&s, 10, p);
        let _ = parse_base_obj(&s, p);
        let _ = parse_label_yaml(&s, p);
    }
}
