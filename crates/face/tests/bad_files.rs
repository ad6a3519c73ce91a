//! Malformed model files fail cleanly: the committed `tests/bad/` corpus, and seeded
//! random truncations / byte corruptions of the real models (when installed).
#![allow(clippy::unwrap_used)]
mod common;

use hifihead_face::dlib::dnn::{parse_net, read_net};
use hifihead_face::dlib::shape_predictor::{parse_shape_predictor, read_shape_predictor};
use hifihead_face::FaceError;
use rand::{Rng, SeedableRng};

#[test]
fn bad_corpus_fails_with_typed_errors() {
    let dir = common::test_file("bad");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        for (reader, r) in
            [("dnn", read_net(&p).map(|_| ())), ("shape predictor", read_shape_predictor(&p).map(|_| ()))]
        {
            match r {
                Err(FaceError::Malformed { path, offset, .. }) => {
                    assert_eq!(path, p);
                    assert!(offset <= std::fs::metadata(&p).unwrap().len());
                }
                other => panic!("{} as {reader}: expected Malformed, got {other:?}", p.display()),
            }
        }
        n += 1;
    }
    assert!(n >= 10, "corpus has {n} files");
    // A missing file is an Io error naming it.
    let missing = dir.join("does-not-exist.dat");
    assert!(matches!(read_net(&missing), Err(FaceError::Io { path, .. }) if path == missing));
}

/// Every strict prefix of a valid file is an error; random corruptions never panic.
fn truncate_and_corrupt<T, E>(data: &[u8], parse: impl Fn(&[u8]) -> Result<T, E>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    assert!(parse(data).is_ok());
    let mut cuts: Vec<usize> = (0..24).map(|_| rng.gen_range(0..data.len())).collect();
    cuts.extend([0, 1, 2, 10, data.len() - 1]);
    for cut in cuts {
        assert!(parse(&data[..cut]).is_err(), "prefix of {cut} bytes parsed");
    }
    let mut extra = data.to_vec();
    extra.push(0);
    assert!(parse(&extra).is_err(), "trailing byte accepted");
    for _ in 0..12 {
        let mut d = data.to_vec();
        for _ in 0..4 {
            let i = rng.gen_range(0..d.len().min(200_000));
            d[i] = rng.gen();
        }
        let _ = parse(&d); // must not panic
    }
}

#[test]
fn detector_model_random_truncation() {
    let Some(p) = common::dlib_model("mmod_human_face_detector") else {
        return;
    };
    truncate_and_corrupt(&std::fs::read(p).unwrap(), parse_net);
}

#[test]
fn shape_predictor_5_random_truncation() {
    let Some(p) = common::dlib_model("shape_predictor_5_face_landmarks") else {
        return;
    };
    truncate_and_corrupt(&std::fs::read(p).unwrap(), parse_shape_predictor);
}

#[test]
fn random_bytes_never_panic() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for len in [0usize, 1, 2, 5, 17, 100, 1000, 5000] {
        for _ in 0..20 {
            let d: Vec<u8> = (0..len).map(|_| rng.gen()).collect();
            assert!(parse_net(&d).is_err());
            assert!(parse_shape_predictor(&d).is_err());
        }
    }
}
