//! Head completion (paper §7): the fitted face (region A) joined to a back of the head
//! that the model's head basis predicts from the fitted shape.
//!
//! The model carries the completion masks of the builder: A (`face`), B (`back_head`),
//! C (`intermediate`, a 30 mm band outside A plus D) and D (`overlap`, the 15 mm of A
//! next to its border). The completed head is `μ + U diag(σ) β` with β the ridge
//! regression of the model's basis on the fitted vertices of B ∪ D (noise
//! [`CompletionOptions::noise_m`], unit prior in units of σ), every
//! [`CompletionOptions::stride`]-th vertex used. The result keeps the fitted vertices on
//! A \ D, the completed ones on B ∪ C \ D, and on D blends them with a smoothstep of
//! the distance to A's border (0 at the border, 1 at 15 mm), so no seam shows.

use faer::prelude::SpSolver;

use hifihead_morph::model::region;
use hifihead_morph::MorphableModel;

use crate::{norm3, sub3, Result, RigError};

/// Options of [`complete_head`].
#[derive(Clone, Copy, Debug)]
pub struct CompletionOptions {
    /// Standard deviation of the fitted vertices about the model (metres).
    pub noise_m: f64,
    /// Use every n-th constraint vertex (the system is 175 unknowns).
    pub stride: usize,
    /// Width of the blend inside A (metres), the builder's D band.
    pub blend_m: f32,
}

impl Default for CompletionOptions {
    fn default() -> Self {
        CompletionOptions { noise_m: 0.002, stride: 3, blend_m: 0.015 }
    }
}

/// What completion did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct CompletionReport {
    /// Constraint vertices used (B ∪ D, strided).
    pub constraints: usize,
    /// RMS distance (mm) of the completed head from the fitted one on D.
    pub overlap_rms_mm: f64,
    /// RMS change (mm) of B ∪ C vertices against the fitted head.
    pub back_change_rms_mm: f64,
    /// Vertices taken from the completion (weight < 1).
    pub completed_vertices: usize,
    pub seam: SeamReport,
}

/// Normal discontinuity along A's border.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct SeamReport {
    /// Mean angle (degrees) between the normals of the two triangles of each edge that
    /// crosses A's border.
    pub seam_dihedral_deg: f64,
    /// The same over all edges with both ends in A (the face's own roughness).
    pub face_dihedral_deg: f64,
    /// The largest seam angle.
    pub seam_dihedral_max_deg: f64,
}

fn mask(model: &MorphableModel, name: &str) -> Result<Vec<bool>> {
    let m = model.regions.get(name).ok_or_else(|| RigError::Model {
        model: model.name.clone(),
        detail: format!("no '{name}' region (head completion needs face/back_head/intermediate/overlap)"),
    })?;
    Ok(m.weights.iter().map(|&w| w > 0.5).collect())
}

/// Euclidean distance of every vertex to the nearest vertex on the border of `inside`.
fn border_distance(positions: &[[f32; 3]], triangles: &[[u32; 3]], inside: &[bool]) -> Vec<f32> {
    let mut border = Vec::new();
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
            if inside[a] != inside[b] {
                border.push(if inside[a] { a } else { b });
            }
        }
    }
    border.sort_unstable();
    border.dedup();
    positions
        .iter()
        .map(|p| border.iter().map(|&b| norm3(sub3(*p, positions[b]))).fold(f32::INFINITY, f32::min))
        .collect()
}

/// The weight of the fitted head per vertex: 1 on A \ D, a smoothstep on D, 0 outside A.
pub fn face_weights(model: &MorphableModel, opts: &CompletionOptions) -> Result<Vec<f32>> {
    let a = mask(model, region::FACE)?;
    let dist = border_distance(&model.mean, &model.topology.triangles, &a);
    Ok(a.iter()
        .zip(&dist)
        .map(|(&inside, &d)| {
            if !inside {
                0.0
            } else {
                let t = (d / opts.blend_m).clamp(0.0, 1.0);
                t * t * (3.0 - 2.0 * t)
            }
        })
        .collect())
}

/// Completes `fitted` (model topology, head frame): see the module doc.
pub fn complete_head(
    model: &MorphableModel,
    fitted: &[[f32; 3]],
    opts: &CompletionOptions,
) -> Result<(Vec<[f32; 3]>, CompletionReport)> {
    let n = model.vertex_count();
    if fitted.len() != n {
        return Err(RigError::Mismatch(format!("head completion: {} vertices, the model has {n}", fitted.len())));
    }
    let k = model.shape_components();
    if k == 0 {
        return Err(RigError::Model { model: model.name.clone(), detail: "no shape components".into() });
    }
    let b = mask(model, region::BACK_HEAD)?;
    let d = mask(model, region::OVERLAP)?;
    let rows: Vec<usize> = (0..n).filter(|&v| b[v] || d[v]).step_by(opts.stride.max(1)).collect();
    // Normal equations of min Σ‖μ + U σα − f‖²/s² + ‖α‖².
    let s2 = opts.noise_m * opts.noise_m;
    let sigma: Vec<f64> = model.shape.sigma.iter().map(|&s| s as f64).collect();
    // J (rows scaled by 1/s) and r/s; JᵀJ by faer's GEMM, + I, then Cholesky.
    let inv_s = 1.0 / s2.sqrt();
    let m = 3 * rows.len();
    let mut j = faer::Mat::<f64>::zeros(m, k);
    let mut res = faer::Mat::<f64>::zeros(m, 1);
    for (ri, &v) in rows.iter().enumerate() {
        let vr = model.shape.vertex_rows(v);
        for a in 0..3 {
            for c in 0..k {
                j.write(3 * ri + a, c, vr[a * k + c] as f64 * sigma[c] * inv_s);
            }
            res.write(3 * ri + a, 0, (fitted[v][a] - model.mean[v][a]) as f64 * inv_s);
        }
    }
    let mut jtj = j.transpose() * &j;
    for i in 0..k {
        jtj.write(i, i, jtj.read(i, i) + 1.0);
    }
    let jtr = j.transpose() * &res;
    let alpha = jtj
        .cholesky(faer::Side::Lower)
        .map_err(|_| RigError::Solver("head completion: the ridge system is not positive definite".into()))?
        .solve(&jtr);
    let alpha: Vec<f64> = (0..k).map(|i| alpha.read(i, 0)).collect();
    let coeffs: Vec<f32> = alpha.iter().map(|&x| x as f32).collect();
    let head = model.shape(&coeffs);
    let w = face_weights(model, opts)?;
    let mut out = Vec::with_capacity(n);
    let (mut ov, mut ovn, mut bc, mut bcn, mut completed) = (0.0f64, 0usize, 0.0f64, 0usize, 0usize);
    for v in 0..n {
        let wf = w[v];
        let p = [
            wf * fitted[v][0] + (1.0 - wf) * head[v][0],
            wf * fitted[v][1] + (1.0 - wf) * head[v][1],
            wf * fitted[v][2] + (1.0 - wf) * head[v][2],
        ];
        if d[v] {
            ov += (norm3(sub3(head[v], fitted[v])) as f64).powi(2);
            ovn += 1;
        }
        if wf < 1.0 {
            completed += 1;
            bc += (norm3(sub3(p, fitted[v])) as f64).powi(2);
            bcn += 1;
        }
        out.push(p);
    }
    let a = mask(model, region::FACE)?;
    let report = CompletionReport {
        constraints: rows.len(),
        overlap_rms_mm: 1000.0 * (ov / ovn.max(1) as f64).sqrt(),
        back_change_rms_mm: 1000.0 * (bc / bcn.max(1) as f64).sqrt(),
        completed_vertices: completed,
        seam: seam_report(&out, &model.topology.triangles, &a),
    };
    Ok((out, report))
}

fn tri_normal(p: &[[f32; 3]], t: &[u32; 3]) -> [f64; 3] {
    let (a, b, c) = (p[t[0] as usize], p[t[1] as usize], p[t[2] as usize]);
    let e1 = [(b[0] - a[0]) as f64, (b[1] - a[1]) as f64, (b[2] - a[2]) as f64];
    let e2 = [(c[0] - a[0]) as f64, (c[1] - a[1]) as f64, (c[2] - a[2]) as f64];
    let n = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-30);
    [n[0] / l, n[1] / l, n[2] / l]
}

/// The dihedral angles along the border of `inside` against those inside it.
pub fn seam_report(positions: &[[f32; 3]], triangles: &[[u32; 3]], inside: &[bool]) -> SeamReport {
    use std::collections::HashMap;
    let mut edges: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for (j, t) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            edges.entry((a.min(b), a.max(b))).or_default().push(j);
        }
    }
    let (mut seam, mut seam_n, mut seam_max, mut face, mut face_n) = (0.0, 0usize, 0.0f64, 0.0, 0usize);
    for ((a, b), tris) in &edges {
        if tris.len() != 2 {
            continue;
        }
        let n0 = tri_normal(positions, &triangles[tris[0]]);
        let n1 = tri_normal(positions, &triangles[tris[1]]);
        let ang = (n0[0] * n1[0] + n0[1] * n1[1] + n0[2] * n1[2]).clamp(-1.0, 1.0).acos().to_degrees();
        let (ia, ib) = (inside[*a as usize], inside[*b as usize]);
        if ia != ib {
            seam += ang;
            seam_n += 1;
            seam_max = seam_max.max(ang);
        } else if ia && ib {
            face += ang;
            face_n += 1;
        }
    }
    SeamReport {
        seam_dihedral_deg: seam / seam_n.max(1) as f64,
        face_dihedral_deg: face / face_n.max(1) as f64,
        seam_dihedral_max_deg: seam_max,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn completion_of_a_model_shape_is_that_shape() {
        let model = MorphableModel::toy();
        let coeffs: Vec<f32> = (0..model.shape_components()).map(|i| 0.5 * ((i as f32) * 0.7).sin()).collect();
        let shape = model.shape(&coeffs);
        let (out, rep) =
            complete_head(&model, &shape, &CompletionOptions { noise_m: 1e-5, ..Default::default() }).unwrap();
        let max = out.iter().zip(&shape).map(|(a, b)| norm3(sub3(*a, *b))).fold(0.0f32, f32::max);
        assert!(max < 1e-4, "completion moved a model shape by {max} m ({rep:?})");
    }
}
