//! `hifihead select`: frame selection only (paper §4, `hifihead_capture::select`).
//!
//! JSON: `{"frames", "selected": [{"frame", "group", "yaw_deg", "pitch_deg", "roll_deg",
//! "blur", "inliers", "correspondences", "rigid_rms_mm"}], "screened": {"no_face",
//! "extreme_pose", "eyes_closed", "mouth_open", "between_groups", "far_from_centre",
//! "blurred", "no_depth", "non_rigid", "unreadable"}, "groups": {...}, "warnings": [...],
//! "timings_s": {...}}` (+ `"contact_sheet"` with `--debug-dir`).
//! Exit 2: the capture cannot be read (the message names the file); exit 1: no face,
//! no usable front view, or a face-analysis failure.

use std::path::PathBuf;

use anyhow::{anyhow, Context};
use hifihead_assets::{AssetStore, DlibModel};
use hifihead_capture::select::{select_frames, sheet, FaceModels, SelectError, SelectOptions};
use hifihead_capture::{open_capture, OpenOptions};
use hifihead_face::detect::FaceDetector;
use hifihead_face::shape::ShapePredictor;

use crate::util::{require_input, CliError, CmdResult, Ctx, Outcome};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The capture.
    pub capture: PathBuf,
    /// Write a contact sheet (`select_sheet.png`) of every frame, its screening outcome and the picks here.
    #[arg(long, value_name = "DIR")]
    pub debug_dir: Option<PathBuf>,
    /// Colour intrinsics fx,fy,cx,cy (for layouts that do not store them).
    #[arg(long, value_name = "FX,FY,CX,CY")]
    pub intrinsics: Option<String>,
    /// Morphable model for the PnP template (default: the built default model).
    #[arg(long)]
    pub model: Option<PathBuf>,
}

/// `--intrinsics fx,fy,cx,cy` ([`hifihead_capture::parse_intrinsics`]); a bad value is exit 2.
pub fn parse_intrinsics(s: &str) -> Result<[f64; 4], CliError> {
    hifihead_capture::parse_intrinsics(s).map_err(|e| CliError::usage(anyhow!("--intrinsics {e}")))
}

pub fn run(args: &Args, ctx: &Ctx) -> CmdResult {
    require_input(&args.capture, "capture")?;
    let intrinsics = args.intrinsics.as_deref().map(parse_intrinsics).transpose()?;
    let capture = open_capture(&args.capture, &OpenOptions { intrinsics, ..Default::default() })
        .map_err(|e| CliError::usage(anyhow!("cannot read capture: {e}")))?;
    let store = AssetStore::open(ctx.home.clone()).map_err(CliError::usage)?;
    let locate = |m: DlibModel| {
        store.dlib_model(m).with_context(|| format!("select: locating {}", m.file_name())).map_err(CliError::failure)
    };
    let detector = FaceDetector::open(locate(DlibModel::FaceDetector)?)
        .context("select: loading the face detector")
        .map_err(CliError::failure)?;
    let predictor = ShapePredictor::open(locate(DlibModel::Landmarks68)?)
        .context("select: loading the 68-point predictor")
        .map_err(CliError::failure)?;
    let model_path = match &args.model {
        Some(m) => m.clone(),
        None => hifihead_builder::default_model_path(&store),
    };
    if !model_path.is_file() {
        return Err(CliError::usage(anyhow!(
            "no morphable model at {}: run `hifihead setup` first, or pass --model FILE",
            model_path.display()
        )));
    }
    let model = hifihead_morph::MorphableModel::load(&model_path).map_err(CliError::usage)?;
    let opts = SelectOptions { thumbnail_width: args.debug_dir.as_ref().map(|_| 96), ..Default::default() };
    let faces = FaceModels { detector: &detector, predictor: &predictor };
    let sel = select_frames(&capture, &capture.intrinsics, &faces, &model, &opts).map_err(|e| match e {
        SelectError::Capture(c) => CliError::usage(anyhow!("cannot read capture: {c}")),
        other => CliError::failure(other),
    })?;
    let mut json = serde_json::to_value(sel.report()).map_err(|e| CliError::failure(anyhow!("select: {e}")))?;
    if let Some(dir) = &args.debug_dir {
        std::fs::create_dir_all(dir)
            .map_err(|e| CliError::failure(anyhow!("select: cannot create {}: {e}", dir.display())))?;
        let path = dir.join("select_sheet.png");
        if let Some(img) = sheet::contact_sheet(&sel) {
            hifihead_core::io::write_u8(&path, &img).map_err(|e| CliError::failure(anyhow!("select: {e}")))?;
            json["contact_sheet"] = serde_json::json!(path);
        }
    }
    let mut text = String::new();
    for v in &sel.views {
        text.push_str(&format!(
            "{:<5} frame {:>4}  yaw {:+6.1}°  pitch {:+6.1}°  blur {:.3e}  inliers {}/{}\n",
            v.group.name(),
            v.frame,
            v.head_pose.yaw_deg,
            v.head_pose.pitch_deg,
            v.blur,
            v.inliers,
            v.correspondences
        ));
    }
    for w in &sel.warnings {
        text.push_str(&format!("warning: {w}\n"));
    }
    text.push_str(&format!("{} frames in {:.2} s", sel.frames.len(), sel.timings.total));
    Ok(Outcome::new(json, text))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intrinsics_parsing() {
        assert_eq!(parse_intrinsics("500,500,320,240").ok(), Some([500.0, 500.0, 320.0, 240.0]));
        assert!(parse_intrinsics("500,500,320").is_err());
        assert!(parse_intrinsics("-1,500,320,240").is_err());
        assert!(parse_intrinsics("a,b,c,d").is_err());
    }
}
