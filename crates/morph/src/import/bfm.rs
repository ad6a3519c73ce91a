//! Importer for the Basel Face Model 2009 (`01_MorphableModel.mat`).
//!
//! Variables: `shapeMU` (3N × 1, mm, interleaved x, y, z), `shapePC` (3N × K,
//! orthonormal columns), `shapeEV` (K × 1, standard deviations in mm), `tl`
//! (T × 3, 1-based triangle list), `texMU`/`texPC`/`texEV` (per-vertex colour).
//! BFM's axes are already ours (+Y up, +Z out of the face, +X the subject's
//! left); positions are converted mm → m and the winding is made
//! counter-clockwise from outside. BFM has no UVs, so its per-vertex colour
//! model is not imported (our albedo model lives in UV space; noted in the
//! metadata), and it ships no 68-point landmark embedding (provenance `none`).

use std::path::Path;

use super::{basis_from_rows, faces_inward, file_name, matrix_rows, read_mat, real_f64, triangles, var, Units};
use crate::error::{MorphError, Result};
use crate::model::*;

/// Imports a BFM 2009 MAT file. `units` overrides the millimetres of the file.
pub fn import(path: &Path, units: Option<Units>) -> Result<MorphableModel> {
    let mat = read_mat(path)?;
    let mu = real_f64(var(&mat, "shapeMU", path)?, path)?;
    if mu.is_empty() || mu.len() % 3 != 0 {
        return Err(MorphError::import(path, format!("shapeMU has {} values, not a multiple of 3", mu.len())));
    }
    let n = mu.len() / 3;
    let (units, scale) = units.unwrap_or(Units::Millimetres).resolve(&mu, path)?;
    let pc = var(&mat, "shapePC", path)?;
    let k = if pc.dims.len() == 2 && pc.dims[0] == 3 * n { pc.dims[1] } else { pc.dims.first().copied().unwrap_or(0) };
    let (rows, data) = matrix_rows(pc, k, path)?;
    if rows != 3 * n {
        return Err(MorphError::import(path, format!("shapePC has {rows} rows, shapeMU has {}", 3 * n)));
    }
    let ev = real_f64(var(&mat, "shapeEV", path)?, path)?;
    if ev.len() != k {
        return Err(MorphError::import(path, format!("shapeEV has {} values for {k} components", ev.len())));
    }
    let (_, tl) = matrix_rows(var(&mat, "tl", path)?, 3, path)?;
    let (base, mut tris) = triangles(&tl, n, true, "tl", path)?;
    let mean: Vec<[f32; 3]> =
        mu.chunks_exact(3).map(|c| [(c[0] * scale) as f32, (c[1] * scale) as f32, (c[2] * scale) as f32]).collect();
    let flipped = faces_inward(&mean, &tris);
    if flipped {
        for t in &mut tris {
            t.swap(1, 2);
        }
    }
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "bfm2009".into());
    let mut model = MorphableModel::new(
        name,
        ModelSource::Imported { format: "bfm2009".into(), files: vec![file_name(path)] },
        mean,
        tris,
    );
    model.shape = basis_from_rows(rows, k, &data, Some(&ev), scale);
    let has_tex = mat.get("texMU").is_some();
    model.metadata = serde_json::json!({
        "import": {
            "format": "bfm2009",
            "units": units,
            "metres_per_unit": scale,
            "tl_base": base,
            "winding_flipped": flipped,
            "not_imported": if has_tex {
                vec!["texMU/texPC/texEV: per-vertex colour model (BFM has no UVs; our albedo model is in UV space)"]
            } else {
                vec![]
            },
        },
        "shape_components": k,
    });
    model.validate()?;
    Ok(model)
}
