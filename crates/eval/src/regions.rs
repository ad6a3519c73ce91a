//! Face regions on the ground-truth geometry.
//!
//! **Face crop of an external mesh** (NoW-like, DESIGN §8; [`external_face_region`]):
//! the face region of a ground truth whose `gt/` has no face mask. The vertices within
//! 95 mm ([`NOW_CROP_RADIUS_M`]) of the nose tip and in front of the ears. The nose tip
//! is the most +Z vertex (head frame: +Z out of the face) among those within ±4 cm of
//! the mesh's x-centre; the ear plane is the mean z of the 5 % of vertices within
//! ±4 cm of the tip's height with the largest |x − x_centre| (the widest part of a head
//! at that height is at the ears; a bust's shoulders are lower); "in front" means z
//! above it.
//!
//! **Only what a scanner sees** ([`scanner_visible`]): both kinds of face region keep
//! the vertices that a structured-light rig in front of the head could see, as a real
//! scan (NoW's ground truth) holds only those: a ray from the vertex towards the view
//! meets no surface, for one of the 15 views at yaw −60°,
//! −30°, 0°, 30°, 60° and pitch −30° (from below), 0°, 30°. A scan-derived mesh's
//! nostril tubes, mouth bag and the backs of its eyelids are surfaces no sensor
//! records; left in, a fit was charged for them (on an ICT head half of the mean
//! error came from 9 % of the points, nearly all inside the nostrils).
//!
//! **REALY-style regions** (nose, mouth, forehead, cheek), defined in a face frame
//! centred on the nose tip (L30 with landmarks, else [`nose_tip`]). With 68 iBUG landmarks (0-based, `L[i]`) the frame's x
//! axis runs from L36 to L45 (outer eye corners), y up from the mouth to the eyes,
//! and with `iod = |L45 − L36|`:
//! - nose: y from L33 − 0.04·iod up to L27; |x| ≤ half the nostril width (L31–L35)
//!   + 0.03·iod below L31, 0.6 × that above;
//! - mouth: the box of L48–L59 grown by 0.06·iod;
//! - forehead: y from the highest brow point (L17–L26) + 0.1·iod to + 0.6·iod, x
//!   within the brows' outer ends (L17, L26);
//! - cheek: y from the mouth corners (L48, L54) to the lower eyelids (L40, L41,
//!   L46, L47) − 0.1·iod; |x| from the nostril edge + 0.1·iod to the outer eye corner.
//!
//! Without landmarks, the same boxes in millimetres for an average adult
//! (iod = 90 mm), relative to the nose tip: nose |x| < 18, −15 < y < 45; mouth
//! |x| < 28, −55 < y < −18; forehead |x| < 45, 60 < y < 100; cheek 22 < |x| < 60,
//! −40 < y < 15. All regions are intersected with the face region.

/// Vertex indices of the four regions.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Regions {
    pub nose: Vec<u32>,
    pub mouth: Vec<u32>,
    pub forehead: Vec<u32>,
    pub cheek: Vec<u32>,
}

type V3 = [f64; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}
fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Radius of the NoW-like crop around the nose tip (DESIGN §8).
pub const NOW_CROP_RADIUS_M: f64 = 0.095;

/// The nose tip of a head mesh in the head frame (module doc).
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

/// The NoW-like face crop of an external mesh (module doc): indices within
/// `radius_m` ([`NOW_CROP_RADIUS_M`]) of the nose tip and in front of the ear plane.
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

/// The scanner's views of [`scanner_visible`] as unit directions from the head towards
/// them (head frame: +Z out of the face, +Y up).
pub fn scanner_directions() -> Vec<V3> {
    let mut out = Vec::with_capacity(15);
    for yaw in [-60.0f64, -30.0, 0.0, 30.0, 60.0] {
        for pitch in [-30.0f64, 0.0, 30.0] {
            let (y, p) = (yaw.to_radians(), pitch.to_radians());
            out.push([y.sin() * p.cos(), p.sin(), y.cos() * p.cos()]);
        }
    }
    out
}

/// The vertices of `candidates` that a scanner in front of the head sees (module doc):
/// nothing in the way along one of [`scanner_directions`] (the ray starts 0.2 mm off
/// the vertex). No normal test: a surface facing away has the head itself in the way,
/// and scan-derived meshes do not all wind their triangles the same way.
pub fn scanner_visible(mesh: &hifihead_core::TriMesh, candidates: &[u32]) -> Vec<u32> {
    use rayon::prelude::*;
    let bvh = hifihead_geometry::bvh::MeshBvh::new(&mesh.positions, &mesh.triangles);
    let dirs = scanner_directions();
    let keep: Vec<bool> = candidates
        .par_iter()
        .map(|&v| {
            let Some(p) = mesh.positions.get(v as usize) else { return false };
            let p = [p[0] as f64, p[1] as f64, p[2] as f64];
            dirs.iter().any(|d| !bvh.ray_hits([p[0] + 2e-4 * d[0], p[1] + 2e-4 * d[1], p[2] + 2e-4 * d[2]], *d, 10.0))
        })
        .collect();
    candidates.iter().zip(keep).filter(|(_, k)| *k).map(|(&v, _)| v).collect()
}

/// The four regions (module doc), restricted to `face` (vertex indices).
pub fn define_regions(positions: &[[f32; 3]], face: &[u32], landmarks: Option<&[V3]>) -> Regions {
    let lm = landmarks.filter(|l| l.len() >= 68);
    // Face frame.
    let (origin, ex, ey, ez, u) = match lm {
        Some(l) => {
            let mut ex = sub(l[45], l[36]);
            let iod = norm(ex).max(1e-6);
            ex = scale(ex, 1.0 / iod);
            let eye_c = scale([l[36][0] + l[45][0], l[36][1] + l[45][1], l[36][2] + l[45][2]], 0.5);
            let mouth_c = scale([l[48][0] + l[54][0], l[48][1] + l[54][1], l[48][2] + l[54][2]], 0.5);
            let mut ey = sub(eye_c, mouth_c);
            ey = sub(ey, scale(ex, dot(ey, ex)));
            let ny = norm(ey).max(1e-9);
            ey = scale(ey, 1.0 / ny);
            let ez = cross(ex, ey);
            (l[30], ex, ey, ez, iod)
        }
        None => {
            let tip = nose_tip(positions).unwrap_or([0.0; 3]);
            (tip, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], 0.090)
        }
    };
    let local = |p: V3| {
        let d = sub(p, origin);
        [dot(d, ex), dot(d, ey), dot(d, ez)]
    };
    let mut r = Regions::default();
    match lm {
        Some(l) => {
            let ll: Vec<V3> = l.iter().map(|&p| local(p)).collect();
            let nose_half = 0.5 * (ll[35][0] - ll[31][0]).abs() + 0.03 * u;
            let nose_x0 = 0.5 * (ll[31][0] + ll[35][0]);
            let nose_ylo = ll[33][1] - 0.04 * u;
            let nose_yhi = ll[27][1];
            let y31 = ll[31][1].max(ll[35][1]);
            let (mut mx0, mut mx1, mut my0, mut my1) =
                (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
            for p in &ll[48..60] {
                mx0 = mx0.min(p[0]);
                mx1 = mx1.max(p[0]);
                my0 = my0.min(p[1]);
                my1 = my1.max(p[1]);
            }
            let g = 0.06 * u;
            let brow_y = ll[17..27].iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
            let (bx0, bx1) = (ll[17][0].min(ll[26][0]), ll[17][0].max(ll[26][0]));
            let cheek_ylo = 0.5 * (ll[48][1] + ll[54][1]);
            let lid = [40, 41, 46, 47].iter().map(|&i| ll[i][1]).fold(f64::INFINITY, f64::min);
            let cheek_yhi = lid - 0.1 * u;
            let cheek_in = nose_half + 0.1 * u - 0.03 * u;
            let cheek_out = 0.5 * (ll[45][0] - ll[36][0]).abs();
            for &v in face {
                let Some(p) = positions.get(v as usize) else { continue };
                let q = local([p[0] as f64, p[1] as f64, p[2] as f64]);
                let (x, y) = (q[0], q[1]);
                let half = if y > y31 { 0.6 * nose_half } else { nose_half };
                if y >= nose_ylo && y <= nose_yhi && (x - nose_x0).abs() <= half {
                    r.nose.push(v);
                } else if x >= mx0 - g && x <= mx1 + g && y >= my0 - g && y <= my1 + g {
                    r.mouth.push(v);
                } else if y >= brow_y + 0.1 * u && y <= brow_y + 0.6 * u && x >= bx0 && x <= bx1 {
                    r.forehead.push(v);
                } else if y >= cheek_ylo && y <= cheek_yhi && x.abs() >= cheek_in && x.abs() <= cheek_out {
                    r.cheek.push(v);
                }
            }
        }
        None => {
            for &v in face {
                let Some(p) = positions.get(v as usize) else { continue };
                let q = local([p[0] as f64, p[1] as f64, p[2] as f64]);
                let (x, y) = (q[0] * 1000.0, q[1] * 1000.0);
                if x.abs() < 18.0 && y > -15.0 && y < 45.0 {
                    r.nose.push(v);
                } else if x.abs() < 28.0 && y > -55.0 && y < -18.0 {
                    r.mouth.push(v);
                } else if x.abs() < 45.0 && y > 60.0 && y < 100.0 {
                    r.forehead.push(v);
                } else if x.abs() > 22.0 && x.abs() < 60.0 && y > -40.0 && y < 15.0 {
                    r.cheek.push(v);
                }
            }
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An ellipsoidal "head" (half-axes 75 × 110 × 95 mm) with a nose bump at +Z.
    fn head() -> Vec<[f32; 3]> {
        let mut p = vec![];
        for j in 1..40 {
            let th = std::f32::consts::PI * j as f32 / 40.0;
            for i in 0..80 {
                let ph = std::f32::consts::TAU * i as f32 / 80.0;
                let (x, y, z) = (0.075 * th.sin() * ph.sin(), 0.11 * th.cos(), 0.095 * th.sin() * ph.cos());
                let bump = 0.02 * (-(x * x + y * y) / (2.0 * 0.012f32.powi(2))).exp();
                p.push([x, y, z + bump]);
            }
        }
        p
    }

    #[test]
    fn crop_keeps_the_front_near_the_nose() {
        let p = head();
        let tip = nose_tip(&p).unwrap();
        assert!(tip[2] > 0.11 && tip[0].abs() < 0.005 && tip[1].abs() < 0.01, "{tip:?}");
        let face = external_face_region(&p, NOW_CROP_RADIUS_M);
        assert!(!face.is_empty() && face.len() < p.len() / 2, "{} of {}", face.len(), p.len());
        for &v in &face {
            let q = p[v as usize];
            let d = norm(sub([q[0] as f64, q[1] as f64, q[2] as f64], tip));
            assert!(d <= NOW_CROP_RADIUS_M && q[2] > -0.01, "vertex {v} at {q:?}");
        }
        // The cheeks are in (the back of the head is out, checked above).
        assert!(face.iter().any(|&v| p[v as usize][0].abs() > 0.04));
        assert!(external_face_region(&[], NOW_CROP_RADIUS_M).is_empty());
    }

    #[test]
    fn regions_without_landmarks_are_disjoint_and_inside_the_face() {
        let p = head();
        let face = external_face_region(&p, NOW_CROP_RADIUS_M);
        let r = define_regions(&p, &face, None);
        let all: Vec<u32> = [&r.nose, &r.mouth, &r.forehead, &r.cheek].into_iter().flatten().copied().collect();
        assert!(!r.nose.is_empty() && !r.cheek.is_empty(), "{r:?}");
        let mut sorted = all.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), all.len(), "a vertex in two regions");
        assert!(all.iter().all(|v| face.contains(v)));
    }

    /// A closed lat-long sphere of radius `r` (24 rings, 48 segments, a vertex at each
    /// pole), vertices offset by `first`.
    fn sphere(r: f32, first: u32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let (rings, segs) = (24u32, 48u32);
        let mut p = vec![];
        for j in 1..rings {
            let th = std::f32::consts::PI * j as f32 / rings as f32;
            for i in 0..segs {
                let ph = std::f32::consts::TAU * i as f32 / segs as f32;
                p.push([r * th.sin() * ph.sin(), r * th.cos(), r * th.sin() * ph.cos()]);
            }
        }
        let mut t = vec![];
        for j in 0..rings - 2 {
            for i in 0..segs {
                let (a, b) = (first + j * segs + i, first + j * segs + (i + 1) % segs);
                let (c, d) = (a + segs, b + segs);
                t.push([a, c, b]);
                t.push([b, c, d]);
            }
        }
        let (top, bottom) = (first + p.len() as u32, first + p.len() as u32 + 1);
        let last = first + (rings - 2) * segs;
        for i in 0..segs {
            t.push([top, first + i, first + (i + 1) % segs]);
            t.push([bottom, last + (i + 1) % segs, last + i]);
        }
        p.push([0.0, r, 0.0]);
        p.push([0.0, -r, 0.0]);
        (p, t)
    }

    #[test]
    fn a_scanner_sees_the_front_of_the_outer_surface_only() {
        let (mut pos, mut tris) = sphere(0.1, 0);
        let n_outer = pos.len() as u32;
        let (inner, inner_t) = sphere(0.05, n_outer);
        pos.extend(inner);
        tris.extend(inner_t);
        let mesh = hifihead_core::TriMesh { positions: pos.clone(), triangles: tris, ..Default::default() };
        let all: Vec<u32> = (0..pos.len() as u32).collect();
        let vis = scanner_visible(&mesh, &all);
        assert!(vis.iter().all(|&v| v < n_outer), "nothing of the inner sphere is visible");
        for v in 0..n_outer {
            let p = pos[v as usize];
            let seen = vis.contains(&v);
            // On a sphere a vertex is seen from a direction when its normal (p / r)
            // faces it: seen when it faces one clearly, unseen when it faces none.
            let facing = scanner_directions()
                .iter()
                .map(|d| (p[0] as f64 * d[0] + p[1] as f64 * d[1] + p[2] as f64 * d[2]) / 0.1)
                .fold(f64::NEG_INFINITY, f64::max);
            if facing > 0.1 {
                assert!(seen, "front vertex {v} {p:?}");
            }
            if facing < -0.1 {
                assert!(!seen, "back vertex {v} {p:?}");
            }
        }
    }
}
