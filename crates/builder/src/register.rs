//! Scan registration (issue 16): any head scan brought into the model's topology.
//!
//! [`register_scan`] takes a triangle mesh of any topology — holes, noise, no back of
//! the head, shoulders, any unit and axis convention that [`hifihead_geometry::orient`]
//! detects — and returns the model's vertices on it, in the model's vertex order and in
//! the **scan's own frame and units**:
//!
//! 1. **Head frame.** The scan's axes and unit are detected as for a synthetic subject
//!    (`orient`: mirror symmetry, nose, neck; power of ten from the head width, or a
//!    0.15 m head width when no unit fits), or given. All work below is in metres in
//!    that frame; the result is mapped back at the end.
//! 2. **Landmarks** (`--landmarks auto`): the scan is rendered (uniform skin, the SH
//!    light of the automatic embedding, both sides drawn) from a few views, dlib's CNN
//!    detector and 68-point predictor run on each ([`crate::embedding_auto`]'s idea
//!    for the model), every point is lifted to 3D through the depth buffer, and the
//!    per-coordinate median over the views where the face was found is kept. Points
//!    17–67 are used (the jaw contour 0–16 is a silhouette, not a surface point). Or 68
//!    points `[[x, y, z], ...]` in the scan's frame from a file.
//! 3. **Rigid start**: Umeyama similarity from the model's mean landmarks to the scan's.
//! 4. **Model fit**: alternately the closest scan point of the model's vertices
//!    (rejected beyond 20 → 10 mm, above 60° between the normals, and on the scan's
//!    boundary) + the landmarks give a ridge regression of the shape coefficients (σ
//!    units) and then a new similarity (Umeyama on the same pairs).
//! 5. **Non-rigid ICP** ([`hifihead_geometry::nicp`], optimal-step, Amberg et al.
//!    2007): per-vertex affine transforms under a decreasing stiffness schedule with
//!    the landmarks as decreasing soft constraints; rejected vertices (no scan there)
//!    follow the fitted model through the stiffness term.
//!
//! The [`RegisterReport`] gives per-region residuals (registered vertex → scan, over
//! the vertices with an accepted correspondence), landmark residuals, iterations and
//! timings. A scan without a face or with too few points is a processing failure
//! ([`BuildError::Register`]: exit 1).

use std::time::Instant;

use hifihead_core::{sh, Camera, Image, Pose, TriMesh};
use hifihead_face::detect::FaceDetector;
use hifihead_face::shape::ShapePredictor;
use hifihead_geometry::nicp::{nicp, Landmark, NicpOptions, NicpStage, Target};
use hifihead_geometry::orient::{self, MeshFrameOptions};
use hifihead_morph::{MorphableModel, LANDMARK_COUNT};
use hifihead_render::{render, Albedo, Cull, Outputs, RenderOptions, Scene, View};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use rayon::prelude::*;
use serde::Serialize;

use crate::{BuildError, Result};

/// The landmarks used to place and constrain the model (17–67: brows, nose, eyes,
/// mouth; the jaw contour is a silhouette).
pub const INNER_LANDMARKS: std::ops::Range<usize> = 17..68;
/// Window (pixels each side, ≈ 0.8 mm per pixel at the landmark views' scale) in
/// which a landmark that lands in a hole takes the front-most surface.
const LIFT_RADIUS_PX: i64 = 6;
/// Fewest scan vertices / triangles accepted.
pub const MIN_SCAN_VERTICES: usize = 500;

/// Where the scan's landmarks come from.
#[derive(Clone, Debug)]
pub enum LandmarkSource {
    /// Rendered views + dlib's detector and predictor.
    Auto,
    /// 68 points in the scan's frame and units (`None` = not given).
    Points(Vec<Option<[f64; 3]>>),
}

/// Options of [`register_scan`].
#[derive(Clone, Debug)]
pub struct RegisterOptions {
    pub frame: MeshFrameOptions,
    pub landmarks: LandmarkSource,
    /// Views for the automatic landmarks: (yaw, pitch) in degrees.
    pub views_deg: Vec<(f64, f64)>,
    /// Model-fit rounds (closest points → coefficients → similarity).
    pub fit_rounds: usize,
    /// Ridge weight of the shape coefficients: per σ², relative to one vertex 1 mm off.
    pub shape_prior: f64,
    pub nicp: NicpOptions,
}

impl Default for RegisterOptions {
    fn default() -> Self {
        let st = |stiffness, landmark_weight, iterations| NicpStage { stiffness, landmark_weight, iterations };
        RegisterOptions {
            frame: MeshFrameOptions::default(),
            landmarks: LandmarkSource::Auto,
            views_deg: vec![(0.0, 0.0), (-20.0, 0.0), (20.0, 0.0), (0.0, 12.0)],
            fit_rounds: 8,
            shape_prior: 0.05,
            nicp: NicpOptions {
                stages: vec![
                    st(20.0, 1.0, 2),
                    st(5.0, 0.5, 2),
                    st(2.0, 0.2, 2),
                    st(0.5, 0.1, 2),
                    st(0.1, 0.05, 2),
                    st(0.02, 0.02, 3),
                ],
                gamma: 1.0,
                max_distance: 0.01,
                max_normal_angle_deg: 60.0,
                reject_boundary: true,
                tolerance: 2e-5,
                reverse_weight: 1.0,
                reverse_below: 0.5,
            },
        }
    }
}

/// Residuals of one region (mm).
#[derive(Clone, Debug, Serialize)]
pub struct RegionResidual {
    pub vertices: usize,
    /// Fraction of the region's vertices with an accepted correspondence.
    pub matched_fraction: f64,
    pub mean_mm: f64,
    pub median_mm: f64,
    pub max_mm: f64,
}

/// What [`register_scan`] did.
#[derive(Clone, Debug, Serialize)]
pub struct RegisterReport {
    pub scan_vertices: usize,
    pub scan_triangles: usize,
    /// Metres per scan unit and the orientation notes.
    pub metres_per_unit: f64,
    pub frame_notes: Vec<String>,
    pub landmarks_source: String,
    /// Views where the detector found the face (automatic landmarks).
    pub landmark_views: Vec<serde_json::Value>,
    /// The scan's 68 landmarks as used (scan frame and units; null where none).
    pub scan_landmarks: Vec<Option<[f64; 3]>>,
    /// Distance between the registered mesh's landmarks (17–67) and the scan's, mm.
    pub landmark_residual_mean_mm: f64,
    pub landmark_residual_max_mm: f64,
    pub model_fit: serde_json::Value,
    pub nicp_iterations: usize,
    pub nicp_stages: Vec<serde_json::Value>,
    /// Per model region (and `all`), registered vertex → scan.
    pub regions: std::collections::BTreeMap<String, RegionResidual>,
    pub timings_s: std::collections::BTreeMap<String, f64>,
}

/// A registered scan.
#[derive(Clone, Debug)]
pub struct Registered {
    /// The model's vertices on the scan, in the scan's frame and units.
    pub vertices: Vec<[f32; 3]>,
    /// The same in the detected head frame, metres.
    pub head_vertices: Vec<[f32; 3]>,
    /// The model's 68 landmarks on the registered mesh (scan frame and units).
    pub landmarks: Vec<[f32; 3]>,
    /// The scan in the head frame (metres), as used.
    pub scan_head: TriMesh,
    /// Per registered vertex: distance to the scan (mm) where it had an accepted
    /// correspondence, NaN elsewhere.
    pub residual_mm: Vec<f64>,
    pub report: RegisterReport,
}

impl Registered {
    /// The registered mesh with the model's topology and UVs.
    pub fn mesh(&self, model: &MorphableModel) -> TriMesh {
        let mut m = model.to_trimesh(&self.vertices);
        m.normals.clear();
        m.compute_normals();
        m
    }
}

fn fail(msg: impl Into<String>) -> BuildError {
    BuildError::Register(msg.into())
}

/// `head = s · R · scan` (R a signed permutation from `orient`).
#[derive(Clone, Copy, Debug)]
struct HeadFromScan {
    r: Matrix3<f64>,
    s: f64,
}

impl HeadFromScan {
    fn head(&self, p: [f64; 3]) -> [f64; 3] {
        (self.r * Vector3::from(p) * self.s).into()
    }
    fn scan(&self, p: [f64; 3]) -> [f64; 3] {
        (self.r.transpose() * Vector3::from(p) / self.s).into()
    }
}

/// Similarity `y = s R x + t`.
#[derive(Clone, Copy, Debug)]
struct Similarity {
    r: Matrix3<f64>,
    s: f64,
    t: Vector3<f64>,
}

impl Similarity {
    fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        (self.r * Vector3::from(p) * self.s + self.t).into()
    }
    fn inverse_apply(&self, p: [f64; 3]) -> [f64; 3] {
        (self.r.transpose() * (Vector3::from(p) - self.t) / self.s).into()
    }
}

/// Umeyama (1991) similarity taking `from` onto `to` (weighted).
fn umeyama(from: &[[f64; 3]], to: &[[f64; 3]], w: &[f64]) -> Option<Similarity> {
    let sw: f64 = w.iter().sum();
    if from.len() < 3 || sw <= 0.0 {
        return None;
    }
    let mut mx = Vector3::zeros();
    let mut my = Vector3::zeros();
    for i in 0..from.len() {
        mx += Vector3::from(from[i]) * w[i];
        my += Vector3::from(to[i]) * w[i];
    }
    mx /= sw;
    my /= sw;
    let mut cov = Matrix3::zeros();
    let mut var = 0.0;
    for i in 0..from.len() {
        let a = Vector3::from(from[i]) - mx;
        let b = Vector3::from(to[i]) - my;
        cov += b * a.transpose() * w[i];
        var += a.norm_squared() * w[i];
    }
    cov /= sw;
    var /= sw;
    let svd = cov.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * vt;
    let sv = svd.singular_values;
    let s = (sv[0] * d[(0, 0)] + sv[1] * d[(1, 1)] + sv[2] * d[(2, 2)]) / var.max(1e-30);
    if !(s.is_finite() && s > 0.0) {
        return None;
    }
    Some(Similarity { r, s, t: my - r * mx * s })
}

fn f64v(p: [f32; 3]) -> [f64; 3] {
    [p[0] as f64, p[1] as f64, p[2] as f64]
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The scan's 68 landmarks (head frame, metres) found on rendered views.
fn auto_landmarks(
    scan: &TriMesh,
    tip: [f64; 3],
    nets: (&FaceDetector, &ShapePredictor),
    views: &[(f64, f64)],
) -> Result<(Vec<Option<[f64; 3]>>, Vec<serde_json::Value>)> {
    let (detector, predictor) = nets;
    let size = 320usize;
    let f = 650.0;
    let cam = Camera::new(f, f, (size as f64 - 1.0) / 2.0, (size as f64 - 1.0) / 2.0, size, size);
    // Scans come with either winding: draw both sides, and flip the triangles for
    // shading when most front triangles face away from the camera (+Z is forward).
    let mut tris = scan.triangles.clone();
    let mut facing = 0i64;
    for t in &tris {
        let [a, b, c] = t.map(|i| f64v(scan.positions[i as usize]));
        if a[2] < tip[2] - 0.05 {
            continue;
        }
        let nz = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        facing += if nz >= 0.0 { 1 } else { -1 };
    }
    if facing < 0 {
        for t in &mut tris {
            t.swap(1, 2);
        }
    }
    let centre = [tip[0], tip[1] + 0.01, tip[2] - 0.05];
    let mut light = sh::ambient(0.45);
    let d = sh::directional([0.25, -0.35, -1.0], std::f64::consts::PI * 0.75);
    for ch in 0..3 {
        for k in 0..9 {
            light[ch * 9 + k] += d[k];
        }
    }
    let results: Vec<Result<Option<(Vec<Option<[f64; 3]>>, serde_json::Value)>>> = views
        .par_iter()
        .map(|&(yaw, pitch)| {
            let r = Pose::head_from_yaw_pitch_roll_deg(yaw, pitch, 0.0, [0.0; 3]);
            let rc = r.transform_vector(centre);
            let pose = Pose::head_from_yaw_pitch_roll_deg(yaw, pitch, 0.0, [-rc[0], -rc[1], 0.5 - rc[2]]);
            let scene =
                Scene { positions: &scan.positions, triangles: &tris, albedo: Albedo::Uniform([0.62, 0.42, 0.33]) };
            let view = View { camera: cam, camera_from_head: pose, sh: light.map(|v| v as f32) };
            let opts = RenderOptions {
                cull: Cull::None,
                near_m: 0.01,
                background: [0.18, 0.2, 0.22],
                outputs: Outputs::default(),
            };
            let frame = render(&scene, &view, &opts)?;
            let image = hifihead_core::io::rgb8_from_linear(&frame.rgb);
            let dets = detector
                .detect(&image, 0)
                .map_err(|source| BuildError::Face { what: "face detection on the scan", source: Box::new(source) })?;
            let Some(best) = dets.into_iter().max_by(|a, b| a.score.total_cmp(&b.score)) else { return Ok(None) };
            let pts = predictor.predict(&image, best.rect).map_err(|source| BuildError::Face {
                what: "68-point prediction on the scan",
                source: Box::new(source),
            })?;
            let head_from_camera = pose.inverse();
            let lifted = pts
                .iter()
                .map(|p| {
                    let (x, y) = (p[0].round(), p[1].round());
                    if x < 0.0 || y < 0.0 || x >= size as f32 || y >= size as f32 {
                        return None;
                    }
                    // A landmark on a lid or lip edge may fall into the hole of an open
                    // eye or mouth, where the pixel shows the inside of the head: take
                    // the front-most surface within a few pixels instead.
                    let (xi, yi) = (x as i64, y as i64);
                    let mut zmin = f64::INFINITY;
                    for dy in -LIFT_RADIUS_PX..=LIFT_RADIUS_PX {
                        for dx in -LIFT_RADIUS_PX..=LIFT_RADIUS_PX {
                            let (xx, yy) = (xi + dx, yi + dy);
                            if xx >= 0 && yy >= 0 && (xx as usize) < size && (yy as usize) < size {
                                let z = frame.depth.get(xx as usize, yy as usize, 0) as f64;
                                if z.is_finite() {
                                    zmin = zmin.min(z);
                                }
                            }
                        }
                    }
                    let z0 = frame.depth.get(x as usize, y as usize, 0) as f64;
                    let z = if z0.is_finite() && z0 < zmin + 0.01 { z0 } else { zmin };
                    if !z.is_finite() {
                        return None;
                    }
                    Some(head_from_camera.transform_point(cam.unproject(p[0] as f64, p[1] as f64, z)))
                })
                .collect();
            Ok(Some((lifted, serde_json::json!({"yaw_deg": yaw, "pitch_deg": pitch, "score": best.score}))))
        })
        .collect();
    let mut per_view = Vec::new();
    let mut info = Vec::new();
    for r in results {
        if let Some((l, i)) = r? {
            per_view.push(l);
            info.push(i);
        }
    }
    if per_view.is_empty() {
        return Err(fail(format!(
            "no face found: dlib's detector found no face on {} rendered views of the scan (yaw/pitch {:?}); check that the mesh is a head, or pass --landmarks FILE (and --up/--forward if its axes are unusual)",
            views.len(),
            views
        )));
    }
    let out = (0..LANDMARK_COUNT)
        .map(|l| {
            let votes: Vec<[f64; 3]> = per_view.iter().filter_map(|v: &Vec<Option<[f64; 3]>>| v[l]).collect();
            if votes.is_empty() {
                return None;
            }
            Some(std::array::from_fn(|k| {
                let mut c: Vec<f64> = votes.iter().map(|p| p[k]).collect();
                c.sort_by(f64::total_cmp);
                c[c.len() / 2]
            }))
        })
        .collect();
    Ok((out, info))
}

/// Reads 68 landmarks `[[x, y, z] | null, ...]` (scan frame and units).
pub fn read_landmarks(path: &std::path::Path) -> Result<Vec<Option<[f64; 3]>>> {
    let bad = |reason: String| BuildError::Meshes { path: path.to_path_buf(), reason };
    let text = std::fs::read_to_string(path).map_err(|e| BuildError::io(path, e))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(format!("not JSON: {e}")))?;
    let arr = v.as_array().ok_or_else(|| bad("want an array of 68 [x, y, z] points".into()))?;
    if arr.len() != LANDMARK_COUNT {
        return Err(bad(format!("{} landmarks, want 68", arr.len())));
    }
    arr.iter()
        .enumerate()
        .map(|(i, p)| {
            if p.is_null() {
                return Ok(None);
            }
            let a =
                p.as_array().filter(|a| a.len() == 3).ok_or_else(|| bad(format!("landmark {i}: want [x, y, z]")))?;
            let mut q = [0.0; 3];
            for k in 0..3 {
                q[k] = a[k]
                    .as_f64()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| bad(format!("landmark {i}: not a finite number")))?;
            }
            Ok(Some(q))
        })
        .collect()
}

/// Registers `scan` to `model` (see the module doc). `nets` are needed for automatic
/// landmarks only.
pub fn register_scan(
    model: &MorphableModel,
    scan: &TriMesh,
    nets: Option<(&FaceDetector, &ShapePredictor)>,
    opts: &RegisterOptions,
) -> Result<Registered> {
    let t0 = Instant::now();
    let mut timings = std::collections::BTreeMap::new();
    let nv = model.mean.len();
    if nv == 0 || model.topology.triangles.is_empty() {
        return Err(BuildError::Invalid("the model has no mesh".into()));
    }
    let ntri_ok = scan.triangles.iter().filter(|t| t.iter().all(|&i| (i as usize) < scan.positions.len())).count();
    if scan.positions.len() < MIN_SCAN_VERTICES || ntri_ok < MIN_SCAN_VERTICES {
        return Err(fail(format!(
            "too few points: the scan has {} vertices and {ntri_ok} triangles, registration needs at least {MIN_SCAN_VERTICES} of each",
            scan.positions.len()
        )));
    }
    if scan.positions.iter().any(|p| p.iter().any(|x| !x.is_finite())) {
        return Err(fail("the scan has non-finite vertex positions"));
    }
    // 1. Head frame.
    let (up, forward, mut notes) =
        orient::orientation(&scan.positions, &opts.frame).map_err(|e| fail(format!("cannot orient the scan: {e}")))?;
    let mut basis = [[1.0f32, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    orient::apply_orientation(&mut basis, up, forward);
    let mut pos = scan.positions.clone();
    orient::apply_orientation(&mut pos, up, forward);
    let (width, _) = orient::head_width_at_nose(&pos).ok_or_else(|| fail("cannot find the nose tip of the scan"))?;
    let (s, unit_note) = orient::choose_scale(width, opts.frame.unit);
    notes.push(unit_note);
    // Column k of R is the image of e_k.
    let r = Matrix3::from_fn(|i, k| basis[k][i] as f64);
    let hfs = HeadFromScan { r, s };
    let head_pos: Vec<[f64; 3]> = scan.positions.iter().map(|&p| hfs.head(f64v(p))).collect();
    let scan_head = TriMesh {
        positions: head_pos.iter().map(|p| p.map(|x| x as f32)).collect(),
        triangles: scan.triangles.clone(),
        ..Default::default()
    };
    let (_, tip) = orient::head_width_at_nose(&scan_head.positions).ok_or_else(|| fail("cannot find the nose tip"))?;
    let tip = f64v(tip);
    let target = Target::new(&head_pos, &scan.triangles);
    timings.insert("frame".to_string(), t0.elapsed().as_secs_f64());

    // 2. Landmarks.
    let t1 = Instant::now();
    let (scan_lm, views_info, source) = match &opts.landmarks {
        LandmarkSource::Auto => {
            let nets = nets.ok_or_else(|| BuildError::Invalid("automatic landmarks need the dlib networks".into()))?;
            let (l, v) = auto_landmarks(&scan_head, tip, nets, &opts.views_deg)?;
            (l, v, "auto (rendered views, dlib detector + 68-point predictor)".to_string())
        }
        LandmarkSource::Points(p) => {
            if p.len() != LANDMARK_COUNT {
                return Err(BuildError::Invalid(format!("{} landmarks given, want 68", p.len())));
            }
            (p.iter().map(|q| q.map(|q| hfs.head(q))).collect(), Vec::new(), "file".to_string())
        }
    };
    timings.insert("landmarks".to_string(), t1.elapsed().as_secs_f64());
    let pairs: Vec<(usize, [f64; 3])> = INNER_LANDMARKS.filter_map(|l| scan_lm[l].map(|q| (l, q))).collect();
    if pairs.len() < 10 {
        return Err(fail(format!("no face found: only {} of the 51 inner landmarks lie on the scan", pairs.len())));
    }

    // 3. Rigid start.
    let t2 = Instant::now();
    let mean: Vec<[f32; 3]> = model.mean.to_vec();
    let emb = &model.landmarks.points;
    if emb.len() != LANDMARK_COUNT {
        return Err(BuildError::Invalid("the model has no 68-landmark embedding".into()));
    }
    let from: Vec<[f64; 3]> = pairs.iter().map(|(l, _)| f64v(emb[*l].eval(&mean))).collect();
    let to: Vec<[f64; 3]> = pairs.iter().map(|(_, q)| *q).collect();
    let mut sim = umeyama(&from, &to, &vec![1.0; from.len()]).ok_or_else(|| fail("landmarks are degenerate"))?;
    let lm_start = from.iter().zip(&to).map(|(a, b)| dist(sim.apply(*a), *b)).sum::<f64>() / from.len() as f64 * 1e3;
    if !(0.3..3.0).contains(&sim.s) {
        return Err(fail(format!(
            "the landmarks found do not fit a head: the model would be scaled by {:.2} (check --unit)",
            sim.s
        )));
    }

    // 4. Model fit: coefficients (σ units) and similarity, on closest points.
    let k = model.shape.components();
    let sigma = &model.shape.sigma;
    let mut coeffs = vec![0.0f32; k];
    let step = (nv / 4000).max(1);
    let sample: Vec<usize> = (0..nv).step_by(step).collect();
    let tris = &model.topology.triangles;
    let mut fit_log = Vec::new();
    for round in 0..opts.fit_rounds {
        let shape = model.shape(&coeffs);
        let placed: Vec<[f64; 3]> = shape.iter().map(|&p| sim.apply(f64v(p))).collect();
        let normals = hifihead_geometry::nicp::vertex_normals(&placed, tris);
        let cut = if round == 0 { 0.02 } else { 0.01 };
        let found: Vec<Option<(usize, [f64; 3])>> = sample
            .par_iter()
            .map(|&i| {
                let (c, n, on_b, d) = target.closest(placed[i])?;
                let cos = n[0] * normals[i][0] + n[1] * normals[i][1] + n[2] * normals[i][2];
                (d < cut && !on_b && cos.abs() > 0.5).then_some((i, c))
            })
            .collect();
        let corr: Vec<(usize, [f64; 3])> = found.into_iter().flatten().collect();
        if corr.len() < 100 {
            return Err(fail(format!(
                "the model placed on the landmarks meets the scan at only {} points: the landmarks or the scan are not a face",
                corr.len()
            )));
        }
        let mean_d = corr.iter().map(|(i, c)| dist(placed[*i], *c)).sum::<f64>() / corr.len() as f64;
        // Ridge regression in the model frame: B_i c = R⁻¹(q − t)/s − μ_i.
        // The landmarks place the model first; then the surface decides (dlib's points
        // carry a few millimetres of their own bias against the model's embedding).
        let lm_w = (corr.len() as f64 / pairs.len() as f64).sqrt() * if round < 2 { 2.0 } else { 0.3 };
        let rows = 3 * (corr.len() + pairs.len());
        let mut a = DMatrix::<f64>::zeros(rows, k);
        let mut b = DVector::<f64>::zeros(rows);
        for (row, (i, c)) in corr.iter().enumerate() {
            let q = sim.inverse_apply(*c);
            let vr = model.shape.vertex_rows(*i);
            for ax in 0..3 {
                for j in 0..k {
                    a[(3 * row + ax, j)] = vr[ax * k + j] as f64 * sigma[j] as f64;
                }
                b[3 * row + ax] = q[ax] - mean[*i][ax] as f64;
            }
        }
        for (m, (l, q)) in pairs.iter().enumerate() {
            let row = corr.len() + m;
            let sp = &emb[*l];
            let q = sim.inverse_apply(*q);
            let mu = f64v(sp.eval(&mean));
            for ax in 0..3 {
                for j in 0..k {
                    let mut v = 0.0;
                    for c in 0..3 {
                        let vr = model.shape.vertex_rows(sp.vertices[c] as usize);
                        v += sp.weights[c] as f64 * vr[ax * k + j] as f64;
                    }
                    a[(3 * row + ax, j)] = lm_w * v * sigma[j] as f64;
                }
                b[3 * row + ax] = lm_w * (q[ax] - mu[ax]);
            }
        }
        let mut ata = a.transpose() * &a;
        let atb = a.transpose() * &b;
        let lambda = opts.shape_prior * corr.len() as f64 * 1e-6;
        for j in 0..k {
            ata[(j, j)] += lambda;
        }
        if let Some(ch) = ata.cholesky() {
            let c = ch.solve(&atb);
            coeffs = c.iter().map(|&x| x as f32).collect();
        }
        // New similarity on the same pairs with the new shape.
        let shape = model.shape(&coeffs);
        let mut from: Vec<[f64; 3]> = corr.iter().map(|(i, _)| f64v(shape[*i])).collect();
        let mut to: Vec<[f64; 3]> = corr.iter().map(|(_, c)| *c).collect();
        let mut w = vec![1.0; from.len()];
        for (l, q) in &pairs {
            from.push(f64v(emb[*l].eval(&shape)));
            to.push(*q);
            w.push(lm_w * lm_w);
        }
        if let Some(s2) = umeyama(&from, &to, &w) {
            sim = s2;
        }
        fit_log.push(serde_json::json!({"round": round, "pairs": corr.len(), "mean_distance_mm": mean_d * 1e3}));
    }
    let shape = model.shape(&coeffs);
    let fitted: Vec<[f64; 3]> = shape.iter().map(|&p| sim.apply(f64v(p))).collect();
    let coeff_rms = (coeffs.iter().map(|c| (c * c) as f64).sum::<f64>() / k.max(1) as f64).sqrt();
    timings.insert("model_fit".to_string(), t2.elapsed().as_secs_f64());

    // 5. Non-rigid ICP.
    let t3 = Instant::now();
    let landmarks: Vec<Landmark> = pairs
        .iter()
        .map(|(l, q)| {
            let sp = &emb[*l];
            Landmark { vertices: sp.vertices, weights: sp.weights.map(|w| w as f64), target: *q }
        })
        .collect();
    let (reg, nrep) = nicp(&fitted, tris, &target, &landmarks, &vec![1.0; nv], &opts.nicp)
        .map_err(|e| fail(format!("non-rigid ICP: {e}")))?;
    timings.insert("nicp".to_string(), t3.elapsed().as_secs_f64());
    timings.insert("nicp_match".to_string(), nrep.match_s);
    timings.insert("nicp_solve".to_string(), nrep.solve_s);

    // Residuals.
    let residual_mm: Vec<f64> = (0..nv)
        .into_par_iter()
        .map(|i| {
            if !nrep.matched[i] {
                return f64::NAN;
            }
            target.closest(reg[i]).map(|c| c.3 * 1e3).unwrap_or(f64::NAN)
        })
        .collect();
    let mut regions = std::collections::BTreeMap::new();
    let mut masks: Vec<(String, Vec<bool>)> = vec![("all".into(), vec![true; nv])];
    for m in &model.regions.vertex {
        if m.weights.len() == nv {
            masks.push((m.name.clone(), m.weights.iter().map(|&w| w > 0.5).collect()));
        }
    }
    for (name, mask) in masks {
        let count = mask.iter().filter(|&&b| b).count();
        if count == 0 {
            continue;
        }
        let mut d: Vec<f64> =
            (0..nv).filter(|&i| mask[i] && residual_mm[i].is_finite()).map(|i| residual_mm[i]).collect();
        d.sort_by(f64::total_cmp);
        let n = d.len();
        regions.insert(
            name,
            RegionResidual {
                vertices: count,
                matched_fraction: n as f64 / count as f64,
                mean_mm: if n > 0 { d.iter().sum::<f64>() / n as f64 } else { f64::NAN },
                median_mm: if n > 0 { d[n / 2] } else { f64::NAN },
                max_mm: d.last().copied().unwrap_or(f64::NAN),
            },
        );
    }
    let reg32: Vec<[f32; 3]> = reg.iter().map(|p| p.map(|x| x as f32)).collect();
    let lm_res: Vec<f64> = pairs.iter().map(|(l, q)| dist(f64v(emb[*l].eval(&reg32)), *q) * 1e3).collect();
    let lm_all: Vec<[f32; 3]> =
        model.landmarks_3d(&reg32, None).iter().map(|&p| hfs.scan(f64v(p)).map(|x| x as f32)).collect();
    let vertices: Vec<[f32; 3]> = reg.iter().map(|&p| hfs.scan(p).map(|x| x as f32)).collect();
    timings.insert("total".to_string(), t0.elapsed().as_secs_f64());
    let report = RegisterReport {
        scan_vertices: scan.positions.len(),
        scan_triangles: scan.triangles.len(),
        metres_per_unit: s,
        frame_notes: notes,
        landmarks_source: source,
        landmark_views: views_info,
        scan_landmarks: scan_lm.iter().map(|q| q.map(|q| hfs.scan(q))).collect(),
        landmark_residual_mean_mm: lm_res.iter().sum::<f64>() / lm_res.len().max(1) as f64,
        landmark_residual_max_mm: lm_res.iter().fold(0.0f64, |m, &d| m.max(d)),
        model_fit: serde_json::json!({
            "landmarks_used": pairs.len(),
            "landmark_residual_rigid_start_mm": lm_start,
            "rounds": fit_log,
            "scale": sim.s,
            "coefficients": k,
            "coefficient_rms_sigma": coeff_rms,
        }),
        nicp_iterations: nrep.iterations,
        nicp_stages: nrep
            .stages
            .iter()
            .map(|s| {
                serde_json::json!({
                    "stiffness": s.stiffness, "landmark_weight": s.landmark_weight, "iterations": s.iterations,
                    "accepted": s.accepted, "mean_distance_mm": s.mean_distance * 1e3,
                })
            })
            .collect(),
        regions,
        timings_s: timings,
    };
    Ok(Registered { vertices, head_vertices: reg32, landmarks: lm_all, scan_head, residual_mm, report })
}

/// Loads dlib's detector and 68-point predictor from the asset store.
pub fn open_networks(store: &hifihead_assets::AssetStore) -> Result<(FaceDetector, ShapePredictor)> {
    use hifihead_assets::DlibModel;
    let file = |m| {
        store.dlib_model(m).map_err(|source| BuildError::Assets { what: "scan registration", source: Box::new(source) })
    };
    let det = FaceDetector::open(file(DlibModel::FaceDetector)?)
        .map_err(|source| BuildError::Face { what: "opening the face detector", source: Box::new(source) })?;
    let sp = ShapePredictor::open(file(DlibModel::Landmarks68)?)
        .map_err(|source| BuildError::Face { what: "opening the 68-point predictor", source: Box::new(source) })?;
    Ok((det, sp))
}

/// A picture to look at: the scan (left), the registered mesh (middle) and the
/// registered mesh coloured by its residual to the scan (right: blue 0 → red at
/// `max_mm`, grey where no correspondence was accepted), frontal and at 45° yaw
/// (two rows), linear RGB.
pub fn picture(model: &MorphableModel, reg: &Registered, max_mm: f64) -> Result<Image<f32>> {
    let size = 360usize;
    let f = 700.0;
    let cam = Camera::new(f, f, (size as f64 - 1.0) / 2.0, (size as f64 - 1.0) / 2.0, size, size);
    let (_, tip) = orient::head_width_at_nose(&reg.scan_head.positions).unwrap_or((0.0, [0.0; 3]));
    let centre = [tip[0] as f64, tip[1] as f64 + 0.01, tip[2] as f64 - 0.06];
    let mut light = sh::ambient(0.5);
    let d = sh::directional([0.25, -0.35, -1.0], std::f64::consts::PI * 0.7);
    for ch in 0..3 {
        for k in 0..9 {
            light[ch * 9 + k] += d[k];
        }
    }
    let heat: Vec<[f32; 3]> = reg.residual_mm.iter().map(|&v| heat_colour(v, max_mm)).collect();
    let grey = vec![[0.6f32, 0.6, 0.6]; reg.head_vertices.len()];
    let mut out = Image::<f32>::new(3 * size, 2 * size, 3, 0.0);
    for (row, yaw) in [0.0f64, 45.0].into_iter().enumerate() {
        let r = Pose::head_from_yaw_pitch_roll_deg(yaw, 0.0, 0.0, [0.0; 3]);
        let rc = r.transform_vector(centre);
        let pose = Pose::head_from_yaw_pitch_roll_deg(yaw, 0.0, 0.0, [-rc[0], -rc[1], 0.55 - rc[2]]);
        let view = View { camera: cam, camera_from_head: pose, sh: light.map(|v| v as f32) };
        let opts =
            RenderOptions { cull: Cull::None, near_m: 0.01, background: [0.1, 0.1, 0.12], outputs: Outputs::default() };
        let scan_alb = vec![[0.75f32, 0.62, 0.55]; reg.scan_head.positions.len()];
        let panels = [
            (&reg.scan_head.positions, &reg.scan_head.triangles, &scan_alb),
            (&reg.head_vertices, &model.topology.triangles, &grey),
            (&reg.head_vertices, &model.topology.triangles, &heat),
        ];
        for (col, (p, t, a)) in panels.into_iter().enumerate() {
            let scene = Scene { positions: p, triangles: t, albedo: Albedo::PerVertex(a) };
            let mut frame = render(&scene, &view, &opts)?;
            if col == 2 {
                // Heat colours unshaded where the mesh is (shading would change them).
                for y in 0..size {
                    for x in 0..size {
                        if frame.depth.get(x, y, 0).is_finite() {
                            let tri = frame.triangle.get(x, y, 0) as usize;
                            if let Some(tv) = model.topology.triangles.get(tri) {
                                let c = heat[tv[0] as usize];
                                for ch in 0..3 {
                                    frame.rgb.set(x, y, ch, c[ch]);
                                }
                            }
                        }
                    }
                }
            }
            for y in 0..size {
                for x in 0..size {
                    for ch in 0..3 {
                        out.set(col * size + x, row * size + y, ch, frame.rgb.get(x, y, ch));
                    }
                }
            }
        }
    }
    Ok(out)
}

/// A heat-map colour (blue 0 → red at `max`) per value; grey for NaN.
pub fn heat_colour(v: f64, max: f64) -> [f32; 3] {
    if !v.is_finite() {
        return [0.5, 0.5, 0.5];
    }
    let t = (v / max).clamp(0.0, 1.0) as f32;
    [t.min(0.5) * 2.0, 1.0 - (2.0 * t - 1.0).abs(), (1.0 - t * 2.0).max(0.0)]
}

/// The scans (OBJ/PLY/GLB) of a folder, sorted.
pub fn scan_files(dir: &std::path::Path) -> Result<Vec<std::path::PathBuf>> {
    let mut files: Vec<std::path::PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| BuildError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            matches!(
                p.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref(),
                Some("obj" | "ply" | "glb" | "gltf")
            )
        })
        .collect();
    files.sort();
    Ok(files)
}

/// Registers every scan of `dir` to `model`; with `out_dir`, writes each registered
/// mesh there (head frame, metres, the model's topology: what `model build --meshes`
/// reads) under the scan's file stem. Returns `(name, registration)` per scan.
pub fn register_folder(
    model: &MorphableModel,
    dir: &std::path::Path,
    nets: Option<(&FaceDetector, &ShapePredictor)>,
    opts: &RegisterOptions,
    out_dir: Option<&std::path::Path>,
) -> Result<Vec<(String, Registered)>> {
    let files = scan_files(dir)?;
    if files.is_empty() {
        return Err(BuildError::Meshes { path: dir.into(), reason: "no OBJ/PLY/GLB scan in the folder".into() });
    }
    if let Some(o) = out_dir {
        std::fs::create_dir_all(o).map_err(|e| BuildError::io(o, e))?;
    }
    let mut out = Vec::new();
    for f in &files {
        let scan = hifihead_export::read_mesh(f)
            .map_err(|source| BuildError::Mesh { path: f.clone(), source: Box::new(source) })?;
        let r = register_scan(model, &scan, nets, opts)
            .map_err(|e| BuildError::Register(format!("{}: {e}", f.display())))?;
        let name = f.file_stem().and_then(|s| s.to_str()).unwrap_or("scan").to_string();
        tracing::info!(
            "registered {} (face residual {:.3} mm)",
            f.display(),
            r.report.regions.get("face").map_or(f64::NAN, |x| x.mean_mm)
        );
        if let Some(o) = out_dir {
            let mut m = model.to_trimesh(&r.head_vertices);
            m.normals.clear();
            let p = o.join(format!("{name}.obj"));
            hifihead_export::write_mesh(&p, &m)
                .map_err(|source| BuildError::Mesh { path: p.clone(), source: Box::new(source) })?;
        }
        out.push((name, r));
    }
    Ok(out)
}
