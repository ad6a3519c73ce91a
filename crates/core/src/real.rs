//! The floating-point scalar of hifihead's generic numeric code.
//!
//! Differentiable and network code is written once, generic over [`Real`], and
//! instantiated twice: `f32` is the production type (speed, memory), `f64` the type of
//! the finite-difference tests that check the hand-written gradients (in `f32` a
//! central difference has too few digits to check anything). The renderer
//! (`hifihead-render`), the network kernels of `hifihead-face` and the SH basis
//! ([`crate::sh`]) all use this one trait.

use std::fmt::Debug;
use std::iter::Sum;

use num_traits::{Float, NumAssign};

/// A floating-point scalar: implemented for `f32` and `f64` (and nothing else).
///
/// Besides [`Float`] arithmetic it converts constants: [`Real::c`] writes an `f64`
/// literal in the type (rounded once, so `T::c(a * b)` is the product rounded to `T`),
/// [`Real::f64`] reads a value back for reporting and mixed-precision sums.
pub trait Real: Float + NumAssign + Sum + Default + Debug + Send + Sync + 'static {
    /// The value of an `f64` constant in this type (rounded to nearest).
    fn c(v: f64) -> Self;
    /// This value as `f64` (exact).
    fn f64(self) -> f64;
}

impl Real for f32 {
    #[inline(always)]
    fn c(v: f64) -> Self {
        v as f32
    }
    #[inline(always)]
    fn f64(self) -> f64 {
        self as f64
    }
}

impl Real for f64 {
    #[inline(always)]
    fn c(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn f64(self) -> f64 {
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn third<T: Real>() -> T {
        T::one() / T::c(3.0)
    }

    #[test]
    fn constants_round_trip() {
        assert_eq!(f32::c(0.1), 0.1f32);
        assert_eq!(f64::c(0.1), 0.1f64);
        assert_eq!(0.25f32.f64(), 0.25);
        assert!((third::<f32>().f64() - 1.0 / 3.0).abs() < 1e-7);
        assert_eq!(third::<f64>(), 1.0 / 3.0);
    }
}
