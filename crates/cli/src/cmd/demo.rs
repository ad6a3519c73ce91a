//! `hifihead demo`: setup, then synthesise a capture, build the avatar, evaluate it and
//! write OUT/. Today only the setup part exists: the command installs the assets and
//! then exits 1 with "not implemented yet: demo".

use std::path::PathBuf;

use anyhow::Context;
use hifihead_assets::AssetStore;

use crate::util::{check_output_dir, CliError, CmdResult, Ctx};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output folder.
    #[arg(short, long)]
    pub out: PathBuf,
    /// Replace an existing output folder.
    #[arg(long)]
    pub force: bool,
}

pub fn run(args: &Args, ctx: &Ctx) -> CmdResult {
    check_output_dir(&args.out, args.force)?;
    let store = AssetStore::open(ctx.home.clone()).map_err(CliError::usage)?;
    let report = store.ensure().context("demo: setup").map_err(CliError::failure)?;
    tracing::info!("assets ready in {} ({} files)", report.home.display(), report.file_count());
    Err(CliError::not_implemented("demo (synth → build → eval); setup ran and the assets are installed"))
}
