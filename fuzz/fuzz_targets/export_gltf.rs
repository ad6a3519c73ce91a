#![no_main]
//! Any bytes: the gltf reader returns Ok or a typed error, never panics.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = hifihead_export::glb::parse_gltf(data, std::path::Path::new("fuzz.gltf"));
});
