//! The differentiable renderer: forward ([`render`]) and backward ([`backward`]).
//!
//! ## Model
//!
//! For a view with `camera_from_head = (R, t)`, vertex i is at `P_i = R X_i + t` in
//! the camera frame. A covered pixel (x, y) sees triangle (P0, P1, P2) along the ray
//! `d = ((x − cx)/fx, (y − cy)/fy, 1)`. Its perspective-correct barycentrics are
//!
//! `w_i = d · (P_j × P_k)` for cyclic (i, j, k), `b_i = w_i / Σ w`,
//!
//! (the ray–plane intersection, exact for planar triangles), its z-depth is
//! `z = Σ b_i P_i.z`, its normal `n = normalise(Σ b_i n_i)` with `n_i` the
//! area-weighted vertex normals of the current geometry, its albedo `α = Σ b_i a_i`
//! (per-vertex) or `α = bilinear(texture, Σ b_i uv_i)`, and its colour
//!
//! `rgb_c = α_c · Σ_k L_{c,k} · lambert_basis(n)_k`
//!
//! with the 27 SH coefficients `L` in the **camera frame** (OpenCV axes: x right,
//! y down, z forward; so light from above the camera is the −y direction), stored
//! channel-major (`L[c·9 + k]`, like `hifihead_core::sh::ambient`). Shading is not
//! clamped (the fitting wants smooth gradients).
//!
//! ## Gradients
//!
//! Hard visibility as in tf_mesh_renderer: the triangle id of each pixel is a
//! constant of the backward pass; gradients flow through the barycentrics (hence
//! through P) and the normals, never through visibility changes. [`backward`]
//! returns `dL/dX` (head frame), `dL/d albedo` (per-vertex, texture or uniform),
//! `dL/dL_sh` and `dL/d[ω, t]`.

use rayon::prelude::*;

use hifihead_core::{Camera, Image, Pose};

use crate::raster::{rasterize, Cull, NO_TRIANGLE};
use crate::real::*;
use crate::{RenderError, MAX_SIDE};
use hifihead_core::sh::{lambert_basis, lambert_basis_vjp};

/// Surface colour (linear RGB, before shading).
#[derive(Clone, Copy, Debug)]
pub enum Albedo<'a, T> {
    /// One colour everywhere.
    Uniform([T; 3]),
    /// One colour per vertex (same indexing as the positions).
    PerVertex(&'a [[T; 3]]),
    /// A 3-channel texture sampled bilinearly (clamped at the border) at the
    /// interpolated wedge UVs. Texel (i, j) has its centre at
    /// `((i + ½)/W, (j + ½)/H)`; v = 0 is the top row (glTF).
    Texture { uvs: &'a [[f32; 2]], uv_triangles: &'a [[u32; 3]], texture: &'a Image<T> },
}

/// What is rendered: geometry in the head frame and its albedo.
#[derive(Clone, Copy, Debug)]
pub struct Scene<'a, T> {
    /// Vertex positions in the head frame (metres).
    pub positions: &'a [[T; 3]],
    /// Counter-clockwise (seen from outside) vertex-index triples.
    pub triangles: &'a [[u32; 3]],
    pub albedo: Albedo<'a, T>,
}

/// One view: intrinsics, extrinsics and lighting.
#[derive(Clone, Copy, Debug)]
pub struct View<T> {
    pub camera: Camera,
    pub camera_from_head: Pose,
    /// 27 SH lighting coefficients in the camera frame, channel-major (see module doc).
    pub sh: [T; 27],
}

/// Which optional per-pixel images [`render`] fills (triangle ids, depth and colour
/// are always filled).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Outputs {
    /// Perspective-correct barycentrics (3 channels).
    pub barycentrics: bool,
    /// Interpolated unit normal in the camera frame (3 channels).
    pub normal: bool,
    /// Albedo before shading (3 channels).
    pub albedo: bool,
    /// Interpolated UV (2 channels; only with [`Albedo::Texture`]).
    pub uv: bool,
}

impl Outputs {
    pub const ALL: Outputs = Outputs { barycentrics: true, normal: true, albedo: true, uv: true };
}

/// Options of [`render`] and [`backward`] (use the same for both).
#[derive(Clone, Copy, Debug)]
pub struct RenderOptions {
    pub cull: Cull,
    /// Triangles with a vertex closer than this (camera z, metres) are dropped.
    pub near_m: f64,
    /// Colour of uncovered pixels.
    pub background: [f64; 3],
    pub outputs: Outputs,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions { cull: Cull::Back, near_m: 0.01, background: [0.0; 3], outputs: Outputs::default() }
    }
}

/// The result of [`render`] for one view.
#[derive(Clone, Debug)]
pub struct Frame<T> {
    /// Triangle id per pixel, [`NO_TRIANGLE`] (`u32::MAX`) for background.
    pub triangle: Image<u32>,
    /// Camera z-depth in metres, NaN for background (a `DepthMap` when `T = f32`).
    pub depth: Image<T>,
    /// Shaded linear RGB; `background` where uncovered.
    pub rgb: Image<T>,
    pub barycentrics: Option<Image<T>>,
    pub normal: Option<Image<T>>,
    pub albedo: Option<Image<T>>,
    pub uv: Option<Image<T>>,
    /// Vertex positions in the camera frame.
    pub camera_positions: Vec<[T; 3]>,
    /// Unit area-weighted vertex normals in the camera frame.
    pub vertex_normals: Vec<[T; 3]>,
    /// 1 / |Σ face normals| per vertex (0 where degenerate), for the backward pass.
    normal_inv_len: Vec<T>,
}

impl<T: Real> Frame<T> {
    pub fn width(&self) -> usize {
        self.triangle.width()
    }
    pub fn height(&self) -> usize {
        self.triangle.height()
    }
    /// 255 where a triangle covers the pixel, 0 elsewhere.
    pub fn mask(&self) -> Image<u8> {
        self.triangle.map(|t| if t == NO_TRIANGLE { 0 } else { 255 })
    }
    /// Number of covered pixels.
    pub fn covered(&self) -> usize {
        self.triangle.data().iter().filter(|&&t| t != NO_TRIANGLE).count()
    }
}

/// Gradients of a scalar loss, for one view.
#[derive(Clone, Debug)]
pub struct Gradients<T> {
    /// dL/dX per vertex, head frame.
    pub positions: Vec<[T; 3]>,
    /// dL/d albedo per vertex (with [`Albedo::PerVertex`], else empty).
    pub albedo_vertex: Vec<[T; 3]>,
    /// dL/d texel (with [`Albedo::Texture`], same layout as the texture).
    pub albedo_texture: Option<Image<T>>,
    /// dL/d albedo (with [`Albedo::Uniform`]).
    pub albedo_uniform: [T; 3],
    /// dL/dL_sh (channel-major like the coefficients).
    pub sh: [T; 27],
    /// dL/d[ωx, ωy, ωz, tx, ty, tz] of `camera_from_head`.
    pub pose: [T; 6],
}

/// The upstream gradients: dL/d rgb (3 channels) and dL/d depth (1 channel), either
/// may be absent. Background pixels are ignored.
#[derive(Clone, Copy, Debug, Default)]
pub struct ImageGrads<'a, T> {
    pub rgb: Option<&'a Image<T>>,
    pub depth: Option<&'a Image<T>>,
}

fn check<T: Real>(scene: &Scene<T>, view: &View<T>) -> Result<(), RenderError> {
    let n = scene.positions.len();
    if let Some(t) = scene.triangles.iter().flatten().find(|&&i| i as usize >= n) {
        return Err(RenderError::TriangleIndex { index: *t, vertices: n });
    }
    let c = &view.camera;
    if c.width == 0 || c.height == 0 || c.width > MAX_SIDE || c.height > MAX_SIDE {
        return Err(RenderError::ImageSize { what: "camera image", width: c.width, height: c.height, limit: MAX_SIDE });
    }
    if !(c.fx.is_finite() && c.fy.is_finite() && c.fx != 0.0 && c.fy != 0.0) {
        return Err(RenderError::Focal { fx: c.fx, fy: c.fy });
    }
    match scene.albedo {
        Albedo::Uniform(_) => {}
        Albedo::PerVertex(a) => {
            if a.len() != n {
                return Err(RenderError::Count { what: "albedo values", got: a.len(), expected: n, per: "vertices" });
            }
        }
        Albedo::Texture { uvs, uv_triangles, texture } => {
            if uv_triangles.len() != scene.triangles.len() {
                return Err(RenderError::Count {
                    what: "UV triangles",
                    got: uv_triangles.len(),
                    expected: scene.triangles.len(),
                    per: "triangles",
                });
            }
            if let Some(t) = uv_triangles.iter().flatten().find(|&&i| i as usize >= uvs.len()) {
                return Err(RenderError::UvIndex { index: *t, uvs: uvs.len() });
            }
            if texture.channels() != 3 || texture.width() == 0 || texture.height() == 0 {
                return Err(RenderError::ImageShape {
                    what: "albedo texture",
                    got: (texture.width(), texture.height(), texture.channels()),
                    expected: (0, 0, 3),
                });
            }
        }
    }
    Ok(())
}

/// Camera-frame positions, unit vertex normals and their inverse pre-normalisation lengths.
fn vertex_setup<T: Real>(scene: &Scene<T>, pose: &Pose) -> (Vec<[T; 3]>, Vec<[T; 3]>, Vec<T>) {
    let r = rotation::<T>(pose);
    let t = cast3::<T>(pose.translation);
    let pc: Vec<[T; 3]> = scene.positions.iter().map(|&x| add(mat_vec(&r, x), t)).collect();
    let mut acc = vec![[T::zero(); 3]; pc.len()];
    for tri in scene.triangles {
        let [a, b, c] = tri.map(|i| pc[i as usize]);
        let n = cross(sub(b, a), sub(c, a));
        for &i in tri {
            add_to(&mut acc[i as usize], n);
        }
    }
    let mut inv = vec![T::zero(); pc.len()];
    for (m, il) in acc.iter_mut().zip(inv.iter_mut()) {
        let l = dot(*m, *m).sqrt();
        if l > T::zero() && l.is_finite() {
            *il = T::one() / l;
            *m = scale(*m, *il);
        } else {
            *m = [T::zero(), T::zero(), T::zero()];
        }
    }
    (pc, acc, inv)
}

/// Everything a pixel needs, shared by the forward and backward passes.
struct Ctx<'a, T> {
    pc: &'a [[T; 3]],
    vn: &'a [[T; 3]],
    triangles: &'a [[u32; 3]],
    albedo: Albedo<'a, T>,
    sh: &'a [T; 27],
    ifx: T,
    ify: T,
    cx: T,
    cy: T,
}

/// Forward quantities of one pixel.
struct Px<T> {
    d: [T; 3],
    w_sum: T,
    b: [T; 3],
    z: T,
    m_len: T,
    n: [T; 3],
    basis: [T; 9],
    shading: [T; 3],
    albedo: [T; 3],
    uv: [T; 2],
    rgb: [T; 3],
}

impl<T: Real> Px<T> {
    /// Depth finite and in front of the camera, barycentrics near [0, 1] (snapping moves
    /// coverage by at most 1/512 pixel, so anything far outside is a degenerate sliver).
    fn is_sane(&self) -> bool {
        let lo = T::c(-0.5);
        let hi = T::c(1.5);
        self.z > T::zero() && self.z.is_finite() && self.b.iter().all(|&v| v >= lo && v <= hi)
    }
}

/// Bilinear texture sample with the texel-centre convention, clamped at the border:
/// value, d value / d(u, v) per channel, and the 4 texels with their weights.
struct TexSample<T> {
    value: [T; 3],
    d_du: [T; 3],
    d_dv: [T; 3],
    idx: [usize; 4],
    wt: [T; 4],
}

#[inline(always)]
fn sample_texture<T: Real>(tex: &Image<T>, uv: [T; 2], grad: bool) -> TexSample<T> {
    let (w, h) = (tex.width(), tex.height());
    let fw = T::c(w as f64);
    let fh = T::c(h as f64);
    let half = T::c(0.5);
    let mut x = uv[0] * fw - half;
    let mut y = uv[1] * fh - half;
    let mut sx = fw;
    let mut sy = fh;
    let max_x = T::c((w - 1) as f64);
    let max_y = T::c((h - 1) as f64);
    if x.is_nan() || x <= T::zero() {
        x = T::zero();
        sx = T::zero();
    } else if x >= max_x {
        x = max_x;
        sx = T::zero();
    }
    if y.is_nan() || y <= T::zero() {
        y = T::zero();
        sy = T::zero();
    } else if y >= max_y {
        y = max_y;
        sy = T::zero();
    }
    // x, y ≥ 0 here: truncation is floor.
    let x0 = (x.f64() as usize).min(w - 1);
    let y0 = (y.f64() as usize).min(h - 1);
    let x1 = (x0 + 1).min(w - 1);
    let y1 = (y0 + 1).min(h - 1);
    let ax = x - T::c(x0 as f64);
    let ay = y - T::c(y0 as f64);
    let idx = [tex.index(x0, y0), tex.index(x1, y0), tex.index(x0, y1), tex.index(x1, y1)];
    let one = T::one();
    let wt = [(one - ax) * (one - ay), ax * (one - ay), (one - ax) * ay, ax * ay];
    let d = tex.data();
    let mut value = [T::zero(); 3];
    let mut d_du = [T::zero(); 3];
    let mut d_dv = [T::zero(); 3];
    for c in 0..3 {
        let v = [d[idx[0] + c], d[idx[1] + c], d[idx[2] + c], d[idx[3] + c]];
        value[c] = wt[0] * v[0] + wt[1] * v[1] + wt[2] * v[2] + wt[3] * v[3];
        if grad {
            d_du[c] = ((one - ay) * (v[1] - v[0]) + ay * (v[3] - v[2])) * sx;
            d_dv[c] = ((one - ax) * (v[2] - v[0]) + ax * (v[3] - v[1])) * sy;
        }
    }
    TexSample { value, d_du, d_dv, idx, wt }
}

impl<'a, T: Real> Ctx<'a, T> {
    fn new(scene: &Scene<'a, T>, view: &'a View<T>, pc: &'a [[T; 3]], vn: &'a [[T; 3]]) -> Self {
        let c = &view.camera;
        Ctx {
            pc,
            vn,
            triangles: scene.triangles,
            albedo: scene.albedo,
            sh: &view.sh,
            ifx: T::c(1.0 / c.fx),
            ify: T::c(1.0 / c.fy),
            cx: T::c(c.cx),
            cy: T::c(c.cy),
        }
    }

    #[inline(always)]
    fn eval(&self, x: usize, y: usize, t: u32, grad: bool) -> (Px<T>, Option<TexSample<T>>) {
        let tri = self.triangles[t as usize];
        let p = tri.map(|i| self.pc[i as usize]);
        let d = [(T::c(x as f64) - self.cx) * self.ifx, (T::c(y as f64) - self.cy) * self.ify, T::one()];
        let w = [dot(d, cross(p[1], p[2])), dot(d, cross(p[2], p[0])), dot(d, cross(p[0], p[1]))];
        let w_sum = w[0] + w[1] + w[2];
        let iw = T::one() / w_sum;
        let b = [w[0] * iw, w[1] * iw, w[2] * iw];
        let z = b[0] * p[0][2] + b[1] * p[1][2] + b[2] * p[2][2];
        let n3 = tri.map(|i| self.vn[i as usize]);
        let mut m = scale(n3[0], b[0]);
        axpy(&mut m, b[1], n3[1]);
        axpy(&mut m, b[2], n3[2]);
        let m_len = dot(m, m).sqrt();
        let n = if m_len > T::zero() { scale(m, T::one() / m_len) } else { m };
        let basis = lambert_basis(n);
        let mut shading = [T::zero(); 3];
        for c in 0..3 {
            let l = &self.sh[c * 9..c * 9 + 9];
            shading[c] = (0..9).map(|k| l[k] * basis[k]).sum();
        }
        let mut uv = [T::zero(); 2];
        let mut tex = None;
        let albedo = match self.albedo {
            Albedo::Uniform(a) => a,
            Albedo::PerVertex(a) => {
                let av = tri.map(|i| a[i as usize]);
                let mut s = scale(av[0], b[0]);
                axpy(&mut s, b[1], av[1]);
                axpy(&mut s, b[2], av[2]);
                s
            }
            Albedo::Texture { uvs, uv_triangles, texture } => {
                let ut = uv_triangles[t as usize];
                for k in 0..3 {
                    let q = uvs[ut[k] as usize];
                    uv[0] += b[k] * T::c(q[0] as f64);
                    uv[1] += b[k] * T::c(q[1] as f64);
                }
                let s = sample_texture(texture, uv, grad);
                let v = s.value;
                tex = Some(s);
                v
            }
        };
        let rgb = [albedo[0] * shading[0], albedo[1] * shading[1], albedo[2] * shading[2]];
        (Px { d, w_sum, b, z, m_len, n, basis, shading, albedo, uv, rgb }, tex)
    }
}

/// Per-chunk gradient accumulators of the backward pass.
struct Acc<T> {
    gp: Vec<[T; 3]>,
    gn: Vec<[T; 3]>,
    ga: Vec<[T; 3]>,
    gsh: [T; 27],
    guni: [T; 3],
    /// (texel indices, weights, dL/d albedo) splats for the texture gradient.
    splats: Vec<([usize; 4], [T; 4], [T; 3])>,
}

/// Renders one view.
pub fn render<T: Real>(scene: &Scene<T>, view: &View<T>, opts: &RenderOptions) -> Result<Frame<T>, RenderError> {
    check(scene, view)?;
    let (pc, vn, inv) = vertex_setup(scene, &view.camera_from_head);
    let cam = &view.camera;
    let (w, h) = (cam.width, cam.height);
    let mut triangle = rasterize(&pc, scene.triangles, cam, opts.cull, opts.near_m);
    let bg = cast3::<T>(opts.background);
    let mut rgb = Image::new(w, h, 3, T::zero());
    for px in rgb.data_mut().chunks_mut(3) {
        px.copy_from_slice(&bg);
    }
    let mut depth = Image::new(w, h, 1, T::nan());
    let o = opts.outputs;
    let textured = matches!(scene.albedo, Albedo::Texture { .. });
    let mut bary = o.barycentrics.then(|| Image::new(w, h, 3, T::zero()));
    let mut normal = o.normal.then(|| Image::new(w, h, 3, T::zero()));
    let mut albedo = o.albedo.then(|| Image::new(w, h, 3, T::zero()));
    let mut uv = (o.uv && textured).then(|| Image::new(w, h, 2, T::zero()));
    {
        let ctx = Ctx::new(scene, view, &pc, &vn);
        fn rows<T: Real>(img: &mut Option<Image<T>>, n: usize) -> Vec<Option<&mut [T]>> {
            match img {
                Some(i) => {
                    let wc = i.width() * i.channels();
                    i.data_mut().chunks_mut(wc).map(Some).collect()
                }
                None => (0..n).map(|_| None).collect(),
            }
        }
        let mut work: Vec<_> = rgb
            .data_mut()
            .chunks_mut(w * 3)
            .zip(depth.data_mut().chunks_mut(w))
            .zip(rows(&mut bary, h))
            .zip(rows(&mut normal, h))
            .zip(rows(&mut albedo, h))
            .zip(rows(&mut uv, h))
            .zip(triangle.data_mut().chunks_mut(w))
            .enumerate()
            .collect();
        work.par_iter_mut().with_min_len(4).for_each(|(y, ((((((rgb, dep), ba), no), al), uvr), ids))| {
            for (x, id) in ids.iter_mut().enumerate() {
                let t = *id;
                if t == NO_TRIANGLE {
                    continue;
                }
                let (px, _) = ctx.eval(x, *y, t, false);
                if !px.is_sane() {
                    // An edge-on sliver whose snapped footprint covers the sample while the
                    // exact ray misses its plane: background, so no NaN reaches a loss.
                    *id = NO_TRIANGLE;
                    continue;
                }
                rgb[x * 3..x * 3 + 3].copy_from_slice(&px.rgb);
                dep[x] = px.z;
                if let Some(r) = ba {
                    r[x * 3..x * 3 + 3].copy_from_slice(&px.b);
                }
                if let Some(r) = no {
                    r[x * 3..x * 3 + 3].copy_from_slice(&px.n);
                }
                if let Some(r) = al {
                    r[x * 3..x * 3 + 3].copy_from_slice(&px.albedo);
                }
                if let Some(r) = uvr {
                    r[x * 2..x * 2 + 2].copy_from_slice(&px.uv);
                }
            }
        });
    }
    Ok(Frame {
        triangle,
        depth,
        rgb,
        barycentrics: bary,
        normal,
        albedo,
        uv,
        camera_positions: pc,
        vertex_normals: vn,
        normal_inv_len: inv,
    })
}

/// Re-evaluates the shading of `frame`'s pixels for (possibly changed) scene and view
/// parameters while keeping its visibility (triangle ids) fixed: the function whose
/// exact derivative [`backward`] computes. Used by the gradient tests and handy for
/// line searches.
pub fn reshade<T: Real>(
    scene: &Scene<T>,
    view: &View<T>,
    opts: &RenderOptions,
    triangle: &Image<u32>,
) -> Result<Frame<T>, RenderError> {
    check(scene, view)?;
    let (pc, vn, inv) = vertex_setup(scene, &view.camera_from_head);
    let (w, h) = (view.camera.width, view.camera.height);
    if triangle.dims() != (w, h) {
        return Err(RenderError::ImageShape {
            what: "triangle-id image",
            got: (triangle.width(), triangle.height(), triangle.channels()),
            expected: (w, h, 1),
        });
    }
    let bg = cast3::<T>(opts.background);
    let mut rgb = Image::new(w, h, 3, T::zero());
    let mut depth = Image::new(w, h, 1, T::nan());
    let ctx = Ctx::new(scene, view, &pc, &vn);
    for y in 0..h {
        for x in 0..w {
            let t = triangle.get(x, y, 0);
            if t == NO_TRIANGLE || t as usize >= scene.triangles.len() {
                rgb.pixel_mut(x, y).copy_from_slice(&bg);
                continue;
            }
            let (px, _) = ctx.eval(x, y, t, false);
            rgb.pixel_mut(x, y).copy_from_slice(&px.rgb);
            depth.set(x, y, 0, px.z);
        }
    }
    Ok(Frame {
        triangle: triangle.clone(),
        depth,
        rgb,
        barycentrics: None,
        normal: None,
        albedo: None,
        uv: None,
        camera_positions: pc,
        vertex_normals: vn,
        normal_inv_len: inv,
    })
}

/// Gradients of a loss L for one view, given dL/d(rgb) and dL/d(depth) of `frame`
/// (the result of [`render`] with the same scene, view and options).
pub fn backward<T: Real>(
    scene: &Scene<T>,
    view: &View<T>,
    frame: &Frame<T>,
    grads: &ImageGrads<T>,
) -> Result<Gradients<T>, RenderError> {
    check(scene, view)?;
    let (w, h) = (view.camera.width, view.camera.height);
    let nv = scene.positions.len();
    if frame.triangle.dims() != (w, h) || frame.camera_positions.len() != nv {
        return Err(RenderError::FrameMismatch);
    }
    if let Some(g) = grads.rgb {
        if g.dims() != (w, h) || g.channels() != 3 {
            return Err(RenderError::ImageShape {
                what: "dL/d rgb",
                got: (g.width(), g.height(), g.channels()),
                expected: (w, h, 3),
            });
        }
    }
    if let Some(g) = grads.depth {
        if g.dims() != (w, h) || g.channels() != 1 {
            return Err(RenderError::ImageShape {
                what: "dL/d depth",
                got: (g.width(), g.height(), g.channels()),
                expected: (w, h, 1),
            });
        }
    }
    let ctx = Ctx::new(scene, view, &frame.camera_positions, &frame.vertex_normals);
    let per_vertex = matches!(scene.albedo, Albedo::PerVertex(_));
    let textured = matches!(scene.albedo, Albedo::Texture { .. });
    let zero3 = [T::zero(); 3];
    let chunks = rayon::current_num_threads().clamp(1, h);
    let rows_per = h.div_ceil(chunks);
    let accs: Vec<Acc<T>> = (0..chunks)
        .into_par_iter()
        .map(|c| {
            let mut acc = Acc {
                gp: vec![zero3; nv],
                gn: vec![zero3; nv],
                ga: if per_vertex { vec![zero3; nv] } else { Vec::new() },
                gsh: [T::zero(); 27],
                guni: zero3,
                splats: if textured { Vec::with_capacity(rows_per * w) } else { Vec::new() },
            };
            for y in c * rows_per..((c + 1) * rows_per).min(h) {
                for x in 0..w {
                    let t = frame.triangle.get(x, y, 0);
                    if t == NO_TRIANGLE {
                        continue;
                    }
                    let g_rgb = match grads.rgb {
                        Some(g) => {
                            let p = g.pixel(x, y);
                            [p[0], p[1], p[2]]
                        }
                        None => zero3,
                    };
                    let g_z = grads.depth.map_or(T::zero(), |g| g.get(x, y, 0));
                    if g_rgb == zero3 && g_z == T::zero() {
                        continue;
                    }
                    pixel_backward(&ctx, x, y, t, g_rgb, g_z, &mut acc);
                }
            }
            acc
        })
        .collect();
    // Reduce the chunk accumulators.
    let mut it = accs.into_iter();
    let Some(mut acc) = it.next() else {
        return Err(RenderError::ImageSize { what: "camera image", width: w, height: h, limit: MAX_SIDE });
    };
    for a in it {
        for (d, s) in acc.gp.iter_mut().zip(&a.gp) {
            add_to(d, *s);
        }
        for (d, s) in acc.gn.iter_mut().zip(&a.gn) {
            add_to(d, *s);
        }
        for (d, s) in acc.ga.iter_mut().zip(&a.ga) {
            add_to(d, *s);
        }
        for k in 0..27 {
            acc.gsh[k] += a.gsh[k];
        }
        add_to(&mut acc.guni, a.guni);
        acc.splats.extend(a.splats);
    }
    let albedo_texture = match (&scene.albedo, textured) {
        (Albedo::Texture { texture, .. }, true) => {
            let mut g = Image::new(texture.width(), texture.height(), 3, T::zero());
            let d = g.data_mut();
            for (idx, wt, ga) in &acc.splats {
                for k in 0..4 {
                    for c in 0..3 {
                        d[idx[k] + c] += wt[k] * ga[c];
                    }
                }
            }
            Some(g)
        }
        _ => None,
    };
    // Vertex normals: n_v = M_v / |M_v|, M_v = Σ_t (P1 − P0) × (P2 − P0).
    let pc = &frame.camera_positions;
    let vn = &frame.vertex_normals;
    let mut gm = vec![zero3; nv];
    for v in 0..nv {
        let g = acc.gn[v];
        let n = vn[v];
        let s = dot(n, g);
        gm[v] = scale(sub(g, scale(n, s)), frame.normal_inv_len[v]);
    }
    let gp = &mut acc.gp;
    for tri in scene.triangles {
        let [i0, i1, i2] = tri.map(|i| i as usize);
        let g_n = add(add(gm[i0], gm[i1]), gm[i2]);
        if g_n == zero3 {
            continue;
        }
        let e1 = sub(pc[i1], pc[i0]);
        let e2 = sub(pc[i2], pc[i0]);
        // d(e1 × e2)·g = de1·(e2 × g) + de2·(g × e1).
        let g1 = cross(e2, g_n);
        let g2 = cross(g_n, e1);
        add_to(&mut gp[i1], g1);
        add_to(&mut gp[i2], g2);
        gp[i0] = sub(gp[i0], add(g1, g2));
    }
    // Camera frame → head frame and pose: P = R X + t.
    let pose = &view.camera_from_head;
    let r = rotation::<T>(pose);
    let mut g_t = [0.0f64; 3];
    let mut g_r = [[0.0f64; 3]; 3];
    let mut positions = vec![zero3; nv];
    for v in 0..nv {
        let g = gp[v];
        positions[v] = mat_t_vec(&r, g);
        let x = scene.positions[v];
        for a in 0..3 {
            g_t[a] += g[a].f64();
            for b in 0..3 {
                g_r[a][b] += (g[a] * x[b]).f64();
            }
        }
    }
    let g_omega = hifihead_core::pose::rotation_vjp(pose.rotation, &g_r);
    let pose_grad = [g_omega[0], g_omega[1], g_omega[2], g_t[0], g_t[1], g_t[2]].map(T::c);
    Ok(Gradients {
        positions,
        albedo_vertex: acc.ga,
        albedo_texture,
        albedo_uniform: acc.guni,
        sh: acc.gsh,
        pose: pose_grad,
    })
}

#[inline(always)]
fn pixel_backward<T: Real>(ctx: &Ctx<T>, x: usize, y: usize, t: u32, g_rgb: [T; 3], g_z: T, acc: &mut Acc<T>) {
    let (px, tex) = ctx.eval(x, y, t, true);
    let tri = ctx.triangles[t as usize];
    let p = tri.map(|i| ctx.pc[i as usize]);
    let b = px.b;
    // rgb_c = α_c s_c.
    let g_alb = [g_rgb[0] * px.shading[0], g_rgb[1] * px.shading[1], g_rgb[2] * px.shading[2]];
    let g_s = [g_rgb[0] * px.albedo[0], g_rgb[1] * px.albedo[1], g_rgb[2] * px.albedo[2]];
    // s_c = Σ_k L_ck Y_k(n).
    let mut w_n = [T::zero(); 9];
    for c in 0..3 {
        for k in 0..9 {
            acc.gsh[c * 9 + k] += g_s[c] * px.basis[k];
            w_n[k] += g_s[c] * ctx.sh[c * 9 + k];
        }
    }
    let mut g_b = [T::zero(); 3];
    if px.m_len > T::zero() {
        let g_n = lambert_basis_vjp(px.n, &w_n);
        // n = m / |m|.
        let s = dot(px.n, g_n);
        let g_m = scale(sub(g_n, scale(px.n, s)), T::one() / px.m_len);
        for k in 0..3 {
            let vi = tri[k] as usize;
            axpy(&mut acc.gn[vi], b[k], g_m);
            g_b[k] += dot(g_m, ctx.vn[vi]);
        }
    }
    match ctx.albedo {
        Albedo::Uniform(_) => add_to(&mut acc.guni, g_alb),
        Albedo::PerVertex(a) => {
            for k in 0..3 {
                let vi = tri[k] as usize;
                axpy(&mut acc.ga[vi], b[k], g_alb);
                g_b[k] += dot(g_alb, a[vi]);
            }
        }
        Albedo::Texture { uvs, uv_triangles, .. } => {
            if let Some(s) = tex {
                let g_u = dot(g_alb, s.d_du);
                let g_v = dot(g_alb, s.d_dv);
                let ut = uv_triangles[t as usize];
                for k in 0..3 {
                    let q = uvs[ut[k] as usize];
                    g_b[k] += g_u * T::c(q[0] as f64) + g_v * T::c(q[1] as f64);
                }
                acc.splats.push((s.idx, s.wt, g_alb));
            }
        }
    }
    // z = Σ b_i P_i.z
    let mut g_p = [[T::zero(); 3]; 3];
    for k in 0..3 {
        g_b[k] += g_z * p[k][2];
        g_p[k][2] += g_z * b[k];
    }
    // b_i = w_i / W.
    let gb_dot_b = g_b[0] * b[0] + g_b[1] * b[1] + g_b[2] * b[2];
    let iw = T::one() / px.w_sum;
    let g_w = [(g_b[0] - gb_dot_b) * iw, (g_b[1] - gb_dot_b) * iw, (g_b[2] - gb_dot_b) * iw];
    // w_i = d · (P_j × P_k): ∂/∂P_j = P_k × d, ∂/∂P_k = d × P_j.
    let d = px.d;
    for i in 0..3 {
        let j = (i + 1) % 3;
        let k = (i + 2) % 3;
        axpy(&mut g_p[j], g_w[i], cross(p[k], d));
        axpy(&mut g_p[k], g_w[i], cross(d, p[j]));
    }
    for k in 0..3 {
        add_to(&mut acc.gp[tri[k] as usize], g_p[k]);
    }
}

/// The pinhole ray direction (z = 1) of pixel (x, y).
#[inline]
pub fn pixel_ray(camera: &Camera, x: f64, y: f64) -> [f64; 3] {
    [(x - camera.cx) / camera.fx, (y - camera.cy) / camera.fy, 1.0]
}
