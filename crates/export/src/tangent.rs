//! Per-vertex tangents for normal mapping (glTF `TANGENT`, xyz + handedness w).
//!
//! Not the full MikkTSpace algorithm, but the same idea in its simplest form: for each
//! triangle the derivatives ∂P/∂u and ∂P/∂v are solved from its two edges and UV deltas
//! and accumulated, unnormalised (so larger triangles weigh more), on its three
//! vertices; each vertex tangent is then made orthogonal to the normal (Gram–Schmidt)
//! and normalised. glTF's bitangent is `cross(normal, tangent.xyz) * w` and points to
//! the *top* of the texture, i.e. towards decreasing v in our (glTF) UVs, so
//! `w = sign(dot(cross(n, t), −∂P/∂v))`. Vertices without a usable UV gradient get an
//! arbitrary unit tangent perpendicular to the normal and w = 1. Expects the per-vertex
//! layout (one UV per vertex, as after `TriMesh::split_uv_seams`).

fn sub(a: [f32; 3], b: [f32; 3]) -> [f64; 3] {
    [(a[0] - b[0]) as f64, (a[1] - b[1]) as f64, (a[2] - b[2]) as f64]
}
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

/// Unit tangents with handedness for `positions`/`normals`/`uvs` (all per vertex) and
/// `triangles`. Normals must be unit length; indices must be valid.
pub fn vertex_tangents(
    positions: &[[f32; 3]],
    normals: &[[f32; 3]],
    uvs: &[[f32; 2]],
    triangles: &[[u32; 3]],
) -> Vec<[f32; 4]> {
    let n = positions.len();
    let mut tan = vec![[0.0f64; 3]; n];
    let mut bit = vec![[0.0f64; 3]; n];
    for t in triangles {
        let [a, b, c] = [t[0] as usize, t[1] as usize, t[2] as usize];
        if a >= n || b >= n || c >= n || a >= uvs.len() || b >= uvs.len() || c >= uvs.len() {
            continue;
        }
        let e1 = sub(positions[b], positions[a]);
        let e2 = sub(positions[c], positions[a]);
        let du1 = (uvs[b][0] - uvs[a][0]) as f64;
        let dv1 = (uvs[b][1] - uvs[a][1]) as f64;
        let du2 = (uvs[c][0] - uvs[a][0]) as f64;
        let dv2 = (uvs[c][1] - uvs[a][1]) as f64;
        let det = du1 * dv2 - du2 * dv1;
        if det.abs() < 1e-20 || !det.is_finite() {
            continue;
        }
        // Area weighting: scale by |det| so that dP/du is multiplied by the UV area.
        let s = det.signum();
        let dpdu = [(e1[0] * dv2 - e2[0] * dv1) * s, (e1[1] * dv2 - e2[1] * dv1) * s, (e1[2] * dv2 - e2[2] * dv1) * s];
        let dpdv = [(e2[0] * du1 - e1[0] * du2) * s, (e2[1] * du1 - e1[1] * du2) * s, (e2[2] * du1 - e1[2] * du2) * s];
        for &i in &[a, b, c] {
            for k in 0..3 {
                tan[i][k] += dpdu[k];
                bit[i][k] += dpdv[k];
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
            let (tu, w) = if l > 1e-12 && l.is_finite() {
                let tu = [o[0] / l, o[1] / l, o[2] / l];
                let up = [-bit[i][0], -bit[i][1], -bit[i][2]];
                let w = if dot(cross(nv, tu), up) < 0.0 { -1.0 } else { 1.0 };
                (tu, w)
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
}
