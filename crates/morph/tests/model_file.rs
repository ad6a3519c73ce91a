//! The model file: round trips, and corrupt, truncated or inconsistent files fail
//! with a typed error (never a panic).
#![allow(clippy::unwrap_used)]

use hifihead_morph::file::{read_header, write_raw, Dtype, RawTensor};
use hifihead_morph::{MorphError, MorphableModel};

fn saved_toy(dir: &std::path::Path) -> (MorphableModel, std::path::PathBuf, Vec<u8>) {
    let m = MorphableModel::toy();
    let p = dir.join("toy.hhm");
    m.save(&p).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    (m, p, bytes)
}

#[test]
fn round_trip_keeps_everything_and_maps_the_bases() {
    let dir = tempfile::tempdir().unwrap();
    let (m, p, _) = saved_toy(dir.path());
    let back = MorphableModel::load(&p).unwrap();
    assert_eq!(back, m);
    assert!(back.shape.basis.is_mapped(), "the shape basis should be memory-mapped");
    assert!(back.mean.is_mapped());
    assert_eq!(back.shape(&[1.0, 2.0]), m.shape(&[1.0, 2.0]));
    let h = read_header(&p).unwrap();
    assert_eq!(h.name, "toy");
    assert_eq!(h.expression_names.len(), 52);
    // Saving is deterministic (byte-identical output) and leaves no temporary file.
    let p2 = dir.path().join("again.hhm");
    back.save(&p2).unwrap();
    assert!(std::fs::read(&p).unwrap() == std::fs::read(&p2).unwrap(), "saving is not byte-identical");
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names.len(), 2, "{names:?}");
    // A loaded (mapped) model can overwrite its own file: rename keeps the old map valid.
    back.save(&p).unwrap();
    assert_eq!(back.shape(&[1.0]), m.shape(&[1.0]));
    assert_eq!(MorphableModel::load(&p).unwrap(), m);
}

#[test]
fn minimal_model_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let src = hifihead_morph::ModelSource::Imported { format: "x".into(), files: vec!["a.mat".into()] };
    let m = MorphableModel::new("min", src, vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], vec![[0, 1, 2]]);
    let p = dir.path().join("min.hhm");
    m.save(&p).unwrap();
    assert_eq!(MorphableModel::load(&p).unwrap(), m);
}

#[test]
fn truncated_files_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let (_, _, bytes) = saved_toy(dir.path());
    let p = dir.path().join("cut.hhm");
    let n = bytes.len();
    for cut in [0, 1, 7, 8, 9, 15, 16, 100, 1000, n / 3, n / 2, n - 100, n - 4, n - 1] {
        std::fs::write(&p, &bytes[..cut]).unwrap();
        match MorphableModel::load(&p) {
            Err(MorphError::Corrupt { .. }) => {}
            other => panic!("cut at {cut}: expected Corrupt, got {other:?}"),
        }
    }
    // Extra bytes at the end are rejected too.
    let mut long = bytes.clone();
    long.extend_from_slice(&[0; 8]);
    std::fs::write(&p, &long).unwrap();
    assert!(matches!(MorphableModel::load(&p), Err(MorphError::Corrupt { .. })));
}

#[test]
fn flipped_bytes_are_detected_anywhere() {
    let dir = tempfile::tempdir().unwrap();
    let (_, _, bytes) = saved_toy(dir.path());
    let p = dir.path().join("flip.hhm");
    let hlen = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    // Every byte of the start, a stride through the header and the data.
    let mut positions: Vec<usize> = (0..96).collect();
    positions.extend((96..8 + hlen).step_by(13));
    positions.extend((8 + hlen..bytes.len()).step_by(211));
    positions.push(bytes.len() - 1);
    let mut undetected = Vec::new();
    for (i, &at) in positions.iter().enumerate() {
        let mut b = bytes.clone();
        b[at] ^= [0x01, 0x80, 0xff, 0x20][i % 4];
        std::fs::write(&p, &b).unwrap();
        if MorphableModel::load(&p).is_ok() {
            undetected.push(at);
        }
    }
    assert!(undetected.is_empty(), "flips at {undetected:?} were not detected");
}

#[test]
fn skipping_checksums_still_validates_structure() {
    let dir = tempfile::tempdir().unwrap();
    let (m, p, mut bytes) = saved_toy(dir.path());
    let opts = hifihead_morph::file::LoadOptions { verify_checksums: false };
    assert_eq!(MorphableModel::load_with(&p, opts).unwrap(), m);
    // A NaN written into the mean is caught by validation even without checksums.
    let hlen = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let off = st.tensor("mean").unwrap().data().as_ptr() as usize - bytes.as_ptr() as usize;
    drop(st);
    assert!(off >= 8 + hlen);
    bytes[off..off + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(&p, &bytes).unwrap();
    assert!(matches!(MorphableModel::load_with(&p, opts), Err(MorphError::Corrupt { .. })));
}

/// Writes the toy model's tensors with one replaced (or removed) through the raw writer,
/// so checksums are right and only the structure is wrong.
fn with_tensor(
    dir: &std::path::Path,
    name: &str,
    replacement: Option<(Dtype, Vec<usize>, Vec<u8>)>,
) -> Result<MorphableModel, MorphError> {
    let (_, p, bytes) = saved_toy(dir);
    let header = read_header(&p).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut owned: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> =
        st.tensors().into_iter().map(|(n, v)| (n.clone(), v.dtype(), v.shape().to_vec(), v.data().to_vec())).collect();
    owned.retain(|t| t.0 != name);
    if let Some((d, s, b)) = replacement {
        owned.push((name.to_string(), d, s, b));
    }
    let raw: Vec<RawTensor<'_>> =
        owned.iter().map(|(n, d, s, b)| RawTensor { name: n, dtype: *d, shape: s.clone(), data: b }).collect();
    let q = dir.join("crafted.hhm");
    write_raw(&q, header, &raw).unwrap();
    MorphableModel::load(&q)
}

#[test]
fn inconsistent_tensors_are_typed_errors() {
    let dir = tempfile::tempdir().unwrap();
    let n = MorphableModel::toy().vertex_count();
    let f32s = |k: usize| vec![0u8; 4 * k];
    let cases: Vec<(&str, Option<(Dtype, Vec<usize>, Vec<u8>)>)> = vec![
        ("mean", None),
        ("mean", Some((Dtype::F64, vec![n, 3], vec![0; 8 * n * 3]))),
        ("mean", Some((Dtype::F32, vec![n, 2], f32s(2 * n)))),
        ("shape.basis", Some((Dtype::F32, vec![3 * n - 3, 5], f32s((3 * n - 3) * 5)))),
        ("shape.basis", None),
        ("shape.sigma", Some((Dtype::F32, vec![4], f32s(4)))),
        ("landmarks.vertices", Some((Dtype::U32, vec![67, 3], f32s(67 * 3)))),
        ("landmarks.vertices", Some((Dtype::U32, vec![68, 3], vec![0xff; 4 * 68 * 3]))),
        (
            "topology.triangles",
            Some((Dtype::U32, vec![1, 3], [0u32, 1, n as u32].iter().flat_map(|v| v.to_le_bytes()).collect())),
        ),
        ("expressions.offsets", Some((Dtype::U32, vec![53], vec![0xff; 4 * 53]))),
        ("expressions.offsets", Some((Dtype::U32, vec![10], f32s(10)))),
        ("regions.vertex", Some((Dtype::F32, vec![7, n - 1], f32s(7 * (n - 1))))),
        ("regions.uv_labels", Some((Dtype::U8, vec![16, 8], vec![0; 128]))),
        ("albedo.mean", None),
        (
            "landmarks.jaw_offsets",
            Some((Dtype::U32, vec![3], [0u32, 5, 2].iter().flat_map(|v| v.to_le_bytes()).collect())),
        ),
        (
            "accessory.0.triangles",
            Some((Dtype::U32, vec![1, 3], [0u32, 1, 99].iter().flat_map(|v| v.to_le_bytes()).collect())),
        ),
    ];
    for (name, rep) in cases {
        let desc = format!("{name} {:?}", rep.as_ref().map(|r| (r.0, r.1.clone())));
        match with_tensor(dir.path(), name, rep) {
            Err(MorphError::Corrupt { reason, .. }) => eprintln!("{desc}: {reason}"),
            other => panic!("{desc}: expected Corrupt, got {other:?}"),
        }
    }
}

#[test]
fn other_files_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.hhm");
    for bytes in [b"".to_vec(), b"hello world, this is not a model".to_vec(), vec![0xff; 64], {
        // A valid safetensors file without our metadata.
        let v = safetensors::tensor::TensorView::new(Dtype::F32, vec![1], &[0, 0, 0, 0]).unwrap();
        safetensors::serialize(vec![("a", v)], &None).unwrap()
    }] {
        std::fs::write(&p, &bytes).unwrap();
        assert!(matches!(MorphableModel::load(&p), Err(MorphError::Corrupt { .. })), "{bytes:?}");
    }
    assert!(matches!(MorphableModel::load(&dir.path().join("missing")), Err(MorphError::Io { .. })));
}

/// Seeded random mutations and random tails of a valid file never panic.
#[test]
fn random_bytes_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let (_, _, bytes) = saved_toy(dir.path());
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let label = std::path::Path::new("<random>");
    for i in 0..400 {
        let mut b = bytes.clone();
        if i % 4 == 0 {
            let cut = (next() as usize) % b.len();
            b.truncate(cut);
            b.extend((0..(next() % 64)).map(|_| next() as u8));
        }
        for _ in 0..(1 + next() % 6) {
            let at = (next() as usize) % b.len().max(1);
            if at < b.len() {
                b[at] = next() as u8;
            }
        }
        for verify in [true, false] {
            let _ =
                MorphableModel::from_bytes(b.clone(), label, hifihead_morph::LoadOptions { verify_checksums: verify });
        }
    }
    // An in-memory copy of a valid file decodes to the same model.
    let m = MorphableModel::from_bytes(bytes, label, Default::default()).unwrap();
    assert_eq!(m, MorphableModel::toy());
}

/// The bad model-file corpus: regenerate with `cargo test -p hifihead-morph --test model_file -- --ignored`.
#[test]
#[ignore = "writes tests/bad/*.safetensors; run by hand and review"]
fn regenerate_bad_corpus() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad");
    let tmp = tempfile::tempdir().unwrap();
    let src = hifihead_morph::ModelSource::Imported { format: "x".into(), files: vec![] };
    let m = MorphableModel::new("bad", src, vec![[0.0; 3], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0]], vec![[0, 1, 2]]);
    let p = tmp.path().join("m.safetensors");
    m.save(&p).unwrap();
    let good = std::fs::read(&p).unwrap();
    let hlen = u64::from_le_bytes(good[..8].try_into().unwrap()) as usize;
    let mut files: Vec<(&str, Vec<u8>)> = vec![
        ("model_empty.safetensors", vec![]),
        ("model_header_only.safetensors", good[..8 + hlen].to_vec()),
        ("model_truncated.safetensors", good[..good.len() - 3].to_vec()),
        ("model_huge_header_len.safetensors", {
            let mut b = good.clone();
            b[..8].copy_from_slice(&u64::MAX.to_le_bytes());
            b
        }),
    ];
    let mut data_flip = good.clone();
    let last = data_flip.len() - 1;
    data_flip[last] ^= 0x40;
    files.push(("model_data_flipped.safetensors", data_flip));
    let mut meta_flip = good.clone();
    let at = good.windows(8).position(|w| w == b"\"name\\\":").unwrap_or(40) + 12;
    meta_flip[at] ^= 0x01;
    files.push(("model_metadata_flipped.safetensors", meta_flip));
    for (name, bytes) in files {
        std::fs::write(dir.join(name), bytes).unwrap();
    }
}

#[test]
fn bad_corpus_fails_cleanly() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "safetensors") {
            let r = MorphableModel::load(&p);
            assert!(matches!(r, Err(MorphError::Corrupt { .. })), "{}: {r:?}", p.display());
            n += 1;
        }
    }
    assert!(n >= 5, "bad model corpus has only {n} files");
}
