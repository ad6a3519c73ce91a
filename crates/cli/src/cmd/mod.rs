//! One module per subcommand: its `Args` and a `run` that calls the library.

pub mod animate;
pub mod bench;
pub mod build;
pub mod demo;
pub mod eval;
pub mod landmarks;
pub mod model;
pub mod render;
pub mod select;
pub mod setup;
pub mod synth;
pub mod train_detail;
