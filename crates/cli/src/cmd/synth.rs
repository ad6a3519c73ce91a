//! `hifihead synth`.

use std::path::PathBuf;

use crate::util::{CliError, CmdResult, Ctx};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output capture folder.
    #[arg(short, long)]
    pub out: PathBuf,
    /// `random` or a mesh file (OBJ/PLY/GLB).
    #[arg(long, default_value = "random")]
    pub subject: String,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, default_value_t = 250)]
    pub frames: usize,
    /// WIDTHxHEIGHT.
    #[arg(long, default_value = "640x480")]
    pub resolution: String,
    /// Lighting variation level.
    #[arg(long, default_value_t = 1)]
    pub lighting: u32,
    /// Also write a contact-sheet PNG.
    #[arg(long)]
    pub preview: bool,
    /// Replace an existing output folder.
    #[arg(long)]
    pub force: bool,
}

pub fn run(_args: &Args, _ctx: &Ctx) -> CmdResult {
    Err(CliError::not_implemented("synth"))
}
