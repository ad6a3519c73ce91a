//! Procedural albedo population and basis (synthetic, labelled so), the head
//! completion masks A/B/C/D and the 8 UV texture regions of §6.1.
//!
//! Skin colour uses a two-chromophore model: linear reflectance
//! `R_c = base_c · exp(−(m · ε_mel,c + h · ε_hb,c))` with melanin `m` and
//! haemoglobin `h` drawn per subject (m by a Fitzpatrick type I–VI drawn uniformly,
//! [`FITZPATRICK_MELANIN`]; h ~ U(0.1, 0.4)) and
//! modulated in space: lips (`mpfb_lips.jpg`) and cheeks/nose redden (more `h`),
//! eyelids (`mpfb_eyelids.jpg`) darken slightly, eyebrows blend towards a drawn
//! hair colour, plus smooth random
//! blotches (sums of Gaussians over the head surface). The eyebrows are the core of
//! the support of the generator's `eyebrows` targets: full where a vertex moves with
//! them by ≥ 90 % of the largest displacement, fading to none at 70 % (see
//! [`BROW_CORE`]). The targets move the whole brow ridge and the upper lids with a
//! wide falloff, so their support down to 30 % (the first version) painted a dark
//! band across the forehead and eyes, below where a person's brows are and where
//! dlib then put the brow landmarks. Options per subject: freckles, moles and a beard
//! shadow (see `albedo_sample`). The maps live in the model's face-first UV layout
//! ([`crate::uv_layout`]); the hm08 masks are looked up through each texel's position
//! in the original atlas.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use hifihead_morph::model::region;
use hifihead_morph::pca::thin_svd_gram;
use hifihead_morph::{AlbedoModel, ColourEncoding, RegionMasks, ShapeBasis, UvLabelMap, VertexMask};

use crate::template::HeadTemplate;
use crate::{BuildError, BuildOptions, Result};

/// The 8 UV texture regions (§6.1), label order of the UV map.
pub const TEXTURE_REGIONS: [&str; 8] =
    ["forehead", "eye_right", "eye_left", "nose", "cheek_right", "cheek_left", "mouth", "chin"];

pub(crate) fn sample_gray(img: &hifihead_core::Image<u8>, u: f64, v_obj: f64) -> f32 {
    let (w, h) = img.dims();
    let x = (u * w as f64 - 0.5) as f32;
    let y = ((1.0 - v_obj) * h as f64 - 0.5) as f32;
    let img_f = img.sample_bilinear_u8(x, y);
    img_f / 255.0
}

trait SampleU8 {
    fn sample_bilinear_u8(&self, x: f32, y: f32) -> f32;
}
impl SampleU8 for hifihead_core::Image<u8> {
    fn sample_bilinear_u8(&self, x: f32, y: f32) -> f32 {
        let (w, h) = self.dims();
        let x = x.clamp(0.0, (w - 1) as f32);
        let y = y.clamp(0.0, (h - 1) as f32);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let g = |xx, yy| self.get(xx, yy, 0) as f32;
        (g(x0, y0) * (1.0 - fx) + g(x1, y0) * fx) * (1.0 - fy) + (g(x0, y1) * (1.0 - fx) + g(x1, y1) * fx) * fy
    }
}

fn read_mask(tpl: &HeadTemplate, name: &str) -> Result<hifihead_core::Image<u8>> {
    let p = tpl.paths.texture_mask(name);
    hifihead_core::io::read_gray8(&p).map_err(|source| BuildError::Image { path: p.clone(), source })
}

/// One atlas UV per fine vertex (any of its corners).
fn vertex_atlas_uv(tpl: &HeadTemplate) -> Vec<[f64; 2]> {
    let mut out = vec![[0.0; 2]; tpl.fine_count()];
    for (q, t) in tpl.subdivision.quads.iter().zip(&tpl.subdivision.quad_uvs) {
        for i in 0..4 {
            out[q[i] as usize] = tpl.atlas_uvs[t[i] as usize];
        }
    }
    out
}

/// Head-completion masks A (face), B (back of head), C (intermediate), D (overlap A∩C)
/// on the fine mesh: A from `mpfb_face.jpg`; D = A within 15 mm of A's border;
/// C = outside A within 30 mm of the border, plus D; B = the rest.
pub fn completion_masks(tpl: &HeadTemplate, mean: &[[f32; 3]]) -> Result<Vec<VertexMask>> {
    let face = read_mask(tpl, "face")?;
    let uv = vertex_atlas_uv(tpl);
    let n = mean.len();
    let a: Vec<bool> = uv.iter().map(|p| sample_gray(&face, p[0], p[1]) > 0.5).collect();
    let mut border = Vec::new();
    for q in &tpl.subdivision.quads {
        for i in 0..4 {
            let (x, y) = (q[i] as usize, q[(i + 1) % 4] as usize);
            if a[x] != a[y] {
                border.push(x);
                border.push(y);
            }
        }
    }
    border.sort_unstable();
    border.dedup();
    let dist: Vec<f32> = (0..n)
        .map(|i| {
            border
                .iter()
                .map(|&b| {
                    let (p, q) = (mean[i], mean[b]);
                    (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)
                })
                .fold(f32::INFINITY, f32::min)
                .sqrt()
        })
        .collect();
    let d: Vec<bool> = (0..n).map(|i| a[i] && dist[i] < 0.015).collect();
    let c: Vec<bool> = (0..n).map(|i| (!a[i] && dist[i] < 0.03) || d[i]).collect();
    let b: Vec<bool> = (0..n).map(|i| !a[i] && !c[i]).collect();
    let mk = |name: &str, m: &[bool]| VertexMask {
        name: name.into(),
        weights: m.iter().map(|&x| if x { 1.0 } else { 0.0 }).collect(),
    };
    Ok(vec![mk(region::FACE, &a), mk(region::BACK_HEAD, &b), mk(region::INTERMEDIATE, &c), mk(region::OVERLAP, &d)])
}

/// A texel covered by the head's UVs.
struct Texel {
    index: u32,
    atlas_uv: [f64; 2],
    pos: [f32; 3],
    /// Interpolated per-vertex values: face, nose, mouth, eyes, brows.
    vals: [f32; 5],
}

fn rasterise(tpl: &HeadTemplate, size: usize, mean: &[[f32; 3]], vvals: &[[f32; 5]]) -> Vec<Texel> {
    let tris = tpl.subdivision.triangles();
    let uvt = tpl.subdivision.uv_triangles();
    let mut owner: Vec<Option<(u32, [f32; 3])>> = vec![None; size * size];
    for (ti, t) in uvt.iter().enumerate() {
        let p: Vec<[f32; 2]> = t.iter().map(|&i| tpl.uvs[i as usize]).collect();
        let minx = p.iter().map(|q| q[0]).fold(f32::INFINITY, f32::min);
        let maxx = p.iter().map(|q| q[0]).fold(f32::NEG_INFINITY, f32::max);
        let miny = p.iter().map(|q| q[1]).fold(f32::INFINITY, f32::min);
        let maxy = p.iter().map(|q| q[1]).fold(f32::NEG_INFINITY, f32::max);
        let s = size as f32;
        let x0 = ((minx * s - 0.5).floor().max(0.0)) as usize;
        let x1 = ((maxx * s - 0.5).ceil().min(s - 1.0)) as usize;
        let y0 = ((miny * s - 0.5).floor().max(0.0)) as usize;
        let y1 = ((maxy * s - 0.5).ceil().min(s - 1.0)) as usize;
        let den = (p[1][1] - p[2][1]) * (p[0][0] - p[2][0]) + (p[2][0] - p[1][0]) * (p[0][1] - p[2][1]);
        if den.abs() < 1e-14 {
            continue;
        }
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (u, v) = ((x as f32 + 0.5) / s, (y as f32 + 0.5) / s);
                let l0 = ((p[1][1] - p[2][1]) * (u - p[2][0]) + (p[2][0] - p[1][0]) * (v - p[2][1])) / den;
                let l1 = ((p[2][1] - p[0][1]) * (u - p[2][0]) + (p[0][0] - p[2][0]) * (v - p[2][1])) / den;
                let l2 = 1.0 - l0 - l1;
                if l0 >= -1e-4 && l1 >= -1e-4 && l2 >= -1e-4 {
                    owner[y * size + x] = Some((ti as u32, [l0, l1, l2]));
                }
            }
        }
    }
    owner
        .iter()
        .enumerate()
        .filter_map(|(i, o)| {
            let (ti, w) = (*o)?;
            let t = tris[ti as usize];
            let tu = uvt[ti as usize];
            let mut pos = [0.0f32; 3];
            let mut vals = [0.0f32; 5];
            let mut auv = [0.0f64; 2];
            for j in 0..3 {
                let m = mean[t[j] as usize];
                for a in 0..3 {
                    pos[a] += w[j] * m[a];
                }
                for k in 0..5 {
                    vals[k] += w[j] * vvals[t[j] as usize][k];
                }
                let a = tpl.atlas_uvs[tu[j] as usize];
                auv[0] += w[j] as f64 * a[0];
                auv[1] += w[j] as f64 * a[1];
            }
            Some(Texel { index: i as u32, atlas_uv: auv, pos, vals })
        })
        .collect()
}

fn gauss_field(rng: &mut ChaCha8Rng, count: usize, amp: f64, radius: (f64, f64)) -> Vec<([f32; 3], f32, f32)> {
    (0..count)
        .map(|_| {
            let c = [rng.gen_range(-0.08..0.08f32), rng.gen_range(-0.08..0.1f32), rng.gen_range(0.0..0.12f32)];
            let a = rng.gen_range(-amp..amp) as f32;
            let r = rng.gen_range(radius.0..radius.1) as f32;
            (c, a, r)
        })
        .collect()
}

fn eval_field(f: &[([f32; 3], f32, f32)], p: [f32; 3]) -> f32 {
    f.iter()
        .map(|(c, a, r)| {
            let d2 = (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2);
            a * (-d2 / (2.0 * r * r)).exp()
        })
        .sum()
}

/// Eyebrow mask from the `eyebrows` targets' support `s` (relative to its largest
/// value): `clamp((s − BROW_CORE.0) / BROW_CORE.1, 0, 1)`, i.e. none below 0.7, full
/// from 0.9 — thin arched brows on the brow ridge (looked at on synthetic frames).
const BROW_CORE: (f64, f64) = (0.7, 0.2);

/// What a draw of [`ProceduralAlbedo`] paints beyond the skin, lips, lids, brows and
/// blotches.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AlbedoDraw {
    /// Replaces the melanin drawn from the Fitzpatrick type.
    pub melanin: Option<f32>,
    /// Freckles and moles, when the draw has them.
    pub spots: bool,
    /// The beard shadow, when the draw has one.
    pub beard: bool,
}

/// Melanin per Fitzpatrick type I–VI (relative units of the two-chromophore model).
pub const FITZPATRICK_MELANIN: [f32; 6] = [0.08, 0.3, 0.65, 1.1, 1.9, 2.9];

/// Small pigmented spots (freckles, moles) of one sample, bucketed by 6-mm cells.
struct Spots {
    spots: Vec<([f32; 3], f32, f32)>,
    cells: std::collections::HashMap<[i32; 3], Vec<u32>>,
}

const SPOT_CELL: f32 = 0.006;

impl Spots {
    fn new(spots: Vec<([f32; 3], f32, f32)>) -> Spots {
        let mut cells: std::collections::HashMap<[i32; 3], Vec<u32>> = Default::default();
        for (k, s) in spots.iter().enumerate() {
            cells.entry(s.0.map(|v| (v / SPOT_CELL).floor() as i32)).or_default().push(k as u32);
        }
        Spots { spots, cells }
    }
    /// Extra melanin (relative) at `p`: the sum of the spots' Gaussians.
    fn at(&self, p: [f32; 3]) -> f32 {
        if self.spots.is_empty() {
            return 0.0;
        }
        let c = p.map(|v| (v / SPOT_CELL).floor() as i32);
        let mut sum = 0.0;
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let Some(list) = self.cells.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else { continue };
                    for &k in list {
                        let (q, r, a) = self.spots[k as usize];
                        let d2 = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2);
                        sum += a * (-d2 / (2.0 * r * r)).exp();
                    }
                }
            }
        }
        sum
    }
}

/// One procedural albedo sample (linear RGB per texel); `melanin` replaces the drawn
/// melanin (the draw is still made, so the other draws do not move).
///
/// Per subject: a Fitzpatrick type I–VI (uniform) sets the melanin
/// ([`FITZPATRICK_MELANIN`] × U(0.85, 1.15)); haemoglobin, hair (brow) colour and
/// density, blotches and lip redness as before; and as options, freckles (60–300 on
/// the cheeks and nose; probability 0.6 on types I–II, 0.3 on III, 0.1 above), moles
/// (0–12 anywhere on the face) and a beard shadow (30 %: a grey-blue darkening below
/// the nose and over the jaw, [`ProceduralAlbedo`]'s beard area). The options are
/// always drawn (so the other draws do not move) and painted as `draw` says.
fn albedo_sample(g: &ProceduralAlbedo, seed: u64, index: u64, draw: &AlbedoDraw) -> Vec<f64> {
    let texels = &g.texels;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03) ^ 0xA1BE);
    let fitz = rng.gen_range(0..6usize);
    let m = FITZPATRICK_MELANIN[fitz] * rng.gen_range(0.85..1.15f32);
    let m = draw.melanin.unwrap_or(m);
    let h: f32 = rng.gen_range(0.1..0.4);
    let hair = [rng.gen_range(0.01..0.25f32), 0.0, 0.0];
    let hair = [hair[0], hair[0] * rng.gen_range(0.55..0.8), hair[0] * rng.gen_range(0.3..0.6)];
    let brow_density: f32 = rng.gen_range(0.4..0.9);
    let mel_field = gauss_field(&mut rng, 8, 0.25, (0.01, 0.04));
    let hb_field = gauss_field(&mut rng, 8, 0.35, (0.01, 0.04));
    let lip_red: f32 = rng.gen_range(0.8..1.8);
    let beard: f32 = if rng.gen_bool(0.3) { rng.gen_range(0.3..0.7) } else { 0.0 };
    let beard = if draw.beard { beard } else { 0.0 };
    let p_freckles = [0.6, 0.6, 0.3, 0.1, 0.1, 0.1][fitz];
    let n_freckles = if rng.gen_bool(p_freckles) { rng.gen_range(60..=300) } else { 0 };
    let n_moles = rng.gen_range(0..=12usize);
    let mut spots = Vec::new();
    if draw.spots && !g.face_texels.is_empty() {
        let mut tries = 0;
        while spots.len() < n_freckles && tries < 50 * n_freckles {
            tries += 1;
            let t = &texels[g.face_texels[rng.gen_range(0..g.face_texels.len())] as usize];
            let zone = (cheek_weight(t.pos) + t.vals[1]).min(1.0);
            if rng.gen::<f32>() < zone {
                spots.push((t.pos, rng.gen_range(0.0007..0.0015f32), rng.gen_range(0.3..0.9f32)));
            }
        }
        for _ in 0..n_moles {
            let t = &texels[g.face_texels[rng.gen_range(0..g.face_texels.len())] as usize];
            spots.push((t.pos, rng.gen_range(0.001..0.0025f32), rng.gen_range(1.5..3.0f32)));
        }
    }
    let spots = Spots::new(spots);
    // Extinction per channel (R, G, B), relative units.
    let e_mel = [0.5f32, 0.85, 1.4];
    let e_hb = [0.15f32, 0.9, 0.55];
    let base = [0.92f32, 0.85, 0.78];
    let stubble = [0.55f32, 0.55, 0.6];
    let mut out = Vec::with_capacity(3 * texels.len());
    for (i, t) in texels.iter().enumerate() {
        let [face, nose, _, _, brows] = t.vals;
        let cheek = cheek_weight(t.pos);
        let hh = h * (1.0 + lip_red * g.lips[i] + 0.5 * cheek + 0.3 * nose + eval_field(&hb_field, t.pos)).max(0.05);
        let spot = if face > 0.3 { spots.at(t.pos) } else { 0.0 };
        let mm = m * (1.0 + 0.25 * g.lids[i] + eval_field(&mel_field, t.pos) + spot).max(0.02);
        let brow = (brows * brow_density).clamp(0.0, 1.0);
        let b = beard * g.beard[i];
        for c in 0..3 {
            let skin = base[c] * (-(mm * e_mel[c] + hh * e_hb[c])).exp();
            let skin = skin * (1.0 - b * (1.0 - stubble[c]));
            let v = skin * (1.0 - brow) + hair[c] * brow;
            out.push(v.clamp(0.0, 1.0) as f64);
        }
    }
    out
}

/// The cheek weight at a head-frame point: a Gaussian 2 cm wide at ±3.5 cm.
fn cheek_weight(p: [f32; 3]) -> f32 {
    let dx = p[0].abs() - 0.035;
    let r2 = dx * dx + (p[1] + 0.005).powi(2);
    (-r2 / (2.0 * 0.02f32.powi(2))).exp()
}

fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// The procedural skin generator over the model's UV layout (the population the
/// albedo basis is built from), for drawing single albedos outside that population
/// (`hifihead-synth`: another seed, a chosen melanin).
pub struct ProceduralAlbedo {
    size: usize,
    texels: Vec<Texel>,
    lips: Vec<f32>,
    lids: Vec<f32>,
    /// Where a beard shadow may grow (0–1): the face below the nose and over the jaw,
    /// not on the lips.
    beard: Vec<f32>,
    /// Texels of the face region (where spots are placed).
    face_texels: Vec<u32>,
}

impl ProceduralAlbedo {
    /// The texels of a `size`² UV map of the fine mesh with vertex positions `mean`
    /// and the model's `regions` (nose; eyebrows from the generator's targets; the
    /// lip and eyelid masks of the template).
    pub fn new(tpl: &HeadTemplate, mean: &[[f32; 3]], regions: &RegionMasks, size: usize) -> Result<Self> {
        let n = mean.len();
        let get = |name: &str| regions.get(name).map(|m| m.weights.clone()).unwrap_or_else(|| vec![0.0; n]);
        let (face, nose, mouth, eyes) = (get(region::FACE), get(region::NOSE), get(region::MOUTH), get(region::EYES));
        let brows_c = tpl.generator.family_support("eyebrows");
        let nc = tpl.coarse_count();
        let bmax = brows_c[..nc].iter().copied().fold(0.0, f64::max).max(1e-12);
        let brows_coarse: Vec<[f64; 3]> = brows_c[..nc]
            .iter()
            .map(|&v| [((v / bmax - BROW_CORE.0) / BROW_CORE.1).clamp(0.0, 1.0), 0.0, 0.0])
            .collect();
        let brows: Vec<f32> = tpl.subdivision.op.apply3(&brows_coarse).iter().map(|p| p[0] as f32).collect();
        let vvals: Vec<[f32; 5]> = (0..n).map(|i| [face[i], nose[i], mouth[i], eyes[i], brows[i]]).collect();
        let texels = rasterise(tpl, size, mean, &vvals);
        if texels.is_empty() {
            return Err(BuildError::Invalid("albedo: UV islands cover no texel".into()));
        }
        let lips_img = read_mask(tpl, "lips")?;
        let lids_img = read_mask(tpl, "eyelids")?;
        let lips: Vec<f32> = texels.iter().map(|t| sample_gray(&lips_img, t.atlas_uv[0], t.atlas_uv[1])).collect();
        let lids: Vec<f32> = texels.iter().map(|t| sample_gray(&lids_img, t.atlas_uv[0], t.atlas_uv[1])).collect();
        // The beard area: from 4 mm below the nose's lowest point, down over the chin
        // and jaw to the face region's edge, within ±7 cm of the midline, off the lips.
        let nose_base = (0..n).filter(|&i| nose[i] > 0.5).map(|i| mean[i][1]).fold(f32::INFINITY, f32::min);
        let nose_base = if nose_base.is_finite() { nose_base } else { -0.03 };
        let beard: Vec<f32> = texels
            .iter()
            .zip(&lips)
            .map(|(t, &l)| {
                let below = smoothstep(nose_base - 0.002, nose_base - 0.012, t.pos[1]);
                let side = 1.0 - smoothstep(0.06, 0.075, t.pos[0].abs());
                (below * side * smoothstep(0.2, 0.6, t.vals[0]) * (1.0 - l).clamp(0.0, 1.0)).clamp(0.0, 1.0)
            })
            .collect();
        let face_texels = (0..texels.len() as u32).filter(|&i| texels[i as usize].vals[0] > 0.5).collect();
        Ok(ProceduralAlbedo { size, texels, lips, lids, beard, face_texels })
    }

    /// Sample `index` of population `seed` as a linear-RGB `size`² image (texels the
    /// UVs do not cover are 0): skin, lips, lids, brows and blotches, no spots and no
    /// beard (the synthetic subjects paint their own, and the landmark embedding's
    /// heads want neither); `melanin` (the generator draws it by Fitzpatrick type,
    /// [`FITZPATRICK_MELANIN`]) replaces the drawn one when given.
    pub fn sample(&self, seed: u64, index: u64, melanin: Option<f32>) -> hifihead_core::Image<f32> {
        self.sample_with(seed, index, &AlbedoDraw { melanin, ..Default::default() })
    }

    /// [`Self::sample`] with the options of `draw` (freckles, moles, beard shadow).
    pub fn sample_with(&self, seed: u64, index: u64, draw: &AlbedoDraw) -> hifihead_core::Image<f32> {
        let vals = albedo_sample(self, seed, index, draw);
        let mut img = hifihead_core::Image::new(self.size, self.size, 3, 0.0f32);
        for (t, c) in self.texels.iter().zip(vals.chunks_exact(3)) {
            let (x, y) = (t.index as usize % self.size, t.index as usize / self.size);
            for k in 0..3 {
                img.set(x, y, k, c[k] as f32);
            }
        }
        img
    }
}

/// Builds the procedural albedo basis and the 8-region UV label map.
pub fn build_albedo(
    tpl: &HeadTemplate,
    mean: &[[f32; 3]],
    regions: &RegionMasks,
    opts: &BuildOptions,
) -> Result<(AlbedoModel, UvLabelMap)> {
    let size = opts.albedo_size as usize;
    let n = mean.len();
    let get = |name: &str| regions.get(name).map(|m| m.weights.clone()).unwrap_or_else(|| vec![0.0; n]);
    let (mouth, eyes) = (get(region::MOUTH), get(region::EYES));
    let generator = ProceduralAlbedo::new(tpl, mean, regions, size)?;
    let texels = &generator.texels;
    use rayon::prelude::*;
    // The PCA runs on sRGB-encoded values: melanin darkens multiplicatively, so in
    // linear RGB the population is skewed towards black and the mean − 2σ along the
    // first component leaves the gamut (a saturated dark red); encoded, it is roughly
    // even in lightness and ±2σ stay skin-like (looked at: `examples/look.rs`,
    // `albedo_samples.png`). The fit decodes (`ColourEncoding::Srgb`).
    // Freckles and moles are left out of the basis' population: 64 samples' spots
    // become components of their own, and random draws then show light and dark
    // spots wherever any sample had one (looked at); the photo, not the basis,
    // carries a subject's spots (`texture`'s `full` keeps them).
    let samples: Vec<Vec<f64>> = (0..opts.albedo_samples as u64)
        .into_par_iter()
        .map(|i| {
            let mut v = albedo_sample(&generator, opts.seed, i, &AlbedoDraw { beard: true, ..Default::default() });
            v.iter_mut().for_each(|x| *x = hifihead_core::colour::srgb_from_linear(*x as f32) as f64);
            v
        })
        .collect();
    let d = 3 * texels.len();
    let ns = samples.len();
    let mean_alb: Vec<f64> = (0..d).map(|r| samples.iter().map(|s| s[r]).sum::<f64>() / ns as f64).collect();
    let x = faer::Mat::from_fn(d, ns, |r, c| samples[c][r] - mean_alb[r]);
    drop(samples);
    let (u, s2) = thin_svd_gram(&x, ns.saturating_sub(1));
    drop(x);
    let sigma: Vec<f32> = s2.iter().map(|v| (v / (ns as f64 - 1.0).max(1.0)).sqrt() as f32).collect();
    let comps: Vec<Vec<f32>> = (0..u.ncols()).map(|c| (0..d).map(|r| u.read(r, c) as f32).collect()).collect();
    let refs: Vec<&[f32]> = comps.iter().map(|c| c.as_slice()).collect();
    let basis = ShapeBasis::from_unit_components(d, &refs, sigma)?;
    let albedo = AlbedoModel {
        size: size as u32,
        texels: Some(texels.iter().map(|t| t.index).collect()),
        mean: mean_alb.iter().map(|&v| v as f32).collect::<Vec<f32>>().into(),
        basis,
        encoding: ColourEncoding::Srgb,
        synthetic: true,
        description: format!(
            "SYNTHETIC procedural albedo: {} seeded two-chromophore (melanin/haemoglobin) skin samples over Fitzpatrick types I–VI with lips, eyelids, eyebrows, blotches and optional beard shadow; PCA of sRGB-encoded values; not measured from real people",
            opts.albedo_samples
        ),
    };
    // UV regions.
    let eye_top = (0..n).filter(|&i| eyes[i] > 0.5).map(|i| mean[i][1]).fold(f32::NEG_INFINITY, f32::max);
    let mouth_bottom = (0..n).filter(|&i| mouth[i] > 0.5).map(|i| mean[i][1]).fold(f32::INFINITY, f32::min);
    let mut labels = vec![255u8; size * size];
    for t in texels {
        let [f, no, mo, ey, _] = t.vals;
        let l = if f < 0.5 {
            255
        } else if no > 0.5 {
            3
        } else if mo > 0.5 {
            6
        } else if ey > 0.5 {
            if t.pos[0] > 0.0 {
                2
            } else {
                1
            }
        } else if t.pos[1] > eye_top {
            0
        } else if t.pos[1] < mouth_bottom {
            7
        } else if t.pos[0] > 0.0 {
            5
        } else {
            4
        };
        labels[t.index as usize] = l;
    }
    let uv = UvLabelMap { size: size as u32, labels, names: TEXTURE_REGIONS.iter().map(|s| s.to_string()).collect() };
    Ok((albedo, uv))
}
