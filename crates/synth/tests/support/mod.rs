//! Shared by the synth tests and examples.
pub mod realism;
