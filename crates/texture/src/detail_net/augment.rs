//! The training augmentation of paper §6.3 (200 artist maps → 4000 pairs there; on the
//! fly here, each step's crop drawn anew):
//!
//! * **facial region replacement** ([`replace_region`]): one region of the UV layout
//!   (the dataset's `regions.png`) of another pair, feathered, pasted into all four maps,
//!   after its albedo is colour-matched to the host's skin in that region;
//! * **skin colour transfer** ([`colour_transfer`], Reinhard et al. 2001): the albedo
//!   statistics (mean and standard deviation of each `lαβ` channel over the mask) moved
//!   to another pair's — the same transform on the input and the target albedo, so the
//!   pair stays a pair.

use hifihead_core::colour::{linear_from_srgb, srgb_from_linear};
use hifihead_face::nn::Tensor;
use serde::{Deserialize, Serialize};

use super::dataset::Sample;

/// How often each augmentation runs (probabilities per step).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AugmentOptions {
    pub region_replacement: f64,
    pub colour_transfer: f64,
}

impl Default for AugmentOptions {
    fn default() -> Self {
        AugmentOptions { region_replacement: 0.5, colour_transfer: 0.5 }
    }
}

/// Per-channel mean and standard deviation in `lαβ`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ColourStats {
    pub mean: [f64; 3],
    pub std: [f64; 3],
}

// Reinhard et al. 2001, eqs. 1–6: linear RGB → LMS → log10 → lαβ, and back (the
// paper's inverse matrix is rounded to 4 digits; the exact inverse round-trips).
const RGB_TO_LMS: [[f64; 3]; 3] = [[0.3811, 0.5783, 0.0402], [0.1967, 0.7244, 0.0782], [0.0241, 0.1288, 0.8444]];

fn lms_to_rgb() -> &'static [[f64; 3]; 3] {
    static INV: std::sync::OnceLock<[[f64; 3]; 3]> = std::sync::OnceLock::new();
    INV.get_or_init(|| {
        let m = RGB_TO_LMS;
        let cof = |r: usize, c: usize| {
            let (r1, r2, c1, c2) = ((r + 1) % 3, (r + 2) % 3, (c + 1) % 3, (c + 2) % 3);
            m[r1][c1] * m[r2][c2] - m[r1][c2] * m[r2][c1]
        };
        let det = m[0][0] * cof(0, 0) + m[0][1] * cof(0, 1) + m[0][2] * cof(0, 2);
        [0, 1, 2].map(|r| [0, 1, 2].map(|c| cof(c, r) / det))
    })
}

fn mul(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

/// A domain value (`2v − 1` of an sRGB code) as `lαβ`.
fn lab_from_domain(d: [f32; 3]) -> [f64; 3] {
    let rgb = d.map(|x| (linear_from_srgb(((x + 1.0) * 0.5).clamp(0.0, 1.0)) as f64).max(1e-4));
    let lms = mul(&RGB_TO_LMS, rgb).map(|v| v.max(1e-6).log10());
    let (s3, s6, s2) = (3f64.sqrt(), 6f64.sqrt(), 2f64.sqrt());
    [(lms[0] + lms[1] + lms[2]) / s3, (lms[0] + lms[1] - 2.0 * lms[2]) / s6, (lms[0] - lms[1]) / s2]
}

fn domain_from_lab(l: [f64; 3]) -> [f32; 3] {
    let (a, b, c) = (l[0] / 3f64.sqrt(), l[1] / 6f64.sqrt(), l[2] / 2f64.sqrt());
    let lms = [a + b + c, a + b - c, a - 2.0 * b].map(|v| 10f64.powf(v));
    mul(lms_to_rgb(), lms).map(|v| srgb_from_linear(v.clamp(0.0, 1.0) as f32) * 2.0 - 1.0)
}

fn pixel(t: &Tensor<f32>, k: usize) -> [f32; 3] {
    let p = t.h * t.w;
    [t.data[k], t.data[p + k], t.data[2 * p + k]]
}

/// The `lαβ` statistics of an albedo (domain values) over the texels with weight > 0.5;
/// `None` when fewer than 16 texels count.
pub fn colour_stats(albedo: &Tensor<f32>, weight: &Tensor<f32>) -> Option<ColourStats> {
    let (mut s, mut s2, mut n) = ([0.0f64; 3], [0.0f64; 3], 0usize);
    for k in 0..albedo.h * albedo.w {
        if weight.data[k] <= 0.5 {
            continue;
        }
        let l = lab_from_domain(pixel(albedo, k));
        for c in 0..3 {
            s[c] += l[c];
            s2[c] += l[c] * l[c];
        }
        n += 1;
    }
    if n < 16 {
        return None;
    }
    let mean = s.map(|v| v / n as f64);
    let std = [0, 1, 2].map(|c| (s2[c] / n as f64 - mean[c] * mean[c]).max(0.0).sqrt().max(1e-4));
    Some(ColourStats { mean, std })
}

/// Moves every texel of `albedo` by the Reinhard transform from `from` to `to`,
/// weighted by `weight` (1 = fully; `None` = everywhere).
pub fn apply_transfer(albedo: &mut Tensor<f32>, from: &ColourStats, to: &ColourStats, weight: Option<&Tensor<f32>>) {
    let p = albedo.h * albedo.w;
    for k in 0..p {
        let w = weight.map_or(1.0, |m| m.data[k]);
        if w <= 0.0 {
            continue;
        }
        let d = pixel(albedo, k);
        let l = lab_from_domain(d);
        let moved = [0, 1, 2].map(|c| (l[c] - from.mean[c]) * to.std[c] / from.std[c] + to.mean[c]);
        let out = domain_from_lab(moved);
        for c in 0..3 {
            albedo.data[c * p + k] = d[c] + w * (out[c] - d[c]);
        }
    }
}

/// Skin colour transfer: both albedos of `host` moved to `to` (statistics of the host's
/// target albedo over its mask). Returns whether it ran.
pub fn colour_transfer(host: &mut Sample, to: &ColourStats) -> bool {
    let Some(from) = colour_stats(&host.albedo, &host.mask) else { return false };
    apply_transfer(&mut host.albedo, &from, to, None);
    apply_transfer(&mut host.fitted_albedo, &from, to, None);
    true
}

/// Box blur of a 1-channel tensor with radius `r` (two passes: a soft edge).
fn feather(m: &Tensor<f32>, r: usize) -> Tensor<f32> {
    let (h, w) = (m.h, m.w);
    let pass = |src: &[f32], horizontal: bool| -> Vec<f32> {
        let mut out = vec![0.0f32; h * w];
        for y in 0..h {
            for x in 0..w {
                let (mut s, mut n) = (0.0f32, 0.0f32);
                for d in -(r as isize)..=(r as isize) {
                    let (xx, yy) = if horizontal { (x as isize + d, y as isize) } else { (x as isize, y as isize + d) };
                    if xx >= 0 && yy >= 0 && (xx as usize) < w && (yy as usize) < h {
                        s += src[yy as usize * w + xx as usize];
                        n += 1.0;
                    }
                }
                out[y * w + x] = s / n;
            }
        }
        out
    };
    let mut d = m.data.clone();
    for _ in 0..2 {
        d = pass(&d, true);
        d = pass(&d, false);
    }
    Tensor { c: 1, h, w, data: d }
}

/// Facial region replacement: region `label` of `donor` (same crop of the same UV
/// layout) pasted into `host` with a feathered edge, its albedo first moved to the
/// host's colour statistics there. Returns whether it ran (the region needs ≥ 16
/// texels in both).
pub fn replace_region(host: &mut Sample, donor: &Sample, label: u8) -> bool {
    let Some(regions) = &host.regions else { return false };
    let hard = Tensor {
        c: 1,
        h: regions.h,
        w: regions.w,
        data: regions.data.iter().map(|&v| if v as u8 == label { 1.0 } else { 0.0 }).collect(),
    };
    let (Some(hs), Some(ds)) = (colour_stats(&host.albedo, &hard), colour_stats(&donor.albedo, &hard)) else {
        return false;
    };
    let soft = feather(&hard, (hard.w / 64).max(1));
    let mut d_albedo = donor.albedo.clone();
    let mut d_fitted = donor.fitted_albedo.clone();
    apply_transfer(&mut d_albedo, &ds, &hs, Some(&soft));
    apply_transfer(&mut d_fitted, &ds, &hs, Some(&soft));
    let p = hard.h * hard.w;
    let blend = |h: &mut Tensor<f32>, d: &Tensor<f32>| {
        for c in 0..h.c {
            for k in 0..p {
                let f = soft.data[k];
                let i = c * p + k;
                h.data[i] += f * (d.data[i] - h.data[i]);
            }
        }
    };
    blend(&mut host.albedo, &d_albedo);
    blend(&mut host.fitted_albedo, &d_fitted);
    blend(&mut host.normal, &donor.normal);
    blend(&mut host.fitted_normal, &donor.fitted_normal);
    true
}

/// The region labels present in a crop (ids > 0 with at least 16 texels).
pub fn labels_present(regions: &Tensor<f32>) -> Vec<u8> {
    let mut count = [0usize; 256];
    for &v in &regions.data {
        count[(v.clamp(0.0, 255.0)) as usize] += 1;
    }
    (1..256).filter(|&l| count[l] >= 16).map(|l| l as u8).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(rgb: [f32; 3], side: usize) -> Tensor<f32> {
        let p = side * side;
        Tensor { c: 3, h: side, w: side, data: (0..3 * p).map(|i| rgb[i / p]).collect() }
    }

    #[test]
    fn lab_round_trips_and_transfer_moves_the_statistics() {
        for d in [[-0.2f32, -0.5, -0.7], [0.6, 0.3, 0.1], [0.0, 0.0, 0.0]] {
            let back = domain_from_lab(lab_from_domain(d));
            for c in 0..3 {
                assert!((back[c] - d[c]).abs() < 1e-4, "{d:?} → {back:?}");
            }
        }
        // A two-tone host moved to a two-tone target takes its mean and spread.
        let side = 8;
        let mut a = flat([0.2, 0.0, -0.2], side);
        let mut b = flat([0.7, 0.4, 0.2], side);
        for k in 0..side * side / 2 {
            for c in 0..3 {
                a.data[c * 64 + k] -= 0.1;
                b.data[c * 64 + k] -= 0.3;
            }
        }
        let ones = Tensor { c: 1, h: side, w: side, data: vec![1.0; 64] };
        let (sa, sb) = (colour_stats(&a, &ones).unwrap(), colour_stats(&b, &ones).unwrap());
        apply_transfer(&mut a, &sa, &sb, None);
        let moved = colour_stats(&a, &ones).unwrap();
        for c in 0..3 {
            assert!((moved.mean[c] - sb.mean[c]).abs() < 0.02, "{moved:?} vs {sb:?}");
            assert!((moved.std[c] - sb.std[c]).abs() < 0.02 + 0.1 * sb.std[c], "{moved:?} vs {sb:?}");
        }
    }

    #[test]
    fn region_replacement_pastes_the_donor_region_only() {
        let side = 32;
        let p = side * side;
        let sample = |tone: f32, n: f32| Sample {
            fitted_albedo: flat([tone, tone, tone], side),
            fitted_normal: flat([n, 0.0, 1.0], side),
            albedo: flat([tone, tone, tone], side),
            normal: flat([n, 0.0, 1.0], side),
            mask: Tensor { c: 1, h: side, w: side, data: vec![1.0; p] },
            regions: Some(Tensor {
                c: 1,
                h: side,
                w: side,
                data: (0..p).map(|k| if k % side < 12 { 1.0 } else { 2.0 }).collect(),
            }),
        };
        let mut host = sample(0.2, 0.0);
        let donor = sample(-0.4, 0.5);
        assert_eq!(labels_present(host.regions.as_ref().unwrap()), vec![1, 2]);
        assert!(replace_region(&mut host, &donor, 1));
        // Inside region 1, far from its edge: the donor's normal; region 2 far away: the host's.
        assert!((host.normal.data[side * 16 + 2] - 0.5).abs() < 1e-4);
        assert!(host.normal.data[side * 16 + 30].abs() < 1e-4);
        // The pasted albedo took the host's tone (a flat donor region moved to a flat host).
        assert!((host.albedo.data[side * 16 + 2] - 0.2).abs() < 0.01, "{}", host.albedo.data[side * 16 + 2]);
    }
}
