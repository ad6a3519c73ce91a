//! The descriptor network's own ops and the input-gradients (backward) of every op
//! it uses. The forward kernels it shares with the face detector — tensors, the GEMM,
//! im2col, convolution, ReLU, pooling — are in [`crate::nn`]; this module adds col2im
//! and the convolution's backward, dlib's `affine_`, `add_prev` (zero-padded add) and
//! `fc_no_bias`, and the adjoint of each.
//!
//! Tensors are one sample, channel-major `c × h × w` ([`Tensor`]); everything is
//! generic over [`Real`] (`f32` runs, `f64` checks against finite differences).

use crate::nn::{matmul, Conv, Real, Tensor, Threads, Window};

/// col2im: the adjoint of [`crate::nn::im2col`] over all output rows (scatter-add into `dx`).
pub fn col2im<T: Real>(col: &[T], win: &Window, ho: usize, wo: usize, dx: &mut Tensor<T>) {
    let n = ho * wo;
    let (h, w) = (dx.h as isize, dx.w as isize);
    let (xh, xw) = (dx.h, dx.w);
    for ci in 0..dx.c {
        let plane = &mut dx.data[ci * xh * xw..(ci + 1) * xh * xw];
        for ky in 0..win.kh {
            for kx in 0..win.kw {
                let row = (ci * win.kh + ky) * win.kw + kx;
                let src = &col[row * n..(row + 1) * n];
                for oy in 0..ho {
                    let iy = (oy * win.sy + ky) as isize - win.py as isize;
                    if iy < 0 || iy >= h {
                        continue;
                    }
                    let dst = &mut plane[iy as usize * xw..(iy as usize + 1) * xw];
                    for (ox, &g) in src[oy * wo..(oy + 1) * wo].iter().enumerate() {
                        let ix = (ox * win.sx + kx) as isize - win.px as isize;
                        if ix >= 0 && ix < w {
                            dst[ix as usize] += g;
                        }
                    }
                }
            }
        }
    }
}

impl<T: Real> Conv<T> {
    /// `dx = Wᵀ ⋆ dy` for an input of size `h × w`.
    pub fn backward(&self, dy: &Tensor<T>, h: usize, w: usize, scratch: &mut Vec<T>, threads: Threads) -> Tensor<T> {
        let (ho, wo) = (dy.h, dy.w);
        let n = ho * wo;
        let k = self.k();
        scratch.resize(k * n, T::zero());
        matmul(k, n, self.cout, &self.filters, true, &dy.data, scratch, false, threads);
        let mut dx = Tensor::zeros(self.cin, h, w);
        col2im(scratch, &self.win, ho, wo, &mut dx);
        dx
    }
}

/// Per-channel (or per-element) affine `y = γ x + β` (dlib's `affine_`, which also
/// stands for a batch-norm layer frozen after training).
pub fn affine_forward<T: Real>(x: &Tensor<T>, gamma: &[T], beta: &[T]) -> Option<Tensor<T>> {
    let plane = x.h * x.w;
    let mut y = x.clone();
    if gamma.len() == x.c && beta.len() == x.c {
        for (ci, ch) in y.data.chunks_mut(plane.max(1)).enumerate().take(x.c) {
            let (g, b) = (gamma[ci], beta[ci]);
            ch.iter_mut().for_each(|v| *v = g * *v + b);
        }
    } else if gamma.len() == x.len() && beta.len() == x.len() {
        for ((v, &g), &b) in y.data.iter_mut().zip(gamma).zip(beta) {
            *v = g * *v + b;
        }
    } else {
        return None;
    }
    Some(y)
}

/// `dx = γ dy`.
pub fn affine_backward<T: Real>(dy: &Tensor<T>, gamma: &[T]) -> Tensor<T> {
    let plane = dy.h * dy.w;
    let mut dx = dy.clone();
    if gamma.len() == dy.c {
        for (ci, ch) in dx.data.chunks_mut(plane.max(1)).enumerate().take(dy.c) {
            let g = gamma[ci];
            ch.iter_mut().for_each(|v| *v = g * *v);
        }
    } else {
        for (v, &g) in dx.data.iter_mut().zip(gamma) {
            *v = g * *v;
        }
    }
    dx
}

/// `dx = dy · [y > 0]` from the layer's output `y`.
pub fn relu_backward<T: Real>(dy: &Tensor<T>, y: &Tensor<T>) -> Tensor<T> {
    let mut dx = dy.clone();
    for (d, &v) in dx.data.iter_mut().zip(&y.data) {
        if v <= T::zero() {
            *d = T::zero();
        }
    }
    dx
}

/// The adjoint of [`crate::nn::max_pool_forward`]: each output gradient goes to its arg-max.
pub fn max_pool_backward<T: Real>(dy: &Tensor<T>, arg: &[usize], in_dims: (usize, usize, usize)) -> Tensor<T> {
    let mut dx = Tensor::zeros(in_dims.0, in_dims.1, in_dims.2);
    for (&g, &i) in dy.data.iter().zip(arg) {
        dx.data[i] += g;
    }
    dx
}

/// The adjoint of [`crate::nn::avg_pool_forward`].
pub fn avg_pool_backward<T: Real>(dy: &Tensor<T>, win: &Window, in_dims: (usize, usize, usize)) -> Tensor<T> {
    let mut dx = Tensor::zeros(in_dims.0, in_dims.1, in_dims.2);
    let win = win.whole_input(in_dims.1, in_dims.2);
    let (h, w) = (in_dims.1, in_dims.2);
    let scale = T::one() / T::from(win.kh * win.kw).unwrap_or_else(T::one);
    for ci in 0..dy.c {
        let plane = &mut dx.data[ci * h * w..(ci + 1) * h * w];
        for oy in 0..dy.h {
            for ox in 0..dy.w {
                let g = dy.data[(ci * dy.h + oy) * dy.w + ox] * scale;
                for ky in 0..win.kh {
                    let row = &mut plane[(oy * win.sy + ky) * w..];
                    for kx in 0..win.kw {
                        row[ox * win.sx + kx] += g;
                    }
                }
            }
        }
    }
    dx
}

/// dlib's `add_prev`: the sum of two tensors whose sizes may differ; the output has
/// the larger size in every dimension and the smaller operand counts as zero outside
/// its extent.
pub fn add_padded<T: Real>(a: &Tensor<T>, b: &Tensor<T>) -> Tensor<T> {
    let (c, h, w) = (a.c.max(b.c), a.h.max(b.h), a.w.max(b.w));
    let mut y = Tensor::zeros(c, h, w);
    for t in [a, b] {
        for ci in 0..t.c {
            for r in 0..t.h {
                let src = &t.data[(ci * t.h + r) * t.w..(ci * t.h + r + 1) * t.w];
                let dst = &mut y.data[(ci * h + r) * w..(ci * h + r) * w + t.w];
                for (d, &s) in dst.iter_mut().zip(src) {
                    *d += s;
                }
            }
        }
    }
    y
}

/// The adjoint of [`add_padded`] for one operand: `dy` cropped to `dims`.
pub fn crop_to<T: Real>(dy: &Tensor<T>, dims: (usize, usize, usize)) -> Tensor<T> {
    if dy.dims() == dims {
        return dy.clone();
    }
    let (c, h, w) = dims;
    let mut dx = Tensor::zeros(c, h, w);
    for ci in 0..c.min(dy.c) {
        for r in 0..h.min(dy.h) {
            let n = w.min(dy.w);
            let src = &dy.data[(ci * dy.h + r) * dy.w..(ci * dy.h + r) * dy.w + n];
            dx.data[(ci * h + r) * w..(ci * h + r) * w + n].copy_from_slice(src);
        }
    }
    dx
}

/// `y = xᵀ W` with `W` stored `n_in × n_out` row-major (dlib's `fc_no_bias`).
pub fn fc_forward<T: Real>(x: &Tensor<T>, w: &[T], n_out: usize, threads: Threads) -> Option<Tensor<T>> {
    let n_in = x.len();
    if w.len() != n_in * n_out {
        return None;
    }
    let mut y = Tensor::zeros(n_out, 1, 1);
    matmul(1, n_out, n_in, &x.data, false, w, &mut y.data, false, threads);
    Some(y)
}

/// `dx = W dy`.
pub fn fc_backward<T: Real>(dy: &Tensor<T>, w: &[T], in_dims: (usize, usize, usize), threads: Threads) -> Tensor<T> {
    let mut dx = Tensor::zeros(in_dims.0, in_dims.1, in_dims.2);
    let n_in = dx.len();
    matmul(n_in, 1, dy.len(), w, false, &dy.data, &mut dx.data, false, threads);
    dx
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn add_padded_and_crop_are_adjoint() {
        let a = Tensor { c: 1, h: 2, w: 2, data: vec![1.0f64, 2.0, 3.0, 4.0] };
        let b = Tensor { c: 2, h: 3, w: 3, data: (0..18).map(f64::from).collect() };
        let y = add_padded(&a, &b);
        assert_eq!(y.dims(), (2, 3, 3));
        assert_eq!(y.data[0], 1.0);
        assert_eq!(y.data[4], 4.0 + 4.0);
        assert_eq!(crop_to(&y, (1, 2, 2)).data, vec![1.0, 3.0, 6.0, 8.0]);
    }
}
