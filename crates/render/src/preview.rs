//! The preview renderer: pictures for people, not gradients.
//!
//! Lambert diffuse under SH environment light plus directional lights, a GGX
//! microfacet specular lobe (Smith height-correlated visibility, Schlick Fresnel) for
//! the directional lights, tangent-space normal maps (glTF convention: value·2 − 1,
//! +X along +u, +Y towards the top of the texture, i.e. decreasing v), and
//! anti-aliasing by supersampling (s×s samples per pixel, box filter). Back faces
//! are drawn with flipped normals (open meshes show their inside lit).
//!
//! All lighting is in the camera frame (OpenCV axes: x right, y down, z forward).

use rayon::prelude::*;

use hifihead_core::{Camera, Image, Pose, TriMesh};

use crate::raster::{rasterize, Cull, NO_TRIANGLE};
use crate::{RenderError, MAX_SIDE};

/// Surface description of one mesh.
#[derive(Clone, Copy, Debug)]
pub struct PreviewMaterial<'a> {
    /// Linear base colour (multiplies the texture when there is one).
    pub base_colour: [f32; 3],
    /// Linear RGB(A) albedo texture sampled at the mesh's UVs.
    pub base_colour_texture: Option<&'a Image<f32>>,
    /// Tangent-space normal map (stored values in [0, 1], no sRGB curve).
    pub normal_texture: Option<&'a Image<f32>>,
    /// GGX roughness (perceptual; α = roughness²).
    pub roughness: f32,
    /// Specular reflectance at normal incidence (F0; skin ≈ 0.028, plastic 0.04).
    pub f0: f32,
}

impl Default for PreviewMaterial<'_> {
    fn default() -> Self {
        PreviewMaterial {
            base_colour: [0.8, 0.8, 0.8],
            base_colour_texture: None,
            normal_texture: None,
            roughness: 0.5,
            f0: 0.04,
        }
    }
}

/// A mesh (head frame) with its material.
#[derive(Clone, Copy, Debug)]
pub struct PreviewMesh<'a> {
    pub mesh: &'a TriMesh,
    pub material: PreviewMaterial<'a>,
}

/// A distant light: direction *towards* the light (camera frame) and the irradiance it
/// delivers to a surface facing it (linear RGB).
#[derive(Clone, Copy, Debug)]
pub struct DirectionalLight {
    pub direction: [f64; 3],
    pub irradiance: [f64; 3],
}

/// Lighting of a preview.
#[derive(Clone, Debug)]
pub struct PreviewLight {
    /// SH environment (27 coefficients, camera frame, see `hifihead_core::sh`): diffuse only.
    pub sh: [f64; 27],
    pub lights: Vec<DirectionalLight>,
}

impl PreviewLight {
    /// A soft three-point studio setup: a warm key from the upper left, a cool fill from
    /// the right, a rim from behind, and a dim sky/ground environment.
    pub fn studio() -> Self {
        let mut sh = hifihead_core::sh::ambient(0.18);
        // Sky brighter than ground: light from −y (up in the camera frame).
        let sky = hifihead_core::sh::directional([0.0, -1.0, -0.3], 0.9);
        for c in 0..3 {
            for k in 0..9 {
                sh[c * 9 + k] += sky[k];
            }
        }
        PreviewLight {
            sh,
            lights: vec![
                DirectionalLight { direction: [-0.6, -0.55, -0.6], irradiance: [2.3, 2.15, 2.0] },
                DirectionalLight { direction: [0.8, -0.1, -0.5], irradiance: [0.55, 0.6, 0.7] },
                DirectionalLight { direction: [0.2, -0.6, 0.8], irradiance: [0.8, 0.8, 0.8] },
            ],
        }
    }
}

/// Options of [`render_preview`].
#[derive(Clone, Debug)]
pub struct PreviewOptions {
    /// Samples per pixel side (1 = no anti-aliasing).
    pub supersample: usize,
    /// Linear background colour.
    pub background: [f32; 3],
    pub light: PreviewLight,
    /// Multiplier before the highlight roll-off.
    pub exposure: f32,
}

impl Default for PreviewOptions {
    fn default() -> Self {
        PreviewOptions { supersample: 3, background: [0.18, 0.19, 0.21], light: PreviewLight::studio(), exposure: 1.0 }
    }
}

/// A camera and `camera_from_head` pose that frame `positions` (head frame) in a
/// `size`×`size` image, seen from yaw/pitch degrees as defined by
/// `Pose::head_from_yaw_pitch_roll_deg` (0, 0 = frontal): the camera looks at the
/// centre of the bounding box from the distance at which its bounding sphere fits a
/// `fov_deg` field of view, then focal length and principal point are set so that the
/// projected points fill 90 % of the image, centred.
pub fn frame_camera(positions: &[[f32; 3]], size: usize, yaw_deg: f64, pitch_deg: f64, fov_deg: f64) -> (Camera, Pose) {
    let mut lo = [f64::MAX; 3];
    let mut hi = [f64::MIN; 3];
    for p in positions.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k] as f64);
            hi[k] = hi[k].max(p[k] as f64);
        }
    }
    if lo[0] > hi[0] {
        lo = [-1.0; 3];
        hi = [1.0; 3];
    }
    let c = [0, 1, 2].map(|k| (lo[k] + hi[k]) / 2.0);
    let r = (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f64>().sqrt() / 2.0;
    let r = if r > 0.0 && r.is_finite() { r } else { 1.0 };
    let half = (fov_deg.clamp(1.0, 150.0) / 2.0).to_radians();
    let dist = r / half.sin();
    let rot = Pose::head_from_yaw_pitch_roll_deg(yaw_deg, pitch_deg, 0.0, [0.0; 3]);
    let rc = rot.transform_vector(c);
    let pose = Pose::new(rot.rotation, [-rc[0], -rc[1], dist - rc[2]]);
    // Normalised image extent of the points.
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in positions.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
        let q = pose.transform_point(p.map(|v| v as f64));
        if q[2] > 1e-9 {
            let (x, y) = (q[0] / q[2], q[1] / q[2]);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    let extent = (x1 - x0).max(y1 - y0);
    let f =
        if extent > 0.0 && extent.is_finite() { 0.9 * size as f64 / extent } else { (size as f64 / 2.0) / half.tan() };
    let centre = (size as f64 - 1.0) / 2.0;
    let (mx, my) = if x0 <= x1 { ((x0 + x1) / 2.0, (y0 + y1) / 2.0) } else { (0.0, 0.0) };
    let cam = Camera::new(f, f, centre - f * mx, centre - f * my, size, size);
    (cam, pose)
}

/// Per-mesh data in the camera frame.
struct Prepared<'a> {
    pc: Vec<[f64; 3]>,
    normals: Vec<[f64; 3]>,
    mesh: &'a TriMesh,
    material: PreviewMaterial<'a>,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn normalise(a: [f64; 3]) -> [f64; 3] {
    let l = dot(a, a).sqrt();
    if l > 0.0 {
        [a[0] / l, a[1] / l, a[2] / l]
    } else {
        a
    }
}

fn sample(tex: &Image<f32>, uv: [f64; 2]) -> [f64; 3] {
    let x = (uv[0] * tex.width() as f64 - 0.5) as f32;
    let y = (uv[1] * tex.height() as f64 - 0.5) as f32;
    let c = tex.channels();
    let g = |k: usize| tex.sample_bilinear(x, y, k.min(c - 1)) as f64;
    [g(0), g(1), g(2)]
}

/// Renders meshes for a picture: linear RGB, `camera.width`×`camera.height`.
pub fn render_preview(
    meshes: &[PreviewMesh],
    camera: &Camera,
    camera_from_head: &Pose,
    opts: &PreviewOptions,
) -> Result<Image<f32>, RenderError> {
    let s = opts.supersample.clamp(1, 8);
    let (w, h) = (camera.width, camera.height);
    if w == 0 || h == 0 || w * s > MAX_SIDE || h * s > MAX_SIDE {
        return Err(RenderError::ImageSize {
            what: "supersampled preview",
            width: w * s,
            height: h * s,
            limit: MAX_SIDE,
        });
    }
    let mut prepared = Vec::new();
    let mut all_pc: Vec<[f64; 3]> = Vec::new();
    let mut all_tris: Vec<[u32; 3]> = Vec::new();
    let mut owner: Vec<(u32, u32)> = Vec::new();
    for (mi, pm) in meshes.iter().enumerate() {
        let m = pm.mesh;
        m.validate().map_err(|source| RenderError::InvalidMesh { mesh: mi, source })?;
        for t in [pm.material.base_colour_texture, pm.material.normal_texture].into_iter().flatten() {
            if t.width() == 0 || t.height() == 0 {
                return Err(RenderError::EmptyTexture { mesh: mi });
            }
        }
        let pc: Vec<[f64; 3]> =
            m.positions.iter().map(|p| camera_from_head.transform_point(p.map(|v| v as f64))).collect();
        let nh = if m.normals.len() == m.positions.len() {
            m.normals.clone()
        } else {
            hifihead_core::mesh::vertex_normals(&m.positions, &m.triangles)
        };
        let normals = nh.iter().map(|n| normalise(camera_from_head.transform_vector(n.map(|v| v as f64)))).collect();
        let base = all_pc.len() as u32;
        all_pc.extend_from_slice(&pc);
        for (ti, t) in m.triangles.iter().enumerate() {
            all_tris.push(t.map(|i| i + base));
            owner.push((mi as u32, ti as u32));
        }
        prepared.push(Prepared { pc, normals, mesh: m, material: pm.material });
    }
    let big = camera.resized(w * s, h * s);
    let ids = rasterize(&all_pc, &all_tris, &big, Cull::None, 1e-3);
    let light = &opts.light;
    let lights: Vec<([f64; 3], [f64; 3])> =
        light.lights.iter().map(|l| (normalise(l.direction), l.irradiance)).collect();
    let bw = w * s;
    let mut hi = Image::new(bw, h * s, 3, 0.0f32);
    hi.data_mut().par_chunks_mut(bw * 3).enumerate().for_each(|(y, row)| {
        for x in 0..bw {
            let id = ids.get(x, y, 0);
            let out = &mut row[x * 3..x * 3 + 3];
            if id == NO_TRIANGLE {
                out.copy_from_slice(&opts.background);
                continue;
            }
            let (mi, ti) = owner[id as usize];
            let pm = &prepared[mi as usize];
            let c = shade_pixel(pm, ti as usize, crate::render::pixel_ray(&big, x as f64, y as f64), light, &lights);
            for k in 0..3 {
                // Soft highlight roll-off above 0.8.
                let v = c[k] * opts.exposure as f64;
                out[k] = if v < 0.8 { v } else { 0.8 + 0.2 * (1.0 - (-(v - 0.8) / 0.2).exp()) } as f32;
            }
        }
    });
    if s == 1 {
        return Ok(hi);
    }
    let mut out = Image::new(w, h, 3, 0.0f32);
    let inv = 1.0 / (s * s) as f32;
    out.data_mut().par_chunks_mut(w * 3).enumerate().for_each(|(y, row)| {
        for x in 0..w {
            for k in 0..3 {
                let mut acc = 0.0;
                for dy in 0..s {
                    for dx in 0..s {
                        acc += hi.get(x * s + dx, y * s + dy, k);
                    }
                }
                row[x * 3 + k] = acc * inv;
            }
        }
    });
    Ok(out)
}

fn shade_pixel(
    pm: &Prepared,
    ti: usize,
    d: [f64; 3],
    light: &PreviewLight,
    lights: &[([f64; 3], [f64; 3])],
) -> [f64; 3] {
    let m = pm.mesh;
    let t = m.triangles[ti];
    let p = t.map(|i| pm.pc[i as usize]);
    let wv = [dot(d, cross(p[1], p[2])), dot(d, cross(p[2], p[0])), dot(d, cross(p[0], p[1]))];
    let ws = wv[0] + wv[1] + wv[2];
    let b = if ws != 0.0 { wv.map(|v| v / ws) } else { [1.0 / 3.0; 3] };
    let view = normalise([-d[0], -d[1], -d[2]]);
    let mut n = [0.0; 3];
    for k in 0..3 {
        let nv = pm.normals[t[k] as usize];
        for c in 0..3 {
            n[c] += b[k] * nv[c];
        }
    }
    let mut n = normalise(n);
    let face = cross(sub(p[1], p[0]), sub(p[2], p[0]));
    // Back face: the geometric normal points away from the viewer.
    let back = dot(face, view) < 0.0;
    if back {
        n = n.map(|v| -v);
    }
    let mat = &pm.material;
    let mut albedo = mat.base_colour.map(|v| v as f64);
    if m.has_uvs() {
        let ut = m.uv_triangles[ti];
        let q = ut.map(|i| m.uvs[i as usize].map(|v| v as f64));
        let uv = [b[0] * q[0][0] + b[1] * q[1][0] + b[2] * q[2][0], b[0] * q[0][1] + b[1] * q[1][1] + b[2] * q[2][1]];
        if let Some(tex) = mat.base_colour_texture {
            let a = sample(tex, uv);
            albedo = [albedo[0] * a[0], albedo[1] * a[1], albedo[2] * a[2]];
        }
        if let Some(nt) = mat.normal_texture {
            // Face tangent frame from the UV derivatives: ∂P/∂u and ∂P/∂v.
            let (e1, e2) = (sub(p[1], p[0]), sub(p[2], p[0]));
            let (du1, dv1) = (q[1][0] - q[0][0], q[1][1] - q[0][1]);
            let (du2, dv2) = (q[2][0] - q[0][0], q[2][1] - q[0][1]);
            let det = du1 * dv2 - du2 * dv1;
            if det.abs() > 1e-20 {
                let dpdu = [0, 1, 2].map(|c| (e1[c] * dv2 - e2[c] * dv1) / det);
                let dpdv = [0, 1, 2].map(|c| (e2[c] * du1 - e1[c] * du2) / det);
                let tan = normalise(sub(dpdu, n.map(|v| v * dot(n, dpdu))));
                // Bitangent towards the top of the texture (−v), handedness from the UVs.
                let mut bit = cross(n, tan);
                if dot(bit, dpdv) > 0.0 {
                    bit = bit.map(|v| -v);
                }
                let s = sample(nt, uv).map(|v| 2.0 * v - 1.0);
                let nn = normalise([0, 1, 2].map(|c| s[0] * tan[c] + s[1] * bit[c] + s[2] * n[c]));
                if nn.iter().all(|v| v.is_finite()) && dot(nn, nn) > 0.5 {
                    n = nn;
                }
            }
        }
    }
    // Diffuse: SH environment (Lambert, already includes 1/π) + directional lights.
    let basis = hifihead_core::sh::lambert_basis(n);
    let mut rgb = [0.0; 3];
    for c in 0..3 {
        let e: f64 = (0..9).map(|k| light.sh[c * 9 + k] * basis[k]).sum();
        rgb[c] = albedo[c] * e.max(0.0);
    }
    let nv = dot(n, view).max(1e-4);
    let alpha = (mat.roughness.clamp(0.03, 1.0) as f64).powi(2);
    let a2 = alpha * alpha;
    let f0 = mat.f0 as f64;
    for (l, e) in lights {
        let nl = dot(n, *l);
        if nl <= 0.0 {
            continue;
        }
        let hv = normalise([l[0] + view[0], l[1] + view[1], l[2] + view[2]]);
        let nh = dot(n, hv).max(0.0);
        let vh = dot(view, hv).max(0.0);
        let dd = nh * nh * (a2 - 1.0) + 1.0;
        let dist = a2 / (std::f64::consts::PI * dd * dd);
        // Height-correlated Smith visibility V = G / (4 n·l n·v).
        let gv = nl * (nv * nv * (1.0 - a2) + a2).sqrt();
        let gl = nv * (nl * nl * (1.0 - a2) + a2).sqrt();
        let vis = 0.5 / (gv + gl);
        let fres = f0 + (1.0 - f0) * (1.0 - vh).powi(5);
        let spec = dist * vis * fres;
        for c in 0..3 {
            rgb[c] += (albedo[c] * (1.0 - fres) / std::f64::consts::PI + spec) * e[c] * nl;
        }
    }
    rgb
}

/// Places `views` (equal sizes) side by side in rows of `cols`.
pub fn contact_sheet(views: &[Image<f32>], cols: usize, background: [f32; 3]) -> Image<f32> {
    let Some(first) = views.first() else {
        return Image::new(1, 1, 3, 0.0);
    };
    let (w, h) = first.dims();
    let cols = cols.clamp(1, views.len());
    let rows = views.len().div_ceil(cols);
    let mut out = Image::new(w * cols, h * rows, 3, 0.0f32);
    for px in out.data_mut().chunks_mut(3) {
        px.copy_from_slice(&background);
    }
    for (i, v) in views.iter().enumerate() {
        let (ox, oy) = ((i % cols) * w, (i / cols) * h);
        for y in 0..h.min(v.height()) {
            for x in 0..w.min(v.width()) {
                for c in 0..3 {
                    out.set(ox + x, oy + y, c, v.get(x, y, c.min(v.channels() - 1)));
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn framing_centres_the_mesh() {
        let mut m = crate::shapes::head_like(20, 24);
        m.scale_translate(1.0, [0.3, 1.5, -0.2]);
        let (cam, pose) = frame_camera(&m.positions, 64, 30.0, 10.0, 30.0);
        // Every vertex is in the frame, and the projection fills 90 % of it, centred.
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for p in &m.positions {
            let uv = cam.project(pose.transform_point(p.map(|v| v as f64))).unwrap();
            assert!(cam.contains(uv));
            for k in 0..2 {
                lo[k] = lo[k].min(uv[k]);
                hi[k] = hi[k].max(uv[k]);
            }
        }
        let ext = (hi[0] - lo[0]).max(hi[1] - lo[1]);
        assert!((ext - 57.6).abs() < 1e-6, "{ext}");
        assert!(((lo[0] + hi[0]) / 2.0 - 31.5).abs() < 1e-6 && ((lo[1] + hi[1]) / 2.0 - 31.5).abs() < 1e-6);
        let img = render_preview(
            &[PreviewMesh { mesh: &m, material: PreviewMaterial::default() }],
            &cam,
            &pose,
            &PreviewOptions { supersample: 2, ..Default::default() },
        )
        .unwrap();
        assert_eq!(img.dims(), (64, 64));
        let centre = img.pixel(32, 32);
        assert!(centre.iter().all(|&v| v > 0.05 && v <= 1.0), "{centre:?}");
        assert_eq!(img.pixel(0, 0), &PreviewOptions::default().background);
    }

    #[test]
    fn normal_map_follows_the_gltf_convention() {
        // A quad facing the camera; u runs to the image's right, v = 0 at the top.
        let mut m = TriMesh::new(
            vec![[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]],
            vec![[0, 1, 2], [0, 2, 3]],
        );
        m.uvs = m.positions.iter().map(|p| [(p[0] + 0.1) / 0.2, 1.0 - (p[1] + 0.1) / 0.2]).collect();
        m.uv_triangles = m.triangles.clone();
        m.compute_normals();
        let (cam, pose) = frame_camera(&m.positions, 32, 0.0, 0.0, 40.0);
        let shade = |map: [f32; 3], light: [f64; 3]| {
            let tex = Image::from_vec(1, 1, 3, map.to_vec()).unwrap();
            let mat =
                PreviewMaterial { normal_texture: Some(&tex), f0: 0.0, base_colour: [1.0; 3], ..Default::default() };
            let opts = PreviewOptions {
                supersample: 1,
                light: PreviewLight {
                    sh: [0.0; 27],
                    lights: vec![DirectionalLight { direction: light, irradiance: [1.0; 3] }],
                },
                ..Default::default()
            };
            render_preview(&[PreviewMesh { mesh: &m, material: mat }], &cam, &pose, &opts).unwrap().get(16, 16, 0)
        };
        let flat = [0.5, 0.5, 1.0];
        let up = [0.5, 0.8, 0.9];
        let right = [0.8, 0.5, 0.9];
        // Light from above the camera (camera −y) and facing the quad (−z).
        let above = [0.0, -1.0, -1.0];
        assert!(shade(up, above) > shade(flat, above) + 0.02, "+Y of the map must tilt towards the texture top");
        let from_right = [1.0, 0.0, -1.0];
        assert!(shade(right, from_right) > shade(flat, from_right) + 0.02, "+X of the map must tilt along +u");
        assert!(shade(right, above) < shade(up, above));
    }
}
