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

/// Turns a rendered frame into what a phone would record: 8-bit sRGB colour and depth in metres.
pub(crate) fn make_frame(
    cam: &Camera,
    rgb: &Image<f32>,
    depth: &Image<f32>,
    normal: &Image<f32>,
    look: &CaptureLook,
    events: &Events,
    i: usize,
    _n: usize,
    rng: &mut ChaCha8Rng,
) -> (Image<u8>, DepthMap) {
    let (w, h) = rgb.dims();
    // Background wall: colour and depth.
    let mut col = rgb.clone();
    let mut z_true = depth.clone();
    let (mut fg_lum, mut fg_n) = (0f64, 0usize);
    for y in 0..h {
        for x in 0..w {
            let u = (x as f64 - cam.cx) / cam.fx;
            let v = (y as f64 - cam.cy) / cam.fy;
            if depth.get(x, y, 0).is_finite() {
                let p = rgb.pixel(x, y);
                fg_lum += (0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]) as f64;
                fg_n += 1;
                continue;
            }
            let zw = look.wall_z * (1.0 + look.wall_tilt[0] * u + look.wall_tilt[1] * v);
            z_true.set(x, y, 0, zw as f32);
            let pattern = 0.85
                + 0.1 * ((u * 7.0).sin() * (v * 5.0).cos()) as f32
                + if (u * 3.0 + 10.0).fract() < 0.08 { 0.1 } else { 0.0 };
            for c in 0..3 {
                col.set(x, y, c, look.wall_rgb[c] * pattern);
            }
        }
    }
    // Auto-exposure on the face, white balance with a slow drift, vignetting.
    let mean = if fg_n > 0 { (fg_lum / fg_n as f64) as f32 } else { look.exposure_target };
    let gain = (look.exposure_target / mean.max(1e-3)).clamp(0.5, 3.0);
    let wb: [f32; 3] = [0, 1, 2].map(|c| look.wb[c] * (1.0 + 0.01 * (i as f32 * 0.05 + c as f32 * 2.0).sin()));
    let (bl, ba) = events.blur[i];
    if bl > 0.0 {
        col = box_blur_dir(&col, bl, ba);
    }
    let table = srgb_table();
    let mut out = Image::new(w, h, 3, 0u8);
    let r2max = (cam.cx * cam.cx + cam.cy * cam.cy) as f32;
    for y in 0..h {
        for x in 0..w {
            let dx = x as f32 - cam.cx as f32;
            let dy = y as f32 - cam.cy as f32;
            let vig = 1.0 - 0.25 * (dx * dx + dy * dy) / r2max;
            let p = col.pixel(x, y);
            let o = out.pixel_mut(x, y);
            for c in 0..3 {
                let v = (p[c] * gain * wb[c] * vig).max(0.0);
                let sd = (0.0001 + 0.002 * v).sqrt();
                let v = (v + sd * fast_normal(rng)).clamp(0.0, 1.0);
                o[c] = table[(v * 4095.0 + 0.5) as usize];
            }
        }
    }
    // Depth.
    let mut d = z_true.clone();
    let get = |x: usize, y: usize| z_true.get(x, y, 0);
    for y in 0..h {
        for x in 0..w {
            let z = get(x, y);
            // Edge: the neighbour with the largest jump.
            let mut nb = z;
            for (nx, ny) in [(x.wrapping_sub(1), y), (x + 1, y), (x, y.wrapping_sub(1)), (x, y + 1)] {
                if nx < w && ny < h {
                    let zn = get(nx, ny);
                    if (zn - z).abs() > (nb - z).abs() {
                        nb = zn;
                    }
                }
            }
            let r: f32 = rng.gen();
            if (nb - z).abs() > 0.015 {
                if r < 0.35 {
                    d.set(x, y, 0, f32::NAN);
                    continue;
                } else if r < 0.6 {
                    let u: f32 = rng.gen();
                    d.set(x, y, 0, z + u * (nb - z));
                    continue;
                }
            }
            // Grazing angle.
            let theta = if depth.get(x, y, 0).is_finite() {
                let n = normal.pixel(x, y);
                let rx = (x as f64 - cam.cx) / cam.fx;
                let ry = (y as f64 - cam.cy) / cam.fy;
                let l = (rx * rx + ry * ry + 1.0).sqrt();
                let c = ((n[0] as f64 * rx + n[1] as f64 * ry + n[2] as f64) / l).abs().min(1.0);
                c.acos()
            } else {
                0.2
            };
            let deg = theta.to_degrees();
            if deg > 72.0 && (r as f64) < ((deg - 72.0) / 10.0) {
                d.set(x, y, 0, f32::NAN);
                continue;
            }
            if r > 0.995 || (z > 1.2 && r > 0.9) {
                d.set(x, y, 0, f32::NAN);
                continue;
            }
            let sd = depth_sigma_m(z as f64, theta) as f32;
            let zn = z + sd * fast_normal(rng);
            d.set(x, y, 0, (zn * 1000.0).round() / 1000.0);
        }
    }
    (out, d)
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
