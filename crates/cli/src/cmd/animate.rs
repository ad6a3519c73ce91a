//! `hifihead animate`: an ARKit blendshape recording (CSV, e.g. from Live Link Face)
//! becomes a glTF animation of an avatar's morph targets (`hifihead_pipeline::animate`).
//!
//! Exit 2: the avatar or the recording cannot be read or is malformed (the message names
//! the file and the line), bad options, or OUT exists without `--force`.

use std::path::PathBuf;

use crate::util::{require_input, CliError, CmdResult, Ctx, Outcome};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The avatar (`avatar.glb` of `hifihead build`).
    pub avatar: PathBuf,
    /// The recording: a CSV with a time column and one column per ARKit blendshape.
    #[arg(long, value_name = "FILE.csv")]
    pub arkit: PathBuf,
    /// The animated GLB to write.
    #[arg(short, long)]
    pub out: PathBuf,
    /// Replace an existing OUT.
    #[arg(long)]
    pub force: bool,
    /// Frame rate of HH:MM:SS:FF timecodes.
    #[arg(long, default_value_t = 60.0)]
    pub fps: f64,
    /// The preview strip PNG (default: OUT with .png).
    #[arg(long)]
    pub preview: Option<PathBuf>,
    /// Moments of the recording in the preview strip.
    #[arg(long, default_value_t = 6)]
    pub preview_frames: usize,
}

pub fn run(args: &Args, _ctx: &Ctx) -> CmdResult {
    require_input(&args.avatar, "avatar")?;
    require_input(&args.arkit, "recording")?;
    if args.preview_frames == 0 || args.preview_frames > 16 {
        return Err(CliError::usage(anyhow::anyhow!("--preview-frames must be between 1 and 16")));
    }
    let inputs = hifihead_pipeline::animate::AnimateInputs {
        avatar: &args.avatar,
        recording: &args.arkit,
        out: &args.out,
        force: args.force,
        fps: args.fps,
        preview: args.preview.clone(),
        preview_frames: args.preview_frames,
    };
    let report = hifihead_pipeline::animate::run_animate(&inputs).map_err(CliError::pipeline)?;
    Ok(Outcome::new(report.json, report.text))
}
