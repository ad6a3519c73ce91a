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

use std::f64::consts::PI;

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
#[inline]
pub fn basis(n: [f64; 3]) -> [f64; 9] {
    let [x, y, z] = n;
    [C0, C1 * y, C1 * z, C1 * x, C2 * x * y, C2 * y * z, C3 * (3.0 * z * z - 1.0), C2 * x * z, C4 * (x * x - y * y)]
}

/// The Lambertian transfer per band, `A_l / π`.
pub const LAMBERT_BAND: [f64; 3] = [1.0, 2.0 / 3.0, 0.25];

/// `(A_l / π) · Y_k(n)`: radiance of unit albedo is `Σ_k L_k · lambert_basis(n)[k]`.
#[inline]
pub fn lambert_basis(n: [f64; 3]) -> [f64; 9] {
    let y = basis(n);
    let band = [0, 1, 1, 1, 2, 2, 2, 2, 2];
    let mut out = [0.0; 9];
    for k in 0..9 {
        out[k] = y[k] * LAMBERT_BAND[band[k]];
    }
    out
}

/// Gradient of [`lambert_basis`] with respect to the (unnormalised-input-agnostic) unit
/// direction components: `d[k][j] = ∂ lambert_basis(n)[k] / ∂ n_j`.
pub fn lambert_basis_grad(n: [f64; 3]) -> [[f64; 3]; 9] {
    let [x, y, z] = n;
    let a1 = LAMBERT_BAND[1];
    let a2 = LAMBERT_BAND[2];
    [
        [0.0, 0.0, 0.0],
        [0.0, a1 * C1, 0.0],
        [0.0, 0.0, a1 * C1],
        [a1 * C1, 0.0, 0.0],
        [a2 * C2 * y, a2 * C2 * x, 0.0],
        [0.0, a2 * C2 * z, a2 * C2 * y],
        [0.0, 0.0, a2 * C3 * 6.0 * z],
        [a2 * C2 * z, 0.0, a2 * C2 * x],
        [a2 * C4 * 2.0 * x, -a2 * C4 * 2.0 * y, 0.0],
    ]
}

/// Shading of one channel: `Σ_k coeffs[k] · lambert_basis(n)[k]`.
#[inline]
pub fn shade(coeffs: &[f64; 9], n: [f64; 3]) -> f64 {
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
    fn gradient_matches_finite_differences() {
        let n = [0.3, -0.5, 0.81];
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
