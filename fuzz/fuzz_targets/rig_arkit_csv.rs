#![no_main]
//! Fuzz target `rig_arkit_csv`: what it feeds to which parser is in `fuzz/entries.rs`.
use libfuzzer_sys::fuzz_target;

#[path = "../entries.rs"]
mod entries;

fuzz_target!(|data: &[u8]| entries::run("rig_arkit_csv", data));
