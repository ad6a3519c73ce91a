//! `hifihead build`.

use std::path::PathBuf;

use crate::util::{CliError, CmdResult, Ctx};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The capture (folder, .r3d, hifi3dface layout, or a single frame).
    pub capture: PathBuf,
    /// Output folder.
    #[arg(short, long)]
    pub out: PathBuf,
    /// Morphable model file (default: the built-in default model).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Replace an existing output folder.
    #[arg(long)]
    pub force: bool,
}

pub fn run(_args: &Args, _ctx: &Ctx) -> CmdResult {
    Err(CliError::not_implemented("build"))
}
