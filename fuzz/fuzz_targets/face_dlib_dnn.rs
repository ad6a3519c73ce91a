#![no_main]
//! dlib DNN reader (`mmod_human_face_detector.dat`, ResNet descriptor): any bytes must
//! give Ok or a typed error, never a panic or a huge allocation.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = hifihead_face::dlib::dnn::parse_net(data);
});
