#![no_main]
//! Model file decoder: any bytes give Ok or a typed error, never a panic.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let opts = hifihead_morph::LoadOptions { verify_checksums: true };
    let _ = hifihead_morph::MorphableModel::from_bytes(data.to_vec(), std::path::Path::new("<fuzz>"), opts);
});
