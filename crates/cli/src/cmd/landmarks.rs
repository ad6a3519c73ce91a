//! `hifihead landmarks`.

use std::path::PathBuf;

use crate::util::{CliError, CmdResult, Ctx};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Images to analyse.
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
    /// Also compute 128-D face descriptors.
    #[arg(long)]
    pub descriptor: bool,
    /// Skip detection and use this box: L,T,R,B.
    #[arg(long, value_name = "L,T,R,B")]
    pub r#box: Option<String>,
    /// Detector upsampling steps (dlib meaning).
    #[arg(long, default_value_t = 0)]
    pub upsample: u32,
}

pub fn run(_args: &Args, _ctx: &Ctx) -> CmdResult {
    Err(CliError::not_implemented("landmarks"))
}
