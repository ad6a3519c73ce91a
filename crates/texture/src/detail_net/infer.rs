//! Inference of the two detail networks on whole maps, in tiles: each tile of
//! [`RefineOptions::tile`]² texels runs with a halo of [`RefineOptions::halo`] texels of
//! context, its origin on the multiple-of-8 grid of the generator's strides, so a tiled
//! result equals the whole-map result (tested). Tiles run in parallel (rayon), one
//! thread each; a tile with no texel of the UV layout (`used`) is passed through.
//! The albedo pass runs over the whole map before the normal pass, whose input is the
//! refined albedo.

use std::path::{Path, PathBuf};

use hifihead_core::colour::{linear_from_srgb, srgb_from_linear};
use hifihead_core::Image;
use hifihead_face::nn::{Tensor, Threads};
use rayon::prelude::*;

use super::net::Generator;
use super::{DetailNetError, Result};

/// Options of [`DetailNetworks::refine`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RefineOptions {
    /// Tile side (a multiple of 8).
    pub tile: usize,
    /// Context around each tile (a multiple of 8, at least the generator's receptive
    /// radius: 24 covers it).
    pub halo: usize,
}

impl Default for RefineOptions {
    fn default() -> Self {
        RefineOptions { tile: 256, halo: 24 }
    }
}

/// A trained checkpoint's two generators.
#[derive(Clone, Debug)]
pub struct DetailNetworks {
    pub albedo: Generator<f32>,
    pub normal: Generator<f32>,
    /// Training steps the checkpoint has had.
    pub steps: u64,
    /// The dataset it was trained on (as recorded).
    pub dataset: String,
    pub path: Option<PathBuf>,
}

/// The refined maps.
#[derive(Clone, Debug)]
pub struct RefinedMaps {
    /// Linear albedo, 3 channels.
    pub albedo: Image<f32>,
    /// Tangent-space normal map, stored `(n + 1) / 2`.
    pub normal: Image<f32>,
    /// Tiles run (of all tiles).
    pub tiles_run: usize,
    pub tiles: usize,
}

impl DetailNetworks {
    /// Loads the generators of a `hifihead train-detail` checkpoint. A checkpoint that
    /// has had no training step is refused (its output would be noise, not detail).
    pub fn load(path: &Path) -> Result<Self> {
        let (albedo, normal, steps, dataset) = super::train::load_generators(path)?;
        if steps == 0 {
            return Err(DetailNetError::checkpoint(path, "the networks were never trained (0 steps)"));
        }
        Ok(DetailNetworks { albedo, normal, steps, dataset, path: Some(path.to_path_buf()) })
    }

    /// The generators of a trainer (e.g. to look at its output while training).
    pub fn from_trainer(t: &super::Trainer) -> Self {
        DetailNetworks {
            albedo: t.albedo.generator.clone(),
            normal: t.normal.generator.clone(),
            steps: t.step,
            dataset: t.dataset.clone(),
            path: None,
        }
    }

    /// Refines a linear albedo and a tangent-space normal map of one square or
    /// rectangular size (sides multiples of 8). `used` (any size, 1 channel, > 0 where the
    /// UV layout has texels) skips the tiles it leaves empty.
    pub fn refine(
        &self,
        albedo: &Image<f32>,
        normal: &Image<f32>,
        used: Option<&Image<u8>>,
        opts: &RefineOptions,
    ) -> Result<RefinedMaps> {
        let (w, h) = albedo.dims();
        if normal.dims() != (w, h) || albedo.channels() != 3 || normal.channels() != 3 {
            return Err(DetailNetError::Shape(format!(
                "albedo {w}×{h}×{} and normal {:?}×{} must be one size, 3 channels",
                albedo.channels(),
                normal.dims(),
                normal.channels()
            )));
        }
        if w % 8 != 0 || h % 8 != 0 || opts.tile % 8 != 0 || opts.halo % 8 != 0 || opts.tile == 0 {
            return Err(DetailNetError::Shape(format!(
                "map {w}×{h}, tile {} and halo {} must be multiples of 8",
                opts.tile, opts.halo
            )));
        }
        let tiles = tile_grid(w, h, opts.tile);
        let run: Vec<bool> = tiles.iter().map(|&t| used.is_none_or(|u| tile_used(u, t, w, h))).collect();
        // Albedo: linear → sRGB code → 2v − 1.
        let a_in = to_tensor(albedo, |v| srgb_from_linear(v) * 2.0 - 1.0);
        let n_in = to_tensor(normal, |v| v * 2.0 - 1.0);
        let a_out = run_tiled(&self.albedo, &a_in, &tiles, &run, opts)?;
        let cond = super::ops::concat(&a_out, &n_in);
        let n_out = run_tiled(&self.normal, &cond, &tiles, &run, opts)?;
        let plane = w * h;
        let mut ra = Image::new(w, h, 3, 0.0f32);
        let mut rn = Image::new(w, h, 3, 0.0f32);
        ra.data_mut().par_chunks_mut(3).zip(rn.data_mut().par_chunks_mut(3)).enumerate().for_each(|(k, (pa, pn))| {
            for c in 0..3 {
                pa[c] = linear_from_srgb(((a_out.data[c * plane + k] + 1.0) * 0.5).clamp(0.0, 1.0));
            }
            let v = [n_out.data[k], n_out.data[plane + k], n_out.data[2 * plane + k]];
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            let v = if l > 1e-6 { v.map(|x| x / l) } else { [0.0, 0.0, 1.0] };
            for c in 0..3 {
                pn[c] = 0.5 * v[c] + 0.5;
            }
        });
        Ok(RefinedMaps { albedo: ra, normal: rn, tiles_run: run.iter().filter(|&&r| r).count(), tiles: tiles.len() })
    }
}

/// Tiles `(x0, y0, w, h)` covering `w × h`.
fn tile_grid(w: usize, h: usize, tile: usize) -> Vec<(usize, usize, usize, usize)> {
    let mut out = Vec::new();
    for y0 in (0..h).step_by(tile) {
        for x0 in (0..w).step_by(tile) {
            out.push((x0, y0, tile.min(w - x0), tile.min(h - y0)));
        }
    }
    out
}

/// Whether `used` (scaled to `w × h`) has a texel > 0 inside the tile.
fn tile_used(used: &Image<u8>, (x0, y0, tw, th): (usize, usize, usize, usize), w: usize, h: usize) -> bool {
    let (uw, uh) = used.dims();
    let ux0 = x0 * uw / w;
    let uy0 = y0 * uh / h;
    let ux1 = ((x0 + tw) * uw).div_ceil(w).min(uw);
    let uy1 = ((y0 + th) * uh).div_ceil(h).min(uh);
    (uy0..uy1).any(|y| (ux0..ux1).any(|x| used.data()[(y * uw + x) * used.channels()] > 0))
}

fn to_tensor(img: &Image<f32>, f: impl Fn(f32) -> f32 + Sync) -> Tensor<f32> {
    let (w, h) = img.dims();
    let c = img.channels();
    let mut t = Tensor::zeros(c, h, w);
    let plane = w * h;
    for (k, px) in img.data().chunks(c).enumerate() {
        for (ci, &v) in px.iter().enumerate() {
            t.data[ci * plane + k] = f(v);
        }
    }
    t
}

/// `g` over `x` tile by tile (module doc); skipped tiles take `x`'s residual channels.
fn run_tiled(
    g: &Generator<f32>,
    x: &Tensor<f32>,
    tiles: &[(usize, usize, usize, usize)],
    run: &[bool],
    opts: &RefineOptions,
) -> Result<Tensor<f32>> {
    g.check_input(x.c, x.h, x.w).map_err(DetailNetError::Shape)?;
    let (w, h) = (x.w, x.h);
    let r = g.config.residual_from;
    let outs: Vec<Result<Option<Tensor<f32>>>> = tiles
        .par_iter()
        .zip(run)
        .map(|(&(x0, y0, tw, th), &go)| {
            if !go {
                return Ok(None);
            }
            let wx0 = x0.saturating_sub(opts.halo);
            let wy0 = y0.saturating_sub(opts.halo);
            let wx1 = (x0 + tw + opts.halo).min(w);
            let wy1 = (y0 + th + opts.halo).min(h);
            let (ww, wh) = (wx1 - wx0, wy1 - wy0);
            let mut win = Tensor::zeros(x.c, wh, ww);
            for c in 0..x.c {
                for y in 0..wh {
                    let src = &x.data[(c * h + wy0 + y) * w + wx0..][..ww];
                    win.data[(c * wh + y) * ww..][..ww].copy_from_slice(src);
                }
            }
            let y = g.run(&win, Threads::One).map_err(DetailNetError::Shape)?;
            let mut core = Tensor::zeros(3, th, tw);
            for c in 0..3 {
                for yy in 0..th {
                    let src = &y.data[(c * wh + y0 - wy0 + yy) * ww + x0 - wx0..][..tw];
                    core.data[(c * th + yy) * tw..][..tw].copy_from_slice(src);
                }
            }
            Ok(Some(core))
        })
        .collect();
    let mut out = Tensor::zeros(3, h, w);
    for (&(x0, y0, tw, th), o) in tiles.iter().zip(outs) {
        let o = o?;
        for c in 0..3 {
            for yy in 0..th {
                let dst = &mut out.data[(c * h + y0 + yy) * w + x0..][..tw];
                match &o {
                    Some(core) => dst.copy_from_slice(&core.data[(c * th + yy) * tw..][..tw]),
                    None => dst.copy_from_slice(&x.data[((r + c) * h + y0 + yy) * w + x0..][..tw]),
                }
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detail_net::net::GeneratorConfig;

    fn networks() -> DetailNetworks {
        let w = [4, 6, 8, 8];
        let mut albedo = Generator::new(GeneratorConfig { in_channels: 3, residual_from: 0, widths: w }, 1);
        let normal = Generator::new(GeneratorConfig { in_channels: 6, residual_from: 3, widths: w }, 2);
        // A visible effect (the last layer starts small).
        albedo.layers[8].filters.iter_mut().for_each(|v| *v *= 10.0);
        DetailNetworks { albedo, normal, steps: 1, dataset: String::new(), path: None }
    }

    fn maps(side: usize) -> (Image<f32>, Image<f32>) {
        let mut a = Image::new(side, side, 3, 0.0f32);
        for (k, v) in a.data_mut().iter_mut().enumerate() {
            *v = 0.1 + 0.6 * (((k * 7919) % 1000) as f32 / 1000.0);
        }
        let mut n = Image::new(side, side, 3, 0.5f32);
        for px in n.data_mut().chunks_mut(3) {
            px[2] = 1.0;
        }
        (a, n)
    }

    #[test]
    fn tiles_give_the_whole_map_result() {
        let nets = networks();
        let (a, n) = maps(96);
        let whole = nets.refine(&a, &n, None, &RefineOptions { tile: 96, halo: 0 }).unwrap();
        let tiled = nets.refine(&a, &n, None, &RefineOptions { tile: 32, halo: 24 }).unwrap();
        assert_eq!(tiled.tiles, 9);
        for (x, y) in whole.albedo.data().iter().zip(tiled.albedo.data()) {
            assert!((x - y).abs() < 1e-5, "{x} vs {y}");
        }
        for (x, y) in whole.normal.data().iter().zip(tiled.normal.data()) {
            assert!((x - y).abs() < 1e-5, "{x} vs {y}");
        }
        // The network changes the albedo, and the normals stay unit vectors.
        assert!(whole.albedo.data().iter().zip(a.data()).any(|(x, y)| (x - y).abs() > 1e-3));
        for px in whole.normal.data().chunks(3) {
            let v = px.iter().map(|c| (2.0 * c - 1.0).powi(2)).sum::<f32>();
            assert!((v - 1.0).abs() < 1e-4);
        }
    }

    #[test]
    fn unused_tiles_pass_through_and_bad_sizes_are_errors() {
        let nets = networks();
        let (a, n) = maps(64);
        let mut used = Image::new(8, 8, 1, 0u8);
        used.set(1, 1, 0, 255); // only the top-left tile of 32²
        let r = nets.refine(&a, &n, Some(&used), &RefineOptions { tile: 32, halo: 8 }).unwrap();
        assert_eq!((r.tiles_run, r.tiles), (1, 4));
        let k = (50 * 64 + 50) * 3;
        for c in 0..3 {
            assert!((r.albedo.data()[k + c] - a.data()[k + c]).abs() < 1e-4);
        }
        let (a2, n2) = maps(60);
        assert!(matches!(nets.refine(&a2, &n2, None, &RefineOptions::default()), Err(DetailNetError::Shape(_))));
        assert!(matches!(nets.refine(&a, &n2, None, &RefineOptions::default()), Err(DetailNetError::Shape(_))));
    }
}
