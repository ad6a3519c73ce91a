//! MAT v5 reader/writer: round trips, byte order, limits, truncation, random bytes
//! and the `tests/bad/` corpus (every file must fail with a typed error).
#![allow(clippy::unwrap_used)]

use std::path::Path;

use hifihead_morph::mat5::{to_bytes, Limits, MatArray, MatFile, MatValue, NumData};
use hifihead_morph::Mat5Error;

fn sample_arrays() -> Vec<MatArray> {
    let mut arrays = vec![
        MatArray::f64_matrix("d", 2, 3, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.5]),
        MatArray::numeric("s", vec![1, 4], NumData::F32(vec![0.5, -1.0, 3.25, 1e-8])),
        MatArray::numeric("i8", vec![3, 1], NumData::I8(vec![-128, 0, 127])),
        MatArray::numeric("u8", vec![1, 2], NumData::U8(vec![0, 255])),
        MatArray::numeric("i16", vec![1, 1], NumData::I16(vec![-300])),
        MatArray::numeric("u16", vec![1, 1], NumData::U16(vec![60000])),
        MatArray::numeric("i32", vec![2, 2], NumData::I32(vec![-1, 2, -3, 4])),
        MatArray::numeric("u32", vec![1, 3], NumData::U32(vec![0, 1, u32::MAX])),
        MatArray::numeric("i64", vec![1, 1], NumData::I64(vec![i64::MIN])),
        MatArray::numeric("u64", vec![1, 1], NumData::U64(vec![u64::MAX])),
        MatArray::numeric("nd", vec![2, 2, 2], NumData::F64((0..8).map(|x| x as f64).collect())),
        MatArray::numeric("empty", vec![0, 0], NumData::F64(vec![])),
        MatArray { name: "text".into(), dims: vec![1, 5], value: MatValue::Char("héllo".into()), logical: false },
        MatArray {
            name: "cells".into(),
            dims: vec![1, 2],
            value: MatValue::Cell(vec![
                MatArray::f64_matrix("", 1, 1, vec![7.0]),
                MatArray { name: String::new(), dims: vec![1, 2], value: MatValue::Char("ab".into()), logical: false },
            ]),
            logical: false,
        },
        MatArray {
            name: "st".into(),
            dims: vec![1, 2],
            value: MatValue::Struct {
                fields: vec!["a".into(), "longer_name".into()],
                values: vec![
                    MatArray::f64_matrix("", 1, 1, vec![1.0]),
                    MatArray::f64_matrix("", 1, 2, vec![2.0, 3.0]),
                    MatArray::f64_matrix("", 1, 1, vec![4.0]),
                    MatArray::numeric("", vec![1, 1], NumData::I32(vec![5])),
                ],
            },
            logical: false,
        },
    ];
    let mut b = MatArray::numeric("mask", vec![1, 3], NumData::U8(vec![1, 0, 1]));
    b.logical = true;
    arrays.push(b);
    arrays.push(MatArray {
        name: "z".into(),
        dims: vec![1, 2],
        value: MatValue::Numeric { real: NumData::F64(vec![1.0, 2.0]), imag: Some(NumData::F64(vec![-1.0, 0.5])) },
        logical: false,
    });
    arrays
}

fn parse(bytes: &[u8]) -> Result<MatFile, Mat5Error> {
    MatFile::parse(bytes, Path::new("<test>"), Limits::default())
}

#[test]
fn round_trip_every_kind_compressed_and_not() {
    let arrays = sample_arrays();
    for compress in [false, true] {
        let bytes = to_bytes(&arrays, compress).unwrap();
        let f = parse(&bytes).unwrap();
        assert_eq!(f.arrays, arrays, "compress = {compress}");
        assert!(f.description.starts_with("MATLAB 5.0 MAT-file"));
        // Deterministic output.
        assert_eq!(to_bytes(&arrays, compress).unwrap(), bytes);
    }
    let f = parse(&to_bytes(&arrays, true).unwrap()).unwrap();
    assert_eq!(f.get("d").unwrap().real().unwrap().to_f64()[5], 6.5);
    assert_eq!(f.get("st").unwrap().field("longer_name", 1).unwrap().real(), Some(&NumData::I32(vec![5])));
    assert_eq!((f.get("nd").unwrap().rows(), f.get("nd").unwrap().cols()), (2, 4));
    assert!(f.get("z").unwrap().is_complex());
}

#[test]
fn file_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.mat");
    hifihead_morph::mat5::write(&p, &sample_arrays(), true).unwrap();
    assert_eq!(MatFile::read(&p).unwrap().arrays, sample_arrays());
    assert!(matches!(MatFile::read(&dir.path().join("missing.mat")), Err(Mat5Error::Io { .. })));
}

/// A big-endian file written by hand: one 2×1 double matrix `x`, stored as miUINT8
/// (MATLAB stores small integers compactly; the reader converts to the class).
#[test]
fn big_endian_and_compact_storage() {
    let mut b = vec![b' '; 116];
    b[..10].copy_from_slice(b"MATLAB 5.0");
    b.extend_from_slice(&[0; 8]);
    b.extend_from_slice(&0x0100u16.to_be_bytes());
    b.extend_from_slice(b"MI");
    let mut body = Vec::new();
    body.extend_from_slice(&6u32.to_be_bytes()); // miUINT32
    body.extend_from_slice(&8u32.to_be_bytes());
    body.extend_from_slice(&6u32.to_be_bytes()); // mxDOUBLE
    body.extend_from_slice(&0u32.to_be_bytes());
    body.extend_from_slice(&5u32.to_be_bytes()); // miINT32 dims
    body.extend_from_slice(&8u32.to_be_bytes());
    body.extend_from_slice(&2i32.to_be_bytes());
    body.extend_from_slice(&1i32.to_be_bytes());
    body.extend_from_slice(&((1u32 << 16) | 1).to_be_bytes()); // small miINT8 name "x"
    body.extend_from_slice(&[b'x', 0, 0, 0]);
    body.extend_from_slice(&((2u32 << 16) | 2).to_be_bytes()); // small miUINT8 data [3, 250]
    body.extend_from_slice(&[3, 250, 0, 0]);
    b.extend_from_slice(&14u32.to_be_bytes());
    b.extend_from_slice(&(body.len() as u32).to_be_bytes());
    b.extend_from_slice(&body);
    let f = parse(&b).unwrap();
    assert_eq!(f.get("x").unwrap().real(), Some(&NumData::F64(vec![3.0, 250.0])));
}

#[test]
fn absurd_sizes_are_rejected_before_allocating() {
    // dims 2^31-1 × 2^31-1 doubles with 8 bytes of data.
    let a = MatArray::f64_matrix("big", 1, 1, vec![0.0]);
    let mut bytes = to_bytes(&[a], false).unwrap();
    // The dims element follows the 16-byte flags element inside the matrix (offset 128+8).
    let dims_at = 128 + 8 + 16 + 8;
    bytes[dims_at..dims_at + 4].copy_from_slice(&i32::MAX.to_le_bytes());
    bytes[dims_at + 4..dims_at + 8].copy_from_slice(&i32::MAX.to_le_bytes());
    assert!(matches!(parse(&bytes), Err(Mat5Error::Limit { .. })));
    // A tight limit on decompressed bytes.
    let big = MatArray::f64_matrix("zeros", 1000, 100, vec![0.0; 100_000]);
    let z = to_bytes(&[big], true).unwrap();
    let lim = Limits { max_inflated_bytes: 10_000, ..Limits::default() };
    assert!(matches!(MatFile::parse(&z, Path::new("z"), lim), Err(Mat5Error::Limit { .. })));
    // Deep nesting.
    let mut a = MatArray::f64_matrix("", 1, 1, vec![1.0]);
    for _ in 0..40 {
        a = MatArray { name: String::new(), dims: vec![1, 1], value: MatValue::Cell(vec![a]), logical: false };
    }
    a.name = "deep".into();
    assert!(matches!(parse(&to_bytes(&[a], false).unwrap()), Err(Mat5Error::Limit { .. })));
}

#[test]
fn every_truncation_fails_cleanly() {
    for compress in [false, true] {
        let bytes = to_bytes(&sample_arrays(), compress).unwrap();
        for cut in 0..bytes.len() {
            if let Ok(f) = parse(&bytes[..cut]) {
                // A cut exactly between elements is a valid shorter file.
                assert!(f.arrays.len() < sample_arrays().len(), "cut {cut}");
            }
        }
    }
}

/// Seeded random inputs: random bytes behind a valid header, and random byte
/// mutations of valid files. Nothing may panic.
#[test]
fn random_bytes_never_panic() {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let valid = [to_bytes(&sample_arrays(), false).unwrap(), to_bytes(&sample_arrays(), true).unwrap()];
    let header = &valid[0][..128];
    for i in 0..3000 {
        let mut b = if i % 3 == 0 {
            let mut b = header.to_vec();
            let n = (next() % 512) as usize;
            b.extend((0..n).map(|_| next() as u8));
            b
        } else {
            valid[i % 2].clone()
        };
        let flips = 1 + next() % 8;
        for _ in 0..flips {
            let at = 128 + (next() as usize) % (b.len() - 128).max(1);
            if at < b.len() {
                b[at] = next() as u8;
            }
        }
        let _ = MatFile::parse(&b, Path::new("<random>"), Limits { max_inflated_bytes: 1 << 24, ..Limits::default() });
    }
}

/// The bad corpus: regenerate with `cargo test -p hifihead-morph --test mat5 -- --ignored`.
#[test]
#[ignore = "writes tests/bad/*.mat; run by hand and review"]
fn regenerate_bad_corpus() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad");
    std::fs::create_dir_all(&dir).unwrap();
    let good = to_bytes(&[MatArray::f64_matrix("x", 2, 2, vec![1.0, 2.0, 3.0, 4.0])], false).unwrap();
    let goodz = to_bytes(&[MatArray::f64_matrix("x", 2, 2, vec![1.0, 2.0, 3.0, 4.0])], true).unwrap();
    let mut files: Vec<(&str, Vec<u8>)> = vec![
        ("empty.mat", vec![]),
        ("short_header.mat", good[..100].to_vec()),
        ("v4_like.mat", vec![0, 0, 0, 0, 2, 0, 0, 0, 2, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0, 0, b'x', 0]),
        ("truncated_matrix.mat", good[..good.len() - 9].to_vec()),
        ("truncated_compressed.mat", goodz[..goodz.len() - 5].to_vec()),
    ];
    let mut hdf5 = vec![0u8; 600];
    hdf5[..19].copy_from_slice(b"MATLAB 7.3 MAT-file");
    hdf5[512..520].copy_from_slice(b"\x89HDF\r\n\x1a\n");
    files.push(("hdf5_v73.mat", hdf5));
    let mut bad_endian = good.clone();
    bad_endian[126..128].copy_from_slice(b"XX");
    files.push(("bad_endian.mat", bad_endian));
    let mut bad_version = good.clone();
    bad_version[124] = 7;
    files.push(("bad_version.mat", bad_version));
    let mut z_garbage = goodz.clone();
    for b in &mut z_garbage[136..146] {
        *b ^= 0x5a;
    }
    files.push(("corrupt_zlib.mat", z_garbage));
    let dims_at = 128 + 8 + 16 + 8;
    let mut neg = good.clone();
    neg[dims_at..dims_at + 4].copy_from_slice(&(-2i32).to_le_bytes());
    files.push(("negative_dim.mat", neg));
    let mut huge = good.clone();
    huge[dims_at..dims_at + 4].copy_from_slice(&i32::MAX.to_le_bytes());
    huge[dims_at + 4..dims_at + 8].copy_from_slice(&i32::MAX.to_le_bytes());
    files.push(("huge_dims.mat", huge));
    let mut wrong_count = good.clone();
    wrong_count[dims_at..dims_at + 4].copy_from_slice(&3i32.to_le_bytes());
    files.push(("data_count_mismatch.mat", wrong_count));
    let mut sparse = good.clone();
    sparse[128 + 8 + 8] = 5; // mxSPARSE_CLASS
    files.push(("sparse.mat", sparse));
    let mut unknown_class = good.clone();
    unknown_class[128 + 8 + 8] = 99;
    files.push(("unknown_class.mat", unknown_class));
    let mut big_tag = good.clone();
    big_tag[132..136].copy_from_slice(&u32::MAX.to_le_bytes());
    files.push(("tag_past_end.mat", big_tag));
    let mut bad_flags = good.clone();
    bad_flags[128 + 8] = 9; // flags element typed miDOUBLE
    files.push(("bad_array_flags.mat", bad_flags));
    let mut small5 = good.clone();
    // The name element "x" is small (at 128+8+16+16); claim 7 bytes in it.
    let name_at = 128 + 8 + 16 + 16;
    small5[name_at..name_at + 4].copy_from_slice(&((7u32 << 16) | 1).to_le_bytes());
    files.push(("small_element_too_long.mat", small5));
    for (name, bytes) in files {
        std::fs::write(dir.join(name), bytes).unwrap();
    }
}

#[test]
fn bad_corpus_fails_cleanly() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "mat") {
            let r = MatFile::read(&p);
            assert!(r.is_err(), "{} should fail, got {r:?}", p.display());
            eprintln!("{}: {}", p.display(), r.unwrap_err());
            n += 1;
        }
    }
    assert!(n >= 10, "bad corpus has only {n} files");
}

/// A file written by scipy.io.savemat (tools/make_mat_fixture.py), read by our reader.
#[test]
fn reads_scipy_written_file() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/scipy_fixture.mat");
    if !p.exists() {
        hifihead_assets::skip_or_fail(format_args!("{} absent (run tools/make_mat_fixture.sh)", p.display()));
        return;
    }
    let f = MatFile::read(&p).unwrap();
    let d = f.get("double_2x3").unwrap();
    assert_eq!(d.dims, vec![2, 3]);
    // scipy writes column-major: [[1,2,3],[4,5,6]] → 1,4,2,5,3,6.
    assert_eq!(d.real().unwrap().to_f64(), vec![1.0, 4.0, 2.0, 5.0, 3.0, 6.0]);
    assert_eq!(f.get("single_row").unwrap().real().unwrap(), &NumData::F32(vec![0.5, 1.5, -2.0]));
    assert_eq!(f.get("int32_col").unwrap().real().unwrap(), &NumData::I32(vec![-7, 0, 7]));
    assert_eq!(f.get("uint8_vals").unwrap().real().unwrap(), &NumData::U8(vec![0, 128, 255]));
    assert_eq!(f.get("nd_2x2x2").unwrap().dims, vec![2, 2, 2]);
    assert!(matches!(&f.get("label").unwrap().value, MatValue::Char(s) if s == "hifihead"));
    let s = f.get("info").unwrap();
    assert_eq!(s.field("scale", 0).unwrap().real().unwrap().to_f64(), vec![2.5]);
    let c = f.get("compressed_big").unwrap();
    assert_eq!(c.numel(), 3000);
    assert_eq!(c.real().unwrap().to_f64()[2999], 2999.0);
}
