//! Visibility: a tiled (row-band), multi-threaded, watertight z-buffer rasteriser.
//!
//! Vertices are projected with the pinhole camera and snapped to 1/256 pixel
//! ([`SUBPIXEL_BITS`]); edge functions are evaluated exactly in `i64`, with the
//! top-left fill rule, so two triangles sharing an edge never both cover a sample
//! and never both miss it (no cracks, no double coverage). Samples are pixel
//! centres: pixel (i, j) is sampled at continuous coordinate (i, j) (DESIGN §3).
//! Depth testing interpolates 1/z linearly in screen space (exact for planar
//! triangles under perspective); ties keep the triangle with the lower index, so
//! the result is deterministic regardless of the number of threads.
//!
//! Triangles with a vertex closer than the near plane (or projecting beyond ±2²⁰
//! pixels) are dropped, not clipped.

use rayon::prelude::*;

use hifihead_core::{Camera, Image};

use crate::real::Real;

/// Sub-pixel precision of the snapped vertex coordinates (1/256 pixel).
pub const SUBPIXEL_BITS: u32 = 8;
const SUB: i64 = 1 << SUBPIXEL_BITS;
/// Rows per band (the unit of parallel work).
pub(crate) const BAND_ROWS: usize = 16;
/// Projected coordinates beyond this many pixels drop the triangle.
const MAX_PIXELS: f64 = (1u64 << 20) as f64;

/// Triangle id of a pixel no triangle covers.
pub const NO_TRIANGLE: u32 = u32::MAX;

/// Which faces the rasteriser keeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cull {
    /// Drop triangles seen from behind (clockwise on screen for our counter-clockwise
    /// front faces). Right for closed meshes and for fitting.
    Back,
    /// Keep both sides.
    None,
}

/// A vertex projected to snapped screen coordinates.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct ScreenVertex {
    pub x: i64,
    pub y: i64,
    pub inv_z: f32,
    pub ok: bool,
}

/// Projects camera-frame points; vertices closer than `near_m` are marked unusable.
pub(crate) fn project_vertices<T: Real>(pc: &[[T; 3]], cam: &Camera, near_m: f64) -> Vec<ScreenVertex> {
    pc.iter()
        .map(|p| {
            let z = p[2].f64();
            if z.is_nan() || z <= near_m || !z.is_finite() {
                return ScreenVertex::default();
            }
            let u = cam.fx * p[0].f64() / z + cam.cx;
            let v = cam.fy * p[1].f64() / z + cam.cy;
            if !(u.abs() < MAX_PIXELS && v.abs() < MAX_PIXELS) {
                return ScreenVertex::default();
            }
            ScreenVertex {
                x: round_i64(u * SUB as f64),
                y: round_i64(v * SUB as f64),
                inv_z: (1.0 / z) as f32,
                ok: true,
            }
        })
        .collect()
}

/// Round to nearest (ties away from zero) without a libm call (|v| < 2⁵²).
#[inline(always)]
pub(crate) fn round_i64(v: f64) -> i64 {
    let t = v.abs() + 0.5;
    let i = t as i64; // truncation = floor for t ≥ 0
    if v < 0.0 {
        -i
    } else {
        i
    }
}

/// ⌈v / 256⌉ for sub-pixel coordinates (arithmetic shift = floor division).
#[inline(always)]
fn ceil_px(v: i64) -> i64 {
    (v + SUB - 1) >> SUBPIXEL_BITS
}

/// ⌊v / 256⌋.
#[inline(always)]
fn floor_px(v: i64) -> i64 {
    v >> SUBPIXEL_BITS
}

/// Twice the signed area of a snapped triangle (positive = clockwise on screen with
/// y down, which is what a back face gives under our conventions).
#[inline(always)]
pub(crate) fn area2(p: &[[i64; 2]; 3]) -> i64 {
    (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1])
}

/// Calls `f(x, y, e)` for every pixel centre (x, y) inside the snapped triangle `p`
/// (`area2(p) > 0` required) within columns `[x_lo, x_hi)` and rows `[y_lo, y_hi)`;
/// `e[i]` is the edge function opposite vertex i, so the screen-space barycentrics
/// are `e[i] / area2(p)`. Top-left fill rule.
#[inline(always)]
pub(crate) fn raster_triangle(
    p: &[[i64; 2]; 3],
    x_lo: i64,
    x_hi: i64,
    y_lo: i64,
    y_hi: i64,
    mut f: impl FnMut(i64, i64, [i64; 3]),
) {
    let min_x = p[0][0].min(p[1][0]).min(p[2][0]);
    let max_x = p[0][0].max(p[1][0]).max(p[2][0]);
    let min_y = p[0][1].min(p[1][1]).min(p[2][1]);
    let max_y = p[0][1].max(p[1][1]).max(p[2][1]);
    let px0 = ceil_px(min_x).max(x_lo);
    let px1 = floor_px(max_x).min(x_hi - 1);
    let py0 = ceil_px(min_y).max(y_lo);
    let py1 = floor_px(max_y).min(y_hi - 1);
    if px0 > px1 || py0 > py1 {
        return;
    }
    // Edge i runs from vertex i+1 to vertex i+2: E(q) = (b−a) × (q−a).
    let mut a = [0i64; 3];
    let mut b = [0i64; 3];
    let mut row = [0i64; 3];
    let mut bias = [0i64; 3];
    for i in 0..3 {
        let va = p[(i + 1) % 3];
        let vb = p[(i + 2) % 3];
        let dx = vb[0] - va[0];
        let dy = vb[1] - va[1];
        a[i] = -dy;
        b[i] = dx;
        // Top-left rule (clockwise on screen, y down): top edges run +x, left edges run −y.
        let top_left = dy < 0 || (dy == 0 && dx > 0);
        bias[i] = if top_left { 0 } else { -1 };
        row[i] = a[i] * (px0 * SUB - va[0]) + b[i] * (py0 * SUB - va[1]);
    }
    let step_x = [a[0] * SUB, a[1] * SUB, a[2] * SUB];
    let step_y = [b[0] * SUB, b[1] * SUB, b[2] * SUB];
    for y in py0..=py1 {
        // The columns where every edge function (with its bias) is ≥ 0, solved per edge
        // in integers: the same pixels as testing each column of the bounding box, but
        // long thin triangles (hair cards) no longer cost their whole bounding box.
        let (mut lo, mut hi) = (0i64, px1 - px0);
        for i in 0..3 {
            let (r, s) = (row[i] + bias[i], step_x[i]);
            // r + s·k ≥ 0 for column k = x − px0.
            if s > 0 {
                lo = lo.max((-r).div_euclid(s) + i64::from((-r).rem_euclid(s) != 0));
            } else if s < 0 {
                hi = hi.min(r.div_euclid(-s));
            } else if r < 0 {
                hi = -1;
            }
        }
        if lo <= hi {
            let mut e = [row[0] + step_x[0] * lo, row[1] + step_x[1] * lo, row[2] + step_x[2] * lo];
            for x in px0 + lo..=px0 + hi {
                debug_assert!((e[0] + bias[0]) | (e[1] + bias[1]) | (e[2] + bias[2]) >= 0);
                f(x, y, e);
                e[0] += step_x[0];
                e[1] += step_x[1];
                e[2] += step_x[2];
            }
        }
        row[0] += step_y[0];
        row[1] += step_y[1];
        row[2] += step_y[2];
    }
}

/// Per-band triangle lists (triangles that cover at least one pixel centre's bounding box
/// in the band), in triangle order. Oriented so that `area2 > 0`.
fn bin_triangles(
    sv: &[ScreenVertex],
    triangles: &[[u32; 3]],
    width: usize,
    height: usize,
    cull: Cull,
) -> Vec<Vec<u32>> {
    let bands = height.div_ceil(BAND_ROWS);
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); bands];
    let (w, h) = (width as i64, height as i64);
    for (id, t) in triangles.iter().enumerate() {
        let (Some(a), Some(b), Some(c)) = (sv.get(t[0] as usize), sv.get(t[1] as usize), sv.get(t[2] as usize)) else {
            continue;
        };
        if !(a.ok && b.ok && c.ok) {
            continue;
        }
        let p = [[a.x, a.y], [b.x, b.y], [c.x, c.y]];
        let ar = area2(&p);
        if ar == 0 || (cull == Cull::Back && ar > 0) {
            continue;
        }
        let px0 = ceil_px(a.x.min(b.x).min(c.x)).max(0);
        let px1 = floor_px(a.x.max(b.x).max(c.x)).min(w - 1);
        let py0 = ceil_px(a.y.min(b.y).min(c.y)).max(0);
        let py1 = floor_px(a.y.max(b.y).max(c.y)).min(h - 1);
        if px0 > px1 || py0 > py1 {
            continue;
        }
        for band in (py0 as usize / BAND_ROWS)..=(py1 as usize / BAND_ROWS) {
            bins[band].push(id as u32);
        }
    }
    bins
}

/// The triangle id seen at every pixel (`NO_TRIANGLE` where none) of camera-frame
/// vertex positions `camera_positions`.
pub fn rasterize<T: Real>(
    camera_positions: &[[T; 3]],
    triangles: &[[u32; 3]],
    camera: &Camera,
    cull: Cull,
    near_m: f64,
) -> Image<u32> {
    rasterize_with(camera_positions, triangles, camera, cull, near_m, None)
}

/// A fragment test: `keep(triangle, barycentrics)` with perspective-correct
/// barycentrics of the pixel centre on the triangle (in its vertex order); a fragment
/// it refuses is discarded before the depth test (alpha-tested cards).
pub type FragmentTest<'a> = &'a (dyn Fn(u32, [f32; 3]) -> bool + Sync);

/// [`rasterize`] with an optional fragment test (`None`: every fragment is kept,
/// exactly as [`rasterize`]).
pub fn rasterize_with<T: Real>(
    camera_positions: &[[T; 3]],
    triangles: &[[u32; 3]],
    camera: &Camera,
    cull: Cull,
    near_m: f64,
    keep: Option<FragmentTest<'_>>,
) -> Image<u32> {
    let (w, h) = (camera.width, camera.height);
    let sv = project_vertices(camera_positions, camera, near_m);
    let bins = bin_triangles(&sv, triangles, w, h, cull);
    let mut ids = Image::new(w, h, 1, NO_TRIANGLE);
    if w == 0 || h == 0 {
        return ids;
    }
    ids.data_mut().par_chunks_mut(w * BAND_ROWS).zip(bins.par_iter()).enumerate().for_each(|(band, (out, bin))| {
        let y0 = (band * BAND_ROWS) as i64;
        let rows = out.len() / w;
        let mut zbuf = vec![0.0f32; out.len()];
        for &id in bin {
            let t = triangles[id as usize];
            let mut v = [sv[t[0] as usize], sv[t[1] as usize], sv[t[2] as usize]];
            let mut p = [[v[0].x, v[0].y], [v[1].x, v[1].y], [v[2].x, v[2].y]];
            let mut ar = area2(&p);
            let swapped = ar < 0;
            if swapped {
                p.swap(1, 2);
                v.swap(1, 2);
                ar = -ar;
            }
            let inv_area = 1.0 / ar as f32;
            let iz = [v[0].inv_z * inv_area, v[1].inv_z * inv_area, v[2].inv_z * inv_area];
            raster_triangle(&p, 0, w as i64, y0, y0 + rows as i64, |x, y, e| {
                let c = [e[0] as f32 * iz[0], e[1] as f32 * iz[1], e[2] as f32 * iz[2]];
                let inv_z = c[0] + c[1] + c[2];
                let k = (y - y0) as usize * w + x as usize;
                if inv_z > zbuf[k] {
                    if let Some(keep) = keep {
                        let b = [c[0] / inv_z, c[1] / inv_z, c[2] / inv_z];
                        // Back to the triangle's own vertex order.
                        let b = if swapped { [b[0], b[2], b[1]] } else { b };
                        if !keep(id, b) {
                            return;
                        }
                    }
                    zbuf[k] = inv_z;
                    out[k] = id;
                }
            });
        }
    });
    ids
}

#[cfg(test)]
mod tests {
    use super::*;

    fn snap(p: [[f64; 2]; 3]) -> [[i64; 2]; 3] {
        p.map(|q| q.map(|c| round_i64(c * SUB as f64)))
    }

    #[test]
    fn rounding_and_pixel_ranges() {
        for v in [-3.5, -2.5, -0.4, 0.0, 0.49, 0.5, 1.5, 1e9 + 0.25] {
            assert_eq!(round_i64(v), v.round() as i64, "{v}");
        }
        for v in [-513i64, -512, -511, -1, 0, 1, 255, 256, 257] {
            assert_eq!(floor_px(v), v.div_euclid(SUB));
            assert_eq!(ceil_px(v), (v + SUB - 1).div_euclid(SUB));
        }
    }

    fn covered(p: [[f64; 2]; 3], w: i64, h: i64) -> Vec<(i64, i64)> {
        let mut s = snap(p);
        if area2(&s) < 0 {
            s.swap(1, 2);
        }
        let mut v = Vec::new();
        raster_triangle(&s, 0, w, 0, h, |x, y, _| v.push((x, y)));
        v
    }

    /// Every column of the bounding box tested against the three edge functions: the
    /// definition `raster_triangle`'s per-row spans must reproduce.
    fn covered_by_scan(p: [[f64; 2]; 3], w: i64, h: i64) -> Vec<(i64, i64, [i64; 3])> {
        let mut s = snap(p);
        if area2(&s) < 0 {
            s.swap(1, 2);
        }
        let mut v = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let q = [x * SUB, y * SUB];
                let mut e = [0i64; 3];
                let mut inside = true;
                for i in 0..3 {
                    let (va, vb) = (s[(i + 1) % 3], s[(i + 2) % 3]);
                    let (dx, dy) = (vb[0] - va[0], vb[1] - va[1]);
                    e[i] = -dy * (q[0] - va[0]) + dx * (q[1] - va[1]);
                    let bias = if dy < 0 || (dy == 0 && dx > 0) { 0 } else { -1 };
                    inside &= e[i] + bias >= 0;
                }
                if inside && area2(&s) != 0 {
                    v.push((x, y, e));
                }
            }
        }
        v
    }

    #[test]
    fn row_spans_equal_the_bounding_box_scan() {
        let mut rng = hifihead_core::SplitMix64::new(11);
        let mut uni = |lo: f64, hi: f64| lo + (hi - lo) * (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        let (w, h) = (48i64, 40i64);
        for k in 0..400 {
            // Ordinary, long and thin (cards), pixel-aligned and partly outside triangles.
            let mut p = [[uni(-8.0, 56.0), uni(-8.0, 48.0)]; 3];
            p[1] = [uni(-8.0, 56.0), uni(-8.0, 48.0)];
            p[2] = if k % 3 == 0 {
                [p[1][0] + uni(-0.8, 0.8), p[1][1] + uni(-0.8, 0.8)]
            } else {
                [uni(-8.0, 56.0), uni(-8.0, 48.0)]
            };
            if k % 5 == 0 {
                p = p.map(|q| q.map(|c| c.round()));
            }
            let mut s = snap(p);
            if area2(&s) == 0 {
                continue;
            }
            if area2(&s) < 0 {
                s.swap(1, 2);
            }
            let mut got = Vec::new();
            raster_triangle(&s, 0, w, 0, h, |x, y, e| got.push((x, y, e)));
            assert_eq!(got, covered_by_scan(p, w, h), "triangle {k}: {p:?}");
        }
    }

    #[test]
    fn shared_edges_cover_each_sample_once() {
        // A fan of triangles around a centre on pixel-centre-aligned and random points:
        // every pixel of the covered square is hit exactly once.
        let n = 16;
        let (w, h) = (40i64, 40i64);
        let mut count = vec![0u32; (w * h) as usize];
        let c = [20.0, 20.0];
        let ring: Vec<[f64; 2]> = (0..n)
            .map(|i| {
                let a = i as f64 / n as f64 * std::f64::consts::TAU;
                // Radii chosen so some vertices land exactly on pixel centres.
                let r = if i % 2 == 0 { 15.0 } else { 13.37 };
                [c[0] + r * a.cos(), c[1] + r * a.sin()]
            })
            .collect();
        for i in 0..n {
            for (x, y) in covered([c, ring[i], ring[(i + 1) % n]], w, h) {
                count[(y * w + x) as usize] += 1;
            }
        }
        assert!(count.iter().all(|&k| k <= 1), "double coverage");
        // Samples well inside the polygon are covered.
        for y in 12..28 {
            for x in 12..28 {
                assert_eq!(count[(y * w + x) as usize], 1, "hole at {x},{y}");
            }
        }
        // Axis-aligned square split on its diagonal through pixel centres.
        let q = [[2.0, 2.0], [6.0, 2.0], [6.0, 6.0], [2.0, 6.0]];
        let mut cnt = std::collections::HashMap::new();
        for t in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
            for s in covered(t, w, h) {
                *cnt.entry(s).or_insert(0) += 1;
            }
        }
        assert!(cnt.values().all(|&k| k == 1));
        // Top-left: pixel rows 2..6 and columns 2..6 minus the bottom and right edge.
        assert_eq!(cnt.len(), 16);
        assert!(cnt.contains_key(&(2, 2)) && !cnt.contains_key(&(6, 3)) && !cnt.contains_key(&(3, 6)));
    }
}
