//! `hifihead build`: the main job (`hifihead_pipeline::build`): capture → selected
//! views → fitted, refined head → avatar folder with `report.json`.
//!
//! Exit 2: the capture cannot be read, bad options, or OUT exists without `--force`;
//! exit 1: processing failed (no face, no front view, a diverged fit), the message
//! names the stage.

use std::path::PathBuf;

use anyhow::anyhow;
use hifihead_fit::{FitOptions, Losses, Refine};
use hifihead_texture::TextureMethod;

use crate::cmd::select::parse_intrinsics;
use crate::util::{check_output, require_input, CliError, CmdResult, Ctx, Outcome, StageBars};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The capture (folder, .r3d, hifi3dface layout, or a single frame).
    pub capture: PathBuf,
    /// Output folder.
    #[arg(short, long)]
    pub out: PathBuf,
    /// Morphable model file (default: the built-in default model).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Replace an existing output folder.
    #[arg(long)]
    pub force: bool,
    /// Colour intrinsics fx,fy,cx,cy (for layouts that do not store them).
    #[arg(long, value_name = "FX,FY,CX,CY")]
    pub intrinsics: Option<String>,
    /// Loss terms of the optimisation, any of rgb,dep,id,lan,reg (paper §5.2).
    #[arg(long, default_value = "rgb,dep,id,lan,reg")]
    pub losses: String,
    /// Use at most N of the selected views (front first).
    #[arg(long, value_name = "N")]
    pub views: Option<usize>,
    /// Skip the initial fit of paper §5.1 (start from the mean face).
    #[arg(long)]
    pub no_initial_fit: bool,
    /// Refinement past the model: none or depth.
    #[arg(long, default_value = "depth")]
    pub refine: String,
    /// Optimisation iterations (the paper: 150).
    #[arg(long, default_value_t = 150)]
    pub iterations: usize,
    /// Recompute the identity loss's gradient every N iterations and reuse it in
    /// between (the descriptor is the optimisation's dearest term).
    #[arg(long, value_name = "N", default_value_t = FitOptions::default().id_every)]
    pub id_every: usize,
    /// Render the first N iterations at half resolution (coarse to fine).
    #[arg(long, value_name = "N", default_value_t = FitOptions::default().coarse_iterations)]
    pub coarse_iterations: usize,
    /// Fit a coloured SH light per view (27 coefficients) instead of a grey one (the
    /// same 9 for the three channels, as from a white-balanced camera).
    #[arg(long)]
    pub coloured_light: bool,
    /// Do not write OUT/debug/ (overlays, depth residuals, loss curves, selection sheet).
    #[arg(long)]
    pub no_debug: bool,
    /// Write the fitted head alone (no completion, blendshapes, eyes, teeth or hair).
    #[arg(long)]
    pub no_rig: bool,
    /// Hair: none, auto (style and colour from the front photo), or a procedural style:
    /// buzz, short, medium, bob, long, tied.
    #[arg(long, default_value = "auto")]
    pub hair: String,
    /// How the albedo is made: full (the model albedo at the fit + the fine detail all
    /// the delit photos agree on + procedural detail; normal map from the regional fit
    /// of the model's pyramid bases), unwrap-only (delit photos, holes filled),
    /// fit-only (the model albedo) or regional (the regional fit alone, §6.2).
    #[arg(long, default_value = "full", value_name = "full|unwrap-only|fit-only|regional")]
    pub texture: String,
    /// A `hifihead train-detail` checkpoint: its networks refine the full maps (paper
    /// §6.3) in place of the procedural detail layer.
    #[arg(long, value_name = "FILE")]
    pub detail_model: Option<PathBuf>,
    /// Keep the fit's own albedo lightness: by default it is set from the skin's
    /// chromaticity (the light–albedo scale the photos cannot fix; report.json's
    /// texture.skin_tone says by how much).
    #[arg(long)]
    pub no_skin_tone_prior: bool,
}

pub fn run(args: &Args, ctx: &Ctx) -> CmdResult {
    require_input(&args.capture, "capture")?;
    if let Some(m) = &args.model {
        require_input(m, "model")?;
    }
    if let Some(m) = &args.detail_model {
        require_input(m, "detail model")?;
    }
    check_output(&args.out, args.force)?;
    let intrinsics = args.intrinsics.as_deref().map(parse_intrinsics).transpose()?;
    let losses = Losses::parse(&args.losses).map_err(|e| CliError::usage(anyhow!("--losses: {e}")))?;
    let refine = Refine::parse(&args.refine).map_err(|e| CliError::usage(anyhow!(e)))?;
    let hair = hifihead_rig::HairChoice::parse(&args.hair).ok_or_else(|| {
        CliError::usage(anyhow!(
            "--hair must be none, auto, buzz, short, medium, bob, long or tied, got '{}'",
            args.hair
        ))
    })?;
    let texture = TextureMethod::parse(&args.texture).map_err(|e| CliError::usage(anyhow!(e)))?;
    if args.views == Some(0) {
        return Err(CliError::usage(anyhow!("--views must be at least 1")));
    }
    if args.iterations > 10_000 {
        return Err(CliError::usage(anyhow!("--iterations must be at most 10000, got {}", args.iterations)));
    }
    if args.id_every == 0 {
        return Err(CliError::usage(anyhow!("--id-every must be at least 1")));
    }
    // Fail fast on an unreadable capture (its first frame decoded too), before setup
    // (which may build the model).
    hifihead_capture::open_capture(&args.capture, &hifihead_capture::OpenOptions { intrinsics, ..Default::default() })
        .and_then(|c| c.check_first_frame())
        .map_err(|e| CliError::usage(anyhow!("cannot read capture {}: {e}", args.capture.display())))?;
    let installed = crate::cmd::setup::ensure_all(ctx, false, "build: setup")?;
    let model_path = args.model.clone().unwrap_or_else(|| installed.model_path.clone());
    let fit = FitOptions {
        losses,
        initial_fit: !args.no_initial_fit,
        refine,
        iterations: args.iterations,
        id_every: args.id_every,
        coarse_iterations: args.coarse_iterations,
        grey_light: !args.coloured_light,
        ..Default::default()
    };
    let mut inputs =
        hifihead_pipeline::build::BuildInputs::new(&installed.store, &model_path, &args.capture, &args.out);
    inputs.force = args.force;
    inputs.intrinsics = intrinsics;
    inputs.fit = fit;
    inputs.views = args.views;
    inputs.debug = !args.no_debug;
    inputs.rig = !args.no_rig;
    inputs.hair = hair;
    inputs.texture = texture;
    inputs.detail_model = args.detail_model.clone();
    inputs.skin_tone_prior = !args.no_skin_tone_prior;
    use hifihead_pipeline::build::{Progress, STAGES};
    let mut bars = StageBars::new(ctx, "hifihead build", STAGES.len());
    let report = hifihead_pipeline::build::run_build(&inputs, |p| match p {
        Progress::Stage { index, message } => bars.stage(index, Progress::stage_name(index), message),
        Progress::Step { done, total } => bars.step(done, total),
    });
    if report.is_ok() {
        bars.finish();
    }
    drop(bars); // a failed stage's bar is left where it stopped
    let report = report.map_err(CliError::pipeline)?;
    Ok(Outcome::new(report.json, report.text))
}
