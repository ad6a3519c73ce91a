//! `hifihead bench`.

use crate::util::{CliError, CmdResult, Ctx};

/// Which benchmark suite to run.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Suite {
    Quick,
    Full,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// quick or full.
    #[arg(long, value_enum, default_value = "quick")]
    pub suite: Suite,
}

pub fn run(_args: &Args, _ctx: &Ctx) -> CmdResult {
    Err(CliError::not_implemented("bench"))
}
