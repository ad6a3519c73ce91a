//! Triangle meshes with per-vertex positions/normals and wedge (per-corner) UVs.
//!
//! Positions are unique per geometric vertex (what a morphable model's basis indexes);
//! UVs have their own index list so seams need no duplicated positions, like OBJ.
//! [`TriMesh::split_uv_seams`] produces the per-vertex layout that glTF needs.

use crate::error::{CoreError, Result};

/// A triangle mesh. Triangles are counter-clockwise seen from outside (front faces).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions (metres in the head frame unless stated).
    pub positions: Vec<[f32; 3]>,
    /// Vertex indices, counter-clockwise.
    pub triangles: Vec<[u32; 3]>,
    /// Per-vertex normals (same indexing as `positions`), empty when absent.
    pub normals: Vec<[f32; 3]>,
    /// UV coordinates, v = 0 at the top row of the texture (glTF); empty when absent.
    pub uvs: Vec<[f32; 2]>,
    /// UV indices per triangle corner (same length as `triangles` when `uvs` is set).
    pub uv_triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    pub fn new(positions: Vec<[f32; 3]>, triangles: Vec<[u32; 3]>) -> Self {
        TriMesh { positions, triangles, ..Default::default() }
    }

    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    pub fn has_uvs(&self) -> bool {
        !self.uvs.is_empty()
    }

    /// Checks every index and array length; readers call this before returning a mesh.
    pub fn validate(&self) -> Result<()> {
        let n = self.positions.len() as u64;
        if let Some(t) = self.triangles.iter().flatten().find(|&&i| i as u64 >= n) {
            return Err(CoreError::Param(format!("triangle index {t} ≥ vertex count {n}")));
        }
        if !self.normals.is_empty() && self.normals.len() != self.positions.len() {
            return Err(CoreError::Param(format!(
                "{} normals for {} vertices",
                self.normals.len(),
                self.positions.len()
            )));
        }
        if !self.uvs.is_empty() {
            if self.uv_triangles.len() != self.triangles.len() {
                return Err(CoreError::Param(format!(
                    "{} UV triangles for {} triangles",
                    self.uv_triangles.len(),
                    self.triangles.len()
                )));
            }
            let m = self.uvs.len() as u64;
            if let Some(t) = self.uv_triangles.iter().flatten().find(|&&i| i as u64 >= m) {
                return Err(CoreError::Param(format!("UV index {t} ≥ UV count {m}")));
            }
        }
        if self.positions.iter().flatten().any(|v| !v.is_finite()) {
            return Err(CoreError::Param("non-finite vertex position".into()));
        }
        Ok(())
    }

    /// Area-weighted vertex normals from the current positions.
    pub fn compute_normals(&mut self) {
        self.normals = vertex_normals(&self.positions, &self.triangles);
    }

    /// Axis-aligned bounds `(min, max)`; `None` for an empty mesh.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let first = *self.positions.first()?;
        let mut lo = first;
        let mut hi = first;
        for p in &self.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        Some((lo, hi))
    }

    /// Applies `p ↦ s·p + t` to every position.
    pub fn scale_translate(&mut self, s: f32, t: [f32; 3]) {
        for p in &mut self.positions {
            for k in 0..3 {
                p[k] = p[k] * s + t[k];
            }
        }
    }

    /// A mesh with one vertex per distinct (position, UV) pair, so that positions, normals
    /// and UVs share one index list (glTF's layout). Returns the mesh and, for each new
    /// vertex, the index of the original vertex it came from.
    pub fn split_uv_seams(&self) -> (TriMesh, Vec<u32>) {
        if self.uvs.is_empty() {
            let map = (0..self.positions.len() as u32).collect();
            return (self.clone(), map);
        }
        let mut key_to_new = std::collections::HashMap::new();
        let mut source = Vec::new();
        let mut uvs = Vec::new();
        let mut triangles = Vec::with_capacity(self.triangles.len());
        for (t, ut) in self.triangles.iter().zip(&self.uv_triangles) {
            let mut nt = [0u32; 3];
            for k in 0..3 {
                let key = (t[k], ut[k]);
                let id = *key_to_new.entry(key).or_insert_with(|| {
                    source.push(t[k]);
                    uvs.push(self.uvs[ut[k] as usize]);
                    (source.len() - 1) as u32
                });
                nt[k] = id;
            }
            triangles.push(nt);
        }
        let positions = source.iter().map(|&i| self.positions[i as usize]).collect();
        let normals = if self.normals.is_empty() {
            Vec::new()
        } else {
            source.iter().map(|&i| self.normals[i as usize]).collect()
        };
        let uv_triangles = triangles.clone();
        (TriMesh { positions, triangles, normals, uvs, uv_triangles }, source)
    }
}

/// Area-weighted vertex normals (unit length; zero-area neighbourhoods give +Z).
pub fn vertex_normals(positions: &[[f32; 3]], triangles: &[[u32; 3]]) -> Vec<[f32; 3]> {
    let mut acc = vec![[0.0f64; 3]; positions.len()];
    for t in triangles {
        let a = positions[t[0] as usize];
        let b = positions[t[1] as usize];
        let c = positions[t[2] as usize];
        let e1 = [(b[0] - a[0]) as f64, (b[1] - a[1]) as f64, (b[2] - a[2]) as f64];
        let e2 = [(c[0] - a[0]) as f64, (c[1] - a[1]) as f64, (c[2] - a[2]) as f64];
        let n = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
        for &i in t {
            for k in 0..3 {
                acc[i as usize][k] += n[k];
            }
        }
    }
    acc.iter()
        .map(|n| {
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if l > 0.0 {
                [(n[0] / l) as f32, (n[1] / l) as f32, (n[2] / l) as f32]
            } else {
                [0.0, 0.0, 1.0]
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> TriMesh {
        // Two triangles in the z = 0 plane, facing +Z, with a UV seam on vertex 0.
        let mut m = TriMesh::new(
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2], [0, 2, 3]],
        );
        m.uvs = vec![[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0], [0.5, 0.5]];
        m.uv_triangles = vec![[0, 1, 2], [4, 2, 3]];
        m
    }

    #[test]
    fn normals_face_outwards() {
        let mut m = quad();
        m.compute_normals();
        for n in &m.normals {
            assert_eq!(*n, [0.0, 0.0, 1.0]);
        }
        m.validate().unwrap();
    }

    #[test]
    fn seam_split_duplicates_only_seam_vertices() {
        let m = quad();
        let (s, src) = m.split_uv_seams();
        assert_eq!(s.positions.len(), 5);
        assert_eq!(src, vec![0, 1, 2, 0, 3]);
        assert_eq!(s.uvs[3], [0.5, 0.5]);
        s.validate().unwrap();
    }

    #[test]
    fn validation_catches_bad_indices() {
        let mut m = quad();
        m.triangles[1][2] = 9;
        assert!(m.validate().is_err());
        let mut m = quad();
        m.uv_triangles.pop();
        assert!(m.validate().is_err());
        let b = quad().bounds().unwrap();
        assert_eq!(b, ([0.0, 0.0, 0.0], [1.0, 1.0, 0.0]));
    }
}
