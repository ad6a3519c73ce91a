//! The multi-view optimisation of paper §5.2: Adam over the shared shape and albedo
//! coefficients and each view's SH light and pose, through the differentiable
//! renderer (hard visibility, `hifihead_render::{render, backward}`).
//!
//! Per iteration and view: render the current head (per-vertex albedo from the
//! model's albedo basis at the vertex UVs) into the view's 300×300 crop, form the
//! per-pixel gradients of the RGB (ℓ2,1) and truncated depth terms on the face region,
//! add the identity term's image gradient (recomputed every `id_every` iterations and
//! reused in between), back-propagate, and add the landmark term analytically. The
//! views are independent tasks until their gradients are summed (in view order, so
//! the result does not depend on the thread count). The vertex gradients of all views
//! are pulled back through the shape basis (`dL/dα = diag(σ) Uᵀ dL/dX`), the albedo
//! gradients through the albedo basis; both products, and the evaluation of shape and
//! albedo, read a bfloat16 copy of the bases at the front vertices ([`crate::basis`]).
//!
//! Parameter units for Adam (a step of the learning rate moves a parameter by that
//! much times its unit): shape and albedo coefficients 1 σ, SH coefficients 0.2,
//! rotation 0.02 rad, translation 0.01 m. With the paper's schedule (0.05, ×0.9 every
//! 10 iterations, 150 iterations) a coefficient can travel at most ≈ 4 σ, a view
//! 0.08 rad and 4 cm.

use std::time::Instant;

use hifihead_core::dot::dot_f32;
use hifihead_core::sh::lambert_basis;
use hifihead_core::{Image, Pose};
use hifihead_face::descriptor::{dlib_unit_from_linear, FaceDescriptor};
use hifihead_morph::{ColourEncoding, MorphableModel};
use hifihead_render::{backward, render, Albedo, Frame, ImageGrads, RenderOptions, Scene, View, NO_TRIANGLE};
use rayon::prelude::*;
use serde::Serialize;

use crate::adam::{scheduled_lr, Adam};
use crate::basis::CompactBasis;
use crate::landmarks::landmark_term;
use crate::views::FitView;
use crate::{FitError, FitOptions, Result};

/// The model's albedo basis sampled at each vertex's UV (nearest modelled texel).
#[derive(Clone, Debug)]
pub struct VertexAlbedo {
    /// Mean per vertex, in the model's encoding.
    pub mean: Vec<[f32; 3]>,
    /// `3N × K` row-major, already multiplied by σ.
    pub basis: Vec<f32>,
    pub k: usize,
    pub srgb: bool,
}

impl VertexAlbedo {
    /// `None` when the model has no albedo model or no UVs.
    pub fn from_model(model: &MorphableModel) -> Option<Self> {
        let alb = model.albedo.as_ref()?;
        let topo = &model.topology;
        if topo.uvs.is_empty() || topo.uv_triangles.len() != topo.triangles.len() {
            return None;
        }
        let n = model.vertex_count();
        let mut vuv: Vec<Option<[f32; 2]>> = vec![None; n];
        for (t, ut) in topo.triangles.iter().zip(&topo.uv_triangles) {
            for c in 0..3 {
                let v = t[c] as usize;
                if vuv[v].is_none() {
                    vuv[v] = topo.uvs.get(ut[c] as usize).copied();
                }
            }
        }
        let size = alb.size as usize;
        let k = alb.basis.components();
        let texel_index = |x: usize, y: usize| -> Option<usize> {
            let t = (y * size + x) as u32;
            match &alb.texels {
                None => Some(t as usize),
                Some(list) => list.binary_search(&t).ok(),
            }
        };
        let p = alb.texel_count();
        let mut avg = [0.0f64; 3];
        for j in 0..p {
            for c in 0..3 {
                avg[c] += alb.mean[3 * j + c] as f64 / p.max(1) as f64;
            }
        }
        let mut mean = vec![[avg[0] as f32, avg[1] as f32, avg[2] as f32]; n];
        let mut basis = vec![0.0f32; 3 * n * k];
        for v in 0..n {
            let Some(uv) = vuv[v] else { continue };
            let cx = ((uv[0] * size as f32 - 0.5).round() as i64).clamp(0, size as i64 - 1);
            let cy = ((uv[1] * size as f32 - 0.5).round() as i64).clamp(0, size as i64 - 1);
            let mut found = None;
            'search: for r in 0..=3i64 {
                for dy in -r..=r {
                    for dx in -r..=r {
                        let (x, y) = (cx + dx, cy + dy);
                        if x < 0 || y < 0 || x >= size as i64 || y >= size as i64 {
                            continue;
                        }
                        if let Some(j) = texel_index(x as usize, y as usize) {
                            found = Some(j);
                            break 'search;
                        }
                    }
                }
            }
            let Some(j) = found else { continue };
            for c in 0..3 {
                mean[v][c] = alb.mean[3 * j + c];
                let row = (3 * j + c) * k;
                for q in 0..k {
                    basis[(3 * v + c) * k + q] = alb.basis.basis[row + q] * alb.basis.sigma[q];
                }
            }
        }
        Some(VertexAlbedo { mean, basis, k, srgb: alb.encoding == ColourEncoding::Srgb })
    }

    /// Linear-RGB albedo per vertex for coefficients `beta` (units of σ), and the
    /// derivative of each linear value w.r.t. the model-encoded one.
    pub fn eval(&self, beta: &[f64]) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
        let all: Vec<u32> = (0..self.mean.len() as u32).collect();
        self.eval_at(beta, &all)
    }

    /// [`Self::eval`] at the vertices `which` only (the others keep their mean, in the
    /// model's encoding, and slope 0: nothing renders them).
    pub fn eval_at(&self, beta: &[f64], which: &[u32]) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
        let k = self.k.min(beta.len());
        let b: Vec<f32> = beta.iter().take(k).map(|&x| x as f32).collect();
        let encoded: Vec<[f32; 3]> = which
            .par_iter()
            .map(|&v| {
                let v = v as usize;
                let mut a = self.mean[v];
                for c in 0..3 {
                    a[c] += dot_f32(&self.basis[(3 * v + c) * self.k..(3 * v + c) * self.k + k], &b);
                }
                a
            })
            .collect();
        self.decode(which, &encoded)
    }

    /// The optimisation's bfloat16 copy of the basis at the vertices `which`.
    pub fn compact(&self, which: &[u32]) -> CompactBasis {
        CompactBasis::new(which, self.k, |v, c, q| self.basis[(3 * v + c) * self.k + q])
    }

    /// [`Self::eval_at`] from the compact copy `cb` (at its vertices).
    pub fn eval_compact(&self, cb: &CompactBasis, beta: &[f64]) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
        let encoded = cb.eval(&self.mean, beta);
        self.decode(&cb.vertices, &encoded)
    }

    /// Linear values and slopes from model-encoded values at `which`; every other
    /// vertex keeps its mean (encoded) and slope 0.
    fn decode(&self, which: &[u32], encoded: &[[f32; 3]]) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
        let mut albedo = self.mean.clone();
        let mut slope = vec![[0.0f32; 3]; self.mean.len()];
        for (&v, e) in which.iter().zip(encoded) {
            let (mut a, mut d) = (*e, [1.0f32; 3]);
            for c in 0..3 {
                if self.srgb {
                    (a[c], d[c]) = linear_and_slope_from_srgb(a[c]);
                } else {
                    d[c] = if (0.0..=1.0).contains(&a[c]) { 1.0 } else { 0.0 };
                    a[c] = a[c].clamp(0.0, 1.0);
                }
            }
            albedo[v as usize] = a;
            slope[v as usize] = d;
        }
        (albedo, slope)
    }
}

/// The linear value of an sRGB-encoded `s` (clamped to [0, 1]) and its derivative
/// d linear / d s (0 where the clamp is active): one `powf` for both.
fn linear_and_slope_from_srgb(s: f32) -> (f32, f32) {
    if !(0.0..=1.0).contains(&s) {
        return (hifihead_core::colour::linear_from_srgb(s.clamp(0.0, 1.0)), 0.0);
    }
    if s <= 0.04045 {
        (s / 12.92, 1.0 / 12.92)
    } else {
        let t = (s + 0.055) / 1.055;
        let lin = t.powf(2.4);
        (lin, 2.4 * lin / t / 1.055)
    }
}

/// The part of the head the views can see: the vertices outside the model's
/// `back_head` region (all when it has none) and the triangles among them. Rendering
/// and differentiating only these leaves the losses unchanged (they count face pixels;
/// the back of the head never occludes the face in a selfie view) at a fraction of the
/// basis products.
pub fn front_part(model: &MorphableModel) -> (Vec<u32>, Vec<[u32; 3]>) {
    let n = model.vertex_count();
    let keep: Vec<bool> = match model.regions.get("back_head") {
        Some(m) if m.weights.len() == n => m.weights.iter().map(|&w| w < 0.5).collect(),
        _ => vec![true; n],
    };
    let tris: Vec<[u32; 3]> =
        model.topology.triangles.iter().filter(|t| t.iter().all(|&v| keep[v as usize])).copied().collect();
    let mut used = vec![false; n];
    for t in &tris {
        for &v in t {
            used[v as usize] = true;
        }
    }
    ((0..n as u32).filter(|&v| used[v as usize]).collect(), tris)
}

/// The parameters being optimised.
#[derive(Clone, Debug, Serialize)]
pub struct FitState {
    /// Shape coefficients (units of σ).
    pub shape: Vec<f64>,
    /// Albedo coefficients (units of σ).
    pub albedo: Vec<f64>,
    /// 27 SH coefficients per view (camera frame, channel-major).
    pub sh: Vec<Vec<f64>>,
    /// `camera_from_head` per view.
    pub poses: Vec<Pose>,
}

impl FitState {
    pub fn shape_f32(&self) -> Vec<f32> {
        self.shape.iter().map(|&a| a as f32).collect()
    }
}

/// The loss terms at one iteration (each already multiplied by its weight).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct LossRecord {
    pub iteration: usize,
    pub total: f64,
    pub rgb: f64,
    pub dep: f64,
    pub id: f64,
    pub lan: f64,
    pub reg: f64,
    /// Mean absolute depth residual over the face pixels of all views (mm), for people.
    pub depth_mae_mm: f64,
}

/// Milliseconds per iteration spent in each part.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct IterationCost {
    pub shape_ms: f64,
    pub render_ms: f64,
    pub losses_ms: f64,
    pub identity_ms: f64,
    pub backward_ms: f64,
    pub landmarks_ms: f64,
    pub pull_back_ms: f64,
    pub total_ms: f64,
}

/// The outcome of [`optimize`].
#[derive(Clone, Debug, Serialize)]
pub struct Optimized {
    pub state: FitState,
    pub curve: Vec<LossRecord>,
    /// Mean cost per iteration.
    pub cost: IterationCost,
    /// How often the identity term was evaluated.
    pub identity_evaluations: usize,
}

/// Per-triangle flag: all three vertices in the model's `face` region (all triangles
/// when the model has none).
pub fn face_triangles(model: &MorphableModel) -> Vec<bool> {
    match model.regions.get("face") {
        Some(m) if m.weights.len() == model.vertex_count() => {
            model.topology.triangles.iter().map(|t| t.iter().all(|&v| m.weights[v as usize] > 0.5)).collect()
        }
        _ => vec![true; model.triangle_count()],
    }
}

/// 27 SH coefficients as the renderer's `f32` array.
pub(crate) fn to_sh(v: &[f64]) -> [f32; 27] {
    let mut s = [0.0f32; 27];
    for (a, b) in s.iter_mut().zip(v) {
        *a = *b as f32;
    }
    s
}

/// SH light of one view by linear least squares: `I_c = a_c Σ_k L_ck B_k(n)` over the
/// face pixels of a render with albedo `albedo`; ambient 1 when too few pixels. With
/// `grey`, one set of 9 coefficients for all three channels (`L_ck = L_k`), fitted to
/// the three channels together.
pub fn estimate_light(
    model: &MorphableModel,
    shape: &[[f32; 3]],
    albedo: &[[f32; 3]],
    face_tri: &[bool],
    view: &FitView,
    pose: &Pose,
    grey: bool,
) -> Result<Vec<f64>> {
    let scene = Scene { positions: shape, triangles: &model.topology.triangles, albedo: Albedo::PerVertex(albedo) };
    let opts = RenderOptions {
        outputs: hifihead_render::Outputs { normal: true, albedo: true, ..Default::default() },
        ..Default::default()
    };
    let v = View { camera: view.camera, camera_from_head: *pose, sh: to_sh(&hifihead_core::sh::ambient(1.0)) };
    let f = render(&scene, &v, &opts)?;
    let (Some(nimg), Some(aimg)) = (&f.normal, &f.albedo) else {
        return Ok(hifihead_core::sh::ambient(1.0).to_vec());
    };
    let ambient = hifihead_core::sh::ambient(1.0);
    // The normal equations of each channel, or (grey) of all three summed.
    let mut systems = vec![(nalgebra::SMatrix::<f64, 9, 9>::zeros(), nalgebra::SVector::<f64, 9>::zeros(), 0usize); 3];
    for y in 0..f.height() {
        for x in 0..f.width() {
            let t = f.triangle.get(x, y, 0);
            if t == NO_TRIANGLE || !face_tri[t as usize] || view.data.get(x, y, 0) == 0 {
                continue;
            }
            let nn = [nimg.get(x, y, 0) as f64, nimg.get(x, y, 1) as f64, nimg.get(x, y, 2) as f64];
            let b = lambert_basis(nn);
            for c in 0..3 {
                let a = aimg.get(x, y, c) as f64;
                let row = nalgebra::SVector::<f64, 9>::from_fn(|k, _| a * b[k]);
                let s = &mut systems[if grey { 0 } else { c }];
                s.0 += row * row.transpose();
                s.1 += row * view.colour.get(x, y, c) as f64;
                s.2 += 1;
            }
        }
    }
    let mut out = ambient.to_vec();
    for c in 0..3 {
        let (mut ata, mut atb, n) = systems[if grey { 0 } else { c }];
        if n < 50 * if grey { 3 } else { 1 } {
            return Ok(ambient.to_vec());
        }
        for k in 0..9 {
            ata[(k, k)] += 1e-3 * n as f64;
        }
        atb[0] += 1e-3 * n as f64 * ambient[c * 9];
        match ata.cholesky().map(|ch| ch.solve(&atb)) {
            Some(s) if s.iter().all(|v| v.is_finite()) => out[c * 9..c * 9 + 9].copy_from_slice(s.as_slice()),
            _ => out[c * 9..c * 9 + 9].copy_from_slice(&ambient[c * 9..c * 9 + 9]),
        }
    }
    Ok(out)
}

/// Albedo coefficients by ridge regression on the delit colour of the visible face
/// vertices of all views (paper §5.1's second regression, per vertex instead of on
/// an unwrapped texture: the UV unwrap is the reflectance stage's).
pub fn initial_albedo(
    model: &MorphableModel,
    valb: &VertexAlbedo,
    shape: &[[f32; 3]],
    views: &[FitView],
    poses: &[Pose],
    sh: &[Vec<f64>],
) -> Result<Vec<f64>> {
    let k = valb.k;
    let face = model.regions.get("face").map(|m| m.weights.clone());
    let (albedo, _) = valb.eval(&vec![0.0; k]);
    let n = model.vertex_count();
    let mut sum = vec![[0.0f64; 3]; n];
    let mut wsum = vec![0.0f64; n];
    for (vi, view) in views.iter().enumerate() {
        let scene =
            Scene { positions: shape, triangles: &model.topology.triangles, albedo: Albedo::PerVertex(&albedo) };
        let v = View { camera: view.camera, camera_from_head: poses[vi], sh: to_sh(&sh[vi]) };
        let f = render(&scene, &v, &RenderOptions::default())?;
        for i in 0..n {
            if face.as_ref().is_some_and(|w| w[i] <= 0.5) {
                continue;
            }
            let p = f.camera_positions[i];
            let p64 = [p[0] as f64, p[1] as f64, p[2] as f64];
            let Some(uv) = view.camera.project(p64) else { continue };
            let (x, y) = (uv[0].round(), uv[1].round());
            if x < 0.0 || y < 0.0 || x >= f.width() as f64 || y >= f.height() as f64 {
                continue;
            }
            let (x, y) = (x as usize, y as usize);
            let z = f.depth.get(x, y, 0);
            if !(z.is_finite() && (z - p[2]).abs() < 2e-3) || view.data.get(x, y, 0) == 0 {
                continue;
            }
            let nv = f.vertex_normals[i];
            let len = (p64[0] * p64[0] + p64[1] * p64[1] + p64[2] * p64[2]).sqrt();
            let cos = -(nv[0] as f64 * p64[0] + nv[1] as f64 * p64[1] + nv[2] as f64 * p64[2]) / len;
            if cos < 0.3 {
                continue;
            }
            let b = lambert_basis([nv[0] as f64, nv[1] as f64, nv[2] as f64]);
            let mut ok = true;
            let mut obs = [0.0f64; 3];
            for c in 0..3 {
                let s: f64 = (0..9).map(|q| sh[vi][c * 9 + q] * b[q]).sum();
                if s < 0.05 {
                    ok = false;
                    break;
                }
                obs[c] = view.colour.get(x, y, c) as f64 / s;
            }
            if ok {
                for c in 0..3 {
                    sum[i][c] += cos * obs[c];
                }
                wsum[i] += cos;
            }
        }
    }
    let noise = 0.05f64;
    let mut ata = nalgebra::DMatrix::<f64>::zeros(k, k);
    let mut atb = nalgebra::DVector::<f64>::zeros(k);
    let mut used = 0usize;
    for i in 0..n {
        if wsum[i] <= 0.0 {
            continue;
        }
        used += 1;
        let w = wsum[i].min(2.0) / (noise * noise) / 1000.0;
        for c in 0..3 {
            let target = sum[i][c] / wsum[i];
            let target_enc = if valb.srgb {
                hifihead_core::colour::srgb_from_linear(target.clamp(0.0, 1.0) as f32) as f64
            } else {
                target
            };
            let r = target_enc - valb.mean[i][c] as f64;
            let row = &valb.basis[(3 * i + c) * k..(3 * i + c + 1) * k];
            for q in 0..k {
                atb[q] += w * row[q] as f64 * r;
                for s in q..k {
                    ata[(q, s)] += w * row[q] as f64 * row[s] as f64;
                }
            }
        }
    }
    if used < 100 || k == 0 {
        return Ok(vec![0.0; k]);
    }
    for q in 0..k {
        for s in 0..q {
            ata[(q, s)] = ata[(s, q)];
        }
        ata[(q, q)] += 1.0;
    }
    match ata.cholesky() {
        Some(ch) => {
            let sol = ch.solve(&atb);
            Ok(sol.iter().map(|v| if v.is_finite() { v.clamp(-3.0, 3.0) } else { 0.0 }).collect())
        }
        None => Ok(vec![0.0; k]),
    }
}

/// The descriptor of a linear-RGB crop (the identity term's target).
pub fn target_descriptor(desc: &FaceDescriptor, view: &FitView) -> Result<Vec<f32>> {
    let img = view.colour.map(|v| dlib_unit_from_linear(v).0);
    Ok(desc.compute_from_image(&img, &view.landmarks_2d)?)
}

/// Runs the optimisation from `init`.
pub fn optimize(
    model: &MorphableModel,
    views: &[FitView],
    valb: Option<&VertexAlbedo>,
    descriptor: Option<&FaceDescriptor>,
    init: FitState,
    opts: &FitOptions,
    mut progress: impl FnMut(usize, &LossRecord),
) -> Result<Optimized> {
    let losses = opts.losses;
    let w = opts.weights;
    let nv = views.len();
    if nv == 0 {
        return Err(FitError::Input("optimisation: no view".into()));
    }
    let k = init.shape.len();
    let ka = if losses.rgb || losses.id { valb.map_or(0, |a| a.k).min(init.albedo.len()) } else { 0 };
    let (front_vertices, front_tris) = front_part(model);
    let face_all = face_triangles(model);
    let face_tri: Vec<bool> = {
        let mut it = model.topology.triangles.iter().zip(&face_all);
        front_tris.iter().map(|t| it.by_ref().find(|(u, _)| *u == t).is_some_and(|(_, &f)| f)).collect()
    };
    let mut shape = model.mean.to_vec();
    let shape_basis = CompactBasis::shape(model, k, &front_vertices);
    let albedo_basis = valb.filter(|_| ka > 0).map(|a| a.compact(&front_vertices));
    let targets: Vec<Option<Vec<f32>>> = match (losses.id, descriptor) {
        (true, Some(d)) => views.iter().map(|v| target_descriptor(d, v).map(Some)).collect::<Result<_>>()?,
        _ => vec![None; nv],
    };
    // Parameter vector: α | β | (sh 27, pose 6) per view.
    let off_b = k;
    let off_v = k + ka;
    let np = off_v + 33 * nv;
    let mut x = vec![0.0f64; np];
    let mut scale = vec![1.0f64; np];
    x[..k].copy_from_slice(&init.shape);
    x[off_b..off_b + ka].copy_from_slice(&init.albedo[..ka]);
    let optimise_light = losses.rgb || losses.id;
    for v in 0..nv {
        let o = off_v + 33 * v;
        for c in 0..27 {
            x[o + c] = init.sh[v].get(c).copied().unwrap_or(0.0);
            scale[o + c] = if optimise_light { 0.2 } else { 0.0 };
        }
        if opts.grey_light {
            for q in 0..9 {
                let m = (x[o + q] + x[o + 9 + q] + x[o + 18 + q]) / 3.0;
                for c in 0..3 {
                    x[o + c * 9 + q] = m;
                }
            }
        }
        let p = init.poses[v].params();
        for c in 0..6 {
            x[o + 27 + c] = p[c];
            scale[o + 27 + c] = if c < 3 { 0.02 } else { 0.01 };
        }
    }
    let geometric = losses.dep || losses.lan || losses.rgb || losses.id;
    if !geometric {
        scale[..k].iter_mut().for_each(|s| *s = 0.0);
    }
    let mut adam = Adam::new(np);
    let mut curve = Vec::with_capacity(opts.iterations + 1);
    let mut cost = IterationCost::default();
    let mut id_cache: Vec<Option<(f64, Image<f32>)>> = vec![None; nv];
    let mut id_evals = 0usize;
    let n = model.vertex_count();
    let iterations = opts.iterations;
    let halves: Vec<FitView> =
        if opts.coarse_iterations > 0 { views.iter().map(FitView::half).collect() } else { Vec::new() };
    for it in 0..=iterations {
        let t_it = Instant::now();
        let t = Instant::now();
        for (&v, p) in front_vertices.iter().zip(shape_basis.eval(&model.mean, &x[..k])) {
            shape[v as usize] = p;
        }
        let beta = &x[off_b..off_b + ka];
        let (albedo, slope) = match (valb, &albedo_basis) {
            (Some(a), Some(cb)) => a.eval_compact(cb, beta),
            _ => (vec![[0.7f32, 0.55, 0.5]; n], vec![[1.0f32; 3]; n]),
        };
        cost.shape_ms += t.elapsed().as_secs_f64() * 1e3;
        let mut gx = vec![[0.0f64; 3]; n];
        let mut ga = vec![[0.0f32; 3]; n];
        let mut grad = vec![0.0f64; np];
        let mut rec = LossRecord { iteration: it, ..Default::default() };
        let (mut dep_abs, mut dep_n) = (0.0f64, 0usize);
        let coarse = it < opts.coarse_iterations;
        let ctx = StepContext {
            losses,
            weights: &w,
            face_tri: &face_tri,
            triangles: &front_tris,
            shape: &shape,
            albedo: &albedo,
            model,
            descriptor,
            fraction: 1.0 / nv as f64,
            identity_due: it % opts.id_every.max(1) == 0 && it < iterations,
            last: it == iterations,
        };
        // The views are independent until their gradients are summed: one rayon task
        // each (the descriptor's layers are too small to spread over the cores alone).
        let steps: Vec<ViewStep> = views
            .par_iter()
            .zip(id_cache.par_iter_mut())
            .enumerate()
            .map(|(vi, (full_view, cache))| {
                let view = if coarse { &halves[vi] } else { full_view };
                let o = off_v + 33 * vi;
                let pose = Pose::from_params([x[o + 27], x[o + 28], x[o + 29], x[o + 30], x[o + 31], x[o + 32]]);
                view_step(&ctx, view, full_view, pose, to_sh(&x[o..o + 27]), targets[vi].as_deref(), cache)
            })
            .collect::<Result<_>>()?;
        for (vi, st) in steps.into_iter().enumerate() {
            let o = off_v + 33 * vi;
            if let Some(g) = &st.grads {
                for (acc, g) in gx.iter_mut().zip(&g.positions) {
                    for a in 0..3 {
                        acc[a] += g[a] as f64;
                    }
                }
                for (acc, g) in ga.iter_mut().zip(&g.albedo_vertex) {
                    for c in 0..3 {
                        acc[c] += g[c];
                    }
                }
                for c in 0..27 {
                    grad[o + c] += g.sh[c] as f64;
                }
                for c in 0..6 {
                    grad[o + 27 + c] += g.pose[c] as f64;
                }
            }
            for c in 0..6 {
                grad[o + 27 + c] += st.landmark_pose[c];
            }
            for (vtx, gv) in &st.landmark_vertices {
                for a in 0..3 {
                    gx[*vtx as usize][a] += gv[a];
                }
            }
            rec.rgb += st.rec.rgb;
            rec.dep += st.rec.dep;
            rec.id += st.rec.id;
            rec.lan += st.rec.lan;
            dep_abs += st.dep_abs;
            dep_n += st.dep_n;
            id_evals += st.identity_evaluated as usize;
            cost.render_ms += st.cost.render_ms;
            cost.losses_ms += st.cost.losses_ms;
            cost.identity_ms += st.cost.identity_ms;
            cost.backward_ms += st.cost.backward_ms;
            cost.landmarks_ms += st.cost.landmarks_ms;
        }
        if opts.grey_light {
            // One light for the three channels: each shared coefficient takes the sum
            // of its channels' gradients, so Adam moves the three copies together
            // (they start equal, see `estimate_light`).
            for v in 0..nv {
                let o = off_v + 33 * v;
                for q in 0..9 {
                    let g = grad[o + q] + grad[o + 9 + q] + grad[o + 18 + q];
                    for c in 0..3 {
                        grad[o + c * 9 + q] = g;
                    }
                }
            }
        }
        let t = Instant::now();
        if k > 0 && it < iterations {
            let ga_shape = shape_basis.pull_back(|v| gx[v].map(|g| g as f32));
            let m = ga_shape.len().min(k);
            grad[..m].copy_from_slice(&ga_shape[..m]);
        }
        if let (Some(cb), true) = (&albedo_basis, it < iterations) {
            let gb = cb.pull_back(|v| [0, 1, 2].map(|c| ga[v][c] * slope[v][c]));
            grad[off_b..off_b + ka].copy_from_slice(&gb[..ka]);
        }
        cost.pull_back_ms += t.elapsed().as_secs_f64() * 1e3;
        if losses.reg {
            let (ws, wa) = (w.reg * w.shape, w.reg * w.albedo);
            for q in 0..k {
                rec.reg += ws * x[q] * x[q];
                grad[q] += 2.0 * ws * x[q];
            }
            for q in 0..ka {
                let b = x[off_b + q];
                rec.reg += wa * b * b;
                grad[off_b + q] += 2.0 * wa * b;
            }
        }
        rec.total = rec.rgb + rec.dep + rec.id + rec.lan + rec.reg;
        rec.depth_mae_mm = if dep_n > 0 { dep_abs / dep_n as f64 } else { f64::NAN };
        if !rec.total.is_finite() || grad.iter().any(|g| !g.is_finite()) {
            return Err(FitError::Diverged {
                step: "optimisation",
                detail: format!("non-finite loss or gradient at iteration {it} (loss {})", rec.total),
            });
        }
        progress(it, &rec);
        curve.push(rec);
        cost.total_ms += t_it.elapsed().as_secs_f64() * 1e3;
        if it == iterations {
            break;
        }
        let lr = scheduled_lr(opts.learning_rate, opts.lr_decay, opts.lr_decay_every, it);
        adam.step(&mut x, &grad, lr, &scale);
    }
    let iters = (iterations + 1) as f64;
    for c in [
        &mut cost.shape_ms,
        &mut cost.render_ms,
        &mut cost.losses_ms,
        &mut cost.identity_ms,
        &mut cost.backward_ms,
        &mut cost.landmarks_ms,
        &mut cost.pull_back_ms,
        &mut cost.total_ms,
    ] {
        *c /= iters;
    }
    let state = FitState {
        shape: x[..k].to_vec(),
        albedo: {
            let mut a = init.albedo.clone();
            a[..ka].copy_from_slice(&x[off_b..off_b + ka]);
            a
        },
        sh: (0..nv).map(|v| x[off_v + 33 * v..off_v + 33 * v + 27].to_vec()).collect(),
        poses: (0..nv)
            .map(|v| {
                let o = off_v + 33 * v + 27;
                Pose::from_params([x[o], x[o + 1], x[o + 2], x[o + 3], x[o + 4], x[o + 5]])
            })
            .collect(),
    };
    Ok(Optimized { state, curve, cost, identity_evaluations: id_evals })
}

/// What every view's step of one iteration shares.
struct StepContext<'a> {
    losses: crate::Losses,
    weights: &'a crate::LossWeights,
    face_tri: &'a [bool],
    triangles: &'a [[u32; 3]],
    shape: &'a [[f32; 3]],
    albedo: &'a [[f32; 3]],
    model: &'a MorphableModel,
    descriptor: Option<&'a FaceDescriptor>,
    /// Each view's share of the data terms (1 / views).
    fraction: f64,
    /// Recompute the identity gradient at this iteration (else reuse the cached one).
    identity_due: bool,
    /// The last iteration only records the losses (no step follows it): no backward.
    last: bool,
}

/// One view's contribution to an iteration.
struct ViewStep {
    /// `None` at the last iteration.
    grads: Option<hifihead_render::Gradients<f32>>,
    /// The landmark term's gradient on its vertices and on the view's pose (weighted).
    landmark_vertices: Vec<(u32, [f64; 3])>,
    landmark_pose: [f64; 6],
    /// The weighted loss terms of this view (`rgb`, `dep`, `id`, `lan`).
    rec: LossRecord,
    dep_abs: f64,
    dep_n: usize,
    identity_evaluated: bool,
    /// Time spent in each part by this view's task.
    cost: IterationCost,
}

/// Render `view`, form the image gradients of the RGB, depth and identity terms,
/// back-propagate them, and add the landmark term (always at `full_view`'s resolution).
fn view_step(
    ctx: &StepContext,
    view: &FitView,
    full_view: &FitView,
    pose: Pose,
    sh: [f32; 27],
    target: Option<&[f32]>,
    id_cache: &mut Option<(f64, Image<f32>)>,
) -> Result<ViewStep> {
    let (losses, w, frac) = (ctx.losses, ctx.weights, ctx.fraction);
    let tau_mm = w.depth_truncation_mm;
    let mut cost = IterationCost::default();
    let mut rec = LossRecord::default();
    let scene = Scene { positions: ctx.shape, triangles: ctx.triangles, albedo: Albedo::PerVertex(ctx.albedo) };
    let rview = View { camera: view.camera, camera_from_head: pose, sh };
    let t = Instant::now();
    let frame: Frame<f32> = render(&scene, &rview, &RenderOptions::default())?;
    cost.render_ms += t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let s = view.camera.width;
    let mut g_rgb = Image::new(s, s, 3, 0.0f32);
    let mut g_dep = Image::new(s, s, 1, 0.0f32);
    let (mut l_rgb, mut n_rgb, mut l_dep, mut n_dep) = (0.0f64, 0usize, 0.0f64, 0usize);
    let (mut dep_abs, mut dep_n) = (0.0f64, 0usize);
    for y in 0..s {
        for xx in 0..s {
            let tri = frame.triangle.get(xx, y, 0);
            if tri == NO_TRIANGLE || !ctx.face_tri[tri as usize] || view.data.get(xx, y, 0) == 0 {
                continue;
            }
            if losses.rgb {
                let d = [0, 1, 2].map(|c| frame.rgb.get(xx, y, c) - view.colour.get(xx, y, c));
                let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                l_rgb += norm as f64;
                n_rgb += 1;
                if norm > 1e-6 {
                    for c in 0..3 {
                        g_rgb.set(xx, y, c, d[c] / norm);
                    }
                }
            }
            let zo = view.depth.get(xx, y, 0);
            if zo.is_finite() && zo > 0.0 {
                let dz = (frame.depth.get(xx, y, 0) - zo) as f64 * 1e3;
                dep_abs += dz.abs();
                dep_n += 1;
                if losses.dep {
                    n_dep += 1;
                    if dz.abs() < tau_mm {
                        l_dep += dz * dz;
                        g_dep.set(xx, y, 0, (2.0 * dz * 1e3) as f32);
                    } else {
                        l_dep += tau_mm * tau_mm;
                    }
                }
            }
        }
    }
    if n_rgb > 0 {
        let sc = (w.rgb * frac / n_rgb as f64) as f32;
        g_rgb.data_mut().iter_mut().for_each(|g| *g *= sc);
        rec.rgb += w.rgb * frac * l_rgb / n_rgb as f64;
    }
    if n_dep > 0 {
        let sc = (w.dep * frac / n_dep as f64) as f32;
        g_dep.data_mut().iter_mut().for_each(|g| *g *= sc);
        rec.dep += w.dep * frac * l_dep / n_dep as f64;
    }
    cost.losses_ms += t.elapsed().as_secs_f64() * 1e3;
    let mut identity_evaluated = false;
    if let (Some(desc), Some(target)) = (ctx.descriptor, target) {
        let t = Instant::now();
        let stale = id_cache.as_ref().is_none_or(|(_, g)| g.width() != s);
        if ctx.identity_due || stale {
            let mut comp = view.colour.clone();
            for y in 0..s {
                for xx in 0..s {
                    if frame.triangle.get(xx, y, 0) != NO_TRIANGLE {
                        for c in 0..3 {
                            comp.set(xx, y, c, frame.rgb.get(xx, y, c));
                        }
                    }
                }
            }
            let (d, g) = desc.linear_image_distance_gradient(&comp, &view.landmarks_2d, target)?;
            *id_cache = Some((d as f64, g));
            identity_evaluated = true;
        }
        if let Some((d, g)) = id_cache.as_ref() {
            rec.id += w.id * frac * d * d;
            let sc = (w.id * frac * 2.0 * d) as f32;
            for y in 0..s {
                for xx in 0..s {
                    if frame.triangle.get(xx, y, 0) != NO_TRIANGLE {
                        for c in 0..3 {
                            let v = g_rgb.get(xx, y, c) + sc * g.get(xx, y, c);
                            g_rgb.set(xx, y, c, v);
                        }
                    }
                }
            }
        }
        cost.identity_ms += t.elapsed().as_secs_f64() * 1e3;
    }
    let t = Instant::now();
    let use_rgb = losses.rgb || (losses.id && ctx.descriptor.is_some());
    let grads = if ctx.last {
        None
    } else {
        Some(backward(
            &scene,
            &rview,
            &frame,
            &ImageGrads { rgb: use_rgb.then_some(&g_rgb), depth: losses.dep.then_some(&g_dep) },
        )?)
    };
    cost.backward_ms += t.elapsed().as_secs_f64() * 1e3;
    let mut landmark_vertices = Vec::new();
    let mut landmark_pose = [0.0f64; 6];
    if losses.lan {
        let t = Instant::now();
        let term =
            landmark_term(ctx.model, ctx.shape, &pose, &full_view.camera, &full_view.landmark_targets, w.lan_cauchy_px);
        let sc = w.lan * frac;
        rec.lan += sc * term.loss;
        landmark_vertices = term.vertex_grads.into_iter().map(|(v, g)| (v, g.map(|x| sc * x))).collect();
        for c in 0..6 {
            landmark_pose[c] = sc * term.pose_grad[c];
        }
        cost.landmarks_ms += t.elapsed().as_secs_f64() * 1e3;
    }
    Ok(ViewStep { grads, landmark_vertices, landmark_pose, rec, dep_abs, dep_n, identity_evaluated, cost })
}
