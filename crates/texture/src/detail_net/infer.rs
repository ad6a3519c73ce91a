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

/// Options of [`DetailNetworks::refine`] (the default tile of 512² keeps the halo's
/// overhead at 20 %; 256² would cost 41 %).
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
        RefineOptions { tile: 512, halo: 24 }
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
        if !w.is_multiple_of(8)
            || !h.is_multiple_of(8)
            || !opts.tile.is_multiple_of(8)
            || !opts.halo.is_multiple_of(8)
            || opts.tile == 0
        {
            return Err(DetailNetError::Shape(format!(
                "map {w}×{h}, tile {} and halo {} must be multiples of 8",
                opts.tile, opts.halo
            )));
        }
        let tiles = tile_grid(w, h, opts.tile);
        let run: Vec<bool> = tiles.iter().map(|&t| used.is_none_or(|u| tile_used(u, t, w, h))).collect();
        self.albedo.check_input(3, 8, 8).map_err(DetailNetError::Shape)?;
        self.normal.check_input(6, 8, 8).map_err(DetailNetError::Shape)?;
        // Albedo: linear → sRGB code → 2v − 1; normal: stored (n + 1)/2 → n.
        let to_srgb = Lut::new(srgb_from_linear);
        let to_linear = Lut::new(linear_from_srgb);
        let a_dom = |v: f32| to_srgb.get(v) * 2.0 - 1.0;
        let n_dom = |v: f32| v * 2.0 - 1.0;
        // Pass 1, the albedo network, tile by tile (each tile gathers its own window).
        let a_cores = run_tiles(&tiles, &run, w, h, opts.halo, |win| {
            let mut x = Tensor::zeros(3, win.3, win.2);
            gather_image(albedo, &a_dom, win, &mut x, 0);
            self.albedo.run(&x, Threads::One).map_err(DetailNetError::Shape)
        })?;
        // The refined albedo in the networks' domain (planar), the normal network's input.
        let mut refined = Tensor::zeros(3, h, w);
        for (&t, core) in tiles.iter().zip(&a_cores) {
            match core {
                Some(c) => place(&mut refined, c, t),
                None => {
                    let mut c = Tensor::zeros(3, t.3, t.2);
                    gather_image(albedo, &a_dom, t, &mut c, 0);
                    place(&mut refined, &c, t);
                }
            }
        }
        drop(a_cores);
        // Pass 2, the normal network on (refined albedo, normal).
        let n_cores = run_tiles(&tiles, &run, w, h, opts.halo, |win| {
            let mut x = Tensor::zeros(6, win.3, win.2);
            gather_planar(&refined, win, &mut x);
            gather_image(normal, &n_dom, win, &mut x, 3);
            let mut y = self.normal.run(&x, Threads::One).map_err(DetailNetError::Shape)?;
            // Unit normals, stored (n + 1)/2, here in parallel rather than when placed.
            let p = y.h * y.w;
            for k in 0..p {
                let v = [y.data[k], y.data[p + k], y.data[2 * p + k]];
                let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                let v = if l > 1e-6 { v.map(|x| x / l) } else { [0.0, 0.0, 1.0] };
                for c in 0..3 {
                    y.data[c * p + k] = 0.5 * v[c] + 0.5;
                }
            }
            Ok(y)
        })?;
        let plane = w * h;
        let mut ra = Image::new(w, h, 3, 0.0f32);
        ra.data_mut().par_chunks_mut(3 * w).enumerate().for_each(|(y, row)| {
            for (x, px) in row.chunks_mut(3).enumerate() {
                for c in 0..3 {
                    px[c] = to_linear.get((refined.data[c * plane + y * w + x] + 1.0) * 0.5);
                }
            }
        });
        drop(refined);
        let mut rn = normal.clone();
        for (&(x0, y0, tw, th), core) in tiles.iter().zip(&n_cores) {
            let Some(core) = core else { continue };
            let cp = tw * th;
            for yy in 0..th {
                let row = &mut rn.data_mut()[((y0 + yy) * w + x0) * 3..][..tw * 3];
                for (xx, px) in row.chunks_mut(3).enumerate() {
                    let k = yy * tw + xx;
                    for c in 0..3 {
                        px[c] = core.data[c * cp + k];
                    }
                }
            }
        }
        Ok(RefinedMaps { albedo: ra, normal: rn, tiles_run: run.iter().filter(|&&r| r).count(), tiles: tiles.len() })
    }
}

/// A tile `(x0, y0, w, h)`.
type Rect = (usize, usize, usize, usize);

/// The tile grown by `halo` on each side, cut to the map.
fn window((x0, y0, tw, th): Rect, w: usize, h: usize, halo: usize) -> Rect {
    let (wx0, wy0) = (x0.saturating_sub(halo), y0.saturating_sub(halo));
    let (wx1, wy1) = ((x0 + tw + halo).min(w), (y0 + th + halo).min(h));
    (wx0, wy0, wx1 - wx0, wy1 - wy0)
}

/// Runs `f` on the window of every tile to run (in parallel) and keeps each output's
/// part over its tile (`None` for the tiles not run).
fn run_tiles(
    tiles: &[Rect],
    run: &[bool],
    w: usize,
    h: usize,
    halo: usize,
    f: impl Fn(Rect) -> Result<Tensor<f32>> + Sync,
) -> Result<Vec<Option<Tensor<f32>>>> {
    tiles
        .par_iter()
        .zip(run)
        .map(|(&t, &go)| {
            if !go {
                return Ok(None);
            }
            let win = window(t, w, h, halo);
            let y = f(win)?;
            let (x0, y0, tw, th) = t;
            let mut core = Tensor::zeros(y.c, th, tw);
            for c in 0..y.c {
                for yy in 0..th {
                    let src = &y.data[(c * win.3 + y0 - win.1 + yy) * win.2 + x0 - win.0..][..tw];
                    core.data[(c * th + yy) * tw..][..tw].copy_from_slice(src);
                }
            }
            Ok(Some(core))
        })
        .collect()
}

/// Channels `c0..c0 + 3` of `dst` (`win`'s size) from the interleaved `img` through `f`.
fn gather_image(img: &Image<f32>, f: &(dyn Fn(f32) -> f32 + Sync), win: Rect, dst: &mut Tensor<f32>, c0: usize) {
    let (wx0, wy0, ww, wh) = win;
    let w = img.width();
    let n = img.channels();
    for yy in 0..wh {
        let src = &img.data()[((wy0 + yy) * w + wx0) * n..][..ww * n];
        for c in 0..n.min(3) {
            let row = &mut dst.data[((c0 + c) * wh + yy) * ww..][..ww];
            for (xx, d) in row.iter_mut().enumerate() {
                *d = f(src[xx * n + c]);
            }
        }
    }
}

/// Channels 0..3 of `dst` (`win`'s size) from the planar map `src`.
fn gather_planar(src: &Tensor<f32>, win: Rect, dst: &mut Tensor<f32>) {
    let (wx0, wy0, ww, wh) = win;
    for c in 0..3 {
        for yy in 0..wh {
            let s = &src.data[(c * src.h + wy0 + yy) * src.w + wx0..][..ww];
            dst.data[(c * wh + yy) * ww..][..ww].copy_from_slice(s);
        }
    }
}

/// `core` (a tile's size) into the planar map `dst` at the tile.
fn place(dst: &mut Tensor<f32>, core: &Tensor<f32>, (x0, y0, tw, th): Rect) {
    for c in 0..core.c.min(dst.c) {
        for yy in 0..th {
            dst.data[(c * dst.h + y0 + yy) * dst.w + x0..][..tw]
                .copy_from_slice(&core.data[(c * th + yy) * tw..][..tw]);
        }
    }
}

/// Tiles `(x0, y0, w, h)` covering `w × h`.
fn tile_grid(w: usize, h: usize, tile: usize) -> Vec<Rect> {
    let mut out = Vec::new();
    for y0 in (0..h).step_by(tile) {
        for x0 in (0..w).step_by(tile) {
            out.push((x0, y0, tile.min(w - x0), tile.min(h - y0)));
        }
    }
    out
}

/// Whether `used` (scaled to `w × h`) has a texel > 0 inside the tile.
fn tile_used(used: &Image<u8>, (x0, y0, tw, th): Rect, w: usize, h: usize) -> bool {
    let (uw, uh) = used.dims();
    let ux0 = x0 * uw / w;
    let uy0 = y0 * uh / h;
    let ux1 = ((x0 + tw) * uw).div_ceil(w).min(uw);
    let uy1 = ((y0 + th) * uh).div_ceil(h).min(uh);
    (uy0..uy1).any(|y| (ux0..ux1).any(|x| used.data()[(y * uw + x) * used.channels()] > 0))
}

/// A curve on [0, 1] tabulated at 4096 intervals, read with linear interpolation
/// (the sRGB curves: within 1e-4 of the exact ones, far cheaper than `powf`).
struct Lut(Vec<f32>);

impl Lut {
    const N: usize = 4096;

    fn new(f: impl Fn(f32) -> f32) -> Self {
        Lut((0..=Self::N).map(|i| f(i as f32 / Self::N as f32)).collect())
    }

    #[inline]
    fn get(&self, v: f32) -> f32 {
        let x = v.clamp(0.0, 1.0) * Self::N as f32;
        let i = (x as usize).min(Self::N - 1);
        let f = x - i as f32;
        self.0[i] + f * (self.0[i + 1] - self.0[i])
    }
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
