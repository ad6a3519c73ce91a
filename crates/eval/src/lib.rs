//! hifihead-eval: geometry and texture metrics against ground truth (DESIGN §8).
//!
//! The geometry protocol follows NoW (Sanyal et al. 2019):
//! 1. **rigid alignment** of the ground truth to the prediction: Umeyama on landmarks
//!    17–67 when both sides carry the 68 iBUG points (the jaw contour 0–16 slides with
//!    the pose and is left out), with scale when [`IcpOptions::with_scale`] is set. The
//!    ground truth's come from `gt/landmarks3d.json`, the result's from
//!    `landmarks3d.json` beside the result mesh ([`io`]). Without landmarks on both
//!    sides the start is the translation between the nose tips ([`regions::nose_tip`]:
//!    both meshes are taken to be in the head frame, +Z out of the face);
//! 2. **ICP** refinement of (at most [`EvalOptions::icp_points`], evenly strided)
//!    ground-truth face points onto the predicted surface ([`icp`]): point-to-plane
//!    steps (linearised rotation) for a rigid alignment, point-to-point (Umeyama)
//!    steps with scale; pairs farther than 3× the median distance (at least 0.1 mm)
//!    are left out of each step (trimmed); up to 40 iterations;
//! 3. **scan-to-mesh distance** (forward, ground truth → result): for every
//!    ground-truth vertex of the face region, the exact distance to the closest point
//!    on the predicted triangles ([`bvh`]); mean / median / std in millimetres, the
//!    same per REALY-style region (nose, mouth, forehead, cheek, [`regions`]), and the
//!    **area-weighted mean**: each vertex weighted by a third of the area of the
//!    face-region triangles around it (triangles whose three vertices are in the face
//!    region), so that a densely meshed part does not count more than its area — the
//!    exact surface mean of the piecewise-linear error;
//! 4. **reverse distance** (result → ground truth), which shows spurious geometry the
//!    forward distance cannot see (a blob in front of the face, a doubled surface):
//!    every result vertex is brought into the ground-truth frame (the inverse of the
//!    alignment) and measured to the closest point of the whole ground-truth mesh; it
//!    counts when that point lies on a face-region triangle and not on an open
//!    boundary edge of the ground-truth mesh (a cropped scan's edge would otherwise
//!    collect the rest of the result's head) — unless the vertex is within 0.1 mm
//!    ([`OPEN_EDGE_TOLERANCE_M`]) of it. Distances in the result's frame, mm;
//!    mean / median / std over result vertices (not area-weighted).
//!
//! The face region is the model's face mask for model subjects, or the NoW-like crop
//! ([`regions::external_face_region`]: within 95 mm of the nose tip, in front of the
//! ears) for an external mesh. [`heatmap::render_heatmap`] draws the error on the
//! ground truth. [`albedo_psnr`] compares albedo maps in one UV layout over the
//! face region's texels.
//!
//! [`evaluate`] is the one evaluation routine of a result folder (or mesh file)
//! against a capture's ground truth: geometry, albedo PSNR when both albedos exist in
//! one UV layout, the heat-map, the `eval --json` document. `hifihead eval` and the
//! demo both call it. A capture folder given as the result, or a folder without a
//! result mesh, is refused ([`EvalError::CaptureAsResult`], [`EvalError::NoResult`];
//! what a result is: [`io`]). The ground truth is read from the capture format
//! (`hifihead_capture::gt`); this crate does not depend on the generator.
//!
//! ```
//! use hifihead_core::TriMesh;
//! use hifihead_eval::{evaluate_geometry, EvalOptions, GroundTruth, Prediction};
//! let mesh = TriMesh::new(vec![[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.05, 0.0]], vec![[0, 1, 2]]);
//! let gt = GroundTruth { mesh: mesh.clone(), face: vec![0, 1, 2], landmarks: None, albedo: None };
//! let pred = Prediction { mesh, landmarks: None, albedo: None };
//! let r = evaluate_geometry(&gt, &pred, &EvalOptions::default()).unwrap();
//! assert!(r.report.mean_mm < 1e-6);
//! ```

pub mod align;
/// The exact closest-point BVH (moved to `hifihead-geometry`, shared with registration).
pub use hifihead_geometry::bvh;
pub mod heatmap;
pub mod io;
pub mod regions;
pub mod run;

use std::path::PathBuf;

use hifihead_core::{Image, TriMesh};
use rayon::prelude::*;
use serde::Serialize;

pub use align::{icp, umeyama, IcpOptions, Similarity};
pub use bvh::MeshBvh;
pub use regions::{define_regions, external_face_region, Regions};
pub use run::{evaluate, EvalRequest, Evaluation};

/// Errors of the evaluation, split by cause; lower-crate errors are kept as the source.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The ground truth (`gt/` of a capture) is missing or unreadable; the capture
    /// error names the file.
    #[error("eval: ground truth: {0}")]
    GroundTruth(#[source] hifihead_capture::CaptureError),
    /// The result to evaluate does not exist, or its folder holds no result mesh.
    #[error("eval: {}: {reason}; {}", path.display(), io::RESULT_IS)]
    NoResult { path: PathBuf, reason: &'static str },
    /// The folder given as the result is a capture (it holds `capture.json` or
    /// `gt/mesh.obj`): its ground truth would be scored against itself.
    #[error(
        "eval: {} is a capture folder, not a result (pass a capture with --gt); {}",
        path.display(),
        io::RESULT_IS
    )]
    CaptureAsResult { path: PathBuf },
    /// The result's `landmarks3d.json` is unreadable or malformed.
    #[error("eval: result landmarks: {}: {reason}", path.display())]
    ResultLandmarks { path: PathBuf, reason: String },
    /// The result mesh could not be read or is not a valid mesh (the error names the file).
    #[error("eval: result mesh: {0}")]
    ResultMesh(#[source] hifihead_capture::CaptureError),
    /// The result's `albedo.png` could not be read.
    #[error("eval: result albedo: {0}")]
    ResultAlbedo(#[source] hifihead_core::CoreError),
    /// The inputs were read but cannot be compared (an empty predicted mesh, a face
    /// region of fewer than 3 vertices).
    #[error("eval: cannot evaluate: {0}")]
    Unusable(String),
    /// Writing the heat-map failed.
    #[error("eval: writing the heat-map: {0}")]
    WriteHeatmap(#[source] hifihead_core::CoreError),
}

impl EvalError {
    /// Whether an input is missing or unreadable (exit code 2 in the CLI) rather than
    /// the evaluation failing on readable inputs (exit 1).
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            EvalError::GroundTruth(_)
                | EvalError::NoResult { .. }
                | EvalError::CaptureAsResult { .. }
                | EvalError::ResultLandmarks { .. }
                | EvalError::ResultMesh(_)
                | EvalError::ResultAlbedo(_)
        )
    }
}

pub type Result<T, E = EvalError> = std::result::Result<T, E>;

/// The ground truth: a mesh in the head frame (metres), its face region (vertex
/// indices), optionally 68 3D landmarks (head frame) and an albedo map in the mesh's UV layout.
#[derive(Clone, Debug)]
pub struct GroundTruth {
    pub mesh: TriMesh,
    pub face: Vec<u32>,
    pub landmarks: Option<Vec<[f64; 3]>>,
    pub albedo: Option<Image<f32>>,
}

/// A reconstruction to evaluate.
#[derive(Clone, Debug)]
pub struct Prediction {
    pub mesh: TriMesh,
    pub landmarks: Option<Vec<[f64; 3]>>,
    pub albedo: Option<Image<f32>>,
}

/// Options of [`evaluate_geometry`].
#[derive(Clone, Copy, Debug)]
pub struct EvalOptions {
    pub icp: IcpOptions,
    /// Most ground-truth points used by ICP (evenly strided); all are measured.
    pub icp_points: usize,
    /// Skip ICP (landmark alignment only, or none).
    pub no_icp: bool,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions { icp: IcpOptions::default(), icp_points: 4000, no_icp: false }
    }
}

/// Mean / median / std of a set of distances in mm.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct Stats {
    pub mean_mm: f64,
    pub median_mm: f64,
    pub std_mm: f64,
    pub count: usize,
}

impl Stats {
    pub fn of(v: &[f64]) -> Stats {
        let mut d: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        if d.is_empty() {
            return Stats { mean_mm: f64::NAN, median_mm: f64::NAN, std_mm: f64::NAN, count: 0 };
        }
        d.sort_by(f64::total_cmp);
        let n = d.len();
        let mean = d.iter().sum::<f64>() / n as f64;
        let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        let median = if n % 2 == 1 { d[n / 2] } else { 0.5 * (d[n / 2 - 1] + d[n / 2]) };
        Stats { mean_mm: mean, median_mm: median, std_mm: var.sqrt(), count: n }
    }
}

/// Mean errors per region (mm; NaN for an empty region).
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct RegionErrors {
    pub nose: f64,
    pub mouth: f64,
    pub forehead: f64,
    pub cheek: f64,
}

/// The `geometry` object of `eval --json`.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct GeometryReport {
    /// Forward (ground truth → result) distance over the ground-truth face vertices.
    pub mean_mm: f64,
    pub median_mm: f64,
    pub std_mm: f64,
    pub regions: RegionErrors,
    /// The forward mean with each vertex weighted by its share of the face-region
    /// triangle area (crate doc); NaN when the face region holds no triangle.
    pub area_weighted_mean_mm: f64,
    /// Reverse (result → ground truth) distances of the result vertices whose closest
    /// ground-truth point is on the face region (crate doc); `count` result vertices.
    pub reverse: Stats,
    /// Ground-truth face points measured.
    pub points: usize,
    /// How the ground truth was aligned: "landmarks+icp", "icp", "landmarks" or "none".
    pub alignment: String,
    /// Scale of the alignment (1 unless scale was allowed).
    pub scale: f64,
    /// When the result has the ground truth's vertex order (a capture of the model's
    /// own topology): how far each face vertex of the result lies from the same vertex
    /// of the aligned ground truth. Surface distance misses a fit that slid along the
    /// surface; this does not, and the albedo map (whose texels follow the vertices)
    /// inherits it: a photographed mole lands that far from its place.
    pub correspondence: Option<Correspondence>,
}

/// Same-vertex distances of [`GeometryReport::correspondence`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Correspondence {
    /// Mean of |result vertex − aligned ground-truth vertex| (mm).
    pub mean_mm: f64,
    pub median_mm: f64,
    /// The mean of the offset vectors in the result's frame (mm): a systematic slide.
    pub mean_offset_mm: [f64; 3],
}

/// [`Correspondence`] over `face` when both meshes have the same vertex count.
fn correspondence(gt: &TriMesh, pred: &TriMesh, face: &[u32], xf: &Similarity) -> Option<Correspondence> {
    if gt.positions.len() != pred.positions.len() || face.is_empty() {
        return None;
    }
    let mut d = Vec::with_capacity(face.len());
    let mut sum = [0.0f64; 3];
    for &v in face {
        let g = xf.apply(to_f64(gt.positions[v as usize]));
        let p = to_f64(pred.positions[v as usize]);
        let o = [(p[0] - g[0]) * 1e3, (p[1] - g[1]) * 1e3, (p[2] - g[2]) * 1e3];
        (0..3).for_each(|k| sum[k] += o[k]);
        d.push((o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt());
    }
    let n = d.len() as f64;
    let mean_mm = d.iter().sum::<f64>() / n;
    d.sort_by(f64::total_cmp);
    Some(Correspondence { mean_mm, median_mm: d[d.len() / 2], mean_offset_mm: sum.map(|v| v / n) })
}

/// The report plus the per-vertex errors (mm, NaN outside the face region, on the ground-truth mesh).
#[derive(Clone, Debug)]
pub struct GeometryResult {
    pub report: GeometryReport,
    pub errors_mm: Vec<f64>,
    pub regions: Regions,
    /// The transform applied to the ground truth to bring it onto the prediction.
    pub gt_to_pred: Similarity,
}

fn to_f64(p: [f32; 3]) -> [f64; 3] {
    [p[0] as f64, p[1] as f64, p[2] as f64]
}

/// Runs the NoW-style protocol (crate doc).
pub fn evaluate_geometry(gt: &GroundTruth, pred: &Prediction, opts: &EvalOptions) -> Result<GeometryResult> {
    if pred.mesh.triangles.is_empty() || pred.mesh.positions.is_empty() {
        return Err(EvalError::Unusable("the predicted mesh has no triangles".into()));
    }
    let nv = gt.mesh.positions.len();
    let face: Vec<u32> = gt.face.iter().copied().filter(|&v| (v as usize) < nv).collect();
    if face.len() < 3 {
        return Err(EvalError::Unusable(format!("the ground-truth face region has {} vertices", face.len())));
    }
    let bvh = MeshBvh::new(&pred.mesh.positions, &pred.mesh.triangles);
    let mut alignment = vec![];
    let mut init = Similarity::IDENTITY;
    if let (Some(a), Some(b)) = (&gt.landmarks, &pred.landmarks) {
        if a.len() >= 68 && b.len() >= 68 {
            init = umeyama(&a[17..68], &b[17..68], None, opts.icp.with_scale);
            alignment.push("landmarks");
        }
    }
    if alignment.is_empty() {
        // No landmarks: start from the nose tips (both meshes are in the head frame, +Z out of the face).
        if let (Some(a), Some(b)) = (regions::nose_tip(&gt.mesh.positions), regions::nose_tip(&pred.mesh.positions)) {
            init.translation = nalgebra::Vector3::new(b[0] - a[0], b[1] - a[1], b[2] - a[2]);
        }
    }
    let pts: Vec<[f64; 3]> = face.iter().map(|&v| to_f64(gt.mesh.positions[v as usize])).collect();
    let xf = if opts.no_icp {
        init
    } else {
        let stride = pts.len().div_ceil(opts.icp_points.max(3));
        let sub: Vec<[f64; 3]> = pts.iter().step_by(stride.max(1)).copied().collect();
        alignment.push("icp");
        icp(&sub, &bvh, init, &opts.icp)
    };
    let dists: Vec<f64> =
        pts.par_iter().map(|&p| bvh.closest(xf.apply(p)).map(|c| c.distance * 1000.0).unwrap_or(f64::NAN)).collect();
    let mut errors_mm = vec![f64::NAN; nv];
    for (k, &v) in face.iter().enumerate() {
        errors_mm[v as usize] = dists[k];
    }
    let regions = define_regions(&gt.mesh.positions, &face, gt.landmarks.as_deref());
    let region_mean = |r: &[u32]| {
        let v: Vec<f64> = r.iter().map(|&i| errors_mm[i as usize]).collect();
        Stats::of(&v).mean_mm
    };
    let s = Stats::of(&dists);
    let in_face = {
        let mut f = vec![false; nv];
        for &v in &face {
            f[v as usize] = true;
        }
        f
    };
    let is_face_tri = |t: &[u32; 3]| t.iter().all(|&i| in_face.get(i as usize).copied().unwrap_or(false));
    let area_weighted_mean_mm = area_weighted_mean(&gt.mesh, &is_face_tri, &errors_mm);
    let reverse = reverse_distances(gt, pred, &xf, &is_face_tri);
    let report = GeometryReport {
        mean_mm: s.mean_mm,
        median_mm: s.median_mm,
        std_mm: s.std_mm,
        regions: RegionErrors {
            nose: region_mean(&regions.nose),
            mouth: region_mean(&regions.mouth),
            forehead: region_mean(&regions.forehead),
            cheek: region_mean(&regions.cheek),
        },
        area_weighted_mean_mm,
        reverse: Stats::of(&reverse),
        points: s.count,
        alignment: if alignment.is_empty() { "none".into() } else { alignment.join("+") },
        scale: xf.scale,
        correspondence: correspondence(&gt.mesh, &pred.mesh, &face, &xf),
    };
    Ok(GeometryResult { report, errors_mm, regions, gt_to_pred: xf })
}

fn tri_area(m: &TriMesh, t: &[u32; 3]) -> f64 {
    let p = |k: usize| to_f64(m.positions[t[k] as usize]);
    let (a, b, c) = (p(0), p(1), p(2));
    let u = nalgebra::Vector3::new(b[0] - a[0], b[1] - a[1], b[2] - a[2]);
    let v = nalgebra::Vector3::new(c[0] - a[0], c[1] - a[1], c[2] - a[2]);
    0.5 * u.cross(&v).norm()
}

fn valid_tri(m: &TriMesh, t: &[u32; 3]) -> bool {
    t.iter().all(|&i| (i as usize) < m.positions.len())
}

/// The area-weighted mean of per-vertex errors (crate doc): vertex `v` weighs a third
/// of the area of the face-region triangles around it; vertices with a non-finite
/// error are left out. NaN when no weight remains.
fn area_weighted_mean(mesh: &TriMesh, is_face_tri: &dyn Fn(&[u32; 3]) -> bool, errors_mm: &[f64]) -> f64 {
    let mut w = vec![0.0f64; mesh.positions.len()];
    for t in mesh.triangles.iter().filter(|t| valid_tri(mesh, t) && is_face_tri(t)) {
        let a = tri_area(mesh, t) / 3.0;
        for &i in t {
            w[i as usize] += a;
        }
    }
    let (mut num, mut den) = (0.0, 0.0);
    for (wi, e) in w.iter().zip(errors_mm) {
        if *wi > 0.0 && e.is_finite() {
            num += wi * e;
            den += wi;
        }
    }
    if den > 0.0 {
        num / den
    } else {
        f64::NAN
    }
}

/// A result vertex whose closest ground-truth point is on an open boundary edge
/// counts in the reverse direction only when it is within this distance (crate doc).
pub const OPEN_EDGE_TOLERANCE_M: f64 = 1e-4;

/// Distance from `p` to the segment `a`–`b`.
fn point_segment_distance(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    let (p, a, b) = (nalgebra::Vector3::from(p), nalgebra::Vector3::from(a), nalgebra::Vector3::from(b));
    let ab = b - a;
    let t = if ab.norm_squared() > 0.0 { ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + ab * t)).norm()
}

/// The reverse distances (mm, result frame) of the result vertices whose closest
/// ground-truth point is on a face-region triangle and not on an open boundary edge
/// of the ground-truth mesh farther than [`OPEN_EDGE_TOLERANCE_M`] (crate doc).
fn reverse_distances(
    gt: &GroundTruth,
    pred: &Prediction,
    xf: &Similarity,
    is_face_tri: &(dyn Fn(&[u32; 3]) -> bool + Sync),
) -> Vec<f64> {
    use std::collections::HashMap;
    let m = &gt.mesh;
    if !(xf.scale.is_finite() && xf.scale > 0.0) {
        return vec![];
    }
    let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
    for t in m.triangles.iter().filter(|t| valid_tri(m, t)) {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    let bvh = MeshBvh::new(&m.positions, &m.triangles);
    // The inverse of y = s R x + t: x = Rᵀ (y − t) / s.
    let rt = xf.rotation.transpose();
    pred.mesh
        .positions
        .par_iter()
        .filter_map(|&q| {
            let y = nalgebra::Vector3::from(to_f64(q));
            let x = rt * (y - xf.translation) / xf.scale;
            let c = bvh.closest([x[0], x[1], x[2]])?;
            let t = m.triangles.get(c.triangle as usize)?;
            if !is_face_tri(t) {
                return None;
            }
            // Beyond a cropped ground truth's edge: left out (a point within 0.1 mm of
            // the edge itself is not beyond it).
            let on_open_edge = c.distance > OPEN_EDGE_TOLERANCE_M
                && (0..3).any(|k| {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    edges.get(&(a.min(b), a.max(b))).copied() == Some(1)
                        && point_segment_distance(
                            c.point,
                            to_f64(m.positions[a as usize]),
                            to_f64(m.positions[b as usize]),
                        ) < 1e-7
                });
            (!on_open_edge && c.distance.is_finite()).then_some(c.distance * xf.scale * 1000.0)
        })
        .collect()
}

/// Whether two meshes share one UV layout (same wedge UVs and UV triangles).
pub fn same_uv_layout(a: &TriMesh, b: &TriMesh) -> bool {
    a.has_uvs()
        && a.uvs.len() == b.uvs.len()
        && a.uv_triangles == b.uv_triangles
        && a.uvs.iter().zip(&b.uvs).all(|(p, q)| (p[0] - q[0]).abs() < 1e-4 && (p[1] - q[1]).abs() < 1e-4)
}

/// The texels (of a `w`×`h` map) covered by the UV triangles of faces whose three
/// vertices are all in `face`.
pub fn face_uv_mask(mesh: &TriMesh, face: &[u32], w: usize, h: usize) -> Image<u8> {
    let mut mask = Image::new(w, h, 1, 0u8);
    for t in face_uv_texels(mesh, face, w, h) {
        mask.set(t.x, t.y, 0, 255);
    }
    mask
}

/// A texel centre inside one of the mesh's UV triangles ([`face_uv_texels`]).
#[derive(Clone, Copy, Debug)]
pub struct UvTexel {
    pub x: usize,
    pub y: usize,
    /// The triangle (index into `mesh.triangles`).
    pub triangle: usize,
    /// The texel centre's barycentric coordinates in it.
    pub bary: [f64; 3],
}

/// Each texel of a `w`×`h` map whose centre lies in the UV triangle of a face whose
/// three vertices are all in `face`, once (the first triangle that covers it), in
/// raster order of the triangles.
pub fn face_uv_texels(mesh: &TriMesh, face: &[u32], w: usize, h: usize) -> Vec<UvTexel> {
    let mut out = Vec::new();
    if w == 0 || h == 0 {
        return out;
    }
    let mut seen = vec![false; w * h];
    let mut in_face = vec![false; mesh.positions.len()];
    for &v in face {
        if let Some(f) = in_face.get_mut(v as usize) {
            *f = true;
        }
    }
    for (ti, (t, uvt)) in mesh.triangles.iter().zip(&mesh.uv_triangles).enumerate() {
        if !t.iter().all(|&i| in_face.get(i as usize).copied().unwrap_or(false)) {
            continue;
        }
        let Some(p) = uvt
            .iter()
            .map(|&i| mesh.uvs.get(i as usize).map(|uv| [uv[0] as f64 * w as f64 - 0.5, uv[1] as f64 * h as f64 - 0.5]))
            .collect::<Option<Vec<_>>>()
        else {
            continue;
        };
        let area = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
        if area.abs() < 1e-12 {
            continue;
        }
        let x0 = p.iter().map(|q| q[0]).fold(f64::INFINITY, f64::min).floor().max(0.0) as usize;
        let x1 = (p.iter().map(|q| q[0]).fold(f64::NEG_INFINITY, f64::max).ceil().max(0.0) as usize).min(w - 1);
        let y0 = p.iter().map(|q| q[1]).fold(f64::INFINITY, f64::min).floor().max(0.0) as usize;
        let y1 = (p.iter().map(|q| q[1]).fold(f64::NEG_INFINITY, f64::max).ceil().max(0.0) as usize).min(h - 1);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (px, py) = (x as f64, y as f64);
                let w0 = ((p[1][0] - px) * (p[2][1] - py) - (p[2][0] - px) * (p[1][1] - py)) / area;
                let w1 = ((p[2][0] - px) * (p[0][1] - py) - (p[0][0] - px) * (p[2][1] - py)) / area;
                if w0 >= 0.0 && w1 >= 0.0 && w0 + w1 <= 1.0 && !seen[y * w + x] {
                    seen[y * w + x] = true;
                    out.push(UvTexel { x, y, triangle: ti, bary: [w0, w1, 1.0 - w0 - w1] });
                }
            }
        }
    }
    out
}

/// The albedo compared on the surface ([`surface_albedo_psnr`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePsnr {
    pub psnr_db: f64,
    /// Ground-truth face texels compared.
    pub texels: usize,
    /// Of the ground-truth face texels, the share whose surface point has a result
    /// surface point within [`SURFACE_PSNR_MAX_DISTANCE_M`].
    pub matched_fraction: f64,
}

/// Farther than this from the result surface, a ground-truth surface point has no
/// counterpart to compare its albedo with (5 mm: ten times the fitted faces' mean
/// surface error; the eye openings and a cropped scan's edge fall out).
pub const SURFACE_PSNR_MAX_DISTANCE_M: f64 = 5e-3;

/// The albedo PSNR **on the surface**: every ground-truth face texel is taken to its
/// surface point (its UV triangle's barycentrics on the ground-truth mesh), through
/// the alignment `gt_to_pred` to the closest point of the result surface, and there
/// compared with the result's albedo at that point's UV (bilinear; the result map
/// first reduced by block means to the ground truth's resolution when it is an
/// integer multiple of it). sRGB values as [`albedo_psnr`].
///
/// Unlike [`albedo_psnr`], which compares the two maps texel by texel and so needs one
/// UV layout, this compares what the two textured surfaces show at the same place: it
/// works across layouts (an external scan against the model's head), and a fit whose
/// vertices slid along the surface (a correct surface, features drawn from the photos
/// where the photos put them) is not charged for the slide in its texture. `None`
/// when either side has no UVs or no texel matches.
pub fn surface_albedo_psnr(
    gt_mesh: &TriMesh,
    gt_face: &[u32],
    gt_albedo: &Image<f32>,
    pred_mesh: &TriMesh,
    pred_albedo: &Image<f32>,
    gt_to_pred: &Similarity,
) -> Option<SurfacePsnr> {
    if !gt_mesh.has_uvs() || !pred_mesh.has_uvs() || gt_albedo.channels() < 3 || pred_albedo.channels() < 3 {
        return None;
    }
    let (gw, gh) = gt_albedo.dims();
    let (pw, ph) = pred_albedo.dims();
    let f = pw / gw.max(1);
    let pred =
        if f >= 2 && pw == f * gw && ph == f * gh { pred_albedo.downsample_area(f) } else { pred_albedo.clone() };
    let (pw, ph) = pred.dims();
    let nv = pred_mesh.positions.len() as u32;
    let (tris, uv_tris): (Vec<[u32; 3]>, Vec<[u32; 3]>) = pred_mesh
        .triangles
        .iter()
        .zip(&pred_mesh.uv_triangles)
        .filter(|(t, u)| t.iter().all(|&i| i < nv) && u.iter().all(|&i| (i as usize) < pred_mesh.uvs.len()))
        .map(|(t, u)| (*t, *u))
        .unzip();
    let bvh = MeshBvh::new(&pred_mesh.positions, &tris);
    let texels = face_uv_texels(gt_mesh, gt_face, gw, gh);
    let total = texels.len();
    let per: Vec<Option<f64>> = texels
        .par_iter()
        .map(|t| {
            let tri = gt_mesh.triangles[t.triangle];
            let mut p = [0.0f64; 3];
            for (k, &v) in tri.iter().enumerate() {
                let q = gt_mesh.positions.get(v as usize)?;
                for a in 0..3 {
                    p[a] += t.bary[k] * q[a] as f64;
                }
            }
            let c = bvh.closest(gt_to_pred.apply(p))?;
            if !(c.distance.is_finite() && c.distance <= SURFACE_PSNR_MAX_DISTANCE_M * gt_to_pred.scale.max(1e-9)) {
                return None;
            }
            let pt = tris[c.triangle as usize].map(|v| to_f64(pred_mesh.positions[v as usize]));
            let b = barycentric(c.point, pt);
            let uvt = uv_tris[c.triangle as usize].map(|i| pred_mesh.uvs[i as usize]);
            let u = (0..3).map(|k| b[k] * uvt[k][0] as f64).sum::<f64>();
            let v = (0..3).map(|k| b[k] * uvt[k][1] as f64).sum::<f64>();
            let (sx, sy) = ((u * pw as f64 - 0.5) as f32, (v * ph as f64 - 0.5) as f32);
            let mut se = 0.0f64;
            for ch in 0..3 {
                let a = hifihead_core::colour::srgb_from_linear(gt_albedo.get(t.x, t.y, ch)) as f64;
                let b = hifihead_core::colour::srgb_from_linear(pred.sample_bilinear(sx, sy, ch)) as f64;
                se += (a - b).powi(2);
            }
            Some(se)
        })
        .collect();
    let matched: Vec<f64> = per.into_iter().flatten().collect();
    if matched.is_empty() {
        return None;
    }
    let mse = matched.iter().sum::<f64>() / (3 * matched.len()) as f64;
    Some(SurfacePsnr {
        psnr_db: if mse <= 1e-12 { 120.0 } else { 10.0 * (1.0 / mse).log10() },
        texels: matched.len(),
        matched_fraction: matched.len() as f64 / total.max(1) as f64,
    })
}

/// The barycentric coordinates of `p` (on or near the triangle's plane) in `t`.
fn barycentric(p: [f64; 3], t: [[f64; 3]; 3]) -> [f64; 3] {
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let (v0, v1, v2) = (sub(t[1], t[0]), sub(t[2], t[0]), sub(p, t[0]));
    let (d00, d01, d11, d20, d21) = (dot(v0, v0), dot(v0, v1), dot(v1, v1), dot(v2, v0), dot(v2, v1));
    let den = d00 * d11 - d01 * d01;
    if den.abs() < 1e-30 {
        return [1.0, 0.0, 0.0];
    }
    let b1 = ((d11 * d20 - d01 * d21) / den).clamp(0.0, 1.0);
    let b2 = ((d00 * d21 - d01 * d20) / den).clamp(0.0, 1.0 - b1);
    [1.0 - b1 - b2, b1, b2]
}

/// PSNR (dB) of `pred` against `gt` over the texels where `mask` is set, on
/// sRGB-encoded values in [0, 1] (what a person sees in the map). A `pred` that is an
/// integer multiple of `gt`'s size is reduced to it by averaging each block of texels
/// (in linear values: the mip level a renderer shows at the ground truth's
/// resolution); any other size is resampled bilinearly. Sampling a 2048² map at 512²
/// bilinearly would read 4 of every 16 texels: detail finer than the ground truth
/// resolves would count as noise instead of averaging out. `None` when the mask is
/// empty.
pub fn albedo_psnr(gt: &Image<f32>, pred: &Image<f32>, mask: &Image<u8>) -> Option<f64> {
    let (w, h) = gt.dims();
    if gt.channels() < 3 || pred.channels() < 3 || mask.dims() != (w, h) {
        return None;
    }
    let pred = reduce_to(pred, w, h);
    let (mut se, mut n) = (0.0f64, 0usize);
    for y in 0..h {
        for x in 0..w {
            if mask.get(x, y, 0) == 0 {
                continue;
            }
            for c in 0..3 {
                let a = hifihead_core::colour::srgb_from_linear(gt.get(x, y, c)) as f64;
                let b = hifihead_core::colour::srgb_from_linear(pred.get(x, y, c)) as f64;
                se += (a - b).powi(2);
            }
            n += 3;
        }
    }
    if n == 0 {
        return None;
    }
    let mse = se / n as f64;
    Some(if mse <= 1e-12 { 120.0 } else { 10.0 * (1.0 / mse).log10() })
}

/// `img` at `w × h`: block means when its size is an integer multiple of it (the same
/// factor on both axes), else bilinear ([`albedo_psnr`]).
fn reduce_to(img: &Image<f32>, w: usize, h: usize) -> Image<f32> {
    let (iw, ih) = img.dims();
    if (iw, ih) == (w, h) {
        return img.clone();
    }
    let f = iw / w.max(1);
    if w == 0 || h == 0 || f < 2 || iw != f * w || ih != f * h {
        return img.resize_bilinear(w, h);
    }
    img.downsample_area(f)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn sphere(n: usize, r: f32) -> TriMesh {
        let mut pos = vec![];
        for j in 0..=n {
            let th = std::f32::consts::PI * j as f32 / n as f32;
            for i in 0..2 * n {
                let ph = std::f32::consts::PI * i as f32 / n as f32;
                pos.push([r * th.sin() * ph.cos(), r * th.cos(), r * th.sin() * ph.sin()]);
            }
        }
        let mut tris = vec![];
        let m = 2 * n as u32;
        for j in 0..n as u32 {
            for i in 0..m {
                let a = j * m + i;
                let b = j * m + (i + 1) % m;
                tris.push([a, b, a + m]);
                tris.push([b, b + m, a + m]);
            }
        }
        TriMesh::new(pos, tris)
    }

    #[test]
    fn self_is_zero_and_offsets_are_recovered() {
        let m = sphere(24, 0.09);
        let face: Vec<u32> = (0..m.positions.len() as u32).filter(|&i| m.positions[i as usize][2] > 0.02).collect();
        let gt = GroundTruth { mesh: m.clone(), face, landmarks: None, albedo: None };
        let r = evaluate_geometry(
            &gt,
            &Prediction { mesh: m.clone(), landmarks: None, albedo: None },
            &EvalOptions::default(),
        )
        .unwrap();
        assert!(r.report.mean_mm < 0.05, "{:?}", r.report);
        // A rigidly moved copy: ICP must bring it back (error ≪ the 5 mm shift).
        let mut moved = m.clone();
        moved.scale_translate(1.0, [0.004, -0.003, 0.002]);
        let r =
            evaluate_geometry(&gt, &Prediction { mesh: moved, landmarks: None, albedo: None }, &EvalOptions::default())
                .unwrap();
        assert!(r.report.mean_mm < 0.3, "{:?}", r.report);
        // A 2 mm larger sphere: ICP slides the cap inside it; the curvature mismatch remains.
        let big = sphere(24, 0.092);
        let r =
            evaluate_geometry(&gt, &Prediction { mesh: big, landmarks: None, albedo: None }, &EvalOptions::default())
                .unwrap();
        assert!(r.report.mean_mm > 0.3 && r.report.mean_mm < 2.5, "{:?}", r.report);
    }

    #[test]
    fn stats_and_psnr() {
        let s = Stats::of(&[1.0, 2.0, 3.0, f64::NAN]);
        assert_eq!((s.mean_mm, s.median_mm, s.count), (2.0, 2.0, 3));
        let a = Image::new(4, 4, 3, 0.5f32);
        let mut b = a.clone();
        b.set(0, 0, 0, 0.6);
        let mask = Image::new(4, 4, 1, 255u8);
        assert!(albedo_psnr(&a, &a, &mask).unwrap() > 100.0);
        let p = albedo_psnr(&a, &b, &mask).unwrap();
        assert!(p > 20.0 && p < 60.0, "{p}");
    }

    #[test]
    fn a_finer_map_is_compared_at_its_block_means() {
        // A 4× finer map of the same grey with zero-mean checker detail (±0.2 on
        // alternate texels): at the ground truth's 8² it is the same grey.
        let gt = Image::new(8, 8, 3, 0.4f32);
        let mut fine = Image::new(32, 32, 3, 0.0f32);
        for y in 0..32 {
            for x in 0..32 {
                let v = if (x + y) % 2 == 0 { 0.6 } else { 0.2 };
                (0..3).for_each(|c| fine.set(x, y, c, v));
            }
        }
        let mask = Image::new(8, 8, 1, 255u8);
        assert!(albedo_psnr(&gt, &fine, &mask).unwrap() > 100.0);
        // A real difference still counts: one block darker by 0.1.
        for y in 0..4 {
            for x in 0..4 {
                (0..3).for_each(|c| fine.set(x, y, c, fine.get(x, y, c) - 0.1));
            }
        }
        let p = albedo_psnr(&gt, &fine, &mask).unwrap();
        assert!(p > 20.0 && p < 60.0, "{p}");
        // A size that is no integer multiple is resampled (and compared).
        let odd = Image::new(12, 12, 3, 0.4f32);
        assert!(albedo_psnr(&gt, &odd, &mask).unwrap() > 100.0);
    }

    /// A 0.1 m square in the z = 0 plane, `n × n` vertices, UV (x, y) / 0.1 (flipped
    /// in u when `flip_u`), moved by `shift` (m) along x.
    fn plane(n: usize, flip_u: bool, shift: f32) -> TriMesh {
        let l = 0.1f32;
        let mut pos = vec![];
        let mut uvs = vec![];
        for j in 0..n {
            for i in 0..n {
                let (u, v) = (i as f32 / (n - 1) as f32, j as f32 / (n - 1) as f32);
                pos.push([u * l + shift, v * l, 0.0]);
                uvs.push([if flip_u { 1.0 - u } else { u }, v]);
            }
        }
        let mut tris = vec![];
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let a = (j * n + i) as u32;
                tris.push([a, a + 1, a + n as u32]);
                tris.push([a + 1, a + n as u32 + 1, a + n as u32]);
            }
        }
        let mut m = TriMesh::new(pos, tris.clone());
        m.uvs = uvs;
        m.uv_triangles = tris;
        m
    }

    /// A map of `size²` over the plane of [`plane`] whose texel at world `x` (m) shows
    /// a sinusoid of 20 mm period.
    fn stripes(size: usize, world_x: impl Fn(f32) -> f32) -> Image<f32> {
        let mut img = Image::new(size, size, 3, 0.0f32);
        for y in 0..size {
            for x in 0..size {
                let u = (x as f32 + 0.5) / size as f32;
                let v = 0.3 + 0.2 * (std::f32::consts::TAU * world_x(u) / 0.02).sin();
                (0..3).for_each(|c| img.set(x, y, c, v * (1.0 + 0.1 * c as f32)));
            }
        }
        img
    }

    #[test]
    fn the_surface_psnr_compares_what_the_surfaces_show_at_one_place() {
        let n = 21;
        let gt = plane(n, false, 0.0);
        // The interior (the square's border is where a slid copy has no counterpart).
        let face: Vec<u32> = (0..(n * n) as u32)
            .filter(|&k| {
                let (i, j) = (k as usize % n, k as usize / n);
                (3..n - 3).contains(&i) && (3..n - 3).contains(&j)
            })
            .collect();
        let size = 128;
        let albedo = stripes(size, |u| 0.1 * u);
        let id = Similarity::IDENTITY;
        let same = surface_albedo_psnr(&gt, &face, &albedo, &gt, &albedo, &id).unwrap();
        assert!(same.psnr_db > 45.0 && same.matched_fraction > 0.999, "{same:?}");
        // Another UV layout of the same textured surface: as good on the surface.
        let flipped = plane(n, true, 0.0);
        let albedo_flipped = stripes(size, |u| 0.1 * (1.0 - u));
        assert!(!same_uv_layout(&gt, &flipped));
        let other = surface_albedo_psnr(&gt, &face, &albedo, &flipped, &albedo_flipped, &id).unwrap();
        assert!(other.psnr_db > 40.0, "{other:?}");
        // The vertices slid 3 mm along the surface, the texture drawn where the surface
        // now shows each point: texel by texel far off, on the surface still right.
        let slid = plane(n, false, 0.003);
        let albedo_slid = stripes(size, |u| 0.1 * u + 0.003);
        let mask = face_uv_mask(&gt, &face, size, size);
        let by_texel = albedo_psnr(&albedo, &albedo_slid, &mask).unwrap();
        let on_surface = surface_albedo_psnr(&gt, &face, &albedo, &slid, &albedo_slid, &id).unwrap();
        assert!(by_texel < 25.0, "texel by texel: {by_texel}");
        assert!(on_surface.psnr_db > 40.0, "on the surface: {on_surface:?}");
        // And the unslid texture on the slid surface is charged on the surface.
        let wrong = surface_albedo_psnr(&gt, &face, &albedo, &slid, &albedo, &id).unwrap();
        assert!(wrong.psnr_db < 25.0, "{wrong:?}");
        // A surface 1 cm away matches nothing.
        let mut far = gt.clone();
        far.positions.iter_mut().for_each(|p| p[2] += 0.01);
        assert!(surface_albedo_psnr(&gt, &face, &albedo, &far, &albedo, &id).is_none());
    }
}
