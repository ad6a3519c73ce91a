//! Camera and depth-sensor effects applied to a rendered frame (see the crate doc).
//!
//! Depth noise model: Nguyen, Izadi & Lovell, "Modeling Kinect Sensor Noise for
//! Improved 3D Reconstruction and Tracking" (3DIMPVT 2012), axial noise
//! `σ_z(z, θ) = 0.0012 + 0.0019·(z − 0.4)² + (0.0001/√z)·θ²/(π/2 − θ)²` metres for
//! z in metres and θ the angle between the surface normal and the camera ray
//! (θ clamped to 80° in the formula). It is a structured-light (Kinect v1)
//! characterisation; TrueDepth is also structured light, with similar order of
//! magnitude at selfie range (1–2 mm at 0.4–0.6 m).

use hifihead_core::{Camera, DepthMap, Image};
use rand::{Rng, RngCore};
use rand_chacha::ChaCha8Rng;

use crate::{CaptureLook, Events};

/// An approximately standard-normal sample from one 64-bit draw (Irwin–Hall, 4 terms).
#[inline]
pub fn fast_normal(rng: &mut ChaCha8Rng) -> f32 {
    let b = rng.next_u64();
    let s = (b & 0xFFFF) + ((b >> 16) & 0xFFFF) + ((b >> 32) & 0xFFFF) + (b >> 48);
    (s as f32 / 65535.0 - 2.0) * 1.732_050_8
}

/// The Nguyen et al. (2012) axial depth noise σ in metres.
pub fn depth_sigma_m(z: f64, theta_rad: f64) -> f64 {
    let th = theta_rad.clamp(0.0, 80f64.to_radians());
    let h = std::f64::consts::FRAC_PI_2 - th;
    0.0012 + 0.0019 * (z - 0.4).powi(2) + 0.0001 / z.max(0.05).sqrt() * th * th / (h * h)
}

/// Linear → 8-bit sRGB table lookup (4096 steps).
fn srgb_table() -> Vec<u8> {
    (0..4096).map(|i| hifihead_core::colour::srgb8_from_linear(i as f32 / 4095.0)).collect()
}

fn box_blur_dir(img: &Image<f32>, len: f64, angle: f64) -> Image<f32> {
    let (w, h) = img.dims();
    let steps = len.round().max(2.0) as i64;
    let (dx, dy) = (angle.cos(), angle.sin());
    let mut out = Image::new(w, h, 3, 0.0f32);
    let offs: Vec<(i64, i64)> = (0..steps)
        .map(|k| {
            let s = k as f64 - (steps - 1) as f64 / 2.0;
            ((s * dx).round() as i64, (s * dy).round() as i64)
        })
        .collect();
    let inv = 1.0 / steps as f32;
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0f32; 3];
            for &(ox, oy) in &offs {
                let sx = (x as i64 + ox).clamp(0, w as i64 - 1) as usize;
                let sy = (y as i64 + oy).clamp(0, h as i64 - 1) as usize;
                let p = img.pixel(sx, sy);
                acc[0] += p[0];
                acc[1] += p[1];
                acc[2] += p[2];
            }
            let o = out.pixel_mut(x, y);
            o[0] = acc[0] * inv;
            o[1] = acc[1] * inv;
            o[2] = acc[2] * inv;
        }
    }
    out
}

/// The colour camera: auto-exposure on the subject (`foreground`, one flag per
/// pixel), white balance with a slow drift, directional motion blur on flagged
/// frames, vignetting, read + shot noise, 8-bit sRGB. `rgb` is linear radiance.
pub(crate) fn colour_frame(
    rgb: &Image<f32>,
    foreground: &[bool],
    look: &CaptureLook,
    events: &Events,
    i: usize,
    rng: &mut ChaCha8Rng,
) -> Image<u8> {
    let (w, h) = rgb.dims();
    // Metering: half on the subject, half on the whole frame (a phone's face-priority
    // auto-exposure brightens a dark face only part of the way).
    let (mut fg_lum, mut fg_n, mut all_lum) = (0f64, 0usize, 0f64);
    for (k, &f) in foreground.iter().enumerate() {
        let p = rgb.pixel(k % w, k / w);
        let l = (0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]) as f64;
        all_lum += l;
        if f {
            fg_lum += l;
            fg_n += 1;
        }
    }
    let all = (all_lum / foreground.len().max(1) as f64) as f32;
    let mean = if fg_n > 0 { 0.5 * (fg_lum / fg_n as f64) as f32 + 0.5 * all } else { all };
    let gain = (look.exposure_target / mean.max(1e-3)).clamp(0.5, 2.5);
    let wb: [f32; 3] = [0, 1, 2].map(|c| look.wb[c] * (1.0 + 0.01 * (i as f32 * 0.05 + c as f32 * 2.0).sin()));
    let (bl, ba) = events.blur[i];
    let blurred;
    let col = if bl > 0.0 {
        blurred = box_blur_dir(rgb, bl, ba);
        &blurred
    } else {
        rgb
    };
    let table = srgb_table();
    let mut out = Image::new(w, h, 3, 0u8);
    let (cx, cy) = ((w as f32 - 1.0) / 2.0, (h as f32 - 1.0) / 2.0);
    let r2max = cx * cx + cy * cy;
    for y in 0..h {
        for x in 0..w {
            let dx = x as f32 - cx;
            let dy = y as f32 - cy;
            let vig = 1.0 - 0.25 * (dx * dx + dy * dy) / r2max;
            let p = col.pixel(x, y);
            let o = out.pixel_mut(x, y);
            for c in 0..3 {
                let v = (p[c] * gain * wb[c] * vig).max(0.0);
                // Highlights roll off softly above 0.85 (the camera's tone curve).
                let v = if v < 0.85 { v } else { 0.85 + 0.15 * (1.0 - (-(v - 0.85) / 0.15).exp()) };
                let sd = (0.0001 + 0.002 * v).sqrt();
                let v = (v + sd * fast_normal(rng)).clamp(0.0, 1.0);
                o[c] = table[(v * 4095.0 + 0.5) as usize];
            }
        }
    }
    out
}

/// Parameters of the depth sensor model (see [`depth_frame`]).
#[derive(Clone, Copy, Debug)]
pub struct DepthSensor {
    /// Projector–camera baseline (metres, along +x): the background beside a
    /// foreground edge that the projector cannot see is a hole.
    pub baseline_m: f64,
    /// Fraction of the projector-shadow pixels that are holes.
    pub shadow_holes: f64,
    /// Spacing (pixels) of the grid the axial noise is interpolated from (the dot
    /// pattern: the noise is spatially correlated, as in the TrueDepth sample).
    pub noise_cell_px: usize,
    /// Share of the axial σ that is white (per pixel) rather than correlated.
    pub white_share: f64,
    /// σ (pixels) of the lateral jitter of depth edges.
    pub edge_jitter_px: f64,
    /// Fraction of edge pixels that mix the two depths (flying pixels).
    pub flying: f64,
    /// Noise multiplier and hole fraction on hair.
    pub hair_noise: f64,
    pub hair_holes: f64,
}

impl Default for DepthSensor {
    fn default() -> Self {
        DepthSensor {
            baseline_m: 0.01,
            shadow_holes: 0.6,
            noise_cell_px: 4,
            white_share: 0.25,
            edge_jitter_px: 0.7,
            flying: 0.3,
            hair_noise: 4.0,
            hair_holes: 0.12,
        }
    }
}

/// The depth sensor: true camera-frame z per pixel of the depth camera (`z_true`, NaN
/// where nothing), the surface normal (camera frame) and the per-pixel `hair` flag →
/// measured depth in metres (NaN = invalid). In order: lateral edge jitter (a pixel
/// within 2 px of a > 15 mm jump reads the depth `edge_jitter_px`-σ pixels away,
/// `flying` of them a random mix of the two depths); projector shadow (background
/// pixels within `f·b·(1/z_fg − 1/z_bg)` pixels on the −x side of a foreground edge,
/// `shadow_holes` of them invalid); grazing-angle holes (θ > 72°, certain beyond 82°);
/// hair (`hair_holes` invalid, σ × `hair_noise`); 0.2 % speckle dropouts (2×2); axial
/// noise σ_z(z, θ) of [`depth_sigma_m`], of which `white_share` white and the rest
/// bilinearly interpolated from a `noise_cell_px` grid; 0.1 mm quantisation.
#[allow(clippy::too_many_arguments)]
pub(crate) fn depth_frame(
    cam: &Camera,
    z_true: &Image<f32>,
    normal: &Image<f32>,
    hair: &[bool],
    sensor: &DepthSensor,
    rng: &mut ChaCha8Rng,
) -> DepthMap {
    let (w, h) = z_true.dims();
    let get = |x: i64, y: i64| -> f32 {
        if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
            f32::NAN
        } else {
            z_true.get(x as usize, y as usize, 0)
        }
    };
    // Correlated noise grid.
    let cell = sensor.noise_cell_px.max(1);
    let (gw, gh) = (w / cell + 2, h / cell + 2);
    let grid: Vec<f32> = (0..gw * gh).map(|_| fast_normal(rng)).collect();
    let corr = |x: usize, y: usize| -> f32 {
        let (fx, fy) = (x as f32 / cell as f32, y as f32 / cell as f32);
        let (x0, y0) = (fx.floor() as usize, fy.floor() as usize);
        let (tx, ty) = (fx - x0 as f32, fy - y0 as f32);
        let g = |i: usize, j: usize| grid[j.min(gh - 1) * gw + i.min(gw - 1)];
        // Bilinear interpolation shrinks the variance; 1/√(mean weight²) restores it.
        let v = (g(x0, y0) * (1.0 - tx) + g(x0 + 1, y0) * tx) * (1.0 - ty)
            + (g(x0, y0 + 1) * (1.0 - tx) + g(x0 + 1, y0 + 1) * tx) * ty;
        let k = ((1.0 - tx).powi(2) + tx * tx) * ((1.0 - ty).powi(2) + ty * ty);
        v / k.max(1e-3).sqrt()
    };
    let mut d = DepthMap::new(w, h, 1, f32::NAN);
    let mut speckle = vec![false; w * h];
    for _ in 0..(w * h / 2000) {
        let (x, y) = (rng.gen_range(0..w), rng.gen_range(0..h));
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            if x + dx < w && y + dy < h {
                speckle[(y + dy) * w + x + dx] = true;
            }
        }
    }
    let ws = sensor.white_share.clamp(0.0, 1.0) as f32;
    let wc = (1.0 - ws * ws).sqrt();
    for y in 0..h {
        for x in 0..w {
            let (xi, yi) = (x as i64, y as i64);
            let z0 = get(xi, yi);
            let r: f64 = rng.gen();
            // Edges: the largest jump within 2 px.
            let mut nb = z0;
            for dy in -2i64..=2 {
                for dx in -2i64..=2 {
                    let zn = get(xi + dx, yi + dy);
                    if zn.is_finite() && (!nb.is_finite() || (zn - z0).abs() > (nb - z0).abs()) {
                        nb = zn;
                    }
                }
            }
            let edge = z0.is_finite() && nb.is_finite() && (nb - z0).abs() > 0.015;
            let mut z = z0;
            if edge {
                let jx = (sensor.edge_jitter_px as f32 * fast_normal(rng)).round() as i64;
                let jy = (sensor.edge_jitter_px as f32 * fast_normal(rng)).round() as i64;
                let zj = get(xi + jx, yi + jy);
                if zj.is_finite() {
                    z = zj;
                }
                if r < sensor.flying {
                    let u: f32 = rng.gen();
                    z = z0 + u * (nb - z0);
                }
            }
            if !z.is_finite() {
                continue;
            }
            // Projector shadow: a nearer surface up to `reach` pixels to the −x side.
            if r < sensor.shadow_holes {
                let mut shadowed = false;
                for k in 1..=12i64 {
                    let zn = get(xi - k, yi);
                    if zn.is_finite() && zn < z - 0.02 {
                        let reach = cam.fx * sensor.baseline_m * (1.0 / zn as f64 - 1.0 / z as f64);
                        if (k as f64) <= reach {
                            shadowed = true;
                            break;
                        }
                    }
                }
                if shadowed {
                    continue;
                }
            }
            let n = normal.pixel(x, y);
            let theta = if n.iter().any(|v| *v != 0.0) {
                let rx = (x as f64 - cam.cx) / cam.fx;
                let ry = (y as f64 - cam.cy) / cam.fy;
                let l = (rx * rx + ry * ry + 1.0).sqrt();
                ((n[0] as f64 * rx + n[1] as f64 * ry + n[2] as f64) / l).abs().min(1.0).acos()
            } else {
                0.2
            };
            let deg = theta.to_degrees();
            let r2: f64 = rng.gen();
            if deg > 72.0 && r2 < (deg - 72.0) / 10.0 {
                continue;
            }
            let on_hair = hair.get(y * w + x).copied().unwrap_or(false);
            if (on_hair && r2 < sensor.hair_holes) || speckle[y * w + x] || (z > 1.2 && r2 > 0.9) {
                continue;
            }
            let mut sd = depth_sigma_m(z as f64, theta) as f32;
            if on_hair {
                sd *= sensor.hair_noise as f32;
            }
            let zn = z + sd * (wc * corr(x, y) + ws * fast_normal(rng));
            d.set(x, y, 0, (zn * 10_000.0).round() / 10_000.0);
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn noise_model_values() {
        // Nguyen et al. 2012: 1.2 mm at 0.4 m frontal, growing with z².
        assert!((depth_sigma_m(0.4, 0.0) - 0.0012).abs() < 1e-12);
        assert!((depth_sigma_m(1.0, 0.0) - (0.0012 + 0.0019 * 0.36)).abs() < 1e-12);
        assert!(depth_sigma_m(0.5, 1.2) > depth_sigma_m(0.5, 0.3));
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let v: Vec<f32> = (0..20000).map(|_| fast_normal(&mut rng)).collect();
        let m = v.iter().sum::<f32>() / v.len() as f32;
        let s = (v.iter().map(|x| (x - m) * (x - m)).sum::<f32>() / v.len() as f32).sqrt();
        assert!(m.abs() < 0.03 && (s - 1.0).abs() < 0.03, "{m} {s}");
    }
}
