//! Fuzz the `.npy` parser.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = hifihead_capture::npy::parse_npy(data, std::path::Path::new("fuzz.npy"));
});
