//! Importer for the HiFi3D / AI-NExT MAT files of the paper (tencent-ailab/hifi3dface).
//!
//! Conventions of those files, as their loader code uses them and as checked on
//! the real HiFi3D topology (`shared/data/hifi3d-topology`, see the tests):
//! * `mu_shape` — 1 × 3N, interleaved x, y, z per vertex, **centimetres**
//!   (outer eye corners ≈ 9.3 apart); axes already as ours (+Y up, +Z out of the
//!   face, +X the subject's left: iBUG point 36, the subject's right eye corner,
//!   has x < 0).
//! * `basis_shape` — K × 3N, one component per row, **scaled by its standard
//!   deviation** (their sampler draws N(0, 1) coefficients and multiplies
//!   directly), so σ_k = ‖row_k‖ and the unit column is row_k / σ_k. When rows are
//!   unit-norm and an `EVs`/`sigma` vector is present, that vector is σ.
//! * `tri`, `tri_vt` — T × 3, **0-based** (their OBJ writer adds 1); a file whose
//!   indices reach N is taken as 1-based.
//! * `vt_list` — M × 2 UVs with v = 0 at the bottom (written straight to OBJ); we
//!   flip v so that v = 0 is the top row (glTF).
//! * `keypoints` — 1 × 86 vertex indices (0-based, same base as `tri`); the first
//!   68 are the iBUG points.
//! * `mask_face` (optional) — per-vertex face mask → region `face`.
//! * The files have no sliding jaw contour; we derive horizontal candidate lines
//!   ([`LandmarkEmbedding::horizontal_jaw_lines`]).
//! * Albedo file (`AI-NExT-Albedo-Global.mat`): `mu` 1 × 3P (0–255, RGB per texel),
//!   `basis` 3P × K or K × 3P, `sigma` K (the basis times σ is the scaled basis),
//!   `indices` P × 2 0-based (row y, column x) texel positions in a 512² map.
//!   Stored as sRGB values / 255 over the listed texels.
//! * REALY barycentric keypoints (`HIFI3D_keypoints.txt`, `[[t, b1, b2], ...]`):
//!   point = b1·v₀ + b2·v₁ + (1 − b1 − b2)·v₂ of triangle t, with the quads of
//!   `HIFI3D.obj` split as (a, b, c), (a, c, d) — the only reading under which
//!   the 68 points come out mirror-symmetric (checked in the tests).

use std::path::{Path, PathBuf};

use super::{
    basis_from_rows, faces_inward, file_name, matrix_rows, read_mat, real_f64, triangles, var, IndexBase, Units,
};
use crate::error::{MorphError, Result};
use crate::model::*;

/// Options of [`import`].
#[derive(Clone, Debug)]
pub struct Hifi3dOptions {
    /// Length unit of `mu_shape` (default: auto-detect; HiFi3D files are in cm).
    pub units: Units,
    /// A REALY-style barycentric keypoint file to use instead of `keypoints`.
    pub keypoints_bary: Option<PathBuf>,
    /// Model name (default: the shape file's stem).
    pub name: Option<String>,
    /// Side of the albedo UV map (default 512, or larger if the indices need it).
    pub albedo_size: Option<u32>,
}

impl Default for Hifi3dOptions {
    fn default() -> Self {
        Hifi3dOptions { units: Units::Auto, keypoints_bary: None, name: None, albedo_size: None }
    }
}

/// Imports `AI-NExT-Shape.mat` (and optionally `AI-NExT-Albedo-Global.mat`).
pub fn import(shape_path: &Path, albedo_path: Option<&Path>, opts: &Hifi3dOptions) -> Result<MorphableModel> {
    let mat = read_mat(shape_path)?;
    let p = shape_path;
    let mu = real_f64(var(&mat, "mu_shape", p)?, p)?;
    if mu.is_empty() || mu.len() % 3 != 0 {
        return Err(MorphError::import(p, format!("mu_shape has {} values, not a multiple of 3", mu.len())));
    }
    let n = mu.len() / 3;
    let (units, scale) = opts.units.resolve(&mu, p)?;
    let mean: Vec<[f32; 3]> =
        mu.chunks_exact(3).map(|c| [(c[0] * scale) as f32, (c[1] * scale) as f32, (c[2] * scale) as f32]).collect();

    let b = var(&mat, "basis_shape", p)?;
    // K × 3N (HiFi3D) or 3N × K: matrix_rows wants the 3N side as rows.
    let k = if b.dims.len() == 2 && b.dims[1] == 3 * n { b.dims[0] } else { b.dims.get(1).copied().unwrap_or(0) };
    let (rows, data) = matrix_rows(b, k, p)?;
    if rows != 3 * n {
        return Err(MorphError::import(
            p,
            format!("basis_shape has {rows} rows per component, mu_shape has {}", 3 * n),
        ));
    }
    let ev = mat.get("EVs").or(mat.get("sigma")).map(|a| real_f64(a, p)).transpose()?;
    let mut basis = basis_from_rows(rows, k, &data, None, scale);
    let mut sigma_source = "row norms (basis rows are σ-scaled)";
    if let Some(ev) = ev.as_ref().filter(|e| e.len() == k) {
        if basis.sigma.iter().all(|&s| ((s as f64 / scale) - 1.0).abs() < 1e-3) {
            basis.sigma = ev.iter().map(|&e| (e * scale) as f32).collect();
            sigma_source = "EVs/sigma (basis rows are unit-norm)";
        }
    }

    let (tri_rows, tdata) = matrix_rows(var(&mat, "tri", p)?, 3, p)?;
    let (tri_base, mut tris) = triangles(&tdata, n, false, "tri", p)?;
    debug_assert_eq!(tris.len(), tri_rows);

    let mut model = MorphableModel::new(
        opts.name
            .clone()
            .unwrap_or_else(|| shape_path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()),
        ModelSource::Imported { format: "hifi3d".into(), files: vec![] },
        mean,
        Vec::new(),
    );
    let mut uv_info = serde_json::Value::Null;
    if let (Some(tv), Some(vt)) = (mat.get("tri_vt"), mat.get("vt_list")) {
        let (m, uvd) = matrix_rows(vt, 2, p)?;
        let (_, tvd) = matrix_rows(tv, 3, p)?;
        let (uv_base, mut uvt) = triangles(&tvd, m, tri_base == IndexBase::One, "tri_vt", p)?;
        if uvt.len() != tris.len() {
            return Err(MorphError::import(p, format!("tri_vt has {} triangles, tri has {}", uvt.len(), tris.len())));
        }
        model.topology.uvs = uvd.chunks_exact(2).map(|c| [c[0] as f32, 1.0 - c[1] as f32]).collect();
        if faces_inward(&model.mean, &tris) {
            flip(&mut tris);
            flip(&mut uvt);
            uv_info = serde_json::json!({"winding_flipped": true});
        }
        model.topology.uv_triangles = uvt;
        uv_info["uv_count"] = m.into();
        uv_info["tri_vt_base"] = serde_json::to_value(uv_base).unwrap_or_default();
    } else if faces_inward(&model.mean, &tris) {
        flip(&mut tris);
        uv_info = serde_json::json!({"winding_flipped": true});
    }
    model.topology.triangles = tris;
    model.shape = basis;

    // Landmarks.
    if let Some(bary) = &opts.keypoints_bary {
        model.landmarks.points =
            read_realy_keypoints(bary, &model.topology.triangles)?.into_iter().take(LANDMARK_COUNT).collect();
        if model.landmarks.points.len() < LANDMARK_COUNT {
            return Err(MorphError::import(bary, "fewer than 68 keypoints"));
        }
        model.landmarks.provenance = LandmarkProvenance::Imported;
    } else if let Some(kp) = mat.get("keypoints") {
        let kp = real_f64(kp, p)?;
        if kp.len() < LANDMARK_COUNT {
            return Err(MorphError::import(p, format!("keypoints has {} entries, need at least 68", kp.len())));
        }
        let off = if tri_base == IndexBase::One { 1.0 } else { 0.0 };
        let mut pts = Vec::with_capacity(LANDMARK_COUNT);
        for &v in &kp[..LANDMARK_COUNT] {
            let i = v - off;
            if i < 0.0 || i.fract() != 0.0 || i >= n as f64 {
                return Err(MorphError::import(p, format!("keypoint vertex {v} out of range")));
            }
            pts.push(SurfacePoint::vertex(i as u32));
        }
        model.landmarks.points = pts;
        model.landmarks.provenance = LandmarkProvenance::Imported;
    }
    if model.landmarks.provenance == LandmarkProvenance::Imported {
        // HiFi3D has no sliding contour: horizontal lines (4 mm slab, from the front to
        // 1.5 cm behind the point, ≤ 40 vertices) stand in.
        model.landmarks.jaw_candidates = model.landmarks.horizontal_jaw_lines(&model.mean, 0.004, 0.015, 40);
    }
    if let Some(mask) = mat.get("mask_face") {
        let w = real_f64(mask, p)?;
        if w.len() == n {
            model
                .regions
                .vertex
                .push(VertexMask { name: region::FACE.into(), weights: w.iter().map(|&x| x as f32).collect() });
        }
    }

    let mut files = vec![file_name(shape_path)];
    let mut albedo_info = serde_json::Value::Null;
    if let Some(ap) = albedo_path {
        let (alb, info) = import_albedo(ap, opts.albedo_size)?;
        model.albedo = Some(alb);
        albedo_info = info;
        files.push(file_name(ap));
    }
    model.source = ModelSource::Imported { format: "hifi3d".into(), files };
    model.metadata = serde_json::json!({
        "import": {
            "format": "hifi3d",
            "units": units,
            "metres_per_unit": scale,
            "tri_base": tri_base,
            "sigma_from": sigma_source,
            "topology": uv_info,
            "albedo": albedo_info,
            "not_imported": ["basis_exp (a PCA expression basis, not the 52 ARKit blendshapes)"],
        },
        "shape_components": model.shape.components(),
    });
    model.validate()?;
    Ok(model)
}

fn flip(t: &mut [[u32; 3]]) {
    for tri in t {
        tri.swap(1, 2);
    }
}

/// Reads REALY barycentric keypoints (`[[triangle, b1, b2], ...]`) as surface
/// points: b1·v₀ + b2·v₁ + (1 − b1 − b2)·v₂ of `triangles[t]`.
pub fn read_realy_keypoints(path: &Path, triangles: &[[u32; 3]]) -> Result<Vec<SurfacePoint>> {
    let text = std::fs::read_to_string(path).map_err(|e| MorphError::io(path, e))?;
    let rows: Vec<[f64; 3]> = serde_json::from_str(text.trim())
        .map_err(|e| MorphError::import(path, format!("not a list of [triangle, b1, b2]: {e}")))?;
    rows.iter()
        .enumerate()
        .map(|(i, r)| {
            let t = r[0];
            if t < 0.0 || t.fract() != 0.0 || t as usize >= triangles.len() || !(r[1].is_finite() && r[2].is_finite()) {
                return Err(MorphError::import(path, format!("keypoint {i}: triangle {t} out of range")));
            }
            let (b1, b2) = (r[1] as f32, r[2] as f32);
            Ok(SurfacePoint { vertices: triangles[t as usize], weights: [b1, b2, 1.0 - b1 - b2] })
        })
        .collect()
}

/// Imports a HiFi3D global albedo file. Returns the model and a JSON note.
pub fn import_albedo(path: &Path, size: Option<u32>) -> Result<(AlbedoModel, serde_json::Value)> {
    let mat = read_mat(path)?;
    let mu = real_f64(var(&mat, "mu", path)?, path)?;
    if mu.is_empty() || mu.len() % 3 != 0 {
        return Err(MorphError::import(path, format!("mu has {} values, not a multiple of 3", mu.len())));
    }
    let p = mu.len() / 3;
    let (idx_rows, idx) = matrix_rows(var(&mat, "indices", path)?, 2, path)?;
    if idx_rows != p {
        return Err(MorphError::import(path, format!("indices lists {idx_rows} texels, mu has {p}")));
    }
    let maxi = idx.iter().copied().fold(0.0, f64::max);
    if idx.iter().any(|&x| x < 0.0 || x.fract() != 0.0) || maxi > 65535.0 {
        return Err(MorphError::import(path, "indices must be non-negative integers below 65536"));
    }
    let need = maxi as u32 + 1;
    let size = size.unwrap_or(512).max(need.next_power_of_two().min(need.max(512)));
    if need > size {
        return Err(MorphError::import(path, format!("texel index {maxi} outside a {size}² map")));
    }
    let (k, data, sigma) = super::texture_basis(&mat, p, path)?;
    let rows = 3 * p;
    // Sort texels (row-major y·size + x) and carry mean and basis rows along.
    let mut order: Vec<(u32, usize)> =
        (0..p).map(|j| ((idx[2 * j] as u32) * size + idx[2 * j + 1] as u32, j)).collect();
    order.sort_unstable();
    if order.windows(2).any(|w| w[0].0 == w[1].0) {
        return Err(MorphError::import(path, "indices lists a texel twice"));
    }
    let mut sorted = vec![0.0f64; rows * k];
    let mut mean = vec![0.0f32; 3 * p];
    for (new, &(_, old)) in order.iter().enumerate() {
        for c in 0..3 {
            mean[3 * new + c] = (mu[3 * old + c] / 255.0) as f32;
            sorted[(3 * new + c) * k..(3 * new + c + 1) * k]
                .copy_from_slice(&data[(3 * old + c) * k..(3 * old + c + 1) * k]);
        }
    }
    let basis = basis_from_rows(rows, k, &sorted, Some(&sigma), 1.0 / 255.0);
    let model = AlbedoModel {
        size,
        texels: Some(order.iter().map(|o| o.0).collect()),
        mean: mean.into(),
        basis,
        encoding: ColourEncoding::Srgb,
        synthetic: false,
        description: format!("HiFi3D global albedo imported from {} (sRGB 0–255 / 255)", file_name(path)),
    };
    Ok((model, serde_json::json!({"texels": p, "components": k, "size": size})))
}
