#![no_main]
//! MakeHuman asset parsers (targets, hm08.mirror, base OBJ, label YAML): any text gives
//! Ok or a typed error, never a panic.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let p = std::path::Path::new("<fuzz>");
    let s = String::from_utf8_lossy(data);
    let _ = hifihead_builder::makehuman::parse_target(&s, 1000, p);
    let _ = hifihead_builder::makehuman::parse_mirror(&s, 100, p);
    let _ = hifihead_builder::makehuman::parse_base_obj(&s, p);
    let _ = hifihead_builder::makehuman::parse_label_yaml(&s, p);
});
