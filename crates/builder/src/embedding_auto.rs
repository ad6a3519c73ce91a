//! The 68-point landmark embedding found automatically (issue 4 item 5), marked
//! [`LandmarkProvenance::DetectorVoted`].
//!
//! Procedure ([`detect_embedding`]): the mean head and `identities` seeded random
//! heads (with their sampled procedural skin albedo) are rendered from a grid of
//! yaws × pitches under a frontal SH light; dlib's CNN detector finds the face (when it
//! misses, the projected bounding box of the model's current landmarks, else of the
//! `face` region, is used instead and the view says so); the 68-point predictor places
//! the landmarks; each landmark pixel is back-projected through the rasteriser's
//! triangle id and barycentrics to a [`SurfacePoint`] (same topology for every
//! identity, so the point transfers to the mean shape).
//!
//! * Points 17–67: the votes of all views, evaluated on the mean shape, are reduced to
//!   their **medoid** (the vote with the least summed distance to the others) — a
//!   robust median that is itself a surface point.
//! * Jaw contour 0–16: the frontal point is the medoid of the most frontal views'
//!   votes; the candidate line is the set of vertices hit over all views (the nearest
//!   vertex of each vote), ordered front (largest z) to back and thinned, as the
//!   hand-picked stand-in does; the chin (8) keeps no line. The model's
//!   `landmark_points` then picks the silhouette candidate for a pose.
//!
//! The [`AutoEmbeddingReport`] gives per point the spread of the votes (mean distance
//! to the medoid, mm, on the mean shape), the distance to the model's current
//! embedding (the hand-picked stand-in for the default model), and the mean 2D
//! reprojection error of both embeddings against the detections over all views.

use hifihead_core::{sh, Camera, Image, Pose};
use hifihead_face::detect::FaceDetector;
use hifihead_face::shape::ShapePredictor;
use hifihead_render::{render, Albedo, Cull, Outputs, RenderOptions, Scene, View, NO_TRIANGLE};
use rayon::prelude::*;

use hifihead_morph::model::{region, JAW_CONTOUR};
use hifihead_morph::{
    LandmarkEmbedding, LandmarkProvenance, MorphableModel, SampleOptions, SurfacePoint, LANDMARK_COUNT,
};

use crate::{BuildError, Result};

/// The mouth landmarks (outer and inner lip contours).
const MOUTH: std::ops::Range<usize> = 48..68;

/// Options of [`detect_embedding`].
#[derive(Clone, Debug)]
pub struct AutoEmbeddingOptions {
    /// Head yaws in degrees (each combined with every pitch).
    pub yaws_deg: Vec<f64>,
    /// Head pitches in degrees.
    pub pitches_deg: Vec<f64>,
    /// Random identities besides the mean head.
    pub identities: usize,
    /// Seed of the identities (identity k uses `seed + k`).
    pub seed: u64,
    /// Scale of the identities' coefficients in σ.
    pub sigma: f32,
    /// Camera distance to the face centre, metres.
    pub distance_m: f64,
    /// Side of the square rendered images, pixels.
    pub size: usize,
    /// Focal length, pixels.
    pub focal_px: f64,
    /// Detector pyramid upsampling (0 = none).
    pub upsample: u32,
    /// Most candidates kept per jaw line.
    pub max_candidates: usize,
    /// Skip the detector and give the predictor the projected box of the model's
    /// current landmarks (for comparison).
    pub projected_box: bool,
    /// Re-run the predictor this many times on the box of its own previous points.
    pub refine_box: usize,
    /// Albedo texture per identity (index 0 = the mean head), in the model's UV
    /// layout; identities beyond its length (all, when empty) take the model's own
    /// albedo sample. The default model's build passes seeded draws of the procedural
    /// skin generator ([`crate::default_model::use_detected_landmarks`]): a basis
    /// sample is a PCA blend of the population and washes out what a detector keys
    /// on (brows, lip and lid edges, moles). Scored on synthetic frames (the
    /// `embedding_check` example of `hifihead-synth`), the draws gave 3.7 px against
    /// 4.1 px for basis samples, most of it on the jaw contour.
    pub albedos: Vec<Image<f32>>,
}

impl Default for AutoEmbeddingOptions {
    fn default() -> Self {
        AutoEmbeddingOptions {
            yaws_deg: vec![-30.0, -15.0, 0.0, 15.0, 30.0],
            pitches_deg: vec![-15.0, 0.0, 15.0],
            identities: 5,
            seed: 1,
            sigma: 1.0,
            distance_m: 0.5,
            size: 320,
            focal_px: 650.0,
            upsample: 0,
            max_candidates: 16,
            projected_box: false,
            refine_box: 0,
            albedos: Vec::new(),
        }
    }
}

/// One rendered view and what the detector and predictor made of it.
#[derive(Clone, Debug)]
pub struct ViewResult {
    /// 0 = the mean head, k ≥ 1 = random identity k.
    pub identity: usize,
    pub yaw_deg: f64,
    pub pitch_deg: f64,
    /// Whether the CNN detector found the face (else the fallback box was used).
    pub detected: bool,
    /// Detector score (when detected).
    pub score: Option<f32>,
    /// The face box given to the predictor.
    pub rect: [i64; 4],
    /// The 68 predicted points, pixels.
    pub points_2d: Vec<[f32; 2]>,
    /// Back-projected surface point per landmark (`None` off the mesh).
    pub hits: Vec<Option<SurfacePoint>>,
    /// The pose used (`camera_from_head`).
    pub camera_from_head: Pose,
}

/// Numbers on how well the views agree and how the result compares.
#[derive(Clone, Debug)]
pub struct AutoEmbeddingReport {
    pub views: Vec<ViewResult>,
    /// Views where the detector found the face.
    pub detected_views: usize,
    /// Per landmark: mean distance of the votes to the chosen point, mm (mean shape;
    /// jaw points: of the frontal views' votes).
    pub spread_mm: Vec<f32>,
    /// Mean of `spread_mm` over 17–67 (the fixed points).
    pub mean_spread_mm: f32,
    /// Per landmark: distance between the detected point and the model's previous
    /// embedding (frontal points), mm on the mean shape.
    pub distance_to_previous_mm: Vec<f32>,
    /// Mean of `distance_to_previous_mm` over all 68.
    pub mean_distance_to_previous_mm: f32,
    /// Mean 2D distance (pixels) between the detections and the projected detected
    /// embedding (with jaw sliding for the pose), over all views and points.
    pub reprojection_px_detected: f32,
    /// The same for the model's previous embedding.
    pub reprojection_px_previous: f32,
    /// As `reprojection_px_detected`, jaw contour 0–16 only (tests the sliding lines).
    pub reprojection_jaw_px_detected: f32,
    /// The same for the previous embedding.
    pub reprojection_jaw_px_previous: f32,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// A rendered frame of [`render_face`].
pub struct RenderedFace {
    /// 8-bit sRGB image for the detector.
    pub image: Image<u8>,
    /// Head triangle id per pixel ([`NO_TRIANGLE`] on the background and where an
    /// eyeball hides the head).
    pub triangle: Image<u32>,
    /// Barycentrics per pixel (3 channels).
    pub barycentrics: Image<f32>,
    /// Camera z-depth of the head per pixel (NaN off the head).
    pub depth: Image<f32>,
    pub camera: Camera,
    pub camera_from_head: Pose,
}

fn face_centre(model: &MorphableModel, shape: &[[f32; 3]]) -> [f64; 3] {
    let mut c = [0.0f64; 3];
    let mut n = 0.0;
    if let Some(m) = model.regions.get(region::FACE) {
        for (p, &w) in shape.iter().zip(&m.weights) {
            if w > 0.5 {
                for a in 0..3 {
                    c[a] += p[a] as f64;
                }
                n += 1.0;
            }
        }
    }
    if n == 0.0 {
        for p in shape {
            for a in 0..3 {
                c[a] += p[a] as f64;
            }
        }
        n = shape.len().max(1) as f64;
    }
    c.map(|v| v / n)
}

/// The pose that looks at the face of `shape` from `distance_m` with the head turned by
/// yaw/pitch (see [`Pose::head_from_yaw_pitch_roll_deg`]), the face centre on the axis.
pub fn face_pose(model: &MorphableModel, shape: &[[f32; 3]], yaw: f64, pitch: f64, distance_m: f64) -> Pose {
    let r = Pose::head_from_yaw_pitch_roll_deg(yaw, pitch, 0.0, [0.0; 3]);
    let rc = r.transform_vector(face_centre(model, shape));
    Pose::head_from_yaw_pitch_roll_deg(yaw, pitch, 0.0, [-rc[0], -rc[1], distance_m - rc[2]])
}

/// Renders `shape` with `albedo` (linear texture on the model's UVs, or a uniform skin
/// colour) for a pose, frontal-ish light, grey background.
pub fn render_face(
    model: &MorphableModel,
    shape: &[[f32; 3]],
    albedo: Option<&Image<f32>>,
    camera: &Camera,
    camera_from_head: Pose,
) -> Result<RenderedFace> {
    let skin = [0.62f32, 0.42, 0.33];
    let alb = match albedo {
        Some(t) if !model.topology.uvs.is_empty() => {
            Albedo::Texture { uvs: &model.topology.uvs, uv_triangles: &model.topology.uv_triangles, texture: t }
        }
        _ => Albedo::Uniform(skin),
    };
    let scene = Scene { positions: shape, triangles: &model.topology.triangles, albedo: alb };
    let mut light = sh::ambient(0.45);
    let d = sh::directional([0.25, -0.35, -1.0], std::f64::consts::PI * 0.75);
    for ch in 0..3 {
        for k in 0..9 {
            light[ch * 9 + k] += d[k];
        }
    }
    let view = View { camera: *camera, camera_from_head, sh: light.map(|v| v as f32) };
    let opts = RenderOptions {
        cull: Cull::Back,
        near_m: 0.01,
        background: [0.18, 0.2, 0.22],
        outputs: Outputs { barycentrics: true, ..Outputs::default() },
    };
    let mut frame = render(&scene, &view, &opts)?;
    // Eyeballs (accessories), moved with the identity's eye region; composited by depth.
    let (eye_pos, eye_tris, eye_alb) = eyeballs(model, shape);
    if !eye_tris.is_empty() {
        let scene = Scene { positions: &eye_pos, triangles: &eye_tris, albedo: Albedo::PerVertex(&eye_alb) };
        let o = RenderOptions { cull: Cull::None, outputs: Outputs::default(), ..opts };
        let eyes = render(&scene, &view, &o)?;
        let (w, h) = frame.rgb.dims();
        for y in 0..h {
            for x in 0..w {
                let (ze, zh) = (eyes.depth.get(x, y, 0), frame.depth.get(x, y, 0));
                if ze.is_finite() && (zh.is_nan() || ze < zh) {
                    for c in 0..3 {
                        frame.rgb.set(x, y, c, eyes.rgb.get(x, y, c));
                    }
                    // Landmarks on the eyeball belong to the nearest visible lid pixel.
                    frame.triangle.set(x, y, 0, NO_TRIANGLE);
                }
            }
        }
    }
    let image = hifihead_core::io::rgb8_from_linear(&frame.rgb);
    let barycentrics =
        frame.barycentrics.ok_or_else(|| BuildError::Embedding("the renderer gave no barycentrics".into()))?;
    Ok(RenderedFace {
        image,
        triangle: frame.triangle,
        barycentrics,
        depth: frame.depth,
        camera: *camera,
        camera_from_head,
    })
}

/// The eyeball accessory meshes for `shape` (shifted by the mean displacement of the
/// head vertices within 25 mm of each eye centre) with a per-vertex sclera/iris/pupil
/// albedo, gaze along +Z.
fn eyeballs(model: &MorphableModel, shape: &[[f32; 3]]) -> (Vec<[f32; 3]>, Vec<[u32; 3]>, Vec<[f32; 3]>) {
    let (mut pos, mut tris, mut alb) = (Vec::new(), Vec::new(), Vec::new());
    for m in model.accessories.meshes.iter().filter(|m| m.name.starts_with("eye_")) {
        let pts = &m.mesh.positions;
        if pts.is_empty() {
            continue;
        }
        let mut c = [0.0f32; 3];
        for p in pts {
            for a in 0..3 {
                c[a] += p[a] / pts.len() as f32;
            }
        }
        let mut off = [0.0f32; 3];
        let mut n = 0.0f32;
        for (q, p) in model.mean.iter().zip(shape) {
            if dist(*q, c) < 0.025 {
                for a in 0..3 {
                    off[a] += p[a] - q[a];
                }
                n += 1.0;
            }
        }
        let off = off.map(|v| v / n.max(1.0));
        let base = pos.len() as u32;
        for p in pts {
            let d = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
            let cz = d[2] / (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-9);
            alb.push(if cz > 0.985 {
                [0.02, 0.02, 0.02]
            } else if cz > 0.88 {
                [0.10, 0.06, 0.035]
            } else {
                [0.72, 0.68, 0.64]
            });
            pos.push([p[0] + off[0], p[1] + off[1], p[2] + off[2]]);
        }
        tris.extend(m.mesh.triangles.iter().map(|t| [t[0] + base, t[1] + base, t[2] + base]));
    }
    (pos, tris, alb)
}

fn project(cam: &Camera, pose: &Pose, p: [f32; 3]) -> Option<[f64; 2]> {
    cam.project(pose.transform_point([p[0] as f64, p[1] as f64, p[2] as f64]))
}

/// The surface point seen at pixel `(x, y)` (nearest covered head pixel within 4 px).
/// With `front_slab_m`, only pixels within that depth of the nearest head pixel of the
/// window count (lip landmarks must not fall into the mouth cavity behind the lips).
fn hit(r: &RenderedFace, tris: &[[u32; 3]], x: f32, y: f32, front_slab_m: Option<f32>) -> Option<SurfacePoint> {
    let (w, h) = r.triangle.dims();
    let (x0, y0) = (x.round() as i64, y.round() as i64);
    let inside = |px: i64, py: i64| px >= 0 && py >= 0 && px < w as i64 && py < h as i64;
    let mut zmax = f32::INFINITY;
    if let Some(slab) = front_slab_m {
        let mut zmin = f32::INFINITY;
        for dy in -4i64..=4 {
            for dx in -4i64..=4 {
                let (px, py) = (x0 + dx, y0 + dy);
                if inside(px, py) && r.triangle.get(px as usize, py as usize, 0) != NO_TRIANGLE {
                    zmin = zmin.min(r.depth.get(px as usize, py as usize, 0));
                }
            }
        }
        zmax = zmin + slab;
    }
    let mut best: Option<(i64, SurfacePoint)> = None;
    for dy in -4i64..=4 {
        for dx in -4i64..=4 {
            let (px, py) = (x0 + dx, y0 + dy);
            if !inside(px, py) {
                continue;
            }
            let (px, py) = (px as usize, py as usize);
            let t = r.triangle.get(px, py, 0);
            if t == NO_TRIANGLE || r.depth.get(px, py, 0) > zmax {
                continue;
            }
            let d2 = dx * dx + dy * dy;
            if best.as_ref().is_some_and(|(b, _)| *b <= d2) {
                continue;
            }
            let Some(tri) = tris.get(t as usize) else { continue };
            let b = r.barycentrics.pixel(px, py);
            best = Some((d2, SurfacePoint { vertices: *tri, weights: [b[0], b[1], b[2]] }));
        }
    }
    best.map(|(_, s)| s)
}

fn fallback_box(model: &MorphableModel, shape: &[[f32; 3]], cam: &Camera, pose: &Pose) -> [i64; 4] {
    let pts: Vec<[f32; 3]> = if model.landmarks.provenance != LandmarkProvenance::None {
        model.landmarks_3d(shape, Some(pose))
    } else {
        let m = model.regions.get(region::FACE);
        shape.iter().enumerate().filter(|(i, _)| m.is_none_or(|m| m.weights[*i] > 0.5)).map(|(_, p)| *p).collect()
    };
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in pts {
        if let Some(q) = project(cam, pose, p) {
            for a in 0..2 {
                lo[a] = lo[a].min(q[a]);
                hi[a] = hi[a].max(q[a]);
            }
        }
    }
    if !lo[0].is_finite() {
        let s = cam.width.min(cam.height) as i64;
        return [s / 4, s / 4, 3 * s / 4, 3 * s / 4];
    }
    [lo[0].round() as i64, lo[1].round() as i64, hi[0].round() as i64, hi[1].round() as i64]
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The medoid of `votes` (evaluated on `mean`) and the mean distance to it (metres).
fn medoid(votes: &[SurfacePoint], mean: &[[f32; 3]]) -> Option<(SurfacePoint, f32)> {
    let p: Vec<[f32; 3]> = votes.iter().map(|v| v.eval(mean)).collect();
    let (i, s) =
        (0..p.len()).map(|i| (i, p.iter().map(|q| dist(p[i], *q)).sum::<f32>())).min_by(|a, b| a.1.total_cmp(&b.1))?;
    Some((votes[i], s / p.len() as f32))
}

/// The candidate line of jaw landmark `l`: per yaw of the least-pitched views, the
/// medoid of the identities' votes; consecutive yaws joined by vertices snapped from
/// the straight segment between them (same side of the midline); ordered front (+Z)
/// to back, thinned to `max_len`.
fn jaw_line(views: &[ViewResult], l: usize, mean: &[[f32; 3]], frontal: u32, max_len: usize) -> Vec<u32> {
    let min_pitch = views.iter().map(|v| v.pitch_deg.abs()).fold(f64::INFINITY, f64::min);
    let mut yaws: Vec<f64> = views.iter().map(|v| v.yaw_deg).collect();
    yaws.sort_by(f64::total_cmp);
    yaws.dedup();
    let mut knots: Vec<u32> = Vec::new();
    for y in yaws {
        let votes: Vec<SurfacePoint> = views
            .iter()
            .filter(|v| v.yaw_deg == y && (v.pitch_deg.abs() - min_pitch).abs() < 1e-9)
            .filter_map(|v| v.hits[l])
            .collect();
        if let Some((m, _)) = medoid(&votes, mean) {
            knots.push(main_vertex(&m));
        }
    }
    knots.push(frontal);
    let side = mean[frontal as usize][0].signum();
    knots.retain(|&v| mean[v as usize][0] * side > 0.0);
    knots.sort_by(|&a, &b| mean[b as usize][2].total_cmp(&mean[a as usize][2]));
    knots.dedup();
    // Densify: snap points along each segment to the nearest same-side vertex.
    let mut line = Vec::new();
    for w in knots.windows(2) {
        let (a, b) = (mean[w[0] as usize], mean[w[1] as usize]);
        let steps = ((dist(a, b) / 0.003).ceil() as usize).max(1);
        for k in 0..steps {
            let t = k as f32 / steps as f32;
            let q = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])];
            let near = (0..mean.len())
                .filter(|&i| mean[i][0] * side > 0.0 && (mean[i][1] - q[1]).abs() < 0.01)
                .min_by(|&i, &j| dist(mean[i], q).total_cmp(&dist(mean[j], q)));
            if let Some(i) = near {
                line.push(i as u32);
            }
        }
    }
    line.extend(knots.last().copied());
    let mut seen = std::collections::HashSet::new();
    line.retain(|v| seen.insert(*v));
    let step = line.len().div_ceil(max_len.max(1)).max(1);
    line.into_iter().step_by(step).collect()
}

fn main_vertex(s: &SurfacePoint) -> u32 {
    let mut k = 0;
    for j in 1..3 {
        if s.weights[j] > s.weights[k] {
            k = j;
        }
    }
    s.vertices[k]
}

/// Finds the 68-point embedding of `model` by rendering, detecting and voting (see the
/// module doc). `model.landmarks` (if any) is used only for the fallback box and the
/// comparison in the report.
pub fn detect_embedding(
    model: &MorphableModel,
    detector: &FaceDetector,
    predictor: &ShapePredictor,
    opts: &AutoEmbeddingOptions,
) -> Result<(LandmarkEmbedding, AutoEmbeddingReport)> {
    let t0 = std::time::Instant::now();
    let err = BuildError::Embedding;
    if predictor.num_parts() != LANDMARK_COUNT {
        return Err(err(format!("shape predictor has {} parts, need 68", predictor.num_parts())));
    }
    if opts.yaws_deg.is_empty() || opts.pitches_deg.is_empty() || opts.size < 64 {
        return Err(err("no views (empty yaws/pitches or image under 64 px)".into()));
    }
    let mean: Vec<[f32; 3]> = model.mean.to_vec();
    let s = opts.size as f64;
    let cam = Camera::new(opts.focal_px, opts.focal_px, (s - 1.0) / 2.0, (s - 1.0) / 2.0, opts.size, opts.size);
    let mut jobs = Vec::new();
    for id in 0..=opts.identities {
        for &yaw in &opts.yaws_deg {
            for &pitch in &opts.pitches_deg {
                jobs.push((id, yaw, pitch));
            }
        }
    }
    // Shapes and albedos per identity.
    let people: Vec<(Vec<[f32; 3]>, Option<Image<f32>>)> = (0..=opts.identities)
        .map(|id| {
            let so = SampleOptions {
                seed: opts.seed + id as u64,
                mean: id == 0,
                sigma: opts.sigma,
                expressions: Vec::new(),
            };
            let shape = if id == 0 { mean.clone() } else { model.shape(&model.sample_coefficients(so.seed, so.sigma)) };
            let albedo = match opts.albedos.get(id) {
                Some(t) => Some(t.clone()),
                None => model.sample_albedo(&so),
            };
            (shape, albedo)
        })
        .collect();
    let views: Vec<ViewResult> = jobs
        .par_iter()
        .map(|&(id, yaw, pitch)| -> Result<ViewResult> {
            let (shape, albedo) = &people[id];
            let pose = face_pose(model, shape, yaw, pitch, opts.distance_m);
            let r = render_face(model, shape, albedo.as_ref(), &cam, pose)?;
            let best = if opts.projected_box {
                None
            } else {
                let dets = detector
                    .detect(&r.image, opts.upsample)
                    .map_err(|source| BuildError::Face { what: "face detection", source: Box::new(source) })?;
                dets.into_iter().max_by(|a, b| a.score.total_cmp(&b.score))
            };
            let (rect, detected, score) = match best {
                Some(d) => (d.rect, true, Some(d.score)),
                None => (fallback_box(model, shape, &cam, &pose), false, None),
            };
            let mut pts = predictor
                .predict(&r.image, rect)
                .map_err(|source| BuildError::Face { what: "68-point prediction", source: Box::new(source) })?;
            for _ in 0..opts.refine_box {
                let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
                for p in &pts {
                    for a in 0..2 {
                        lo[a] = lo[a].min(p[a]);
                        hi[a] = hi[a].max(p[a]);
                    }
                }
                let b = [lo[0].round() as i64, lo[1].round() as i64, hi[0].round() as i64, hi[1].round() as i64];
                pts = predictor
                    .predict(&r.image, b)
                    .map_err(|source| BuildError::Face { what: "68-point prediction", source: Box::new(source) })?;
            }
            let hits = pts
                .iter()
                .enumerate()
                .map(|(l, p)| hit(&r, &model.topology.triangles, p[0], p[1], MOUTH.contains(&l).then_some(0.006)))
                .collect();
            Ok(ViewResult {
                identity: id,
                yaw_deg: yaw,
                pitch_deg: pitch,
                detected,
                score,
                rect,
                points_2d: pts,
                hits,
                camera_from_head: pose,
            })
        })
        .collect::<Result<_>>()?;

    let min_yaw = opts.yaws_deg.iter().map(|y| y.abs()).fold(f64::INFINITY, f64::min);
    let mut points = vec![SurfacePoint::vertex(0); LANDMARK_COUNT];
    let mut spread = vec![f32::NAN; LANDMARK_COUNT];
    let mut jaw_candidates = vec![Vec::new(); JAW_CONTOUR.end];
    for l in 0..LANDMARK_COUNT {
        let jaw = JAW_CONTOUR.contains(&l);
        let votes: Vec<SurfacePoint> = views
            .iter()
            .filter(|v| !jaw || (v.yaw_deg.abs() - min_yaw).abs() < 1e-9)
            .filter_map(|v| v.hits[l])
            .collect();
        let (p, sp) = medoid(&votes, &mean).ok_or_else(|| err(format!("landmark {l}: no view hit the mesh")))?;
        points[l] = p;
        spread[l] = sp * 1000.0;
        if jaw && l != 8 {
            jaw_candidates[l] = jaw_line(&views, l, &mean, main_vertex(&p), opts.max_candidates);
        }
    }
    let emb = LandmarkEmbedding { points, jaw_candidates, provenance: LandmarkProvenance::DetectorVoted };

    let prev = &model.landmarks;
    let has_prev = prev.provenance != LandmarkProvenance::None;
    let distance: Vec<f32> = (0..LANDMARK_COUNT)
        .map(|l| match prev.points.get(l) {
            Some(q) if prev.provenance != LandmarkProvenance::None => {
                dist(emb.points[l].eval(&mean), q.eval(&mean)) * 1000.0
            }
            _ => f32::NAN,
        })
        .collect();
    let reproj = |e: &LandmarkEmbedding, range: std::ops::Range<usize>| -> f32 {
        // A light model that only carries the embedding (landmark_points needs no more).
        let src = hifihead_morph::ModelSource::Imported { format: "landmarks only".into(), files: vec![] };
        let mut m = MorphableModel::new("landmarks", src, Vec::new(), Vec::new());
        m.landmarks = e.clone();
        let (mut sum, mut n) = (0.0f64, 0usize);
        for v in &views {
            let shape = &people[v.identity].0;
            for (l, p) in m.landmarks_3d(shape, Some(&v.camera_from_head)).iter().enumerate() {
                if !range.contains(&l) {
                    continue;
                }
                if let Some(q) = project(&cam, &v.camera_from_head, *p) {
                    let d = v.points_2d[l];
                    sum += ((q[0] - d[0] as f64).powi(2) + (q[1] - d[1] as f64).powi(2)).sqrt();
                    n += 1;
                }
            }
        }
        (sum / n.max(1) as f64) as f32
    };
    let report = AutoEmbeddingReport {
        detected_views: views.iter().filter(|v| v.detected).count(),
        mean_spread_mm: spread[JAW_CONTOUR.end..].iter().sum::<f32>() / (LANDMARK_COUNT - JAW_CONTOUR.end) as f32,
        spread_mm: spread,
        mean_distance_to_previous_mm: distance.iter().sum::<f32>() / LANDMARK_COUNT as f32,
        distance_to_previous_mm: distance,
        reprojection_px_detected: reproj(&emb, 0..LANDMARK_COUNT),
        reprojection_px_previous: if has_prev { reproj(prev, 0..LANDMARK_COUNT) } else { f32::NAN },
        reprojection_jaw_px_detected: reproj(&emb, JAW_CONTOUR),
        reprojection_jaw_px_previous: if has_prev { reproj(prev, JAW_CONTOUR) } else { f32::NAN },
        seconds: 0.0,
        views,
    };
    Ok((emb, AutoEmbeddingReport { seconds: t0.elapsed().as_secs_f64(), ..report }))
}

impl AutoEmbeddingReport {
    /// A compact JSON summary (for a model's metadata): view counts, mean spread,
    /// distance to the previous embedding, reprojection errors, seconds, and the
    /// per-point spread / distance rounded to 0.1 mm.
    pub fn summary_json(&self) -> serde_json::Value {
        let r1 = |v: &[f32]| v.iter().map(|x| (x * 10.0).round() / 10.0).collect::<Vec<f32>>();
        serde_json::json!({
            "method": "rendered mean + random heads, dlib CNN detector + 68-point predictor, back-projected, medoid vote",
            "views": self.views.len(),
            "detected_views": self.detected_views,
            "mean_spread_mm": self.mean_spread_mm,
            "mean_distance_to_previous_mm": self.mean_distance_to_previous_mm,
            "reprojection_px": {
                "detected": self.reprojection_px_detected,
                "previous": self.reprojection_px_previous,
                "jaw_detected": self.reprojection_jaw_px_detected,
                "jaw_previous": self.reprojection_jaw_px_previous,
            },
            "seconds": self.seconds,
            "spread_mm": r1(&self.spread_mm),
            "distance_to_previous_mm": r1(&self.distance_to_previous_mm),
        })
    }
}
