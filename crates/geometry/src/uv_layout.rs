//! How well a UV layout serves a texture (issue 11 point 0): the share of the UV
//! square a part of the mesh covers, its texel density in texels/mm at a map size,
//! and its distortion.
//!
//! Per triangle, the map from the surface to UV is linear; its Jacobian `J` (UV units
//! per metre, in an orthonormal frame of the triangle's plane) has singular values
//! σ₁ ≥ σ₂. Then
//! * `√(σ₁σ₂)` is the triangle's linear texel density (texels per metre at a map side
//!   of 1), and its spread over the part, relative to the part's mean, is the **area
//!   distortion** (1 everywhere for a layout that gives every mm² the same texels);
//! * `σ₁/σ₂` is the **angle distortion** (1 for a conformal map: circles stay circles;
//!   2 means a texel is twice as long one way as the other on the skin).
//!
//! Statistics are area-weighted over the surface (a big triangle counts more than a
//! sliver), so they describe what a viewer of the skin sees.

/// UV statistics of a part of a mesh (see the module documentation).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct UvStats {
    /// Triangles in the part with a usable UV triangle.
    pub triangles: usize,
    /// Surface area of those triangles (mm²).
    pub surface_mm2: f64,
    /// Share of the unit UV square their UV triangles cover (overlaps counted each time).
    pub area_fraction: f64,
    /// Mean linear density, `√(area_fraction / surface)`, in texels/mm at a map side of 1.
    pub density_per_mm: f64,
    /// Area-weighted 10th and 90th percentiles of each triangle's density over the mean.
    pub density_p10: f64,
    pub density_p90: f64,
    /// Area-weighted mean and 95th percentile of σ₁/σ₂.
    pub angle_mean: f64,
    pub angle_p95: f64,
    /// Triangles whose UV winding is opposite to the part's majority (folds or mirrored charts).
    pub flipped: usize,
}

impl UvStats {
    /// Mean texels per mm on the part for a square map of `size` texels a side.
    pub fn texels_per_mm(&self, size: u32) -> f64 {
        self.density_per_mm * size as f64
    }
}

/// Measures the triangles `t` with `keep[t]` of a mesh with `positions` in metres,
/// position triangles `triangles` and UV triangles `uv_triangles` into `uvs` (one UV
/// triangle per position triangle). Triangles of zero area in 3D or with an index out
/// of range are left out.
pub fn measure(
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    uvs: &[[f32; 2]],
    uv_triangles: &[[u32; 3]],
    keep: &[bool],
) -> UvStats {
    // (surface area m², density, angle distortion, signed UV area)
    let mut tris: Vec<(f64, f64, f64, f64)> = Vec::new();
    for (t, (pt, ut)) in triangles.iter().zip(uv_triangles).enumerate() {
        if !keep.get(t).copied().unwrap_or(false) {
            continue;
        }
        let (Some(p), Some(u)) = (
            pt.iter().map(|&i| positions.get(i as usize)).collect::<Option<Vec<_>>>(),
            ut.iter().map(|&i| uvs.get(i as usize)).collect::<Option<Vec<_>>>(),
        ) else {
            continue;
        };
        let e1 = [0, 1, 2].map(|a| (p[1][a] - p[0][a]) as f64);
        let e2 = [0, 1, 2].map(|a| (p[2][a] - p[0][a]) as f64);
        let l1 = (e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]).sqrt();
        let c = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
        let twice_area = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
        if l1 <= 0.0 || twice_area <= 1e-18 {
            continue;
        }
        // The triangle in its own plane: e1 along x, e2 = (bx, by).
        let bx = (e1[0] * e2[0] + e1[1] * e2[1] + e1[2] * e2[2]) / l1;
        let by = twice_area / l1;
        let u1 = [(u[1][0] - u[0][0]) as f64, (u[1][1] - u[0][1]) as f64];
        let u2 = [(u[2][0] - u[0][0]) as f64, (u[2][1] - u[0][1]) as f64];
        // J · [[l1, bx], [0, by]] = [u1 u2]  →  J = [u1 u2] · inverse.
        let inv = [[1.0 / l1, -bx / (l1 * by)], [0.0, 1.0 / by]];
        let j = [
            [u1[0] * inv[0][0], u1[0] * inv[0][1] + u2[0] * inv[1][1]],
            [u1[1] * inv[0][0], u1[1] * inv[0][1] + u2[1] * inv[1][1]],
        ];
        let (s1, s2) = singular_values_2x2(j);
        let signed_uv = 0.5 * (u1[0] * u2[1] - u1[1] * u2[0]);
        let angle = if s2 > 0.0 { s1 / s2 } else { f64::INFINITY };
        tris.push((0.5 * twice_area, (s1 * s2).sqrt(), angle, signed_uv));
    }
    let surface: f64 = tris.iter().map(|t| t.0).sum();
    if tris.is_empty() || surface <= 0.0 {
        return UvStats::default();
    }
    let uv_area: f64 = tris.iter().map(|t| t.3.abs()).sum();
    let positive = tris.iter().filter(|t| t.3 > 0.0).count();
    let flipped = positive.min(tris.len() - positive);
    let density_m = (uv_area / surface).sqrt();
    let rel: Vec<(f64, f64)> = tris.iter().map(|t| (t.1 / density_m, t.0)).collect();
    let ang: Vec<(f64, f64)> = tris.iter().map(|t| (t.2, t.0)).collect();
    let angle_mean = ang.iter().filter(|a| a.0.is_finite()).map(|a| a.0 * a.1).sum::<f64>()
        / ang.iter().filter(|a| a.0.is_finite()).map(|a| a.1).sum::<f64>().max(f64::MIN_POSITIVE);
    UvStats {
        triangles: tris.len(),
        surface_mm2: surface * 1e6,
        area_fraction: uv_area,
        density_per_mm: density_m / 1e3,
        density_p10: weighted_quantile(&rel, 0.1),
        density_p90: weighted_quantile(&rel, 0.9),
        angle_mean,
        angle_p95: weighted_quantile(&ang, 0.95),
        flipped,
    }
}

/// Singular values (σ₁ ≥ σ₂ ≥ 0) of a 2×2 matrix, closed form.
fn singular_values_2x2(m: [[f64; 2]; 2]) -> (f64, f64) {
    let (a, b, c, d) = (m[0][0], m[0][1], m[1][0], m[1][1]);
    let s = a * a + b * b + c * c + d * d;
    let det = (a * d - b * c).abs();
    let root = (s * s - 4.0 * det * det).max(0.0).sqrt();
    (((s + root) / 2.0).sqrt(), ((s - root).max(0.0) / 2.0).sqrt())
}

/// The `q` quantile of `(value, weight)` pairs by weight.
fn weighted_quantile(v: &[(f64, f64)], q: f64) -> f64 {
    let mut v: Vec<(f64, f64)> = v.iter().copied().filter(|x| !x.0.is_nan()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = v.iter().map(|x| x.1).sum();
    let mut acc = 0.0;
    for &(x, w) in &v {
        acc += w;
        if acc >= q * total {
            return x;
        }
    }
    v[v.len() - 1].0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 10 cm square of two triangles in the plane z = 0, its UVs `uv(x, y)`.
    fn square(uv: impl Fn(f32, f32) -> [f32; 2]) -> UvStats {
        let p = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 0.1, 0.0], [0.0, 0.1, 0.0]];
        let uvs: Vec<[f32; 2]> = p.iter().map(|q: &[f32; 3]| uv(q[0], q[1])).collect();
        let t = [[0u32, 1, 2], [0, 2, 3]];
        measure(&p, &t, &uvs, &t, &[true, true])
    }

    #[test]
    fn a_uniform_conformal_map_has_no_distortion() {
        // [0, 0.1] m → [0, 0.5] UV: a quarter of the square, 0.5 / 100 mm per side.
        let s = square(|x, y| [x * 5.0, y * 5.0]);
        assert_eq!(s.triangles, 2);
        assert!((s.surface_mm2 - 1e4).abs() < 1e-3);
        assert!((s.area_fraction - 0.25).abs() < 1e-6);
        assert!((s.texels_per_mm(2048) - 10.24).abs() < 1e-4, "{}", s.texels_per_mm(2048));
        assert!((s.angle_mean - 1.0).abs() < 1e-6 && (s.angle_p95 - 1.0).abs() < 1e-6);
        assert!((s.density_p10 - 1.0).abs() < 1e-6 && (s.density_p90 - 1.0).abs() < 1e-6);
        assert_eq!(s.flipped, 0);
    }

    #[test]
    fn stretch_and_folds_are_measured() {
        // Twice as many texels along u as along v: angle distortion 2.
        let s = square(|x, y| [x * 8.0, y * 4.0]);
        assert!((s.angle_mean - 2.0).abs() < 1e-6, "{s:?}");
        // A mirrored chart is not flipped on its own (all triangles agree) ...
        assert_eq!(square(|x, y| [1.0 - x * 5.0, y * 5.0]).flipped, 0);
        // ... but one triangle folded over its neighbour is.
        let p = [[0.0f32, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 0.1, 0.0], [0.0, 0.1, 0.0]];
        let uvs = [[0.0f32, 0.0], [0.5, 0.0], [0.5, 0.5], [0.6, 0.4]];
        let t = [[0u32, 1, 2], [0, 2, 3]];
        assert_eq!(measure(&p, &t, &uvs, &t, &[true, true]).flipped, 1);
        // Uneven density: one triangle with 3× the UV area of the other, √3 the density.
        let uvs = [[0.0f32, 0.0], [0.5, 0.0], [0.5, 0.5], [-0.5, 1.0]];
        let s = measure(&p, &t, &uvs, &t, &[true, true]);
        assert!((s.density_p90 / s.density_p10 - 3f64.sqrt()).abs() < 1e-6, "{s:?}");
        // Nothing kept: zeros, no panic.
        assert_eq!(measure(&p, &t, &uvs, &t, &[false, false]).triangles, 0);
    }
}
