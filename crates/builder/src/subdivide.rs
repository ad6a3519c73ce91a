//! One Catmull–Clark subdivision step as a sparse linear operator `S`
//! (coarse vertices → fine vertices), so that the mean and every target, basis
//! vector or blendshape is subdivided by the same matrix: `fine = S · coarse`
//! (per coordinate). UVs are subdivided face-varying and linearly (corner, edge
//! midpoint, face centre), which keeps UV seams sharp.
//!
//! Fine vertex order: the `n` coarse vertex points first, then one point per edge,
//! then one per face. Boundary rules: boundary edge points are midpoints; boundary
//! vertices use (1/8, 3/4, 1/8) of their two boundary neighbours; a vertex on a
//! non-manifold boundary (≠ 2 boundary edges) stays where it is.

use std::collections::HashMap;

/// A sparse matrix in compressed-row form (`rows × cols`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SparseOp {
    pub rows: usize,
    pub cols: usize,
    pub row_ptr: Vec<usize>,
    pub col: Vec<u32>,
    pub val: Vec<f64>,
}

impl SparseOp {
    /// `out[r] = Σ val · x[col]` for 3-vectors.
    pub fn apply3(&self, x: &[[f64; 3]]) -> Vec<[f64; 3]> {
        let mut out = vec![[0.0; 3]; self.rows];
        for r in 0..self.rows {
            let mut acc = [0.0; 3];
            for k in self.row_ptr[r]..self.row_ptr[r + 1] {
                let p = x[self.col[k] as usize];
                let w = self.val[k];
                acc[0] += w * p[0];
                acc[1] += w * p[1];
                acc[2] += w * p[2];
            }
            out[r] = acc;
        }
        out
    }
    /// Applies to a flat `[x0,y0,z0,x1,...]` vector (length `3·cols`).
    pub fn apply_flat(&self, x: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; 3 * self.rows];
        self.apply_flat_into(x, &mut out);
        out
    }
    pub fn apply_flat_into(&self, x: &[f64], out: &mut [f64]) {
        for r in 0..self.rows {
            let mut acc = [0.0; 3];
            for k in self.row_ptr[r]..self.row_ptr[r + 1] {
                let c = self.col[k] as usize * 3;
                let w = self.val[k];
                acc[0] += w * x[c];
                acc[1] += w * x[c + 1];
                acc[2] += w * x[c + 2];
            }
            out[3 * r..3 * r + 3].copy_from_slice(&acc);
        }
    }
    /// Row sums (1 for an affine-invariant operator).
    pub fn row_sums(&self) -> Vec<f64> {
        (0..self.rows).map(|r| self.val[self.row_ptr[r]..self.row_ptr[r + 1]].iter().sum()).collect()
    }
    fn from_rows(cols: usize, rows: Vec<Vec<(u32, f64)>>) -> Self {
        let mut op = SparseOp { rows: rows.len(), cols, row_ptr: vec![0], ..Default::default() };
        for mut r in rows {
            r.sort_by_key(|e| e.0);
            let mut merged: Vec<(u32, f64)> = Vec::with_capacity(r.len());
            for (c, v) in r {
                match merged.last_mut() {
                    Some(l) if l.0 == c => l.1 += v,
                    _ => merged.push((c, v)),
                }
            }
            for (c, v) in merged {
                op.col.push(c);
                op.val.push(v);
            }
            op.row_ptr.push(op.col.len());
        }
        op
    }
}

/// The result of subdividing a quad mesh.
#[derive(Clone, Debug)]
pub struct Subdivision {
    /// coarse → fine vertex operator.
    pub op: SparseOp,
    /// Fine quads (indices into fine vertices).
    pub quads: Vec<[u32; 4]>,
    /// Fine UVs and the per-corner UV index of each fine quad.
    pub uvs: Vec<[f64; 2]>,
    pub quad_uvs: Vec<[u32; 4]>,
    /// For each coarse edge `(a, b)` (a < b), the fine edge-point index.
    pub edge_points: HashMap<(u32, u32), u32>,
}

impl Subdivision {
    /// Two triangles per fine quad (diagonal 0–2).
    pub fn triangles(&self) -> Vec<[u32; 3]> {
        self.quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect()
    }
    pub fn uv_triangles(&self) -> Vec<[u32; 3]> {
        self.quad_uvs.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect()
    }
}

/// One Catmull–Clark step of a quad mesh with `n` vertices. `quad_uvs` index `uvs`
/// per corner (pass empty slices for no UVs).
pub fn catmull_clark(n: usize, quads: &[[u32; 4]], uvs: &[[f64; 2]], quad_uvs: &[[u32; 4]]) -> Subdivision {
    let key = |a: u32, b: u32| if a < b { (a, b) } else { (b, a) };
    // Edges and their faces.
    let mut edge_index: HashMap<(u32, u32), u32> = HashMap::new();
    let mut edge_faces: Vec<Vec<u32>> = Vec::new();
    let mut edges: Vec<(u32, u32)> = Vec::new();
    for (fi, q) in quads.iter().enumerate() {
        for i in 0..4 {
            let k = key(q[i], q[(i + 1) % 4]);
            let e = *edge_index.entry(k).or_insert_with(|| {
                edges.push(k);
                edge_faces.push(Vec::new());
                (edges.len() - 1) as u32
            });
            edge_faces[e as usize].push(fi as u32);
        }
    }
    let ne = edges.len();
    let nf = quads.len();
    let face_row = |f: usize| -> Vec<(u32, f64)> { quads[f].iter().map(|&v| (v, 0.25)).collect() };
    let mut rows: Vec<Vec<(u32, f64)>> = Vec::with_capacity(n + ne + nf);
    // Vertex adjacency.
    let mut v_faces: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (fi, q) in quads.iter().enumerate() {
        for &v in q {
            v_faces[v as usize].push(fi as u32);
        }
    }
    let mut v_edges: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (e, &(a, b)) in edges.iter().enumerate() {
        v_edges[a as usize].push(e as u32);
        v_edges[b as usize].push(e as u32);
    }
    // Vertex points.
    for v in 0..n {
        let bnd: Vec<u32> = v_edges[v].iter().copied().filter(|&e| edge_faces[e as usize].len() == 1).collect();
        let mut row = Vec::new();
        if v_faces[v].is_empty() {
            row.push((v as u32, 1.0));
        } else if !bnd.is_empty() {
            if bnd.len() == 2 {
                row.push((v as u32, 0.75));
                for e in bnd {
                    let (a, b) = edges[e as usize];
                    let o = if a as usize == v { b } else { a };
                    row.push((o, 0.125));
                }
            } else {
                row.push((v as u32, 1.0));
            }
        } else {
            let k = v_edges[v].len() as f64;
            // (Q + 2R + (k-3)P) / k
            let nfv = v_faces[v].len() as f64;
            for &f in &v_faces[v] {
                for (c, w) in face_row(f as usize) {
                    row.push((c, w / nfv / k));
                }
            }
            for &e in &v_edges[v] {
                let (a, b) = edges[e as usize];
                row.push((a, 0.5 * 2.0 / k / k));
                row.push((b, 0.5 * 2.0 / k / k));
            }
            row.push((v as u32, (k - 3.0) / k));
        }
        rows.push(row);
    }
    // Edge points.
    for (e, &(a, b)) in edges.iter().enumerate() {
        let fs = &edge_faces[e];
        if fs.len() == 2 {
            let mut row = vec![(a, 0.25), (b, 0.25)];
            for &f in fs {
                for (c, w) in face_row(f as usize) {
                    row.push((c, w * 0.25));
                }
            }
            rows.push(row);
        } else {
            rows.push(vec![(a, 0.5), (b, 0.5)]);
        }
    }
    // Face points.
    for f in 0..nf {
        rows.push(face_row(f));
    }
    let op = SparseOp::from_rows(n, rows);

    // Topology and UVs.
    let mut fine_uvs: Vec<[f64; 2]> = Vec::new();
    let mut uv_key: HashMap<(u8, u32, u32), u32> = HashMap::new();
    let mut get_uv = |kind: u8, a: u32, b: u32, p: [f64; 2], fine_uvs: &mut Vec<[f64; 2]>| -> u32 {
        *uv_key.entry((kind, a, b)).or_insert_with(|| {
            fine_uvs.push(p);
            (fine_uvs.len() - 1) as u32
        })
    };
    let has_uv = !quad_uvs.is_empty();
    let mut out_quads = Vec::with_capacity(4 * nf);
    let mut out_quv = Vec::with_capacity(4 * nf);
    let mut edge_points = HashMap::with_capacity(ne);
    for (k, &i) in &edge_index {
        edge_points.insert(*k, (n + i as usize) as u32);
    }
    for (f, q) in quads.iter().enumerate() {
        let fp = (n + ne + f) as u32;
        let ep = |i: usize| (n + edge_index[&key(q[i], q[(i + 1) % 4])] as usize) as u32;
        for i in 0..4 {
            let prev = (i + 3) % 4;
            out_quads.push([q[i], ep(i), fp, ep(prev)]);
        }
        if has_uv {
            let t = quad_uvs[f];
            let c = |i: usize| uvs[t[i] as usize];
            let mid = |i: usize, j: usize| [(c(i)[0] + c(j)[0]) / 2.0, (c(i)[1] + c(j)[1]) / 2.0];
            let centre = [(c(0)[0] + c(1)[0] + c(2)[0] + c(3)[0]) / 4.0, (c(0)[1] + c(1)[1] + c(2)[1] + c(3)[1]) / 4.0];
            let fu = get_uv(2, f as u32, 0, centre, &mut fine_uvs);
            let mut cu = [0u32; 4];
            let mut eu = [0u32; 4];
            for i in 0..4 {
                cu[i] = get_uv(0, t[i], 0, c(i), &mut fine_uvs);
                let j = (i + 1) % 4;
                let (ta, tb) = if t[i] < t[j] { (t[i], t[j]) } else { (t[j], t[i]) };
                eu[i] = get_uv(1, ta, tb, mid(i, j), &mut fine_uvs);
            }
            for i in 0..4 {
                let prev = (i + 3) % 4;
                out_quv.push([cu[i], eu[i], fu, eu[prev]]);
            }
        }
    }
    Subdivision { op, quads: out_quads, uvs: fine_uvs, quad_uvs: out_quv, edge_points }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn affine_invariance_and_counts() {
        // 2x2 grid of quads (open boundary).
        let quads = [[0, 1, 4, 3], [1, 2, 5, 4], [3, 4, 7, 6], [4, 5, 8, 7]];
        let s = catmull_clark(9, &quads, &[], &[]);
        assert_eq!(s.op.rows, 9 + 12 + 4);
        assert_eq!(s.quads.len(), 16);
        for r in s.op.row_sums() {
            assert!((r - 1.0).abs() < 1e-12);
        }
        // A planar grid stays planar and the centre stays put.
        let pts: Vec<[f64; 3]> = (0..9).map(|i| [(i % 3) as f64, (i / 3) as f64, 0.0]).collect();
        let f = s.op.apply3(&pts);
        assert!(f.iter().all(|p| p[2].abs() < 1e-12));
        assert!((f[4][0] - 1.0).abs() < 1e-12 && (f[4][1] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn cube_shrinks_towards_centre() {
        let p: Vec<[f64; 3]> = (0..8).map(|i| [(i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64]).collect();
        let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        let s = catmull_clark(8, &quads, &[], &[]);
        let f = s.op.apply3(&p);
        assert_eq!(f.len(), 8 + 12 + 6);
        // Known CC result: a cube corner moves to 5/18 of the way... check symmetric and inside.
        for q in &f[..8] {
            for c in q {
                assert!(*c > 0.0 && *c < 1.0);
            }
        }
        let c0 = f[0];
        assert!((c0[0] - c0[1]).abs() < 1e-12 && (c0[1] - c0[2]).abs() < 1e-12);
        assert!((c0[0] - 2.0 / 9.0).abs() < 1e-12, "{c0:?}");
    }
}
