#![no_main]
//! Any bytes: the ply reader returns Ok or a typed error, never panics.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = hifihead_export::ply::parse_ply(data, std::path::Path::new("fuzz.ply"));
});
