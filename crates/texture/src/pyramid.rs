//! Image pyramids and the map operations of the stage: Gaussian/Laplacian pyramids
//! (Burt & Adelson 1983, 5-tap binomial kernel), pull-push hole filling (Gortler et
//! al. 1996), box blur and bilinear resizing with the pixel-centre convention.
//!
//! All images are `Image<f32>` with any number of channels; every operation is
//! separable and runs over rows in parallel.

use rayon::prelude::*;

use hifihead_core::Image;

/// The 5-tap binomial kernel `[1 4 6 4 1] / 16`.
const K5: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];

#[inline]
fn clampi(i: i64, n: usize) -> usize {
    i.clamp(0, n as i64 - 1) as usize
}

/// Blurs with the binomial kernel and keeps every second texel: side `⌈n / 2⌉`.
pub fn reduce(img: &Image<f32>) -> Image<f32> {
    let (w, h, c) = (img.width(), img.height(), img.channels());
    let (w2, h2) = (w.div_ceil(2).max(1), h.div_ceil(2).max(1));
    // Horizontal: w → w2, all rows.
    let mut tmp = Image::new(w2, h, c, 0.0f32);
    tmp.data_mut().par_chunks_mut(w2 * c).enumerate().for_each(|(y, row)| {
        let src = &img.data()[y * w * c..(y + 1) * w * c];
        for x in 0..w2 {
            for (k, &f) in K5.iter().enumerate() {
                let sx = clampi(2 * x as i64 + k as i64 - 2, w);
                for ch in 0..c {
                    row[x * c + ch] += f * src[sx * c + ch];
                }
            }
        }
    });
    // Vertical: h → h2.
    let mut out = Image::new(w2, h2, c, 0.0f32);
    out.data_mut().par_chunks_mut(w2 * c).enumerate().for_each(|(y, row)| {
        for (k, &f) in K5.iter().enumerate() {
            let sy = clampi(2 * y as i64 + k as i64 - 2, h);
            let src = &tmp.data()[sy * w2 * c..(sy + 1) * w2 * c];
            for (o, s) in row.iter_mut().zip(src) {
                *o += f * s;
            }
        }
    });
    out
}

/// The taps of the binomial expand for output index `x` (source index, weight),
/// normalised to sum 1 (so constants stay constant at the borders too).
fn expand_taps(x: usize, n_src: usize) -> ([(usize, f32); 3], usize) {
    let mut taps = [(0usize, 0.0f32); 3];
    let mut m = 0;
    let mut sum = 0.0;
    // out(x) = Σ_j K5[x − 2j + 2] · src(j)
    let lo = (x as i64 - 2).div_euclid(2).max(0);
    let hi = ((x as i64 + 2) / 2).min(n_src as i64 - 1);
    for j in lo..=hi {
        let k = x as i64 - 2 * j + 2;
        if (0..5).contains(&k) && m < 3 {
            taps[m] = (j as usize, K5[k as usize]);
            sum += K5[k as usize];
            m += 1;
        }
    }
    for t in taps.iter_mut().take(m) {
        t.1 /= sum;
    }
    (taps, m)
}

/// The inverse step of [`reduce`]: interpolates `img` up to `width × height` with the
/// binomial kernel.
pub fn expand(img: &Image<f32>, width: usize, height: usize) -> Image<f32> {
    let (w, h, c) = (img.width(), img.height(), img.channels());
    let mut tmp = Image::new(width, h, c, 0.0f32);
    tmp.data_mut().par_chunks_mut(width * c).enumerate().for_each(|(y, row)| {
        let src = &img.data()[y * w * c..(y + 1) * w * c];
        for x in 0..width {
            let (taps, m) = expand_taps(x, w);
            for &(j, f) in &taps[..m] {
                for ch in 0..c {
                    row[x * c + ch] += f * src[j * c + ch];
                }
            }
        }
    });
    let mut out = Image::new(width, height, c, 0.0f32);
    out.data_mut().par_chunks_mut(width * c).enumerate().for_each(|(y, row)| {
        let (taps, m) = expand_taps(y, h);
        for &(j, f) in &taps[..m] {
            let src = &tmp.data()[j * width * c..(j + 1) * width * c];
            for (o, s) in row.iter_mut().zip(src) {
                *o += f * s;
            }
        }
    });
    out
}

/// `levels` images, the first `img` itself, each next one [`reduce`]d.
pub fn gaussian_pyramid(img: &Image<f32>, levels: usize) -> Vec<Image<f32>> {
    let mut p = vec![img.clone()];
    while p.len() < levels.max(1) {
        let next = reduce(p.last().unwrap_or(img));
        p.push(next);
    }
    p
}

/// The Laplacian pyramid: band `k` = `G_k − expand(G_{k+1})`, the last level the
/// coarsest Gaussian level itself. [`collapse`] inverts it exactly.
pub fn laplacian_pyramid(img: &Image<f32>, levels: usize) -> Vec<Image<f32>> {
    let g = gaussian_pyramid(img, levels);
    let mut out = Vec::with_capacity(g.len());
    for k in 0..g.len() {
        if k + 1 == g.len() {
            out.push(g[k].clone());
        } else {
            let up = expand(&g[k + 1], g[k].width(), g[k].height());
            let mut band = g[k].clone();
            for (b, u) in band.data_mut().iter_mut().zip(up.data()) {
                *b -= u;
            }
            out.push(band);
        }
    }
    out
}

/// Sums a Laplacian pyramid back into an image.
pub fn collapse(pyr: &[Image<f32>]) -> Image<f32> {
    let Some(mut acc) = pyr.last().cloned() else { return Image::new(0, 0, 1, 0.0) };
    for band in pyr.iter().rev().skip(1) {
        let mut up = expand(&acc, band.width(), band.height());
        for (u, b) in up.data_mut().iter_mut().zip(band.data()) {
            *u += b;
        }
        acc = up;
    }
    acc
}

/// Fills texels of low weight from their neighbourhood (pull-push): `weight` (one
/// channel, in [0, 1]) says how much each texel's own value counts; texels of weight 0
/// take a smooth interpolation of the weighted values around them, at any distance.
/// Where no texel has weight the result is 0.
pub fn pull_push(values: &Image<f32>, weight: &Image<f32>) -> Image<f32> {
    let (w, h, c) = (values.width(), values.height(), values.channels());
    if w <= 1 && h <= 1 {
        return values.map(|v| v * weight.data().first().copied().unwrap_or(0.0).clamp(0.0, 1.0));
    }
    // Pull: premultiplied 2×2 sums.
    let (w2, h2) = (w.div_ceil(2), h.div_ceil(2));
    let mut cv = Image::new(w2, h2, c, 0.0f32);
    let mut cw = Image::new(w2, h2, 1, 0.0f32);
    cv.data_mut().par_chunks_mut(w2 * c).zip(cw.data_mut().par_chunks_mut(w2)).enumerate().for_each(|(y, (vr, wr))| {
        for x in 0..w2 {
            let mut sw = 0.0f32;
            let mut sv = [0.0f32; 4];
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let (sx, sy) = (2 * x + dx, 2 * y + dy);
                if sx >= w || sy >= h {
                    continue;
                }
                let wt = weight.get(sx, sy, 0).clamp(0.0, 1.0);
                sw += wt;
                for ch in 0..c.min(4) {
                    sv[ch] += wt * values.get(sx, sy, ch);
                }
            }
            if sw > 0.0 {
                for ch in 0..c.min(4) {
                    vr[x * c + ch] = sv[ch] / sw;
                }
            }
            wr[x] = sw.min(1.0);
        }
    });
    let coarse = pull_push(&cv, &cw);
    // Push: blend each texel with the interpolated coarse level by its weight.
    let mut out = values.clone();
    out.data_mut().par_chunks_mut(w * c).enumerate().for_each(|(y, row)| {
        let ys = (y as f32 - 0.5) / 2.0;
        for x in 0..w {
            let wt = weight.get(x, y, 0).clamp(0.0, 1.0);
            if wt >= 1.0 {
                continue;
            }
            let xs = (x as f32 - 0.5) / 2.0;
            for ch in 0..c {
                let up = coarse.sample_bilinear(xs, ys, ch);
                row[x * c + ch] = wt * row[x * c + ch] + (1.0 - wt) * up;
            }
        }
    });
    out
}

/// The bounding box `(x0, y0, x1, y1)` (inclusive) of the texels of the first channel
/// above `above`, grown by `margin` and clamped to the image; `None` when there are none.
pub fn bounds_above(img: &Image<f32>, above: f32, margin: usize) -> Option<(usize, usize, usize, usize)> {
    let (w, h) = img.dims();
    let c = img.channels().max(1);
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0usize, 0usize);
    for (k, px) in img.data().chunks(c).enumerate() {
        if px[0] > above {
            let (x, y) = (k % w, k / w);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
        }
    }
    (x0 != usize::MAX).then(|| {
        (x0.saturating_sub(margin), y0.saturating_sub(margin), (x1 + margin).min(w - 1), (y1 + margin).min(h - 1))
    })
}

/// Box blur of radius `r` (a `(2r + 1)²` mean, the window clamped at the borders).
pub fn box_blur(img: &Image<f32>, r: usize) -> Image<f32> {
    box_blur_xy(img, r, r)
}

/// Box blur with separate radii along x and y.
pub fn box_blur_xy(img: &Image<f32>, rx: usize, ry: usize) -> Image<f32> {
    blur_passes(img, rx, ry, 1)
}

/// Two box passes of radius `r` (≈ a Gaussian of σ ≈ 0.8 r): `box_blur(&box_blur(img, r), r)`
/// with one image less and the horizontal passes fused.
pub fn box_blur2(img: &Image<f32>, r: usize) -> Image<f32> {
    blur_passes(img, r, r, 2)
}

/// Two box passes with separate radii along x and y (as [`box_blur2`]).
pub fn box_blur2_xy(img: &Image<f32>, rx: usize, ry: usize) -> Image<f32> {
    blur_passes(img, rx, ry, 2)
}

/// `passes` box passes of radii `rx × ry`: the horizontal ones row by row in place, the
/// vertical ones as running sums over bands of rows (in parallel). Every pass is a
/// running sum in f64: its cost does not grow with the radius.
fn blur_passes(img: &Image<f32>, rx: usize, ry: usize, passes: usize) -> Image<f32> {
    let (w, h, c) = (img.width(), img.height(), img.channels());
    if w == 0 || h == 0 || c == 0 {
        return img.clone();
    }
    let mut cur = Image::new(w, h, c, 0.0f32);
    cur.data_mut().par_chunks_mut(w * c).enumerate().for_each_init(
        || (vec![0.0f32; w * c], vec![0.0f64; c]),
        |(buf, acc), (y, row)| {
            row.copy_from_slice(&img.data()[y * w * c..(y + 1) * w * c]);
            for _ in 0..passes {
                buf.copy_from_slice(row);
                box_row(buf, row, c, rx, acc);
            }
        },
    );
    for _ in 0..passes {
        cur = box_columns(&cur, ry);
    }
    cur
}

/// The box mean of radius `r` along one row of `c` interleaved channels, the window
/// clamped at the ends (`acc`: `c` scratch sums).
pub(crate) fn box_row(src: &[f32], out: &mut [f32], c: usize, r: usize, acc: &mut [f64]) {
    let w = src.len() / c.max(1);
    if w == 0 {
        return;
    }
    acc.iter_mut().for_each(|a| *a = 0.0);
    for x in 0..r.min(w - 1) + 1 {
        for ch in 0..c {
            acc[ch] += src[x * c + ch] as f64;
        }
    }
    for x in 0..w {
        if x > 0 {
            if x + r < w {
                for ch in 0..c {
                    acc[ch] += src[(x + r) * c + ch] as f64;
                }
            }
            if x > r {
                for ch in 0..c {
                    acc[ch] -= src[(x - r - 1) * c + ch] as f64;
                }
            }
        }
        let n = ((x + r).min(w - 1) - x.saturating_sub(r) + 1) as f64;
        for ch in 0..c {
            out[x * c + ch] = (acc[ch] / n) as f32;
        }
    }
}

/// The box mean of radius `r` down the columns: bands of rows in parallel, each a
/// running sum of whole rows.
pub(crate) fn box_columns(img: &Image<f32>, r: usize) -> Image<f32> {
    let (w, h, c) = (img.width(), img.height(), img.channels());
    let stride = w * c;
    // A fixed band height (not one per thread): the sums, and so the result to the
    // last bit, are the same on any number of cores.
    let band = 64;
    let src = img.data();
    let mut out = Image::new(w, h, c, 0.0f32);
    out.data_mut().par_chunks_mut(band * stride).enumerate().for_each(|(b, rows)| {
        let y0 = b * band;
        let mut acc = vec![0.0f64; stride];
        for sy in y0.saturating_sub(r)..(y0 + r + 1).min(h) {
            for (a, &v) in acc.iter_mut().zip(&src[sy * stride..(sy + 1) * stride]) {
                *a += v as f64;
            }
        }
        for (i, row) in rows.chunks_mut(stride).enumerate() {
            let y = y0 + i;
            if i > 0 {
                if y + r < h {
                    for (a, &v) in acc.iter_mut().zip(&src[(y + r) * stride..(y + r + 1) * stride]) {
                        *a += v as f64;
                    }
                }
                if y > r {
                    for (a, &v) in acc.iter_mut().zip(&src[(y - r - 1) * stride..(y - r) * stride]) {
                        *a -= v as f64;
                    }
                }
            }
            let inv = 1.0 / ((y + r).min(h - 1) - y.saturating_sub(r) + 1) as f64;
            for (o, &a) in row.iter_mut().zip(acc.iter()) {
                *o = (a * inv) as f32;
            }
        }
    });
    out
}

/// Bilinear resize with the pixel-centre mapping (as `Image::resize_bilinear`: source
/// coordinate `(x + ½)·w_src/w_dst − ½`, clamped at the border), in parallel over rows.
pub fn resize(img: &Image<f32>, width: usize, height: usize) -> Image<f32> {
    if img.dims() == (width, height) {
        return img.clone();
    }
    let c = img.channels();
    let cols = bilinear_taps(img.width(), width);
    let rows = bilinear_taps(img.height(), height);
    let mut out = Image::new(width, height, c, 0.0f32);
    out.data_mut().par_chunks_mut(width * c).zip(rows.par_iter()).for_each(|(row, &ty)| {
        resample_row(img, &cols, ty, row);
    });
    out
}

/// Per destination index of a bilinear resize from `src` to `dst` samples ([`resize`]'s
/// mapping): the two source indices and the weight of the second.
pub fn bilinear_taps(src: usize, dst: usize) -> Vec<(usize, usize, f32)> {
    let scale = src as f32 / dst.max(1) as f32;
    (0..dst)
        .map(|x| {
            let xs = ((x as f32 + 0.5) * scale - 0.5).clamp(0.0, src.saturating_sub(1) as f32);
            let x0 = xs.floor() as usize;
            (x0, (x0 + 1).min(src.saturating_sub(1)), xs - x0 as f32)
        })
        .collect()
}

/// One row of [`resize`]: `row` (`cols.len()` texels of `img`'s channels) from the
/// source rows and weight of `ty` ([`bilinear_taps`]).
pub fn resample_row(img: &Image<f32>, cols: &[(usize, usize, f32)], ty: (usize, usize, f32), row: &mut [f32]) {
    let (ws, c) = (img.width(), img.channels());
    let (y0, y1, ay) = ty;
    let src = img.data();
    let (r0, r1) = (&src[y0 * ws * c..(y0 + 1) * ws * c], &src[y1 * ws * c..(y1 + 1) * ws * c]);
    for (x, &(x0, x1, ax)) in cols.iter().enumerate() {
        for ch in 0..c {
            let top = r0[x0 * c + ch] * (1.0 - ax) + r0[x1 * c + ch] * ax;
            let bot = r1[x0 * c + ch] * (1.0 - ax) + r1[x1 * c + ch] * ax;
            row[x * c + ch] = top * (1.0 - ay) + bot * ay;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(w: usize, h: usize, c: usize) -> Image<f32> {
        let mut img = Image::new(w, h, c, 0.0f32);
        for y in 0..h {
            for x in 0..w {
                for ch in 0..c {
                    let v = ((x * 7 + y * 13 + ch * 5) % 17) as f32 / 17.0 + 0.01 * x as f32;
                    img.set(x, y, ch, v);
                }
            }
        }
        img
    }

    #[test]
    fn laplacian_pyramid_collapses_to_the_image() {
        for (w, h) in [(64, 64), (37, 21)] {
            let img = ramp(w, h, 3);
            let back = collapse(&laplacian_pyramid(&img, 5));
            assert_eq!(back.dims(), (w, h));
            let err = img.data().iter().zip(back.data()).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            assert!(err < 1e-5, "{w}×{h}: {err}");
        }
    }

    #[test]
    fn reduce_and_expand_keep_constants() {
        let img = Image::new(33, 17, 2, 0.25f32);
        let r = reduce(&img);
        assert_eq!(r.dims(), (17, 9));
        assert!(r.data().iter().all(|&v| (v - 0.25).abs() < 1e-6));
        let e = expand(&r, 33, 17);
        assert!(e.data().iter().all(|&v| (v - 0.25).abs() < 1e-6));
    }

    #[test]
    fn pull_push_keeps_known_texels_and_fills_holes_smoothly() {
        // Known: the left and right columns (values 0 and 1); unknown in between.
        let (w, h) = (32, 8);
        let mut v = Image::new(w, h, 1, 0.0f32);
        let mut wt = Image::new(w, h, 1, 0.0f32);
        for y in 0..h {
            v.set(w - 1, y, 0, 1.0);
            wt.set(0, y, 0, 1.0);
            wt.set(w - 1, y, 0, 1.0);
        }
        let f = pull_push(&v, &wt);
        for y in 0..h {
            assert_eq!(f.get(0, y, 0), 0.0);
            assert_eq!(f.get(w - 1, y, 0), 1.0);
            // In between: within range and rising from left to right on the whole.
            for x in 0..w {
                let a = f.get(x, y, 0);
                assert!((0.0..=1.0).contains(&a), "{x} {y} {a}");
            }
            assert!(f.get(8, y, 0) < f.get(24, y, 0));
        }
        // No weight anywhere: zeros.
        let z = pull_push(&v, &Image::new(w, h, 1, 0.0));
        assert!(z.data().iter().all(|&a| a == 0.0));
    }

    #[test]
    fn resize_matches_the_core_bilinear_resize() {
        let img = ramp(23, 17, 3);
        for (w, h) in [(46, 34), (64, 9), (5, 5)] {
            let a = resize(&img, w, h);
            let b = img.resize_bilinear(w, h);
            let err = a.data().iter().zip(b.data()).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max);
            assert!(err < 1e-5, "{w}×{h}: {err}");
        }
    }

    #[test]
    fn box_blur_passes_match_the_direct_windowed_means() {
        // Against the definition (a mean over the clamped window), on uneven sizes, with
        // radii larger than the image and more than one channel.
        let (w, h, c) = (37, 23, 2);
        let mut rng = hifihead_core::SplitMix64::new(3);
        let data: Vec<f32> = (0..w * h * c).map(|_| rng.below(2001) as f32 / 1000.0 - 1.0).collect();
        let img = Image::from_vec(w, h, c, data).unwrap();
        let direct = |img: &Image<f32>, rx: usize, ry: usize| {
            let mut out = Image::new(w, h, c, 0.0f32);
            for y in 0..h {
                for x in 0..w {
                    for ch in 0..c {
                        let (mut s, mut n) = (0.0f64, 0.0f64);
                        for sy in y.saturating_sub(ry)..(y + ry + 1).min(h) {
                            for sx in x.saturating_sub(rx)..(x + rx + 1).min(w) {
                                s += img.get(sx, sy, ch) as f64;
                                n += 1.0;
                            }
                        }
                        out.set(x, y, ch, (s / n) as f32);
                    }
                }
            }
            out
        };
        for (rx, ry) in [(0, 0), (1, 2), (5, 1), (40, 3), (2, 30)] {
            let want = direct(&img, rx, ry);
            let got = box_blur_xy(&img, rx, ry);
            let worst = want.data().iter().zip(got.data()).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            assert!(worst < 1e-5, "box {rx}×{ry}: off by {worst}");
            let want2 = direct(&want, rx, ry);
            let got2 = box_blur2_xy(&img, rx, ry);
            let worst = want2.data().iter().zip(got2.data()).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            assert!(worst < 1e-5, "two boxes {rx}×{ry}: off by {worst}");
        }
    }

    #[test]
    fn box_blur_is_a_windowed_mean() {
        let mut img = Image::new(9, 5, 1, 0.0f32);
        img.set(4, 2, 0, 9.0);
        let b = box_blur(&img, 1);
        assert!((b.get(4, 2, 0) - 1.0).abs() < 1e-6);
        assert!((b.get(3, 1, 0) - 1.0).abs() < 1e-6);
        assert_eq!(b.get(6, 2, 0), 0.0);
        let s: f32 = b.data().iter().sum();
        assert!((s - 9.0).abs() < 1e-4);
    }
}
