//! The default model's **face-first UV layout** (issue 11 point 0).
//!
//! The hm08 atlas gives the whole head one island, face and scalp together, sized for
//! a body texture: re-packed alone, the face got 7 % of the square (2.6 texels/mm at
//! 2048²). Here the face is cut out as its own chart and given most of the square:
//!
//! 1. **Charts.** The face chart is the largest connected set of fine quads with at
//!    least 3 of their 4 corners in the face mask (the completion mask A,
//!    `mpfb_face.jpg`, which spans brows to chin and cheek to cheek); its border is
//!    the new seam (at the hair line, in front of the ears and under the jaw). The
//!    rest of the atlas' head island is cut along the mid-sagittal plane into a left
//!    and a right half (the seam runs over the crown and down the nape, in the hair,
//!    and under the chin); the other atlas islands (ears, eye and mouth cavities) stay
//!    as they are.
//! 2. **Flattening.** Every chart keeps the atlas' own flattening (MakeHuman's, low
//!    distortion on the face: measured by `hifihead_geometry::uv_layout`), cut along
//!    the new seams; UV corners on a new seam are duplicated, so each new corner maps
//!    to one atlas corner ([`FaceFirstLayout::atlas_uvs`], for the atlas masks).
//! 3. **Packing.** The face chart is turned upright (the head's +Y up the map) and
//!    scaled to the square's full height at the left. The other charts share one
//!    smaller scale, found by bisection as the largest at which all of them fit into
//!    what is left, placed largest first at the lowest, then leftmost free position
//!    of an occupancy grid (any of 4 quarter turns; never mirrored, so every chart
//!    keeps its winding), with a padding of [`LayoutOptions::padding`] around every
//!    chart.

use std::collections::HashMap;

/// Options of [`face_first_layout`].
#[derive(Clone, Copy, Debug)]
pub struct LayoutOptions {
    /// Cells per side of the occupancy grid of the packer.
    pub grid: usize,
    /// Free cells kept around every chart (and at the square's border).
    pub padding: usize,
    /// The largest share of the square's width the face chart may take.
    pub face_width: f64,
}

impl Default for LayoutOptions {
    /// 256 cells (8 texels at 2048²) and one cell of padding: charts at least 8
    /// texels apart at 2048², 2 at 512².
    fn default() -> Self {
        LayoutOptions { grid: 256, padding: 1, face_width: 0.93 }
    }
}

/// A UV layout of the fine head (OBJ orientation: v = 0 at the bottom).
#[derive(Clone, Debug)]
pub struct FaceFirstLayout {
    /// UV corner indices per fine quad (into `uvs`).
    pub quad_uvs: Vec<[u32; 4]>,
    /// UVs in the unit square.
    pub uvs: Vec<[f64; 2]>,
    /// The atlas UV of every new corner.
    pub atlas_uvs: Vec<[f64; 2]>,
    /// Whether each fine quad lies in the face chart.
    pub face_quad: Vec<bool>,
    /// UV units per atlas unit on the face chart and on the others.
    pub face_scale: f64,
    pub rest_scale: f64,
    /// Charts (connected components) packed.
    pub charts: usize,
}

fn find(p: &mut [u32], mut i: u32) -> u32 {
    while p[i as usize] != i {
        p[i as usize] = p[p[i as usize] as usize];
        i = p[i as usize];
    }
    i
}

fn union(p: &mut [u32], a: u32, b: u32) {
    let (a, b) = (find(p, a), find(p, b));
    if a != b {
        p[a as usize] = b;
    }
}

/// Connected components of quads through shared UV corners: a component id per quad
/// (dense, from 0) and the count.
fn components(quad_uvs: &[[u32; 4]], n_uv: usize, keep: impl Fn(usize) -> bool) -> (Vec<u32>, usize) {
    let mut parent: Vec<u32> = (0..n_uv as u32).collect();
    for (q, t) in quad_uvs.iter().enumerate() {
        if keep(q) {
            for i in 1..4 {
                union(&mut parent, t[0], t[i]);
            }
        }
    }
    let mut ids: HashMap<u32, u32> = HashMap::new();
    let mut out = vec![u32::MAX; quad_uvs.len()];
    for (q, t) in quad_uvs.iter().enumerate() {
        if keep(q) {
            let r = find(&mut parent, t[0]);
            let n = ids.len() as u32;
            out[q] = *ids.entry(r).or_insert(n);
        }
    }
    let n = ids.len();
    (out, n)
}

/// A chart ready for packing: its corners (local UVs, already rotated) and its UV
/// triangles (local corner indices).
struct Chart {
    corners: Vec<u32>,
    local: Vec<[f64; 2]>,
    triangles: Vec<[u32; 3]>,
    area: f64,
}

impl Chart {
    fn bbox(&self) -> [f64; 4] {
        let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for p in &self.local {
            b[0] = b[0].min(p[0]);
            b[1] = b[1].min(p[1]);
            b[2] = b[2].max(p[0]);
            b[3] = b[3].max(p[1]);
        }
        b
    }
}

/// The chart's points turned by `quarter` quarter turns (counter-clockwise), scaled
/// by `s` and moved to start at the origin; also returns the extent.
fn placed_points(c: &Chart, quarter: u8, s: f64) -> (Vec<[f64; 2]>, [f64; 2]) {
    let turned: Vec<[f64; 2]> = c
        .local
        .iter()
        .map(|p| match quarter % 4 {
            0 => [p[0], p[1]],
            1 => [-p[1], p[0]],
            2 => [-p[0], -p[1]],
            _ => [p[1], -p[0]],
        })
        .collect();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in &turned {
        for a in 0..2 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let pts = turned.iter().map(|p| [(p[0] - lo[0]) * s, (p[1] - lo[1]) * s]).collect();
    (pts, [(hi[0] - lo[0]) * s, (hi[1] - lo[1]) * s])
}

/// A bit mask on the packer's grid: `rows` rows of `words` u64 words.
#[derive(Clone)]
struct Mask {
    w: usize,
    h: usize,
    words: usize,
    bits: Vec<u64>,
}

impl Mask {
    fn new(w: usize, h: usize) -> Mask {
        let words = w.div_ceil(64).max(1);
        Mask { w, h, words, bits: vec![0; words * h.max(1)] }
    }
    fn set(&mut self, x: usize, y: usize) {
        if x < self.w && y < self.h {
            self.bits[y * self.words + x / 64] |= 1 << (x % 64);
        }
    }
    fn get(&self, x: usize, y: usize) -> bool {
        x < self.w && y < self.h && self.bits[y * self.words + x / 64] & (1 << (x % 64)) != 0
    }
    /// Square dilation by `r` cells (grows the mask by `r` on every side).
    fn dilated(&self, r: usize) -> Mask {
        let mut out = Mask::new(self.w + 2 * r, self.h + 2 * r);
        for y in 0..self.h {
            for x in 0..self.w {
                if self.get(x, y) {
                    for yy in y..=y + 2 * r {
                        for xx in x..=x + 2 * r {
                            out.set(xx, yy);
                        }
                    }
                }
            }
        }
        out
    }
    /// Whether `other` placed at (ox, oy) overlaps a set cell (or leaves the mask).
    fn collides(&self, other: &Mask, ox: usize, oy: usize) -> bool {
        if ox + other.w > self.w || oy + other.h > self.h {
            return true;
        }
        let (sh, base) = (ox % 64, ox / 64);
        for r in 0..other.h {
            let row = &self.bits[(oy + r) * self.words..(oy + r + 1) * self.words];
            for k in 0..other.words {
                let b = other.bits[r * other.words + k];
                if b == 0 {
                    continue;
                }
                if row[base + k] & (b << sh) != 0 {
                    return true;
                }
                if sh > 0 && base + k + 1 < self.words && row[base + k + 1] & (b >> (64 - sh)) != 0 {
                    return true;
                }
            }
        }
        false
    }
    fn stamp(&mut self, other: &Mask, ox: usize, oy: usize) {
        for y in 0..other.h {
            for x in 0..other.w {
                if other.get(x, y) {
                    self.set(ox + x, oy + y);
                }
            }
        }
    }
}

/// Cells covered by the triangles of `pts` (grid units): every cell whose centre lies
/// in a triangle, plus the cells of the corners (so slivers are not lost).
fn raster(pts: &[[f64; 2]], tris: &[[u32; 3]], extent: [f64; 2]) -> Mask {
    let mut m = Mask::new(extent[0].ceil() as usize + 1, extent[1].ceil() as usize + 1);
    for p in pts {
        m.set(p[0] as usize, p[1] as usize);
    }
    for t in tris {
        let [a, b, c] = [pts[t[0] as usize], pts[t[1] as usize], pts[t[2] as usize]];
        let den = (b[1] - c[1]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[1] - c[1]);
        if den.abs() < 1e-18 {
            continue;
        }
        let x0 = a[0].min(b[0]).min(c[0]).floor().max(0.0) as usize;
        let x1 = a[0].max(b[0]).max(c[0]).ceil() as usize;
        let y0 = a[1].min(b[1]).min(c[1]).floor().max(0.0) as usize;
        let y1 = a[1].max(b[1]).max(c[1]).ceil() as usize;
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let l0 = ((b[1] - c[1]) * (px - c[0]) + (c[0] - b[0]) * (py - c[1])) / den;
                let l1 = ((c[1] - a[1]) * (px - c[0]) + (a[0] - c[0]) * (py - c[1])) / den;
                let l2 = 1.0 - l0 - l1;
                if l0 >= -1e-9 && l1 >= -1e-9 && l2 >= -1e-9 {
                    m.set(x, y);
                }
            }
        }
    }
    m
}

/// Where a chart went: quarter turns, scale (UV per atlas unit) and the UV of its
/// local origin.
#[derive(Clone, Copy)]
struct Placement {
    quarter: u8,
    offset: [f64; 2],
}

/// Packs `charts` (all at `scale`, UV units per local unit) into the free cells of
/// `occ`; `None` if one does not fit.
fn pack(charts: &[&Chart], scale: f64, occ: &Mask, opts: &LayoutOptions) -> Option<Vec<Placement>> {
    let g = opts.grid as f64;
    let mut occ = occ.clone();
    let mut out = Vec::with_capacity(charts.len());
    for c in charts {
        let mut best: Option<(usize, usize, u8, Mask)> = None;
        for quarter in 0..4u8 {
            let (pts, ext) = placed_points(c, quarter, scale * g);
            let m = raster(&pts, &c.triangles, ext).dilated(opts.padding);
            if m.w > occ.w || m.h > occ.h {
                continue;
            }
            'scan: for oy in 0..=occ.h - m.h {
                if best.as_ref().is_some_and(|b| b.1 < oy) {
                    break;
                }
                for ox in 0..=occ.w - m.w {
                    if !occ.collides(&m, ox, oy) {
                        if best.as_ref().is_none_or(|b| (oy, ox) < (b.1, b.0)) {
                            best = Some((ox, oy, quarter, m.clone()));
                        }
                        break 'scan;
                    }
                }
            }
        }
        let (ox, oy, quarter, m) = best?;
        occ.stamp(&m, ox, oy);
        // The raster's cell (padding, padding) holds the chart's local origin.
        out.push(Placement { quarter, offset: [(ox + opts.padding) as f64 / g, (oy + opts.padding) as f64 / g] });
    }
    Some(out)
}

/// The face-first layout of the fine head. `quads` are the fine quads (vertex
/// indices), `quad_uvs` their atlas corners into `atlas` (OBJ orientation),
/// `positions` the fine vertices (any unit; +Y up, +X the subject's left, the
/// mid-sagittal plane at x = 0) and `face` the face mask per vertex.
pub fn face_first_layout(
    quads: &[[u32; 4]],
    quad_uvs: &[[u32; 4]],
    atlas: &[[f64; 2]],
    positions: &[[f64; 3]],
    face: &[bool],
    opts: &LayoutOptions,
) -> FaceFirstLayout {
    let nq = quads.len();
    let in_face = |q: usize| quads[q].iter().filter(|&&v| face.get(v as usize).copied().unwrap_or(false)).count() >= 3;
    // The face chart: the largest connected set of face quads.
    let (fc, nf) = components(quad_uvs, atlas.len(), in_face);
    let mut count = vec![0usize; nf];
    for &c in fc.iter().filter(|&&c| c != u32::MAX) {
        count[c as usize] += 1;
    }
    let biggest = (0..nf).max_by_key(|&c| count[c]).map(|c| c as u32);
    let face_quad: Vec<bool> = (0..nq).map(|q| biggest.is_some() && fc[q] == biggest.unwrap_or(0)).collect();
    // Atlas islands; the one holding the face is the head island.
    let (island, ni) = components(quad_uvs, atlas.len(), |_| true);
    let mut face_in = vec![0usize; ni];
    for q in (0..nq).filter(|&q| face_quad[q]) {
        face_in[island[q] as usize] += 1;
    }
    let head_island = (0..ni).max_by_key(|&i| face_in[i]).unwrap_or(0) as u32;
    // Chart of every quad: 0 face, 1/2 the head island's left/right, 3 + island.
    let chart: Vec<u32> = (0..nq)
        .map(|q| {
            if face_quad[q] {
                0
            } else if island[q] == head_island {
                let x: f64 = quads[q].iter().map(|&v| positions[v as usize][0]).sum();
                if x >= 0.0 {
                    1
                } else {
                    2
                }
            } else {
                3 + island[q]
            }
        })
        .collect();
    // New corners: one per (atlas corner, chart).
    let mut index: HashMap<(u32, u32), u32> = HashMap::new();
    let mut atlas_uvs: Vec<[f64; 2]> = Vec::new();
    let new_quad_uvs: Vec<[u32; 4]> = (0..nq)
        .map(|q| {
            quad_uvs[q].map(|t| {
                *index.entry((t, chart[q])).or_insert_with(|| {
                    atlas_uvs.push(atlas[t as usize]);
                    (atlas_uvs.len() - 1) as u32
                })
            })
        })
        .collect();
    let n_uv = atlas_uvs.len();
    // Charts to pack: connected components of the new corners.
    let (comp, nc) = components(&new_quad_uvs, n_uv, |_| true);
    let mut charts: Vec<Chart> = Vec::with_capacity(nc);
    let mut local_of: Vec<(u32, u32)> = vec![(u32::MAX, 0); n_uv];
    let mut face_chart = None;
    charts.resize_with(nc, || Chart { corners: Vec::new(), local: Vec::new(), triangles: Vec::new(), area: 0.0 });
    for q in 0..nq {
        let c = comp[q] as usize;
        if face_quad[q] {
            face_chart = Some(c);
        }
        let ch = &mut charts[c];
        let mut loc = [0u32; 4];
        for (i, &t) in new_quad_uvs[q].iter().enumerate() {
            if local_of[t as usize].0 == u32::MAX {
                local_of[t as usize] = (c as u32, ch.corners.len() as u32);
                ch.corners.push(t);
                ch.local.push(atlas_uvs[t as usize]);
            }
            loc[i] = local_of[t as usize].1;
        }
        for tri in [[loc[0], loc[1], loc[2]], [loc[0], loc[2], loc[3]]] {
            let [a, b, cc] = tri.map(|i| ch.local[i as usize]);
            ch.area += 0.5 * ((b[0] - a[0]) * (cc[1] - a[1]) - (cc[0] - a[0]) * (b[1] - a[1])).abs();
            ch.triangles.push(tri);
        }
    }
    // Turn the face chart upright: the least-squares direction of +Y in its UVs.
    if let Some(f) = face_chart {
        let ch = &mut charts[f];
        let up = upright_direction(&ch.local, ch.corners.iter().map(|&t| t as usize), &new_quad_uvs, quads, positions);
        let [dx, dy] = up;
        for p in &mut ch.local {
            *p = [dy * p[0] - dx * p[1], dx * p[0] + dy * p[1]];
        }
    }
    let g = opts.grid as f64;
    let pad = opts.padding as f64 / g;
    let mut occ = Mask::new(opts.grid, opts.grid);
    let mut placements: Vec<Option<(Placement, f64)>> = vec![None; nc];
    let mut face_scale = 0.0;
    if let Some(f) = face_chart {
        let b = charts[f].bbox();
        let (w, h) = (b[2] - b[0], b[3] - b[1]);
        face_scale = ((1.0 - 2.0 * pad - 2.0 / g) / h.max(1e-12)).min(opts.face_width / w.max(1e-12));
        let (pts, ext) = placed_points(&charts[f], 0, face_scale * g);
        let m = raster(&pts, &charts[f].triangles, ext).dilated(opts.padding);
        occ.stamp(&m, 0, 0);
        placements[f] = Some((Placement { quarter: 0, offset: [pad, pad] }, face_scale));
    }
    let mut rest: Vec<usize> = (0..nc).filter(|&c| Some(c) != face_chart).collect();
    rest.sort_by(|&a, &b| charts[b].area.partial_cmp(&charts[a].area).unwrap_or(std::cmp::Ordering::Equal));
    let refs: Vec<&Chart> = rest.iter().map(|&c| &charts[c]).collect();
    // Bisection on the common scale of the other charts (never above the face's).
    let upper = if face_scale > 0.0 { face_scale } else { 1.0 };
    let mut best: Option<(f64, Vec<Placement>)> = pack(&refs, upper, &occ, opts).map(|p| (upper, p));
    if best.is_none() {
        let (mut lo, mut hi) = (0.0f64, upper);
        for _ in 0..16 {
            let s = 0.5 * (lo + hi);
            match pack(&refs, s, &occ, opts) {
                Some(p) => {
                    lo = s;
                    best = Some((s, p));
                }
                None => hi = s,
            }
        }
    }
    let rest_scale = best.as_ref().map(|b| b.0).unwrap_or(0.0);
    if let Some((s, p)) = best {
        for (k, &c) in rest.iter().enumerate() {
            placements[c] = Some((p[k], s));
        }
    }
    let mut uvs = vec![[0.0f64; 2]; n_uv];
    for (c, ch) in charts.iter().enumerate() {
        let Some((pl, s)) = placements[c] else { continue };
        let (pts, _) = placed_points(ch, pl.quarter, s);
        for (k, &t) in ch.corners.iter().enumerate() {
            uvs[t as usize] = [pl.offset[0] + pts[k][0], pl.offset[1] + pts[k][1]];
        }
    }
    FaceFirstLayout { quad_uvs: new_quad_uvs, uvs, atlas_uvs, face_quad, face_scale, rest_scale, charts: nc }
}

/// The unit direction in a chart's UVs along which the head's +Y grows fastest (a
/// least-squares fit `y ≈ a u + b v + c` over the chart's corners).
fn upright_direction(
    local: &[[f64; 2]],
    corners: impl Iterator<Item = usize>,
    quad_uvs: &[[u32; 4]],
    quads: &[[u32; 4]],
    positions: &[[f64; 3]],
) -> [f64; 2] {
    let corners: Vec<usize> = corners.collect();
    let pos_of: HashMap<usize, usize> = {
        let want: std::collections::HashSet<usize> = corners.iter().copied().collect();
        let mut m = HashMap::new();
        for (q, t) in quad_uvs.iter().enumerate() {
            for i in 0..4 {
                if want.contains(&(t[i] as usize)) {
                    m.insert(t[i] as usize, quads[q][i] as usize);
                }
            }
        }
        m
    };
    // Normal equations of [u v 1] · [a b c]ᵀ = y.
    let mut ata = [[0.0f64; 3]; 3];
    let mut aty = [0.0f64; 3];
    for (k, t) in corners.iter().enumerate() {
        let Some(&v) = pos_of.get(t) else { continue };
        let r = [local[k][0], local[k][1], 1.0];
        let y = positions[v][1];
        for i in 0..3 {
            aty[i] += r[i] * y;
            for j in 0..3 {
                ata[i][j] += r[i] * r[j];
            }
        }
    }
    let m = nalgebra::Matrix3::from_fn(|i, j| ata[i][j]);
    let sol = m.lu().solve(&nalgebra::Vector3::new(aty[0], aty[1], aty[2]));
    match sol {
        Some(s) if s[0].hypot(s[1]) > 0.0 => {
            let n = s[0].hypot(s[1]);
            [s[0] / n, s[1] / n]
        }
        _ => [0.0, 1.0],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A grid of `n × n` quads over [0,1]² in 3D (z = 0), as one atlas island.
    fn grid(n: usize) -> (Vec<[u32; 4]>, Vec<[f64; 2]>, Vec<[f64; 3]>) {
        let idx = |i: usize, j: usize| (j * (n + 1) + i) as u32;
        let mut quads = Vec::new();
        for j in 0..n {
            for i in 0..n {
                quads.push([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)]);
            }
        }
        let mut uv = Vec::new();
        let mut pos = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                // Atlas turned a quarter: +Y of the head runs along −u.
                uv.push([0.1 + 0.3 * u, 0.2 + 0.3 * v]);
                pos.push([v - 0.5, 1.0 - u, 0.0]);
            }
        }
        (quads, uv, pos)
    }

    #[test]
    fn the_face_gets_its_own_upright_chart_and_the_rest_packs_beside_it() {
        let n = 24;
        let (quads, uv, pos) = grid(n);
        // The face: a disc in the middle of the grid.
        let face: Vec<bool> = pos.iter().map(|p| (p[0]).hypot(p[1] - 0.5) < 0.3).collect();
        let l = face_first_layout(&quads, &quads, &uv, &pos, &face, &LayoutOptions::default());
        assert!(l.face_quad.iter().filter(|&&f| f).count() > 100);
        // Every UV in the square; no two charts overlap (corners of different charts
        // are never inside another chart's bounding box for this simple case).
        assert!(l.uvs.iter().all(|p| (0.0..=1.0).contains(&p[0]) && (0.0..=1.0).contains(&p[1])));
        // Corners on the new seam are split: more corners than atlas corners.
        assert!(l.uvs.len() > uv.len());
        assert_eq!(l.atlas_uvs.len(), l.uvs.len());
        // The face chart is bigger per atlas unit than the rest, and fills the height.
        assert!(l.face_scale > l.rest_scale && l.rest_scale > 0.0, "{} {}", l.face_scale, l.rest_scale);
        // It fills the square's height or the width it may take.
        let span = |a: usize| {
            let vals: Vec<f64> = (0..quads.len())
                .filter(|&q| l.face_quad[q])
                .flat_map(|q| l.quad_uvs[q].map(|t| l.uvs[t as usize][a]))
                .collect();
            vals.iter().fold(f64::NEG_INFINITY, |m, &v| m.max(v)) - vals.iter().fold(f64::INFINITY, |m, &v| m.min(v))
        };
        let (su, sv) = (span(0), span(1));
        assert!(sv > 0.95 || (su - LayoutOptions::default().face_width).abs() < 0.01, "face chart spans {su} × {sv}");
        // Upright: on the face chart, v grows with the head's +Y.
        let (mut sxy, mut n_) = (0.0, 0.0);
        for q in (0..quads.len()).filter(|&q| l.face_quad[q]) {
            for i in 0..4 {
                let y = pos[quads[q][i] as usize][1] - 0.5;
                let v = l.uvs[l.quad_uvs[q][i] as usize][1] - 0.5;
                sxy += y * v;
                n_ += 1.0;
            }
        }
        assert!(sxy / n_ > 0.0);
        // Winding kept: every face quad's UV area is positive, as in the atlas.
        for (q, t) in l.quad_uvs.iter().enumerate() {
            let [a, b, c] = [l.uvs[t[0] as usize], l.uvs[t[1] as usize], l.uvs[t[2] as usize]];
            let area = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]);
            assert!(area > 0.0, "quad {q} flipped");
        }
    }

    #[test]
    fn packed_charts_do_not_overlap() {
        let n = 24;
        let (quads, uv, pos) = grid(n);
        let face: Vec<bool> = pos.iter().map(|p| (p[0]).hypot(p[1] - 0.5) < 0.3).collect();
        let l = face_first_layout(&quads, &quads, &uv, &pos, &face, &LayoutOptions::default());
        // Rasterise every quad's UV centre and corners per chart: no cell of a 512 grid
        // holds two charts.
        let (comp, _) = components(&l.quad_uvs, l.uvs.len(), |_| true);
        let s = 512usize;
        let mut owner = vec![u32::MAX; s * s];
        for (q, t) in l.quad_uvs.iter().enumerate() {
            let c: [f64; 2] = t
                .iter()
                .fold([0.0, 0.0], |a, &i| [a[0] + l.uvs[i as usize][0] / 4.0, a[1] + l.uvs[i as usize][1] / 4.0]);
            let cell = ((c[1] * s as f64) as usize).min(s - 1) * s + ((c[0] * s as f64) as usize).min(s - 1);
            assert!(owner[cell] == u32::MAX || owner[cell] == comp[q], "charts overlap at quad {q}");
            owner[cell] = comp[q];
        }
    }
}
