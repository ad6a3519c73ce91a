#![no_main]
//! Fuzz target `export_gltf`: what it feeds to which parser is in `fuzz/entries.rs`.
use libfuzzer_sys::fuzz_target;

#[path = "../entries.rs"]
mod entries;

fuzz_target!(|data: &[u8]| entries::run("export_gltf", data));
