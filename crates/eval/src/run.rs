//! The one evaluation routine: a result against a capture's ground truth, as
//! `hifihead eval` runs it and the demo reports it.

use std::path::{Path, PathBuf};

use crate::{
    albedo_psnr, evaluate_geometry, face_uv_mask, heatmap, io, same_uv_layout, surface_albedo_psnr, EvalError,
    EvalOptions, GeometryResult, GroundTruth, Result, SurfacePsnr, SURFACE_PSNR_MAX_DISTANCE_M,
};

/// What to evaluate.
#[derive(Clone, Debug)]
pub struct EvalRequest {
    /// A result folder (holding `avatar.obj` or `avatar.glb`, optionally `albedo.png`
    /// and `landmarks3d.json`) or a mesh file ([`io`] module doc).
    pub result: PathBuf,
    /// The capture whose `gt/` is the ground truth.
    pub ground_truth: PathBuf,
    /// Where to write the heat-map PNG; `None`: [`default_heatmap_path`].
    pub heatmap: Option<PathBuf>,
    /// Colour scale of the heat-map: red at this error (mm).
    pub heatmap_max_mm: f64,
    /// Side of the heat-map in pixels.
    pub heatmap_size: usize,
    pub options: EvalOptions,
}

impl EvalRequest {
    /// The defaults of `hifihead eval`: heat-map beside the result, red at 3 mm, 512².
    pub fn new(result: impl Into<PathBuf>, ground_truth: impl Into<PathBuf>) -> Self {
        EvalRequest {
            result: result.into(),
            ground_truth: ground_truth.into(),
            heatmap: None,
            heatmap_max_mm: 3.0,
            heatmap_size: 512,
            options: EvalOptions::default(),
        }
    }
}

/// What [`evaluate`] measured and wrote.
#[derive(Clone, Debug)]
pub struct Evaluation {
    pub ground_truth: GroundTruth,
    pub geometry: GeometryResult,
    /// Albedo PSNR (dB) over the face region's texels, when both sides have an albedo
    /// map in one UV layout.
    pub albedo_psnr_db: Option<f64>,
    /// The albedo compared on the surface ([`surface_albedo_psnr`]), when both sides
    /// have an albedo map (any UV layouts).
    pub surface_albedo: Option<SurfacePsnr>,
    /// The heat-map written.
    pub heatmap: PathBuf,
    /// The `eval --json` document ([`io::report_json`]).
    pub json: serde_json::Value,
    /// A summary for people.
    pub text: String,
}

/// `eval_heatmap.png` in a result folder, or `<stem>_eval_heatmap.png` beside a mesh file.
pub fn default_heatmap_path(result: &Path) -> PathBuf {
    if result.is_dir() {
        return result.join("eval_heatmap.png");
    }
    let stem = result.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    result.with_file_name(format!("{stem}_eval_heatmap.png"))
}

/// Loads the ground truth and the result, runs the NoW-style geometry protocol and the
/// albedo PSNR, writes the heat-map and builds the report.
pub fn evaluate(req: &EvalRequest) -> Result<Evaluation> {
    let gt = io::load_ground_truth(&req.ground_truth)?;
    let pred = io::load_prediction(&req.result)?;
    let geo = evaluate_geometry(&gt, &pred, &req.options)?;
    let psnr = match (&gt.albedo, &pred.albedo) {
        (Some(a), Some(b)) if same_uv_layout(&gt.mesh, &pred.mesh) => {
            let mask = face_uv_mask(&gt.mesh, &gt.face, a.width(), a.height());
            albedo_psnr(a, b, &mask)
        }
        _ => None,
    };
    let surface = match (&gt.albedo, &pred.albedo) {
        (Some(a), Some(b)) => surface_albedo_psnr(&gt.mesh, &gt.face, a, &pred.mesh, b, &geo.gt_to_pred),
        _ => None,
    };
    let heat_path = req.heatmap.clone().unwrap_or_else(|| default_heatmap_path(&req.result));
    let img = heatmap::render_heatmap(&gt.mesh, &geo.errors_mm, req.heatmap_max_mm, req.heatmap_size.max(16));
    hifihead_core::io::write_srgb(&heat_path, &img).map_err(EvalError::WriteHeatmap)?;
    let json = io::report_json(&geo, psnr, surface.as_ref(), Some(&heat_path));
    let r = &geo.report;
    let mut text = format!(
        "geometry: mean {:.3} mm, median {:.3} mm, std {:.3} mm over {} points ({})\n  nose {:.3}  mouth {:.3}  forehead {:.3}  cheek {:.3} mm",
        r.mean_mm,
        r.median_mm,
        r.std_mm,
        r.points,
        r.alignment,
        r.regions.nose,
        r.regions.mouth,
        r.regions.forehead,
        r.regions.cheek
    );
    text.push_str(&format!(
        "\n  area-weighted mean {:.3} mm\n  reverse (result -> ground truth face): mean {:.3} mm, median {:.3} mm, std {:.3} mm over {} result points",
        r.area_weighted_mean_mm, r.reverse.mean_mm, r.reverse.median_mm, r.reverse.std_mm, r.reverse.count
    ));
    if let Some(c) = r.correspondence {
        let o = c.mean_offset_mm;
        text.push_str(&format!(
            "\n  same-vertex distance (the fit's slide along the surface): mean {:.2} mm, median {:.2} mm, mean offset ({:.2}, {:.2}, {:.2}) mm",
            c.mean_mm, c.median_mm, o[0], o[1], o[2]
        ));
    }
    match psnr {
        Some(p) => text.push_str(&format!("\nalbedo: PSNR {p:.2} dB over the face region")),
        None => text.push_str("\nalbedo: not compared texel by texel (no albedo map on both sides in one UV layout)"),
    }
    if let Some(s) = &surface {
        text.push_str(&format!(
            "\nalbedo on the surface: PSNR {:.2} dB over {} face texels ({:.1} % matched within {} mm)",
            s.psnr_db,
            s.texels,
            100.0 * s.matched_fraction,
            SURFACE_PSNR_MAX_DISTANCE_M * 1e3
        ));
    }
    text.push_str(&format!("\nheat-map: {}", heat_path.display()));
    Ok(Evaluation {
        ground_truth: gt,
        geometry: geo,
        albedo_psnr_db: psnr,
        surface_albedo: surface,
        heatmap: heat_path,
        json,
        text,
    })
}
