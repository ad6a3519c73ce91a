//! Tensor kernels of the hand-written network path: convolution as im2col + GEMM
//! (the `gemm` crate), with the hand-written input-gradient (backward) of every op.
//!
//! Tensors are one sample, laid out like dlib's: channel-major `k × nr × nc`
//! (`c × h × w`), row-major inside a channel. Everything is generic over `f32`
//! (production) and `f64` (finite-difference tests).

use num_traits::Float;

/// The floating-point types the network runs on (`f32`, `f64`).
pub trait Real: Float + Default + Send + Sync + std::fmt::Debug + 'static + std::ops::AddAssign {}
impl Real for f32 {}
impl Real for f64 {}

/// How many threads the GEMMs use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Threads {
    /// One thread (the default: comparable with dlib's single-threaded CPU path).
    #[default]
    One,
    /// `n` rayon threads (0 = rayon's pool size).
    Rayon(usize),
}

impl Threads {
    fn parallelism(self) -> gemm::Parallelism {
        match self {
            Threads::One => gemm::Parallelism::None,
            Threads::Rayon(n) => gemm::Parallelism::Rayon(n),
        }
    }
}

/// A `c × h × w` tensor (one sample).
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor<T> {
    pub c: usize,
    pub h: usize,
    pub w: usize,
    pub data: Vec<T>,
}

impl<T: Real> Tensor<T> {
    pub fn zeros(c: usize, h: usize, w: usize) -> Self {
        Tensor { c, h, w, data: vec![T::zero(); c * h * w] }
    }
    pub fn len(&self) -> usize {
        self.data.len()
    }
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    pub fn dims(&self) -> (usize, usize, usize) {
        (self.c, self.h, self.w)
    }
}

/// `c (m×n) = a · b (+ c when accumulate)`, all row-major and contiguous;
/// `a` is `m×k`, or `k×m` read transposed when `a_transposed`.
#[allow(unsafe_code)]
pub fn matmul<T: Real>(
    m: usize,
    n: usize,
    k: usize,
    a: &[T],
    a_transposed: bool,
    b: &[T],
    c: &mut [T],
    accumulate: bool,
    threads: Threads,
) {
    assert!(a.len() >= m * k && b.len() >= k * n && c.len() >= m * n, "matmul: buffer sizes");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            c[..m * n].fill(T::zero());
        }
        return;
    }
    let (a_cs, a_rs) = if a_transposed { (m as isize, 1) } else { (1, k as isize) };
    // SAFETY: the asserts above guarantee every index the kernel touches is inside the
    // slices: dst is m×n with row stride n, lhs m×k (or its transpose), rhs k×n.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_cs,
            a_rs,
            b.as_ptr(),
            1,
            n as isize,
            T::one(),
            T::one(),
            false,
            false,
            false,
            threads.parallelism(),
        );
    }
}

/// Output size of a window op along one axis (dlib/cuDNN: `1 + (n + 2p − k) / s`).
pub fn out_size(n: usize, k: usize, stride: usize, pad: usize) -> Option<usize> {
    let padded = n + 2 * pad;
    if padded < k || stride == 0 {
        return None;
    }
    Some(1 + (padded - k) / stride)
}

/// Geometry of a 2-D window (convolution or pooling).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    pub kh: usize,
    pub kw: usize,
    pub sy: usize,
    pub sx: usize,
    pub py: usize,
    pub px: usize,
}

impl Window {
    pub fn out_dims(&self, h: usize, w: usize) -> Option<(usize, usize)> {
        Some((out_size(h, self.kh, self.sy, self.py)?, out_size(w, self.kw, self.sx, self.px)?))
    }
}

/// im2col: `col[(ci·kh + ky)·kw + kx][oy·wo + ox] = x[ci][oy·sy + ky − py][ox·sx + kx − px]` (0 outside).
pub fn im2col<T: Real>(x: &Tensor<T>, win: &Window, ho: usize, wo: usize, col: &mut [T]) {
    let n = ho * wo;
    let (h, w) = (x.h as isize, x.w as isize);
    for ci in 0..x.c {
        let plane = &x.data[ci * x.h * x.w..(ci + 1) * x.h * x.w];
        for ky in 0..win.kh {
            for kx in 0..win.kw {
                let row = (ci * win.kh + ky) * win.kw + kx;
                let dst = &mut col[row * n..(row + 1) * n];
                for oy in 0..ho {
                    let iy = (oy * win.sy + ky) as isize - win.py as isize;
                    let drow = &mut dst[oy * wo..(oy + 1) * wo];
                    if iy < 0 || iy >= h {
                        drow.fill(T::zero());
                        continue;
                    }
                    let src = &plane[iy as usize * x.w..(iy as usize + 1) * x.w];
                    for (ox, d) in drow.iter_mut().enumerate() {
                        let ix = (ox * win.sx + kx) as isize - win.px as isize;
                        *d = if ix >= 0 && ix < w { src[ix as usize] } else { T::zero() };
                    }
                }
            }
        }
    }
}

/// col2im: the adjoint of [`im2col`] (scatter-add into `dx`).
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

/// A convolution (cross-correlation, as dlib/cuDNN) with bias.
#[derive(Clone, Debug, PartialEq)]
pub struct Conv<T> {
    pub cout: usize,
    pub cin: usize,
    pub win: Window,
    /// `cout × cin × kh × kw`, dlib's filter layout.
    pub filters: Vec<T>,
    /// `cout` (zeros when the layer has none).
    pub bias: Vec<T>,
}

impl<T: Real> Conv<T> {
    fn k(&self) -> usize {
        self.cin * self.win.kh * self.win.kw
    }

    /// `y = W ⋆ x + b`. Returns `None` when `x` does not fit the layer.
    pub fn forward(&self, x: &Tensor<T>, scratch: &mut Vec<T>, threads: Threads) -> Option<Tensor<T>> {
        let k = self.k();
        if x.c != self.cin || self.filters.len() != self.cout * k || self.bias.len() != self.cout {
            return None;
        }
        let (ho, wo) = self.win.out_dims(x.h, x.w)?;
        let n = ho * wo;
        scratch.resize(k * n, T::zero());
        im2col(x, &self.win, ho, wo, scratch);
        let mut y = Tensor::zeros(self.cout, ho, wo);
        for (co, row) in y.data.chunks_mut(n).enumerate() {
            row.fill(self.bias[co]);
        }
        matmul(self.cout, n, k, &self.filters, false, scratch, &mut y.data, true, threads);
        Some(y)
    }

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

pub fn relu_forward<T: Real>(x: &Tensor<T>) -> Tensor<T> {
    let mut y = x.clone();
    y.data.iter_mut().for_each(|v| *v = v.max(T::zero()));
    y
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

/// Max pooling; window cells outside the input are ignored (cuDNN semantics). A window
/// of size 0 means "the whole input" (dlib's `*_pool_everything`). Returns the output and,
/// for each output element, the flat input index of its maximum.
pub fn max_pool_forward<T: Real>(x: &Tensor<T>, win: &Window) -> Option<(Tensor<T>, Vec<usize>)> {
    let win = full_window(win, x);
    let (ho, wo) = win.out_dims(x.h, x.w)?;
    let mut y = Tensor::zeros(x.c, ho, wo);
    let mut arg = vec![0usize; x.c * ho * wo];
    for ci in 0..x.c {
        let base = ci * x.h * x.w;
        for oy in 0..ho {
            for ox in 0..wo {
                let mut best = T::neg_infinity();
                let mut best_i = usize::MAX;
                for ky in 0..win.kh {
                    let iy = (oy * win.sy + ky) as isize - win.py as isize;
                    if iy < 0 || iy >= x.h as isize {
                        continue;
                    }
                    for kx in 0..win.kw {
                        let ix = (ox * win.sx + kx) as isize - win.px as isize;
                        if ix < 0 || ix >= x.w as isize {
                            continue;
                        }
                        let i = base + iy as usize * x.w + ix as usize;
                        if best_i == usize::MAX || x.data[i] > best {
                            best = x.data[i];
                            best_i = i;
                        }
                    }
                }
                let o = (ci * ho + oy) * wo + ox;
                if best_i == usize::MAX {
                    return None;
                }
                y.data[o] = best;
                arg[o] = best_i;
            }
        }
    }
    Some((y, arg))
}

pub fn max_pool_backward<T: Real>(dy: &Tensor<T>, arg: &[usize], in_dims: (usize, usize, usize)) -> Tensor<T> {
    let mut dx = Tensor::zeros(in_dims.0, in_dims.1, in_dims.2);
    for (&g, &i) in dy.data.iter().zip(arg) {
        dx.data[i] += g;
    }
    dx
}

fn full_window<T>(win: &Window, x: &Tensor<T>) -> Window {
    let mut w = *win;
    if w.kh == 0 {
        w.kh = x.h;
        w.py = 0;
    }
    if w.kw == 0 {
        w.kw = x.w;
        w.px = 0;
    }
    w
}

/// Average pooling without padding (the only kind the released dlib models use):
/// each output is the mean of its `kh × kw` window.
pub fn avg_pool_forward<T: Real>(x: &Tensor<T>, win: &Window) -> Option<Tensor<T>> {
    let win = full_window(win, x);
    if win.py != 0 || win.px != 0 {
        return None;
    }
    let (ho, wo) = win.out_dims(x.h, x.w)?;
    let scale = T::one() / T::from(win.kh * win.kw)?;
    let mut y = Tensor::zeros(x.c, ho, wo);
    for ci in 0..x.c {
        let plane = &x.data[ci * x.h * x.w..(ci + 1) * x.h * x.w];
        for oy in 0..ho {
            for ox in 0..wo {
                let mut s = T::zero();
                for ky in 0..win.kh {
                    let row = &plane[(oy * win.sy + ky) * x.w..];
                    for kx in 0..win.kw {
                        s += row[ox * win.sx + kx];
                    }
                }
                y.data[(ci * ho + oy) * wo + ox] = s * scale;
            }
        }
    }
    Some(y)
}

pub fn avg_pool_backward<T: Real>(dy: &Tensor<T>, win: &Window, in_dims: (usize, usize, usize)) -> Tensor<T> {
    let mut dx = Tensor::zeros(in_dims.0, in_dims.1, in_dims.2);
    let win = full_window(win, &dx);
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
    fn matmul_small() {
        // [1 2; 3 4] · [5; 6] = [17; 39]
        let a = [1.0f64, 2.0, 3.0, 4.0];
        let b = [5.0f64, 6.0];
        let mut c = [0.0f64; 2];
        matmul(2, 1, 2, &a, false, &b, &mut c, false, Threads::One);
        assert_eq!(c, [17.0, 39.0]);
        // transposed: Aᵀ = [1 3; 2 4] · [5; 6] = [23; 34]
        matmul(2, 1, 2, &a, true, &b, &mut c, false, Threads::One);
        assert_eq!(c, [23.0, 34.0]);
    }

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
