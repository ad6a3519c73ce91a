//! The element-wise and reshaping ops of the detail networks, each with its backward
//! (the convolutions, with their input and weight gradients, are `hifihead_face::nn`'s).
//! Tensors are one sample, `c × h × w` ([`Tensor`]); generic over [`Real`] so the
//! `f64` instance is checked against finite differences.

use hifihead_face::nn::{Real, Tensor};

/// The negative slope of the leaky ReLU (pix2pix's 0.2).
pub const LEAK: f64 = 0.2;

/// `y = x` for `x > 0`, else `LEAK · x`, in place.
pub fn lrelu<T: Real>(x: &mut Tensor<T>) {
    let s = T::c(LEAK);
    for v in &mut x.data {
        if *v < T::zero() {
            *v *= s;
        }
    }
}

/// The backward of [`lrelu`] from its output `y` (`y > 0` exactly where `x > 0`, the
/// slope being positive): `dx = dy` where `y > 0`, else `LEAK · dy`; in place on `dy`.
pub fn lrelu_backward<T: Real>(dy: &mut Tensor<T>, y: &Tensor<T>) {
    let s = T::c(LEAK);
    for (d, &v) in dy.data.iter_mut().zip(&y.data) {
        if v <= T::zero() {
            *d *= s;
        }
    }
}

/// Depth-to-space by 2: `(4c, h, w) → (c, 2h, 2w)`,
/// `y[c][2i + a][2j + b] = x[4c + 2a + b][i][j]`. After a 1×1 convolution this is a
/// transposed 2×2 stride-2 convolution (the decoder's upsampling).
pub fn pixel_shuffle<T: Real>(x: &Tensor<T>) -> Tensor<T> {
    let c = x.c / 4;
    let (h, w) = (x.h, x.w);
    let mut y = Tensor::zeros(c, 2 * h, 2 * w);
    for ci in 0..c {
        for a in 0..2 {
            for b in 0..2 {
                let src = &x.data[(4 * ci + 2 * a + b) * h * w..][..h * w];
                for i in 0..h {
                    let row = &mut y.data[(ci * 2 * h + 2 * i + a) * 2 * w..][..2 * w];
                    for (j, &v) in src[i * w..(i + 1) * w].iter().enumerate() {
                        row[2 * j + b] = v;
                    }
                }
            }
        }
    }
    y
}

/// The adjoint (and inverse) of [`pixel_shuffle`]: space-to-depth by 2.
pub fn pixel_unshuffle<T: Real>(y: &Tensor<T>) -> Tensor<T> {
    let (c, h, w) = (y.c, y.h / 2, y.w / 2);
    let mut x = Tensor::zeros(4 * c, h, w);
    for ci in 0..c {
        for a in 0..2 {
            for b in 0..2 {
                let dst = &mut x.data[(4 * ci + 2 * a + b) * h * w..][..h * w];
                for i in 0..h {
                    let row = &y.data[(ci * 2 * h + 2 * i + a) * 2 * w..][..2 * w];
                    for j in 0..w {
                        dst[i * w + j] = row[2 * j + b];
                    }
                }
            }
        }
    }
    x
}

/// `a += b` (same dims).
pub fn add_assign<T: Real>(a: &mut Tensor<T>, b: &Tensor<T>) {
    for (x, &y) in a.data.iter_mut().zip(&b.data) {
        *x += y;
    }
}

/// The channels of `a` then those of `b` (same `h × w`).
pub fn concat<T: Real>(a: &Tensor<T>, b: &Tensor<T>) -> Tensor<T> {
    let mut data = Vec::with_capacity(a.len() + b.len());
    data.extend_from_slice(&a.data);
    data.extend_from_slice(&b.data);
    Tensor { c: a.c + b.c, h: a.h, w: a.w, data }
}

/// Channels `c0..c0 + n` of `x`.
pub fn channels<T: Real>(x: &Tensor<T>, c0: usize, n: usize) -> Tensor<T> {
    let p = x.h * x.w;
    Tensor { c: n, h: x.h, w: x.w, data: x.data[c0 * p..(c0 + n) * p].to_vec() }
}

/// Area downsampling by an integer factor `f` (the loss mask at the discriminator's
/// patch resolution); `h` and `w` are cut to multiples of `f`.
pub fn downsample_mean<T: Real>(x: &Tensor<T>, f: usize) -> Tensor<T> {
    let (h, w) = (x.h / f, x.w / f);
    let mut y = Tensor::zeros(x.c, h, w);
    let inv = T::c(1.0 / (f * f) as f64);
    for ci in 0..x.c {
        for i in 0..h {
            for j in 0..w {
                let mut s = T::zero();
                for a in 0..f {
                    for b in 0..f {
                        s += x.data[(ci * x.h + i * f + a) * x.w + j * f + b];
                    }
                }
                y.data[(ci * h + i) * w + j] = s * inv;
            }
        }
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(c: usize, h: usize, w: usize, seed: usize) -> Tensor<f64> {
        Tensor { c, h, w, data: (0..c * h * w).map(|i| (((i + seed) * 7919) % 1000) as f64 * 1e-3 - 0.5).collect() }
    }

    #[test]
    fn pixel_shuffle_is_a_permutation_and_unshuffle_its_adjoint() {
        let x = t(8, 3, 5, 1);
        let y = pixel_shuffle(&x);
        assert_eq!(y.dims(), (2, 6, 10));
        // y[1][2·2 + 1][2·3 + 0] = x[4 + 2 + 0][2][3]
        assert_eq!(y.data[(6 + 5) * 10 + 6], x.data[(6 * 3 + 2) * 5 + 3]);
        assert_eq!(pixel_unshuffle(&y), x);
        // Adjoint: <shuffle(x), r> = <x, unshuffle(r)> (a permutation's adjoint is its inverse).
        let r = t(2, 6, 10, 5);
        let lhs: f64 = y.data.iter().zip(&r.data).map(|(a, b)| a * b).sum();
        let rhs: f64 = x.data.iter().zip(&pixel_unshuffle(&r).data).map(|(a, b)| a * b).sum();
        assert!((lhs - rhs).abs() < 1e-12);
    }

    #[test]
    fn lrelu_backward_matches_finite_differences() {
        // L = Σ r ⊙ lrelu(x); ∂L/∂x = r · (1 or LEAK), the central difference of a
        // piecewise-linear function away from its kink (|x| ≥ 1e-3 ≫ ε here).
        let mut x = t(2, 4, 4, 3);
        x.data.iter_mut().for_each(|v| {
            if v.abs() < 1e-3 {
                *v = 0.01
            }
        });
        let r = t(2, 4, 4, 9);
        let loss = |x: &Tensor<f64>| {
            let mut y = x.clone();
            lrelu(&mut y);
            y.data.iter().zip(&r.data).map(|(a, b)| a * b).sum::<f64>()
        };
        let mut y = x.clone();
        lrelu(&mut y);
        let mut g = r.clone();
        lrelu_backward(&mut g, &y);
        let eps = 1e-6;
        for i in 0..x.len() {
            let mut xp = x.clone();
            xp.data[i] += eps;
            let mut xm = x.clone();
            xm.data[i] -= eps;
            let fd = (loss(&xp) - loss(&xm)) / (2.0 * eps);
            assert!((fd - g.data[i]).abs() < 1e-8, "{i}: {fd} vs {}", g.data[i]);
        }
    }

    #[test]
    fn concat_channels_and_downsample() {
        let a = t(1, 2, 2, 0);
        let b = t(2, 2, 2, 4);
        let c = concat(&a, &b);
        assert_eq!(channels(&c, 1, 2), b);
        let m = Tensor { c: 1, h: 2, w: 4, data: vec![1.0f64, 3.0, 0.0, 0.0, 1.0, 3.0, 4.0, 4.0] };
        assert_eq!(downsample_mean(&m, 2).data, vec![2.0, 2.0]);
    }
}
