#![no_main]
//! Fuzz target `morph_makehuman`: what it feeds to which parser is in `fuzz/entries.rs`.
use libfuzzer_sys::fuzz_target;

#[path = "../entries.rs"]
mod entries;

fuzz_target!(|data: &[u8]| entries::run("morph_makehuman", data));
