//! The motion-blur score of paper §4: the variance of the Laplacian-of-Gaussian
//! response (larger = sharper), over the face.
//!
//! The score is computed on the luma of the 8-bit frame inside the box of the inner
//! landmarks (17–67, brows to chin-less mouth) grown by 10 %. The Gaussian's σ follows
//! the face's size (σ = [`SIGMA_PER_FACE_WIDTH`] × box width, at least 0.8 px) and
//! the response is scale-normalised (σ²·∇²G), so a face seen closer (more pixels, less
//! detail per pixel) scores the same as the same face farther away: scores of frames
//! at different distances are comparable.

use hifihead_core::Image;

/// σ of the Gaussian as a fraction of the inner-face box width (≈ 1.2 px for a
/// 120-px-wide inner face at 0.45 m).
pub const SIGMA_PER_FACE_WIDTH: f64 = 0.01;

/// The box of points 17–67 grown by 10 % and clipped to the image: `[x0, y0, x1, y1]`
/// (inclusive-exclusive), `None` when it is empty, the points are not finite, or the box
/// is 8 px or less on a side (too small to score). Fewer than 68 points: all of them.
pub fn inner_face_box(landmarks: &[[f64; 2]], width: usize, height: usize) -> Option<[usize; 4]> {
    let range = if landmarks.len() >= 68 { 17..68 } else { 0..landmarks.len() };
    landmark_box(landmarks, range, 0.1, width, height).filter(|b| b[2] > b[0] + 8 && b[3] > b[1] + 8)
}

/// The box of landmarks `range` grown by `grow` (a fraction of its size on each side)
/// and clipped to `w`×`h`: `[x0, y0, x1, y1]` (inclusive-exclusive), `None` when the
/// range is empty or out of bounds, a point is not finite, or the clipped box is empty.
pub fn landmark_box(
    lm: &[[f64; 2]],
    range: std::ops::Range<usize>,
    grow: f64,
    w: usize,
    h: usize,
) -> Option<[usize; 4]> {
    let pts = lm.get(range)?;
    if pts.is_empty() || pts.iter().flatten().any(|v| !v.is_finite()) {
        return None;
    }
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in pts {
        x0 = x0.min(p[0]);
        y0 = y0.min(p[1]);
        x1 = x1.max(p[0]);
        y1 = y1.max(p[1]);
    }
    let (gw, gh) = (grow * (x1 - x0), grow * (y1 - y0));
    let c = |v: f64, hi: usize| v.clamp(0.0, hi as f64) as usize;
    let b = [c(x0 - gw, w), c(y0 - gh, h), c(x1 + gw + 1.0, w), c(y1 + gh + 1.0, h)];
    (b[2] > b[0] && b[3] > b[1]).then_some(b)
}

/// Gaussian taps of σ (radius ⌈3σ⌉), normalised.
fn gaussian(sigma: f64) -> Vec<f32> {
    let r = (3.0 * sigma).ceil() as i64;
    let mut k: Vec<f32> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32).collect();
    let s: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    k
}

/// Variance of σ²·∇²(G_σ * luma) over `rect` of an 8-bit RGB (or grey) frame, luma in
/// [0, 1]; σ from the box width. `NaN` when the box is too small.
pub fn log_variance(frame: &Image<u8>, rect: [usize; 4]) -> f64 {
    let [x0, y0, x1, y1] = rect;
    let (w, h) = (x1.saturating_sub(x0), y1.saturating_sub(y0));
    if w < 8 || h < 8 || x1 > frame.width() || y1 > frame.height() {
        return f64::NAN;
    }
    let sigma = (SIGMA_PER_FACE_WIDTH * w as f64).max(0.8);
    let k = gaussian(sigma);
    let r = k.len() / 2;
    let c = frame.channels();
    // Luma of the box plus a margin of r + 1 (clamped at the image border).
    let m = r + 1;
    let (bw, bh) = (w + 2 * m, h + 2 * m);
    let mut luma = vec![0f32; bw * bh];
    for yy in 0..bh {
        let sy = (y0 as i64 + yy as i64 - m as i64).clamp(0, frame.height() as i64 - 1) as usize;
        for xx in 0..bw {
            let sx = (x0 as i64 + xx as i64 - m as i64).clamp(0, frame.width() as i64 - 1) as usize;
            let p = frame.pixel(sx, sy);
            luma[yy * bw + xx] = if c >= 3 {
                (0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32) / 255.0
            } else {
                p[0] as f32 / 255.0
            };
        }
    }
    // Separable Gaussian (valid region shrinks by r on each side).
    let mut tmp = vec![0f32; bw * bh];
    for yy in 0..bh {
        for xx in r..bw - r {
            let mut s = 0.0;
            for (t, kv) in k.iter().enumerate() {
                s += kv * luma[yy * bw + xx + t - r];
            }
            tmp[yy * bw + xx] = s;
        }
    }
    let mut g = vec![0f32; bw * bh];
    for yy in r..bh - r {
        for xx in r..bw - r {
            let mut s = 0.0;
            for (t, kv) in k.iter().enumerate() {
                s += kv * tmp[(yy + t - r) * bw + xx];
            }
            g[yy * bw + xx] = s;
        }
    }
    // 5-point Laplacian over the box itself, scale-normalised.
    let s2 = (sigma * sigma) as f32;
    let (mut sum, mut sum2, mut n) = (0f64, 0f64, 0f64);
    for yy in m..m + h {
        for xx in m..m + w {
            let i = yy * bw + xx;
            let l = s2 * (g[i - 1] + g[i + 1] + g[i - bw] + g[i + bw] - 4.0 * g[i]);
            sum += l as f64;
            sum2 += (l as f64) * (l as f64);
            n += 1.0;
        }
    }
    let mean = sum / n;
    (sum2 / n - mean * mean).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checker(blur: usize) -> Image<u8> {
        let (w, h) = (120, 100);
        let mut img = Image::new(w, h, 3, 0u8);
        for y in 0..h {
            for x in 0..w {
                // Horizontal box blur of a fine checkerboard.
                let mut s = 0.0;
                for d in 0..=blur {
                    let xx = x + d;
                    s += if ((xx / 3) + (y / 3)) % 2 == 0 { 220.0 } else { 30.0 };
                }
                let v = (s / (blur + 1) as f64) as u8;
                for c in 0..3 {
                    img.set(x, y, c, v);
                }
            }
        }
        img
    }

    #[test]
    fn sharper_scores_higher() {
        let rect = [10, 10, 110, 90];
        let sharp = log_variance(&checker(0), rect);
        let blurred = log_variance(&checker(8), rect);
        assert!(sharp > 2.0 * blurred, "sharp {sharp} blurred {blurred}");
        assert!(log_variance(&checker(0), [0, 0, 4, 4]).is_nan());
    }
}
