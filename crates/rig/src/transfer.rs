//! Deformation transfer of expression blendshapes (Sumner & Popović 2004) from the
//! model's template identity to a fitted identity of the same topology.
//!
//! For each triangle j the source deformation gradient is
//! `Q_j = [s₁'−s₀', s₂'−s₀', n'] · [s₁−s₀, s₂−s₀, n]⁻¹` (source neutral → source
//! expression; `n = e₁×e₂ / √|e₁×e₂|`, Sumner's fourth vertex). The target expression
//! `x` is the mesh whose per-triangle gradients on the *target* neutral `t` match
//! `Q_j` in least squares, area-weighted:
//!
//! `min_x Σ_j a_j Σ_c ‖∇_j x_c − Q_jᵀ e_c‖²`,
//!
//! where `∇_j f = G_j D_j f` is the gradient of a piecewise-linear function on the
//! target neutral's triangle j (`D_j` takes the two edge differences, `G_j = E (EᵀE)⁻¹`
//! with `E = [t₁−t₀, t₂−t₀]`). The normal equations are one Poisson system per
//! coordinate, `L x_c = b_c`, with `L = Σ a_j D_jᵀ (G_jᵀG_j) D_j` (the cotangent
//! Laplacian of the target neutral) and `b_c = Σ a_j D_jᵀ G_jᵀ Q_jᵀ e_c`. Vertices
//! farther than [`TransferOptions::rings`] edge rings from every blendshape's support
//! are fixed at the target neutral (Dirichlet), which makes `L` positive definite on
//! the free ones; it is factored once (sparse Cholesky, faer) and every blendshape and
//! coordinate is one pair of triangular solves.
//!
//! Where every `Q_j = I` the solution is the target neutral exactly (the gradient of
//! `t`'s own coordinates is the projection of `e_c` onto the triangle), and on the
//! template identity itself the transfer reproduces the source shapes exactly.

use std::collections::HashSet;

use faer::prelude::SpSolver;
use faer::sparse::SparseColMat;
use faer::{Mat, Side};
use hifihead_morph::Expression;
use rayon::prelude::*;

use crate::{Result, RigError};

/// Options of [`transfer_expressions`].
#[derive(Clone, Copy, Debug)]
pub struct TransferOptions {
    /// Edge rings around the union of the blendshapes' supports that are solved for;
    /// the rest of the mesh is held at the target neutral.
    pub rings: usize,
    /// Offsets below this (metres) are dropped from the sparse result.
    pub epsilon_m: f32,
}

impl Default for TransferOptions {
    fn default() -> Self {
        TransferOptions { rings: 3, epsilon_m: 2e-5 }
    }
}

type M3 = [[f64; 3]; 3];

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn p64(p: [f32; 3]) -> [f64; 3] {
    [p[0] as f64, p[1] as f64, p[2] as f64]
}

/// Columns `e1, e2, n` with Sumner's scaled normal.
fn frame(p: [[f64; 3]; 3]) -> Option<M3> {
    let e1 = sub(p[1], p[0]);
    let e2 = sub(p[2], p[0]);
    let c = cross(e1, e2);
    let len = dot(c, c).sqrt();
    if len < 1e-14 {
        return None;
    }
    let s = 1.0 / len.sqrt();
    let n = [c[0] * s, c[1] * s, c[2] * s];
    // Column-major storage as rows of the transpose: m[col][row].
    Some([e1, e2, n])
}

/// `B⁻¹` of a column-stored 3×3 matrix (`m[col][row]`).
fn inverse(b: &M3) -> Option<M3> {
    // Rows of B⁻¹ are (b1×b2, b2×b0, b0×b1) / det.
    let det = dot(b[0], cross(b[1], b[2]));
    if det.abs() < 1e-30 {
        return None;
    }
    let r = [cross(b[1], b[2]), cross(b[2], b[0]), cross(b[0], b[1])];
    // Column k of B⁻¹ holds element k of each row.
    Some([0, 1, 2].map(|k| [r[0][k] / det, r[1][k] / det, r[2][k] / det]))
}

/// `A · B` for column-stored 3×3 matrices.
fn mul(a: &M3, b: &M3) -> M3 {
    // (A B)[:, k] = Σ_i A[:, i] B[i, k].
    [0, 1, 2].map(|k| [0, 1, 2].map(|row| (0..3).map(|i| a[i][row] * b[k][i]).sum()))
}

/// Per-triangle operator of the target neutral: `a_j G_jᵀ` (2×3) and `a_j G_jᵀG_j` (2×2).
struct TriOp {
    gt: [[f64; 3]; 2],
    gtg: [[f64; 2]; 2],
}

fn tri_op(p: [[f64; 3]; 3]) -> Option<TriOp> {
    let e1 = sub(p[1], p[0]);
    let e2 = sub(p[2], p[0]);
    let (a, b, c) = (dot(e1, e1), dot(e1, e2), dot(e2, e2));
    let det = a * c - b * b;
    if det <= 1e-24 {
        return None;
    }
    let area = 0.5 * det.sqrt();
    // (EᵀE)⁻¹ = [[c, −b], [−b, a]] / det; G = E (EᵀE)⁻¹; GᵀG = (EᵀE)⁻¹.
    let inv = [[c / det, -b / det], [-b / det, a / det]];
    let mut gt = [[0.0; 3]; 2];
    for r in 0..2 {
        for k in 0..3 {
            gt[r][k] = area * (inv[r][0] * e1[k] + inv[r][1] * e2[k]);
        }
    }
    let gtg = [[area * inv[0][0], area * inv[0][1]], [area * inv[1][0], area * inv[1][1]]];
    Some(TriOp { gt, gtg })
}

/// `D_j` rows: f_b − f_a, f_c − f_a.
const D: [[f64; 3]; 2] = [[-1.0, 1.0, 0.0], [-1.0, 0.0, 1.0]];

/// Vertices within `rings` edge rings of `seed`.
fn dilate(seed: &HashSet<u32>, triangles: &[[u32; 3]], n: usize, rings: usize) -> Vec<bool> {
    let mut inside = vec![false; n];
    for &v in seed {
        if (v as usize) < n {
            inside[v as usize] = true;
        }
    }
    for _ in 0..rings {
        let mut next = inside.clone();
        for t in triangles {
            if t.iter().any(|&v| inside[v as usize]) {
                for &v in t {
                    next[v as usize] = true;
                }
            }
        }
        inside = next;
    }
    inside
}

/// Contacts of one blendshape: vertex pairs `(a, b)` whose relative position
/// `x_a − x_b` in the deformed *template* the target must reproduce (closed eyelids,
/// closed lips). Deformation transfer alone keeps shapes, not contacts: on a target
/// whose eyes open wider the transferred blink leaves a gap. Each pair adds
/// `w ‖x_a − x_b − (s'_a − s'_b)‖²` to that blendshape's least squares (its own
/// factorisation).
#[derive(Clone, Debug, Default)]
pub struct Contact {
    pub expression: String,
    pub pairs: Vec<(u32, u32)>,
    /// The weight `w` relative to the Laplacian's (dimensionless cotangent) entries.
    pub weight: f64,
}

/// Transfers `expressions` (offsets from `source_neutral`) onto `target_neutral`
/// (same vertex count and `triangles`). The result has the same names and order.
pub fn transfer_expressions(
    source_neutral: &[[f32; 3]],
    target_neutral: &[[f32; 3]],
    triangles: &[[u32; 3]],
    expressions: &[Expression],
    opts: &TransferOptions,
) -> Result<Vec<Expression>> {
    transfer_with_contacts(source_neutral, target_neutral, triangles, expressions, &[], opts)
}

/// [`transfer_expressions`] with [`Contact`]s kept.
pub fn transfer_with_contacts(
    source_neutral: &[[f32; 3]],
    target_neutral: &[[f32; 3]],
    triangles: &[[u32; 3]],
    expressions: &[Expression],
    contacts: &[Contact],
    opts: &TransferOptions,
) -> Result<Vec<Expression>> {
    let n = source_neutral.len();
    if target_neutral.len() != n {
        return Err(RigError::Mismatch(format!(
            "deformation transfer: the target has {} vertices, the source {n}",
            target_neutral.len()
        )));
    }
    if let Some(t) = triangles.iter().find(|t| t.iter().any(|&v| v as usize >= n)) {
        return Err(RigError::Mismatch(format!("deformation transfer: triangle {t:?} indexes past {n} vertices")));
    }
    for e in expressions {
        if e.indices.len() != e.deltas.len() || e.indices.iter().any(|&v| v as usize >= n) {
            return Err(RigError::Mismatch(format!("deformation transfer: blendshape '{}' is malformed", e.name)));
        }
    }
    if expressions.is_empty() {
        return Ok(Vec::new());
    }

    // Free vertices: the dilated union of the supports.
    let support: HashSet<u32> = expressions.iter().flat_map(|e| e.indices.iter().copied()).collect();
    let free = dilate(&support, triangles, n, opts.rings);
    let mut index = vec![usize::MAX; n];
    let mut free_list = Vec::new();
    for v in 0..n {
        if free[v] {
            index[v] = free_list.len();
            free_list.push(v);
        }
    }
    let nf = free_list.len();
    let tgt: Vec<[f64; 3]> = target_neutral.iter().map(|&p| p64(p)).collect();
    let src: Vec<[f64; 3]> = source_neutral.iter().map(|&p| p64(p)).collect();

    // Triangles touching a free vertex, with their target operators.
    let active: Vec<(usize, TriOp)> = triangles
        .iter()
        .enumerate()
        .filter(|(_, t)| t.iter().any(|&v| free[v as usize]))
        .filter_map(|(j, t)| tri_op([tgt[t[0] as usize], tgt[t[1] as usize], tgt[t[2] as usize]]).map(|op| (j, op)))
        .collect();

    // L = Σ Dᵀ (a GᵀG) D on the free block; the fixed block goes to the right-hand side.
    let mut triplets: Vec<(usize, usize, f64)> = Vec::with_capacity(active.len() * 9);
    let mut local_l = Vec::with_capacity(active.len());
    for (j, op) in &active {
        let t = triangles[*j];
        let mut l = [[0.0; 3]; 3];
        for (r, lr) in l.iter_mut().enumerate() {
            for (c, lrc) in lr.iter_mut().enumerate() {
                let mut s = 0.0;
                for a in 0..2 {
                    for b in 0..2 {
                        s += D[a][r] * op.gtg[a][b] * D[b][c];
                    }
                }
                *lrc = s;
            }
        }
        for r in 0..3 {
            let ir = index[t[r] as usize];
            if ir == usize::MAX {
                continue;
            }
            for c in 0..3 {
                let ic = index[t[c] as usize];
                if ic != usize::MAX {
                    triplets.push((ir, ic, l[r][c]));
                }
            }
        }
        local_l.push(l);
    }
    // A tiny diagonal keeps isolated free vertices (no valid triangle) solvable.
    for i in 0..nf {
        triplets.push((i, i, 1e-12));
    }
    let lmat = SparseColMat::<usize, f64>::try_new_from_triplets(nf, nf, &triplets)
        .map_err(|e| RigError::Solver(format!("deformation transfer: sparse matrix: {e:?}")))?;
    let chol = lmat
        .sp_cholesky(Side::Lower)
        .map_err(|e| RigError::Solver(format!("deformation transfer: Cholesky of the Laplacian: {e:?}")))?;

    // Right-hand sides, 3 per blendshape: b_k = b_fixed + Σ_j Dᵀ (a_j G_jᵀ) Q_jᵀ e_c.
    // Q_j = I wherever blendshape k leaves triangle j alone, so b_k is the identity
    // right-hand side (shared) plus, on the triangles touching k's support only,
    // Dᵀ a_j G_jᵀ (Q_jᵀ − I) e_c. The source frames' inverses are shared as well.
    let src_inv: Vec<Option<M3>> = active
        .iter()
        .map(|(j, _)| {
            let t = triangles[*j];
            frame([src[t[0] as usize], src[t[1] as usize], src[t[2] as usize]]).and_then(|f| inverse(&f))
        })
        .collect();
    let mut base = vec![[0.0f64; 3]; nf];
    for ((j, op), l) in active.iter().zip(&local_l) {
        let t = triangles[*j];
        for c in 0..3 {
            // Q = I: h = e_c.
            let g = [op.gt[0][c], op.gt[1][c]];
            for r in 0..3 {
                let ir = index[t[r] as usize];
                if ir == usize::MAX {
                    continue;
                }
                let mut val = D[0][r] * g[0] + D[1][r] * g[1];
                for (cc, &vc) in t.iter().enumerate() {
                    if index[vc as usize] == usize::MAX {
                        val -= l[r][cc] * tgt[vc as usize][c];
                    }
                }
                base[ir][c] += val;
            }
        }
    }
    // Active triangles around each vertex.
    let mut around: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (a, (j, _)) in active.iter().enumerate() {
        for &v in &triangles[*j] {
            around[v as usize].push(a as u32);
        }
    }
    let updates: Vec<Vec<(usize, [f64; 3])>> = expressions
        .par_iter()
        .map(|e| {
            let mut deformed = src.clone();
            for (&v, d) in e.indices.iter().zip(&e.deltas) {
                let s = src[v as usize];
                deformed[v as usize] = [s[0] + d[0] as f64, s[1] + d[1] as f64, s[2] + d[2] as f64];
            }
            let mut seen = vec![false; active.len()];
            let mut touched = Vec::new();
            for &v in &e.indices {
                for &a in &around[v as usize] {
                    if !std::mem::replace(&mut seen[a as usize], true) {
                        touched.push(a);
                    }
                }
            }
            let mut out = Vec::with_capacity(touched.len() * 3);
            for a in touched {
                let a = a as usize;
                let (j, op) = &active[a];
                let t = triangles[*j];
                let p = t.map(|v| deformed[v as usize]);
                let q = match (src_inv[a].as_ref(), frame(p)) {
                    (Some(inv0), Some(f1)) => mul(&f1, inv0),
                    _ => continue,
                };
                let mut g = [[0.0; 3]; 2];
                for c in 0..3 {
                    // (Qᵀ − I) e_c: row c of Q (q stored by columns) minus e_c.
                    let mut h = [q[0][c], q[1][c], q[2][c]];
                    h[c] -= 1.0;
                    g[0][c] = dot(op.gt[0], h);
                    g[1][c] = dot(op.gt[1], h);
                }
                for r in 0..3 {
                    let ir = index[t[r] as usize];
                    if ir != usize::MAX {
                        out.push((ir, [0, 1, 2].map(|c| D[0][r] * g[0][c] + D[1][r] * g[1][c])));
                    }
                }
            }
            out
        })
        .collect();
    let ne = expressions.len();
    let mut rhs = Mat::<f64>::zeros(nf, 3 * ne);
    for (k, upd) in updates.iter().enumerate() {
        for (i, b) in base.iter().enumerate() {
            for c in 0..3 {
                rhs.write(i, 3 * k + c, b[c]);
            }
        }
        for &(i, d) in upd {
            for c in 0..3 {
                rhs.write(i, 3 * k + c, rhs.read(i, 3 * k + c) + d[c]);
            }
        }
    }

    // Blendshapes with contacts: their own system, L + w Σ (e_a − e_b)(e_a − e_b)ᵀ,
    // solved in parallel with the plain ones.
    let contact_rhs: Vec<(&Contact, usize, Mat<f64>)> = contacts
        .iter()
        .filter_map(|c| {
            let k = expressions.iter().position(|e| e.name == c.expression)?;
            Some((c, k, Mat::<f64>::from_fn(nf, 3, |i, col| rhs.read(i, 3 * k + col))))
        })
        .collect();
    let contact_solve = |(c, k, mut b): (&Contact, usize, Mat<f64>)| -> Result<Option<(usize, Mat<f64>)>> {
        let e = &expressions[k];
        let mut def = src.clone();
        for (&v, d) in e.indices.iter().zip(&e.deltas) {
            let s0 = src[v as usize];
            def[v as usize] = [s0[0] + d[0] as f64, s0[1] + d[1] as f64, s0[2] + d[2] as f64];
        }
        let mut trip = triplets.clone();
        let mut used = 0usize;
        for &(a, bb) in &c.pairs {
            let (ia, ib) = (index.get(a as usize).copied(), index.get(bb as usize).copied());
            let (Some(ia), Some(ib)) = (ia, ib) else { continue };
            if ia == usize::MAX || ib == usize::MAX || ia == ib {
                continue;
            }
            used += 1;
            let w = c.weight;
            trip.extend([(ia, ia, w), (ib, ib, w), (ia, ib, -w), (ib, ia, -w)]);
            let g = sub(def[a as usize], def[bb as usize]);
            for col in 0..3 {
                b.write(ia, col, b.read(ia, col) + w * g[col]);
                b.write(ib, col, b.read(ib, col) - w * g[col]);
            }
        }
        if used == 0 {
            return Ok(None);
        }
        let m = SparseColMat::<usize, f64>::try_new_from_triplets(nf, nf, &trip)
            .map_err(|e| RigError::Solver(format!("deformation transfer: contacts of {}: {e:?}", c.expression)))?;
        let ch = m
            .sp_cholesky(Side::Lower)
            .map_err(|e| RigError::Solver(format!("deformation transfer: contacts of {}: {e:?}", c.expression)))?;
        ch.solve_in_place(b.as_mut());
        Ok(Some((k, b)))
    };
    let (with_contacts, ()) = rayon::join(
        || contact_rhs.into_par_iter().map(contact_solve).collect::<Result<Vec<_>>>(),
        || chol.solve_in_place(rhs.as_mut()),
    );
    for (k, b) in with_contacts?.into_iter().flatten() {
        for i in 0..nf {
            for col in 0..3 {
                rhs.write(i, 3 * k + col, b.read(i, col));
            }
        }
    }

    let out = expressions
        .iter()
        .enumerate()
        .map(|(k, e)| {
            let mut ex = Expression { name: e.name.clone(), ..Default::default() };
            for (i, &v) in free_list.iter().enumerate() {
                let d = [
                    (rhs.read(i, 3 * k) - tgt[v][0]) as f32,
                    (rhs.read(i, 3 * k + 1) - tgt[v][1]) as f32,
                    (rhs.read(i, 3 * k + 2) - tgt[v][2]) as f32,
                ];
                if d.iter().any(|x| x.abs() > opts.epsilon_m) {
                    ex.indices.push(v as u32);
                    ex.deltas.push(d);
                }
            }
            ex
        })
        .collect();
    Ok(out)
}

/// The eyelid contacts of the model's `eyeBlinkLeft` / `eyeBlinkRight`. The model's
/// lids are one closed surface (no hole at the eye), so the contact is found from the
/// blink itself: the upper-lid vertices (those the blink moves down by more than half
/// its largest offset) are each paired with the nearest vertex in front of the eye
/// that the blink hardly moves (under a fifth of it) — the lower lid it closes on —
/// where the two are within 2 mm of each other in the template's blink.
pub fn eyelid_contacts(model: &hifihead_morph::MorphableModel) -> Vec<Contact> {
    use std::collections::HashMap;
    let mut out = Vec::new();
    for (name, eye) in [("eyeBlinkLeft", model.accessories.left_eye), ("eyeBlinkRight", model.accessories.right_eye)] {
        let (Some(eye), Some(k)) = (eye, model.expression_index(name)) else { continue };
        let e = &model.expressions[k];
        let delta: HashMap<u32, [f32; 3]> = e.indices.iter().copied().zip(e.deltas.iter().copied()).collect();
        let len = |d: [f32; 3]| (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let max = e.deltas.iter().map(|&d| len(d)).fold(0.0f32, f32::max);
        if max <= 0.0 {
            continue;
        }
        let near = |v: u32| {
            let p = model.mean[v as usize];
            let d = [p[0] - eye.centre[0], p[1] - eye.centre[1], p[2] - eye.centre[2]];
            d[2] > 0.0 && len(d) < eye.radius + 0.005
        };
        let blinked = |v: u32| {
            let p = model.mean[v as usize];
            let d = delta.get(&v).copied().unwrap_or([0.0; 3]);
            [p[0] + d[0], p[1] + d[1], p[2] + d[2]]
        };
        let upper: Vec<u32> = e
            .indices
            .iter()
            .zip(&e.deltas)
            .filter(|(&v, &d)| near(v) && d[1] < 0.0 && len(d) > 0.5 * max)
            .map(|(&v, _)| v)
            .collect();
        let lower: Vec<u32> = (0..model.vertex_count() as u32)
            .filter(|&v| near(v) && delta.get(&v).map_or(0.0, |&d| len(d)) < 0.2 * max)
            .collect();
        let mut pairs = Vec::new();
        for &a in &upper {
            let pa = blinked(a);
            let best = lower.iter().map(|&b| (b, len(sub32(pa, blinked(b))))).min_by(|x, y| x.1.total_cmp(&y.1));
            if let Some((b, d)) = best {
                if d < 0.002 {
                    pairs.push((a, b));
                }
            }
        }
        if !pairs.is_empty() {
            out.push(Contact { expression: name.into(), pairs, weight: 100.0 });
        }
    }
    out
}

fn sub32(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bumpy grid (z = f(x, y)) and an "expression" that bends part of it.
    fn grid(n: usize, bump: f32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let mut p = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (x, y) = (i as f32 / (n - 1) as f32, j as f32 / (n - 1) as f32);
                p.push([x, y, bump * (3.0 * x).sin() * (2.0 * y).cos()]);
            }
        }
        let mut t = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let a = (j * n + i) as u32;
                t.push([a, a + 1, a + n as u32 + 1]);
                t.push([a, a + n as u32 + 1, a + n as u32]);
            }
        }
        (p, t)
    }

    fn bend(p: &[[f32; 3]]) -> Expression {
        let offsets: Vec<[f32; 3]> = p
            .iter()
            .map(|q| {
                let w = ((q[0] - 0.5).powi(2) + (q[1] - 0.5).powi(2)).sqrt();
                let s = (1.0 - w / 0.3).max(0.0);
                [0.02 * s, -0.01 * s, 0.08 * s * s]
            })
            .collect();
        Expression::from_dense("bend", &offsets, 1e-9)
    }

    #[test]
    fn reproduces_the_source_on_the_template() {
        let (p, t) = grid(24, 0.05);
        let e = bend(&p);
        let out = transfer_expressions(&p, &p, &t, std::slice::from_ref(&e), &TransferOptions::default()).unwrap();
        let mut dense = vec![[0.0f32; 3]; p.len()];
        for (&i, d) in out[0].indices.iter().zip(&out[0].deltas) {
            dense[i as usize] = *d;
        }
        let mut max_err = 0.0f32;
        let mut want = vec![[0.0f32; 3]; p.len()];
        for (&i, d) in e.indices.iter().zip(&e.deltas) {
            want[i as usize] = *d;
        }
        for (a, b) in dense.iter().zip(&want) {
            for k in 0..3 {
                max_err = max_err.max((a[k] - b[k]).abs());
            }
        }
        assert!(max_err < 1e-5, "max error {max_err} m");
    }

    #[test]
    fn identity_deformation_leaves_the_target_alone_and_bends_a_new_identity() {
        let (p, t) = grid(24, 0.05);
        let (q, _) = grid(24, 0.12); // a different identity, same topology
        let zero = Expression { name: "none".into(), indices: vec![5], deltas: vec![[0.0; 3]] };
        let e = bend(&p);
        let out = transfer_expressions(&p, &q, &t, &[zero, e.clone()], &TransferOptions::default()).unwrap();
        assert!(out[0].indices.is_empty(), "a null blendshape moved {} vertices", out[0].indices.len());
        // The bend moves the centre of the new identity by about what it moved the source.
        let centre = (12 * 24 + 12) as u32;
        let got = out[1].indices.iter().position(|&v| v == centre).map(|k| out[1].deltas[k]).unwrap();
        let src = e.indices.iter().position(|&v| v == centre).map(|k| e.deltas[k]).unwrap();
        let len = |d: [f32; 3]| (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        assert!((len(got) - len(src)).abs() < 0.3 * len(src), "centre moved {got:?}, source {src:?}");
    }

    #[test]
    fn mismatched_input_is_an_error() {
        let (p, t) = grid(5, 0.0);
        let e = bend(&p);
        assert!(transfer_expressions(&p, &p[..10], &t, std::slice::from_ref(&e), &TransferOptions::default()).is_err());
        let bad = Expression { name: "bad".into(), indices: vec![999], deltas: vec![[0.0; 3]] };
        assert!(transfer_expressions(&p, &p, &t, &[bad], &TransferOptions::default()).is_err());
    }
}
