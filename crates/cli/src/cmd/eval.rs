//! `hifihead eval`.

use std::path::PathBuf;

use crate::util::{CliError, CmdResult, Ctx, Outcome};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A build output folder (holding avatar.obj) or a mesh file.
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
    let gt = hifihead_eval::io::load_ground_truth(&args.gt).map_err(CliError::usage)?;
    let pred = hifihead_eval::io::load_prediction(&args.result).map_err(CliError::usage)?;
    let mut opts = hifihead_eval::EvalOptions::default();
    opts.icp.with_scale = args.scale;
    let geo = hifihead_eval::evaluate_geometry(&gt, &pred, &opts).map_err(CliError::failure)?;
    let psnr = match (&gt.albedo, &pred.albedo) {
        (Some(a), Some(b)) if hifihead_eval::same_uv_layout(&gt.mesh, &pred.mesh) => {
            let mask = hifihead_eval::face_uv_mask(&gt.mesh, &gt.face, a.width(), a.height());
            hifihead_eval::albedo_psnr(a, b, &mask)
        }
        _ => None,
    };
    let heat_path = match &args.heatmap {
        Some(p) => p.clone(),
        None if args.result.is_dir() => args.result.join("eval_heatmap.png"),
        None => args.result.with_file_name(format!(
            "{}_eval_heatmap.png",
            args.result.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
        )),
    };
    let img = hifihead_eval::heatmap::render_heatmap(&gt.mesh, &geo.errors_mm, args.heatmap_max_mm, 512);
    hifihead_core::io::write_srgb(&heat_path, &img)
        .map_err(|e| CliError::failure(anyhow::anyhow!("eval: writing the heat-map: {e}")))?;
    let json = hifihead_eval::io::report_json(&geo, psnr, Some(&heat_path));
    let r = &geo.report;
    let mut text = format!(
        "geometry: mean {:.3} mm, median {:.3} mm, std {:.3} mm over {} points ({})\n  nose {:.3}  mouth {:.3}  forehead {:.3}  cheek {:.3} mm",
        r.mean_mm, r.median_mm, r.std_mm, r.points, r.alignment, r.regions.nose, r.regions.mouth, r.regions.forehead, r.regions.cheek
    );
    if let Some(p) = psnr {
        text.push_str(&format!("\nalbedo: PSNR {p:.2} dB over the face region"));
    }
    text.push_str(&format!("\nheat-map: {}", heat_path.display()));
    Ok(Outcome::new(json, text))
}
