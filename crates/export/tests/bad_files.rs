//! Every file in `tests/bad/` must fail cleanly with an error naming it; random and
//! mutated bytes must never panic any reader.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::Path;

use hifihead_export::{glb, obj, ply, read_scene};

#[test]
fn bad_corpus_fails_cleanly() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        match read_scene(&path) {
            Ok(s) => panic!("{name}: expected an error, read {} nodes", s.nodes.len()),
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.contains(&name), "{name}: error does not name the file: {msg}");
                eprintln!("{name}: {msg}");
            }
        }
        n += 1;
    }
    assert!(n >= 30, "corpus has {n} files");
}

/// A small deterministic generator (SplitMix64), so failures reproduce.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Random bytes, truncations and byte mutations of a valid file.
fn variants(valid: &[u8], rng: &mut Rng, n: usize) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    for i in 0..n {
        let v = match i % 3 {
            0 => (0..rng.below(256)).map(|_| rng.next() as u8).collect(),
            1 => valid[..rng.below(valid.len() + 1)].to_vec(),
            _ => {
                let mut v = valid.to_vec();
                for _ in 0..1 + rng.below(8) {
                    let k = rng.below(v.len());
                    v[k] = rng.next() as u8;
                }
                v
            }
        };
        out.push(v);
    }
    out
}

#[test]
fn random_and_mutated_bytes_never_panic() {
    let mut rng = Rng(0x5EED);
    let scene = common::scene();
    let mesh = &scene.nodes[0].mesh;
    let p = Path::new("fuzz.bin");

    let obj_text = obj::obj_string(mesh, None).into_bytes();
    for v in variants(&obj_text, &mut rng, 600) {
        let _ = obj::parse_obj(&v, p);
    }
    for fmt in [ply::PlyFormat::Ascii, ply::PlyFormat::BinaryLittleEndian, ply::PlyFormat::BinaryBigEndian] {
        let bytes = ply::ply_bytes(mesh, fmt);
        for v in variants(&bytes, &mut rng, 600) {
            let _ = ply::parse_ply(&v, p);
        }
    }
    let g = glb::glb_bytes(&scene, p).unwrap();
    // Mutations inside the JSON chunk exercise the parser; those in the BIN chunk the
    // accessor bounds checks and the PNG decoder.
    for v in variants(&g, &mut rng, 300) {
        let _ = glb::parse_gltf(&v, p);
    }
}

#[test]
fn a_primitive_naming_a_missing_accessor_is_refused_before_gltf_json_panics() {
    // Found by fuzzing (target export_gltf): gltf-json's validation indexed `accessors`
    // with POSITION unchecked; the panic was caught, now the range is checked first.
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad/glb_position_accessor_missing.glb");
    let msg = read_scene(&p).unwrap_err().to_string();
    assert!(msg.contains("mesh 0 primitive 0 names accessor 0, the file has 0"), "{msg}");
}

#[test]
fn a_glb_header_declaring_fewer_than_12_bytes_is_refused_before_gltf_subtracts() {
    // Found by fuzzing (target export_gltf): gltf's `length − 12` overflowed.
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad/glb_header_length_below_12.glb");
    let msg = read_scene(&p).unwrap_err().to_string();
    assert!(msg.contains("GLB header declares"), "{msg}");
}

#[test]
fn a_missing_accessor_behind_an_invalid_utf8_key_is_still_refused_first() {
    // Found by fuzzing (target export_gltf): invalid UTF-8 in an unknown key made the
    // accessor check skip the file while gltf itself (which skips unknown strings
    // unchecked) went on to panic in its validation.
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad/gltf_missing_accessor_invalid_utf8_key.gltf");
    let msg = read_scene(&p).unwrap_err().to_string();
    assert!(msg.contains("names accessor 0, the file has 0"), "{msg}");
}
