//! `hifihead select`.

use std::path::PathBuf;

use crate::util::{require_input, CliError, CmdResult, Ctx};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The capture.
    pub capture: PathBuf,
}

pub fn run(args: &Args, _ctx: &Ctx) -> CmdResult {
    require_input(&args.capture, "capture")?;
    Err(CliError::not_implemented("selection"))
}
