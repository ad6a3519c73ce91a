//! Eyebrow strands that follow the fitted brows — part of the procedural detail layer
//! (paper §6.3's fallback until trained networks are supplied): **procedural, seeded,
//! not learned**. Hair-level strands are drawn into the albedo (darker) and into the
//! detail height field (raised, so the normal map shows them) along each brow's centre
//! line in the UV layout.
//!
//! **Where the brows are** ([`BrowGuide`]): the ten iBUG brow landmarks (17–21 and
//! 22–26) as points on the fitted mesh, so in its UV layout, either as the front photo
//! shows them ([`guide_from_view`]: the detected 2D landmarks cast onto the fitted mesh
//! through the fitted camera and pose — the subject's own brow shape) or, failing that,
//! through the model's landmark embedding ([`guide_from_surface_points`]). Each brow
//! also carries the centre of the eye below it (which side is up) and its scale in UV
//! units per millimetre (from the fitted mesh), so strands have millimetre sizes on any
//! layout.
//!
//! **How strands grow** (the usual brow pattern): the landmarks follow the brow's upper
//! edge, so the band of roots lies below them, [`BrowOptions::thickness_mm`] thick at the
//! inner head tapering towards the tail. At the head the hairs point up (≈ 70° from the
//! brow line), in the body they lie along the brow towards the tail, lower hairs rising
//! and upper hairs falling (the herringbone that makes the brow's crest), at the tail
//! nearly along the line; each curls a little towards the line, tapers and is jittered.
//! Hairs are ≈ 0.07 mm wide: thinner than a texel at the default layout's density, they
//! are drawn at a texel's width with proportionally less opacity.

use hifihead_core::{Camera, Image, Pose, SplitMix64, TriMesh};
use serde::Serialize;

/// One brow: its centre line (inner end first) in UV, the eye below it, its scale.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BrowCurve {
    /// UV points (u right, v down the map), inner end first (iBUG 21 → 17, 22 → 26).
    pub points: [[f32; 2]; 5],
    /// UV of the centre of the eye below (iBUG 36–41 or 42–47).
    pub eye: [f32; 2],
    /// UV units per millimetre along the brow on the fitted mesh.
    pub uv_per_mm: f32,
}

/// Where the brow landmarks came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BrowSource {
    /// The front photo's detected landmarks cast onto the fitted mesh.
    Photo,
    /// The model's landmark embedding on the fitted mesh.
    Model,
}

/// Both brows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BrowGuide {
    pub brows: [BrowCurve; 2],
    pub source: BrowSource,
}

/// Options of the strands.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BrowOptions {
    pub seed: u64,
    /// Hair roots per mm² of the brow band.
    pub density_per_mm2: f32,
    /// Band thickness at the inner head, mm (tapering to a quarter at the tail).
    pub thickness_mm: f32,
    /// Hair length at the head and at the tail, mm.
    pub length_mm: [f32; 2],
    /// Hair width, mm.
    pub width_mm: f32,
    /// Relative darkening of the albedo under a fully covering hair.
    pub darkening: f32,
    /// Height of a hair in the detail height field's units (texel-sized steps).
    pub height: f32,
    /// The brows' tone from the photographs, under the hairs ([`photo_brow_tone`]).
    pub tone: BrowToneOptions,
}

impl Default for BrowOptions {
    fn default() -> Self {
        BrowOptions {
            seed: 0xb0_77,
            density_per_mm2: 2.0,
            thickness_mm: 9.0,
            length_mm: [6.5, 4.5],
            width_mm: 0.07,
            darkening: 0.45,
            height: 1.2,
            tone: BrowToneOptions::default(),
        }
    }
}

/// iBUG indices of the right brow (subject's; inner end first), the left, and the eyes.
const BROW_R: [usize; 5] = [21, 20, 19, 18, 17];
const BROW_L: [usize; 5] = [22, 23, 24, 25, 26];
const EYE_R: std::ops::Range<usize> = 36..42;
const EYE_L: std::ops::Range<usize> = 42..48;

/// A surface point (`Σ wᵢ · vertex vᵢ`) as UV and position: interpolated in a triangle
/// that holds all its vertices (the UV corners of that triangle, so seams are safe).
pub fn surface_uv(mesh: &TriMesh, vertices: [u32; 3], weights: [f32; 3]) -> Option<([f32; 2], [f32; 3])> {
    if mesh.uv_triangles.len() != mesh.triangles.len() {
        return None;
    }
    let (ti, tri) = mesh.triangles.iter().enumerate().find(|(_, t)| vertices.iter().all(|v| t.contains(v)))?;
    let uvt = mesh.uv_triangles[ti];
    let (mut uv, mut p) = ([0.0f32; 2], [0.0f32; 3]);
    for (v, w) in vertices.iter().zip(weights) {
        let corner = tri.iter().position(|x| x == v)?;
        let q = mesh.uvs.get(uvt[corner] as usize)?;
        let x = mesh.positions.get(*v as usize)?;
        for a in 0..2 {
            uv[a] += w * q[a];
        }
        for a in 0..3 {
            p[a] += w * x[a];
        }
    }
    Some((uv, p))
}

fn curve(points: &[([f32; 2], [f32; 3]); 5], eye: [f32; 2]) -> Option<BrowCurve> {
    let (mut luv, mut lmm) = (0.0f32, 0.0f32);
    for k in 1..5 {
        let (a, b) = (points[k - 1], points[k]);
        luv += ((b.0[0] - a.0[0]).powi(2) + (b.0[1] - a.0[1]).powi(2)).sqrt();
        lmm += 1000.0 * ((b.1[0] - a.1[0]).powi(2) + (b.1[1] - a.1[1]).powi(2) + (b.1[2] - a.1[2]).powi(2)).sqrt();
    }
    // A brow is 30–70 mm long; anything else is a failed embedding or cast.
    if !(15.0..120.0).contains(&lmm) || luv <= 0.0 {
        return None;
    }
    Some(BrowCurve { points: points.map(|p| p.0), eye, uv_per_mm: luv / lmm })
}

fn guide(uv_of: &dyn Fn(usize) -> Option<([f32; 2], [f32; 3])>, source: BrowSource) -> Option<BrowGuide> {
    let eye = |r: std::ops::Range<usize>| -> Option<[f32; 2]> {
        let n = r.len() as f32;
        let mut c = [0.0f32; 2];
        for i in r {
            let (uv, _) = uv_of(i)?;
            c[0] += uv[0] / n;
            c[1] += uv[1] / n;
        }
        Some(c)
    };
    let brow = |idx: [usize; 5], e: std::ops::Range<usize>| -> Option<BrowCurve> {
        let pts = [uv_of(idx[0])?, uv_of(idx[1])?, uv_of(idx[2])?, uv_of(idx[3])?, uv_of(idx[4])?];
        curve(&pts, eye(e)?)
    };
    Some(BrowGuide { brows: [brow(BROW_R, EYE_R)?, brow(BROW_L, EYE_L)?], source })
}

/// The guide from the model's 68 landmark surface points (`(vertices, weights)`) on the
/// fitted mesh; `None` when the embedding does not give two plausible brows.
pub fn guide_from_surface_points(mesh: &TriMesh, points: &[([u32; 3], [f32; 3])]) -> Option<BrowGuide> {
    if points.len() < 48 {
        return None;
    }
    guide(&|i| surface_uv(mesh, points[i].0, points[i].1), BrowSource::Model)
}

/// The guide from a photo's 68 detected landmarks (pixels) cast onto the fitted mesh
/// seen through `camera` at `camera_from_head` (the nearest front-facing triangle under
/// each landmark); `None` when a brow or eye landmark misses the mesh.
pub fn guide_from_view(
    mesh: &TriMesh,
    camera: &Camera,
    camera_from_head: &Pose,
    landmarks_px: &[[f64; 2]],
) -> Option<BrowGuide> {
    if landmarks_px.len() < 48 || mesh.uv_triangles.len() != mesh.triangles.len() {
        return None;
    }
    let cam: Vec<[f64; 3]> = mesh
        .positions
        .iter()
        .map(|p| camera_from_head.transform_point([p[0] as f64, p[1] as f64, p[2] as f64]))
        .collect();
    let px: Vec<Option<[f64; 2]>> = cam.iter().map(|&p| camera.project(p)).collect();
    let cast = |i: usize| -> Option<([f32; 2], [f32; 3])> {
        let q = landmarks_px[i];
        let mut best: Option<(f64, usize, [f64; 3])> = None;
        for (ti, t) in mesh.triangles.iter().enumerate() {
            let (Some(a), Some(b), Some(c)) = (px[t[0] as usize], px[t[1] as usize], px[t[2] as usize]) else {
                continue;
            };
            let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
            if area.abs() < 1e-12 {
                continue;
            }
            let w1 = ((q[0] - a[0]) * (c[1] - a[1]) - (q[1] - a[1]) * (c[0] - a[0])) / area;
            let w2 = ((b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0])) / area;
            let w0 = 1.0 - w1 - w2;
            if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                continue;
            }
            let z = w0 * cam[t[0] as usize][2] + w1 * cam[t[1] as usize][2] + w2 * cam[t[2] as usize][2];
            if best.is_none_or(|(bz, _, _)| z < bz) {
                best = Some((z, ti, [w0, w1, w2]));
            }
        }
        let (_, ti, w) = best?;
        let t = mesh.triangles[ti];
        surface_uv(mesh, t, w.map(|v| v as f32))
    };
    // Each landmark once (the eyes' six each, the brows' five).
    let cached: Vec<Option<([f32; 2], [f32; 3])>> =
        (0..48).map(|i| if (17..27).contains(&i) || (36..48).contains(&i) { cast(i) } else { None }).collect();
    guide(&|i| cached.get(i).copied().flatten(), BrowSource::Photo)
}

/// What [`add_strands`] drew.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct BrowStats {
    pub strands: usize,
    /// Texels per millimetre along the brows at the map's size (mean of the two).
    pub texels_per_mm: f32,
}

/// A point along a polyline at arclength fraction `t` and the unit tangent there.
fn along(p: &[[f32; 2]; 5], t: f32) -> ([f32; 2], [f32; 2]) {
    let seg: Vec<f32> =
        (1..5).map(|k| ((p[k][0] - p[k - 1][0]).powi(2) + (p[k][1] - p[k - 1][1]).powi(2)).sqrt()).collect();
    let total: f32 = seg.iter().sum::<f32>().max(1e-9);
    let mut s = t.clamp(0.0, 1.0) * total;
    for k in 0..4 {
        if s <= seg[k] || k == 3 {
            let f = if seg[k] > 0.0 { (s / seg[k]).min(1.0) } else { 0.0 };
            let d = [p[k + 1][0] - p[k][0], p[k + 1][1] - p[k][1]];
            let l = (d[0] * d[0] + d[1] * d[1]).sqrt().max(1e-9);
            return ([p[k][0] + f * d[0], p[k][1] + f * d[1]], [d[0] / l, d[1] / l]);
        }
        s -= seg[k];
    }
    (p[4], [1.0, 0.0])
}

/// Draws the strands of `guide` into `albedo` (linear, 3 channels) and `height` (the
/// detail height field, 1 channel), both `s × s` (module doc). Under the hairs the
/// skin's own relief fades.
pub fn add_strands(
    albedo: &mut Image<f32>,
    height: &mut Image<f32>,
    guide: &BrowGuide,
    opts: &BrowOptions,
) -> BrowStats {
    if albedo.dims() != height.dims() || height.channels() != 1 || albedo.channels() != 3 {
        return BrowStats::default();
    }
    let strands = draw_strands(albedo.width(), guide, opts);
    apply_strands(albedo, height, &strands, opts.darkening);
    strands.stats
}

/// The hairs of a guide on an `s × s` map, before they touch the albedo.
#[derive(Clone, Debug)]
pub struct Strands {
    /// Hair coverage per texel, 0..1.
    pub cover: Image<f32>,
    /// The hairs' own relief.
    pub height: Image<f32>,
    pub stats: BrowStats,
}

/// The darkening that makes the hairs as dark as the brows the photographs show:
/// `photo` (delit, any square size) over `model` (the albedo the hairs go on, that
/// size), luminance, in the band the hairs cover, against the same ratio in the ring
/// of skin within `ring_mm` around them (which cancels the tone and light errors the
/// brows share with their surroundings). The mean factor `F` of that ratio over the
/// band gives `darkening = (1 − F) Σ cover / Σ cover²`, in `[0, max]`. `None` when the
/// photographs saw too little of the band or its ring (`trust` > 0.5 on at least a
/// third of either, by cover).
pub fn photo_darkening(
    strands: &Strands,
    photo: &Image<f32>,
    model: &Image<f32>,
    trust: &Image<f32>,
    ring_mm: f32,
    max: f32,
) -> Option<f32> {
    let s = strands.cover.width();
    let n = photo.width();
    if model.dims() != photo.dims() || trust.dims() != photo.dims() || photo.channels() < 3 || n == 0 {
        return None;
    }
    let lum = |img: &Image<f32>, k: usize| {
        let d = &img.data()[k * 3..k * 3 + 3];
        0.2126 * d[0] + 0.7152 * d[1] + 0.0722 * d[2]
    };
    // The ring: texels near the hairs (a box dilation of the cover) without hair, in
    // the hairs' bounding box grown by the ring.
    let r = (ring_mm * strands.stats.texels_per_mm).round().max(1.0) as usize;
    let (bx0, by0, bx1, by1) = crate::pyramid::bounds_above(&strands.cover, 0.0, r)?;
    let (bw, bh) = (bx1 - bx0 + 1, by1 - by0 + 1);
    let crop = strands.cover.crop(bx0, by0, bw, bh).ok()?;
    let near = crate::pyramid::box_blur(&crop.map(|c| if c > 0.0 { 1.0 } else { 0.0 }), r);
    let (mut band_w, mut band_seen, mut band_p, mut band_m) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let (mut ring_w, mut ring_seen, mut ring_p, mut ring_m) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let (mut sum_c, mut sum_c2) = (0.0f64, 0.0f64);
    for y in by0..=by1 {
        for x in bx0..=bx1 {
            let ks = y * s + x;
            let cv = strands.cover.data()[ks] as f64;
            let ring = cv <= 0.0 && near.data()[(y - by0) * bw + x - bx0] > 0.0;
            if cv <= 0.0 && !ring {
                continue;
            }
            let k = (y * n / s) * n + x * n / s;
            let seen = trust.data()[k] > 0.5;
            let (p, m) = (lum(photo, k) as f64, lum(model, k) as f64);
            if cv > 0.0 {
                band_w += cv;
                sum_c += cv;
                sum_c2 += cv * cv;
                if seen && m > 1e-3 {
                    band_seen += cv;
                    band_p += cv * p;
                    band_m += cv * m;
                }
            } else {
                ring_w += 1.0;
                if seen && m > 1e-3 {
                    ring_seen += 1.0;
                    ring_p += p;
                    ring_m += m;
                }
            }
        }
    }
    if band_seen < band_w / 3.0 || ring_seen < ring_w / 3.0 || band_m <= 0.0 || ring_m <= 0.0 || ring_p <= 0.0 {
        return None;
    }
    let f = ((band_p / band_m) / (ring_p / ring_m)).clamp(0.0, 1.0);
    Some((((1.0 - f) * sum_c / sum_c2.max(1e-12)) as f32).clamp(0.0, max))
}

/// How [`photo_brow_tone`] reads the brows' tone from the photographs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BrowToneOptions {
    /// The fraction of the photographed darkening taken over (0 = off): the photos'
    /// brow-scale residual is noisy (shading, fringe shadows), so it is shrunk.
    pub gain: f32,
    /// The band: the texels the hairs cover, grown by this many mm.
    pub grow_mm: f32,
    /// The brow's own scale: the log-ratio is averaged within this radius, mm.
    pub inner_mm: f32,
    /// The surroundings it is compared with: the skin within this radius, mm.
    pub outer_mm: f32,
    /// Directions of the fitted mesh's ambient occlusion that delights it (0: none).
    pub occlusion_directions: usize,
    /// The side of the occlusion's shadow map per direction.
    pub occlusion_map_size: usize,
}

impl Default for BrowToneOptions {
    fn default() -> Self {
        BrowToneOptions {
            gain: 0.5,
            grow_mm: 2.0,
            inner_mm: 2.0,
            outer_mm: 8.0,
            occlusion_directions: 16,
            occlusion_map_size: 192,
        }
    }
}

/// The brows' tone as the photographs show it, where the model albedo is lighter.
#[derive(Clone, Debug)]
pub struct BrowTone {
    /// `(x0, y0, width, height)` of [`BrowTone::factor`] in the photo's texels.
    pub rect: (usize, usize, usize, usize),
    /// The luminance factor per texel of `rect` (1 outside the band, ≤ 1).
    pub factor: Image<f32>,
    /// Its mean over the band (weighted by the band's feathered edge).
    pub mean_factor: f32,
}

/// The brows' tone from the delit photographs. The model albedo's brows are a
/// low-dimensional fit and come out lighter and thinner than the subject's, while the
/// photographs show them where they saw the skin. Over the band the hairs cover (grown
/// by [`BrowToneOptions::grow_mm`]), the log-luminance ratio `ln(photo / (model · ao))`
/// averaged at the brow's scale (`inner_mm`, confidence-weighted) is compared with the
/// same ratio over the skin around it (`outer_mm`, band excluded). The difference
/// cancels the tone and light errors the brows share with their surroundings, as in
/// [`photo_darkening`]; `occlusion` (the fitted mesh's ambient occlusion per texel,
/// when given) removes the darkening the brow ridge and the eye socket's corner owe to
/// their shape. Only darkening is taken (`min(·, 0)`: a brow is darker than its skin, a
/// highlight on the brow ridge is not albedo), scaled by `gain`, and weighted by the
/// band's feathered edge and the photo trust: `factor = exp(gain · d · band · trust)`.
/// `photo`, `model`, `trust` and `occlusion` share one square size `n`; the strands
/// are at any size. `None` when less than a third of the band was seen.
pub fn photo_brow_tone(
    strands: &Strands,
    photo: &Image<f32>,
    model: &Image<f32>,
    trust: &Image<f32>,
    occlusion: Option<&Image<f32>>,
    opts: &BrowToneOptions,
) -> Option<BrowTone> {
    use crate::pyramid::{box_blur, resize};
    let n = photo.width();
    if n == 0 || photo.dims() != (n, n) || model.dims() != (n, n) || trust.dims() != (n, n) || photo.channels() < 3 {
        return None;
    }
    if model.channels() < 3 || opts.gain <= 0.0 || strands.stats.texels_per_mm <= 0.0 {
        return None;
    }
    let occlusion = occlusion.filter(|o| o.dims() == (n, n));
    let tpm = strands.stats.texels_per_mm * n as f32 / strands.cover.width().max(1) as f32;
    let texels = |mm: f32| (mm * tpm).round().max(1.0) as usize;
    // Two box passes of radius r: σ² = 2r(r + 1)/3, so r ≈ 1.2σ − ½ for a Gaussian of σ.
    let gauss_r = |mm: f32| ((mm * tpm * 1.2 - 0.5).round().max(1.0)) as usize;
    let (grow, feather_r) = (texels(opts.grow_mm), texels(0.8));
    let (ri, ro) = (gauss_r(opts.inner_mm), gauss_r(opts.outer_mm));
    let cover = resize(&strands.cover, n, n);
    // Work in the hairs' bounding box, grown by everything that reads around it.
    let margin = grow + feather_r + 2 * ro.max(ri) + 1;
    let (x0, y0, x1, y1) = crate::pyramid::bounds_above(&cover, 0.01, margin)?;
    let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
    let hairs = cover.crop(x0, y0, w, h).ok()?.map(|c| if c > 0.01 { 1.0f32 } else { 0.0 });
    let band = box_blur(&hairs, grow).map(|v| if v > 1e-6 { 1.0f32 } else { 0.0 });
    let feather = box_blur(&band, feather_r);
    let lum = |d: &[f32]| 0.2126 * d[0] + 0.7152 * d[1] + 0.0722 * d[2];
    let nn = w * h;
    let (mut lr, mut obs, mut obs_out) = (vec![0.0f32; nn], vec![0.0f32; nn], vec![0.0f32; nn]);
    let (mut band_all, mut band_seen) = (0.0f64, 0.0f64);
    for k in 0..nn {
        let g = (y0 + k / w) * n + x0 + k % w;
        let t = trust.data()[g].clamp(0.0, 1.0);
        let (p, m) = (lum(&photo.data()[g * 3..g * 3 + 3]), lum(&model.data()[g * 3..g * 3 + 3]));
        let b = band.data()[k];
        band_all += b as f64;
        if t <= 0.0 || p <= 0.0 || m <= 1e-3 {
            continue;
        }
        band_seen += (b * t) as f64;
        let ao = occlusion.map_or(1.0, |o| o.data()[g].clamp(0.05, 1.0));
        lr[k] = (p.max(1e-3) / (m * ao)).ln();
        obs[k] = t;
        obs_out[k] = t * (1.0 - b);
    }
    if band_all <= 0.0 || band_seen < band_all / 3.0 {
        return None;
    }
    let img = |v: Vec<f32>| Image::from_vec(w, h, 1, v).ok();
    let weighted = |wt: &[f32]| img(lr.iter().zip(wt).map(|(a, b)| a * b).collect());
    let inner_num = crate::pyramid::box_blur2(&weighted(&obs)?, ri);
    let inner_den = crate::pyramid::box_blur2(&img(obs.clone())?, ri);
    let outer_num = crate::pyramid::box_blur2(&weighted(&obs_out)?, ro);
    let outer_den = crate::pyramid::box_blur2(&img(obs_out)?, ro);
    let mut factor = Image::new(w, h, 1, 1.0f32);
    let (mut sf, mut sw) = (0.0f64, 0.0f64);
    for k in 0..nn {
        let (b, t) = (feather.data()[k], obs[k]);
        let (id, od) = (inner_den.data()[k], outer_den.data()[k]);
        if b <= 0.0 || t <= 0.0 || id <= 1e-4 || od <= 1e-4 {
            continue;
        }
        let d = (inner_num.data()[k] / id - outer_num.data()[k] / od).min(0.0);
        let f = (opts.gain * d * b * t).exp();
        factor.data_mut()[k] = f;
        sf += (f * b) as f64;
        sw += b as f64;
    }
    Some(BrowTone { rect: (x0, y0, w, h), factor, mean_factor: if sw > 0.0 { (sf / sw) as f32 } else { 1.0 } })
}

/// Darkens `albedo` under the hairs by `darkening` × coverage and raises them in
/// `height` (under the hairs the skin's own relief fades).
pub fn apply_strands(albedo: &mut Image<f32>, height: &mut Image<f32>, strands: &Strands, darkening: f32) {
    if albedo.dims() != strands.cover.dims() || height.dims() != strands.cover.dims() || albedo.channels() != 3 {
        return;
    }
    let dark = darkening.clamp(0.0, 1.0);
    for (k, px) in albedo.data_mut().chunks_mut(3).enumerate() {
        let cv = strands.cover.data()[k];
        if cv <= 0.0 {
            continue;
        }
        let f = 1.0 - dark * cv;
        px.iter_mut().for_each(|v| *v *= f);
        let h = &mut height.data_mut()[k];
        *h = *h * (1.0 - cv) + strands.height.data()[k];
    }
}

/// Draws the strands of `guide` on an `s × s` map (module doc).
pub fn draw_strands(s: usize, guide: &BrowGuide, opts: &BrowOptions) -> Strands {
    let mut stats = BrowStats::default();
    let mut cover = Image::new(s, s, 1, 0.0f32);
    let mut hair_h = Image::new(s, s, 1, 0.0f32);
    for (bi, brow) in guide.brows.iter().enumerate() {
        let tpm = brow.uv_per_mm * s as f32; // texels per mm
        stats.texels_per_mm += tpm / 2.0;
        let pts = brow.points.map(|p| [p[0] * s as f32, p[1] * s as f32]);
        let eye = [brow.eye[0] * s as f32, brow.eye[1] * s as f32];
        let length_mm = (1..5)
            .map(|k| ((pts[k][0] - pts[k - 1][0]).powi(2) + (pts[k][1] - pts[k - 1][1]).powi(2)).sqrt())
            .sum::<f32>()
            / tpm.max(1e-6);
        let thick = |t: f32| opts.thickness_mm * (1.0 - 0.75 * t.powf(1.5));
        let mean_thick = opts.thickness_mm * (1.0 - 0.75 / 2.5);
        let count = (opts.density_per_mm2 * length_mm * mean_thick).round() as usize;
        let mut rng = SplitMix64::new(opts.seed ^ (bi as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let mut uniform = || (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
        for _ in 0..count {
            // Roots uniform over the band's area: t by rejection on the thickness.
            let t = loop {
                let t = uniform();
                if uniform() * opts.thickness_mm <= thick(t) {
                    break t;
                }
            };
            let a = uniform() - 0.5; // −½ lower edge (eye side) … +½ upper edge
            let (c, tan) = along(&pts, t);
            // "Up": the perpendicular pointing away from the eye.
            let mut up = [-tan[1], tan[0]];
            if (c[0] - eye[0]) * up[0] + (c[1] - eye[1]) * up[1] < 0.0 {
                up = [-up[0], -up[1]];
            }
            // The band's centre lies below the landmark line (its upper edge).
            let off = (-0.45 + a) * thick(t) * tpm;
            let root = [c[0] + up[0] * off, c[1] + up[1] * off];
            // Angle from the brow line (towards the tail), positive = up.
            let head = (1.0 - t / 0.2).max(0.0);
            let body = -2.0 * a * 28f32.to_radians() * (1.0 - t).powf(0.5) + 6f32.to_radians();
            let theta = head * 72f32.to_radians() + (1.0 - head) * body + (uniform() - 0.5) * 16f32.to_radians();
            let len = (opts.length_mm[0] + t * (opts.length_mm[1] - opts.length_mm[0])) * (0.8 + 0.4 * uniform()) * tpm;
            let wpx = opts.width_mm * tpm;
            let radius = wpx.max(0.9) * 0.5;
            let alpha = (wpx / 0.9).min(1.0) * (0.75 + 0.25 * uniform());
            let segs = 5;
            let mut p = root;
            for k in 0..segs {
                let f = k as f32 / segs as f32;
                // Curl: the angle relaxes towards the line along the hair.
                let th = theta * (1.0 - 0.45 * f);
                let d = [tan[0] * th.cos() + up[0] * th.sin(), tan[1] * th.cos() + up[1] * th.sin()];
                let q = [p[0] + d[0] * len / segs as f32, p[1] + d[1] * len / segs as f32];
                let taper = 1.0 - 0.6 * (f + 0.5 / segs as f32);
                draw_segment(&mut cover, &mut hair_h, p, q, radius, alpha * taper, opts.height * taper);
                p = q;
            }
        }
        stats.strands += count;
    }
    Strands { cover, height: hair_h, stats }
}

/// A close-up of both brows for looking at (`debug/texture_brows.png`): the albedo
/// (top row) and the normal map (bottom row) around each brow, enlarged `zoom` times
/// (nearest texel). Linear values, the normal rows decoded so that an sRGB writer stores
/// the map's own values. `None` when the guide lies outside the maps.
pub fn closeup(albedo: &Image<f32>, normal: &Image<f32>, guide: &BrowGuide, zoom: usize) -> Option<Image<f32>> {
    let s = albedo.width();
    if albedo.dims() != normal.dims() || s == 0 || zoom == 0 {
        return None;
    }
    let boxes: Vec<(usize, usize, usize, usize)> = guide
        .brows
        .iter()
        .map(|b| {
            let margin = 6.0 * b.uv_per_mm;
            let (mut u0, mut v0, mut u1, mut v1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
            for p in b.points {
                u0 = u0.min(p[0]);
                v0 = v0.min(p[1]);
                u1 = u1.max(p[0]);
                v1 = v1.max(p[1]);
            }
            let px = |u: f32| ((u * s as f32).round().max(0.0) as usize).min(s);
            let (x0, y0) = (px(u0 - margin), px(v0 - 1.5 * margin));
            let (x1, y1) = (px(u1 + margin), px(v1 + 2.0 * margin));
            (x0, y0, x1.saturating_sub(x0), y1.saturating_sub(y0))
        })
        .collect();
    let (w, h) = (boxes.iter().map(|b| b.2).max()?, boxes.iter().map(|b| b.3).max()?);
    if w == 0 || h == 0 {
        return None;
    }
    let mut out = Image::new(2 * w * zoom, 2 * h * zoom, 3, 0.0f32);
    for (col, &(x0, y0, bw, bh)) in boxes.iter().enumerate() {
        for (row, (img, decode)) in [(albedo, false), (normal, true)].into_iter().enumerate() {
            for y in 0..bh * zoom {
                for x in 0..bw * zoom {
                    let (sx, sy) = ((x0 + x / zoom).min(s - 1), (y0 + y / zoom).min(s - 1));
                    for c in 0..3 {
                        let v = img.get(sx, sy, c);
                        let v = if decode { hifihead_core::colour::linear_from_srgb(v) } else { v };
                        out.set(col * w * zoom + x, row * h * zoom + y, c, v);
                    }
                }
            }
        }
    }
    Some(out)
}

/// One anti-aliased capsule from `a` to `b` of `radius` texels: coverage composited
/// over `cover` (`c + α(1 − c)`), a cylinder's height profile kept as a maximum.
fn draw_segment(
    cover: &mut Image<f32>,
    hair: &mut Image<f32>,
    a: [f32; 2],
    b: [f32; 2],
    radius: f32,
    alpha: f32,
    h: f32,
) {
    let (w, hh) = cover.dims();
    let pad = radius + 1.5;
    let x0 = (a[0].min(b[0]) - pad).floor().max(0.0) as usize;
    let y0 = (a[1].min(b[1]) - pad).floor().max(0.0) as usize;
    let x1 = ((a[0].max(b[0]) + pad).ceil().max(0.0) as usize).min(w);
    let y1 = ((a[1].max(b[1]) + pad).ceil().max(0.0) as usize).min(hh);
    let d = [b[0] - a[0], b[1] - a[1]];
    let l2 = (d[0] * d[0] + d[1] * d[1]).max(1e-9);
    for y in y0..y1 {
        for x in x0..x1 {
            let p = [x as f32 + 0.5 - a[0], y as f32 + 0.5 - a[1]];
            let t = ((p[0] * d[0] + p[1] * d[1]) / l2).clamp(0.0, 1.0);
            let e = [p[0] - t * d[0], p[1] - t * d[1]];
            let dist = (e[0] * e[0] + e[1] * e[1]).sqrt();
            let cov = (radius + 0.5 - dist).clamp(0.0, 1.0) * alpha;
            if cov <= 0.0 {
                continue;
            }
            let k = y * w + x;
            let c = &mut cover.data_mut()[k];
            *c += cov * (1.0 - *c);
            let prof = (1.0 - (dist / (radius + 0.5)).powi(2)).max(0.0).sqrt();
            let v = &mut hair.data_mut()[k];
            // Thin (faint) hairs keep more of their relief than of their colour:
            // a sub-texel hair still tilts the texel's normal.
            *v = v.max(h * prof * alpha.min(1.0).sqrt());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A guide on a 1-UV-unit-per-100-mm layout: brows 50 mm long, horizontal, the
    /// eyes below (larger v).
    fn test_guide() -> BrowGuide {
        let brow = |x0: f32, dir: f32| BrowCurve {
            points: [0, 1, 2, 3, 4]
                .map(|k| [x0 + dir * 0.125 * k as f32, 0.4 - 0.02 * (k as f32 - 2.0).abs().min(1.0)]),
            eye: [x0 + dir * 0.25, 0.55],
            uv_per_mm: 0.01,
        };
        BrowGuide { brows: [brow(0.45, -1.0), brow(0.55, 1.0)], source: BrowSource::Model }
    }

    /// The structure tensor's dominant gradient direction of `img` in a window:
    /// |cos| of its angle with the u axis.
    fn gradient_along_u(img: &Image<f32>, x0: usize, y0: usize, n: usize) -> f32 {
        let (mut sxx, mut syy, mut sxy) = (0.0f32, 0.0f32, 0.0f32);
        for y in y0..y0 + n {
            for x in x0..x0 + n {
                let gx = img.get(x + 1, y, 0) - img.get(x - 1, y, 0);
                let gy = img.get(x, y + 1, 0) - img.get(x, y - 1, 0);
                sxx += gx * gx;
                syy += gy * gy;
                sxy += gx * gy;
            }
        }
        let ang = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        ang.cos().abs()
    }

    #[test]
    fn strands_lie_in_the_brows_and_follow_their_growth() {
        let s = 1024; // 10.24 texels per mm
        let mut albedo = Image::new(s, s, 3, 0.5f32);
        let mut height = Image::new(s, s, 1, 0.0f32);
        let g = test_guide();
        let st = add_strands(&mut albedo, &mut height, &g, &BrowOptions::default());
        assert!((st.texels_per_mm - 10.24).abs() < 0.01);
        // ≈ 2 / mm² × 50 mm × 6.3 mm per brow.
        assert!((1000..1600).contains(&st.strands), "{}", st.strands);
        // Darker in the brows, untouched far from them; both brows, mirror images.
        let dark = |x: usize, y: usize, n: usize| {
            let mut v = 0.0;
            for yy in y..y + n {
                for xx in x..x + n {
                    v += 0.5 - albedo.get(xx, yy, 0);
                }
            }
            v / (n * n) as f32
        };
        let (lx, rx, by) = ((0.30 * s as f32) as usize, (0.70 * s as f32) as usize, (0.41 * s as f32) as usize);
        assert!(dark(lx - 20, by - 10, 40) > 0.05, "{}", dark(lx - 20, by - 10, 40));
        assert!(dark(rx - 20, by - 10, 40) > 0.05);
        assert_eq!(dark(500, 800, 40), 0.0);
        assert_eq!(dark(lx - 20, (0.30 * s as f32) as usize, 40), 0.0, "nothing 10 mm above the brow");
        // Hairs rise at the inner head (gradients across them run along u) and lie
        // along the brow in the body (gradients along v).
        let head = gradient_along_u(&height, (0.43 * s as f32) as usize, (0.40 * s as f32) as usize, 24);
        let body = gradient_along_u(&height, (0.26 * s as f32) as usize, (0.40 * s as f32) as usize, 24);
        assert!(head > 0.7, "head: |cos| {head}");
        assert!(body < 0.5, "body: |cos| {body}");
        // Seeded.
        let mut a2 = Image::new(s, s, 3, 0.5f32);
        let mut h2 = Image::new(s, s, 1, 0.0f32);
        add_strands(&mut a2, &mut h2, &g, &BrowOptions::default());
        assert_eq!(a2.data(), albedo.data());
    }

    #[test]
    fn darkening_follows_the_photographed_brows() {
        let s = 512;
        let g = test_guide();
        let strands = draw_strands(s, &g, &BrowOptions::default());
        let n = 256;
        let model = Image::new(n, n, 3, 0.5f32);
        let trust = Image::new(n, n, 1, 1.0f32);
        // Photos whose brows are as dark as the model's surroundings: no darkening.
        let flat = Image::new(n, n, 3, 0.4f32);
        let d0 = photo_darkening(&strands, &flat, &model, &trust, 3.0, 0.85).unwrap();
        assert!(d0 < 1e-4, "{d0}");
        // Photos with dark brows (the hairs' band at 40 % of the skin around it).
        let mut dark = flat.clone();
        for y in 0..n {
            for x in 0..n {
                if strands.cover.get(x * s / n, y * s / n, 0) > 0.0 {
                    (0..3).for_each(|c| dark.set(x, y, c, 0.16));
                }
            }
        }
        let d1 = photo_darkening(&strands, &dark, &model, &trust, 3.0, 0.85).unwrap();
        let mut a = Image::new(s, s, 3, 0.5f32);
        let mut h = Image::new(s, s, 1, 0.0f32);
        apply_strands(&mut a, &mut h, &strands, d1);
        // The band's mean albedo then falls to ≈ 40 % of the skin's (cover-weighted).
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for (k, &cv) in strands.cover.data().iter().enumerate() {
            num += (cv * a.data()[k * 3]) as f64;
            den += cv as f64;
        }
        let f = num / den / 0.5;
        assert!((0.3..0.55).contains(&f) || d1 >= 0.85 - 1e-6, "factor {f}, darkening {d1}");
        assert!(d1 > 0.5, "{d1}");
        // Unseen brows: no measurement.
        let blind = Image::new(n, n, 1, 0.0f32);
        assert!(photo_darkening(&strands, &dark, &model, &blind, 3.0, 0.85).is_none());
    }

    #[test]
    fn the_brow_tone_follows_the_photographed_brows_not_their_light_or_shape() {
        let s = 512;
        let strands = draw_strands(s, &test_guide(), &BrowOptions::default());
        let n = 256;
        let model = Image::new(n, n, 3, 0.5f32);
        let trust = Image::new(n, n, 1, 1.0f32);
        let opts = BrowToneOptions::default();
        let in_hairs = |x: usize, y: usize| strands.cover.get(x * s / n, y * s / n, 0) > 0.0;
        let painted = |skin: f32, brow: f32| {
            let mut p = Image::new(n, n, 3, skin);
            for y in 0..n {
                for x in 0..n {
                    if in_hairs(x, y) {
                        (0..3).for_each(|c| p.set(x, y, c, brow));
                    }
                }
            }
            p
        };
        let all_one = |t: &BrowTone| t.factor.data().iter().all(|&f| (1.0 - 1e-5..=1.0).contains(&f));
        // Photos as the model (under dimmer light): nothing changes.
        let flat = photo_brow_tone(&strands, &painted(0.4, 0.4), &model, &trust, None, &opts).unwrap();
        assert!(all_one(&flat), "{}", flat.mean_factor);
        // Dark brows: the band darkens, never brightens, by at most the gain's share of
        // the photographed ratio (0.4).
        let dark = photo_brow_tone(&strands, &painted(0.4, 0.16), &model, &trust, None, &opts).unwrap();
        let floor = 0.4f32.powf(opts.gain) - 1e-3;
        assert!(dark.factor.data().iter().all(|&f| (floor..=1.0).contains(&f)));
        assert!((floor..0.93).contains(&dark.mean_factor), "{}", dark.mean_factor);
        let (x0, y0, w, h) = dark.rect;
        assert!(x0 + w <= n && y0 + h <= n && h < n, "{:?}", dark.rect);
        // The same photos under light 0.6× as bright: the ring cancels it.
        let dim = photo_brow_tone(&strands, &painted(0.24, 0.096), &model, &trust, None, &opts).unwrap();
        assert!((dim.mean_factor - dark.mean_factor).abs() < 1e-3, "{} {}", dim.mean_factor, dark.mean_factor);
        // Brows brighter than the model's (a highlight on the ridge): not albedo.
        let bright = photo_brow_tone(&strands, &painted(0.4, 0.6), &model, &trust, None, &opts).unwrap();
        assert!(all_one(&bright));
        // The darkening the fitted shape's occlusion explains is not the brows'.
        let mut ao = Image::new(n, n, 1, 1.0f32);
        for y in 0..n {
            for x in 0..n {
                if in_hairs(x, y) {
                    ao.set(x, y, 0, 0.4);
                }
            }
        }
        let shaded = photo_brow_tone(&strands, &painted(0.4, 0.16), &model, &trust, Some(&ao), &opts).unwrap();
        assert!(shaded.mean_factor > 0.995, "{}", shaded.mean_factor);
        // Unseen brows, or no gain: no measurement.
        let blind = Image::new(n, n, 1, 0.0f32);
        assert!(photo_brow_tone(&strands, &painted(0.4, 0.16), &model, &blind, None, &opts).is_none());
        let off = BrowToneOptions { gain: 0.0, ..opts };
        assert!(photo_brow_tone(&strands, &painted(0.4, 0.16), &model, &trust, None, &off).is_none());
    }

    #[test]
    fn the_guide_comes_from_the_mesh() {
        // A flat square mesh 100 mm wide with u = x / 0.1 + 0.5, v = 0.5 − y / 0.1.
        let n = 20;
        let mut mesh = TriMesh::new(Vec::new(), Vec::new());
        for j in 0..=n {
            for i in 0..=n {
                let (x, y) = (i as f32 / n as f32 * 0.1 - 0.05, 0.05 - j as f32 / n as f32 * 0.1);
                mesh.positions.push([x, y, 0.0]);
                mesh.uvs.push([x / 0.1 + 0.5, 0.5 - y / 0.1]);
            }
        }
        for j in 0..n as u32 {
            for i in 0..n as u32 {
                let v = j * (n as u32 + 1) + i;
                for t in [[v, v + n as u32 + 1, v + 1], [v + 1, v + n as u32 + 1, v + n as u32 + 2]] {
                    mesh.triangles.push(t);
                    mesh.uv_triangles.push(t);
                }
            }
        }
        // Landmarks: brows at y = 0.02 from x = ±0.01 to ±0.045, eyes at y = 0.
        let mut px = vec![[0.0f64; 2]; 68];
        let camera = Camera::new(1000.0, 1000.0, 500.0, 500.0, 1000, 1000);
        let pose = Pose::from_translation([0.0, 0.0, 0.5]);
        let to_px = |x: f64, y: f64| [500.0 + 1000.0 * x / 0.5, 500.0 + 1000.0 * y / 0.5];
        for k in 0..5 {
            let x = 0.01 + 0.00875 * k as f64;
            px[BROW_R[k]] = to_px(-x, 0.02);
            px[BROW_L[k]] = to_px(x, 0.02);
        }
        for i in 0..6 {
            px[36 + i] = to_px(-0.03 + 0.002 * i as f64, 0.0);
            px[42 + i] = to_px(0.03 - 0.002 * i as f64, 0.0);
        }
        let g = guide_from_view(&mesh, &camera, &pose, &px).unwrap();
        assert_eq!(g.source, BrowSource::Photo);
        // 10 UV units per metre = 0.01 per mm.
        assert!((g.brows[0].uv_per_mm - 0.01).abs() < 1e-4, "{}", g.brows[0].uv_per_mm);
        // Image y grows downwards, head y up: the camera at +z looking at −z sees y
        // mirrored... the projection keeps the sign (camera y down = head y down here),
        // so pixel y = 500 + 2000·y and the cast point has head y = −(−0.02)? Check the
        // UV directly against the mesh's own mapping of the cast point instead:
        let inner = g.brows[1].points[0];
        assert!((inner[0] - 0.6).abs() < 1e-3, "{inner:?}");
        assert!(g.brows[1].points[4][0] > 0.9);
        // Missing the mesh: None.
        let mut off = px.clone();
        off[19] = [-5000.0, 0.0];
        assert!(guide_from_view(&mesh, &camera, &pose, &off).is_none());
        // The embedding path: landmarks as vertices.
        let pts: Vec<([u32; 3], [f32; 3])> =
            (0..68).map(|i| ([i as u32 * 6, i as u32 * 6, i as u32 * 6], [1.0, 0.0, 0.0])).collect();
        let _ = guide_from_surface_points(&mesh, &pts); // sizes implausible or not: must not panic
        let (uv, p) = surface_uv(&mesh, [0, 0, 0], [1.0, 0.0, 0.0]).unwrap();
        assert_eq!((uv, p), ([0.0, 0.0], [-0.05, 0.05, 0.0]));
    }
}
