//! The NoW-like face crop of an external head mesh (DESIGN §8): the vertices within
//! 95 mm of the nose tip and in front of the ears. The nose tip is the most +Z vertex
//! (head frame: +Z out of the face) among those within ±4 cm of the mesh's x-centre;
//! the ear plane is the mean z of the 5 % of vertices within ±4 cm of the tip's height
//! with the largest |x − x_centre| (the widest part of a head at that height is at the
//! ears; a bust's shoulders are lower); "in front" means z above it.

type V3 = [f64; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn norm(a: V3) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// The nose tip of a head mesh in the head frame (see module doc).
pub fn nose_tip(positions: &[[f32; 3]]) -> Option<V3> {
    if positions.is_empty() {
        return None;
    }
    let (lo, hi) = positions.iter().fold(([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]), |(mut lo, mut hi), p| {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a] as f64);
            hi[a] = hi[a].max(p[a] as f64);
        }
        (lo, hi)
    });
    let xc = 0.5 * (lo[0] + hi[0]);
    positions
        .iter()
        .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
        .filter(|p| (p[0] - xc).abs() < 0.04)
        .max_by(|a, b| a[2].total_cmp(&b[2]))
}

/// The NoW-like face crop of an external mesh: indices within `radius_m` (0.095) of
/// the nose tip and in front of the ear plane.
pub fn external_face_region(positions: &[[f32; 3]], radius_m: f64) -> Vec<u32> {
    let Some(tip) = nose_tip(positions) else { return vec![] };
    let (lo, hi) = positions
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p[0] as f64), hi.max(p[0] as f64)));
    let xc = 0.5 * (lo + hi);
    // The ears: the widest vertices near the nose's height (a bust's shoulders are lower).
    let mut by_width: Vec<(f64, f64)> = positions
        .iter()
        .filter(|p| (p[1] as f64 - tip[1]).abs() < 0.04)
        .map(|p| ((p[0] as f64 - xc).abs(), p[2] as f64))
        .collect();
    if by_width.is_empty() {
        return vec![];
    }
    by_width.sort_by(|a, b| b.0.total_cmp(&a.0));
    let k = (by_width.len() / 20).max(1);
    let ear_z = by_width[..k].iter().map(|v| v.1).sum::<f64>() / k as f64;
    positions
        .iter()
        .enumerate()
        .filter(|(_, p)| {
            let q = [p[0] as f64, p[1] as f64, p[2] as f64];
            norm(sub(q, tip)) <= radius_m && q[2] > ear_z
        })
        .map(|(i, _)| i as u32)
        .collect()
}
