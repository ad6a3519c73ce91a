//! Multi-band blending of partial textures (Burt & Adelson 1983; the Laplacian
//! pyramid blending of paper §5.1 / Fig. 3).
//!
//! Each view's texture is first completed where that view saw nothing: by the
//! weighted mean of the other views where they saw the texel, and by [`pull_push`] of
//! that mean elsewhere. So the pyramid bands near the edge of a view's observed area
//! are neither pulled towards black nor towards an extrapolation that disagrees with
//! the other photographs (with identical photographs the completed textures are
//! identical and the blend is the identity). Each is then split into a Laplacian
//! pyramid. The fine bands are blended with the Gaussian pyramid of
//! the *best-view* masks (1 where the view has the largest weight): high frequencies
//! come from one photograph and are not averaged into ghosts, and the masks' blur per
//! level hides the seams between them. The coarsest level is blended with the
//! Gaussian pyramid of the smooth weights themselves, so tone and shading residue mix
//! over a wide area. The confidence is the sum of the views' weights; texels that no
//! view saw have confidence 0 (and colour 0).

use rayon::prelude::*;

use hifihead_core::Image;

use crate::pyramid::{collapse, gaussian_pyramid, laplacian_pyramid, pull_push};
use crate::{Result, TextureError};

/// The blended texture and its confidence.
#[derive(Clone, Debug)]
pub struct Blended {
    /// Linear colour (3 channels); 0 where the confidence is 0.
    pub texture: Image<f32>,
    /// Σ of the views' weights (1 channel, ≥ 0).
    pub confidence: Image<f32>,
}

/// Blends `textures[i]` (3 channels) by `weights[i]` (1 channel, ≥ 0) over a pyramid of
/// `levels` levels (at least 1; the coarsest level is clamped at 4 texels).
pub fn blend_views(textures: &[Image<f32>], weights: &[Image<f32>], levels: usize) -> Result<Blended> {
    let Some(first) = textures.first() else {
        return Err(TextureError::Input("no view to blend".into()));
    };
    let (w, h) = first.dims();
    if weights.len() != textures.len()
        || textures.iter().any(|t| t.dims() != (w, h) || t.channels() != 3)
        || weights.iter().any(|t| t.dims() != (w, h) || t.channels() != 1)
    {
        return Err(TextureError::Input("textures and weights must be 3- and 1-channel maps of one size".into()));
    }
    let mut levels = levels.max(1);
    while levels > 1 && (w >> (levels - 1)) < 4 {
        levels -= 1;
    }
    let n = w * h;
    let mut confidence = Image::new(w, h, 1, 0.0f32);
    for wt in weights {
        for (c, &v) in confidence.data_mut().iter_mut().zip(wt.data()) {
            *c += v.max(0.0);
        }
    }
    // Best-view masks.
    let mut best = vec![usize::MAX; n];
    let mut best_w = vec![0.0f32; n];
    for (i, wt) in weights.iter().enumerate() {
        for (k, &v) in wt.data().iter().enumerate() {
            if v > best_w[k] {
                best_w[k] = v;
                best[k] = i;
            }
        }
    }
    // The weighted mean of the views, completed by pull-push: the fill of every view.
    let mut mean = Image::new(w, h, 3, 0.0f32);
    for (tex, wt) in textures.iter().zip(weights) {
        for (j, &v) in wt.data().iter().enumerate() {
            if v > 0.0 {
                for c in 0..3 {
                    mean.data_mut()[j * 3 + c] += v * tex.data()[j * 3 + c];
                }
            }
        }
    }
    for (j, &cv) in confidence.data().iter().enumerate() {
        if cv > 0.0 {
            for c in 0..3 {
                mean.data_mut()[j * 3 + c] /= cv;
            }
        }
    }
    let mean = pull_push(&mean, &confidence.map(|c| if c > 0.0 { 1.0 } else { 0.0 }));
    // Per view (in parallel): the completed texture's Laplacian pyramid and the
    // pyramid of its blending weights (best-view mask; smooth weights at the top).
    let per_view: Vec<(Vec<Image<f32>>, Vec<Image<f32>>)> = textures
        .par_iter()
        .zip(weights.par_iter())
        .enumerate()
        .filter(|(_, (_, wt))| wt.data().iter().any(|&v| v > 0.0))
        .map(|(i, (tex, wt))| {
            let mut filled = mean.clone();
            for (j, &v) in wt.data().iter().enumerate() {
                if v > 0.0 {
                    filled.data_mut()[j * 3..j * 3 + 3].copy_from_slice(&tex.data()[j * 3..j * 3 + 3]);
                }
            }
            let lap = laplacian_pyramid(&filled, levels);
            let mask = Image::from_vec(w, h, 1, best.iter().map(|&b| if b == i { 1.0 } else { 0.0 }).collect())
                .unwrap_or_else(|_| Image::new(w, h, 1, 0.0));
            let mut gm = gaussian_pyramid(&mask, levels);
            let gw = gaussian_pyramid(wt, levels);
            if let (Some(last), Some(smooth)) = (gm.last_mut(), gw.last()) {
                *last = smooth.clone();
            }
            (lap, gm)
        })
        .collect();
    let bands: Option<Vec<Image<f32>>> = per_view.first().map(|(lap, _)| {
        (0..lap.len())
            .map(|k| {
                let (bw, bh) = lap[k].dims();
                let mut acc = Image::new(bw, bh, 3, 0.0f32);
                acc.data_mut().par_chunks_mut(3).enumerate().for_each(|(j, px)| {
                    let mut sw = 0.0f32;
                    let mut sv = [0.0f32; 3];
                    for (lp, gp) in &per_view {
                        let g = gp[k].data()[j];
                        sw += g;
                        for c in 0..3 {
                            sv[c] += g * lp[k].data()[j * 3 + c];
                        }
                    }
                    if sw > 1e-6 {
                        for c in 0..3 {
                            px[c] = sv[c] / sw;
                        }
                    }
                });
                acc
            })
            .collect()
    });
    let Some(acc) = bands else {
        return Ok(Blended { texture: Image::new(w, h, 3, 0.0), confidence });
    };
    let mut texture = collapse(&acc);
    for (j, &c) in confidence.data().iter().enumerate() {
        for ch in 0..3 {
            let v = &mut texture.data_mut()[j * 3 + ch];
            *v = if c > 0.0 { v.max(0.0) } else { 0.0 };
        }
    }
    Ok(Blended { texture, confidence })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pattern(w: usize, h: usize) -> Image<f32> {
        let mut img = Image::new(w, h, 3, 0.0f32);
        for y in 0..h {
            for x in 0..w {
                let s = ((x as f32 * 0.37).sin() * (y as f32 * 0.21).cos()) * 0.3 + 0.5;
                img.set(x, y, 0, s);
                img.set(x, y, 1, 0.6 * s + 0.1 * ((x + y) % 5) as f32 / 5.0);
                img.set(x, y, 2, if (x / 4 + y / 4) % 2 == 0 { 0.2 } else { 0.7 });
            }
        }
        img
    }

    #[test]
    fn blending_identical_views_is_the_identity() {
        let (w, h) = (64, 48);
        let img = pattern(w, h);
        // Three views with different weights, each positive everywhere (a view's texture
        // is only defined where its weight is; elsewhere it is filled before blending).
        let mk = |f: &dyn Fn(usize, usize) -> f32| {
            let mut m = Image::new(w, h, 1, 0.0f32);
            for y in 0..h {
                for x in 0..w {
                    m.set(x, y, 0, f(x, y));
                }
            }
            m
        };
        let weights = vec![
            mk(&|x, _| (1.0 - x as f32 / 70.0).max(0.0)),
            mk(&|x, _| (x as f32 / 64.0).powi(2) + 0.01),
            mk(&|_, y| if y > 20 { 0.5 } else { 0.02 }),
        ];
        let b = blend_views(&[img.clone(), img.clone(), img.clone()], &weights, 5).unwrap();
        let mut worst = 0.0f32;
        for y in 0..h {
            for x in 0..w {
                assert!(b.confidence.get(x, y, 0) > 0.0);
                for c in 0..3 {
                    worst = worst.max((b.texture.get(x, y, c) - img.get(x, y, c)).abs());
                }
            }
        }
        assert!(worst < 1e-4, "{worst}");
    }

    #[test]
    fn unseen_texels_get_zero_confidence_and_the_seen_views_colour() {
        let (w, h) = (32, 32);
        let red = Image::from_vec(w, h, 3, [0.8f32, 0.2, 0.1].repeat(w * h)).unwrap();
        let blue = Image::from_vec(w, h, 3, [0.1f32, 0.2, 0.9].repeat(w * h)).unwrap();
        let mut wr = Image::new(w, h, 1, 0.0f32);
        let mut wb = Image::new(w, h, 1, 0.0f32);
        for y in 0..h {
            for x in 0..w {
                if x < 10 {
                    wr.set(x, y, 0, 1.0);
                } else if x >= 22 {
                    wb.set(x, y, 0, 1.0);
                }
            }
        }
        let b = blend_views(&[red, blue], &[wr, wb], 4).unwrap();
        for y in 0..h {
            assert_eq!(b.confidence.get(15, y, 0), 0.0);
            assert_eq!(b.texture.pixel(15, y), &[0.0, 0.0, 0.0]);
            // Far from the other view's area, each side keeps its own colour.
            assert!((b.texture.get(1, y, 0) - 0.8).abs() < 0.02);
            assert!((b.texture.get(30, y, 2) - 0.9).abs() < 0.02);
        }
    }
}
