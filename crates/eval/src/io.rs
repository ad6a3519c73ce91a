//! Loading what `hifihead eval` compares: the ground truth of a synthetic capture
//! (`gt/`, see `hifihead_capture::gt`) and a result (a build output folder holding
//! `avatar.obj`, or a mesh file), plus the JSON document of `eval --json`.

use std::path::{Path, PathBuf};

use hifihead_core::Image;

use crate::regions::{external_face_region, NOW_CROP_RADIUS_M};
use crate::{EvalError, GeometryResult, GroundTruth, Prediction, Result};

/// The ground truth of a synthetic capture folder. Its face region is `gt/face_mask.json`
/// when present (a model subject), else the NoW-like crop of the mesh (an external
/// mesh, DESIGN §8).
pub fn load_ground_truth(capture: &Path) -> Result<GroundTruth> {
    let g = hifihead_capture::gt::read_ground_truth(capture).map_err(EvalError::GroundTruth)?;
    let face = g.face.unwrap_or_else(|| external_face_region(&g.mesh.positions, NOW_CROP_RADIUS_M));
    Ok(GroundTruth { mesh: g.mesh, face, landmarks: g.landmarks3d, albedo: g.albedo })
}

/// The mesh file of a result: the path itself, or `avatar.obj` in a folder.
pub fn result_mesh_path(result: &Path) -> Result<PathBuf> {
    if result.is_dir() {
        for name in ["avatar.obj", "avatar.glb", "mesh.obj", "gt/mesh.obj"] {
            let p = result.join(name);
            if p.is_file() {
                return Ok(p);
            }
        }
        return Err(EvalError::NoResult {
            path: result.to_path_buf(),
            reason: "no avatar.obj, avatar.glb, mesh.obj or gt/mesh.obj in this folder",
        });
    }
    if result.is_file() {
        return Ok(result.to_path_buf());
    }
    Err(EvalError::NoResult { path: result.to_path_buf(), reason: "no such file or folder" })
}

/// Loads a result: its mesh (OBJ, PLY, GLB, glTF) and, beside it, `albedo.png` when present.
pub fn load_prediction(result: &Path) -> Result<Prediction> {
    let mp = result_mesh_path(result)?;
    let mesh = hifihead_capture::gt::read_mesh(&mp).map_err(EvalError::ResultMesh)?;
    let dir = mp.parent().unwrap_or(Path::new("."));
    let ap = dir.join("albedo.png");
    let albedo: Option<Image<f32>> = if ap.is_file() {
        Some(hifihead_core::io::read_rgb_linear(&ap).map_err(EvalError::ResultAlbedo)?)
    } else {
        None
    };
    Ok(Prediction { mesh, landmarks: None, albedo })
}

/// The `eval --json` document: `{"geometry": {...}, "albedo": {"psnr_db"}?, "heatmap"?}`.
pub fn report_json(geo: &GeometryResult, psnr_db: Option<f64>, heatmap: Option<&Path>) -> serde_json::Value {
    let num = |v: f64| if v.is_finite() { serde_json::json!(v) } else { serde_json::Value::Null };
    let r = &geo.report;
    let mut doc = serde_json::json!({
        "geometry": {
            "mean_mm": num(r.mean_mm),
            "median_mm": num(r.median_mm),
            "std_mm": num(r.std_mm),
            "regions": {
                "nose": num(r.regions.nose),
                "mouth": num(r.regions.mouth),
                "forehead": num(r.regions.forehead),
                "cheek": num(r.regions.cheek),
            },
            "points": r.points,
            "alignment": r.alignment,
            "scale": r.scale,
        }
    });
    if let Some(p) = psnr_db {
        doc["albedo"] = serde_json::json!({ "psnr_db": p });
    }
    if let Some(h) = heatmap {
        doc["heatmap"] = serde_json::json!(h);
    }
    doc
}
