//! Eyes: procedural eyeballs placed in the fitted eye sockets.
//!
//! The model's eyeball anchors (centre and radius on the mean head) are moved by the
//! mean displacement of the socket (head vertices in front of the anchor's centre
//! within `radius + 6 mm` of it on the mean head) and scaled by the change of the
//! eye's width (corner landmarks; clamped to ±8 %). The lids are the socket vertices
//! that the template keeps within 3 mm of its own eyeball and within
//! [`EyeOptions::front_cone_deg`] of its gaze axis, in the neutral head or in any
//! blendshape that moves them. The centre is then fitted (Gauss–Newton, ≤ 3 mm) so that
//! the fitted neutral lids sit around the eyeball as the template's sit around its
//! own, and finally pushed back (≤ 2 mm) and, if need be, shrunk (≥ 85 %) until every
//! fitted lid, in every shape, clears it by as much as the template's lid clears the
//! template's eyeball, or by [`EyeOptions::clearance_m`] where the template has more
//! room — so `eyeBlink*` closes the lids over the eye without cutting into it.
//!
//! Each eye is two meshes: the eyeball (sclera and iris in one 512² texture,
//! planar-mapped from the front) and the cornea (a transparent cap, its own material).
//! The iris colour is estimated from the front photo when one is given.

use hifihead_core::{Camera, Image, Pose, TriMesh};
use hifihead_morph::{Expression, Eyeball, MorphableModel};

use crate::{add3, norm3, sub3, Result, RigError};

/// Options of [`place_eyes`].
#[derive(Clone, Copy, Debug)]
pub struct EyeOptions {
    /// The lids clear the eyeball by this much (metres).
    pub clearance_m: f32,
    /// Lid vertices: head vertices within `radius + socket_m` of the anchor.
    pub socket_m: f32,
    /// Angular radius of the iris on the eyeball (degrees; ≈ 30° for a 12 mm eye).
    pub iris_deg: f32,
    /// Side of the eye texture.
    pub texture_size: usize,
    /// Lid vertices count where they lie within this angle of the gaze axis, seen from
    /// the eyeball's centre (where a closing lid passes over the cornea; the socket's
    /// rim further out may dip into the sphere, as the template's does).
    pub front_cone_deg: f32,
}

impl Default for EyeOptions {
    fn default() -> Self {
        EyeOptions { clearance_m: 0.0003, socket_m: 0.006, iris_deg: 30.0, texture_size: 512, front_cone_deg: 50.0 }
    }
}

/// One placed eye.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PlacedEye {
    /// `left` (subject's left, +X) or `right`.
    pub side: &'static str,
    pub centre: [f32; 3],
    pub radius: f32,
    /// How far (mm) the eyeball was pushed back so the lids clear it.
    pub pushed_back_mm: f32,
    /// The smallest lid clearance (mm) over the neutral head and the lid blendshapes
    /// (negative where the template's own lids already dip into its eyeball).
    pub min_clearance_mm: f32,
    /// How far (mm) the lids still cut into the eyeball beyond the template's own
    /// contact after pushing back and shrinking (0 when they clear it).
    pub intersection_mm: f32,
    /// (Vertex, shape) pairs checked: socket vertices the template keeps within 3 mm of
    /// its eyeball, in the neutral head and each blendshape that moves them.
    pub lid_vertices: usize,
}

/// Places both eyes for `head` (model topology) with its blendshapes `expressions`.
pub fn place_eyes(
    model: &MorphableModel,
    head: &[[f32; 3]],
    expressions: &[Expression],
    opts: &EyeOptions,
) -> Result<Vec<PlacedEye>> {
    let mut out = Vec::new();
    for (side, anchor) in [("left", model.accessories.left_eye), ("right", model.accessories.right_eye)] {
        let anchor = anchor.ok_or_else(|| RigError::Model {
            model: model.name.clone(),
            detail: format!("no {side} eyeball anchor"),
        })?;
        out.push(place_one(model, head, expressions, side, &anchor, opts));
    }
    Ok(out)
}

fn place_one(
    model: &MorphableModel,
    head: &[[f32; 3]],
    expressions: &[Expression],
    side: &'static str,
    anchor: &Eyeball,
    opts: &EyeOptions,
) -> PlacedEye {
    let reach = anchor.radius + opts.socket_m;
    let socket: Vec<usize> = (0..model.vertex_count())
        .filter(|&v| model.mean[v][2] > anchor.centre[2] && norm3(sub3(model.mean[v], anchor.centre)) < reach)
        .collect();
    // The socket's shift: the mean displacement of its vertices.
    let nl = socket.len().max(1) as f32;
    let mut shift = [0.0f32; 3];
    for &v in &socket {
        let d = sub3(head[v], model.mean[v]);
        for a in 0..3 {
            shift[a] += d[a] / nl;
        }
    }
    // The eye's size follows the eye's width (corner landmarks), a little.
    let (lm_mean, lm_head) = (model.landmarks_3d(&model.mean, None), model.landmarks_3d(head, None));
    let corners = if side == "left" { (42, 45) } else { (36, 39) };
    let scale = if lm_mean.len() > 45 && lm_head.len() > 45 {
        let wm = norm3(sub3(lm_mean[corners.1], lm_mean[corners.0]));
        let wh = norm3(sub3(lm_head[corners.1], lm_head[corners.0]));
        if wm > 1e-4 && wh.is_finite() {
            (wh / wm).clamp(0.92, 1.08)
        } else {
            1.0
        }
    } else {
        1.0
    };
    let mut centre = add3(anchor.centre, shift);

    // Each socket vertex in the neutral head and in every blendshape that moves it,
    // on the template (mean head, its own eyeball) and on the fitted head.
    let in_socket: std::collections::HashSet<usize> = socket.iter().copied().collect();
    let socket_deltas = |e: &Expression| -> std::collections::HashMap<usize, [f32; 3]> {
        e.indices
            .iter()
            .zip(&e.deltas)
            .filter(|(i, _)| in_socket.contains(&(**i as usize)))
            .map(|(i, d)| (*i as usize, *d))
            .collect()
    };
    // (template offsets, fitted offsets) of every blendshape that moves the socket.
    let mut shapes: Vec<(std::collections::HashMap<usize, [f32; 3]>, std::collections::HashMap<usize, [f32; 3]>)> =
        vec![(Default::default(), Default::default())];
    for e in &model.expressions {
        let t = socket_deltas(e);
        if t.is_empty() {
            continue;
        }
        if let Some(f) = expressions.iter().find(|x| x.name == e.name) {
            shapes.push((t, socket_deltas(f)));
        }
    }
    let at = |base: &[[f32; 3]], d: &std::collections::HashMap<usize, [f32; 3]>, v: usize| match d.get(&v) {
        Some(o) => add3(base[v], *o),
        None => base[v],
    };
    // Pairs (template clearance, fitted position) over the shapes; only vertices the
    // template keeps within 3 mm of its eyeball are the lids that matter.
    // (template distance to the anchor centre, fitted position) per lid vertex and shape.
    let mut pairs: Vec<(f32, [f32; 3])> = Vec::new();
    let mut neutral: Vec<(f32, [f32; 3])> = Vec::new();
    for &v in &socket {
        for (k, (td, fd)) in shapes.iter().enumerate() {
            let tp = sub3(at(&model.mean, td, v), anchor.centre);
            let dist = norm3(tp);
            // In front of the eye: within the cone where the lids pass over the cornea.
            let front = tp[2] > dist * opts.front_cone_deg.to_radians().cos();
            if dist < anchor.radius + 0.003 && front {
                pairs.push((dist, at(head, fd, v)));
                if k == 0 {
                    neutral.push((dist, head[v]));
                }
            }
        }
    }
    // The template's eyeball: the anchor's, made small enough that the template's own
    // lids clear it in every shape (the helper mesh behind the anchor is not a sphere,
    // and its lids cut its mean-radius sphere), at least 70 % of the anchor.
    let closest = pairs.iter().map(|(d, _)| *d).fold(f32::INFINITY, f32::min);
    let template_radius = if closest.is_finite() {
        (closest - opts.clearance_m).clamp(0.7 * anchor.radius, anchor.radius)
    } else {
        anchor.radius
    };
    let radius = template_radius * scale;
    // Template clearances.
    for p in pairs.iter_mut().chain(neutral.iter_mut()) {
        p.0 -= template_radius;
    }
    // The centre where the fitted neutral lids sit around the eyeball as the template's
    // sit around its own: min Σ (‖p − c‖ − (r + tc))² over the neutral pairs, by
    // Gauss–Newton from the shifted anchor.
    for _ in 0..10 {
        let (mut jtj, mut jtr) = ([[0.0f64; 3]; 3], [0.0f64; 3]);
        for (tc, p) in &neutral {
            let d = sub3(*p, centre);
            let l = norm3(d).max(1e-6);
            let r = (l - (radius + tc)) as f64;
            let j = [-(d[0] / l) as f64, -(d[1] / l) as f64, -(d[2] / l) as f64];
            for a in 0..3 {
                jtr[a] += j[a] * r;
                for b in 0..3 {
                    jtj[a][b] += j[a] * j[b];
                }
            }
        }
        let m = nalgebra::Matrix3::from_fn(|a, b| jtj[a][b] + 1e-9);
        let Some(step) = m.try_inverse().map(|inv| inv * nalgebra::Vector3::new(-jtr[0], -jtr[1], -jtr[2])) else {
            break;
        };
        let step = [step[0] as f32, step[1] as f32, step[2] as f32];
        // Stay within 3 mm of the shifted anchor.
        let cand = add3(centre, step);
        let anchor_shifted = add3(anchor.centre, shift);
        if norm3(sub3(cand, anchor_shifted)) > 0.003 {
            break;
        }
        centre = cand;
        if norm3(step) < 1e-6 {
            break;
        }
    }
    // The fitted lids must clear the eyeball, in every shape, as well as the template's
    // clear its own (or by `clearance_m` where the template has more room): push the
    // eye back (≤ 2 mm), then shrink it (≥ 85 %).
    let worst = |c: [f32; 3], r: f32| {
        pairs.iter().map(|(tc, p)| (norm3(sub3(*p, c)) - r) - tc.min(opts.clearance_m)).fold(f32::INFINITY, f32::min)
    };
    let start_z = centre[2];
    let mut radius = radius;
    for _ in 0..80 {
        let w = worst(centre, radius);
        if !w.is_finite() || w >= -1e-5 {
            break;
        }
        if start_z - centre[2] < 0.002 {
            centre[2] -= (-w).clamp(0.00005, 0.002 - (start_z - centre[2]) + 1e-6);
        } else if radius > 0.85 * template_radius {
            radius = (radius + w).max(0.85 * template_radius);
        } else {
            break;
        }
    }
    let min_c = pairs.iter().map(|(_, p)| norm3(sub3(*p, centre)) - radius).fold(f32::INFINITY, f32::min);
    let worst_excess = worst(centre, radius);
    PlacedEye {
        side,
        centre,
        radius,
        pushed_back_mm: 1000.0 * (start_z - centre[2]),
        min_clearance_mm: if min_c.is_finite() { 1000.0 * min_c } else { f32::NAN },
        intersection_mm: if worst_excess.is_finite() { 1000.0 * (-worst_excess).max(0.0) } else { 0.0 },
        lid_vertices: pairs.len(),
    }
}

/// A UV sphere of `radius` about `centre` with its pole at +Z (the gaze), planar UVs
/// from the front (`u = ½ + x/2r`, `v = ½ − y/2r`), covering polar angles up to
/// `max_polar_deg`, scaled by `bulge(θ)` radially.
fn sphere(centre: [f32; 3], radius: f32, max_polar_deg: f32, bulge: impl Fn(f32) -> f32) -> TriMesh {
    let (rings, segs) = (24usize, 32usize);
    let closed = max_polar_deg >= 179.9;
    let max_t = max_polar_deg.min(180.0).to_radians();
    let point = |th: f32, ph: f32| {
        let r = radius * bulge(th);
        let d = [th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()];
        ([centre[0] + r * d[0], centre[1] + r * d[1], centre[2] + r * d[2]], [0.5 + 0.5 * d[0], 0.5 - 0.5 * d[1]])
    };
    let mut pos = vec![];
    let mut uvs = vec![];
    let (p, uv) = point(0.0, 0.0);
    pos.push(p);
    uvs.push(uv);
    // Rings 1..=last; a closed sphere ends in a single back pole instead of a ring.
    let last = if closed { rings - 1 } else { rings };
    for i in 1..=last {
        let th = max_t * i as f32 / rings as f32;
        for j in 0..segs {
            let (p, uv) = point(th, std::f32::consts::TAU * j as f32 / segs as f32);
            pos.push(p);
            uvs.push(uv);
        }
    }
    let idx = |i: usize, j: usize| (1 + (i - 1) * segs + j % segs) as u32;
    let mut tris = vec![];
    for j in 0..segs {
        tris.push([0, idx(1, j), idx(1, j + 1)]);
    }
    for i in 1..last {
        for j in 0..segs {
            let (a, b, c, d) = (idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1));
            tris.push([a, b, c]);
            tris.push([a, c, d]);
        }
    }
    if closed {
        let (p, uv) = point(std::f32::consts::PI, 0.0);
        let back = pos.len() as u32;
        pos.push(p);
        uvs.push(uv);
        for j in 0..segs {
            tris.push([idx(last, j), back, idx(last, j + 1)]);
        }
    }
    // Make the winding counter-clockwise seen from outside (glTF front faces).
    let mut m = TriMesh::new(pos, tris);
    let t = m.triangles[0];
    let (a, b, c) = (m.positions[t[0] as usize], m.positions[t[1] as usize], m.positions[t[2] as usize]);
    let e1 = sub3(b, a);
    let e2 = sub3(c, a);
    if e1[0] * e2[1] - e1[1] * e2[0] < 0.0 {
        for t in &mut m.triangles {
            t.swap(1, 2);
        }
    }
    m.uv_triangles = m.triangles.clone();
    m.uvs = uvs;
    m.compute_normals();
    m
}

/// The eyeball mesh (whole sphere) of a placed eye.
pub fn eyeball_mesh(eye: &PlacedEye) -> TriMesh {
    sphere(eye.centre, eye.radius, 180.0, |_| 1.0)
}

/// The cornea: a cap over the iris, bulging ≈ 0.6 mm in front of the eyeball.
pub fn cornea_mesh(eye: &PlacedEye, opts: &EyeOptions) -> TriMesh {
    let cap = opts.iris_deg + 6.0;
    let cap_r = cap.to_radians();
    sphere(eye.centre, eye.radius, cap, move |th| {
        let t = (th / cap_r).clamp(0.0, 1.0);
        1.005 + 0.05 * (1.0 - t * t)
    })
}

/// The sclera-and-iris texture (linear RGB, `size`²) for an iris colour.
pub fn eye_texture(iris: [f32; 3], opts: &EyeOptions) -> Image<f32> {
    let size = opts.texture_size.max(16);
    let mut img = Image::new(size, size, 3, 0.0f32);
    let r_iris = 0.5 * opts.iris_deg.to_radians().sin();
    let r_pupil = 0.38 * r_iris;
    let sclera = [0.80f32, 0.76, 0.70];
    let vein = [0.62f32, 0.30, 0.26];
    for y in 0..size {
        for x in 0..size {
            let (u, v) = ((x as f32 + 0.5) / size as f32 - 0.5, (y as f32 + 0.5) / size as f32 - 0.5);
            let r = (u * u + v * v).sqrt();
            let ang = v.atan2(u);
            let c = if r < r_pupil {
                [0.01, 0.01, 0.012]
            } else if r < r_iris {
                // Radial fibres, a darker collarette and a limbal ring.
                let t = (r - r_pupil) / (r_iris - r_pupil);
                let fibres = 0.85 + 0.15 * ((ang * 37.0).sin() * (ang * 11.0 + 3.0 * t).cos());
                let collar = 1.0 - 0.25 * (-((t - 0.25) / 0.08).powi(2)).exp();
                let limbus = 1.0 - 0.6 * ((t - 0.8) / 0.2).clamp(0.0, 1.0);
                let k = fibres * collar * limbus;
                [iris[0] * k, iris[1] * k, iris[2] * k]
            } else {
                // Sclera reddening towards the corners of the eye (left/right).
                let t = ((r - r_iris) / (0.5 - r_iris)).clamp(0.0, 1.0);
                let side = (u.abs() / (r + 1e-6)).powi(2);
                let w = 0.25 * t * side * (0.7 + 0.3 * (ang * 23.0).sin());
                [
                    sclera[0] * (1.0 - w) + vein[0] * w,
                    sclera[1] * (1.0 - w) + vein[1] * w,
                    sclera[2] * (1.0 - w) + vein[2] * w,
                ]
            };
            for (k, &val) in c.iter().enumerate() {
                img.set(x, y, k, val);
            }
        }
    }
    img
}

/// A brown iris, used when no photo tells the colour.
pub const DEFAULT_IRIS: [f32; 3] = [0.12, 0.055, 0.025];

/// The iris colour (linear RGB) of `eye` in a photo: the median of the pixels on the
/// iris annulus (pupil and highlights left out). `None` when the eye is off the
/// image, too small (< 3 px iris radius), or when the annulus is not clearly darker
/// than the ring around it (no visible iris).
pub fn iris_colour(
    eye: &PlacedEye,
    opts: &EyeOptions,
    photo: &Image<f32>,
    camera: &Camera,
    camera_from_head: &Pose,
) -> Option<[f32; 3]> {
    let c = eye.centre;
    let front = [c[0] as f64, c[1] as f64, (c[2] + eye.radius) as f64];
    let r_iris = (eye.radius * opts.iris_deg.to_radians().sin()) as f64;
    let p0 = camera.project(camera_from_head.transform_point(front))?;
    let p1 = camera.project(camera_from_head.transform_point([front[0] + r_iris, front[1], front[2]]))?;
    let rad = ((p1[0] - p0[0]).powi(2) + (p1[1] - p0[1]).powi(2)).sqrt();
    if rad < 3.0 || !camera.contains(p0) || photo.channels() < 3 {
        return None;
    }
    let (w, h) = photo.dims();
    let ring = |lo: f64, hi: f64| {
        let mut out: Vec<[f32; 3]> = Vec::new();
        let ri = (hi * rad).ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                let d = ((dx * dx + dy * dy) as f64).sqrt() / rad;
                if !(lo..hi).contains(&d) {
                    continue;
                }
                let (x, y) = (p0[0].round() as i64 + dx, p0[1].round() as i64 + dy);
                if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                    continue;
                }
                let px = photo.pixel(x as usize, y as usize);
                out.push([px[0], px[1], px[2]]);
            }
        }
        out
    };
    let luma = |c: &[f32; 3]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
    let median_luma = |v: &[[f32; 3]]| {
        let mut l: Vec<f32> = v.iter().map(luma).collect();
        l.sort_by(f32::total_cmp);
        l.get(l.len() / 2).copied().unwrap_or(f32::NAN)
    };
    let mut samples = ring(0.45, 0.85);
    let around = ring(1.4, 1.9);
    if samples.len() < 8 || around.len() < 8 {
        return None;
    }
    // An iris is darker than the sclera and skin around it; where the annulus is not
    // (closed or half-closed lids, a photo without a visible iris) there is no estimate.
    if median_luma(&samples) >= 0.8 * median_luma(&around) {
        return None;
    }
    // Drop the brightest third (sclera at the lid line, highlights).
    samples.sort_by(|a, b| (a[0] + a[1] + a[2]).total_cmp(&(b[0] + b[1] + b[2])));
    samples.truncate(samples.len() * 2 / 3);
    let mut out = [0.0f32; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut ch: Vec<f32> = samples.iter().map(|s| s[k]).collect();
        ch.sort_by(f32::total_cmp);
        *o = ch[ch.len() / 2];
    }
    out.iter().all(|v| v.is_finite()).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eye_at(centre: [f32; 3]) -> PlacedEye {
        PlacedEye {
            side: "left",
            centre,
            radius: 0.012,
            pushed_back_mm: 0.0,
            min_clearance_mm: 0.0,
            intersection_mm: 0.0,
            lid_vertices: 0,
        }
    }

    #[test]
    fn eyeball_is_a_closed_outward_sphere() {
        let eye = eye_at([0.03, 0.02, 0.05]);
        let m = eyeball_mesh(&eye);
        m.validate().unwrap();
        // Every vertex on the sphere, every normal outward.
        for (p, n) in m.positions.iter().zip(&m.normals) {
            let d = sub3(*p, eye.centre);
            assert!((norm3(d) - eye.radius).abs() < 1e-6);
            assert!(d[0] * n[0] + d[1] * n[1] + d[2] * n[2] > 0.0);
        }
        // The front (gaze) point maps to the texture centre, where the pupil is black.
        let front = m.positions.iter().position(|p| (p[2] - (eye.centre[2] + eye.radius)).abs() < 1e-7).unwrap();
        assert!((m.uvs[front][0] - 0.5).abs() < 1e-6 && (m.uvs[front][1] - 0.5).abs() < 1e-6);
        let tex = eye_texture([0.1, 0.3, 0.5], &EyeOptions::default());
        assert!(tex.get(256, 256, 0) < 0.05);
        assert!(tex.get(10, 256, 0) > 0.5, "sclera should be light");
        let c = cornea_mesh(&eye, &EyeOptions::default());
        assert!(c.positions.iter().all(|p| norm3(sub3(*p, eye.centre)) >= eye.radius));
    }

    #[test]
    fn eyes_clear_the_lids_of_the_toy_head() {
        let mut model = MorphableModel::toy();
        // Each eye just behind the nearest front vertex (1 mm of room), which the
        // fitted head pushes 1.5 mm into the eyeball.
        let mut head = model.mean.to_vec();
        let mut lids = Vec::new();
        for (side, x) in [(0usize, 0.03f32), (1, -0.03)] {
            let v = (0..model.vertex_count())
                .filter(|&v| model.mean[v][2] > 0.0)
                .min_by(|&a, &b| (model.mean[a][0] - x).abs().total_cmp(&(model.mean[b][0] - x).abs()))
                .unwrap();
            let p = model.mean[v];
            let eb = Some(Eyeball { centre: [p[0], p[1], p[2] - 0.013], radius: 0.012 });
            if side == 0 {
                model.accessories.left_eye = eb;
            } else {
                model.accessories.right_eye = eb;
            }
            head[v][2] -= 0.0015;
            lids.push(v);
        }
        // A wide socket, so that the one moved vertex hardly shifts the socket itself.
        let opts = EyeOptions { socket_m: 0.03, ..Default::default() };
        let eyes = place_eyes(&model, &head, &model.expressions, &opts).unwrap();
        assert_eq!(eyes.len(), 2);
        for (e, &v) in eyes.iter().zip(&lids) {
            assert!(e.lid_vertices > 0, "{e:?}");
            assert!(e.pushed_back_mm > 0.5, "{e:?}");
            let clear = norm3(sub3(head[v], e.centre)) - e.radius;
            assert!(clear >= 0.0003 - 1e-5, "lid clearance {clear} m: {e:?}");
        }
    }

    #[test]
    fn iris_colour_is_read_from_a_photo() {
        let eye = eye_at([0.0, 0.0, 0.5]);
        let cam = Camera::new(2000.0, 2000.0, 100.0, 100.0, 200, 200);
        // The head frame looks along +Z, the camera too: a camera at the origin seeing
        // +Z would see the back of the eye; put the eye in front of it, facing it.
        let pose = Pose::new([0.0, std::f64::consts::PI, 0.0], [0.0, 0.0, 1.0]);
        let mut photo = Image::new(200, 200, 3, 0.9f32);
        let iris = [0.05f32, 0.2, 0.35];
        let p0 = cam.project(pose.transform_point([0.0, 0.0, 0.512])).unwrap();
        for y in 0..200 {
            for x in 0..200 {
                let r = ((x as f64 - p0[0]).powi(2) + (y as f64 - p0[1]).powi(2)).sqrt();
                if r < 30.0 {
                    for (k, &v) in iris.iter().enumerate() {
                        photo.set(x, y, k, v);
                    }
                }
            }
        }
        let got = iris_colour(&eye, &EyeOptions::default(), &photo, &cam, &pose).unwrap();
        for k in 0..3 {
            assert!((got[k] - iris[k]).abs() < 1e-6, "{got:?}");
        }
        // No darker iris in the picture: no estimate.
        let blank = Image::new(200, 200, 3, 0.9f32);
        assert!(iris_colour(&eye, &EyeOptions::default(), &blank, &cam, &pose).is_none());
    }
}
