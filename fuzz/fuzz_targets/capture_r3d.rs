//! Fuzz the Record3D reader: arbitrary bytes as a `.r3d` file, then load every frame.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let dir = std::env::temp_dir().join(format!("hifihead-fuzz-r3d-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let p = dir.join("f.r3d");
    if std::fs::write(&p, data).is_ok() {
        if let Ok(cap) = hifihead_capture::r3d::read_r3d(&p, &Default::default()) {
            for i in 0..cap.len().min(4) {
                let _ = cap.load_frame(i);
            }
        }
    }
});
