//! Re-packing the head's UV islands so that they fill the UV square.
//!
//! The hm08 atlas spreads the head's islands (face, ears, eye and mouth cavities)
//! over the whole body atlas; the head model wants them alone in [0,1]². Islands are
//! connected components of UV corners; each is translated (never rotated, one common
//! scale, so texel density stays uniform) by a shelf packer, then the layout is
//! scaled to fill the square with a margin.

/// An island placement: `new = (old - old_min) · scale + new_min` (OBJ-orientation UVs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IslandPlacement {
    pub old_min: [f64; 2],
    pub new_min: [f64; 2],
    pub scale: f64,
}

/// Result: island index per UV vertex, and the placements.
#[derive(Clone, Debug)]
pub struct UvPacking {
    pub island_of: Vec<u32>,
    pub islands: Vec<IslandPlacement>,
}

impl UvPacking {
    pub fn map(&self, uv_index: usize, uv: [f64; 2]) -> [f64; 2] {
        let p = self.islands[self.island_of[uv_index] as usize];
        [(uv[0] - p.old_min[0]) * p.scale + p.new_min[0], (uv[1] - p.old_min[1]) * p.scale + p.new_min[1]]
    }
}

fn find(p: &mut [u32], mut i: u32) -> u32 {
    while p[i as usize] != i {
        p[i as usize] = p[p[i as usize] as usize];
        i = p[i as usize];
    }
    i
}

/// Packs the islands formed by `polys` (UV index polygons) over `uvs`.
/// `margin` and `padding` are fractions of the square.
pub fn pack_islands(uvs: &[[f64; 2]], polys: &[Vec<u32>], margin: f64, padding: f64) -> UvPacking {
    let n = uvs.len();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    let mut used = vec![false; n];
    for f in polys {
        for &t in f {
            used[t as usize] = true;
        }
        for w in f.windows(2) {
            let (a, b) = (find(&mut parent, w[0]), find(&mut parent, w[1]));
            if a != b {
                parent[a as usize] = b;
            }
        }
    }
    let mut root_island: std::collections::HashMap<u32, u32> = Default::default();
    let mut island_of = vec![0u32; n];
    let mut bbox: Vec<[f64; 4]> = Vec::new();
    for i in 0..n {
        if !used[i] {
            continue;
        }
        let r = find(&mut parent, i as u32);
        let k = *root_island.entry(r).or_insert_with(|| {
            bbox.push([f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY]);
            (bbox.len() - 1) as u32
        });
        island_of[i] = k;
        let b = &mut bbox[k as usize];
        b[0] = b[0].min(uvs[i][0]);
        b[1] = b[1].min(uvs[i][1]);
        b[2] = b[2].max(uvs[i][0]);
        b[3] = b[3].max(uvs[i][1]);
    }
    // Shelf packing in old units, width chosen to make the layout roughly square.
    let total: f64 = bbox.iter().map(|b| (b[2] - b[0] + padding) * (b[3] - b[1] + padding)).sum();
    let widest = bbox.iter().map(|b| b[2] - b[0] + padding).fold(0.0, f64::max);
    let mut order: Vec<usize> = (0..bbox.len()).collect();
    order.sort_by(|&a, &b| {
        (bbox[b][3] - bbox[b][1]).partial_cmp(&(bbox[a][3] - bbox[a][1])).unwrap_or(std::cmp::Ordering::Equal)
    });
    let mut best: Option<(f64, Vec<[f64; 2]>, f64, f64)> = None;
    for step in 0..40 {
        let width = (widest).max(total.sqrt() * (0.8 + 0.025 * step as f64));
        let mut pos = vec![[0.0; 2]; bbox.len()];
        let (mut x, mut y, mut shelf_h, mut max_w) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for &i in &order {
            let w = bbox[i][2] - bbox[i][0] + padding;
            let h = bbox[i][3] - bbox[i][1] + padding;
            if x + w > width + 1e-12 && x > 0.0 {
                y += shelf_h;
                x = 0.0;
                shelf_h = 0.0;
            }
            pos[i] = [x, y];
            x += w;
            shelf_h = shelf_h.max(h);
            max_w = max_w.max(x);
        }
        let extent = max_w.max(y + shelf_h);
        if best.as_ref().is_none_or(|b| extent < b.0) {
            best = Some((extent, pos, max_w, y + shelf_h));
        }
    }
    let Some((extent, pos, w, h)) = best else {
        return UvPacking { island_of, islands: Vec::new() };
    };
    let scale = (1.0 - 2.0 * margin) / extent.max(1e-12);
    // Centre the layout in the square.
    let off = [(1.0 - w * scale) / 2.0, (1.0 - h * scale) / 2.0];
    let islands = bbox
        .iter()
        .zip(&pos)
        .map(|(b, p)| IslandPlacement {
            old_min: [b[0], b[1]],
            new_min: [off[0] + (p[0] + padding / 2.0) * scale, off[1] + (p[1] + padding / 2.0) * scale],
            scale,
        })
        .collect();
    UvPacking { island_of, islands }
}
