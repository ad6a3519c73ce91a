//! `hifihead demo`: setup (assets + default model), then the built stages end to end
//! on a synthetic capture (see `hifihead_pipeline::demo`), written to OUT/.

use std::path::PathBuf;

use crate::util::{check_output, CliError, CmdResult, Ctx, Outcome};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output folder.
    #[arg(short, long)]
    pub out: PathBuf,
    /// Replace an existing output folder.
    #[arg(long)]
    pub force: bool,
    /// Seed of the synthetic subject and capture.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Frames of the synthetic capture.
    #[arg(long, default_value_t = 250)]
    pub frames: usize,
}

pub fn run(args: &Args, ctx: &Ctx) -> CmdResult {
    // Before setup, which may take minutes; the demo checks again when it starts.
    check_output(&args.out, args.force)?;
    if args.frames == 0 || args.frames > 10_000 {
        return Err(CliError::usage(anyhow::anyhow!("--frames must be 1..=10000, got {}", args.frames)));
    }
    let installed = crate::cmd::setup::ensure_all(ctx, false, "demo: setup")?;
    let mut inputs = hifihead_pipeline::demo::DemoInputs::new(&installed.store, &installed.model_path, &args.out);
    inputs.force = args.force;
    inputs.seed = args.seed;
    inputs.frames = args.frames;
    let report = hifihead_pipeline::demo::run_demo(&inputs).map_err(CliError::pipeline)?;
    Ok(Outcome::new(report.json, report.text))
}
