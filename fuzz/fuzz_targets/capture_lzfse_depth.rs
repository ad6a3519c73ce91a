//! Fuzz the LZFSE float32 depth decoder; the first two bytes choose the size.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if data.len() < 2 {
        return;
    }
    let (w, h) = (1 + data[0] as usize, 1 + data[1] as usize);
    let _ = hifihead_capture::r3d::decode_depth(&data[2..], w, h, std::path::Path::new("fuzz.depth"));
});
