//! `hifihead setup`.

use crate::util::{CliError, CmdResult, Ctx};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Rebuild the default model even when it is cached.
    #[arg(long)]
    pub force: bool,
}

pub fn run(_args: &Args, _ctx: &Ctx) -> CmdResult {
    Err(CliError::not_implemented("assets"))
}
