//! # hifihead-texture
//!
//! The reflectance stage (paper §6) as far as it is built: from the fitted head, its
//! per-view poses and SH light and the selected photographs, the **2048² albedo and
//! tangent-space normal maps** of the avatar.
//!
//! 1. **Delit unwrap** ([`unwrap`]): each view is unwrapped into the model's UV layout
//!    (at [`TextureOptions::unwrap_size`], 1024² by default, where the photographs'
//!    resolution runs out), divided by the fitted shading, weighted by view angle,
//!    shading, image border, the model's (feathered) face region and the photo's
//!    skin mask (less the eye openings, [`unwrap::clear_eye_openings`]).
//! 2. **Blending** ([`blend`]): multi-band Laplacian-pyramid blending of the views into
//!    `I_init` and a confidence map (the sum of the weights; 0 where unseen); `full`
//!    blends at half the unwrap side (512², the paper's `I_init`).
//! 3. **Regional fit** ([`regional`], §6.2), when the model has regional pyramid
//!    bases ([`TextureInputs::regional`]): their 512² albedo part fitted to `I_init`,
//!    the coefficients applied to their high-resolution albedo and normal parts.
//! 4. **Final maps** ([`build_maps`]), by [`TextureMethod`]:
//!    * `full` — the model albedo at the fitted coefficients, its tone kept unless
//!      every view shows otherwise (the caller may first set its lightness by
//!      [`tone`]), plus, where the photos saw
//!      the face (by the feathered confidence), the fine detail the views agree on: a
//!      per-texel consensus of the per-view residuals, its finest Laplacian band(s)
//!      shrunk by a garrote ([`TextureOptions::residual_bands`]), and its low band
//!      where all views show it beyond what light explains, with its middle band as far
//!      as the low band took ([`low_band`]); plus the procedural
//!      detail layer ([`detail`]) with eyebrow hairs as dark as the photographed
//!      brows ([`brows`]); the regional fit replaces the model albedo as the
//!      background only with [`TextureOptions::regional_background`] (off: it
//!      measured lower);
//!    * `unwrap-only` — `I_init` with its holes filled by pull-push (no model);
//!    * `fit-only` — the model albedo at the fitted coefficients (the baseline);
//!    * `regional` — the regional fit alone where its regions hold texels, the model
//!      albedo elsewhere.
//!
//!    Both maps are resized to [`TextureOptions::output_size`] (2048²).
//! 5. **Normal map**: tangent space in the MikkTSpace convention (+X along +u, +Y to
//!    the top of the image; `hifihead_export::tangent` writes the matching tangents):
//!    the regional fit's (`full`, `regional`) with the procedural height field of
//!    pores and fine wrinkles on top (`full`); flat for `unwrap-only` and `fit-only`.
//!
//! The maps live in the model's UV layout: the default model's is face-first (the face
//! 58 % of the square, 7.6 texels/mm at 2048², `hifihead_builder::uv_layout`). The
//! detail networks of §6.3 are [`detail_net`] (trained by `hifihead train-detail`; none
//! ships trained, so the procedural layer, with [`brows`], is the default).
//!
//! ```
//! use hifihead_core::{sh, Camera, Image, Pose};
//! use hifihead_render::shapes;
//! use hifihead_texture::{build_maps, TextureInputs, TextureMethod, TextureOptions, ViewInput};
//! let mesh = shapes::head_like(24, 32);
//! let colour = Image::new(64, 64, 3, 0.4f32);
//! let camera = Camera::new(150.0, 150.0, 31.5, 31.5, 64, 64);
//! let view = ViewInput { name: "front", colour: &colour, camera,
//!     camera_from_head: Pose::from_translation([0.0, 0.0, 0.5]), sh: sh::ambient(1.0), mask: None };
//! let face = vec![1.0f32; mesh.positions.len()];
//! let inputs = TextureInputs { mesh: &mesh, views: &[view], face: &face, eyes: None, mouth: None, model_albedo: None, regional: None };
//! let opts = TextureOptions { method: TextureMethod::UnwrapOnly, unwrap_size: 64, output_size: 128, ..Default::default() };
//! let maps = build_maps(&inputs, &opts).unwrap();
//! assert_eq!(maps.albedo.dims(), (128, 128));
//! assert!((maps.albedo.get(64, 64, 0) - 0.4).abs() < 0.02); // a grey photo under white light
//! ```

#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod blend;
pub mod brows;
pub mod detail;
pub mod detail_net;
pub mod low_band;
pub mod pyramid;
pub mod regional;
pub mod tone;
pub mod unwrap;

use std::time::Instant;

use hifihead_core::{Image, TriMesh};
use hifihead_morph::rpb::{Part, RegionalBases};
use hifihead_render::preview::{vertex_occlusion, PreviewMaterial, PreviewMesh};
use hifihead_render::uv::{rasterize_uv, Coverage, UvOptions};
use rayon::prelude::*;
use serde::Serialize;

pub use blend::{blend_views, Blended};
pub use detail::DetailOptions;
pub use regional::{fit_regional, RegionalFit, RegionalFitOptions, RegionalFitReport};
pub use unwrap::{unwrap_view, UnwrapOptions, ViewInput, ViewUnwrap};

/// An error of the texture stage, by cause.
#[derive(Debug, thiserror::Error)]
pub enum TextureError {
    /// Inputs that do not fit together (sizes, missing UVs, no views).
    #[error("texture: {0}")]
    Input(String),
    /// The method needs the model's albedo and the model has none.
    #[error("texture: --texture {0} needs the model's albedo basis, and the model has none")]
    NoModelAlbedo(&'static str),
    /// The method needs regional pyramid bases and the model has none beside it.
    #[error("texture: --texture {0} needs the model's regional pyramid bases (`hifihead model build-reflectance`), and there are none")]
    NoRegionalBases(&'static str),
    /// Rasterising the UV layout or a view failed.
    #[error("texture: {0}")]
    Render(#[from] hifihead_render::RenderError),
}

pub type Result<T, E = TextureError> = std::result::Result<T, E>;

/// How the albedo is made (`hifihead build --texture`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TextureMethod {
    /// Delit unwrap where observed, tone-matched model albedo elsewhere, detail layer.
    #[default]
    Full,
    /// The delit unwrap alone, holes filled by pull-push.
    UnwrapOnly,
    /// The model albedo at the fitted coefficients.
    FitOnly,
    /// The regional fit alone (§6.2): the regional pyramid bases fitted to `I_init`
    /// where they hold texels, the model albedo elsewhere; their normal map.
    Regional,
}

impl TextureMethod {
    pub const NAMES: [&'static str; 4] = ["full", "unwrap-only", "fit-only", "regional"];

    pub fn parse(s: &str) -> std::result::Result<Self, String> {
        match s.trim() {
            "full" => Ok(TextureMethod::Full),
            "unwrap-only" => Ok(TextureMethod::UnwrapOnly),
            "fit-only" => Ok(TextureMethod::FitOnly),
            "regional" => Ok(TextureMethod::Regional),
            other => Err(format!("--texture: unknown method {other:?}: use one of {}", Self::NAMES.join(", "))),
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            TextureMethod::Full => "full",
            TextureMethod::UnwrapOnly => "unwrap-only",
            TextureMethod::FitOnly => "fit-only",
            TextureMethod::Regional => "regional",
        }
    }

    fn unwraps(&self) -> bool {
        !matches!(self, TextureMethod::FitOnly)
    }
}

impl Serialize for TextureMethod {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

/// What the stage reads.
#[derive(Clone, Copy, Debug)]
pub struct TextureInputs<'a> {
    /// The fitted head in the head frame, with the model's UVs.
    pub mesh: &'a TriMesh,
    pub views: &'a [ViewInput<'a>],
    /// Per-vertex weight of the region the photographs may texture (the model's face).
    pub face: &'a [f32],
    /// Per-vertex eye region (no skin detail there), if the model has one.
    pub eyes: Option<&'a [f32]>,
    /// Per-vertex mouth region (weaker skin detail on the lips), if the model has one.
    pub mouth: Option<&'a [f32]>,
    /// The model albedo at the fitted coefficients (linear, any square size).
    pub model_albedo: Option<&'a Image<f32>>,
    /// The regional pyramid bases of the model's UV layout (§6.1), if it has them:
    /// `full` and `regional` fit them to `I_init` (§6.2).
    pub regional: Option<&'a RegionalBases>,
}

/// Options of [`build_maps`].
#[derive(Clone, Copy, Debug, Serialize)]
pub struct TextureOptions {
    pub method: TextureMethod,
    /// Side of `I_init` and the confidence map.
    pub unwrap_size: usize,
    /// Side of the albedo and normal maps.
    pub output_size: usize,
    /// Levels of the blending pyramid.
    pub levels: usize,
    /// Rings of vertex smoothing that feather the face region.
    pub region_feather_rings: usize,
    /// Confidence at which the photo colour fully replaces the model (`full`).
    pub confidence_full: f32,
    /// Garrote threshold of the photo − model residual, in robust noise σ per band (`full`).
    pub shrink_sigmas: f32,
    /// How many of the residual's finest Laplacian bands `full` keeps. At the 1024²
    /// unwrap of the default layout band 0 holds features up to ≈ 0.5 mm on the face
    /// (freckles, the lip border's edge), 3 bands up to ≈ 2 mm (moles); 1 measured
    /// best (DESIGN §7b): the fit's correspondence slides 2.6–6 mm along the surface,
    /// so a larger photographed feature lands off its place.
    pub residual_bands: usize,
    /// A view votes in the residual's consensus where its weight is at least this
    /// fraction of the best view's (`full`).
    pub consensus_ratio: f32,
    pub unwrap: UnwrapOptions,
    pub detail: DetailOptions,
    /// The regional fit's weights (`full`, `regional`).
    pub regional: RegionalFitOptions,
    /// Whether `full` takes the regional fit as the background of its albedo (instead
    /// of the model albedo at the fitted coefficients). Off: measured 0.1–0.5 dB lower
    /// albedo PSNR on synthetic captures (DESIGN §7b); `full` still takes the fit's
    /// normal map and, when the bases are stored finer than the unwrap, their fine band.
    pub regional_background: bool,
    /// `full` takes the photos' low band where the views agree on it beyond what light
    /// explains ([`low_band`]); `None`: the model's low band everywhere.
    pub low_band: Option<low_band::LowBandOptions>,
}

impl Default for TextureOptions {
    fn default() -> Self {
        TextureOptions {
            method: TextureMethod::Full,
            unwrap_size: 1024,
            output_size: 2048,
            levels: 6,
            region_feather_rings: 4,
            confidence_full: 0.3,
            shrink_sigmas: 3.0,
            residual_bands: 1,
            consensus_ratio: 0.25,
            unwrap: UnwrapOptions::default(),
            detail: DetailOptions::default(),
            regional: RegionalFitOptions::default(),
            regional_background: false,
            low_band: Some(low_band::LowBandOptions::default()),
        }
    }
}

/// One view's share of the unwrap.
#[derive(Clone, Debug, Serialize)]
pub struct ViewCoverage {
    pub name: String,
    /// Fraction of the face region's texels this view contributes to (weight > 0).
    pub coverage: f64,
    /// Mean weight over the face region's texels.
    pub mean_weight: f64,
}

/// Milliseconds per step.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct TextureTimings {
    pub uv_ms: f64,
    pub unwrap_ms: f64,
    pub blend_ms: f64,
    pub compose_ms: f64,
    /// The regional fit and its high-resolution maps.
    pub regional_ms: f64,
    pub detail_ms: f64,
    pub total_ms: f64,
}

/// The `texture` section of `report.json`.
#[derive(Clone, Debug, Serialize)]
pub struct TextureReport {
    pub method: TextureMethod,
    pub unwrap_size: Option<usize>,
    pub output_size: usize,
    pub views: Vec<ViewCoverage>,
    /// Mean of min(confidence, 1) over the face region's texels.
    pub mean_confidence: Option<f64>,
    /// Fraction of the face region's texels with any confidence.
    pub observed_fraction: Option<f64>,
    /// What the normal map holds.
    pub normal_map: &'static str,
    /// The eyebrow hairs' darkening under full cover, when measured from the photos
    /// (`full`; else the default of the brow options applied).
    pub brow_darkening: Option<f32>,
    /// The mean luminance factor the photographs' brow tone put on the brow band
    /// (`full`, [`brows::photo_brow_tone`]; 1 = as the model had it), when measured.
    pub brow_tone: Option<f32>,
    /// The light–albedo scale from the skin's chromaticity ([`tone`]), when the caller
    /// applied one (the pipeline does, unless `--no-skin-tone-prior`).
    pub skin_tone: Option<tone::ToneScale>,
    /// The regional fit (§6.2), when it ran.
    pub regional: Option<RegionalFitReport>,
    /// `full`'s photo residual: which of its finest bands the photographs resolve.
    pub residual: Option<ResidualReport>,
    /// `full`'s photo low band ([`low_band`]), when it ran.
    pub low_band: Option<low_band::LowBandReport>,
    pub timings: TextureTimings,
    pub warnings: Vec<String>,
}

/// Which bands of `full`'s photo residual were added ([`TextureOptions::residual_bands`]).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ResidualReport {
    /// How many unwrap texels the sharpest view's pixel spans on the face
    /// ([`unwrap::texels_per_pixel`]).
    pub texels_per_pixel: Option<f64>,
    /// Bands `first_band..bands` of the residual's Laplacian pyramid were added (none
    /// when `first_band ≥ bands`): band k holds features of 2^k to 2^(k+1) texels, and
    /// one finer than the photos' Nyquist limit (a period of two pixels) is only their
    /// interpolation.
    pub first_band: usize,
    pub bands: usize,
}

/// The stage's output.
#[derive(Clone, Debug)]
pub struct TextureMaps {
    /// Linear albedo, `output_size²`, 3 channels.
    pub albedo: Image<f32>,
    /// Tangent-space normal map, stored values `(n + 1) / 2`, `output_size²`.
    pub normal: Image<f32>,
    /// `I_init` (linear, 0 where unseen) when the method unwraps.
    pub unwrap: Option<Image<f32>>,
    /// The confidence map when the method unwraps.
    pub confidence: Option<Image<f32>>,
    pub report: TextureReport,
}

fn ms(t: Instant) -> f64 {
    (t.elapsed().as_secs_f64() * 1e4).round() / 10.0
}

fn smoothstep(x: f32) -> f32 {
    let t = x.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Builds the albedo and normal maps (module doc).
pub fn build_maps(inputs: &TextureInputs, opts: &TextureOptions) -> Result<TextureMaps> {
    let t_all = Instant::now();
    let mesh = inputs.mesh;
    let mut timings = TextureTimings::default();
    let mut warnings = Vec::new();
    if !mesh.has_uvs() {
        return Err(TextureError::Input("the mesh has no UVs".into()));
    }
    let (n, s) = (opts.unwrap_size, opts.output_size);
    if !(16..=8192).contains(&n) || !(16..=8192).contains(&s) {
        return Err(TextureError::Input(format!("map sizes {n} and {s} must lie within 16..=8192")));
    }
    if inputs.face.len() != mesh.positions.len() {
        return Err(TextureError::Input(format!(
            "the face weights have {} values for {} vertices",
            inputs.face.len(),
            mesh.positions.len()
        )));
    }
    let mut method = opts.method;
    if method == TextureMethod::FitOnly && inputs.model_albedo.is_none() {
        return Err(TextureError::NoModelAlbedo("fit-only"));
    }
    if method == TextureMethod::Full && inputs.model_albedo.is_none() {
        warnings.push("the model has no albedo: unobserved texels are filled from the photos (unwrap-only)".into());
        method = TextureMethod::UnwrapOnly;
    }
    if method == TextureMethod::Regional && inputs.regional.is_none() {
        return Err(TextureError::NoRegionalBases("regional"));
    }
    if method == TextureMethod::Full && inputs.regional.is_none() {
        warnings.push(
            "no regional pyramid bases beside the model: no regional fit (the normal map is the procedural layer alone)".into(),
        );
    }
    if method.unwraps() && inputs.views.is_empty() {
        return Err(TextureError::Input("no view to unwrap".into()));
    }
    if let Some(rb) = inputs.regional {
        rb.validate().map_err(|e| TextureError::Input(format!("regional pyramid bases: {e}")))?;
    }

    // The UV layout at the unwrap size (also the masks of the detail layer).
    let t = Instant::now();
    let need_uv = method.unwraps() || method == TextureMethod::Full;
    let uv = if need_uv { Some(rasterize_uv(mesh, n, n, &UvOptions { dilate_px: 2 })?) } else { None };
    timings.uv_ms = ms(t);

    let mut unwrap_img = None;
    let mut confidence = None;
    let mut views_report = Vec::new();
    let (mut mean_conf, mut observed) = (None, None);
    let mut albedo_n: Option<Image<f32>> = None;
    let mut regional_maps: Option<RegionalMaps> = None;
    // `full`'s background and photo trust at the unwrap size, for the brows' darkness.
    let mut brow_ref: Option<(Image<f32>, Image<f32>)> = None;
    let mut brow_darkening = None;
    let mut brow_tone = None;
    let mut residual_report = None;
    let mut low_band_report = None;
    if let (true, Some(uv)) = (method.unwraps(), uv.as_ref()) {
        let t = Instant::now();
        let feathered = unwrap::smooth_vertex_weights(inputs.face, &mesh.triangles, opts.region_feather_rings);
        // Feather inwards only: the border ramps down inside the region, never past it.
        let region_v: Vec<f32> = feathered.iter().zip(inputs.face).map(|(&f, &o)| f.min(o).clamp(0.0, 1.0)).collect();
        let region = unwrap::texel_weights(mesh, uv, &region_v);
        let face_texels: Vec<usize> = unwrap::texel_weights(mesh, uv, inputs.face)
            .data()
            .iter()
            .zip(uv.coverage.data())
            .enumerate()
            .filter(|(_, (&f, &c))| f > 0.5 && c == Coverage::Inside as u8)
            .map(|(k, _)| k)
            .collect();
        let mut textures = Vec::new();
        let mut weights = Vec::new();
        for v in inputs.views {
            let u = unwrap_view(mesh, uv, &region, v, &opts.unwrap)?;
            let nf = face_texels.len().max(1) as f64;
            let wd = u.weight.data();
            views_report.push(ViewCoverage {
                name: v.name.to_string(),
                coverage: face_texels.iter().filter(|&&k| wd[k] > 0.0).count() as f64 / nf,
                mean_weight: face_texels.iter().map(|&k| wd[k] as f64).sum::<f64>() / nf,
            });
            textures.push(u.texture);
            weights.push(u.weight);
        }
        timings.unwrap_ms = ms(t);
        let t = Instant::now();
        // Blend inside the bounding box of the observed texels (plus a margin for the
        // pyramid): the face is a small part of the UV square.
        let rect = observed_rect(&weights, 2usize << opts.levels.min(10));
        let b = match rect {
            Some(r) => {
                let crop =
                    |img: &Image<f32>| img.crop(r.0, r.1, r.2, r.3).map_err(|e| TextureError::Input(e.to_string()));
                let tc = textures.par_iter().map(crop).collect::<Result<Vec<_>>>()?;
                let wc = weights.par_iter().map(crop).collect::<Result<Vec<_>>>()?;
                let bc = if method == TextureMethod::Full && rw_even(r) {
                    // `full` reads I_init only at the regional fit's size and for the
                    // brows' darkness (its residual comes from the per-view unwraps):
                    // it blends at half the side (the paper's 512² I_init), a quarter
                    // of the work, and is resized back.
                    let (tc2, wc2): (Vec<_>, Vec<_>) = tc.iter().zip(&wc).map(|(t, w)| half_weighted(t, w)).unzip();
                    let bh = blend_views(&tc2, &wc2, opts.levels.saturating_sub(1).max(1))?;
                    Blended {
                        texture: pyramid::resize(&bh.texture, r.2, r.3),
                        confidence: pyramid::resize(&bh.confidence, r.2, r.3),
                    }
                } else {
                    blend_views(&tc, &wc, opts.levels)?
                };
                Blended { texture: paste(n, &bc.texture, r), confidence: paste(n, &bc.confidence, r) }
            }
            None => Blended { texture: Image::new(n, n, 3, 0.0), confidence: Image::new(n, n, 1, 0.0) },
        };
        timings.blend_ms = ms(t);
        if !face_texels.is_empty() {
            let nf = face_texels.len() as f64;
            let cd = b.confidence.data();
            mean_conf = Some(face_texels.iter().map(|&k| cd[k].min(1.0) as f64).sum::<f64>() / nf);
            observed = Some(face_texels.iter().filter(|&&k| cd[k] > 0.0).count() as f64 / nf);
        }
        if b.confidence.data().iter().all(|&c| c <= 0.0) {
            warnings.push("no texel of the face was seen by any view: the albedo comes from the model alone".into());
        }
        // Compose at the unwrap size.
        let t = Instant::now();
        let cf = opts.confidence_full.max(1e-3);
        let w_obs = b.confidence.map(|c| smoothstep(c / cf));
        let blurred = pyramid::box_blur(&w_obs, (n / 256).max(1));
        let w: Image<f32> =
            Image::from_vec(n, n, 1, w_obs.data().iter().zip(blurred.data()).map(|(&a, &bb)| a.min(bb)).collect())
                .map_err(|e| TextureError::Input(e.to_string()))?;
        // The regional fit (§6.2) on I_init: the normal map of `full` (and its
        // background with `regional_background`), the whole of `regional`.
        if let (TextureMethod::Full | TextureMethod::Regional, Some(rb)) = (method, inputs.regional) {
            let tr = Instant::now();
            // `full` reads the bases' high-resolution albedo only as its background or
            // for the band they hold above the unwrap's size.
            let need_albedo =
                method == TextureMethod::Regional || opts.regional_background || rb.size(Part::AlbedoHi) as usize > n;
            regional_maps = Some(RegionalMaps::fit(rb, &b.texture, &b.confidence, &opts.regional, need_albedo)?);
            timings.regional_ms = ms(tr);
        }
        let background = |m: Option<&Image<f32>>| match m {
            Some(m) => pyramid::resize(m, n, n),
            None => pyramid::pull_push(&b.texture, &w),
        };
        let composed = match (method, inputs.model_albedo) {
            (TextureMethod::Full, Some(model)) => {
                let mut m = pyramid::resize(model, n, n);
                if let (Some(r), true) = (&regional_maps, opts.regional_background) {
                    r.blend_albedo_into(&mut m);
                }
                // The finest band the sharpest view resolves: band k's finest period,
                // 2^(k+1) texels, at least two of its pixels.
                let tpp = inputs
                    .views
                    .iter()
                    .filter_map(|v| unwrap::texels_per_pixel(mesh, inputs.face, v, n))
                    .fold(None, |a: Option<f64>, p| Some(a.map_or(p, |a| a.min(p))));
                let first_band = tpp.map_or(0, |p| (0..16).find(|&k| (1u64 << k) as f64 >= p).unwrap_or(16));
                let bands = opts.residual_bands.clamp(1, 8);
                residual_report = Some(ResidualReport { texels_per_pixel: tpp, first_band, bands });
                let mut full = compose_full(&textures, &weights, &m, &w, opts, rect, first_band);
                // The photos' low band where they all show it and light cannot
                // explain it; the background the brows' tone is measured against
                // takes it too.
                if let (Some(r), Some(lb)) = (rect, opts.low_band.as_ref()) {
                    if let Some((corr, rep)) = low_band::photo_low_band(&textures, &weights, &full, &w, r, lb) {
                        if rep.gain.iter().any(|&g| g > 0.0) {
                            add_in_rect(&mut full, &corr, r);
                            add_in_rect(&mut m, &corr, r);
                        }
                        low_band_report = Some(rep);
                    }
                }
                brow_ref = Some((m, w.clone()));
                full
            }
            (TextureMethod::Regional, m) => {
                let mut bg = background(m);
                if let Some(r) = &regional_maps {
                    r.blend_albedo_into(&mut bg);
                }
                bg
            }
            _ => pyramid::pull_push(&b.texture, &w),
        };
        timings.compose_ms = ms(t) - timings.regional_ms;
        albedo_n = Some(composed);
        unwrap_img = Some(b.texture);
        confidence = Some(b.confidence);
    }
    let t = Instant::now();
    let mut albedo = match (albedo_n, inputs.model_albedo) {
        (Some(a), _) => pyramid::resize(&a, s, s),
        (None, Some(m)) => pyramid::resize(m, s, s),
        (None, None) => return Err(TextureError::NoModelAlbedo("fit-only")),
    };
    if let Some(r) = &regional_maps {
        // Detail of the high-resolution bases above the unwrap's resolution (none
        // when they are stored at or below it).
        r.add_fine_albedo(&mut albedo, n);
    }
    timings.compose_ms += ms(t);

    // Detail layer.
    let t = Instant::now();
    let (height, mut normal_desc) = match (method, uv.as_ref()) {
        (TextureMethod::Full, Some(uv)) if opts.detail.procedural => {
            let nv = mesh.positions.len();
            let skin_v: Vec<f32> = (0..nv)
                .map(|i| {
                    let e = inputs.eyes.and_then(|m| m.get(i)).copied().unwrap_or(0.0).clamp(0.0, 1.0);
                    let m = inputs.mouth.and_then(|m| m.get(i)).copied().unwrap_or(0.0).clamp(0.0, 1.0);
                    // Off the face (scalp, ears, neck: ≈ 2 texels/mm in the default
                    // layout against the face's 7.6) the texel-sized detail is 3.8×
                    // coarser on the skin: a third as strong.
                    let f = inputs.face.get(i).copied().unwrap_or(1.0).clamp(0.0, 1.0);
                    (1.0 - e) * (1.0 - 0.6 * m) * (0.35 + 0.65 * f)
                })
                .collect();
            let skin_v = unwrap::smooth_vertex_weights(&skin_v, &mesh.triangles, 2);
            let skin = pyramid::resize(&unwrap::texel_weights(mesh, uv, &skin_v), s, s);
            let mut h = detail::height_field(s, &skin, detail::lateral_uv_axis(mesh, inputs.face), &opts.detail);
            // What the photos say before the synthesised layers go on
            // (`keep_observed_tone`): the whole map when the pores modulate the albedo,
            // else only around the brow strands (below).
            let hp_r = (2 * s / n).max(1);
            let strands = opts.detail.brows.as_ref().map(|g| brows::draw_strands(s, g, &opts.detail.brow));
            // The brows as dark as the photographs show them (before anything keeps
            // the observed tone: this is the observed tone).
            if let (Some(st), Some((m, w)), Some(photo)) = (&strands, &brow_ref, &unwrap_img) {
                let tone_opts = &opts.detail.brow.tone;
                // The fitted shape's ambient occlusion, so the brow ridge's and the eye
                // socket's shading is not read as the brows' darkness.
                let occlusion = if tone_opts.gain > 0.0 && tone_opts.occlusion_directions > 0 {
                    let ao = vertex_occlusion(
                        &[PreviewMesh { mesh, material: PreviewMaterial::default() }],
                        tone_opts.occlusion_directions,
                        tone_opts.occlusion_map_size,
                    )
                    .map_err(|e| TextureError::Input(format!("ambient occlusion of the fitted mesh: {e}")))?;
                    ao.first().map(|ao| unwrap::texel_weights(mesh, uv, ao))
                } else {
                    None
                };
                if let Some(tone) = brows::photo_brow_tone(st, photo, m, w, occlusion.as_ref(), tone_opts) {
                    apply_luminance_factor(&mut albedo, &tone.factor, tone.rect, n);
                    brow_tone = Some(tone.mean_factor);
                }
            }
            let mut before =
                (brow_ref.is_some() && opts.detail.albedo_strength != 0.0).then(|| ((0, 0, s, s), albedo.clone()));
            detail::modulate_albedo(&mut albedo, &h, opts.detail.albedo_strength);
            let desc = match &strands {
                Some(strands) => {
                    // As dark as the photographed brows where the photos saw them
                    // (faint brows get faint hairs, dark ones dark hairs).
                    let dark = match (&brow_ref, &unwrap_img) {
                        (Some((m, w)), Some(photo)) => brows::photo_darkening(strands, photo, m, w, 3.0, 0.85),
                        _ => None,
                    };
                    brow_darkening = dark;
                    if before.is_none() && brow_ref.is_some() {
                        before = observed_rect(std::slice::from_ref(&strands.cover), 3 * hp_r)
                            .and_then(|r| albedo.crop(r.0, r.1, r.2, r.3).ok().map(|c| (r, c)));
                    }
                    brows::apply_strands(&mut albedo, &mut h, strands, dark.unwrap_or(opts.detail.brow.darkening));
                    "procedural pores, fine wrinkles and eyebrow strands along the fitted brows (seeded; not learned, not measured), none on the eyes, weaker on the lips"
                }
                None => "procedural pores and fine wrinkles (seeded noise; not learned, not measured), none on the eyes, weaker on the lips",
            };
            if let (Some((rect, before)), Some((_, w))) = (before.as_ref(), brow_ref.as_ref()) {
                keep_observed_tone(&mut albedo, before, *rect, w, hp_r);
            }
            (Some(h), desc)
        }
        _ => (None, "flat (no detail layer for this method)"),
    };
    let strength = opts.detail.normal_strength;
    let normal = match (&regional_maps, &height) {
        (Some(r), Some(h)) => {
            normal_desc = if opts.detail.brows.is_some() {
                "regional pyramid bases' normal at the fitted coefficients, with procedural pores, fine wrinkles and eyebrow strands (seeded; not learned) on top"
            } else {
                "regional pyramid bases' normal at the fitted coefficients, with procedural pores and fine wrinkles (seeded noise; not learned) on top"
            };
            r.normal_with_detail(h, strength)
        }
        (Some(r), None) => {
            normal_desc = "regional pyramid bases' normal at the fitted coefficients";
            r.normal_map(s)
        }
        (None, Some(h)) => detail::normal_map(h, strength),
        (None, None) => detail::flat_normal_map(s),
    };
    timings.detail_ms = ms(t);
    timings.total_ms = ms(t_all);
    let report = TextureReport {
        method,
        unwrap_size: method.unwraps().then_some(n),
        output_size: s,
        views: views_report,
        mean_confidence: mean_conf,
        observed_fraction: observed,
        normal_map: normal_desc,
        brow_darkening,
        brow_tone,
        skin_tone: None,
        regional: regional_maps.map(|r| r.fit.report),
        residual: residual_report,
        low_band: low_band_report,
        timings,
        warnings,
    };
    Ok(TextureMaps { albedo, normal, unwrap: unwrap_img, confidence, report })
}

/// The regional fit and its high-resolution albedo, with the feathered coverage of
/// the bases' regions (1 well inside, ramping to 0 at the border of what they hold).
struct RegionalMaps {
    fit: RegionalFit,
    /// The high-resolution albedo at the fit, when it was asked for.
    bases_albedo: Option<Image<f32>>,
    alpha: Image<f32>,
    normal: Image<f32>,
}

impl RegionalMaps {
    fn fit(
        bases: &RegionalBases,
        target: &Image<f32>,
        confidence: &Image<f32>,
        opts: &RegionalFitOptions,
        need_albedo: bool,
    ) -> Result<Self> {
        let fit = fit_regional(bases, target, confidence, opts)?;
        let (normal, normal_cov) = regional::render_part(bases, Part::NormalHi, &fit.coefficients);
        // The regions' coverage of the albedo part, else of the normal part.
        let (bases_albedo, cov) = if need_albedo {
            let (a, c) = regional::render_part(bases, Part::AlbedoHi, &fit.coefficients);
            (Some(a), c)
        } else {
            (None, normal_cov)
        };
        // Feather inwards over 1/128 of the side (8 texels at 1024²): the seam to the
        // model albedo outside the face does not show.
        let r = (cov.width() / 128).max(1);
        let blurred = pyramid::box_blur2(&cov, r);
        let alpha = Image::from_vec(
            cov.width(),
            cov.height(),
            1,
            cov.data().iter().zip(blurred.data()).map(|(&c, &b)| smoothstep(c.min(b))).collect(),
        )
        .map_err(|e| TextureError::Input(e.to_string()))?;
        Ok(RegionalMaps { fit, bases_albedo, alpha, normal })
    }

    /// `albedo ← α · bases + (1 − α) · albedo`, at `albedo`'s size.
    fn blend_albedo_into(&self, albedo: &mut Image<f32>) {
        let Some(bases_albedo) = &self.bases_albedo else { return };
        let (w, h) = albedo.dims();
        let a = pyramid::resize(&self.alpha, w, h);
        let b = pyramid::resize(bases_albedo, w, h);
        albedo.data_mut().par_chunks_mut(3).zip(b.data().par_chunks(3)).zip(a.data().par_iter()).for_each(
            |((px, bp), &al)| {
                for c in 0..3 {
                    px[c] += al * (bp[c] - px[c]);
                }
            },
        );
    }

    /// Adds `α · (bases − bases at n²)` to `albedo` (its size): the band of the
    /// high-resolution bases finer than the unwrap's `n²`.
    fn add_fine_albedo(&self, albedo: &mut Image<f32>, n: usize) {
        let (s, _) = albedo.dims();
        let Some(bases_albedo) = self.bases_albedo.as_ref().filter(|b| b.width() > n) else { return };
        let fine = pyramid::resize(bases_albedo, s, s);
        let coarse = pyramid::resize(&pyramid::resize(bases_albedo, n, n), s, s);
        let a = pyramid::resize(&self.alpha, s, s);
        albedo.data_mut().par_chunks_mut(3).enumerate().for_each(|(k, px)| {
            for c in 0..3 {
                let d = fine.data()[3 * k + c] - coarse.data()[3 * k + c];
                px[c] = (px[c] + a.data()[k] * d).clamp(0.0, 1.0);
            }
        });
    }

    /// The fitted normal map at the size of `height` with the height field's detail on
    /// top (slopes added, as [`detail::normal_map`] makes them at `strength`), in one
    /// pass: the fitted normal and the regions' coverage are read bilinearly where they
    /// are stored (the same values as [`Self::normal_map`] resized, without its two
    /// full-size images).
    fn normal_with_detail(&self, height: &Image<f32>, strength: f32) -> Image<f32> {
        let (s, hh) = height.dims();
        let (ncols, nrows) =
            (pyramid::bilinear_taps(self.normal.width(), s), pyramid::bilinear_taps(self.normal.height(), hh));
        let (acols, arows) =
            (pyramid::bilinear_taps(self.alpha.width(), s), pyramid::bilinear_taps(self.alpha.height(), hh));
        let hd = height.data();
        let mut out = Image::new(s, hh, 3, 0.0f32);
        out.data_mut().par_chunks_mut(s * 3).enumerate().for_each_init(
            || (vec![0.0f32; s * 3], vec![0.0f32; s]),
            |(nrow, arow), (y, row)| {
                pyramid::resample_row(&self.normal, &ncols, nrows[y], nrow);
                pyramid::resample_row(&self.alpha, &acols, arows[y], arow);
                let (ym, yp) = (y.saturating_sub(1), (y + 1).min(hh - 1));
                let (hm, h0, hp) = (&hd[ym * s..(ym + 1) * s], &hd[y * s..(y + 1) * s], &hd[yp * s..(yp + 1) * s]);
                let span_y = (yp - ym).max(1) as f32;
                for x in 0..s {
                    // `normal_map`'s blend of the fitted normal to flat outside the regions.
                    let al = arow[x];
                    let v = [al * nrow[3 * x], al * nrow[3 * x + 1], al * nrow[3 * x + 2] + (1.0 - al)];
                    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-6);
                    let fitted = slopes([0.5 * (v[0] / l + 1.0), 0.5 * (v[1] / l + 1.0), 0.5 * (v[2] / l + 1.0)]);
                    let (xm, xp) = (x.saturating_sub(1), (x + 1).min(s - 1));
                    let dx = (h0[xp] - h0[xm]) / (xp - xm).max(1) as f32;
                    let dy = (hp[x] - hm[x]) / span_y;
                    let dl = (strength * strength * (dx * dx + dy * dy) + 1.0).sqrt();
                    let detail = slopes([
                        0.5 * (-strength * dx / dl + 1.0),
                        0.5 * (strength * dy / dl + 1.0),
                        0.5 * (1.0 / dl + 1.0),
                    ]);
                    from_slopes(fitted, detail, &mut row[x * 3..x * 3 + 3]);
                }
            },
        );
        out
    }

    /// The fitted normal map at `s²`, stored `(n + 1)/2`, flat outside the regions.
    fn normal_map(&self, s: usize) -> Image<f32> {
        let n = pyramid::resize(&self.normal, s, s);
        let a = pyramid::resize(&self.alpha, s, s);
        let mut out = n;
        out.data_mut().par_chunks_mut(3).zip(a.data().par_iter()).for_each(|(px, &al)| {
            let v = [al * px[0], al * px[1], al * px[2] + (1.0 - al)];
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-6);
            for c in 0..3 {
                px[c] = 0.5 * (v[c] / l + 1.0);
            }
        });
        out
    }
}

/// Where the photos saw the skin (`w`, the feathered confidence at the unwrap size),
/// the synthesised layers (pores, wrinkles, brow strands) keep only what is finer than
/// the photos resolve: `albedo ← albedo − w · blur_r(albedo − before)`, a box blur of
/// radius `r` texels applied twice (`r` = two unwrap texels). The tone the photos
/// show — how dark the brows are, the skin between the strands — stays theirs; the
/// layers add texture, not a shift of it. Unobserved texels keep the layers whole.
/// `before` is the albedo of `rect` (x0, y0, width, height) before the layers, which
/// changed nothing outside it.
fn keep_observed_tone(
    albedo: &mut Image<f32>,
    before: &Image<f32>,
    rect: (usize, usize, usize, usize),
    w: &Image<f32>,
    r: usize,
) {
    let (s, _) = albedo.dims();
    let (x0, y0, rw, rh) = rect;
    let Ok(mut diff) = albedo.crop(x0, y0, rw, rh) else { return };
    if diff.dims() != before.dims() {
        return;
    }
    diff.data_mut().par_iter_mut().zip(before.data().par_iter()).for_each(|(d, &b)| *d -= b);
    let low = pyramid::box_blur2(&diff, r);
    // The confidence (unwrap size) at the texels' centres, bilinearly, one row at a time.
    let cols = pyramid::bilinear_taps(w.width(), s);
    let rows = pyramid::bilinear_taps(w.height(), albedo.height());
    let cols = &cols[x0..x0 + rw];
    albedo.data_mut().par_chunks_mut(s * 3).skip(y0).take(rh).enumerate().for_each(|(y, row)| {
        let mut wrow = vec![0.0f32; rw];
        pyramid::resample_row(w, cols, rows[y0 + y], &mut wrow);
        for (x, &wk) in wrow.iter().enumerate() {
            let wk = wk.clamp(0.0, 1.0);
            for c in 0..3 {
                let v = &mut row[(x0 + x) * 3 + c];
                *v = (*v - wk * low.get(x, y, c)).clamp(0.0, 1.0);
            }
        }
    });
}

/// Multiplies the three channels of `albedo` (`s × s`) by `factor`, which covers
/// `rect` of an `n × n` map (resized to the albedo's size), where it differs from 1.
fn apply_luminance_factor(albedo: &mut Image<f32>, factor: &Image<f32>, rect: (usize, usize, usize, usize), n: usize) {
    let s = albedo.width();
    let (x0, y0) = (rect.0 * s / n, rect.1 * s / n);
    let (w, h) = (((rect.0 + rect.2) * s / n).min(s) - x0, ((rect.1 + rect.3) * s / n).min(s) - y0);
    if w == 0 || h == 0 {
        return;
    }
    let f = pyramid::resize(factor, w, h);
    albedo.data_mut().par_chunks_mut(s * 3).skip(y0).take(h).enumerate().for_each(|(y, row)| {
        for x in 0..w {
            let k = f.data()[y * w + x];
            if k != 1.0 {
                row[(x0 + x) * 3..(x0 + x) * 3 + 3].iter_mut().for_each(|v| *v *= k);
            }
        }
    });
}

/// The slopes `(x/z, y/z)` of a tangent-space normal stored `(n + 1)/2` (z at least 0.05).
fn slopes(stored: [f32; 3]) -> [f32; 2] {
    let z = (2.0 * stored[2] - 1.0).max(0.05);
    [(2.0 * stored[0] - 1.0) / z, (2.0 * stored[1] - 1.0) / z]
}

/// The normal of slopes `(a + b)`, stored `(n + 1)/2`: two tangent-space normal maps
/// combined by adding their slopes (the detail of one on the shape of the other).
fn from_slopes(a: [f32; 2], b: [f32; 2], out: &mut [f32]) {
    let v = [a[0] + b[0], a[1] + b[1], 1.0];
    let l = (v[0] * v[0] + v[1] * v[1] + 1.0).sqrt();
    for c in 0..3 {
        out[c] = 0.5 * (v[c] / l + 1.0);
    }
}

/// The `full` albedo at the unwrap size: `model + w · shrink(consensus(photo − model))`,
/// fine bands only.
///
/// * `model` is the background: the model albedo at the fitted coefficients (or the
///   regional fit). Its tone stands here (the caller adds the photos' low band only
///   where every view shows it beyond light, [`low_band`]): the fit already chose the albedo that explains
///   the photographs under the fitted light, and what the delit photos add at low and
///   middle frequencies is mostly what that light cannot say — cast shadows in the eye
///   sockets and under the nose, ambient occlusion, specular highlights (measured: a
///   low-frequency photo / model colour ratio and the residual's coarse bands each
///   lowered the albedo PSNR, DESIGN §7b).
/// * **Consensus across views.** Each view's delit residual `r_i = T_i − model` is
///   taken where the view's weight is at least [`TextureOptions::consensus_ratio`] of
///   the best view's; per texel and channel the residual is the one nearest zero when
///   they all share a sign, and zero when they disagree. Albedo (a mole, a freckle, the
///   lip border) is where it is in every view; a highlight moves with the view and a
///   shadow with the head's turn under the light, so they rarely survive. A texel one
///   view alone saw keeps that view's residual.
/// * **Fine bands, shrunk.** The consensus residual's Laplacian pyramid keeps its
///   [`TextureOptions::residual_bands`] finest bands (the coarser ones go), each shrunk
///   by the non-negative garrote `x · (1 − τ²/x²)⁺` (Breiman 1995; Gao 1998 for
///   wavelets) at `τ = shrink_sigmas` times the band's robust noise level (1.4826 ·
///   median |band| over the trusted texels): strong, sparse features keep nearly their
///   contrast, the noise goes.
/// * `w` (the feathered confidence, zero on the eye openings) blends it in: 0 where no
///   view saw the texel.
fn compose_full(
    textures: &[Image<f32>],
    weights: &[Image<f32>],
    model: &Image<f32>,
    w: &Image<f32>,
    opts: &TextureOptions,
    rect: Option<(usize, usize, usize, usize)>,
    first_band: usize,
) -> Image<f32> {
    let (n, _) = model.dims();
    let bands = opts.residual_bands.clamp(1, 8);
    let Some((x0, y0, rw, rh)) = rect.filter(|_| first_band < bands) else { return model.clone() };
    let ratio = opts.consensus_ratio.clamp(0.0, 1.0);
    let mut resid = Image::new(rw, rh, 3, 0.0f32);
    let mut wr = Image::new(rw, rh, 1, 0.0f32);
    resid.data_mut().par_chunks_mut(rw * 3).zip(wr.data_mut().par_chunks_mut(rw)).enumerate().for_each(
        |(y, (row, wrow))| {
            for x in 0..rw {
                let k = (y0 + y) * n + x0 + x;
                let wk = w.data()[k];
                wrow[x] = wk;
                if wk <= 0.0 {
                    continue;
                }
                let best = weights.iter().map(|wt| wt.data()[k]).fold(0.0f32, f32::max);
                if best <= 0.0 {
                    continue;
                }
                for c in 0..3 {
                    let m = model.data()[k * 3 + c];
                    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                    for (t, wt) in textures.iter().zip(weights) {
                        if wt.data()[k] >= ratio * best {
                            let r = t.data()[k * 3 + c] - m;
                            lo = lo.min(r);
                            hi = hi.max(r);
                        }
                    }
                    row[x * 3 + c] = if lo > 0.0 {
                        lo
                    } else if hi < 0.0 {
                        hi
                    } else {
                        0.0
                    };
                }
            }
        },
    );
    let mut lap = pyramid::laplacian_pyramid(&resid, bands + 1);
    let gw = pyramid::gaussian_pyramid(&wr, bands + 1);
    let top = lap.len().saturating_sub(1);
    for (i, (band, wk)) in lap.iter_mut().zip(&gw).enumerate() {
        if i < first_band || i >= bands.min(top) {
            band.data_mut().iter_mut().for_each(|v| *v = 0.0);
            continue;
        }
        let mut mags: Vec<f32> = band
            .data()
            .chunks(3)
            .zip(wk.data())
            .filter(|(_, &wv)| wv > 0.5)
            .flat_map(|(px, _)| px.iter().map(|v| v.abs()))
            .collect();
        if mags.is_empty() {
            continue;
        }
        let mid = mags.len() / 2;
        let (_, med, _) = mags.select_nth_unstable_by(mid, f32::total_cmp);
        let tau = opts.shrink_sigmas * 1.4826 * *med;
        // Non-negative garrote: small coefficients go, large ones keep nearly their size
        // (soft thresholding would take τ off every mole's contrast).
        let tau2 = tau * tau;
        band.data_mut().par_iter_mut().for_each(|v| {
            let v2 = *v * *v;
            *v = if v2 > tau2 { *v * (1.0 - tau2 / v2) } else { 0.0 };
        });
    }
    let kept = pyramid::collapse(&lap);
    let mut out = model.clone();
    for y in 0..rh {
        for x in 0..rw {
            let k = (y0 + y) * n + x0 + x;
            let wk = w.data()[k];
            for c in 0..3 {
                let v = &mut out.data_mut()[k * 3 + c];
                *v += wk * kept.get(x, y, c);
            }
        }
    }
    out.data_mut().par_iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
    out
}

/// `img[rect] ← clamp(img[rect] + add, 0, 1)` (`add`: the rectangle's size, the same
/// channels).
fn add_in_rect(img: &mut Image<f32>, add: &Image<f32>, rect: (usize, usize, usize, usize)) {
    let (n, c) = (img.width(), img.channels());
    let (x0, y0, rw, rh) = rect;
    if add.dims() != (rw, rh) || add.channels() != c {
        return;
    }
    img.data_mut().par_chunks_mut(n * c).skip(y0).take(rh).enumerate().for_each(|(y, row)| {
        let src = &add.data()[y * rw * c..(y + 1) * rw * c];
        for (v, &a) in row[x0 * c..(x0 + rw) * c].iter_mut().zip(src) {
            *v = (*v + a).clamp(0.0, 1.0);
        }
    });
}

/// Whether a rectangle's sides are even (it halves exactly).
fn rw_even(r: (usize, usize, usize, usize)) -> bool {
    r.2.is_multiple_of(2) && r.3.is_multiple_of(2) && r.2 >= 32 && r.3 >= 32
}

/// A view's unwrap and weight at half the side: the weight's area mean and the
/// weight-weighted colour mean (texels no view saw do not darken their neighbours).
fn half_weighted(tex: &Image<f32>, wt: &Image<f32>) -> (Image<f32>, Image<f32>) {
    let mut tw = tex.clone();
    tw.data_mut().par_chunks_mut(3).zip(wt.data().par_iter()).for_each(|(px, &v)| px.iter_mut().for_each(|c| *c *= v));
    let ts = tw.downsample_area(2);
    let ws = wt.downsample_area(2);
    let mut t = ts;
    t.data_mut().par_chunks_mut(3).zip(ws.data().par_iter()).for_each(|(px, &v)| {
        px.iter_mut().for_each(|c| *c = if v > 1e-6 { *c / v } else { 0.0 });
    });
    (t, ws)
}

/// The rectangle `(x0, y0, width, height)` around the texels where any weight is
/// positive, grown by `margin` on each side (and by one more texel where that makes a
/// side even) and clamped to the map; `None` when no
/// texel has weight.
fn observed_rect(weights: &[Image<f32>], margin: usize) -> Option<(usize, usize, usize, usize)> {
    let (w, h) = weights.first()?.dims();
    let (x0, y0, mut x1, mut y1) = weights
        .iter()
        .filter_map(|wt| pyramid::bounds_above(wt, 0.0, margin))
        .reduce(|a, b| (a.0.min(b.0), a.1.min(b.1), a.2.max(b.2), a.3.max(b.3)))?;
    // Even sides where the map allows (the rectangle then halves exactly).
    if !(x1 - x0 + 1).is_multiple_of(2) && x1 + 1 < w {
        x1 += 1;
    }
    if !(y1 - y0 + 1).is_multiple_of(2) && y1 + 1 < h {
        y1 += 1;
    }
    Some((x0, y0, x1 - x0 + 1, y1 - y0 + 1))
}

/// `src` placed at `(rect.0, rect.1)` in an `n × n` map of zeros.
fn paste(n: usize, src: &Image<f32>, rect: (usize, usize, usize, usize)) -> Image<f32> {
    let c = src.channels();
    let mut out = Image::new(n, n, c, 0.0f32);
    let (x0, y0, w, h) = rect;
    for y in 0..h {
        let d = ((y0 + y) * n + x0) * c;
        out.data_mut()[d..d + w * c].copy_from_slice(&src.data()[y * w * c..(y + 1) * w * c]);
    }
    out
}
