//! The delit unwrap of one view (paper §6.2 / Fig. 3): for every texel of the UV
//! layout, the surface point of the fitted mesh is projected into the view's colour
//! frame, kept where the view's z-buffer says it is the visible surface, sampled
//! bilinearly and divided by the fitted SH shading at the texel's normal.
//!
//! Each texel gets a weight, the product of
//! * the view angle: `((cos θ − c₀) / (1 − c₀))^p` with `cos θ` between the normal and
//!   the direction to the camera, zero at and beyond grazing (`c₀`);
//! * the shading guard: zero where the fitted irradiance of a channel is below
//!   `min_shading` (dividing by it would amplify noise), ramping to one at 3×;
//! * the image border: a feather of `border_px` pixels;
//! * the region weight the caller gives per texel (the model's face region, feathered:
//!   the landmark-derived mask of Fig. 3 — outside it the fitted surface is only the
//!   model's prior and would smear hair, ears and background into the map);
//! * the view's photo mask, where the caller gives one ([`ViewInput::mask`]): zero
//!   where any of the four pixels the texel samples is not skin (a fringe of hair
//!   over the forehead is on the fitted surface but is not the skin's albedo).

use rayon::prelude::*;

use hifihead_core::sh::lambert_basis;
use hifihead_core::{Camera, Image, Pose, TriMesh};
use hifihead_render::uv::UvMap;
use hifihead_render::{render, Albedo, Cull, RenderOptions, Scene, View, NO_TRIANGLE};

use crate::{Result, TextureError};

/// One photograph to unwrap: its linear colour, camera and the fitted pose and light.
#[derive(Clone, Copy, Debug)]
pub struct ViewInput<'a> {
    /// A name for reports (e.g. the pose group).
    pub name: &'a str,
    /// Linear RGB of the whole colour frame.
    pub colour: &'a Image<f32>,
    /// The colour camera of that frame.
    pub camera: Camera,
    /// Head frame → this camera (OpenCV axes).
    pub camera_from_head: Pose,
    /// 27 SH coefficients in the camera frame, channel-major (`hifihead_core::sh`).
    pub sh: [f64; 27],
    /// Pixels of `colour` that show the face's skin (or lie inside its landmark hull:
    /// brows, eyes, lips): non-zero; `None`: every pixel. Same size as `colour`.
    pub mask: Option<&'a Image<u8>>,
}

/// How many texels of an `n²` map one photo pixel of `view` spans on the face (the
/// side of a pixel's footprint in texels): the square root of the UV area over the
/// image area of the face triangles (all three vertices with `face` weight > 0.5)
/// that face the camera. `None` when none does. Detail finer than about this many
/// texels is not in the photograph, only its interpolation.
pub fn texels_per_pixel(mesh: &TriMesh, face: &[f32], view: &ViewInput<'_>, n: usize) -> Option<f64> {
    let pose = &view.camera_from_head;
    // Per winding sign on the image: (UV area, image area). The face seen from a
    // selected view mostly faces it, so the sign with the larger image area is the
    // front (whatever the mesh's winding convention); the other is dropped.
    let mut sums = [[0.0f64; 2]; 2];
    for (t, ut) in mesh.triangles.iter().zip(&mesh.uv_triangles) {
        if !t.iter().all(|&v| face.get(v as usize).is_some_and(|&w| w > 0.5)) {
            continue;
        }
        let mut q = [[0.0f64; 2]; 3];
        let mut ok = true;
        for k in 0..3 {
            let p = mesh.positions.get(t[k] as usize)?;
            match view.camera.project(pose.transform_point([p[0] as f64, p[1] as f64, p[2] as f64])) {
                Some(v) => q[k] = v,
                None => ok = false,
            }
        }
        let a = 0.5 * ((q[1][0] - q[0][0]) * (q[2][1] - q[0][1]) - (q[2][0] - q[0][0]) * (q[1][1] - q[0][1]));
        if !ok || a == 0.0 {
            continue;
        }
        let (Some(u0), Some(u1), Some(u2)) =
            (mesh.uvs.get(ut[0] as usize), mesh.uvs.get(ut[1] as usize), mesh.uvs.get(ut[2] as usize))
        else {
            continue;
        };
        let au = 0.5 * ((u1[0] - u0[0]) * (u2[1] - u0[1]) - (u2[0] - u0[0]) * (u1[1] - u0[1])) as f64;
        let side = &mut sums[usize::from(a > 0.0)];
        side[0] += au.abs() * (n * n) as f64;
        side[1] += a.abs();
    }
    let [uv_area, px_area] = if sums[1][1] > sums[0][1] { sums[1] } else { sums[0] };
    (px_area > 0.0 && uv_area > 0.0).then(|| (uv_area / px_area).sqrt())
}

/// Options of [`unwrap_view`].
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct UnwrapOptions {
    /// `c₀`: cosines at or below it get weight 0.
    pub min_cos: f64,
    /// `p`: the power of the view-angle weight.
    pub cos_power: f64,
    /// Shading (irradiance per unit albedo) below which a texel is not delit.
    pub min_shading: f64,
    /// A texel is visible when the z-buffer at its pixel is within this distance (m).
    pub depth_tolerance_m: f64,
    /// Feather width at the image border (pixels).
    pub border_px: f64,
}

impl Default for UnwrapOptions {
    fn default() -> Self {
        UnwrapOptions { min_cos: 0.2, cos_power: 2.0, min_shading: 0.05, depth_tolerance_m: 0.004, border_px: 12.0 }
    }
}

/// The partial texture of one view.
#[derive(Clone, Debug)]
pub struct ViewUnwrap {
    /// Delit colour (linear albedo estimate, 3 channels); 0 where the weight is 0.
    pub texture: Image<f32>,
    /// Weight per texel (1 channel, in [0, 1]).
    pub weight: Image<f32>,
}

/// Unwraps one view onto the UV map `uv` of `mesh` (positions in the head frame;
/// `uv` from `hifihead_render::uv::rasterize_uv` of the same mesh). `region` is the
/// per-texel region weight (1 channel, `uv`'s size).
pub fn unwrap_view(
    mesh: &TriMesh,
    uv: &UvMap,
    region: &Image<f32>,
    view: &ViewInput,
    opts: &UnwrapOptions,
) -> Result<ViewUnwrap> {
    let (w, h) = uv.triangle.dims();
    if region.dims() != (w, h) {
        return Err(TextureError::Input(format!(
            "region weights are {}×{}, the UV map {w}×{h}",
            region.width(),
            region.height()
        )));
    }
    let cam = view.camera;
    if view.colour.dims() != (cam.width, cam.height) || view.colour.channels() < 3 {
        return Err(TextureError::Input(format!(
            "view {}: colour is {}×{}×{}, its camera {}×{}",
            view.name,
            view.colour.width(),
            view.colour.height(),
            view.colour.channels(),
            cam.width,
            cam.height
        )));
    }
    if let Some(m) = view.mask.filter(|m| m.dims() != view.colour.dims()) {
        return Err(TextureError::Input(format!(
            "view {}: mask is {}×{}, its colour {}×{}",
            view.name,
            m.width(),
            m.height(),
            view.colour.width(),
            view.colour.height()
        )));
    }
    if view.sh.iter().any(|v| !v.is_finite()) {
        return Err(TextureError::Input(format!("view {}: non-finite light", view.name)));
    }
    // The z-buffer of the fitted mesh in this view.
    let scene = Scene { positions: &mesh.positions, triangles: &mesh.triangles, albedo: Albedo::Uniform([0.5f32; 3]) };
    let rv = View { camera: cam, camera_from_head: view.camera_from_head, sh: [0.0f32; 27] };
    let frame = render(&scene, &rv, &RenderOptions { cull: Cull::Back, ..Default::default() })?;
    let depth = &frame.depth;
    let r = view.camera_from_head.rotation_matrix();
    let t = view.camera_from_head.translation;
    let mut texture = Image::new(w, h, 3, 0.0f32);
    let mut weight = Image::new(w, h, 1, 0.0f32);
    let (cw, ch) = (cam.width as f64, cam.height as f64);
    texture.data_mut().par_chunks_mut(w * 3).zip(weight.data_mut().par_chunks_mut(w)).enumerate().for_each(
        |(y, (trow, wrow))| {
            for x in 0..w {
                if uv.triangle.get(x, y, 0) == NO_TRIANGLE {
                    continue;
                }
                let reg = region.get(x, y, 0) as f64;
                if reg <= 0.0 {
                    continue;
                }
                let ph = uv.position.pixel(x, y);
                let nh = uv.normal.pixel(x, y);
                let mut p = [0.0f64; 3];
                let mut n = [0.0f64; 3];
                for i in 0..3 {
                    p[i] = t[i];
                    for j in 0..3 {
                        p[i] += r[(i, j)] * ph[j] as f64;
                        n[i] += r[(i, j)] * nh[j] as f64;
                    }
                }
                let Some(q) = cam.project(p) else { continue };
                // Border feather (also rejects points off the image).
                let edge = q[0].min(q[1]).min(cw - 1.0 - q[0]).min(ch - 1.0 - q[1]);
                if edge < 0.0 {
                    continue;
                }
                let w_border = (edge / opts.border_px.max(1e-6)).min(1.0);
                // View angle.
                let len = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                let cos = -(n[0] * p[0] + n[1] * p[1] + n[2] * p[2]) / len.max(1e-12);
                if cos <= opts.min_cos {
                    continue;
                }
                let w_angle = ((cos - opts.min_cos) / (1.0 - opts.min_cos)).powf(opts.cos_power);
                // Visibility: one of the four pixels around q sees this surface.
                let (x0, y0) = (q[0].floor() as usize, q[1].floor() as usize);
                let mut visible = false;
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let (px, py) = ((x0 + dx).min(cam.width - 1), (y0 + dy).min(cam.height - 1));
                    let z = depth.get(px, py, 0) as f64;
                    if z.is_finite() && (z - p[2]).abs() < opts.depth_tolerance_m {
                        visible = true;
                        break;
                    }
                }
                if !visible {
                    continue;
                }
                if let Some(m) = view.mask {
                    let (x1, y1) = ((x0 + 1).min(m.width() - 1), (y0 + 1).min(m.height() - 1));
                    let (x0, y0) = (x0.min(m.width() - 1), y0.min(m.height() - 1));
                    if [(x0, y0), (x1, y0), (x0, y1), (x1, y1)].iter().any(|&(px, py)| m.get(px, py, 0) == 0) {
                        continue;
                    }
                }
                // Shading at the normal (camera frame).
                let b = lambert_basis(n);
                let mut s = [0.0f64; 3];
                for c in 0..3 {
                    s[c] = (0..9).map(|k| view.sh[c * 9 + k] * b[k]).sum();
                }
                let s_min = s[0].min(s[1]).min(s[2]);
                if s_min <= opts.min_shading {
                    continue;
                }
                let w_shade = ((s_min - opts.min_shading) / (2.0 * opts.min_shading)).min(1.0);
                let wt = (w_angle * w_shade * w_border * reg.min(1.0)) as f32;
                if wt <= 0.0 || !wt.is_finite() {
                    continue;
                }
                for c in 0..3 {
                    let v = view.colour.sample_bilinear(q[0] as f32, q[1] as f32, c) as f64 / s[c];
                    trow[x * 3 + c] = v.clamp(0.0, 4.0) as f32;
                }
                wrow[x] = wt;
            }
        },
    );
    Ok(ViewUnwrap { texture, weight })
}

/// Per-texel interpolation of a per-vertex scalar over `uv`'s triangles (barycentrics
/// clamped to the triangle in the gutters); 0 where no triangle covers the texel.
pub fn texel_weights(mesh: &TriMesh, uv: &UvMap, vertex: &[f32]) -> Image<f32> {
    let (w, h) = uv.triangle.dims();
    let mut out = Image::new(w, h, 1, 0.0f32);
    out.data_mut().par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, o) in row.iter_mut().enumerate() {
            let id = uv.triangle.get(x, y, 0);
            if id == NO_TRIANGLE {
                continue;
            }
            let Some(tri) = mesh.triangles.get(id as usize) else { continue };
            let b = uv.barycentrics.pixel(x, y);
            let mut bc = [b[0].max(0.0), b[1].max(0.0), b[2].max(0.0)];
            let s = bc[0] + bc[1] + bc[2];
            if s <= 0.0 {
                bc = [1.0 / 3.0; 3];
            } else {
                bc = bc.map(|v| v / s);
            }
            let mut v = 0.0f32;
            for k in 0..3 {
                v += bc[k] * vertex.get(tri[k] as usize).copied().unwrap_or(0.0);
            }
            *o = v;
        }
    });
    out
}

/// Smooths a per-vertex weight over the mesh's edges: `iterations` rounds of
/// replacing each value by the mean of itself and its neighbours (a soft border of
/// about that many rings).
pub fn smooth_vertex_weights(weights: &[f32], triangles: &[[u32; 3]], iterations: usize) -> Vec<f32> {
    let n = weights.len();
    let mut nbr: Vec<Vec<u32>> = vec![Vec::new(); n];
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
            if a < n && b < n {
                nbr[a].push(b as u32);
                nbr[b].push(a as u32);
            }
        }
    }
    for l in &mut nbr {
        l.sort_unstable();
        l.dedup();
    }
    let mut cur = weights.to_vec();
    for _ in 0..iterations {
        let next: Vec<f32> = (0..n)
            .into_par_iter()
            .map(|i| {
                let s: f32 = nbr[i].iter().map(|&j| cur[j as usize]).sum();
                (cur[i] + s) / (1 + nbr[i].len()) as f32
            })
            .collect();
        cur = next;
    }
    cur
}

/// Clears, in a view's photo mask, the pixels inside the two eye contours of its
/// 68 iBUG landmarks (points 36–41 and 42–47) grown by `grow_px`: there the photograph
/// shows the eyeball and the lashes, not the lids' skin that the fitted surface puts
/// there. Masks of another size than the landmarks' frame, or fewer than 48
/// landmarks, are left as they are.
pub fn clear_eye_openings(mask: &mut Image<u8>, landmarks: &[[f64; 2]], grow_px: f64) {
    if landmarks.len() < 48 {
        return;
    }
    let (w, h) = mask.dims();
    for eye in [&landmarks[36..42], &landmarks[42..48]] {
        let x0 = eye.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min) - grow_px;
        let x1 = eye.iter().map(|p| p[0]).fold(f64::NEG_INFINITY, f64::max) + grow_px;
        let y0 = eye.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min) - grow_px;
        let y1 = eye.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max) + grow_px;
        if !(x0.is_finite() && x1.is_finite() && y0.is_finite() && y1.is_finite()) {
            continue;
        }
        let (xa, xb) = (x0.floor().max(0.0) as usize, (x1.ceil().max(0.0) as usize).min(w.saturating_sub(1)));
        let (ya, yb) = (y0.floor().max(0.0) as usize, (y1.ceil().max(0.0) as usize).min(h.saturating_sub(1)));
        for y in ya..=yb {
            for x in xa..=xb {
                let p = [x as f64 + 0.5, y as f64 + 0.5];
                if inside_or_near(eye, p, grow_px) {
                    mask.set(x, y, 0, 0);
                }
            }
        }
    }
}

/// Whether `p` lies inside the closed polygon `poly` or within `grow` of its border.
fn inside_or_near(poly: &[[f64; 2]], p: [f64; 2], grow: f64) -> bool {
    let mut inside = false;
    let mut near = false;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < x {
                inside = !inside;
            }
        }
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l2 = (dx * dx + dy * dy).max(1e-12);
        let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0);
        let (ex, ey) = (a[0] + t * dx - p[0], a[1] + t * dy - p[1]);
        near |= ex * ex + ey * ey <= grow * grow;
    }
    inside || near
}
