//! The convolution kernels of `hifihead-face`'s networks, one set for the CNN face
//! detector (`detect`) and the face descriptor (`descriptor`):
//! tensors, the GEMM call, im2col, convolution forward (bias and an optional fused
//! ReLU), ReLU and max/average pooling. The descriptor adds the input-gradients
//! (backward) of these ops in `descriptor::ops`.
//!
//! Tensors are one sample, laid out like dlib's: channel-major `c × h × w`, row-major
//! inside a channel. Everything is generic over [`Real`]: `f32` runs, `f64` checks the
//! gradients against finite differences.
//!
//! ## Convolution
//!
//! A convolution is im2col + one GEMM (`out[cout][n] = W[cout][k] · col[k][n]`, the
//! `gemm` crate) over *tiles* of about [`TILE_PIXELS`] output pixels (whole output
//! rows), so the im2col matrix of a tile stays in cache whatever the image size; the
//! bias, then the activation, are added after the GEMM. With [`Threads::Rayon`] the
//! tiles run in parallel (a layer with one tile runs its GEMM on the threads instead).
//! Layers with at most two output channels and stride 1 (the detector's final 9×9
//! score layer) are computed directly as row saxpys, without the `k × n` im2col
//! matrix. The summation order of every output is fixed by the tile layout, which does
//! not depend on the thread count: results are identical with one thread or many.

pub use hifihead_core::Real;

use crate::dlib::dnn;

/// How many threads a layer uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Threads {
    /// One thread (the descriptor's default: comparable with dlib's single-threaded CPU path).
    #[default]
    One,
    /// rayon's pool: convolution tiles in parallel; a GEMM that is alone (one tile, a
    /// backward pass, a fully-connected layer) uses `n` threads (0 = the pool's size).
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
/// `a` is `m×k`, or `k×m` read transposed when `a_transposed`. The one GEMM call of
/// the crate.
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

/// `c (m×n) = a · b (+ c when accumulate)` on strided views: element `(i, j)` of `a`
/// is `a[i·a_rs + j·a_cs]`, of `b` `b[i·b_rs + j·b_cs]`; `c` is row-major `m×n`. The
/// weight gradient reads `dy` and the im2col matrix transposed through it.
#[allow(unsafe_code)]
pub fn matmul_strided<T: Real>(
    (m, n, k): (usize, usize, usize),
    (a, a_rs, a_cs): (&[T], usize, usize),
    (b, b_rs, b_cs): (&[T], usize, usize),
    c: &mut [T],
    accumulate: bool,
    threads: Threads,
) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(c.len() >= m * n, "matmul_strided: output size");
    if k == 0 {
        if !accumulate {
            c[..m * n].fill(T::zero());
        }
        return;
    }
    let last = |rs: usize, cs: usize, r: usize, cc: usize| (r - 1) * rs + (cc - 1) * cs;
    assert!(a.len() > last(a_rs, a_cs, m, k) && b.len() > last(b_rs, b_cs, k, n), "matmul_strided: views");
    // SAFETY: the asserts above bound the largest index of every view (strides are
    // non-negative, so the last element is the farthest one).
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
            a_cs as isize,
            a_rs as isize,
            b.as_ptr(),
            b_cs as isize,
            b_rs as isize,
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

    /// The window with size 0 replaced by the whole input along that axis (dlib's
    /// `*_pool_everything`; no padding then).
    pub fn whole_input(&self, h: usize, w: usize) -> Window {
        let mut win = *self;
        if win.kh == 0 {
            win.kh = h;
            win.py = 0;
        }
        if win.kw == 0 {
            win.kw = w;
            win.px = 0;
        }
        win
    }
}

/// im2col of the output rows `r0..r1` (each `wo` wide):
/// `col[(ci·kh + ky)·kw + kx][(oy − r0)·wo + ox] = x[ci][oy·sy + ky − py][ox·sx + kx − px]`
/// (0 outside the input). `col` holds at least `cin·kh·kw × (r1 − r0)·wo` values.
pub fn im2col<T: Real>(x: &Tensor<T>, win: &Window, r0: usize, r1: usize, wo: usize, col: &mut [T]) {
    let n = (r1 - r0) * wo;
    let plane = x.h * x.w;
    let (h, w) = (x.h as isize, x.w as isize);
    for ci in 0..x.c {
        let src = &x.data[ci * plane..(ci + 1) * plane];
        for ky in 0..win.kh {
            for kx in 0..win.kw {
                let row = &mut col[((ci * win.kh + ky) * win.kw + kx) * n..][..n];
                for oy in r0..r1 {
                    let dst = &mut row[(oy - r0) * wo..(oy - r0 + 1) * wo];
                    let iy = (oy * win.sy + ky) as isize - win.py as isize;
                    if iy < 0 || iy >= h {
                        dst.fill(T::zero());
                        continue;
                    }
                    let srow = &src[iy as usize * x.w..(iy as usize + 1) * x.w];
                    if win.sx == 1 {
                        // ox + kx − px inside [0, w): one contiguous copy, zero borders.
                        let off = kx as isize - win.px as isize;
                        let x_lo = ((-off).max(0) as usize).min(wo);
                        let x_hi = ((w - off).min(wo as isize)).max(0) as usize;
                        dst[..x_lo].fill(T::zero());
                        if x_hi > x_lo {
                            let s0 = (x_lo as isize + off) as usize;
                            dst[x_lo..x_hi].copy_from_slice(&srow[s0..s0 + (x_hi - x_lo)]);
                        }
                        if x_hi < wo {
                            dst[x_hi.max(x_lo)..].fill(T::zero());
                        }
                    } else {
                        for (ox, d) in dst.iter_mut().enumerate() {
                            let ix = (ox * win.sx + kx) as isize - win.px as isize;
                            *d = if ix < 0 || ix >= w { T::zero() } else { srow[ix as usize] };
                        }
                    }
                }
            }
        }
    }
}

/// What follows a convolution inside the same kernel.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Activation {
    /// Nothing: `y = W ⋆ x + b`.
    #[default]
    Identity,
    /// `y = max(W ⋆ x + b, 0)` (dlib's `relu` after a `con`, fused).
    Relu,
}

impl Activation {
    #[inline(always)]
    fn apply<T: Real>(self, v: &mut [T]) {
        if self == Activation::Relu {
            for x in v {
                if *x < T::zero() {
                    *x = T::zero();
                }
            }
        }
    }
}

/// About this many output pixels (whole rows, at least one) per convolution tile.
pub const TILE_PIXELS: usize = 4096;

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

/// A dlib `con_` layer as read from a model file (its bias, when the file has none, is 0).
impl From<&dnn::Conv> for Conv<f32> {
    fn from(c: &dnn::Conv) -> Self {
        Conv {
            cout: c.num_filters,
            cin: c.k,
            win: Window { kh: c.nr, kw: c.nc, sy: c.stride_y, sx: c.stride_x, py: c.padding_y, px: c.padding_x },
            filters: c.weights.clone(),
            bias: if c.bias.is_empty() { vec![0.0; c.num_filters] } else { c.bias.clone() },
        }
    }
}

/// The window of a dlib pooling layer (size 0 = the whole input).
impl From<&dnn::Pool> for Window {
    fn from(p: &dnn::Pool) -> Self {
        Window { kh: p.nr, kw: p.nc, sy: p.stride_y, sx: p.stride_x, py: p.padding_y, px: p.padding_x }
    }
}

impl<T: Real> Conv<T> {
    /// The GEMM depth `cin · kh · kw`.
    pub fn k(&self) -> usize {
        self.cin * self.win.kh * self.win.kw
    }

    /// `y = act(W ⋆ x + b)`; `None` when `x` does not fit the layer or is smaller than
    /// the window. `scratch` is reused for the im2col matrix when the tiles run one
    /// after the other (parallel tiles have their own).
    pub fn forward(&self, x: &Tensor<T>, act: Activation, scratch: &mut Vec<T>, threads: Threads) -> Option<Tensor<T>> {
        let k = self.k();
        if x.c != self.cin || self.filters.len() != self.cout * k || self.bias.len() != self.cout {
            return None;
        }
        let (ho, wo) = self.win.out_dims(x.h, x.w)?;
        if self.cout <= 2 && self.win.sy == 1 && self.win.sx == 1 {
            return Some(self.forward_direct(x, act, ho, wo, threads));
        }
        let rows = (TILE_PIXELS / wo.max(1)).clamp(1, ho.max(1));
        let tiles: Vec<(usize, usize)> = (0..ho).step_by(rows).map(|r0| (r0, (r0 + rows).min(ho))).collect();
        let mut y = Tensor::zeros(self.cout, ho, wo);
        let place = |y: &mut Tensor<T>, (r0, r1): (usize, usize), out: &[T]| {
            let n = (r1 - r0) * wo;
            for co in 0..self.cout {
                let dst = co * ho * wo + r0 * wo;
                y.data[dst..dst + n].copy_from_slice(&out[co * n..(co + 1) * n]);
            }
        };
        match threads {
            Threads::Rayon(_) if tiles.len() > 1 => {
                use rayon::prelude::*;
                let outs: Vec<Vec<T>> = tiles
                    .par_iter()
                    .map(|&(r0, r1)| {
                        // Fresh zeroed buffers come from the allocator as zero pages
                        // (no fill pass): im2col and the GEMM overwrite every value.
                        let n = (r1 - r0) * wo;
                        let mut col = vec![T::zero(); k * n];
                        let mut out = vec![T::zero(); self.cout * n];
                        self.tile(x, act, (r0, r1), wo, &mut col, &mut out, Threads::One);
                        out
                    })
                    .collect();
                for (&tile, out) in tiles.iter().zip(&outs) {
                    place(&mut y, tile, out);
                }
            }
            _ => {
                let mut out = Vec::new();
                for &tile in &tiles {
                    self.tile(x, act, tile, wo, scratch, &mut out, threads);
                    place(&mut y, tile, &out);
                }
            }
        }
        Some(y)
    }

    /// One tile of output rows `r0..r1` into `out` (`cout × (r1 − r0)·wo`).
    fn tile(
        &self,
        x: &Tensor<T>,
        act: Activation,
        (r0, r1): (usize, usize),
        wo: usize,
        col: &mut Vec<T>,
        out: &mut Vec<T>,
        threads: Threads,
    ) {
        let k = self.k();
        let n = (r1 - r0) * wo;
        col.resize(k * n, T::zero());
        out.resize(self.cout * n, T::zero());
        im2col(x, &self.win, r0, r1, wo, col);
        matmul(self.cout, n, k, &self.filters, false, col, out, false, threads);
        for (co, row) in out.chunks_mut(n.max(1)).enumerate().take(self.cout) {
            let b = self.bias[co];
            row.iter_mut().for_each(|v| *v += b);
            act.apply(row);
        }
    }

    /// The weight gradient of [`Conv::forward`] (before its activation): for the
    /// input `x` and the output gradient `dy` (`cout × ho × wo`), returns
    /// `(dW, db)` with `dW = dy · colᵀ` (`cout × k`, the filter layout; one GEMM per
    /// tile of output rows, accumulated) and `db[co] = Σ dy[co]`. `None` when the sizes
    /// do not fit. The input gradient is [`Conv::backward`] (`descriptor::ops`).
    pub fn filter_gradient(&self, x: &Tensor<T>, dy: &Tensor<T>, threads: Threads) -> Option<(Vec<T>, Vec<T>)> {
        let k = self.k();
        if x.c != self.cin || dy.c != self.cout {
            return None;
        }
        let (ho, wo) = self.win.out_dims(x.h, x.w)?;
        if (dy.h, dy.w) != (ho, wo) {
            return None;
        }
        let mut dw = vec![T::zero(); self.cout * k];
        let plane = ho * wo;
        let rows = (TILE_PIXELS / wo.max(1)).clamp(1, ho.max(1));
        let mut col = Vec::new();
        for r0 in (0..ho).step_by(rows) {
            let r1 = (r0 + rows).min(ho);
            let n = (r1 - r0) * wo;
            col.resize(k * n, T::zero());
            im2col(x, &self.win, r0, r1, wo, &mut col);
            // dW (cout × k) += dy[:, tile] (cout × n, row stride `plane`) · colᵀ (n × k).
            matmul_strided((self.cout, k, n), (&dy.data[r0 * wo..], plane, 1), (&col, 1, n), &mut dw, r0 > 0, threads);
        }
        let db =
            dy.data.chunks(plane.max(1)).take(self.cout).map(|ch| ch.iter().fold(T::zero(), |a, &v| a + v)).collect();
        Some((dw, db))
    }

    /// Stride 1, few output channels: `out[y][x] += w · in[y + i − py][x + j − px]` as
    /// saxpys over whole rows (output rows in parallel with [`Threads::Rayon`]).
    fn forward_direct(&self, x: &Tensor<T>, act: Activation, ho: usize, wo: usize, threads: Threads) -> Tensor<T> {
        let win = &self.win;
        let mut y = Tensor::zeros(self.cout, ho, wo);
        let plane = x.h * x.w;
        let kk = self.k();
        for (co, ych) in y.data.chunks_mut((ho * wo).max(1)).enumerate().take(self.cout) {
            let wm = &self.filters[co * kk..(co + 1) * kk];
            let b = self.bias[co];
            let row = |oy: usize, out: &mut [T]| {
                out.fill(b);
                for ci in 0..self.cin {
                    for ky in 0..win.kh {
                        let iy = (oy + ky) as isize - win.py as isize;
                        if iy < 0 || iy >= x.h as isize {
                            continue;
                        }
                        let src = &x.data[ci * plane + iy as usize * x.w..][..x.w];
                        for kx in 0..win.kw {
                            let wv = wm[(ci * win.kh + ky) * win.kw + kx];
                            let off = kx as isize - win.px as isize;
                            let x_lo = (-off).max(0) as usize;
                            let x_hi = ((x.w as isize - off).min(wo as isize)).max(0) as usize;
                            if x_hi <= x_lo {
                                continue;
                            }
                            let s = &src[(x_lo as isize + off) as usize..][..x_hi - x_lo];
                            for (o, &v) in out[x_lo..x_hi].iter_mut().zip(s) {
                                *o += wv * v;
                            }
                        }
                    }
                }
                act.apply(out);
            };
            match threads {
                Threads::Rayon(_) => {
                    use rayon::prelude::*;
                    ych.par_chunks_mut(wo.max(1)).enumerate().for_each(|(oy, out)| row(oy, out));
                }
                Threads::One => ych.chunks_mut(wo.max(1)).enumerate().for_each(|(oy, out)| row(oy, out)),
            }
        }
        y
    }
}

/// `y = max(x, 0)`.
pub fn relu_forward<T: Real>(x: &Tensor<T>) -> Tensor<T> {
    let mut y = x.clone();
    y.data.iter_mut().for_each(|v| *v = v.max(T::zero()));
    y
}

/// Max pooling; window cells outside the input are ignored (cuDNN semantics). A window
/// of size 0 means "the whole input" (dlib's `*_pool_everything`). Returns the output and,
/// for each output element, the flat input index of its maximum.
pub fn max_pool_forward<T: Real>(x: &Tensor<T>, win: &Window) -> Option<(Tensor<T>, Vec<usize>)> {
    let win = win.whole_input(x.h, x.w);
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

/// Average pooling without padding (the only kind the released dlib models use):
/// each output is the mean of its `kh × kw` window.
pub fn avg_pool_forward<T: Real>(x: &Tensor<T>, win: &Window) -> Option<Tensor<T>> {
    let win = win.whole_input(x.h, x.w);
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

    fn direct(x: &Tensor<f64>, c: &Conv<f64>, act: Activation) -> Tensor<f64> {
        let (ho, wo) = c.win.out_dims(x.h, x.w).unwrap();
        let mut y = Tensor::zeros(c.cout, ho, wo);
        for m in 0..c.cout {
            for oy in 0..ho {
                for ox in 0..wo {
                    let mut acc = c.bias[m];
                    for ci in 0..c.cin {
                        for i in 0..c.win.kh {
                            for j in 0..c.win.kw {
                                let iy = (oy * c.win.sy + i) as isize - c.win.py as isize;
                                let ix = (ox * c.win.sx + j) as isize - c.win.px as isize;
                                if iy >= 0 && ix >= 0 && (iy as usize) < x.h && (ix as usize) < x.w {
                                    acc += c.filters[((m * c.cin + ci) * c.win.kh + i) * c.win.kw + j]
                                        * x.data[(ci * x.h + iy as usize) * x.w + ix as usize];
                                }
                            }
                        }
                    }
                    if act == Activation::Relu {
                        acc = acc.max(0.0);
                    }
                    y.data[(m * ho + oy) * wo + ox] = acc;
                }
            }
        }
        y
    }

    #[test]
    fn conv_matches_the_definition_on_every_path() {
        // Wide enough (and TILE_PIXELS small enough relative to it) for several tiles.
        let (h, w) = (70, 90);
        let x = Tensor { c: 2, h, w, data: (0..2 * h * w).map(|i| ((i * 37) % 11) as f64 - 5.0).collect() };
        for (s, p, m) in [(1usize, 2usize, 3usize), (2, 0, 3), (2, 1, 3), (1, 2, 1), (1, 4, 2), (3, 1, 1)] {
            let c = Conv {
                cout: m,
                cin: 2,
                win: Window { kh: 5, kw: 5, sy: s, sx: s, py: p, px: p },
                filters: (0..m * 50).map(|i| ((i * 13) % 7) as f64 * 0.1 - 0.3).collect(),
                bias: [0.5, -0.25, 0.0][..m].to_vec(),
            };
            for act in [Activation::Identity, Activation::Relu] {
                let want = direct(&x, &c, act);
                for threads in [Threads::One, Threads::Rayon(0)] {
                    let got = c.forward(&x, act, &mut Vec::new(), threads).unwrap();
                    assert_eq!(got.dims(), want.dims());
                    for (a, b) in got.data.iter().zip(&want.data) {
                        assert!((a - b).abs() < 1e-9, "s{s} p{p} m{m} {act:?} {threads:?}: {a} vs {b}");
                    }
                }
            }
        }
    }

    #[test]
    fn filter_gradient_matches_finite_differences() {
        // L(W, b) = Σ r ⊙ (W ⋆ x + b) for a fixed r: ∂L/∂W = filter_gradient(x, r).0 and
        // ∂L/∂b = Σ r per channel. L is linear in W, so the central difference
        // (L(W + εe) − L(W − εe)) / 2ε equals the derivative up to rounding (f64).
        // 70 × 90 outputs span two tiles of TILE_PIXELS, so the accumulation across tiles
        // is checked too.
        let (h, w) = (70, 90);
        let x = Tensor { c: 2, h, w, data: (0..2 * h * w).map(|i| ((i * 37) % 11) as f64 * 0.1 - 0.5).collect() };
        for (k, s, p) in [(3usize, 1usize, 1usize), (4, 2, 1), (1, 1, 0), (3, 2, 0)] {
            let mut c = Conv {
                cout: 3,
                cin: 2,
                win: Window { kh: k, kw: k, sy: s, sx: s, py: p, px: p },
                filters: (0..3 * 2 * k * k).map(|i| ((i * 13) % 7) as f64 * 0.1 - 0.3).collect(),
                bias: vec![0.1, -0.2, 0.3],
            };
            let (ho, wo) = c.win.out_dims(h, w).unwrap();
            let r = Tensor {
                c: 3,
                h: ho,
                w: wo,
                data: (0..3 * ho * wo).map(|i| ((i * 29) % 13) as f64 * 0.1 - 0.6).collect(),
            };
            let loss = |c: &Conv<f64>| -> f64 {
                let y = c.forward(&x, Activation::Identity, &mut Vec::new(), Threads::One).unwrap();
                y.data.iter().zip(&r.data).map(|(a, b)| a * b).sum()
            };
            for threads in [Threads::One, Threads::Rayon(0)] {
                let (dw, db) = c.filter_gradient(&x, &r, threads).unwrap();
                let eps = 1e-3;
                for i in (0..c.filters.len()).step_by(5) {
                    let w0 = c.filters[i];
                    c.filters[i] = w0 + eps;
                    let lp = loss(&c);
                    c.filters[i] = w0 - eps;
                    let lm = loss(&c);
                    c.filters[i] = w0;
                    let fd = (lp - lm) / (2.0 * eps);
                    assert!((fd - dw[i]).abs() < 1e-6 * (1.0 + fd.abs()), "k{k} s{s} p{p} w{i}: {} vs fd {fd}", dw[i]);
                }
                for co in 0..3 {
                    let want: f64 = r.data[co * ho * wo..(co + 1) * ho * wo].iter().sum();
                    assert!((db[co] - want).abs() < 1e-9);
                }
            }
        }
        // Mismatched sizes are None.
        let c = Conv::<f64> {
            cout: 1,
            cin: 2,
            win: Window { kh: 3, kw: 3, sy: 1, sx: 1, py: 1, px: 1 },
            filters: vec![0.0; 18],
            bias: vec![0.0],
        };
        assert!(c.filter_gradient(&Tensor::zeros(2, 8, 8), &Tensor::zeros(1, 7, 8), Threads::One).is_none());
        assert!(c.filter_gradient(&Tensor::zeros(3, 8, 8), &Tensor::zeros(1, 8, 8), Threads::One).is_none());
    }

    #[test]
    fn thread_count_does_not_change_results() {
        let (h, w) = (64, 100);
        let x = Tensor { c: 3, h, w, data: (0..3 * h * w).map(|i| ((i * 7919) % 1000) as f32 * 1e-3 - 0.5).collect() };
        let c = Conv {
            cout: 8,
            cin: 3,
            win: Window { kh: 3, kw: 3, sy: 1, sx: 1, py: 1, px: 1 },
            filters: (0..8 * 27).map(|i| ((i * 31) % 17) as f32 * 0.05 - 0.4).collect(),
            bias: (0..8).map(|i| i as f32 * 0.1).collect(),
        };
        let one = c.forward(&x, Activation::Relu, &mut Vec::new(), Threads::One).unwrap();
        let many = c.forward(&x, Activation::Relu, &mut Vec::new(), Threads::Rayon(0)).unwrap();
        assert_eq!(one, many);
    }

    #[test]
    fn too_small_or_mismatched_inputs_are_none() {
        let c = Conv {
            cout: 4,
            cin: 2,
            win: Window { kh: 5, kw: 5, sy: 1, sx: 1, py: 0, px: 0 },
            filters: vec![0.0f32; 4 * 50],
            bias: vec![0.0; 4],
        };
        assert!(c.forward(&Tensor::zeros(2, 4, 9), Activation::Identity, &mut Vec::new(), Threads::One).is_none());
        assert!(c.forward(&Tensor::zeros(3, 9, 9), Activation::Identity, &mut Vec::new(), Threads::One).is_none());
        assert_eq!(
            c.forward(&Tensor::zeros(2, 5, 5), Activation::Identity, &mut Vec::new(), Threads::One).unwrap().dims(),
            (4, 1, 1)
        );
    }

    #[test]
    fn pooling() {
        let x = Tensor { c: 1, h: 3, w: 4, data: (0..12).map(f64::from).collect() };
        let win = Window { kh: 2, kw: 2, sy: 2, sx: 2, py: 0, px: 0 };
        let (y, arg) = max_pool_forward(&x, &win).unwrap();
        assert_eq!((y.dims(), y.data.clone(), arg), ((1, 1, 2), vec![5.0, 7.0], vec![5, 7]));
        let a = avg_pool_forward(&x, &win).unwrap();
        assert_eq!(a.data, vec![2.5, 4.5]);
        let all = Window { kh: 0, kw: 0, sy: 1, sx: 1, py: 0, px: 0 };
        assert_eq!(avg_pool_forward(&x, &all).unwrap().data, vec![5.5]);
        assert_eq!(relu_forward(&Tensor { c: 1, h: 1, w: 2, data: vec![-1.0f64, 2.0] }).data, vec![0.0, 2.0]);
    }
}
