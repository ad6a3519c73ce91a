//! Loading what `hifihead eval` compares: the ground truth of a synthetic capture
//! (`gt/`, see `hifihead_capture::gt`) and a result, plus the JSON document of
//! `eval --json`.
//!
//! **What a result is** ([`RESULT_IS`]): a build output folder holding `avatar.obj`
//! (or, without it, `avatar.glb`), or a mesh file (OBJ, PLY, GLB, glTF). Beside the
//! result mesh (in the result folder, or the mesh file's folder) the result may carry
//! - `albedo.png`: its albedo map in the mesh's UV layout;
//! - `landmarks3d.json` ([`RESULT_LANDMARKS_FILE`]): its 68 iBUG landmarks
//!   `[[x, y, z], ...]` in the result mesh's frame (metres), or `null` — the same
//!   format as a capture's `gt/landmarks3d.json` (`hifihead_capture::gt`). When both
//!   the result and the ground truth carry them, the alignment starts from them
//!   (crate doc).
//!
//! A folder is refused ([`EvalError::CaptureAsResult`]) when it is a capture — it holds
//! `capture.json` or `gt/mesh.obj` — since a capture's own ground truth would score
//! 0 mm against itself; a folder without `avatar.obj` / `avatar.glb` is refused too
//! ([`EvalError::NoResult`]). Both are bad input (exit 2 in the CLI).

use std::path::{Path, PathBuf};

use hifihead_core::Image;

use crate::regions::{external_face_region, NOW_CROP_RADIUS_M};
use crate::{EvalError, GeometryResult, GroundTruth, Prediction, Result};

/// The ground truth of a synthetic capture folder. Its face region is `gt/face_mask.json`
/// when present (a model subject), else the NoW-like crop of the mesh (an external
/// mesh, DESIGN §8); either way only what a scanner sees of it
/// ([`crate::regions::scanner_visible`]).
pub fn load_ground_truth(capture: &Path) -> Result<GroundTruth> {
    let g = hifihead_capture::gt::read_ground_truth(capture).map_err(EvalError::GroundTruth)?;
    let face = g.face.unwrap_or_else(|| external_face_region(&g.mesh.positions, NOW_CROP_RADIUS_M));
    let face = crate::regions::scanner_visible(&g.mesh, &face);
    Ok(GroundTruth { mesh: g.mesh, face, landmarks: g.landmarks3d, albedo: g.albedo })
}

/// What `eval` accepts as a result (module doc); error messages end with it.
pub const RESULT_IS: &str = "a result is a build output folder holding avatar.obj or avatar.glb \
(optionally albedo.png and landmarks3d.json beside it), or a mesh file (OBJ, PLY, GLB, glTF)";

/// The result's 3D landmarks beside its mesh (module doc).
pub const RESULT_LANDMARKS_FILE: &str = "landmarks3d.json";

/// The result meshes looked for in a result folder, in order.
pub const RESULT_MESH_FILES: [&str; 2] = ["avatar.obj", "avatar.glb"];

/// Whether `dir` is a capture folder (`capture.json`, or a `gt/` with the ground-truth mesh).
pub fn is_capture_folder(dir: &Path) -> bool {
    dir.join("capture.json").is_file()
        || dir.join(hifihead_capture::gt::GT_DIR).join(hifihead_capture::gt::MESH_FILE).is_file()
}

/// The mesh file of a result: the path itself, or `avatar.obj` / `avatar.glb` in a
/// result folder. A capture folder and a folder without a result mesh are refused.
pub fn result_mesh_path(result: &Path) -> Result<PathBuf> {
    if result.is_dir() {
        if is_capture_folder(result) {
            return Err(EvalError::CaptureAsResult { path: result.to_path_buf() });
        }
        for name in RESULT_MESH_FILES {
            let p = result.join(name);
            if p.is_file() {
                return Ok(p);
            }
        }
        return Err(EvalError::NoResult {
            path: result.to_path_buf(),
            reason: "no avatar.obj or avatar.glb in this folder",
        });
    }
    if result.is_file() {
        return Ok(result.to_path_buf());
    }
    Err(EvalError::NoResult { path: result.to_path_buf(), reason: "no such file or folder" })
}

/// Reads a result's `landmarks3d.json` (module doc): `None` when absent or `null`;
/// an error naming the file when it is unreadable, malformed, not 68 points or not finite.
pub fn read_result_landmarks(path: &Path) -> Result<Option<Vec<[f64; 3]>>> {
    let bad = |reason: String| EvalError::ResultLandmarks { path: path.to_path_buf(), reason };
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(bad(e.to_string())),
    };
    let pts: Option<Vec<[f64; 3]>> = serde_json::from_slice(&bytes).map_err(|e| bad(e.to_string()))?;
    let Some(pts) = pts else { return Ok(None) };
    if pts.len() != 68 {
        return Err(bad(format!("{} points, expected the 68 iBUG landmarks", pts.len())));
    }
    if pts.iter().flatten().any(|v| !v.is_finite()) {
        return Err(bad("a coordinate is not finite".into()));
    }
    Ok(Some(pts))
}

/// Loads a result (module doc): its mesh (OBJ, PLY, GLB, glTF) and, beside it,
/// `albedo.png` and `landmarks3d.json` when present.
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
    let landmarks = read_result_landmarks(&dir.join(RESULT_LANDMARKS_FILE))?;
    Ok(Prediction { mesh, landmarks, albedo })
}

/// The `eval --json` document: `{"geometry": {...}, "albedo": {"psnr_db"}?, "heatmap"?}`.
/// `geometry` holds `mean_mm`, `median_mm`, `std_mm`, `regions` (ground truth →
/// result, per ground-truth face vertex), `area_weighted_mean_mm`, `reverse`
/// (`{mean_mm, median_mm, std_mm, points}`: result → ground truth), `points`,
/// `alignment`, `scale`, `correspondence` (`{mean_mm, median_mm, mean_offset_mm}` or
/// `null`: same-vertex distances when the result has the ground truth's vertex order)
/// ([`crate::GeometryReport`]); non-finite numbers are `null`.
///
/// `albedo` holds `psnr_db` (the maps texel by texel, one UV layout) and
/// `surface_psnr_db`, `surface_texels`, `surface_matched_fraction` (on the surface,
/// [`crate::surface_albedo_psnr`]) where each was computed.
pub fn report_json(
    geo: &GeometryResult,
    psnr_db: Option<f64>,
    surface: Option<&crate::SurfacePsnr>,
    heatmap: Option<&Path>,
) -> serde_json::Value {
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
            "area_weighted_mean_mm": num(r.area_weighted_mean_mm),
            "reverse": {
                "mean_mm": num(r.reverse.mean_mm),
                "median_mm": num(r.reverse.median_mm),
                "std_mm": num(r.reverse.std_mm),
                "points": r.reverse.count,
            },
            "points": r.points,
            "alignment": r.alignment,
            "scale": r.scale,
            "correspondence": r.correspondence.map(|c| serde_json::json!({
                "mean_mm": num(c.mean_mm),
                "median_mm": num(c.median_mm),
                "mean_offset_mm": c.mean_offset_mm.map(num),
            })),
        }
    });
    if psnr_db.is_some() || surface.is_some() {
        let mut a = serde_json::json!({});
        if let Some(p) = psnr_db {
            a["psnr_db"] = num(p);
        }
        if let Some(s) = surface {
            a["surface_psnr_db"] = num(s.psnr_db);
            a["surface_texels"] = serde_json::json!(s.texels);
            a["surface_matched_fraction"] = num(s.matched_fraction);
        }
        doc["albedo"] = a;
    }
    if let Some(h) = heatmap {
        doc["heatmap"] = serde_json::json!(h);
    }
    doc
}
