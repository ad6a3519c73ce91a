#![no_main]
//! dlib shape predictor reader (`shape_predictor_*.dat`).
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = hifihead_face::dlib::shape_predictor::parse_shape_predictor(data);
});
