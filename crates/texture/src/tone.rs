//! The skin's lightness from its colour: a prior on the one scale the photographs
//! cannot fix.
//!
//! Under an unknown light the photos fix the albedo only up to a global scale: twice
//! the albedo under half the light renders the same pixels (and the camera's auto
//! exposure moves the same scale again). The fit's σ prior then settles on the
//! population's mean lightness, whatever the subject's, so a pale subject comes out
//! at the mean and a dark one too light (measured: Fitzpatrick type I captures at
//! 0.54–0.59 of their true lightness, stop 24's closing note).
//!
//! The hue and saturation of skin do not share that ambiguity (a grey light scales
//! the three channels alike), and in skin they follow the lightness: more melanin is
//! darker and more saturated (the individual typology angle of dermatology relates
//! L* and b* the same way). The model's albedo population holds that relation: this
//! module samples the population from the model's own basis (`N(0, I)` coefficients in
//! σ units), regresses the log luminance of the face's mean colour on the log
//! chromaticities `ln(R/G)`, `ln(B/G)` (quadratic), and predicts the fitted albedo's
//! lightness from its chromaticity. [`ToneScale::scale`] takes the fitted albedo there;
//! the caller divides the fitted light by the same scale, so the photos delit by it
//! scale alike and the render does not change.

use hifihead_core::colour::linear_from_srgb;
use hifihead_core::SplitMix64;
use hifihead_morph::{AlbedoModel, ColourEncoding};
use rayon::prelude::*;
use serde::Serialize;

/// The prediction of [`skin_tone_scale`].
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ToneScale {
    /// Factor on the fitted albedo (and 1 / it on the light), clamped to
    /// [`MIN_SCALE`]..=[`MAX_SCALE`].
    pub scale: f32,
    /// Mean face luminance (linear) of the fitted albedo.
    pub fitted_luminance: f32,
    /// The luminance its chromaticity predicts.
    pub predicted_luminance: f32,
    /// Share of the population's log-luminance variance the chromaticity explains.
    pub r2: f64,
    /// Population samples drawn.
    pub samples: usize,
}

pub const MIN_SCALE: f32 = 0.4;
pub const MAX_SCALE: f32 = 2.5;

/// Mean linear colour of the albedo at `coeffs` over the weighted modelled texels.
fn mean_colour(albedo: &AlbedoModel, rows: &[(usize, f32)], coeffs: &[f64]) -> [f64; 3] {
    let k = albedo.basis.components();
    let b = &albedo.basis.basis[..];
    let mean = &albedo.mean[..];
    let (mut acc, mut wsum) = ([0.0f64; 3], 0.0f64);
    for &(j, w) in rows {
        for c in 0..3 {
            let r = 3 * j + c;
            let mut v = mean[r] as f64;
            let row = &b[r * k..(r + 1) * k];
            for ((&u, &s), &a) in row.iter().zip(&albedo.basis.sigma).zip(coeffs) {
                v += (u * s) as f64 * a;
            }
            let v = v.clamp(0.0, 1.0) as f32;
            let lin = if albedo.encoding == ColourEncoding::Srgb { linear_from_srgb(v) } else { v };
            acc[c] += w as f64 * lin as f64;
        }
        wsum += w as f64;
    }
    acc.map(|a| a / wsum.max(1e-12))
}

fn luminance(c: [f64; 3]) -> f64 {
    0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
}

/// Quadratic features of the log chromaticities.
fn features(c: [f64; 3]) -> Option<[f64; 6]> {
    if c.iter().any(|&v| v <= 1e-6) {
        return None;
    }
    let (x, y) = ((c[0] / c[1]).ln(), (c[2] / c[1]).ln());
    Some([1.0, x, y, x * x, x * y, y * y])
}

/// The scale that takes the albedo at `coeffs` (σ units) to the lightness its
/// chromaticity predicts over `texels` (image texel index `y·size + x`, weight), from
/// `samples` draws of the model's population (seeded). `None` when the model has no
/// components, no listed texel is modelled, or the regression is degenerate.
pub fn skin_tone_scale(
    albedo: &AlbedoModel,
    texels: &[(u32, f32)],
    coeffs: &[f32],
    samples: usize,
    seed: u64,
) -> Option<ToneScale> {
    let k = albedo.basis.components();
    if k == 0 || samples < 16 {
        return None;
    }
    // Texel index → modelled row.
    let rows: Vec<(usize, f32)> = texels
        .iter()
        .filter(|(_, w)| *w > 0.0)
        .filter_map(|&(t, w)| match &albedo.texels {
            None => ((t as usize) < albedo.texel_count()).then_some((t as usize, w)),
            Some(list) => list.binary_search(&t).ok().map(|j| (j, w)),
        })
        .collect();
    if rows.is_empty() {
        return None;
    }
    let mut rng = SplitMix64::new(seed);
    let mut gauss = move || {
        let u1 = ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
        let u2 = ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    };
    // The draws in sequence (seeded), their colours in parallel.
    let draws: Vec<Vec<f64>> = (0..samples).map(|_| (0..k).map(|_| gauss()).collect()).collect();
    let colours: Vec<[f64; 3]> = draws.par_iter().map(|a| mean_colour(albedo, &rows, a)).collect();
    let mut ata = nalgebra::SMatrix::<f64, 6, 6>::zeros();
    let mut aty = nalgebra::SVector::<f64, 6>::zeros();
    let mut ys = Vec::with_capacity(samples);
    let mut xs = Vec::with_capacity(samples);
    for c in colours {
        let (Some(f), l) = (features(c), luminance(c)) else { continue };
        if l <= 1e-6 {
            continue;
        }
        let f = nalgebra::SVector::<f64, 6>::from(f);
        ata += f * f.transpose();
        aty += f * l.ln();
        ys.push(l.ln());
        xs.push(f);
    }
    if ys.len() < 16 {
        return None;
    }
    // A whisper of ridge keeps the quadratic terms defined on a narrow population.
    let ridge = 1e-6 * ata.trace() / 6.0;
    let beta = (ata + nalgebra::SMatrix::<f64, 6, 6>::identity() * ridge).cholesky()?.solve(&aty);
    let ym = ys.iter().sum::<f64>() / ys.len() as f64;
    let (mut ss_res, mut ss_tot) = (0.0f64, 0.0f64);
    for (f, &y) in xs.iter().zip(&ys) {
        ss_res += (y - beta.dot(f)).powi(2);
        ss_tot += (y - ym).powi(2);
    }
    let r2 = if ss_tot > 0.0 { 1.0 - ss_res / ss_tot } else { 0.0 };
    let fitted: Vec<f64> = coeffs.iter().map(|&c| c as f64).chain(std::iter::repeat(0.0)).take(k).collect();
    let c = mean_colour(albedo, &rows, &fitted);
    let f = nalgebra::SVector::<f64, 6>::from(features(c)?);
    let l_fit = luminance(c);
    if l_fit <= 1e-6 {
        return None;
    }
    let l_pred = beta.dot(&f).exp();
    let scale = ((l_pred / l_fit) as f32).clamp(MIN_SCALE, MAX_SCALE);
    Some(ToneScale { scale, fitted_luminance: l_fit as f32, predicted_luminance: l_pred as f32, r2, samples: ys.len() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use hifihead_morph::model::{Buffer, ShapeBasis};

    /// A two-component linear albedo of 4 texels: component 0 darkens and reddens
    /// together (melanin-like), component 1 changes the green–blue balance alone.
    fn model() -> AlbedoModel {
        let p = 4;
        let mean: Vec<f32> = (0..p).flat_map(|_| [0.45f32, 0.35, 0.30]).collect();
        let mut basis = Vec::new();
        for _ in 0..p {
            // rows R, G, B; columns (component 0, component 1)
            basis.extend_from_slice(&[-0.2f32, 0.0, -0.6, 0.3, -0.6, -0.3]);
        }
        AlbedoModel {
            size: 2,
            texels: None,
            mean: Buffer::owned(mean),
            basis: ShapeBasis { basis: Buffer::owned(basis), sigma: vec![0.2, 0.05] },
            encoding: ColourEncoding::Linear,
            synthetic: true,
            description: "test".into(),
        }
    }

    #[test]
    fn the_lightness_follows_the_chromaticity() {
        let m = model();
        let texels: Vec<(u32, f32)> = (0..4).map(|t| (t, 1.0)).collect();
        // The population mean: no change.
        let t0 = skin_tone_scale(&m, &texels, &[0.0, 0.0], 400, 1).unwrap();
        assert!(t0.r2 > 0.95, "{t0:?}");
        assert!((t0.scale - 1.0).abs() < 0.03, "{t0:?}");
        // A member of the population (component 0 at +1.5σ: darker and redder) is
        // predicted at its own, darker lightness: scale ≈ 1, luminance below the mean's.
        let l_dark = luminance(mean_colour(&m, &[(0, 1.0)], &[1.5, 0.0]));
        let l_mean = luminance(mean_colour(&m, &[(0, 1.0)], &[0.0, 0.0]));
        let t1 = skin_tone_scale(&m, &texels, &[1.5, 0.0], 400, 1).unwrap();
        assert!((t1.scale - 1.0).abs() < 0.05, "{t1:?}");
        assert!(t1.predicted_luminance < 0.9 * l_mean as f32 && (t1.predicted_luminance - l_dark as f32).abs() < 0.02);
        // Seeded.
        let t2 = skin_tone_scale(&m, &texels, &[1.5, 0.0], 400, 1).unwrap();
        assert_eq!(t1.scale, t2.scale);
        // The prediction follows the chromaticity: the darker, redder colour predicts
        // a lower lightness, by about the population's own ratio.
        let ratio = l_mean / l_dark;
        assert!(ratio > 1.2 && t0.predicted_luminance > t1.predicted_luminance * 1.15, "{ratio} {t0:?} {t1:?}");
        // No texel of the model listed: none.
        assert!(skin_tone_scale(&m, &[(99, 1.0)], &[0.0, 0.0], 400, 1).is_none());
    }
}
