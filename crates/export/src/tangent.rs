//! Per-vertex tangents for normal mapping (glTF `TANGENT`, xyz + handedness w), in the
//! **MikkTSpace** convention: the tangent frame that Blender, Unity, Unreal and the glTF
//! sample viewer bake normal maps in and read them with, computed by the `mikktspace`
//! crate (a port of Morten S. Mikkelsen's reference implementation).
//!
//! MikkTSpace works in the OpenGL UV convention (v up). Our UVs are glTF's (v = 0 at the
//! top row), so the algorithm is fed `(u, 1 − v)`: its bitangent `sign · cross(n, t)`
//! then points to the *top* of the texture, which is glTF's (and our normal maps')
//! +Y (`Material::normal_texture`: +X along +u, +Y towards the top of the image). The
//! tangent follows ∂P/∂u, orthogonalised against the vertex normal.
//!
//! MikkTSpace gives one tangent per triangle corner; this writer stores one per vertex
//! (the per-vertex layout, one UV per vertex as after `TriMesh::split_uv_seams`), so a
//! vertex takes the sum of its corners' tangents, re-orthogonalised and normalised (the
//! corners agree except where the algorithm would split the vertex, e.g. a mirrored
//! UV seam without a UV split). Vertices without a usable UV gradient get an arbitrary
//! unit tangent perpendicular to the normal and w = 1.

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// A unit vector perpendicular to unit `n`.
fn any_perpendicular(n: [f64; 3]) -> [f64; 3] {
    let axis = if n[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
    let t = cross(axis, n);
    let l = norm(t);
    if l > 0.0 {
        [t[0] / l, t[1] / l, t[2] / l]
    } else {
        [1.0, 0.0, 0.0]
    }
}

/// The triangles of a per-vertex mesh as MikkTSpace sees them (invalid triangles are
/// left out), collecting the per-corner tangents it hands back.
struct Mikk<'a> {
    positions: &'a [[f32; 3]],
    normals: &'a [[f32; 3]],
    uvs: &'a [[f32; 2]],
    triangles: Vec<[u32; 3]>,
    /// Per vertex: Σ corner tangents and Σ corner handedness.
    tangent_sum: Vec<[f64; 3]>,
    sign_sum: Vec<f64>,
}

impl mikktspace::Geometry for Mikk<'_> {
    fn num_faces(&self) -> usize {
        self.triangles.len()
    }
    fn num_vertices_of_face(&self, _face: usize) -> usize {
        3
    }
    fn position(&self, face: usize, vert: usize) -> [f32; 3] {
        self.positions[self.triangles[face][vert] as usize]
    }
    fn normal(&self, face: usize, vert: usize) -> [f32; 3] {
        let i = self.triangles[face][vert] as usize;
        self.normals.get(i).copied().unwrap_or([0.0, 0.0, 1.0])
    }
    fn tex_coord(&self, face: usize, vert: usize) -> [f32; 2] {
        let uv = self.uvs[self.triangles[face][vert] as usize];
        [uv[0], 1.0 - uv[1]]
    }
    fn set_tangent_encoded(&mut self, tangent: [f32; 4], face: usize, vert: usize) {
        let i = self.triangles[face][vert] as usize;
        if tangent.iter().all(|v| v.is_finite()) {
            for k in 0..3 {
                self.tangent_sum[i][k] += tangent[k] as f64;
            }
            self.sign_sum[i] += tangent[3] as f64;
        }
    }
}

/// Unit tangents with handedness for `positions`/`normals`/`uvs` (all per vertex) and
/// `triangles`. Normals must be unit length; indices must be valid.
pub fn vertex_tangents(
    positions: &[[f32; 3]],
    normals: &[[f32; 3]],
    uvs: &[[f32; 2]],
    triangles: &[[u32; 3]],
) -> Vec<[f32; 4]> {
    let n = positions.len();
    let valid = |t: &&[u32; 3]| t.iter().all(|&i| (i as usize) < n && (i as usize) < uvs.len());
    let mut mikk = Mikk {
        positions,
        normals,
        uvs,
        triangles: triangles.iter().filter(valid).copied().collect(),
        tangent_sum: vec![[0.0; 3]; n],
        sign_sum: vec![0.0; n],
    };
    if !mikk.triangles.is_empty() {
        // `false` means no triangle was usable: every vertex then takes the fallback.
        let _ = mikktspace::generate_tangents(&mut mikk);
    }
    let (tan, sign) = (mikk.tangent_sum, mikk.sign_sum);
    // A vertex has a UV gradient when one of its triangles has a non-zero UV area
    // (MikkTSpace still hands such vertices a made-up frame; ours is the documented one).
    let mut usable = vec![false; n];
    for t in &mikk.triangles {
        let [a, b, c] = t.map(|i| uvs[i as usize]);
        let det = (b[0] - a[0]) as f64 * (c[1] - a[1]) as f64 - (c[0] - a[0]) as f64 * (b[1] - a[1]) as f64;
        if det.abs() > 1e-20 && det.is_finite() {
            for &i in t {
                usable[i as usize] = true;
            }
        }
    }
    (0..n)
        .map(|i| {
            let nr = normals.get(i).copied().unwrap_or([0.0, 0.0, 1.0]);
            let mut nv = [nr[0] as f64, nr[1] as f64, nr[2] as f64];
            let nl = norm(nv);
            nv = if nl > 0.0 && nl.is_finite() { [nv[0] / nl, nv[1] / nl, nv[2] / nl] } else { [0.0, 0.0, 1.0] };
            let t = tan[i];
            let d = dot(nv, t);
            let o = [t[0] - nv[0] * d, t[1] - nv[1] * d, t[2] - nv[2] * d];
            let l = norm(o);
            let (tu, w) = if usable[i] && l > 1e-12 && l.is_finite() {
                let tu = [o[0] / l, o[1] / l, o[2] / l];
                (tu, if sign[i] < 0.0 { -1.0 } else { 1.0 })
            } else {
                (any_perpendicular(nv), 1.0)
            };
            [tu[0] as f32, tu[1] as f32, tu[2] as f32, w as f32]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plane_tangent_follows_u_and_bitangent_points_up_the_image() {
        // A quad in z = 0 facing +Z; u grows with x, v (glTF, 0 at top) grows with −y.
        let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]];
        let n = [[0.0, 0.0, 1.0]; 4];
        let uv = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
        let t = vertex_tangents(&p, &n, &uv, &[[0, 1, 2], [0, 2, 3]]);
        for ti in &t {
            assert!((ti[0] - 1.0).abs() < 1e-6 && ti[1].abs() < 1e-6 && ti[2].abs() < 1e-6, "{ti:?}");
            // cross(n, t) = +Y = towards the image top: w = +1.
            assert_eq!(ti[3], 1.0);
        }
        // Mirrored UVs (u grows with −x) flip the tangent, and the handedness stays
        // consistent with the bitangent: cross(n, −X) = −Y, but up is +Y: w = −1.
        let uvm = [[1.0, 1.0], [0.0, 1.0], [0.0, 0.0], [1.0, 0.0]];
        let t = vertex_tangents(&p, &n, &uvm, &[[0, 1, 2], [0, 2, 3]]);
        assert!((t[0][0] + 1.0).abs() < 1e-6);
        assert_eq!(t[0][3], -1.0);
    }

    #[test]
    fn degenerate_uvs_give_unit_perpendicular_tangents() {
        let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let n = [[0.0, 0.0, 1.0]; 3];
        let uv = [[0.5, 0.5]; 3];
        for t in vertex_tangents(&p, &n, &uv, &[[0, 1, 2]]) {
            let l = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
            assert!((l - 1.0).abs() < 1e-6);
            assert!(t[2].abs() < 1e-6);
            assert_eq!(t[3], 1.0);
        }
    }

    #[test]
    fn sphere_tangents_are_unit_orthogonal_and_follow_u() {
        // A UV sphere (u around the equator, v = 0 at the north pole), split at its seam.
        let (rings, segs) = (12usize, 24usize);
        let mut p = Vec::new();
        let mut uv = Vec::new();
        for j in 0..=rings {
            let th = std::f32::consts::PI * j as f32 / rings as f32;
            for i in 0..=segs {
                let ph = 2.0 * std::f32::consts::PI * i as f32 / segs as f32;
                p.push([th.sin() * ph.cos(), th.cos(), -th.sin() * ph.sin()]);
                uv.push([i as f32 / segs as f32, j as f32 / rings as f32]);
            }
        }
        let mut tris = Vec::new();
        let row = (segs + 1) as u32;
        for j in 0..rings as u32 {
            for i in 0..segs as u32 {
                let a = j * row + i;
                tris.push([a, a + row, a + 1]);
                tris.push([a + 1, a + row, a + row + 1]);
            }
        }
        let n: Vec<[f32; 3]> = p.clone();
        let t = vertex_tangents(&p, &n, &uv, &tris);
        let mut checked = 0;
        for (i, ti) in t.iter().enumerate() {
            let (nv, tv) = (n[i], [ti[0], ti[1], ti[2]]);
            let l = (tv[0] * tv[0] + tv[1] * tv[1] + tv[2] * tv[2]).sqrt();
            assert!((l - 1.0).abs() < 1e-5, "vertex {i}: |t| = {l}");
            let d = nv[0] * tv[0] + nv[1] * tv[1] + nv[2] * tv[2];
            assert!(d.abs() < 1e-5, "vertex {i}: n·t = {d}");
            // Away from the poles: u grows with φ, so ∂P/∂u ∝ (−sin φ, 0, −cos φ), and the
            // bitangent (towards the image top = the north pole, +Y) gives w = +1.
            let (j, k) = (i / (segs + 1), i % (segs + 1));
            if (2..=rings - 2).contains(&j) {
                let ph = 2.0 * std::f32::consts::PI * k as f32 / segs as f32;
                let dpdu = [-ph.sin(), 0.0, -ph.cos()];
                let c = dpdu[0] * tv[0] + dpdu[1] * tv[1] + dpdu[2] * tv[2];
                assert!(c > 0.99, "vertex {i}: tangent {tv:?} vs dP/du {dpdu:?}");
                let b = [nv[1] * tv[2] - nv[2] * tv[1], nv[2] * tv[0] - nv[0] * tv[2], nv[0] * tv[1] - nv[1] * tv[0]];
                assert!(b[1] * ti[3] > 0.0, "vertex {i}: bitangent {b:?} w {}", ti[3]);
                checked += 1;
            }
        }
        assert!(checked > 100);
    }
}
