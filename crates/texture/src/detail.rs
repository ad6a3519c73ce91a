//! The procedural detail layer (the default of paper §6.3 until trained refinement
//! networks are supplied, [`crate::detail_net`]): **procedural, not learned, not
//! measured**. A seeded height field of pores and fine wrinkles over the UV square,
//! weighted by a skin mask (none on the eyes, weaker on the lips), converted to a
//! tangent-space normal map and, faintly, to an albedo modulation (pores a little
//! darker); eyebrow strands along the fitted brows join it when their place is known
//! ([`crate::brows`], [`DetailOptions::brows`]).
//!
//! * pores: white noise blurred to ≈ 3 texels at 2048² (a 0.4 mm pore at the face's
//!   7.6 texels/mm in the default model's face-first layout), of which only the
//!   deepest quarter are kept as pits, plus a fainter fine roughness;
//! * fine wrinkles: noise stretched 12× (24 texels, 3 mm on the face) along the UV axis that the head's lateral
//!   (x) direction maps to (horizontal lines on the forehead, under the eyes and on
//!   the cheeks, whatever way the layout turns the face: [`lateral_uv_axis`]).
//!
//! The normal map is in tangent space with +X along +u and +Y towards the top of the
//! image (glTF, MikkTSpace fed with v up: `hifihead_export::tangent`), stored as
//! `(n + 1) / 2`: the height field `h(x, y)` (texels) gives `n ∝ (−s ∂h/∂x, s ∂h/∂y, 1)`
//! (∂/∂y is down the image, so +Y = −∂/∂y).

use rayon::prelude::*;

use hifihead_core::{Image, SplitMix64};

use crate::pyramid::{box_columns, box_row};

/// Options of the procedural layer.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct DetailOptions {
    /// Run the procedural layer (`full`); off when trained detail networks
    /// ([`crate::detail_net`]) refine the maps instead.
    pub procedural: bool,
    /// Where the fitted brows lie in the UV layout: eyebrow strands ([`crate::brows`])
    /// are drawn along them when set.
    pub brows: Option<crate::brows::BrowGuide>,
    pub brow: crate::brows::BrowOptions,
    pub seed: u64,
    /// Slope scale of the normal map (tangent of the tilt for a unit height step per texel).
    pub normal_strength: f32,
    /// Relative albedo darkening at a unit pore depth (0, the default: albedo untouched).
    pub albedo_strength: f32,
    /// Weight of the wrinkle layer against the pores.
    pub wrinkles: f32,
}

impl Default for DetailOptions {
    fn default() -> Self {
        DetailOptions {
            procedural: true,
            brows: None,
            brow: crate::brows::BrowOptions::default(),
            seed: 0x5eed_d37a,
            // 0.25 for the 1-texel pores of the old layout; the pores are twice as wide
            // in texels now (same tilt, twice the depth in texels).
            normal_strength: 0.5,
            // Off: a pore is a shading feature (the normal map carries it), and noise
            // uncorrelated with the subject's own skin only adds error to the albedo
            // (measured: 0.03 cost 0.01–0.06 dB of albedo PSNR on each of five
            // synthetic captures, DESIGN §7b).
            albedo_strength: 0.0,
            wrinkles: 0.5,
        }
    }
}

/// Blurred white noise of `w × h`, blurred `rx × ry` (two box passes), with the
/// `(mean, 1/std)` that make it zero-mean and unit-variance: `(v − mean) · inv`
/// (applied by the caller, in the pass that reads it).
fn blurred_noise(w: usize, h: usize, seed: u64, rx: usize, ry: usize) -> Noise {
    // One generator per row (seed ⊕ row), so rows fill in parallel and deterministically;
    // each row is drawn and blurred horizontally in one go.
    let mut rows = Image::new(w, h, 1, 0.0f32);
    rows.data_mut().par_chunks_mut(w.max(1)).enumerate().for_each_init(
        || (vec![0.0f32; w], vec![0.0f64; 1]),
        |(buf, acc), (y, row)| {
            let mut rng = SplitMix64::new(seed ^ (y as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
            for v in buf.iter_mut() {
                *v = (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0;
            }
            box_row(buf, row, 1, rx, acc);
            buf.copy_from_slice(row);
            box_row(buf, row, 1, rx, acc);
        },
    );
    let b = box_columns(&box_columns(&rows, ry), ry);
    let n = b.data().len().max(1) as f64;
    // Row sums of v and v² in parallel, added in row order (the same result on any
    // thread count).
    let per_row: Vec<(f64, f64)> = b
        .data()
        .par_chunks(w.max(1))
        .map(|r| r.iter().fold((0.0, 0.0), |(s, q), &v| (s + v as f64, q + (v as f64) * (v as f64))))
        .collect();
    let (sum, sq) = per_row.iter().fold((0.0, 0.0), |(s, q), &(a, b)| (s + a, q + b));
    let mean = sum / n;
    let var = (sq / n - mean * mean).max(0.0);
    let inv = if var > 0.0 { 1.0 / var.sqrt() } else { 0.0 };
    Noise { raw: b, mean, inv }
}

/// [`blurred_noise`]'s field and its normalisation.
struct Noise {
    raw: Image<f32>,
    mean: f64,
    inv: f64,
}

impl Noise {
    /// The zero-mean, unit-variance value at index `k`.
    #[inline]
    fn at(&self, k: usize) -> f32 {
        ((self.raw.data()[k] as f64 - self.mean) * self.inv) as f32
    }
}

/// The height field (texel units, ≤ 0 in pits) of `size²`, times `skin` (1 channel,
/// the same size; 0 = no detail).
/// `lateral_along_u`: the head's x axis runs along u in the face (else along v).
pub fn height_field(size: usize, skin: &Image<f32>, lateral_along_u: bool, opts: &DetailOptions) -> Image<f32> {
    let pores = blurred_noise(size, size, opts.seed, 2, 2);
    // Stretched along x; transposed when the lateral axis is v (the box blur's
    // horizontal pass is the cheap one).
    let mut wrinkles = blurred_noise(size, size, opts.seed.wrapping_add(1), 24, 2);
    if !lateral_along_u {
        let src = wrinkles.raw.clone();
        wrinkles.raw.data_mut().par_chunks_mut(size).enumerate().for_each(|(y, row)| {
            for (x, v) in row.iter_mut().enumerate() {
                *v = src.data()[x * size + y];
            }
        });
    }
    let mut h = Image::new(size, size, 1, 0.0f32);
    let wr = opts.wrinkles;
    // The pits' mean depth (of the unit-variance noise above 0.7: E[(p − 0.7)⁺] for a
    // standard normal ≈ 0.1429), taken out so that the field, and the albedo modulation
    // it drives, has zero mean: the detail adds texture, not a tone shift.
    const PIT_MEAN: f32 = 0.1429 * 1.5;
    h.data_mut().par_iter_mut().enumerate().for_each(|(k, v)| {
        let p = pores.at(k);
        let pit = -(p - 0.7).max(0.0) * 1.5 + PIT_MEAN;
        let rough = 0.15 * p;
        *v = skin.data().get(k).copied().unwrap_or(0.0) * (pit + rough + wr * 0.6 * wrinkles.at(k));
    });
    h
}

/// Whether the head frame's lateral axis (x) maps mostly to u (rather than v) over the
/// triangles whose three vertices have `weight > 0.5`: Σ over their edges of the share
/// of the edge along x times its squared u and v extents.
pub fn lateral_uv_axis(mesh: &hifihead_core::TriMesh, weight: &[f32]) -> bool {
    let (mut su, mut sv) = (0.0f64, 0.0f64);
    for (t, ut) in mesh.triangles.iter().zip(&mesh.uv_triangles) {
        if !t.iter().all(|&v| weight.get(v as usize).is_some_and(|&w| w > 0.5)) {
            continue;
        }
        for k in 0..3 {
            let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
            let (ua, ub) = (ut[k] as usize, ut[(k + 1) % 3] as usize);
            let (Some(pa), Some(pb), Some(qa), Some(qb)) =
                (mesh.positions.get(a), mesh.positions.get(b), mesh.uvs.get(ua), mesh.uvs.get(ub))
            else {
                continue;
            };
            let d = [pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2]].map(|v| v as f64);
            let len2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            if len2 <= 0.0 {
                continue;
            }
            let share = d[0] * d[0] / len2;
            su += share * ((qb[0] - qa[0]) as f64).powi(2);
            sv += share * ((qb[1] - qa[1]) as f64).powi(2);
        }
    }
    su >= sv
}

/// Tangent-space normal map (stored values `(n + 1) / 2`, 3 channels) of a height field.
pub fn normal_map(height: &Image<f32>, strength: f32) -> Image<f32> {
    let (w, hh) = height.dims();
    let mut out = Image::new(w, hh, 3, 0.0f32);
    out.data_mut().par_chunks_mut(w * 3).enumerate().for_each(|(y, row)| {
        let ym = y.saturating_sub(1);
        let yp = (y + 1).min(hh - 1);
        for x in 0..w {
            let xm = x.saturating_sub(1);
            let xp = (x + 1).min(w - 1);
            let dx = (height.get(xp, y, 0) - height.get(xm, y, 0)) / (xp - xm).max(1) as f32;
            let dy = (height.get(x, yp, 0) - height.get(x, ym, 0)) / (yp - ym).max(1) as f32;
            let n = [-strength * dx, strength * dy, 1.0];
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            for c in 0..3 {
                row[x * 3 + c] = 0.5 * (n[c] / l) + 0.5;
            }
        }
    });
    out
}

/// The flat normal map (no detail): every texel `(0.5, 0.5, 1)`.
pub fn flat_normal_map(size: usize) -> Image<f32> {
    let mut out = Image::new(size, size, 3, 0.5f32);
    for px in out.data_mut().chunks_mut(3) {
        px[2] = 1.0;
    }
    out
}

/// Modulates `albedo` (linear, 3 channels, `height`'s size) by `1 + strength · h`:
/// darker in the pits of `height`, zero mean over the skin.
pub fn modulate_albedo(albedo: &mut Image<f32>, height: &Image<f32>, strength: f32) {
    if strength == 0.0 {
        return;
    }
    albedo.data_mut().par_chunks_mut(3).zip(height.data().par_iter()).for_each(|(px, &hv)| {
        let f = (1.0 + strength * hv).clamp(0.5, 1.5);
        for v in px {
            *v *= f;
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lateral_axis_follows_the_layout() {
        // head_like: u runs around the head (longitude), so x (lateral) maps to u.
        let m = hifihead_render::shapes::head_like(24, 32);
        let front: Vec<f32> = m.positions.iter().map(|p| if p[2] > 0.03 { 1.0 } else { 0.0 }).collect();
        assert!(lateral_uv_axis(&m, &front));
        // The same head with u and v swapped: x maps to v.
        let mut t = m.clone();
        for uv in &mut t.uvs {
            *uv = [uv[1], uv[0]];
        }
        assert!(!lateral_uv_axis(&t, &front));
    }

    #[test]
    fn normal_map_of_a_slope_tilts_against_the_gradient() {
        // h grows to the right (+u) and towards the bottom of the image.
        let (w, h) = (16, 16);
        let mut hf = Image::new(w, h, 1, 0.0f32);
        for y in 0..h {
            for x in 0..w {
                hf.set(x, y, 0, 0.2 * x as f32 + 0.1 * y as f32);
            }
        }
        let n = normal_map(&hf, 1.0);
        let px = n.pixel(8, 8);
        let v = [px[0] * 2.0 - 1.0, px[1] * 2.0 - 1.0, px[2] * 2.0 - 1.0];
        // Rising to +X: the normal leans to −X; rising downwards (−Y): it leans to +Y.
        assert!(v[0] < -0.1 && v[1] > 0.05 && v[2] > 0.9, "{v:?}");
        let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        assert!((l - 1.0).abs() < 0.01);
        // Flat: straight up.
        let f = normal_map(&Image::new(8, 8, 1, 0.3f32), 1.0);
        assert!(f.data().chunks(3).all(|p| p == [0.5, 0.5, 1.0]));
    }

    #[test]
    fn height_field_is_seeded_and_follows_the_skin_mask() {
        let size = 64;
        let mut skin = Image::new(size, size, 1, 1.0f32);
        for y in 0..size {
            for x in 0..size / 2 {
                skin.set(x, y, 0, 0.0);
            }
        }
        let o = DetailOptions::default();
        let a = height_field(size, &skin, true, &o);
        let b = height_field(size, &skin, true, &o);
        assert_eq!(a.data(), b.data());
        let c = height_field(size, &skin, true, &DetailOptions { seed: 7, ..o });
        assert_ne!(a.data(), c.data());
        for y in 0..size {
            assert_eq!(a.get(3, y, 0), 0.0);
        }
        let right: Vec<f32> =
            (0..size).flat_map(|y| (size / 2..size).map(move |x| (x, y))).map(|(x, y)| a.get(x, y, 0)).collect();
        let var = right.iter().map(|v| v * v).sum::<f32>() / right.len() as f32;
        assert!(var > 0.01, "{var}");
        assert!(right.iter().any(|&v| v < -0.2), "pits exist");
        // Zero mean over the skin (the albedo modulation is not a tone shift).
        let mean = right.iter().sum::<f32>() / right.len() as f32;
        assert!(mean.abs() < 0.05, "mean {mean}");
    }
}
