//! The default regional pyramid bases (paper §6.1) from a seeded procedural
//! population, labelled synthetic: the procedural skin albedo of [`crate::albedo`]
//! at the fitting size and at the high size, with pores and wrinkles as a height
//! field that gives each sample its tangent-space normal map and darkens its albedo
//! in the pits and creases.
//!
//! * **Pores**: one seeded pore field of the population (blurred white noise, the
//!   deepest quarter as pits, ≈ 1.5 high-resolution texels across), shifted by a few
//!   hundred texels per sample (so each sample's pores are its own) and blended 60/40
//!   with the unshifted field (so the population keeps a mean pore pattern), depth
//!   U(0.5, 1.5) per sample; none on the eyes, ×0.5 on the lips.
//! * **Wrinkles**: an age U(0, 1) per sample sets the depth of forehead lines
//!   (horizontal creases 9–12 mm apart above the brows) and crow's feet (creases
//!   radiating from the outer eye corners), placed on the model's mean head through
//!   each texel's head-frame position; creases darken the albedo by up to 12 %, so
//!   the low-resolution albedo the fit sees carries the wrinkles' depth.
//!
//! Regions: the model's 8 UV texture regions, feathered into one another over 4
//! texels of the label map ([`hifihead_morph::rpb::supports_from_labels`]).
//!
//! **Size.** The high-resolution parts are stored at [`ReflectanceOptions::hi_size`]
//! (1024² by default, upsampled bilinearly to the 2048² output) with 10 components
//! per region in bfloat16: 2048² storage would be 4× the bytes for detail the
//! photographs cannot drive.
//!
//! The file lives beside the model ([`hifihead_morph::rpb::beside_model`]) and is
//! rebuilt when the model's cache key or [`REFLECTANCE_VERSION`] changes
//! ([`ensure_default_reflectance`]); it is not part of the model file, so its
//! version moves without the model's [`crate::BUILDER_VERSION`].

use std::path::{Path, PathBuf};

use hifihead_core::Image;
use hifihead_morph::rpb::{self, RegionalBases, RpbBuildOptions};
use hifihead_morph::{ColourEncoding, MorphableModel};
use hifihead_render::uv::{rasterize_uv, Coverage, UvOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::albedo::ProceduralAlbedo;
use crate::template::HeadTemplate;
use crate::{BuildError, Result};

/// Version of the default regional bases' construction (metadata `reflectance_version`).
pub const REFLECTANCE_VERSION: u32 = 1;

/// Population seed of the regional bases: apart from the albedo basis' (the build
/// seed), the embedding's (2³³) and the synthetic subjects' (2³² + seed).
pub const REFLECTANCE_SEED: u64 = 1 << 34;

/// Options of [`build_default_reflectance`].
#[derive(Clone, Debug, serde::Serialize)]
pub struct ReflectanceOptions {
    pub samples: usize,
    /// Components per region.
    pub components: usize,
    /// Side of the stored high-resolution parts (a multiple of the label map's).
    pub hi_size: u32,
    /// Feathering of the regions, in texels of the label map.
    pub feather_px: usize,
    pub seed: u64,
}

impl ReflectanceOptions {
    /// The default model's: 40 samples, 10 components, high parts at 2 × the label
    /// map's side (1024² for a 512² map).
    pub fn for_model(model: &MorphableModel) -> Self {
        let lo = model.regions.uv.as_ref().map_or(512, |u| u.size);
        let quick = model.metadata.get("quick").and_then(|q| q.as_bool()).unwrap_or(false);
        ReflectanceOptions {
            samples: if quick { 8 } else { 40 },
            components: if quick { 4 } else { 10 },
            hi_size: 2 * lo,
            feather_px: 4,
            seed: REFLECTANCE_SEED,
        }
    }
}

/// A seeded field of pores on an `s × s` map: blurred white noise, the deepest
/// quarter as pits (values ≤ 0, −1 at the deepest).
fn pore_field(s: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x504F_5245);
    let noise: Vec<f32> = (0..s * s).map(|_| rng.gen_range(-1.0f32..1.0)).collect();
    // Two passes of a 3-tap box (≈ 1.5-texel blur), wrapping at the borders.
    let blur = |v: &[f32]| -> Vec<f32> {
        let mut h = vec![0.0f32; s * s];
        for y in 0..s {
            for x in 0..s {
                let (l, r) = ((x + s - 1) % s, (x + 1) % s);
                h[y * s + x] = (v[y * s + l] + v[y * s + x] + v[y * s + r]) / 3.0;
            }
        }
        let mut o = vec![0.0f32; s * s];
        for y in 0..s {
            let (u, d) = ((y + s - 1) % s, (y + 1) % s);
            for x in 0..s {
                o[y * s + x] = (h[u * s + x] + h[y * s + x] + h[d * s + x]) / 3.0;
            }
        }
        o
    };
    let b = blur(&blur(&noise));
    let mut sorted = b.clone();
    let q = sorted.len() / 4;
    let (_, cut, _) = sorted.select_nth_unstable_by(q, f32::total_cmp);
    let cut = *cut;
    let lo = b.iter().copied().fold(f32::INFINITY, f32::min);
    b.iter().map(|&v| if v < cut { -((cut - v) / (cut - lo).max(1e-6)) } else { 0.0 }).collect()
}

/// Texels of the high map: head-frame position, skin weight (0 on the eyes, 0.5 on
/// the lips) and label of the nearest low texel.
struct HiTexels {
    size: usize,
    valid: Vec<bool>,
    pos: Vec<[f32; 3]>,
    skin: Vec<f32>,
}

/// The generator of one sample's triplet.
struct Population {
    lo: ProceduralAlbedo,
    hi: ProceduralAlbedo,
    lo_size: usize,
    tex: HiTexels,
    pores: Vec<f32>,
    brow_y: f32,
    eye_corner: [f32; 2],
    seed: u64,
}

impl Population {
    fn triplet(&self, i: usize) -> rpb::Triplet {
        let s = self.tex.size;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xDE7A);
        let age: f32 = rng.gen_range(0.0..1.0);
        let pore_depth: f32 = rng.gen_range(0.5..1.5);
        let (dx, dy) = (rng.gen_range(64..s.max(65) - 1), rng.gen_range(64..s.max(65) - 1));
        let fh_period: f32 = rng.gen_range(0.009..0.012);
        let fh_phase: f32 = rng.gen_range(0.0..1.0);
        let cf_period: f32 = rng.gen_range(0.25..0.35); // radians between crow's-feet lines
                                                        // Height: pores + wrinkles; crease: the wrinkles' part (for the albedo).
        let mut height = vec![0.0f32; s * s];
        let mut crease = vec![0.0f32; s * s];
        for y in 0..s {
            for x in 0..s {
                let k = y * s + x;
                if !self.tex.valid[k] {
                    continue;
                }
                let own = self.pores[((y + dy) % s) * s + (x + dx) % s];
                let pore = pore_depth * (0.6 * self.pores[k] + 0.4 * own);
                let p = self.tex.pos[k];
                let mut w = 0.0f32;
                // Forehead lines above the brows, fading over 1 cm above them and 5 cm up.
                let above = p[1] - self.brow_y;
                if above > 0.0 && p[2] > 0.0 {
                    let env = (above / 0.01).min(1.0)
                        * (1.0 - (above / 0.05)).clamp(0.0, 1.0)
                        * (1.0 - (p[0].abs() / 0.05)).clamp(0.0, 1.0);
                    let c = (std::f32::consts::TAU * (above / fh_period + fh_phase)).cos().max(0.0).powi(6);
                    w -= env * c;
                }
                // Crow's feet: lines radiating from the outer eye corners, 0.5–2.5 cm out.
                let (ex, ey) = (p[0].abs() - self.eye_corner[0], p[1] - self.eye_corner[1]);
                let r = (ex * ex + ey * ey).sqrt();
                if ex > 0.0 && r > 0.005 && r < 0.025 {
                    let ang = ey.atan2(ex);
                    if ang.abs() < 0.9 {
                        let env = ((r - 0.005) / 0.005).min(1.0) * (1.0 - (r - 0.005) / 0.02) * (1.0 - ang.abs() / 0.9);
                        let c = (std::f32::consts::TAU * ang / cf_period).cos().max(0.0).powi(8);
                        w -= 0.7 * env * c;
                    }
                }
                let skin = self.tex.skin[k];
                height[k] = skin * (0.35 * pore + age * w);
                crease[k] = skin * age * w;
            }
        }
        // Albedo: the procedural skin darkened in the pits (3 %) and creases (12 %).
        let mut a_hi = self.hi.sample(self.seed, i as u64, None);
        for (k, px) in a_hi.data_mut().chunks_mut(3).enumerate() {
            let f = 1.0 + 0.03 * (height[k] - crease[k]) + 0.12 * crease[k];
            px.iter_mut().for_each(|v| *v = (*v * f).clamp(0.0, 1.0));
        }
        let mut a_lo = self.lo.sample(self.seed, i as u64, None);
        let f = s / self.lo_size;
        for (k, px) in a_lo.data_mut().chunks_mut(3).enumerate() {
            let (x, y) = (k % self.lo_size, k / self.lo_size);
            let mut m = 0.0;
            for yy in 0..f {
                for xx in 0..f {
                    m += crease[(y * f + yy) * s + x * f + xx];
                }
            }
            let fac = 1.0 + 0.12 * m / (f * f) as f32;
            px.iter_mut().for_each(|v| *v = (*v * fac).clamp(0.0, 1.0));
        }
        // Tangent-space normal from the height's slopes (+X along +u, +Y up the image).
        let slope = 0.6f32;
        let mut normal = Image::new(s, s, 3, 0.0f32);
        for y in 0..s {
            for x in 0..s {
                let k = y * s + x;
                let h = |xx: usize, yy: usize| {
                    let j = yy * s + xx;
                    if self.tex.valid[j] {
                        height[j]
                    } else {
                        height[k]
                    }
                };
                let gx = (h((x + 1).min(s - 1), y) - h(x.saturating_sub(1), y)) * 0.5;
                let gy = (h(x, (y + 1).min(s - 1)) - h(x, y.saturating_sub(1))) * 0.5;
                let v = [-slope * gx, slope * gy, 1.0];
                let l = (v[0] * v[0] + v[1] * v[1] + 1.0).sqrt();
                normal.pixel_mut(x, y).copy_from_slice(&[v[0] / l, v[1] / l, v[2] / l]);
            }
        }
        [a_lo, a_hi, normal]
    }
}

/// Builds the default regional bases of `model` (module docs); `progress(done, total)`
/// after each sample.
pub fn build_default_reflectance(
    tpl: &HeadTemplate,
    model: &MorphableModel,
    opts: &ReflectanceOptions,
    mut progress: impl FnMut(usize, usize),
) -> Result<RegionalBases> {
    let labels = model
        .regions
        .uv
        .as_ref()
        .ok_or_else(|| BuildError::Invalid("regional bases: the model has no UV texture regions".into()))?;
    let lo_size = labels.size as usize;
    let hs = opts.hi_size as usize;
    let mesh = model.to_trimesh(&model.mean);
    let uv = rasterize_uv(&mesh, hs, hs, &UvOptions { dilate_px: 0 })
        .map_err(|e| BuildError::Invalid(format!("regional bases: UV rasterisation: {e}")))?;
    let valid: Vec<bool> = uv.coverage.data().iter().map(|&c| c == Coverage::Inside as u8).collect();
    let pos: Vec<[f32; 3]> = uv.position.data().chunks(3).map(|p| [p[0], p[1], p[2]]).collect();
    let n = model.vertex_count();
    let vmask = |name: &str| model.regions.get(name).map(|m| m.weights.clone()).filter(|w| w.len() == n);
    let eyes = vmask(hifihead_morph::model::region::EYES).unwrap_or_else(|| vec![0.0; n]);
    let mouth = vmask(hifihead_morph::model::region::MOUTH).unwrap_or_else(|| vec![0.0; n]);
    // Per-texel skin weight through the barycentrics of each texel's triangle.
    let skin: Vec<f32> = (0..hs * hs)
        .map(|k| {
            let t = uv.triangle.data()[k];
            if !valid[k] || t as usize >= mesh.triangles.len() {
                return 0.0;
            }
            let tri = mesh.triangles[t as usize];
            let b = &uv.barycentrics.data()[3 * k..3 * k + 3];
            (0..3)
                .map(|j| {
                    let v = tri[j] as usize;
                    b[j] * (1.0 - eyes[v].clamp(0.0, 1.0)) * (1.0 - 0.5 * mouth[v].clamp(0.0, 1.0))
                })
                .sum::<f32>()
                .clamp(0.0, 1.0)
        })
        .collect();
    // Anatomy on the mean head: top of the eye region (the brows sit above it) and the
    // outer eye corner (the eye region's most lateral point, at its height).
    let (mut brow_y, mut corner) = (f32::NEG_INFINITY, [0.0f32; 2]);
    for (i, p) in model.mean.iter().enumerate() {
        if eyes[i] > 0.5 {
            brow_y = brow_y.max(p[1]);
            if p[0].abs() > corner[0] {
                corner = [p[0].abs(), p[1]];
            }
        }
    }
    if !brow_y.is_finite() {
        brow_y = 0.03;
        corner = [0.045, 0.02];
    }
    let pop = Population {
        lo: ProceduralAlbedo::new(tpl, &model.mean, &model.regions, lo_size)?,
        hi: ProceduralAlbedo::new(tpl, &model.mean, &model.regions, hs)?,
        lo_size,
        tex: HiTexels { size: hs, valid: valid.clone(), pos, skin },
        pores: pore_field(hs, opts.seed),
        brow_y: brow_y + 0.012,
        eye_corner: corner,
        seed: opts.seed,
    };
    let supports = rpb::supports_from_labels(labels, opts.hi_size, opts.feather_px, Some(&valid))?;
    let ropts = RpbBuildOptions {
        max_components: opts.components,
        part_weights: [1.0, 1.0, 1.0],
        encoding: ColourEncoding::Linear,
        synthetic: true,
        description: format!(
            "SYNTHETIC regional pyramid bases: {} seeded procedural skins (two-chromophore albedo with lips, lids, brows, blotches; pores and forehead/crow's-feet wrinkles as normal detail), PCA per UV region; not measured from real people",
            opts.samples
        ),
    };
    let total = opts.samples;
    let mut rb = rpb::build_regional(&supports, total, |i| Ok(pop.triplet(i)), &ropts, |i| progress(i + 1, total))?;
    rb.metadata = serde_json::json!({
        "reflectance_version": REFLECTANCE_VERSION,
        "model_cache_key": model.metadata.get("cache_key").cloned().unwrap_or_default(),
        "options": opts,
        "population": "hifihead_builder::reflectance (seeded procedural skin + pores + wrinkles)",
    });
    Ok(rb)
}

/// Whether bases with `metadata` were built by this code for the model of `cache_key`.
fn is_current(metadata: &serde_json::Value, cache_key: &serde_json::Value) -> bool {
    metadata.get("reflectance_version").and_then(|v| v.as_u64()) == Some(REFLECTANCE_VERSION as u64)
        && metadata.get("model_cache_key") == Some(cache_key)
}

/// The default regional bases of the model at `model_path`, built beside it unless a
/// current file is there already ([`is_current`]: same model cache key and
/// [`REFLECTANCE_VERSION`]); returns the path. Models without a cache key (imported,
/// built from meshes) get none built: `hifihead model build-reflectance` makes them.
pub fn ensure_default_reflectance(
    store: &hifihead_assets::AssetStore,
    model_path: &Path,
    progress: impl FnMut(usize, usize),
) -> Result<Option<PathBuf>> {
    let path = rpb::beside_model(model_path);
    // Memory-mapped without the checksum pass: only the key is read unless a build follows.
    let model = MorphableModel::load_with(model_path, hifihead_morph::LoadOptions { verify_checksums: false })?;
    let Some(key) = model.metadata.get("cache_key").cloned() else {
        return Ok(path.is_file().then_some(path));
    };
    // The header alone (a cached setup stays fast); `build` checks the tensors on load.
    if path.is_file() && RegionalBases::read_metadata(&path).is_ok_and(|m| is_current(&m, &key)) {
        return Ok(Some(path));
    }
    let anny =
        store.anny_data().map_err(|source| BuildError::Assets { what: "regional bases", source: Box::new(source) })?;
    let tpl = HeadTemplate::load(&anny)?;
    let rb = build_default_reflectance(&tpl, &model, &ReflectanceOptions::for_model(&model), progress)?;
    rb.save(&path)?;
    Ok(Some(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pores_are_a_quarter_of_the_map_and_seeded() {
        let a = pore_field(64, 1);
        let b = pore_field(64, 1);
        let c = pore_field(64, 2);
        assert_eq!(a, b);
        assert_ne!(a, c);
        let pits = a.iter().filter(|&&v| v < 0.0).count();
        assert!((pits as f64 / a.len() as f64 - 0.25).abs() < 0.01, "{pits}");
        assert!(a.iter().all(|&v| (-1.0..=0.0).contains(&v)));
    }
}
