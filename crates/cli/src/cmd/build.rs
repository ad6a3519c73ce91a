//! `hifihead build`.

use std::path::PathBuf;

use crate::util::{check_output, require_input, CliError, CmdResult, Ctx};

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

pub fn run(args: &Args, _ctx: &Ctx) -> CmdResult {
    require_input(&args.capture, "capture")?;
    if let Some(m) = &args.model {
        require_input(m, "model")?;
    }
    check_output(&args.out, args.force)?;
    Err(CliError::not_implemented("build"))
}
