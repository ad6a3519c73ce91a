//! The one non-rigid solver of hifihead (issue 16 point 3): shared by the scan
//! registration (optimal-step NICP, [`crate::nicp`]: blocks of 4 = a 3×4 affine
//! transform per vertex, 3 right-hand sides) and the fit's refinement past the model
//! (`fit::refine`: blocks of 1 = a displacement along the normal, 1 right-hand side).
//!
//! Unknowns: a block `X_i` (`block` × `cols`) per free vertex; pinned vertices are 0.
//! Energy, minimised exactly (normal equations, sparse Cholesky):
//!
//! ```text
//! E(X) = α Σ_(i,j)∈edges ‖G (X_i − X_j)‖²          stiffness (membrane); X_j = 0 when j is pinned
//!      + Σ_rows w ‖Σ_k c_kᵀ X_(v_k) − u‖²          data and landmark rows (≤ 3 vertices each)
//!      + ε Σ_i ‖X_i − X⁰_i‖²                        damping toward a prior (keeps isolated parts defined)
//! ```
//!
//! `G = diag(gamma)` weights the block's coordinates (Amberg's `diag(1, 1, 1, γ)`).
//! The sparsity pattern (vertex blocks + edge blocks) is fixed at construction and its
//! symbolic factor (fill-reducing ordering, elimination tree) is computed once; each
//! [`StiffSolver::solve`] only refactors numerically.

use faer::prelude::SpSolver;
use faer::sparse::linalg::solvers::{Cholesky, SymbolicCholesky};
use faer::sparse::SparseColMat;
use faer::{Mat, Side};

/// Largest block and number of right-hand sides.
pub const MAX_BLOCK: usize = 4;
pub const MAX_COLS: usize = 3;

/// Why the solver could not run.
#[derive(Debug, thiserror::Error)]
pub enum SolverError {
    #[error("non-rigid solver: {0}")]
    Invalid(String),
    #[error("non-rigid solver: the system is not positive definite (no data and no damping on some part?)")]
    NotPositiveDefinite,
    #[error("non-rigid solver: sparse factorisation failed: {0}")]
    Factor(String),
}

/// One data row: `w ‖Σ_k coeffs[k]ᵀ X_(vertices[k]) − target‖²` (unused slots have
/// zero coefficients; a pinned vertex's slot is ignored).
#[derive(Clone, Copy, Debug)]
pub struct Row {
    pub vertices: [u32; 3],
    pub coeffs: [[f64; MAX_BLOCK]; 3],
    pub weight: f64,
    pub target: [f64; MAX_COLS],
}

impl Row {
    /// A row on one vertex.
    pub fn single(vertex: u32, coeff: [f64; MAX_BLOCK], weight: f64, target: [f64; MAX_COLS]) -> Row {
        Row { vertices: [vertex; 3], coeffs: [coeff, [0.0; MAX_BLOCK], [0.0; MAX_BLOCK]], weight, target }
    }
}

/// The factored pattern of one mesh and block size.
pub struct StiffSolver {
    block: usize,
    cols: usize,
    /// Unknown block index per vertex (`u32::MAX` = pinned).
    index: Vec<u32>,
    free_count: usize,
    /// Edges between two free vertices (unknown indices) and, per free vertex, the
    /// number of its edges to pinned vertices.
    free_edges: Vec<(u32, u32)>,
    pinned_edges: Vec<u32>,
    symbolic: SymbolicCholesky<usize>,
}

impl std::fmt::Debug for StiffSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "StiffSolver {{ block: {}, cols: {}, free: {} }}", self.block, self.cols, self.free_count)
    }
}

/// Unique undirected edges of triangles (indices < `n`).
pub fn mesh_edges(triangles: &[[u32; 3]], n: usize) -> Vec<(u32, u32)> {
    let mut e: Vec<(u32, u32)> = Vec::with_capacity(triangles.len() * 3);
    for t in triangles {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            if (a as usize) < n && (b as usize) < n && a != b {
                e.push((a.min(b), a.max(b)));
            }
        }
    }
    e.sort_unstable();
    e.dedup();
    e
}

impl StiffSolver {
    /// The pattern of `n` vertices (`free[i]` false = pinned at 0), undirected `edges`,
    /// `block` unknowns per vertex and `cols` right-hand sides.
    pub fn new(free: &[bool], edges: &[(u32, u32)], block: usize, cols: usize) -> Result<StiffSolver, SolverError> {
        if !(1..=MAX_BLOCK).contains(&block) || !(1..=MAX_COLS).contains(&cols) {
            return Err(SolverError::Invalid(format!("block {block} / cols {cols} out of range")));
        }
        let n = free.len();
        let mut index = vec![u32::MAX; n];
        let mut k = 0u32;
        for i in 0..n {
            if free[i] {
                index[i] = k;
                k += 1;
            }
        }
        let free_count = k as usize;
        if free_count == 0 {
            return Err(SolverError::Invalid("no free vertex".into()));
        }
        let mut free_edges = Vec::new();
        let mut pinned_edges = vec![0u32; free_count];
        for &(a, b) in edges {
            let (a, b) = (a as usize, b as usize);
            if a >= n || b >= n || a == b {
                continue;
            }
            match (index[a], index[b]) {
                (u32::MAX, u32::MAX) => {}
                (ia, u32::MAX) => pinned_edges[ia as usize] += 1,
                (u32::MAX, ib) => pinned_edges[ib as usize] += 1,
                (ia, ib) => free_edges.push((ia.min(ib), ia.max(ib))),
            }
        }
        free_edges.sort_unstable();
        free_edges.dedup();
        let mut s = StiffSolver {
            block,
            cols,
            index,
            free_count,
            free_edges,
            pinned_edges,
            symbolic: SymbolicCholesky::try_new(
                SparseColMat::<usize, f64>::try_new_from_triplets(1, 1, &[(0, 0, 1.0)])
                    .map_err(|e| SolverError::Factor(format!("{e:?}")))?
                    .symbolic(),
                Side::Lower,
            )
            .map_err(|e| SolverError::Factor(format!("{e:?}")))?,
        };
        let pattern = s.assemble(0.0, &[0.0; MAX_BLOCK], 0.0, &[])?;
        s.symbolic = SymbolicCholesky::try_new(pattern.symbolic(), Side::Lower)
            .map_err(|e| SolverError::Factor(format!("{e:?}")))?;
        Ok(s)
    }

    /// Free vertices.
    pub fn free_count(&self) -> usize {
        self.free_count
    }

    /// The lower triangle of the normal matrix (every pattern entry present, zeros
    /// included, so that the symbolic factor stays valid).
    fn assemble(
        &self,
        stiffness: f64,
        gamma: &[f64; MAX_BLOCK],
        damping: f64,
        rows: &[Row],
    ) -> Result<SparseColMat<usize, f64>, SolverError> {
        let b = self.block;
        let dim = self.free_count * b;
        let mut trip: Vec<(usize, usize, f64)> = Vec::with_capacity(
            self.free_count * b * b + self.free_edges.len() * (b * b + 2 * b) + rows.len() * 9 * b * b,
        );
        // Vertex blocks: damping + stiffness degree (all b×b entries, lower part).
        let mut degree = self.pinned_edges.iter().map(|&d| d as f64).collect::<Vec<f64>>();
        for &(i, j) in &self.free_edges {
            degree[i as usize] += 1.0;
            degree[j as usize] += 1.0;
        }
        for v in 0..self.free_count {
            for r in 0..b {
                for c in 0..=r {
                    let val = if r == c { damping + stiffness * degree[v] * gamma[r] * gamma[r] } else { 0.0 };
                    trip.push((v * b + r, v * b + c, val));
                }
            }
        }
        // Edge blocks: −α G² on the diagonal of the (i, j) block, zeros elsewhere
        // (rows of a landmark may fill them).
        for &(i, j) in &self.free_edges {
            let (lo, hi) = (i as usize, j as usize);
            for r in 0..b {
                for c in 0..b {
                    let val = if r == c { -stiffness * gamma[r] * gamma[r] } else { 0.0 };
                    trip.push((hi * b + r, lo * b + c, val));
                }
            }
        }
        for row in rows {
            for ka in 0..3 {
                let Some(ia) = self.unknown(row.vertices[ka]) else { continue };
                for kb in 0..3 {
                    let Some(ib) = self.unknown(row.vertices[kb]) else { continue };
                    if ib > ia {
                        continue;
                    }
                    for r in 0..b {
                        for c in 0..b {
                            let (gr, gc) = (ia * b + r, ib * b + c);
                            if gc > gr {
                                continue;
                            }
                            let val = row.weight * row.coeffs[ka][r] * row.coeffs[kb][c];
                            if val != 0.0 {
                                trip.push((gr, gc, val));
                            }
                        }
                    }
                }
            }
        }
        SparseColMat::<usize, f64>::try_new_from_triplets(dim, dim, &trip)
            .map_err(|e| SolverError::Factor(format!("{e:?}")))
    }

    fn unknown(&self, v: u32) -> Option<usize> {
        match self.index.get(v as usize) {
            Some(&k) if k != u32::MAX => Some(k as usize),
            _ => None,
        }
    }

    /// Minimises the energy of the module doc. `prior` holds `X⁰` per vertex (row-major
    /// `block × cols`, `n × block × cols` values; pinned entries ignored); the result
    /// has the same layout with pinned vertices at 0.
    pub fn solve(
        &self,
        stiffness: f64,
        gamma: &[f64; MAX_BLOCK],
        rows: &[Row],
        damping: f64,
        prior: &[f64],
    ) -> Result<Vec<f64>, SolverError> {
        let (b, d) = (self.block, self.cols);
        let n = self.index.len();
        if prior.len() != n * b * d {
            return Err(SolverError::Invalid(format!("prior has {} values, need {}", prior.len(), n * b * d)));
        }
        if rows.iter().any(|r| r.vertices.iter().any(|&v| v as usize >= n)) {
            return Err(SolverError::Invalid("a row names a vertex outside the mesh".into()));
        }
        // A landmark row whose vertices repeat would double-count in `assemble`'s
        // upper-triangle skip; merge repeated vertices first.
        let rows: Vec<Row> = rows.iter().map(merge_repeated).collect();
        for row in &rows {
            for ka in 0..3 {
                for kb in 0..ka {
                    let (Some(ia), Some(ib)) = (self.unknown(row.vertices[ka]), self.unknown(row.vertices[kb])) else {
                        continue;
                    };
                    let used = row.coeffs[ka].iter().any(|&c| c != 0.0) && row.coeffs[kb].iter().any(|&c| c != 0.0);
                    let e = (ia.min(ib) as u32, ia.max(ib) as u32);
                    if used && ia != ib && self.free_edges.binary_search(&e).is_err() {
                        return Err(SolverError::Invalid("a row joins two vertices that share no edge".into()));
                    }
                }
            }
        }
        let mat = self.assemble(stiffness, gamma, damping, &rows)?;
        let chol = Cholesky::try_new_with_symbolic(self.symbolic.clone(), mat.as_ref(), Side::Lower)
            .map_err(|_| SolverError::NotPositiveDefinite)?;
        let dim = self.free_count * b;
        let mut rhs = Mat::<f64>::zeros(dim, d);
        for v in 0..n {
            let Some(k) = self.unknown(v as u32) else { continue };
            for r in 0..b {
                for c in 0..d {
                    rhs.write(k * b + r, c, damping * prior[(v * b + r) * d + c]);
                }
            }
        }
        for row in &rows {
            for ka in 0..3 {
                let Some(ia) = self.unknown(row.vertices[ka]) else { continue };
                for r in 0..b {
                    let cr = row.coeffs[ka][r];
                    if cr == 0.0 {
                        continue;
                    }
                    for c in 0..d {
                        let cur = rhs.read(ia * b + r, c);
                        rhs.write(ia * b + r, c, cur + row.weight * cr * row.target[c]);
                    }
                }
            }
        }
        chol.solve_in_place(rhs.as_mut());
        let mut out = vec![0.0; n * b * d];
        for v in 0..n {
            let Some(k) = self.unknown(v as u32) else { continue };
            for r in 0..b {
                for c in 0..d {
                    out[(v * b + r) * d + c] = rhs.read(k * b + r, c);
                }
            }
        }
        if out.iter().any(|x| !x.is_finite()) {
            return Err(SolverError::NotPositiveDefinite);
        }
        Ok(out)
    }
}

/// The same row with repeated vertices merged into their first slot.
fn merge_repeated(r: &Row) -> Row {
    let mut out = *r;
    for k in 1..3 {
        for j in 0..k {
            if out.vertices[k] == out.vertices[j] {
                let add = out.coeffs[k];
                for q in 0..MAX_BLOCK {
                    out.coeffs[j][q] += add[q];
                }
                out.coeffs[k] = [0.0; MAX_BLOCK];
                break;
            }
        }
    }
    // Zeroed slots may still name a vertex equal to another: harmless (zero coefficients).
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn membrane_fits_data_and_fills_holes() {
        // A chain 0-1-2-3-4-5 with 0 and 5 pinned; data on 1 and 4 only.
        let edges: Vec<(u32, u32)> = (0..5).map(|i| (i, i + 1)).collect();
        let free = [false, true, true, true, true, false];
        let s = StiffSolver::new(&free, &edges, 1, 1).expect("pattern");
        let rows = [
            Row::single(1, [1.0, 0.0, 0.0, 0.0], 100.0, [2.0, 0.0, 0.0]),
            Row::single(4, [1.0, 0.0, 0.0, 0.0], 100.0, [2.0, 0.0, 0.0]),
        ];
        let x = s.solve(0.01, &[1.0; 4], &rows, 0.0, &[0.0; 6]).expect("solve");
        assert_eq!(x[0], 0.0);
        assert_eq!(x[5], 0.0);
        assert!((x[1] - 2.0).abs() < 0.01 && (x[4] - 2.0).abs() < 0.01, "{x:?}");
        assert!((x[2] - 2.0).abs() < 0.05 && (x[3] - 2.0).abs() < 0.05, "{x:?}");
        let y = s.solve(1e6, &[1.0; 4], &rows, 0.0, &[0.0; 6]).expect("solve");
        assert!(y.iter().all(|v| v.abs() < 0.01), "{y:?}");
    }

    #[test]
    fn affine_blocks_recover_a_global_affine_map() {
        // Two triangles; every vertex observed at A·v + t: the stiffness term is zero
        // for a common transform, so the solution is exactly (A | t) everywhere.
        let pos = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.3]];
        let edges = mesh_edges(&[[0, 1, 2], [2, 1, 3]], 4);
        let s = StiffSolver::new(&[true; 4], &edges, 4, 3).expect("pattern");
        let a = [[1.1, 0.1, 0.0], [0.0, 0.9, 0.2], [0.05, 0.0, 1.0]];
        let t = [0.3, -0.2, 0.1];
        let map = |p: [f64; 3]| -> [f64; 3] {
            let mut q = [0.0; 3];
            for c in 0..3 {
                q[c] = a[c][0] * p[0] + a[c][1] * p[1] + a[c][2] * p[2] + t[c];
            }
            q
        };
        let mut rows: Vec<Row> =
            pos.iter().enumerate().map(|(i, p)| Row::single(i as u32, [p[0], p[1], p[2], 1.0], 1.0, map(*p))).collect();
        // A landmark row across three vertices (barycentric).
        let bary = [0.2, 0.3, 0.5];
        let p: [f64; 3] = std::array::from_fn(|c| bary[0] * pos[0][c] + bary[1] * pos[1][c] + bary[2] * pos[2][c]);
        let mut coeffs = [[0.0; 4]; 3];
        for k in 0..3 {
            coeffs[k] = [bary[k] * pos[k][0], bary[k] * pos[k][1], bary[k] * pos[k][2], bary[k]];
        }
        rows.push(Row { vertices: [0, 1, 2], coeffs, weight: 5.0, target: map(p) });
        let x = s.solve(1.0, &[1.0, 1.0, 1.0, 1.0], &rows, 1e-9, &[0.0; 48]).expect("solve");
        for (i, p) in pos.iter().enumerate() {
            let q = map(*p);
            for c in 0..3 {
                let got = (0..3).map(|r| p[r] * x[(i * 4 + r) * 3 + c]).sum::<f64>() + x[(i * 4 + 3) * 3 + c];
                assert!((got - q[c]).abs() < 1e-6, "vertex {i}: {got} vs {}", q[c]);
            }
        }
    }
}
