//! `hifihead landmarks`: faces, 68 landmarks, head pose (and descriptors) per image.
//!
//! JSON: `{"images": [{"path", "width", "height", "faces": [{"box": [l,t,r,b], "score",
//! "landmarks": [[x,y] ×68], "pose": {"yaw_deg","pitch_deg","roll_deg","from"},
//! "descriptor": [128 floats, only with --descriptor]}]}]}`. With `--box` detection is
//! skipped and `score` is null.
//!
//! The head pose is PnP against the installed default model's own 68 landmarks (the
//! jaw contour slid to the pose's silhouette), as frame selection's first estimate:
//! `"from": "model"`. Without an installed model (`hifihead setup` not run) it falls
//! back to the generic 68-point face `MEAN_FACE_68` with a warning, `"from":
//! "mean_face"`: about 10° worse in yaw and pitch on synthetic frames.

use std::path::PathBuf;

use anyhow::{anyhow, Context};
use hifihead_assets::{AssetStore, DlibModel};
use hifihead_face::descriptor::FaceDescriptor;
use hifihead_face::detect::FaceDetector;
use hifihead_face::shape::ShapePredictor;
use serde_json::json;

use crate::util::{CliError, CmdResult, Ctx, Outcome};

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

fn parse_box(s: &str) -> Result<[i64; 4], CliError> {
    let v: Vec<i64> = s
        .split(',')
        .map(|p| p.trim().parse::<i64>())
        .collect::<Result<_, _>>()
        .map_err(|e| CliError::usage(anyhow!("--box {s:?}: {e}")))?;
    match v[..] {
        [l, t, r, b] if r >= l && b >= t => Ok([l, t, r, b]),
        _ => Err(CliError::usage(anyhow!("--box {s:?}: need L,T,R,B with R >= L and B >= T"))),
    }
}

pub fn run(args: &Args, ctx: &Ctx) -> CmdResult {
    let given_box = args.r#box.as_deref().map(parse_box).transpose()?;
    if args.upsample > 4 {
        return Err(CliError::usage(anyhow!("--upsample {} > 4", args.upsample)));
    }
    // Read every image first: an unreadable one is a usage error (exit 2) naming it.
    let mut images = Vec::with_capacity(args.images.len());
    for p in &args.images {
        let img = hifihead_core::io::read_rgb8(p)
            .map_err(|e| CliError::usage(anyhow!("cannot read image {}: {e}", p.display())))?;
        images.push(img);
    }
    let store = AssetStore::open(ctx.home.clone()).map_err(CliError::usage)?;
    let model = |m: DlibModel| {
        store.dlib_model(m).with_context(|| format!("landmarks: locating {}", m.file_name())).map_err(CliError::failure)
    };
    let detector = match given_box {
        Some(_) => None,
        None => Some(
            FaceDetector::open(model(DlibModel::FaceDetector)?)
                .context("landmarks: loading the face detector")
                .map_err(CliError::failure)?,
        ),
    };
    let predictor = ShapePredictor::open(model(DlibModel::Landmarks68)?)
        .context("landmarks: loading the 68-point predictor")
        .map_err(CliError::failure)?;
    let descriptor = if args.descriptor {
        Some(
            FaceDescriptor::load(model(DlibModel::FaceRecognition)?)
                .context("landmarks: loading the face descriptor")
                .map_err(CliError::failure)?,
        )
    } else {
        None
    };

    // Head pose against the default model's landmarks when it is installed.
    let model_path = hifihead_builder::default_model_path(&store);
    let head_model = if model_path.is_file() {
        Some(
            hifihead_morph::MorphableModel::load(&model_path)
                .with_context(|| format!("landmarks: loading the default model {}", model_path.display()))
                .map_err(CliError::failure)?,
        )
    } else {
        tracing::warn!(
            "no default model at {} (run `hifihead setup`): head poses come from the generic 68-point face,              about 10° less accurate",
            model_path.display()
        );
        None
    };
    let model_pnp = head_model
        .as_ref()
        .map(hifihead_capture::select::ModelPnp::new)
        .transpose()
        .context("landmarks: the default model's 68 landmarks")
        .map_err(CliError::failure)?;

    let mut out_images = Vec::new();
    let mut text = String::new();
    for (path, img) in args.images.iter().zip(&images) {
        let faces: Vec<([i64; 4], Option<f32>)> = match (&detector, given_box) {
            (_, Some(b)) => vec![(b, None)],
            (Some(d), None) => d
                .detect(img, args.upsample)
                .with_context(|| format!("landmarks: detection on {}", path.display()))
                .map_err(CliError::failure)?
                .into_iter()
                .map(|f| (f.rect, Some(f.score)))
                .collect(),
            (None, None) => Vec::new(),
        };
        let camera = hifihead_core::Camera::default_for_size(img.width(), img.height());
        let linear = descriptor.as_ref().map(|_| img.map(|v| v as f32));
        let mut out_faces = Vec::new();
        for (rect, score) in faces {
            let pts = predictor
                .predict(img, rect)
                .with_context(|| format!("landmarks: 68-point predictor on {}", path.display()))
                .map_err(CliError::failure)?;
            let pts64: Vec<[f64; 2]> = pts.iter().map(|p| [p[0] as f64, p[1] as f64]).collect();
            let mut face = json!({
                "box": rect,
                "score": score,
                "landmarks": pts,
            });
            let (pose, from) = match &model_pnp {
                Some(pnp) => (pnp.estimate(&pts64, &camera), "model"),
                None => (hifihead_face::pose::estimate_pose_68(&pts64, &camera), "mean_face"),
            };
            match pose {
                Ok(p) => {
                    face["pose"] = json!({
                        "yaw_deg": p.yaw_deg,
                        "pitch_deg": p.pitch_deg,
                        "roll_deg": p.roll_deg,
                        "from": from,
                    })
                }
                Err(e) => tracing::warn!("{}: head pose failed: {e}", path.display()),
            }
            if let (Some(d), Some(lin)) = (&descriptor, &linear) {
                let v = d
                    .compute_from_image(lin, &pts64)
                    .with_context(|| format!("landmarks: descriptor on {}", path.display()))
                    .map_err(CliError::failure)?;
                face["descriptor"] = json!(v);
            }
            text.push_str(&format!(
                "{}: face {:?}{}\n",
                path.display(),
                rect,
                score.map(|s| format!(" score {s:.3}")).unwrap_or_default()
            ));
            out_faces.push(face);
        }
        if out_faces.is_empty() {
            text.push_str(&format!("{}: no face\n", path.display()));
        }
        out_images.push(json!({
            "path": path.display().to_string(),
            "width": img.width(),
            "height": img.height(),
            "faces": out_faces,
        }));
    }
    Ok(Outcome::new(json!({ "images": out_images }), text.trim_end().to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_parsing() {
        assert_eq!(parse_box("1,2,30,40").ok(), Some([1, 2, 30, 40]));
        assert!(parse_box("1,2,3").is_err());
        assert!(parse_box("5,2,3,40").is_err());
        assert!(parse_box("a,b,c,d").is_err());
    }
}
