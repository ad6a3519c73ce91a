//! Procedural meshes for tests, benchmarks and demos.

use hifihead_core::TriMesh;

/// A closed, head-like mesh (an ellipsoid ~15 × 20 × 18 cm with a nose, brow, eye
/// sockets and cheeks), centred at the origin of the head frame (+Y up, +Z out of the
/// face), counter-clockwise from outside, with UVs (a longitude seam at the back,
/// v = 0 at the top) and normals. It has `2 · n_lon · (n_lat − 1)` triangles
/// (`head_like(118, 150)` has 35,100).
pub fn head_like(n_lat: usize, n_lon: usize) -> TriMesh {
    let n_lat = n_lat.max(3);
    let n_lon = n_lon.max(3);
    let dir = |th: f64, ph: f64| [th.sin() * ph.sin(), th.cos(), th.sin() * ph.cos()];
    let bump = |d: [f64; 3], c: [f64; 3], s: f64| {
        let dd = (d[0] - c[0]).powi(2) + (d[1] - c[1]).powi(2) + (d[2] - c[2]).powi(2);
        (-dd / (2.0 * s * s)).exp()
    };
    let norm = |v: [f64; 3]| {
        let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        [v[0] / l, v[1] / l, v[2] / l]
    };
    let shape = |d: [f64; 3]| -> [f32; 3] {
        let mut r = 1.0;
        r += 0.22 * bump(d, norm([0.0, -0.05, 1.0]), 0.09); // nose
        r += 0.05 * bump(d, norm([0.0, 0.3, 1.0]), 0.25); // brow
        r -= 0.05 * bump(d, norm([0.33, 0.15, 1.0]), 0.12); // eye sockets
        r -= 0.05 * bump(d, norm([-0.33, 0.15, 1.0]), 0.12);
        r += 0.04 * bump(d, norm([0.0, -0.5, 1.0]), 0.12); // chin
        r += 0.03 * bump(d, norm([0.5, -0.2, 1.0]), 0.2); // cheeks
        r += 0.03 * bump(d, norm([-0.5, -0.2, 1.0]), 0.2);
        [(0.075 * r * d[0]) as f32, (0.10 * r * d[1]) as f32, (0.09 * r * d[2]) as f32]
    };
    let pi = std::f64::consts::PI;
    let mut positions = vec![shape([0.0, 1.0, 0.0])];
    for i in 1..n_lat {
        let th = pi * i as f64 / n_lat as f64;
        for j in 0..n_lon {
            // φ = 0 faces +Z; the seam (φ = ±π) is at the back.
            let ph = -pi + 2.0 * pi * (j as f64 + 0.5) / n_lon as f64;
            positions.push(shape(dir(th, ph)));
        }
    }
    positions.push(shape([0.0, -1.0, 0.0]));
    let bottom = (positions.len() - 1) as u32;
    let ring = |i: usize, j: usize| (1 + (i - 1) * n_lon + (j % n_lon)) as u32;
    // UV grid: (n_lat + 1) rows × (n_lon + 1) columns.
    let mut uvs = Vec::new();
    for i in 0..=n_lat {
        for j in 0..=n_lon {
            uvs.push([(j as f64 / n_lon as f64) as f32, (i as f64 / n_lat as f64) as f32]);
        }
    }
    let uvi = |i: usize, j: usize| (i * (n_lon + 1) + j) as u32;
    let mut triangles = Vec::new();
    let mut uv_triangles = Vec::new();
    for j in 0..n_lon {
        triangles.push([0, ring(1, j), ring(1, j + 1)]);
        uv_triangles.push([uvi(0, j), uvi(1, j), uvi(1, j + 1)]);
    }
    for i in 1..n_lat - 1 {
        for j in 0..n_lon {
            let (a, b, c, d) = (ring(i, j), ring(i, j + 1), ring(i + 1, j), ring(i + 1, j + 1));
            let (ua, ub, uc, ud) = (uvi(i, j), uvi(i, j + 1), uvi(i + 1, j), uvi(i + 1, j + 1));
            triangles.push([a, c, b]);
            uv_triangles.push([ua, uc, ub]);
            triangles.push([b, c, d]);
            uv_triangles.push([ub, uc, ud]);
        }
    }
    for j in 0..n_lon {
        triangles.push([ring(n_lat - 1, j), bottom, ring(n_lat - 1, j + 1)]);
        uv_triangles.push([uvi(n_lat - 1, j), uvi(n_lat, j), uvi(n_lat - 1, j + 1)]);
    }
    let mut m = TriMesh { positions, triangles, normals: Vec::new(), uvs, uv_triangles };
    m.compute_normals();
    m
}

#[cfg(test)]
mod tests {
    #[test]
    fn head_like_is_closed_and_outward() {
        let m = super::head_like(118, 150);
        assert_eq!(m.triangle_count(), 35_100);
        m.validate().unwrap();
        // Normals point away from the centre.
        for (p, n) in m.positions.iter().zip(&m.normals) {
            assert!(p[0] * n[0] + p[1] * n[1] + p[2] * n[2] > 0.0);
        }
        // Closed: every edge is shared by exactly two triangles, once in each direction.
        let mut e = std::collections::HashMap::new();
        for t in &m.triangles {
            for k in 0..3 {
                *e.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
            }
        }
        for (&(a, b), &c) in &e {
            assert_eq!(c, 1);
            assert_eq!(e.get(&(b, a)), Some(&1));
        }
    }
}
