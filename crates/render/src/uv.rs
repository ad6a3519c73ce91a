//! UV-space rasterisation: for every texel of a W×H map, the triangle whose UV image
//! covers the texel centre, its (affine, UV-space) barycentrics, and the interpolated
//! 3D position and unit normal — the basis of unwrapping and baking.
//!
//! Texel (i, j) has its centre at `uv = ((i + ½)/W, (j + ½)/H)`, v = 0 at the top row
//! (glTF). Coverage uses the same watertight fixed-point rasteriser as the views (top-left
//! rule, both windings accepted, the lower triangle index wins where UV islands overlap).
//! Gutters: [`UvOptions::dilate_px`] rings of empty texels around the islands are filled
//! from a covered neighbour's triangle with *extrapolated* barycentrics (so positions
//! continue smoothly across the island border and bilinear lookups at seams do not
//! bleed the background); they are marked [`Coverage::Gutter`].

use rayon::prelude::*;

use hifihead_core::{Image, TriMesh};

use crate::raster::{area2, raster_triangle, round_i64, NO_TRIANGLE, SUBPIXEL_BITS};
use crate::{RenderError, MAX_SIDE};

/// How a texel got its values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Coverage {
    Empty = 0,
    Inside = 1,
    Gutter = 2,
}

/// Options of [`rasterize_uv`].
#[derive(Clone, Copy, Debug)]
pub struct UvOptions {
    /// Rings of gutter texels to fill around each island (0 = none).
    pub dilate_px: usize,
}

impl Default for UvOptions {
    fn default() -> Self {
        UvOptions { dilate_px: 2 }
    }
}

/// The per-texel result of [`rasterize_uv`].
#[derive(Clone, Debug)]
pub struct UvMap {
    /// Triangle per texel, [`NO_TRIANGLE`] where empty.
    pub triangle: Image<u32>,
    /// Barycentrics (3 channels) of the texel centre in UV space (outside [0, 1] in gutters).
    pub barycentrics: Image<f32>,
    /// Interpolated position (3 channels, the mesh's frame); 0 where empty.
    pub position: Image<f32>,
    /// Interpolated unit normal (3 channels); 0 where empty.
    pub normal: Image<f32>,
    /// [`Coverage`] codes as `u8`.
    pub coverage: Image<u8>,
}

impl UvMap {
    /// 255 where inside an island, 0 elsewhere (gutters excluded).
    pub fn mask(&self) -> Image<u8> {
        self.coverage.map(|c| if c == Coverage::Inside as u8 { 255 } else { 0 })
    }
}

/// Affine barycentrics of point `q` in the 2D triangle `t` (may be outside [0, 1]).
fn bary2(t: &[[f64; 2]; 3], q: [f64; 2]) -> [f64; 3] {
    let d = (t[1][0] - t[0][0]) * (t[2][1] - t[0][1]) - (t[2][0] - t[0][0]) * (t[1][1] - t[0][1]);
    if d == 0.0 {
        return [1.0 / 3.0; 3];
    }
    let e = |a: [f64; 2], b: [f64; 2]| (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0]);
    [e(t[1], t[2]) / d, e(t[2], t[0]) / d, e(t[0], t[1]) / d]
}

/// Rasterises `mesh`'s UV layout into a `width`×`height` map. The mesh needs UVs;
/// normals are taken from the mesh or computed (area-weighted) when absent.
pub fn rasterize_uv(mesh: &TriMesh, width: usize, height: usize, opts: &UvOptions) -> Result<UvMap, RenderError> {
    mesh.validate().map_err(|source| RenderError::InvalidMesh { mesh: 0, source })?;
    if !mesh.has_uvs() {
        return Err(RenderError::NoUvs { what: "UV rasterisation" });
    }
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(RenderError::ImageSize { what: "UV map", width, height, limit: MAX_SIDE });
    }
    let computed;
    let normals = if mesh.normals.is_empty() {
        computed = hifihead_core::mesh::vertex_normals(&mesh.positions, &mesh.triangles);
        &computed
    } else {
        &mesh.normals
    };
    // Texel coordinates: the centre of texel i is at x = i.
    let to_px = |uv: [f32; 2]| [uv[0] as f64 * width as f64 - 0.5, uv[1] as f64 * height as f64 - 0.5];
    let sub = (1i64 << SUBPIXEL_BITS) as f64;
    let mut triangle = Image::new(width, height, 1, NO_TRIANGLE);
    let mut coverage = Image::new(width, height, 1, Coverage::Empty as u8);
    for (id, ut) in mesh.uv_triangles.iter().enumerate() {
        let t = ut.map(|i| to_px(mesh.uvs[i as usize]));
        if t.iter().flatten().any(|v| !v.is_finite() || v.abs() > 1e6) {
            continue;
        }
        let mut p = t.map(|q| [round_i64(q[0] * sub), round_i64(q[1] * sub)]);
        let a = area2(&p);
        if a == 0 {
            continue;
        }
        if a < 0 {
            p.swap(1, 2);
        }
        let ids = triangle.data_mut();
        let cov = coverage.data_mut();
        raster_triangle(&p, 0, width as i64, 0, height as i64, |x, y, _| {
            let k = y as usize * width + x as usize;
            if ids[k] == NO_TRIANGLE {
                ids[k] = id as u32;
                cov[k] = Coverage::Inside as u8;
            }
        });
    }
    // Gutters: each ring takes the triangle of the first covered 8-neighbour.
    for _ in 0..opts.dilate_px {
        let prev = triangle.clone();
        let mut changed = false;
        for y in 0..height {
            for x in 0..width {
                if prev.get(x, y, 0) != NO_TRIANGLE {
                    continue;
                }
                let mut found = NO_TRIANGLE;
                'n: for (dx, dy) in [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (1, -1), (-1, 1), (1, 1)] {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx >= 0 && ny >= 0 && (nx as usize) < width && (ny as usize) < height {
                        let t = prev.get(nx as usize, ny as usize, 0);
                        if t != NO_TRIANGLE {
                            found = t;
                            break 'n;
                        }
                    }
                }
                if found != NO_TRIANGLE {
                    triangle.set(x, y, 0, found);
                    coverage.set(x, y, 0, Coverage::Gutter as u8);
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    // Attributes, in parallel over rows.
    let mut barycentrics = Image::new(width, height, 3, 0.0f32);
    let mut position = Image::new(width, height, 3, 0.0f32);
    let mut normal = Image::new(width, height, 3, 0.0f32);
    barycentrics
        .data_mut()
        .par_chunks_mut(width * 3)
        .zip(position.data_mut().par_chunks_mut(width * 3))
        .zip(normal.data_mut().par_chunks_mut(width * 3))
        .zip(triangle.data().par_chunks(width))
        .enumerate()
        .for_each(|(y, (((br, pr), nr), ids))| {
            for (x, &id) in ids.iter().enumerate() {
                if id == NO_TRIANGLE {
                    continue;
                }
                let ut = mesh.uv_triangles[id as usize];
                let tri = mesh.triangles[id as usize];
                let t = ut.map(|i| to_px(mesh.uvs[i as usize]));
                let b = bary2(&t, [x as f64, y as f64]);
                let mut pos = [0.0f64; 3];
                let mut nor = [0.0f64; 3];
                for k in 0..3 {
                    let p = mesh.positions[tri[k] as usize];
                    let n = normals[tri[k] as usize];
                    for c in 0..3 {
                        pos[c] += b[k] * p[c] as f64;
                        nor[c] += b[k] * n[c] as f64;
                    }
                }
                let l = (nor[0] * nor[0] + nor[1] * nor[1] + nor[2] * nor[2]).sqrt();
                if l > 0.0 {
                    nor = nor.map(|v| v / l);
                }
                for c in 0..3 {
                    br[x * 3 + c] = b[c] as f32;
                    pr[x * 3 + c] = pos[c] as f32;
                    nr[x * 3 + c] = nor[c] as f32;
                }
            }
        });
    Ok(UvMap { triangle, barycentrics, position, normal, coverage })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quad_covers_every_texel_once_with_exact_positions() {
        // A unit quad in the z = 0 plane whose UVs are its xy (v flipped: v = 1 − y).
        let mut m = TriMesh::new(
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2], [0, 2, 3]],
        );
        m.uvs = vec![[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
        m.uv_triangles = m.triangles.clone();
        let map = rasterize_uv(&m, 16, 8, &UvOptions { dilate_px: 0 }).unwrap();
        assert!(map.coverage.data().iter().all(|&c| c == Coverage::Inside as u8));
        for (x, y) in [(0, 0), (15, 7), (3, 5)] {
            let p = map.position.pixel(x, y);
            assert!((p[0] - (x as f32 + 0.5) / 16.0).abs() < 1e-6);
            assert!((p[1] - (1.0 - (y as f32 + 0.5) / 8.0)).abs() < 1e-6);
            assert_eq!(map.normal.pixel(x, y), &[0.0, 0.0, 1.0]);
            let b = map.barycentrics.pixel(x, y);
            assert!((b[0] + b[1] + b[2] - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn gutters_extend_islands() {
        let m = crate::shapes::head_like(12, 16);
        let plain = rasterize_uv(&m, 64, 64, &UvOptions { dilate_px: 0 }).unwrap();
        let dil = rasterize_uv(&m, 64, 64, &UvOptions { dilate_px: 2 }).unwrap();
        let inside = plain.coverage.data().iter().filter(|&&c| c == 1).count();
        // Between the pole caps the sphere's UVs fill the square (the seam is a shared edge).
        for y in 6..58 {
            for x in 0..64 {
                assert_eq!(plain.coverage.get(x, y, 0), 1, "{x} {y}");
            }
        }
        assert_eq!(dil.mask().data().iter().filter(|&&c| c == 255).count(), inside);
        // A single small island gets a gutter ring.
        let mut s = TriMesh::new(vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], vec![[0, 1, 2]]);
        s.uvs = vec![[0.3, 0.3], [0.7, 0.3], [0.3, 0.7]];
        s.uv_triangles = vec![[0, 1, 2]];
        let a = rasterize_uv(&s, 32, 32, &UvOptions { dilate_px: 0 }).unwrap();
        let b = rasterize_uv(&s, 32, 32, &UvOptions { dilate_px: 2 }).unwrap();
        let n_in = a.coverage.data().iter().filter(|&&c| c == 1).count();
        let n_gut = b.coverage.data().iter().filter(|&&c| c == 2).count();
        assert!(n_in > 50 && n_gut > 40, "{n_in} {n_gut}");
        // Gutter positions continue the plane linearly (extrapolated barycentrics).
        for y in 0..32 {
            for x in 0..32 {
                if b.coverage.get(x, y, 0) == 2 {
                    let p = b.position.pixel(x, y);
                    let u = (x as f32 + 0.5) / 32.0;
                    assert!((p[0] - (u - 0.3) / 0.4).abs() < 1e-4);
                }
            }
        }
    }
}
