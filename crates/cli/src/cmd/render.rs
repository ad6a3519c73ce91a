//! `hifihead render`.

use std::path::PathBuf;

use crate::util::{CliError, CmdResult, Ctx};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// An avatar GLB.
    pub avatar: PathBuf,
    /// Output PNG.
    #[arg(short, long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub yaw: f64,
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub pitch: f64,
    #[arg(long, default_value_t = 512)]
    pub size: usize,
    /// Render K views around the head into one sheet.
    #[arg(long)]
    pub turntable: Option<usize>,
}

pub fn run(_args: &Args, _ctx: &Ctx) -> CmdResult {
    Err(CliError::not_implemented("render"))
}
