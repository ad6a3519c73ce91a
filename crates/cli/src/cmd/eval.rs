//! `hifihead eval`: one call of `hifihead_eval::evaluate` (the routine the demo uses too).

use std::path::PathBuf;

use crate::util::{CliError, CmdResult, Ctx, Outcome};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A build output folder (holding avatar.obj or avatar.glb, optionally albedo.png
    /// and landmarks3d.json) or a mesh file; a capture folder is refused.
    pub result: PathBuf,
    /// The ground-truth capture (a synthetic capture folder with gt/).
    #[arg(long)]
    pub gt: PathBuf,
    /// Where to write the error heat-map PNG (default: eval_heatmap.png in the
    /// result folder, or beside the mesh file).
    #[arg(long)]
    pub heatmap: Option<PathBuf>,
    /// Colour scale of the heat-map: red at this error (mm).
    #[arg(long, default_value_t = 3.0)]
    pub heatmap_max_mm: f64,
    /// Allow a scale in the alignment (similarity instead of rigid).
    #[arg(long)]
    pub scale: bool,
}

pub fn run(args: &Args, _ctx: &Ctx) -> CmdResult {
    if !(args.heatmap_max_mm.is_finite() && args.heatmap_max_mm > 0.0) {
        return Err(CliError::usage(anyhow::anyhow!("--heatmap-max-mm must be a positive number")));
    }
    let mut request = hifihead_eval::EvalRequest::new(&args.result, &args.gt);
    request.heatmap = args.heatmap.clone();
    request.heatmap_max_mm = args.heatmap_max_mm;
    request.options.icp.with_scale = args.scale;
    let e = hifihead_eval::evaluate(&request).map_err(CliError::eval)?;
    Ok(Outcome::new(e.json, e.text))
}
