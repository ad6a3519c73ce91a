#![no_main]
//! MAT v5 reader: any bytes give Ok or a typed error, never a panic.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let limits = hifihead_morph::mat5::Limits { max_inflated_bytes: 64 << 20, ..Default::default() };
    let _ = hifihead_morph::mat5::MatFile::parse(data, std::path::Path::new("<fuzz>"), limits);
});
