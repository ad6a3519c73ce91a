//! The preview renderer: pictures for people, not gradients.
//!
//! Lambert diffuse under SH environment light plus directional lights, a GGX
//! microfacet specular lobe (Smith height-correlated visibility, Schlick Fresnel) for
//! the directional lights, tangent-space normal maps (glTF convention: value·2 − 1,
//! +X along +u, +Y towards the top of the texture, i.e. decreasing v), and
//! anti-aliasing by supersampling (s×s samples per pixel, box filter). Back faces
//! are drawn with flipped normals (open meshes show their inside lit).
//!
//! Also, for synthetic photographs (`hifihead-synth`):
//! * **alpha** ([`PreviewAlpha`]): `Mask` discards fragments whose texture alpha
//!   (channel 3 of an RGBA texture) is below a cutoff, in the rasteriser itself
//!   ([`crate::rasterize_with`]), so cards behind a discarded fragment show through;
//!   `Blend` draws the nearest blended surface over the opaque image (one layer,
//!   `behind·(1 − a) + a·diffuse + specular`, a glossy cornea);
//! * **region-varying roughness** (a roughness map) and per-vertex colour;
//! * **ambient occlusion** per vertex ([`vertex_occlusion`]: visibility over 2-D
//!   shadow maps from directions on the sphere, cosine-weighted), which darkens the
//!   environment light;
//! * **soft shadows** of the directional lights ([`PreviewOptions::shadows`]: a
//!   near-orthographic shadow map per light, 1024², 3×3 percentage-closer filtering
//!   over ±2 map pixels);
//! * **buffers** ([`preview_buffers`]): depth, normal and mesh index per pixel of any
//!   camera, with the same alpha test (what a depth sensor sees).
//!
//! All lighting is in the camera frame (OpenCV axes: x right, y down, z forward).

use rayon::prelude::*;

use hifihead_core::{Camera, Image, Pose, TriMesh};

use crate::raster::{rasterize_with, Cull, FragmentTest, NO_TRIANGLE};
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
    /// Roughness map at the mesh's UVs (channel 1, G as in glTF's metallic-roughness
    /// layout, when it has ≥ 2 channels, else channel 0); multiplies `roughness`.
    pub roughness_texture: Option<&'a Image<f32>>,
    /// Linear colour per vertex, multiplying the base colour (and texture).
    pub vertex_colours: Option<&'a [[f32; 3]]>,
    /// Ambient occlusion per vertex in [0, 1] (see [`vertex_occlusion`]): multiplies
    /// the environment (SH) light.
    pub vertex_occlusion: Option<&'a [f32]>,
    /// How the texture's alpha is used.
    pub alpha: PreviewAlpha,
    /// Whether the mesh casts shadows (and occludes in [`vertex_occlusion`]).
    pub casts_shadow: bool,
}

/// Transparency of a material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PreviewAlpha {
    Opaque,
    /// Alpha test: fragments whose texture alpha (channel 3) is below the cutoff are
    /// discarded (hair cards).
    Mask(f32),
    /// One blended layer with this opacity (times the texture alpha) over the opaque
    /// image; its specular is added in full (a cornea).
    Blend(f32),
}

impl Default for PreviewMaterial<'_> {
    fn default() -> Self {
        PreviewMaterial {
            base_colour: [0.8, 0.8, 0.8],
            base_colour_texture: None,
            normal_texture: None,
            roughness: 0.5,
            f0: 0.04,
            roughness_texture: None,
            vertex_colours: None,
            vertex_occlusion: None,
            alpha: PreviewAlpha::Opaque,
            casts_shadow: true,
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
    /// Soft shadows of the directional lights (shadow maps; off by default).
    pub shadows: bool,
    /// Apply the soft highlight roll-off above 0.8 (on by default; off gives linear
    /// radiance, for a caller that applies its own camera response).
    pub tone_map: bool,
}

impl Default for PreviewOptions {
    fn default() -> Self {
        PreviewOptions {
            supersample: 3,
            background: [0.18, 0.19, 0.21],
            light: PreviewLight::studio(),
            exposure: 1.0,
            shadows: false,
            tone_map: true,
        }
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

/// All meshes in one camera frame: per-mesh data, the joined vertex and triangle
/// lists, and the owner (mesh, triangle) of every joined triangle.
struct Joined<'a> {
    prepared: Vec<Prepared<'a>>,
    pc: Vec<[f64; 3]>,
    tris: Vec<[u32; 3]>,
    owner: Vec<(u32, u32)>,
}

impl<'a> Joined<'a> {
    /// `select` picks the meshes that take part (the others get no triangles).
    fn new(
        meshes: &[PreviewMesh<'a>],
        camera_from_head: &Pose,
        select: impl Fn(&PreviewMaterial) -> bool,
    ) -> Result<Self, RenderError> {
        let rot = camera_from_head.rotation_matrix();
        let t = camera_from_head.translation;
        let tp = |p: [f64; 3]| {
            let q = rot * nalgebra::Vector3::from(p);
            [q[0] + t[0], q[1] + t[1], q[2] + t[2]]
        };
        let tv = |p: [f64; 3]| {
            let q = rot * nalgebra::Vector3::from(p);
            [q[0], q[1], q[2]]
        };
        let mut j = Joined { prepared: Vec::new(), pc: Vec::new(), tris: Vec::new(), owner: Vec::new() };
        for (mi, pm) in meshes.iter().enumerate() {
            let m = pm.mesh;
            m.validate().map_err(|source| RenderError::InvalidMesh { mesh: mi, source })?;
            let mat = &pm.material;
            for t in [mat.base_colour_texture, mat.normal_texture, mat.roughness_texture].into_iter().flatten() {
                if t.width() == 0 || t.height() == 0 || t.channels() == 0 {
                    return Err(RenderError::EmptyTexture { mesh: mi });
                }
            }
            let n = m.positions.len();
            if mat.vertex_colours.is_some_and(|c| c.len() != n) || mat.vertex_occlusion.is_some_and(|c| c.len() != n) {
                return Err(RenderError::InvalidMesh {
                    mesh: mi,
                    source: hifihead_core::CoreError::Param(format!(
                        "per-vertex colour/occlusion must have one value per vertex ({n})"
                    )),
                });
            }
            let pc: Vec<[f64; 3]> = m.positions.iter().map(|p| tp(p.map(|v| v as f64))).collect();
            let nh = if m.normals.len() == n {
                m.normals.clone()
            } else {
                hifihead_core::mesh::vertex_normals(&m.positions, &m.triangles)
            };
            let normals = nh.iter().map(|n| normalise(tv(n.map(|v| v as f64)))).collect();
            if select(mat) {
                let base = j.pc.len() as u32;
                j.pc.extend_from_slice(&pc);
                for (ti, t) in m.triangles.iter().enumerate() {
                    j.tris.push(t.map(|i| i + base));
                    j.owner.push((mi as u32, ti as u32));
                }
            }
            j.prepared.push(Prepared { pc, normals, mesh: m, material: *mat });
        }
        Ok(j)
    }

    /// Texture alpha of a fragment of joined triangle `id` at barycentrics `b`.
    fn alpha(&self, id: u32, b: [f32; 3]) -> f64 {
        let (mi, ti) = self.owner[id as usize];
        let pm = &self.prepared[mi as usize];
        texture_alpha(pm, ti as usize, b.map(|v| v as f64))
    }

    /// The joined triangles' ids seen by `camera`, alpha-tested.
    fn rasterize(&self, camera: &Camera) -> Image<u32> {
        self.rasterize_at(&self.pc, camera)
    }

    /// [`Joined::rasterize`] with the vertices at `pc` (another frame, e.g. a light's),
    /// the alpha test of the masked meshes applied (none when there are none).
    fn rasterize_at(&self, pc: &[[f64; 3]], camera: &Camera) -> Image<u32> {
        let masked = self.prepared.iter().any(|p| matches!(p.material.alpha, PreviewAlpha::Mask(_)));
        let keep = |id: u32, b: [f32; 3]| {
            let (mi, _) = self.owner[id as usize];
            match self.prepared[mi as usize].material.alpha {
                PreviewAlpha::Mask(cut) => self.alpha(id, b) >= cut as f64,
                _ => true,
            }
        };
        rasterize_with(pc, &self.tris, camera, Cull::None, 1e-3, masked.then_some(&keep as FragmentTest))
    }
}

/// Texture alpha (channel 3 of an RGBA base-colour texture; 1 otherwise) of mesh
/// triangle `ti` at barycentrics `b`.
fn texture_alpha(pm: &Prepared, ti: usize, b: [f64; 3]) -> f64 {
    let m = pm.mesh;
    match pm.material.base_colour_texture {
        Some(tex) if tex.channels() >= 4 && m.has_uvs() => {
            let q = m.uv_triangles[ti].map(|i| m.uvs[i as usize].map(|v| v as f64));
            let uv =
                [b[0] * q[0][0] + b[1] * q[1][0] + b[2] * q[2][0], b[0] * q[0][1] + b[1] * q[1][1] + b[2] * q[2][1]];
            let x = (uv[0] * tex.width() as f64 - 0.5) as f32;
            let y = (uv[1] * tex.height() as f64 - 0.5) as f32;
            tex.sample_bilinear(x, y, 3) as f64
        }
        _ => 1.0,
    }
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

/// Camera-frame depth along `d` (a pixel ray with d.z = 1) to the plane of the
/// joined triangle `id`; NaN when parallel.
fn plane_depth(pc: &[[f64; 3]], tri: [u32; 3], d: [f64; 3]) -> f64 {
    let p = tri.map(|i| pc[i as usize]);
    let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
    let den = dot(n, d);
    if den.abs() < 1e-18 {
        return f64::NAN;
    }
    dot(n, p[0]) / den * d[2]
}

/// A near-orthographic depth map of the shadow casters seen from a light.
struct ShadowMap {
    camera: Camera,
    /// light-camera from the shading (camera or head) frame: rotation rows and translation.
    rot: [[f64; 3]; 3],
    trans: [f64; 3],
    depth: Image<f32>,
    /// Size of a shadow-map pixel at the scene (metres).
    texel_m: f64,
}

impl ShadowMap {
    /// Casters: the joined triangles of `j` (in its frame). `towards_light`: unit
    /// direction to the light in that frame.
    fn new(j: &Joined, towards_light: [f64; 3], size: usize) -> Option<ShadowMap> {
        if j.tris.is_empty() {
            return None;
        }
        let (mut lo, mut hi) = ([f64::MAX; 3], [f64::MIN; 3]);
        for t in &j.tris {
            for &i in t {
                let p = j.pc[i as usize];
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
        }
        let c = [0, 1, 2].map(|a| 0.5 * (lo[a] + hi[a]));
        let r = (0..3).map(|a| (hi[a] - lo[a]).powi(2)).sum::<f64>().sqrt() / 2.0;
        if !(r > 0.0 && r.is_finite()) {
            return None;
        }
        // Light camera: +z looks along −towards_light.
        let z = normalise(towards_light.map(|v| -v));
        let helper = if z[1].abs() < 0.9 { [0.0, 1.0, 0.0] } else { [1.0, 0.0, 0.0] };
        let x = normalise(cross(helper, z));
        let y = cross(z, x);
        let rm = nalgebra::Matrix3::new(x[0], x[1], x[2], y[0], y[1], y[2], z[0], z[1], z[2]);
        let dist = 40.0 * r;
        let rc = rm * nalgebra::Vector3::from(c);
        let pose = Pose::from_rt(&rm, [-rc[0], -rc[1], dist - rc[2]]);
        let f = 0.98 * (size as f64 / 2.0) * (dist - r) / r;
        let half = (size as f64 - 1.0) / 2.0;
        let camera = Camera::new(f, f, half, half, size, size);
        let r = pose.rotation_matrix();
        let lc: Vec<[f64; 3]> =
            j.pc.iter()
                .map(|p| {
                    let q = r * nalgebra::Vector3::from(*p);
                    [q[0] + pose.translation[0], q[1] + pose.translation[1], q[2] + pose.translation[2]]
                })
                .collect();
        let ids = j.rasterize_at(&lc, &camera);
        let mut depth = Image::new(size, size, 1, f32::NAN);
        depth.data_mut().par_chunks_mut(size).enumerate().for_each(|(yy, row)| {
            for (xx, out) in row.iter_mut().enumerate() {
                let id = ids.get(xx, yy, 0);
                if id != NO_TRIANGLE {
                    let d = crate::render::pixel_ray(&camera, xx as f64, yy as f64);
                    *out = plane_depth(&lc, j.tris[id as usize], d) as f32;
                }
            }
        });
        let r = pose.rotation_matrix();
        let rot = [0, 1, 2].map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]]);
        Some(ShadowMap { camera, rot, trans: pose.translation, depth, texel_m: dist / f })
    }

    /// Lit fraction in [0, 1] of point `p` (shading frame) with normal `n`: 3×3
    /// percentage-closer filtering over ±`spread` shadow-map pixels (0: one tap).
    fn lit(&self, p: [f64; 3], n: [f64; 3], spread: i64) -> f64 {
        // Normal offset against acne on grazing surfaces.
        let q = [0, 1, 2].map(|a| p[a] + n[a] * 1.5 * self.texel_m);
        let q = [0, 1, 2].map(|i| dot(self.rot[i], q) + self.trans[i]);
        if q[2] <= 1e-9 {
            return 1.0;
        }
        let uv = [self.camera.fx * q[0] / q[2] + self.camera.cx, self.camera.fy * q[1] / q[2] + self.camera.cy];
        let bias = 2.0 * self.texel_m + 5e-4;
        let (mut lit, mut all) = (0.0, 0.0);
        let taps: &[i64] = if spread > 0 { &[-1, 0, 1] } else { &[0] };
        for &dy in taps {
            for &dx in taps {
                let (x, y) = ((uv[0].round() as i64 + dx * spread), (uv[1].round() as i64 + dy * spread));
                all += 1.0;
                if x < 0 || y < 0 || x >= self.camera.width as i64 || y >= self.camera.height as i64 {
                    lit += 1.0;
                    continue;
                }
                let z = self.depth.get(x as usize, y as usize, 0) as f64;
                if !(z.is_finite() && z < q[2] - bias) {
                    lit += 1.0;
                }
            }
        }
        lit / all
    }
}

/// Ambient occlusion per vertex of every mesh (head frame): the cosine-weighted
/// fraction of `directions` directions (a Fibonacci sphere) from which the vertex,
/// lifted 1 mm along its normal, is not hidden by a shadow caster (`casts_shadow`,
/// alpha-tested). Seen from a `size`² shadow map per direction. 1 where no
/// direction faces the vertex.
pub fn vertex_occlusion(meshes: &[PreviewMesh], directions: usize, size: usize) -> Result<Vec<Vec<f32>>, RenderError> {
    let j = Joined::new(meshes, &Pose::IDENTITY, |m| m.casts_shadow && !matches!(m.alpha, PreviewAlpha::Blend(_)))?;
    let k = directions.max(1);
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let dirs: Vec<[f64; 3]> = (0..k)
        .map(|i| {
            let y = 1.0 - 2.0 * (i as f64 + 0.5) / k as f64;
            let r = (1.0 - y * y).max(0.0).sqrt();
            let a = golden * i as f64;
            [r * a.cos(), y, r * a.sin()]
        })
        .collect();
    let maps: Vec<Option<ShadowMap>> = dirs.iter().map(|d| ShadowMap::new(&j, *d, size.max(16))).collect();
    Ok(j.prepared
        .iter()
        .map(|pm| {
            pm.pc
                .par_iter()
                .zip(&pm.normals)
                .map(|(p, n)| {
                    let (mut vis, mut all) = (0.0, 0.0);
                    for (d, m) in dirs.iter().zip(&maps) {
                        let c = dot(*n, *d);
                        if c <= 0.0 {
                            continue;
                        }
                        all += c;
                        let lifted = [0, 1, 2].map(|a| p[a] + n[a] * 1e-3);
                        vis += c * m.as_ref().map_or(1.0, |m| m.lit(lifted, *n, 0));
                    }
                    if all > 0.0 {
                        (vis / all) as f32
                    } else {
                        1.0
                    }
                })
                .collect()
        })
        .collect())
}

/// What a depth camera sees, per pixel of `camera`.
#[derive(Clone, Debug)]
pub struct PreviewBuffers {
    /// Camera-frame z (metres) of the nearest opaque or alpha-tested surface; NaN where none.
    pub depth: Image<f32>,
    /// Its interpolated vertex normal (camera frame, towards the camera); 0 where none.
    pub normal: Image<f32>,
    /// Index of the mesh seen ([`NO_TRIANGLE`] where none).
    pub mesh: Image<u32>,
}

/// Depth, normal and mesh index of the non-blended meshes at the pixel centres of
/// `camera` (alpha-tested like [`render_preview`]).
pub fn preview_buffers(
    meshes: &[PreviewMesh],
    camera: &Camera,
    camera_from_head: &Pose,
) -> Result<PreviewBuffers, RenderError> {
    let (w, h) = (camera.width, camera.height);
    if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
        return Err(RenderError::ImageSize { what: "preview buffers", width: w, height: h, limit: MAX_SIDE });
    }
    let j = Joined::new(meshes, camera_from_head, |m| !matches!(m.alpha, PreviewAlpha::Blend(_)))?;
    let ids = j.rasterize(camera);
    let mut depth = Image::new(w, h, 1, f32::NAN);
    let mut normal = Image::new(w, h, 3, 0.0f32);
    let mut mesh = Image::new(w, h, 1, NO_TRIANGLE);
    for y in 0..h {
        for x in 0..w {
            let id = ids.get(x, y, 0);
            if id == NO_TRIANGLE {
                continue;
            }
            let (mi, ti) = j.owner[id as usize];
            let pm = &j.prepared[mi as usize];
            let d = crate::render::pixel_ray(camera, x as f64, y as f64);
            let (b, n) = surface_at(pm, ti as usize, d);
            let p = pm.mesh.triangles[ti as usize].map(|i| pm.pc[i as usize]);
            let z: f64 = (0..3).map(|k| b[k] * p[k][2]).sum();
            depth.set(x, y, 0, z as f32);
            for c in 0..3 {
                normal.set(x, y, c, n[c] as f32);
            }
            mesh.set(x, y, 0, mi);
        }
    }
    Ok(PreviewBuffers { depth, normal, mesh })
}

/// Barycentrics of ray `d` on mesh triangle `ti` and the interpolated normal, turned
/// towards the viewer on back faces.
fn surface_at(pm: &Prepared, ti: usize, d: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let t = pm.mesh.triangles[ti];
    let p = t.map(|i| pm.pc[i as usize]);
    let wv = [dot(d, cross(p[1], p[2])), dot(d, cross(p[2], p[0])), dot(d, cross(p[0], p[1]))];
    let ws = wv[0] + wv[1] + wv[2];
    let b = if ws != 0.0 { wv.map(|v| v / ws) } else { [1.0 / 3.0; 3] };
    let mut n = [0.0; 3];
    for k in 0..3 {
        let nv = pm.normals[t[k] as usize];
        for c in 0..3 {
            n[c] += b[k] * nv[c];
        }
    }
    let mut n = normalise(n);
    let face = cross(sub(p[1], p[0]), sub(p[2], p[0]));
    if dot(face, d) > 0.0 {
        n = n.map(|v| -v);
    }
    (b, n)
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
    let opaque = Joined::new(meshes, camera_from_head, |m| !matches!(m.alpha, PreviewAlpha::Blend(_)))?;
    let blended = Joined::new(meshes, camera_from_head, |m| matches!(m.alpha, PreviewAlpha::Blend(_)))?;
    let big = camera.resized(w * s, h * s);
    let ids = opaque.rasterize(&big);
    let blend_ids = (!blended.tris.is_empty()).then(|| blended.rasterize(&big));
    let light = &opts.light;
    let lights: Vec<([f64; 3], [f64; 3])> =
        light.lights.iter().map(|l| (normalise(l.direction), l.irradiance)).collect();
    let shadows: Vec<Option<ShadowMap>> = if opts.shadows {
        let casters =
            Joined::new(meshes, camera_from_head, |m| m.casts_shadow && !matches!(m.alpha, PreviewAlpha::Blend(_)))?;
        lights.iter().map(|(l, _)| ShadowMap::new(&casters, *l, 1024)).collect()
    } else {
        Vec::new()
    };
    let bw = w * s;
    let mut hi = Image::new(bw, h * s, 3, 0.0f32);
    hi.data_mut().par_chunks_mut(bw * 3).enumerate().for_each(|(y, row)| {
        for x in 0..bw {
            let id = ids.get(x, y, 0);
            let out = &mut row[x * 3..x * 3 + 3];
            let d = crate::render::pixel_ray(&big, x as f64, y as f64);
            let (mut c, z) = if id == NO_TRIANGLE {
                (opts.background.map(|v| v as f64), f64::INFINITY)
            } else {
                let (mi, ti) = opaque.owner[id as usize];
                let pm = &opaque.prepared[mi as usize];
                let z = plane_depth(&opaque.pc, opaque.tris[id as usize], d);
                let sh = shade_pixel(pm, ti as usize, d, light, &lights, &shadows);
                ([sh.diffuse[0] + sh.specular[0], sh.diffuse[1] + sh.specular[1], sh.diffuse[2] + sh.specular[2]], z)
            };
            if let Some(bids) = &blend_ids {
                let bid = bids.get(x, y, 0);
                if bid != NO_TRIANGLE && plane_depth(&blended.pc, blended.tris[bid as usize], d) < z {
                    let (mi, ti) = blended.owner[bid as usize];
                    let pm = &blended.prepared[mi as usize];
                    let sh = shade_pixel(pm, ti as usize, d, light, &lights, &shadows);
                    let op = match pm.material.alpha {
                        PreviewAlpha::Blend(o) => o.clamp(0.0, 1.0) as f64,
                        _ => 1.0,
                    } * sh.alpha;
                    for k in 0..3 {
                        c[k] = c[k] * (1.0 - op) + op * sh.diffuse[k] + sh.specular[k];
                    }
                }
            }
            for k in 0..3 {
                let v = c[k] * opts.exposure as f64;
                // Soft highlight roll-off above 0.8.
                out[k] =
                    if !opts.tone_map || v < 0.8 { v } else { 0.8 + 0.2 * (1.0 - (-(v - 0.8) / 0.2).exp()) } as f32;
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

/// A shaded sample: diffuse and specular radiance, and the texture alpha.
struct Shaded {
    diffuse: [f64; 3],
    specular: [f64; 3],
    alpha: f64,
}

fn shade_pixel(
    pm: &Prepared,
    ti: usize,
    d: [f64; 3],
    light: &PreviewLight,
    lights: &[([f64; 3], [f64; 3])],
    shadows: &[Option<ShadowMap>],
) -> Shaded {
    let m = pm.mesh;
    let t = m.triangles[ti];
    let p = t.map(|i| pm.pc[i as usize]);
    let view = normalise([-d[0], -d[1], -d[2]]);
    let (b, mut n) = surface_at(pm, ti, d);
    let pos = [0, 1, 2].map(|c| b[0] * p[0][c] + b[1] * p[1][c] + b[2] * p[2][c]);
    let geo_n = {
        let f = normalise(cross(sub(p[1], p[0]), sub(p[2], p[0])));
        if dot(f, view) < 0.0 {
            f.map(|v| -v)
        } else {
            f
        }
    };
    let mat = &pm.material;
    let mut albedo = mat.base_colour.map(|v| v as f64);
    if let Some(vc) = mat.vertex_colours {
        let c = [0, 1, 2].map(|k| (0..3).map(|j| b[j] * vc[t[j] as usize][k] as f64).sum::<f64>());
        albedo = [albedo[0] * c[0], albedo[1] * c[1], albedo[2] * c[2]];
    }
    let ao = mat.vertex_occlusion.map_or(1.0, |o| (0..3).map(|j| b[j] * o[t[j] as usize] as f64).sum::<f64>());
    let mut roughness = mat.roughness as f64;
    let mut alpha_tex = 1.0;
    if m.has_uvs() {
        let ut = m.uv_triangles[ti];
        let q = ut.map(|i| m.uvs[i as usize].map(|v| v as f64));
        let uv = [b[0] * q[0][0] + b[1] * q[1][0] + b[2] * q[2][0], b[0] * q[0][1] + b[1] * q[1][1] + b[2] * q[2][1]];
        if let Some(tex) = mat.base_colour_texture {
            let a = sample(tex, uv);
            albedo = [albedo[0] * a[0], albedo[1] * a[1], albedo[2] * a[2]];
            alpha_tex = texture_alpha(pm, ti, b);
        }
        if let Some(rt) = mat.roughness_texture {
            let ch = if rt.channels() >= 2 { 1 } else { 0 };
            let x = (uv[0] * rt.width() as f64 - 0.5) as f32;
            let y = (uv[1] * rt.height() as f64 - 0.5) as f32;
            roughness *= rt.sample_bilinear(x, y, ch) as f64;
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
    let mut diffuse = [0.0; 3];
    let mut specular = [0.0; 3];
    for c in 0..3 {
        let e: f64 = (0..9).map(|k| light.sh[c * 9 + k] * basis[k]).sum();
        diffuse[c] = albedo[c] * e.max(0.0) * ao;
    }
    let nv = dot(n, view).max(1e-4);
    let alpha = roughness.clamp(0.03, 1.0).powi(2);
    let a2 = alpha * alpha;
    let f0 = mat.f0 as f64;
    for (li, (l, e)) in lights.iter().enumerate() {
        let nl = dot(n, *l);
        if nl <= 0.0 {
            continue;
        }
        let lit = shadows.get(li).and_then(|s| s.as_ref()).map_or(1.0, |s| s.lit(pos, geo_n, 2));
        if lit <= 0.0 {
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
            diffuse[c] += albedo[c] * (1.0 - fres) / std::f64::consts::PI * e[c] * nl * lit;
            specular[c] += spec * e[c] * nl * lit;
        }
    }
    Shaded { diffuse, specular, alpha: alpha_tex }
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

    /// A square quad facing the camera (−z towards it: camera at the origin looking +z)
    /// at depth `z`, half-size `r`, with UVs.
    fn quad(z: f32, r: f32) -> TriMesh {
        let mut m = TriMesh::new(vec![[-r, -r, z], [r, -r, z], [r, r, z], [-r, r, z]], vec![[0, 2, 1], [0, 3, 2]]);
        m.uvs = vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        m.uv_triangles = m.triangles.clone();
        m.compute_normals();
        m
    }

    #[test]
    fn alpha_mask_shows_what_is_behind_in_colour_and_depth() {
        let cam = Camera::new(50.0, 50.0, 15.5, 15.5, 32, 32);
        let (front, back) = (quad(1.0, 0.5), quad(2.0, 2.0));
        // Left half of the front card transparent.
        let mut tex = Image::new(2, 1, 4, 1.0f32);
        tex.set(0, 0, 3, 0.0);
        let card =
            PreviewMaterial { base_colour_texture: Some(&tex), alpha: PreviewAlpha::Mask(0.5), ..Default::default() };
        let meshes = [
            PreviewMesh { mesh: &front, material: card },
            PreviewMesh { mesh: &back, material: PreviewMaterial::default() },
        ];
        let b = preview_buffers(&meshes, &cam, &Pose::IDENTITY).unwrap();
        assert_eq!(b.mesh.get(8, 16, 0), 1, "the transparent half shows the back quad");
        assert!((b.depth.get(8, 16, 0) - 2.0).abs() < 1e-4);
        assert_eq!(b.mesh.get(24, 16, 0), 0);
        assert!((b.depth.get(24, 16, 0) - 1.0).abs() < 1e-4);
        // A blended cover changes the colour but not the buffers.
        let cover = quad(0.5, 1.0);
        let glass = PreviewMaterial { base_colour: [0.0; 3], alpha: PreviewAlpha::Blend(0.5), ..Default::default() };
        let with = [meshes[0], meshes[1], PreviewMesh { mesh: &cover, material: glass }];
        let o = PreviewOptions { supersample: 1, ..Default::default() };
        let (a, c) = (
            render_preview(&meshes, &cam, &Pose::IDENTITY, &o).unwrap(),
            render_preview(&with, &cam, &Pose::IDENTITY, &o).unwrap(),
        );
        assert!(c.get(24, 16, 1) < 0.7 * a.get(24, 16, 1), "half-opaque black glass darkens");
        assert_eq!(preview_buffers(&with, &cam, &Pose::IDENTITY).unwrap().mesh.get(24, 16, 0), 0);
    }

    #[test]
    fn shadows_and_occlusion_darken_what_is_hidden() {
        let cam = Camera::new(50.0, 50.0, 15.5, 15.5, 32, 32);
        let (occluder, floor) = (quad(1.0, 0.1), quad(1.5, 2.0));
        let meshes = [
            PreviewMesh { mesh: &occluder, material: PreviewMaterial::default() },
            PreviewMesh { mesh: &floor, material: PreviewMaterial::default() },
        ];
        // The light from the camera's side, a little to +x.
        let light = PreviewLight {
            sh: [0.0; 27],
            lights: vec![DirectionalLight { direction: [0.25, 0.0, -1.0], irradiance: [3.0; 3] }],
        };
        let o = PreviewOptions { supersample: 1, light, ..Default::default() };
        let lit = render_preview(&meshes, &cam, &Pose::IDENTITY, &o).unwrap();
        let shadowed = render_preview(&meshes, &cam, &Pose::IDENTITY, &PreviewOptions { shadows: true, ..o }).unwrap();
        // Rays to the light leave the floor towards +x: the shadow lies at
        // x ∈ [−0.225, −0.025] m on the floor (1.5 m), pixels 8–14.7; the occluder
        // hides pixels 10.5–20.5, so pixel 9 is floor in shadow.
        let (x, y) = (9, 16);
        assert_eq!(preview_buffers(&meshes, &cam, &Pose::IDENTITY).unwrap().mesh.get(x, y, 0), 1);
        assert!(shadowed.get(x, y, 0) < 0.5 * lit.get(x, y, 0), "{} vs {}", shadowed.get(x, y, 0), lit.get(x, y, 0));
        assert!((shadowed.get(2, 2, 0) - lit.get(2, 2, 0)).abs() < 1e-6, "far from the shadow nothing changes");
        // Occlusion: the floor's vertices are open to the sky except for the
        // occluder's share, the occluder's are open.
        let ao = vertex_occlusion(&meshes, 64, 128).unwrap();
        assert!(ao[0].iter().all(|&v| v > 0.9), "{:?}", ao[0]);
        assert!(ao[1].iter().all(|&v| v > 0.5 && v <= 1.0), "{:?}", ao[1]);
    }
}
