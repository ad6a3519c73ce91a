#![no_main]
//! Any bytes: the obj reader returns Ok or a typed error, never panics.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = hifihead_export::obj::parse_obj(data, std::path::Path::new("fuzz.obj"));
});
