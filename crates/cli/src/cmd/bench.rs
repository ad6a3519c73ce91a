//! `hifihead bench`.

use crate::util::{CliError, CmdResult, Ctx};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// quick or full.
    #[arg(long, default_value = "quick")]
    pub suite: String,
}

pub fn run(_args: &Args, _ctx: &Ctx) -> CmdResult {
    Err(CliError::not_implemented("bench"))
}
