//! `hifihead eval`.

use std::path::PathBuf;

use crate::util::{CliError, CmdResult, Ctx};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A build output folder or a mesh file.
    pub result: PathBuf,
    /// The ground-truth capture.
    #[arg(long)]
    pub gt: PathBuf,
}

pub fn run(_args: &Args, _ctx: &Ctx) -> CmdResult {
    Err(CliError::not_implemented("eval"))
}
