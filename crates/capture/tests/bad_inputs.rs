//! Every file in `tests/bad/` and random / truncated bytes must fail cleanly, naming the file.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use hifihead_capture::{folder, npy, open_capture, r3d, OpenOptions};
use rand::{Rng, SeedableRng};

fn bad_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/bad")
}

#[test]
fn bad_corpus_fails_cleanly() {
    let mut n = 0;
    let mut entries: Vec<PathBuf> = std::fs::read_dir(bad_dir()).unwrap().map(|e| e.unwrap().path()).collect();
    entries.sort();
    for p in entries {
        let ext = p.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_default();
        if ext == "md" || ext == "py" {
            continue;
        }
        n += 1;
        let res = open_capture(&p, &OpenOptions::default()).and_then(|c| c.load_all().map(|_| ()));
        let e = res.expect_err(&format!("{} should fail", p.display())).to_string();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        assert!(e.contains(&name), "error for {name} does not name it: {e}");
    }
    assert!(n >= 8, "corpus has {n} entries");
}

fn random_bytes(rng: &mut impl Rng, good: &[u8]) -> Vec<u8> {
    match rng.gen_range(0..3) {
        0 => (0..rng.gen_range(0..2048)).map(|_| rng.gen()).collect(),
        1 => good[..rng.gen_range(0..good.len())].to_vec(),
        _ => {
            let mut v = good.to_vec();
            for _ in 0..rng.gen_range(1..16) {
                let i = rng.gen_range(0..v.len());
                v[i] = rng.gen();
            }
            v
        }
    }
}

#[test]
fn random_bytes_never_panic() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let dir = tempfile::tempdir().unwrap();
    // A good .r3d, .npy and LZFSE stream to mutate.
    let cam = hifihead_core::Camera::new(20.0, 20.0, 7.5, 5.5, 16, 12);
    let c = hifihead_core::Image::new(16, 12, 3, 100u8);
    let d = hifihead_core::DepthMap::new(8, 6, 1, 0.5);
    let r3d_path = dir.path().join("good.r3d");
    r3d::write_r3d(&r3d_path, &cam, &[(c.clone(), d.clone()), (c, d.clone())], 30.0).unwrap();
    let good_r3d = std::fs::read(&r3d_path).unwrap();
    let npy_path = dir.path().join("good.npy");
    npy::write_npy(&npy_path, &[6, 8], &[0.5; 48], true).unwrap();
    let good_npy = std::fs::read(&npy_path).unwrap();
    let good_lz = r3d::encode_depth(&d).unwrap();
    let good_json = br#"{"format":"hifihead-capture","version":1,"intrinsics":{"fx":1,"fy":1,"cx":0,"cy":0,"width":4,"height":4},"depth_unit_m":0.001,"frames":[{"color":"c.jpg","depth":"d.png"}]}"#;
    for i in 0..300 {
        let b = random_bytes(&mut rng, &good_npy);
        let _ = npy::parse_npy(&b, Path::new("r.npy"));
        let b = random_bytes(&mut rng, &good_lz);
        let _ = r3d::decode_depth(&b, 8, 6, Path::new("r.depth"));
        let b = random_bytes(&mut rng, good_json);
        let _ = folder::parse_manifest(&b, Path::new("capture.json"));
        if i % 3 == 0 {
            let b = random_bytes(&mut rng, &good_r3d);
            let p = dir.path().join("r.r3d");
            std::fs::write(&p, &b).unwrap();
            if let Ok(cap) = open_capture(&p, &OpenOptions::default()) {
                let _ = cap.load_all();
            }
        }
    }
}
