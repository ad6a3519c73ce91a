//! Second-order real spherical harmonics for Lambertian lighting.
//!
//! ## Normalisation (used everywhere in hifihead)
//!
//! `basis(n)` is the orthonormal real SH basis Y_lm on the unit sphere
//! (∫ Y_i Y_j dω = δ_ij), ordered (l, m) = (0,0), (1,−1), (1,0), (1,1), (2,−2), (2,−1),
//! (2,0), (2,1), (2,2), i.e. 1, y, z, x, xy, yz, 3z²−1, xz, x²−y² with constants
//! 0.282095, 0.488603, 1.092548, 0.315392, 0.546274.
//!
//! Lighting is 9 coefficients L_lm per colour channel (27 per view, the paper's
//! x_light): the SH projection of incident radiance. A Lambertian surface of albedo ρ
//! with normal n then has outgoing radiance
//!
//! `B(n) = ρ · Σ_k L_k · (A_l / π) · Y_k(n)` with `A_0 = π, A_1 = 2π/3, A_2 = π/4`
//! (Ramamoorthi & Hanrahan 2001).
//!
//! [`lambert_basis`] returns `(A_l / π) · Y_k(n)`, so shading is a dot product with the
//! coefficients. Uniform white radiance 1 from every direction is `L_00 = √(4π)`
//! ([`AMBIENT_L00`]) and shades every normal to exactly ρ.
//!
//! ## One implementation, any precision
//!
//! The basis, its Jacobian and its vector-Jacobian product are generic over
//! [`Real`]: the renderer shades and differentiates in `f32` (and `f64` in its
//! finite-difference tests) with these same functions; light constructors
//! ([`ambient`], [`directional`]) return `f64` coefficients.

use std::f64::consts::PI;

use crate::real::Real;

/// Number of coefficients per colour channel.
pub const SH_COEFFS: usize = 9;

/// L_00 of uniform unit radiance: shades any normal to the albedo.
pub const AMBIENT_L00: f64 = 3.544_907_701_811_032; // √(4π)

const C0: f64 = 0.282_094_791_773_878_14; // 1 / (2√π)
const C1: f64 = 0.488_602_511_902_919_9; // √(3 / 4π)
const C2: f64 = 1.092_548_430_592_079_2; // √(15 / 4π)
const C3: f64 = 0.315_391_565_252_520_05; // √(5 / 16π)
const C4: f64 = 0.546_274_215_296_039_6; // √(15 / 16π)

/// The orthonormal real SH basis at unit direction `n`.
#[inline(always)]
pub fn basis<T: Real>(n: [T; 3]) -> [T; 9] {
    let [x, y, z] = n;
    let c = T::c;
    [
        c(C0),
        c(C1) * y,
        c(C1) * z,
        c(C1) * x,
        c(C2) * x * y,
        c(C2) * y * z,
        c(C3) * (c(3.0) * z * z - T::one()),
        c(C2) * x * z,
        c(C4) * (x * x - y * y),
    ]
}

/// The Lambertian transfer per band, `A_l / π`.
pub const LAMBERT_BAND: [f64; 3] = [1.0, 2.0 / 3.0, 0.25];

const A1: f64 = LAMBERT_BAND[1];
const A2: f64 = LAMBERT_BAND[2];

/// `(A_l / π) · Y_k(n)`: radiance of unit albedo is `Σ_k L_k · lambert_basis(n)[k]`.
///
/// The band factor is folded into each constant in `f64` before the one rounding to
/// `T` (the renderer's per-pixel shading, so one multiply fewer per term).
#[inline(always)]
pub fn lambert_basis<T: Real>(n: [T; 3]) -> [T; 9] {
    let [x, y, z] = n;
    let c = T::c;
    [
        c(C0),
        c(A1 * C1) * y,
        c(A1 * C1) * z,
        c(A1 * C1) * x,
        c(A2 * C2) * x * y,
        c(A2 * C2) * y * z,
        c(A2 * C3) * (c(3.0) * z * z - T::one()),
        c(A2 * C2) * x * z,
        c(A2 * C4) * (x * x - y * y),
    ]
}

/// Jacobian of [`lambert_basis`] with respect to the components of `n` (taken as
/// independent: no renormalisation): `d[k][j] = ∂ lambert_basis(n)[k] / ∂ n_j`.
pub fn lambert_basis_grad<T: Real>(n: [T; 3]) -> [[T; 3]; 9] {
    let [x, y, z] = n;
    let c = T::c;
    let o = T::zero();
    let a1 = c(A1 * C1);
    let b2 = c(A2 * C2);
    let b3 = c(A2 * C3 * 6.0);
    let b4 = c(A2 * C4 * 2.0);
    [
        [o, o, o],
        [o, a1, o],
        [o, o, a1],
        [a1, o, o],
        [b2 * y, b2 * x, o],
        [o, b2 * z, b2 * y],
        [o, o, b3 * z],
        [b2 * z, o, b2 * x],
        [b4 * x, -b4 * y, o],
    ]
}

/// `Σ_k w_k ∂ lambert_basis(n)_k / ∂n` for weights `w`: the vector-Jacobian product of
/// [`lambert_basis_grad`] without forming the 9×3 matrix (the renderer's backward pass).
#[inline(always)]
pub fn lambert_basis_vjp<T: Real>(n: [T; 3], w: &[T; 9]) -> [T; 3] {
    let [x, y, z] = n;
    let c = T::c;
    let a1 = c(A1 * C1);
    let b2 = c(A2 * C2);
    let b3 = c(A2 * C3 * 6.0);
    let b4 = c(A2 * C4 * 2.0);
    [
        a1 * w[3] + b2 * (y * w[4] + z * w[7]) + b4 * x * w[8],
        a1 * w[1] + b2 * (x * w[4] + z * w[5]) - b4 * y * w[8],
        a1 * w[2] + b2 * (y * w[5] + x * w[7]) + b3 * z * w[6],
    ]
}

/// Shading of one channel: `Σ_k coeffs[k] · lambert_basis(n)[k]`.
#[inline]
pub fn shade<T: Real>(coeffs: &[T; 9], n: [T; 3]) -> T {
    let b = lambert_basis(n);
    (0..9).map(|k| coeffs[k] * b[k]).sum()
}

/// 27 coefficients of uniform white light of radiance `level`.
pub fn ambient(level: f64) -> [f64; 27] {
    let mut c = [0.0; 27];
    for ch in 0..3 {
        c[ch * 9] = AMBIENT_L00 * level;
    }
    c
}

/// SH coefficients of a distant light of power `e` concentrated in direction `dir`
/// (a delta): `L_k = e · Y_k(d)`. It shades a Lambertian surface to the band-limited
/// `ρ · e · max(0, n·d) / π`.
pub fn directional(dir: [f64; 3], e: f64) -> [f64; 9] {
    let l = (dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]).sqrt();
    let d = [dir[0] / l, dir[1] / l, dir[2] / l];
    // A delta light of power e: L_k = e · Y_k(d).
    let y = basis(d);
    let mut out = [0.0; 9];
    for k in 0..9 {
        out[k] = e * y[k];
    }
    out
}

/// π, re-exported for callers that convert irradiance and radiance.
pub const PI_F64: f64 = PI;

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere_samples(n: usize) -> Vec<[f64; 3]> {
        // Fibonacci sphere, equal-area.
        let golden = PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let phi = golden * i as f64;
                [r * phi.cos(), r * phi.sin(), z]
            })
            .collect()
    }

    #[test]
    fn basis_is_orthonormal() {
        let s = sphere_samples(20000);
        let w = 4.0 * PI / s.len() as f64;
        for i in 0..9 {
            for j in 0..9 {
                let v: f64 = s.iter().map(|&n| basis(n)[i] * basis(n)[j]).sum::<f64>() * w;
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((v - want).abs() < 2e-3, "<Y{i},Y{j}> = {v}");
            }
        }
    }

    #[test]
    fn ambient_shades_to_albedo() {
        let c = ambient(1.0);
        let mut ch = [0.0; 9];
        ch.copy_from_slice(&c[..9]);
        for n in sphere_samples(50) {
            assert!((shade(&ch, n) - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn directional_matches_clamped_cosine() {
        // The band-limited clamped cosine: at n = d, exact value Σ_l A_l/π · (2l+1)/(4π)
        // = (1 + 2 + 5/4)/(4π) · e; at n = −d it is (1 − 2 + 5/4)/(4π) · e.
        let d = [0.0, 0.0, 1.0];
        let c = directional(d, 1.0);
        let front = shade(&c, d);
        let back = shade(&c, [0.0, 0.0, -1.0]);
        assert!((front - 4.25 / (4.0 * PI)).abs() < 1e-12);
        assert!((back - 0.25 / (4.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn vjp_is_the_jacobian_transposed() {
        let n = [0.3f64, -0.5, 0.81];
        let g = lambert_basis_grad(n);
        for k in 0..9 {
            let mut w = [0.0; 9];
            w[k] = 1.0;
            let v = lambert_basis_vjp(n, &w);
            for j in 0..3 {
                assert!((v[j] - g[k][j]).abs() < 1e-15, "{k} {j}");
            }
        }
    }

    #[test]
    fn f32_agrees_with_f64() {
        let n = [0.3f64, -0.5, 0.81];
        let a = lambert_basis(n);
        let b = lambert_basis(n.map(|v| v as f32));
        for k in 0..9 {
            assert!((a[k] - b[k] as f64).abs() < 1e-6, "{k}: {} vs {}", a[k], b[k]);
        }
        // The band factors: lambert_basis = LAMBERT_BAND[l] · basis.
        let y = basis(n);
        let band = [0, 1, 1, 1, 2, 2, 2, 2, 2];
        for k in 0..9 {
            assert!((a[k] - LAMBERT_BAND[band[k]] * y[k]).abs() < 1e-15, "{k}");
        }
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let n = [0.3f64, -0.5, 0.81];
        let g = lambert_basis_grad(n);
        let h = 1e-6;
        for j in 0..3 {
            let mut a = n;
            let mut b = n;
            a[j] += h;
            b[j] -= h;
            let (fa, fb) = (lambert_basis(a), lambert_basis(b));
            for k in 0..9 {
                let fd = (fa[k] - fb[k]) / (2.0 * h);
                assert!((fd - g[k][j]).abs() < 1e-8);
            }
        }
    }
}
