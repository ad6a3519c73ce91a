//! `hifihead demo`: setup, then synthesise a capture, build the avatar, evaluate it and
//! write OUT/. Today only the setup part exists: the command installs the assets and
//! the default model (as `setup` does) and then exits 1 with "not implemented yet: demo".

use std::path::PathBuf;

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
    let installed = crate::cmd::setup::ensure_all(ctx, false, "demo: setup")?;
    tracing::info!(
        "assets ready in {} ({} files), default model {}",
        installed.store.home().display(),
        installed.report.file_count(),
        installed.model_path.display()
    );
    Err(CliError::not_implemented("demo (synth → build → eval); setup ran: assets and default model are installed"))
}
