//! Depth preprocessing for the selected frames (paper §4): clip to a selfie range, then
//! an edge-preserving bilateral filter on the bilateral grid of Paris & Durand ("A fast
//! approximation of the bilateral filter using a signal processing approach", IJCV
//! 2009).
//!
//! **Clip** ([`clip_depth`]): depth outside `[near_m, far_m]` becomes NaN. The paper
//! uses 0.4–1.0 m; our default is 0.2–1.0 m because the project's own iPhone frame
//! (`shared/data/iphone-truedepth-frame`) has the face at 0.31–0.38 m and the synthetic
//! captures bring the nose tip to ≈ 0.33 m: a 0.4 m near plane would cut the face out.
//!
//! **Bilateral grid** ([`bilateral_grid`]): every valid pixel `(x, y, z)` is splatted
//! (nearest cell, weight 1) into a 3-D grid with cells of `sigma_space_px` pixels ×
//! `sigma_range_m` metres; the grid's value and weight channels are blurred by the
//! separable kernel [1 4 6 4 1]/16 along x, y and z (≈ a Gaussian of σ = 1 cell), and
//! each valid pixel reads back value/weight by trilinear interpolation at its own
//! `(x, y, z)`. Samples more than ~3 range cells apart never meet, so depth is not
//! blurred across a silhouette (face 0.45 m, shoulder or wall behind it): the filter
//! is edge-preserving. Invalid pixels (NaN) contribute nothing and stay NaN — holes are
//! not filled. Defaults: 3 px × 6 mm, a small kernel against the sensor's 1–2 mm axial
//! noise at selfie range that keeps the nose and lips.

use hifihead_core::DepthMap;
use rayon::prelude::*;

/// Depth range kept by [`clip_depth`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct DepthClip {
    pub near_m: f32,
    pub far_m: f32,
}

impl Default for DepthClip {
    fn default() -> Self {
        DepthClip { near_m: 0.2, far_m: 1.0 }
    }
}

/// Sets depth outside `[near_m, far_m]` (and non-finite depth) to NaN.
pub fn clip_depth(depth: &mut DepthMap, clip: &DepthClip) {
    for z in depth.data_mut() {
        if !(z.is_finite() && *z >= clip.near_m && *z <= clip.far_m) {
            *z = f32::NAN;
        }
    }
}

/// Kernel sizes of [`bilateral_grid`] (the grid's cell sizes; the effective Gaussian
/// σ is about one cell in each dimension).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct BilateralOptions {
    pub sigma_space_px: f32,
    pub sigma_range_m: f32,
}

impl Default for BilateralOptions {
    fn default() -> Self {
        BilateralOptions { sigma_space_px: 3.0, sigma_range_m: 0.006 }
    }
}

/// Largest grid the filter builds (cells); coarser cells are used beyond it.
const MAX_CELLS: usize = 16 << 20;
/// Cells of padding around the data on every side (the blur kernel's radius).
const PAD: usize = 2;

/// Edge-preserving bilateral filter of a depth map (module documentation). Returns a
/// map of the same size; NaN where the input is NaN. Non-positive or non-finite
/// options fall back to the defaults.
pub fn bilateral_grid(depth: &DepthMap, options: &BilateralOptions) -> DepthMap {
    let (w, h) = depth.dims();
    let mut out = DepthMap::new(w, h, 1, f32::NAN);
    let d = depth.data();
    let (mut zmin, mut zmax) = (f32::INFINITY, f32::NEG_INFINITY);
    for &z in d {
        if z.is_finite() {
            zmin = zmin.min(z);
            zmax = zmax.max(z);
        }
    }
    if zmin > zmax || w == 0 || h == 0 {
        return out;
    }
    let def = BilateralOptions::default();
    let ok = |v: f32| v.is_finite() && v > 0.0;
    let mut ss = if ok(options.sigma_space_px) { options.sigma_space_px } else { def.sigma_space_px };
    let mut sr = if ok(options.sigma_range_m) { options.sigma_range_m } else { def.sigma_range_m };
    // Grid dimensions; grow the cells until the grid fits the budget.
    let dims = |ss: f32, sr: f32| {
        let gx = ((w - 1) as f32 / ss) as usize + 1 + 2 * PAD;
        let gy = ((h - 1) as f32 / ss) as usize + 1 + 2 * PAD;
        let gz = ((zmax - zmin) / sr) as usize + 1 + 2 * PAD;
        (gx, gy, gz)
    };
    let (mut gx, mut gy, mut gz) = dims(ss, sr);
    while gx.saturating_mul(gy).saturating_mul(gz) > MAX_CELLS {
        ss *= 1.25;
        sr *= 1.25;
        (gx, gy, gz) = dims(ss, sr);
    }
    let idx = |x: usize, y: usize, z: usize| (y * gx + x) * gz + z;
    // Splat: value and weight interleaved, z fastest.
    let mut grid = vec![[0f32; 2]; gx * gy * gz];
    for y in 0..h {
        for x in 0..w {
            let z = d[y * w + x];
            if !z.is_finite() {
                continue;
            }
            let cx = (x as f32 / ss).round() as usize + PAD;
            let cy = (y as f32 / ss).round() as usize + PAD;
            let cz = ((z - zmin) / sr).round() as usize + PAD;
            let c = &mut grid[idx(cx.min(gx - 1), cy.min(gy - 1), cz.min(gz - 1))];
            c[0] += z;
            c[1] += 1.0;
        }
    }
    // Blur along z (contiguous), x (stride gz) and y (stride gx·gz) with [1 4 6 4 1]/16;
    // along x and y whole contiguous rows of cells at once (cache-friendly), the planes
    // of constant y in parallel.
    grid.par_chunks_mut(gz).for_each(|line| blur_line(line, 0, 1, gz));
    grid.par_chunks_mut(gx * gz).for_each(|plane| blur_rows(plane, gz, gx));
    blur_rows(&mut grid, gx * gz, gy);
    // Slice: trilinear interpolation at each valid pixel.
    let o = out.data_mut();
    for y in 0..h {
        for x in 0..w {
            let z = d[y * w + x];
            if !z.is_finite() {
                continue;
            }
            let fx = x as f32 / ss + PAD as f32;
            let fy = y as f32 / ss + PAD as f32;
            let fz = (z - zmin) / sr + PAD as f32;
            let (x0, y0, z0) = (fx.floor() as usize, fy.floor() as usize, fz.floor() as usize);
            let (tx, ty, tz) = (fx - x0 as f32, fy - y0 as f32, fz - z0 as f32);
            let mut acc = [0f32; 2];
            for (dy, wy) in [(0, 1.0 - ty), (1, ty)] {
                for (dx, wx) in [(0, 1.0 - tx), (1, tx)] {
                    for (dz, wz) in [(0, 1.0 - tz), (1, tz)] {
                        let (xi, yi, zi) = ((x0 + dx).min(gx - 1), (y0 + dy).min(gy - 1), (z0 + dz).min(gz - 1));
                        let c = grid[idx(xi, yi, zi)];
                        let wt = wx * wy * wz;
                        acc[0] += wt * c[0];
                        acc[1] += wt * c[1];
                    }
                }
            }
            o[y * w + x] = if acc[1] > 1e-6 { acc[0] / acc[1] } else { z };
        }
    }
    out
}

/// [`bilateral_grid`] of the rectangle `region` (`[x0, y0, x1, y1)`, pixels) only: the
/// region grown by the filter's reach (three grid cells) is filtered on its own grid and
/// the region copied into a map that is NaN elsewhere. The region's own depth range
/// sets the grid (and the cell alignment starts at its corner), so values differ from
/// the whole-frame filter's by a small fraction of the range cell; what it saves is the
/// grid of the whole frame, whose depth range (face to wall) makes it mostly empty.
pub fn bilateral_grid_region(depth: &DepthMap, options: &BilateralOptions, region: [usize; 4]) -> DepthMap {
    let (w, h) = depth.dims();
    let mut out = DepthMap::new(w, h, 1, f32::NAN);
    if let Some(block) = filter_block(depth, options, region) {
        block.copy_into(&mut out);
    }
    out
}

/// Side of the tiles of [`bilateral_grid_tiled`], pixels.
pub const TILE_PX: usize = 96;

/// [`bilateral_grid`] of the whole map, in tiles of [`TILE_PX`]² pixels each filtered on
/// its own grid like [`bilateral_grid_region`] (grown by the filter's reach), in
/// parallel. A tile's grid spans only its own depth range, so the tiles hold far fewer
/// cells than the whole frame's grid (whose range runs from the face to the wall) and
/// fit in cache; values differ from [`bilateral_grid`]'s by a small fraction of the
/// range cell (the cells are aligned at each tile's corner). Edges are kept the same
/// way: no depth is averaged across a step larger than the range kernel.
pub fn bilateral_grid_tiled(depth: &DepthMap, options: &BilateralOptions) -> DepthMap {
    let (w, h) = depth.dims();
    let mut out = DepthMap::new(w, h, 1, f32::NAN);
    let tiles: Vec<[usize; 4]> = (0..h)
        .step_by(TILE_PX)
        .flat_map(|y| (0..w).step_by(TILE_PX).map(move |x| [x, y, (x + TILE_PX).min(w), (y + TILE_PX).min(h)]))
        .collect();
    let blocks: Vec<Block> = tiles.par_iter().filter_map(|&t| filter_block(depth, options, t)).collect();
    for b in &blocks {
        b.copy_into(&mut out);
    }
    out
}

/// A filtered region: the grown crop's filtered map and where the region lies in it.
struct Block {
    filtered: DepthMap,
    /// The crop's corner in the map.
    origin: [usize; 2],
    region: [usize; 4],
}

impl Block {
    fn copy_into(&self, out: &mut DepthMap) {
        let w = out.width();
        let [x0, y0, x1, y1] = self.region;
        let (cw, [gx0, gy0]) = (self.filtered.width(), self.origin);
        let (o, src) = (out.data_mut(), self.filtered.data());
        for y in y0..y1 {
            let (a, b) = (y * w, (y - gy0) * cw);
            o[a + x0..a + x1].copy_from_slice(&src[b + x0 - gx0..b + x1 - gx0]);
        }
    }
}

/// `region` (`[x0, y0, x1, y1)`) grown by the filter's reach (three grid cells),
/// cropped and filtered on its own grid; `None` for an empty region.
fn filter_block(depth: &DepthMap, options: &BilateralOptions, region: [usize; 4]) -> Option<Block> {
    let (w, h) = depth.dims();
    let [x0, y0, x1, y1] = [region[0].min(w), region[1].min(h), region[2].min(w), region[3].min(h)];
    if x1 <= x0 || y1 <= y0 {
        return None;
    }
    let ss = if options.sigma_space_px.is_finite() && options.sigma_space_px > 0.0 {
        options.sigma_space_px
    } else {
        BilateralOptions::default().sigma_space_px
    };
    let m = (3.0 * ss).ceil() as usize + 1;
    let (gx0, gy0, gx1, gy1) = (x0.saturating_sub(m), y0.saturating_sub(m), (x1 + m).min(w), (y1 + m).min(h));
    let crop = depth.crop(gx0, gy0, gx1 - gx0, gy1 - gy0).ok()?;
    Some(Block { filtered: bilateral_grid(&crop, options), origin: [gx0, gy0], region: [x0, y0, x1, y1] })
}

/// [1 4 6 4 1]/16 across `len` consecutive rows of `row` cells (row `i` at `i·row`; zero
/// outside): every column of cells as [`blur_line`] would blur it, rows at a time.
fn blur_rows(grid: &mut [[f32; 2]], row: usize, len: usize) {
    let zero = vec![[0f32; 2]; row];
    // The original values of rows i−2 and i−1 as we overwrite.
    let (mut m2, mut m1) = (zero.clone(), zero.clone());
    let (mut c, mut v) = (zero.clone(), zero.clone());
    for i in 0..len {
        c.copy_from_slice(&grid[i * row..(i + 1) * row]);
        let p1 = if i + 1 < len { &grid[(i + 1) * row..(i + 2) * row] } else { &zero[..] };
        let p2 = if i + 2 < len { &grid[(i + 2) * row..(i + 3) * row] } else { &zero[..] };
        for j in 0..row {
            for k in 0..2 {
                v[j][k] = (m2[j][k] + 4.0 * m1[j][k] + 6.0 * c[j][k] + 4.0 * p1[j][k] + p2[j][k]) / 16.0;
            }
        }
        grid[i * row..(i + 1) * row].copy_from_slice(&v);
        std::mem::swap(&mut m2, &mut m1);
        m1.copy_from_slice(&c);
    }
}

/// [1 4 6 4 1]/16 along one strided line (zero outside).
fn blur_line(grid: &mut [[f32; 2]], start: usize, stride: usize, len: usize) {
    let get = |g: &[[f32; 2]], i: isize| -> [f32; 2] {
        if i < 0 || i as usize >= len {
            [0.0; 2]
        } else {
            g[start + i as usize * stride]
        }
    };
    // Keep the original values of i−2 and i−1 as we overwrite.
    let (mut m2, mut m1) = ([0f32; 2], [0f32; 2]);
    for i in 0..len as isize {
        let c = get(grid, i);
        let p1 = get(grid, i + 1);
        let p2 = get(grid, i + 2);
        let mut v = [0f32; 2];
        for k in 0..2 {
            v[k] = (m2[k] + 4.0 * m1[k] + 6.0 * c[k] + 4.0 * p1[k] + p2[k]) / 16.0;
        }
        m2 = m1;
        m1 = c;
        grid[start + i as usize * stride] = v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tiled_filter_agrees_with_the_whole_frame_one() {
        // A tilted face-like plane in front of a wall, a step across tile borders, noise.
        let (w, h) = (250, 200);
        let mut d = DepthMap::new(w, h, 1, 0.0);
        let mut state = 777u32;
        for y in 0..h {
            for x in 0..w {
                state = state.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                let n = ((state >> 16) % 1000) as f32 / 1000.0 - 0.5;
                let base = if (x as i64 - 120).pow(2) + (y as i64 - 100).pow(2) < 70 * 70 { 0.4 } else { 0.9 };
                d.set(x, y, 0, base + 0.0002 * y as f32 + 0.003 * n);
            }
        }
        d.set(96, 96, 0, f32::NAN);
        let o = BilateralOptions::default();
        let (a, b) = (bilateral_grid(&d, &o), bilateral_grid_tiled(&d, &o));
        assert!(b.get(96, 96, 0).is_nan());
        let mut worst = 0f32;
        for (p, q) in a.data().iter().zip(b.data()) {
            assert_eq!(p.is_nan(), q.is_nan());
            if p.is_finite() {
                worst = worst.max((p - q).abs());
            }
        }
        // A fraction of the 6-mm range cell, far under the 3-mm noise.
        assert!(worst < 0.0015, "tiled vs whole: {worst} m");
    }

    #[test]
    fn blur_rows_is_blur_line_on_every_column() {
        let (row, len) = (3usize, 7usize);
        let mut a: Vec<[f32; 2]> = (0..row * len).map(|i| [(i * 7 % 11) as f32, (i % 3) as f32]).collect();
        let mut b = a.clone();
        blur_rows(&mut a, row, len);
        for j in 0..row {
            blur_line(&mut b, j, row, len);
        }
        assert_eq!(a, b);
    }

    #[test]
    fn blur_line_is_the_binomial_kernel() {
        let mut g = vec![[0f32; 2]; 9];
        g[4] = [16.0, 16.0];
        blur_line(&mut g, 0, 1, 9);
        let v: Vec<f32> = g.iter().map(|c| c[0]).collect();
        assert_eq!(v, vec![0.0, 0.0, 1.0, 4.0, 6.0, 4.0, 1.0, 0.0, 0.0]);
    }

    #[test]
    fn clip_removes_out_of_range() {
        let mut d =
            DepthMap::from_vec(4, 1, 1, vec![0.1, 0.5, 1.2, f32::NAN]).unwrap_or_else(|_| DepthMap::new(1, 1, 1, 0.0));
        clip_depth(&mut d, &DepthClip::default());
        assert!(d.data()[0].is_nan() && d.data()[1] == 0.5 && d.data()[2].is_nan() && d.data()[3].is_nan());
    }
}
