//! Teeth and tongue: the model's helper meshes (`teeth_upper`, `teeth_lower`,
//! `tongue`, on the mean head) moved into the fitted mouth, the lower ones following
//! the jaw.
//!
//! Each helper is translated by the mean displacement (fitted − mean) of the head
//! vertices within [`MouthOptions::reach_m`] of its centroid, and scaled about its
//! centroid by the change of the mouth's width (mouth corners, landmarks 48 and 54;
//! clamped to ±15 %). The upper teeth are fixed to the skull. For every blendshape that
//! moves the jaw (its name starts with `jaw`), the chin's motion on the fitted head —
//! the vertices that blendshape moves by at least half its largest offset — is fitted
//! with one rigid transform (Kabsch), and the lower teeth and tongue get that motion as
//! their morph target of the same name.

use hifihead_core::TriMesh;
use hifihead_morph::{Expression, MorphableModel};

use crate::{add3, norm3, sub3, Result};

/// Options of [`place_mouth`].
#[derive(Clone, Copy, Debug)]
pub struct MouthOptions {
    pub reach_m: f32,
}

impl Default for MouthOptions {
    fn default() -> Self {
        MouthOptions { reach_m: 0.025 }
    }
}

/// A placed helper mesh with its jaw morph targets (dense deltas per vertex).
#[derive(Clone, Debug)]
pub struct MouthPart {
    pub name: String,
    pub mesh: TriMesh,
    pub targets: Vec<(String, Vec<[f32; 3]>)>,
}

/// Facts about the placement, for the report.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct MouthReport {
    pub parts: Vec<String>,
    /// Scale applied (mouth width fitted / mean).
    pub scale: f32,
    /// Jaw blendshapes the lower parts follow, with the RMS (mm) of the chin about its
    /// rigid fit.
    pub jaw_targets: Vec<(String, f32)>,
}

fn centroid(p: &[[f32; 3]]) -> [f32; 3] {
    let n = p.len().max(1) as f32;
    let mut c = [0.0; 3];
    for q in p {
        for a in 0..3 {
            c[a] += q[a] / n;
        }
    }
    c
}

fn p64(p: [f32; 3]) -> [f64; 3] {
    [p[0] as f64, p[1] as f64, p[2] as f64]
}

/// Places the model's teeth and tongue for `head` with its (transferred) blendshapes.
pub fn place_mouth(
    model: &MorphableModel,
    head: &[[f32; 3]],
    expressions: &[Expression],
    opts: &MouthOptions,
) -> Result<(Vec<MouthPart>, MouthReport)> {
    let mut report = MouthReport { scale: 1.0, ..Default::default() };
    let lm_mean = model.landmarks_3d(&model.mean, None);
    let lm_fit = model.landmarks_3d(head, None);
    if lm_mean.len() > 54 && lm_fit.len() > 54 {
        let wm = norm3(sub3(lm_mean[54], lm_mean[48]));
        let wf = norm3(sub3(lm_fit[54], lm_fit[48]));
        if wm > 1e-4 && wf.is_finite() {
            report.scale = (wf / wm).clamp(0.85, 1.15);
        }
    }
    // Rigid jaw motions on the fitted head.
    let mut jaws: Vec<(String, hifihead_core::Pose)> = Vec::new();
    for e in expressions.iter().filter(|e| e.name.starts_with("jaw")) {
        let max = e.deltas.iter().map(|d| norm3(*d)).fold(0.0f32, f32::max);
        if max <= 1e-5 {
            continue;
        }
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for (&i, d) in e.indices.iter().zip(&e.deltas) {
            if norm3(*d) >= 0.5 * max {
                let p = head[i as usize];
                a.push(p64(p));
                b.push(p64(add3(p, *d)));
            }
        }
        let Some(pose) = hifihead_capture::select::rigid::kabsch(&a, &b) else { continue };
        let rms = (a
            .iter()
            .zip(&b)
            .map(|(p, q)| {
                let t = pose.transform_point(*p);
                (t[0] - q[0]).powi(2) + (t[1] - q[1]).powi(2) + (t[2] - q[2]).powi(2)
            })
            .sum::<f64>()
            / a.len() as f64)
            .sqrt();
        report.jaw_targets.push((e.name.clone(), (1000.0 * rms) as f32));
        jaws.push((e.name.clone(), pose));
    }
    let mut parts = Vec::new();
    for name in ["teeth_upper", "teeth_lower", "tongue"] {
        let Some(acc) = model.accessories.mesh(name) else { continue };
        let c = centroid(&acc.mesh.positions);
        let near: Vec<usize> =
            (0..model.vertex_count()).filter(|&v| norm3(sub3(model.mean[v], c)) < opts.reach_m).collect();
        let mut shift = [0.0f32; 3];
        for &v in &near {
            let d = sub3(head[v], model.mean[v]);
            for a in 0..3 {
                shift[a] += d[a] / near.len() as f32;
            }
        }
        let mut mesh = acc.mesh.clone();
        for p in &mut mesh.positions {
            let r = sub3(*p, c);
            *p = [
                c[0] + shift[0] + report.scale * r[0],
                c[1] + shift[1] + report.scale * r[1],
                c[2] + shift[2] + report.scale * r[2],
            ];
        }
        mesh.normals.clear();
        mesh.compute_normals();
        let targets = if name == "teeth_upper" {
            Vec::new()
        } else {
            jaws.iter()
                .map(|(jn, pose)| {
                    let d = mesh
                        .positions
                        .iter()
                        .map(|p| {
                            let q = pose.transform_point(p64(*p));
                            [(q[0] - p[0] as f64) as f32, (q[1] - p[1] as f64) as f32, (q[2] - p[2] as f64) as f32]
                        })
                        .collect();
                    (jn.clone(), d)
                })
                .collect()
        };
        report.parts.push(name.to_string());
        parts.push(MouthPart { name: name.to_string(), mesh, targets });
    }
    Ok((parts, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn teeth_follow_a_rigid_jaw() {
        let mut model = MorphableModel::toy();
        let lower = model.accessories.meshes[0].mesh.clone();
        model.accessories.meshes.push(hifihead_morph::AccessoryMesh { name: "teeth_lower".into(), mesh: lower });
        // A "jawOpen" that drops the lower half of the head by 1 cm.
        let offsets: Vec<[f32; 3]> =
            model.mean.iter().map(|p| if p[1] < -0.03 { [0.0, -0.01, 0.0] } else { [0.0; 3] }).collect();
        let jaw = Expression::from_dense("jawOpen", &offsets, 1e-9);
        let (parts, rep) = place_mouth(&model, &model.mean, &[jaw], &MouthOptions::default()).unwrap();
        let lower = parts.iter().find(|p| p.name == "teeth_lower").unwrap();
        let upper = parts.iter().find(|p| p.name == "teeth_upper").unwrap();
        assert!(upper.targets.is_empty());
        assert_eq!(lower.targets.len(), 1);
        for d in &lower.targets[0].1 {
            assert!((d[1] + 0.01).abs() < 1e-5 && d[0].abs() < 1e-5 && d[2].abs() < 1e-5, "{d:?}");
        }
        assert!(rep.jaw_targets[0].1 < 1e-3);
    }
}
