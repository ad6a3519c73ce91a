//! The 68-point iBUG landmark embedding of the default model.
//!
//! HAND-PICKED (rule-based) stand-in, marked [`LandmarkProvenance::HandPicked`]:
//! the points are chosen by geometric rules on the mean head — eye contours from
//! the rim where the `eye_cavity` faces meet the skin, the inner lip contour from
//! the `mouth_cavity` rim, the outer lip contour from the `mpfb_lips.jpg` border,
//! the nose from the mid-sagittal profile and the nose mask, the brows from the
//! support of the `eyebrows` targets, the jaw contour from the frontal silhouette
//! of the front-facing skin. The jaw points 0–16 (except the chin, 8) also get a
//! line of candidate vertices at the same height, from the frontal point back
//! towards the ear, among which a fitter picks the silhouette for a pose.

use hifihead_morph::model::region;
use hifihead_morph::{LandmarkEmbedding, LandmarkProvenance, RegionMasks, SurfacePoint, LANDMARK_COUNT};

use crate::template::HeadTemplate;
use crate::{BuildError, Result};

fn rim(tpl: &HeadTemplate, label: &str, side: f32, mean: &[[f32; 3]]) -> Vec<u32> {
    // Fine quads come 4 per coarse quad, in order.
    let n = mean.len();
    let mut in_cav = vec![false; n];
    let mut in_skin = vec![false; n];
    for (fq, q) in tpl.subdivision.quads.iter().enumerate() {
        let l = &tpl.head.quad_label[fq / 4];
        for &v in q {
            if l == label {
                in_cav[v as usize] = true;
            } else if l == "head" {
                in_skin[v as usize] = true;
            }
        }
    }
    (0..n).filter(|&i| in_cav[i] && in_skin[i] && mean[i][0] * side >= 0.0).map(|i| i as u32).collect()
}

/// Picks from `cands` the vertex whose direction from `c` (in x·side, y) is closest
/// to `angle_deg`, preferring the larger radius among near ties.
fn by_angle(cands: &[u32], mean: &[[f32; 3]], c: [f32; 2], side: f32, angle_deg: f32) -> Option<u32> {
    let a = angle_deg.to_radians();
    cands.iter().copied().max_by(|&p, &q| {
        let score = |v: u32| {
            let d = [(mean[v as usize][0] - c[0]) * side, mean[v as usize][1] - c[1]];
            let r = (d[0] * d[0] + d[1] * d[1]).sqrt().max(1e-9);
            (d[0] * a.cos() + d[1] * a.sin()) / r
        };
        score(p).partial_cmp(&score(q)).unwrap_or(std::cmp::Ordering::Equal)
    })
}

fn centre(v: &[u32], mean: &[[f32; 3]]) -> [f32; 3] {
    let mut c = [0.0f32; 3];
    for &i in v {
        for a in 0..3 {
            c[a] += mean[i as usize][a] / v.len().max(1) as f32;
        }
    }
    c
}

/// The hand-picked embedding (see the module doc).
pub fn hand_picked(tpl: &HeadTemplate, mean: &[[f32; 3]], regions: &RegionMasks) -> Result<LandmarkEmbedding> {
    let n = mean.len();
    let err = |what: &str| BuildError::Invalid(format!("hand-picked landmark embedding: {what}"));
    let normals = hifihead_core::mesh::vertex_normals(mean, &tpl.subdivision.triangles());
    let get = |name: &str| regions.get(name).map(|m| m.weights.clone()).unwrap_or_else(|| vec![0.0; n]);
    let (face, nose) = (get(region::FACE), get(region::NOSE));
    let mut skin = vec![false; n];
    for (fq, q) in tpl.subdivision.quads.iter().enumerate() {
        if tpl.head.quad_label[fq / 4] != "mouth_cavity" && !tpl.head.quad_label[fq / 4].starts_with("eye_cavity") {
            for &v in q {
                skin[v as usize] = true;
            }
        }
    }
    let mut pts = vec![SurfacePoint::vertex(0); LANDMARK_COUNT];
    let angles6 = [180.0, 120.0, 60.0, 0.0, -60.0, -120.0];
    // Eyes: 36–41 right (−X), 42–47 left (+X). For the left eye, mirrored angles.
    for (first, label, side) in [(36usize, "eye_cavity.R", -1.0f32), (42, "eye_cavity.L", 1.0)] {
        let r = rim(tpl, label, side, mean);
        if r.is_empty() {
            return Err(err(&format!("no rim for {label}")));
        }
        let c = centre(&r, mean);
        for (k, &a) in angles6.iter().enumerate() {
            // In (x·side, y), +x points outwards for both eyes: the left eye lists
            // inner (180°) → upper → outer (0°) → lower; the right eye starts outer.
            let ang = if side < 0.0 { 180.0 - a } else { a };
            let v = by_angle(&r, mean, [c[0], c[1]], side, ang).ok_or_else(|| err("eye"))?;
            pts[first + k] = SurfacePoint::vertex(v);
        }
    }
    // Inner lips 60–67.
    let mrim = rim(tpl, "mouth_cavity", 0.0, mean);
    if mrim.is_empty() {
        return Err(err("no mouth rim"));
    }
    let mc = centre(&mrim, mean);
    let inner = [180.0, 135.0, 90.0, 45.0, 0.0, -45.0, -90.0, -135.0];
    for (k, &a) in inner.iter().enumerate() {
        // x to the subject's right first: use side −1 so angle 0 = −X.
        pts[60 + k] =
            SurfacePoint::vertex(by_angle(&mrim, mean, [mc[0], mc[1]], -1.0, 180.0 - a).ok_or_else(|| err("lips"))?);
    }
    // Outer lips 48–59 from the lips mask border (fall back to an offset ring).
    let lips_path = tpl.paths.texture_mask("lips");
    let lips_img =
        hifihead_core::io::read_gray8(&lips_path).map_err(|source| BuildError::Image { path: lips_path, source })?;
    let mut vuv = vec![[0.0f64; 2]; n];
    for (q, t) in tpl.subdivision.quads.iter().zip(&tpl.subdivision.quad_uvs) {
        for i in 0..4 {
            vuv[q[i] as usize] = tpl.atlas_uvs[t[i] as usize];
        }
    }
    let (lw, lh) = lips_img.dims();
    let lips: Vec<f32> = vuv
        .iter()
        .map(|p| {
            let x = ((p[0] * lw as f64) as usize).min(lw - 1);
            let y = (((1.0 - p[1]) * lh as f64) as usize).min(lh - 1);
            lips_img.get(x, y, 0) as f32 / 255.0
        })
        .collect();
    let outer_c: Vec<u32> = (0..n as u32)
        .filter(|&i| {
            let p = mean[i as usize];
            let l = lips[i as usize];
            skin[i as usize] && l > 0.25 && l < 0.75 && (p[0] - mc[0]).hypot(p[1] - mc[1]) < 0.04 && p[2] > mc[2] - 0.01
        })
        .collect();
    let outer_c = if outer_c.len() >= 12 { outer_c } else { mrim.clone() };
    let outer = [180.0, 150.0, 120.0, 90.0, 60.0, 30.0, 0.0, -30.0, -60.0, -90.0, -120.0, -150.0];
    for (k, &a) in outer.iter().enumerate() {
        pts[48 + k] = SurfacePoint::vertex(
            by_angle(&outer_c, mean, [mc[0], mc[1]], -1.0, 180.0 - a).ok_or_else(|| err("outer lips"))?,
        );
    }
    // Nose: midline profile.
    let mid: Vec<u32> = (0..n as u32).filter(|&i| mean[i as usize][0].abs() < 1e-4 && skin[i as usize]).collect();
    let tip = *mid
        .iter()
        .filter(|&&i| nose[i as usize] > 0.5)
        .max_by(|&&a, &&b| mean[a as usize][2].partial_cmp(&mean[b as usize][2]).unwrap_or(std::cmp::Ordering::Equal))
        .ok_or_else(|| err("no nose tip"))?;
    let y_eye = (mean[pts[39].vertices[0] as usize][1] + mean[pts[42].vertices[0] as usize][1]) / 2.0;
    let front_mid_at = |y: f32| -> Option<u32> {
        mid.iter()
            .copied()
            .filter(|&i| (mean[i as usize][1] - y).abs() < 0.004 && normals[i as usize][2] > 0.0)
            .max_by(|&a, &b| mean[a as usize][2].partial_cmp(&mean[b as usize][2]).unwrap_or(std::cmp::Ordering::Equal))
    };
    let y_tip = mean[tip as usize][1];
    pts[27] = SurfacePoint::vertex(front_mid_at(y_eye).ok_or_else(|| err("nose bridge"))?);
    pts[28] = SurfacePoint::vertex(front_mid_at(y_eye + (y_tip - y_eye) / 3.0).ok_or_else(|| err("nose 28"))?);
    pts[29] = SurfacePoint::vertex(front_mid_at(y_eye + 2.0 * (y_tip - y_eye) / 3.0).ok_or_else(|| err("nose 29"))?);
    pts[30] = SurfacePoint::vertex(tip);
    let y51 = mean[pts[51].vertices[0] as usize][1];
    let sub = mid
        .iter()
        .copied()
        .filter(|&i| {
            let y = mean[i as usize][1];
            y < y_tip - 0.004 && y > y51 + 0.002 && normals[i as usize][2] > -0.2
        })
        .min_by(|&a, &b| mean[a as usize][2].partial_cmp(&mean[b as usize][2]).unwrap_or(std::cmp::Ordering::Equal))
        .unwrap_or(tip);
    pts[33] = SurfacePoint::vertex(sub);
    let y33 = mean[sub as usize][1];
    let yn = y33 + 0.2 * (y_tip - y33);
    let z33 = mean[sub as usize][2];
    let wing: Vec<u32> = (0..n as u32)
        .filter(|&i| {
            let p = mean[i as usize];
            skin[i as usize] && nose[i as usize] > 0.5 && (p[1] - yn).abs() < 0.003 && p[2] > z33 - 0.008
        })
        .collect();
    let ext = |sign: f32| {
        wing.iter().copied().max_by(|&a, &b| {
            (mean[a as usize][0] * sign).partial_cmp(&(mean[b as usize][0] * sign)).unwrap_or(std::cmp::Ordering::Equal)
        })
    };
    let w31 = ext(-1.0).unwrap_or(sub);
    let w35 = ext(1.0).unwrap_or(sub);
    let front_near = |x: f32, y: f32| -> u32 {
        (0..n as u32)
            .filter(|&i| {
                skin[i as usize]
                    && (mean[i as usize][0] - x).abs() < 0.003
                    && (mean[i as usize][1] - y).abs() < 0.003
                    && normals[i as usize][2] > 0.0
            })
            .max_by(|&a, &b| mean[a as usize][2].partial_cmp(&mean[b as usize][2]).unwrap_or(std::cmp::Ordering::Equal))
            .unwrap_or(sub)
    };
    pts[31] = SurfacePoint::vertex(w31);
    pts[32] = SurfacePoint::vertex(front_near(0.5 * mean[w31 as usize][0], 0.5 * (yn + y33)));
    pts[34] = SurfacePoint::vertex(front_near(0.5 * mean[w35 as usize][0], 0.5 * (yn + y33)));
    pts[35] = SurfacePoint::vertex(w35);
    // Brows 17–21 (right, outer → inner), 22–26 (left, inner → outer).
    let bs = tpl.generator.family_support("eyebrows");
    let nc = tpl.coarse_count();
    let bmax = bs[..nc].iter().copied().fold(0.0, f64::max).max(1e-12);
    let bc: Vec<[f64; 3]> = bs[..nc].iter().map(|&v| [v / bmax, 0.0, 0.0]).collect();
    let brow: Vec<f32> = tpl.subdivision.op.apply3(&bc).iter().map(|p| p[0] as f32).collect();
    for (first, side, outer_to_inner) in [(17usize, -1.0f32, true), (22, 1.0, false)] {
        let b: Vec<u32> = (0..n as u32)
            .filter(|&i| brow[i as usize] > 0.5 && mean[i as usize][0] * side > 0.0 && skin[i as usize])
            .collect();
        if b.is_empty() {
            return Err(err("no brow"));
        }
        let xs: Vec<f32> = b.iter().map(|&i| mean[i as usize][0] * side).collect();
        let (lo, hi) =
            (xs.iter().copied().fold(f32::INFINITY, f32::min), xs.iter().copied().fold(f32::NEG_INFINITY, f32::max));
        for k in 0..5 {
            let f = 0.05 + 0.9 * k as f32 / 4.0;
            // |x| from outer (hi) to inner (lo) for the right brow, inner to outer for the left.
            let ax = if outer_to_inner { hi - f * (hi - lo) } else { lo + f * (hi - lo) };
            let v = b
                .iter()
                .copied()
                .filter(|&i| (mean[i as usize][0] * side - ax).abs() < 0.004)
                .max_by(|&a, &c| brow[a as usize].partial_cmp(&brow[c as usize]).unwrap_or(std::cmp::Ordering::Equal))
                .unwrap_or(b[0]);
            pts[first + k] = SurfacePoint::vertex(v);
        }
    }
    // Jaw contour 0–16 from the frontal silhouette of front-facing face skin.
    let c = [0.0f32, y_tip];
    let front: Vec<u32> = (0..n as u32)
        .filter(|&i| skin[i as usize] && face[i as usize] > 0.5 && normals[i as usize][2] > 0.25)
        .collect();
    let mut jaw_candidates = vec![Vec::new(); 17];
    for i in 0..17 {
        let phi = std::f32::consts::PI * i as f32 / 16.0;
        let d = [-phi.cos(), -phi.sin()];
        let v = front
            .iter()
            .copied()
            .filter(|&v| {
                let p = [mean[v as usize][0] - c[0], mean[v as usize][1] - c[1]];
                let r = (p[0] * p[0] + p[1] * p[1]).sqrt().max(1e-9);
                (p[0] * d[0] + p[1] * d[1]) / r > (4.0f32).to_radians().cos()
            })
            .max_by(|&a, &b| {
                let ra = (mean[a as usize][0] - c[0]).hypot(mean[a as usize][1] - c[1]);
                let rb = (mean[b as usize][0] - c[0]).hypot(mean[b as usize][1] - c[1]);
                ra.partial_cmp(&rb).unwrap_or(std::cmp::Ordering::Equal)
            })
            .ok_or_else(|| err("jaw"))?;
        pts[i] = SurfacePoint::vertex(v);
        if i != 8 {
            let p0 = mean[v as usize];
            let mut line: Vec<u32> = (0..n as u32)
                .filter(|&u| {
                    let p = mean[u as usize];
                    skin[u as usize]
                        && (p[1] - p0[1]).abs() < 0.002
                        && p[0] * p0[0] > 0.0
                        && p[0].abs() <= p0[0].abs() + 0.012
                        && p[2] <= p0[2] + 0.02
                        && p[2] > p0[2] - 0.05
                })
                .collect();
            line.sort_by(|&a, &b| {
                mean[b as usize][2].partial_cmp(&mean[a as usize][2]).unwrap_or(std::cmp::Ordering::Equal)
            });
            let step = line.len().div_ceil(16).max(1);
            jaw_candidates[i] = line.into_iter().step_by(step).collect();
        }
    }
    Ok(LandmarkEmbedding { points: pts, jaw_candidates, provenance: LandmarkProvenance::HandPicked })
}
