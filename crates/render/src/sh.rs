//! `hifihead_core::sh::lambert_basis` and its gradient in any [`Real`] (the core
//! version is `f64` only); same normalisation, checked against core in the tests.

use crate::real::Real;

const C0: f64 = 0.282_094_791_773_878_14;
const C1: f64 = 0.488_602_511_902_919_9;
const C2: f64 = 1.092_548_430_592_079_2;
const C3: f64 = 0.315_391_565_252_520_05;
const C4: f64 = 0.546_274_215_296_039_6;
const A1: f64 = 2.0 / 3.0;
const A2: f64 = 0.25;

/// `(A_l/π) · Y_k(n)` for the 9 coefficients (see `hifihead_core::sh`).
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

/// `Σ_k w_k ∂ lambert_basis(n)_k / ∂n` for weights `w` (the vector-Jacobian product).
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_core() {
        let n = [0.3f64, -0.5, 0.81];
        let a = lambert_basis(n);
        let b = hifihead_core::sh::lambert_basis(n);
        for k in 0..9 {
            assert!((a[k] - b[k]).abs() < 1e-15);
        }
        let g = hifihead_core::sh::lambert_basis_grad(n);
        for k in 0..9 {
            let mut w = [0.0; 9];
            w[k] = 1.0;
            let v = lambert_basis_vjp(n, &w);
            for j in 0..3 {
                assert!((v[j] - g[k][j]).abs() < 1e-15, "{k} {j}");
            }
        }
    }
}
