//! The face-descriptor network (forward + input gradient of a descriptor distance) on
//! two tensor libraries, `candle` (candle-core, CPU) and `burn` (burn-ndarray +
//! burn-autodiff), built from the same layer list as `hifihead_face::descriptor`, for
//! the comparison recorded in ARCHITECTURE.md ("Decisions"). Benchmark-only code.

use hifihead_face::descriptor::{Layer, Network};

pub mod candle_net {
    use super::*;
    use candle_core::{DType, Device, Tensor, Var};

    enum L {
        Conv { w: Tensor, b: Tensor, stride: usize, pad: usize },
        Affine { g: Tensor, b: Tensor },
        Relu,
        MaxPool { k: usize, s: usize },
        AvgPool { k: usize, s: usize },
        AvgAll,
        Tag(u32),
        Skip(u32),
        AddPrev(u32),
        Fc { w: Tensor },
    }

    pub struct CandleNet {
        layers: Vec<L>,
        mean: Tensor,
        dev: Device,
    }

    fn t(v: &[f32], shape: &[usize], dev: &Device) -> candle_core::Result<Tensor> {
        Tensor::from_slice(v, shape, dev)
    }

    /// Zero-extends `x` (NCHW) to `c × h × w`.
    fn pad_to(x: &Tensor, c: usize, h: usize, w: usize) -> candle_core::Result<Tensor> {
        let (_, xc, xh, xw) = x.dims4()?;
        let mut y = x.clone();
        if xc < c {
            y = y.pad_with_zeros(1, 0, c - xc)?;
        }
        if xh < h {
            y = y.pad_with_zeros(2, 0, h - xh)?;
        }
        if xw < w {
            y = y.pad_with_zeros(3, 0, w - xw)?;
        }
        Ok(y)
    }

    /// Every `s`-th element of `x` along `dim`, `n` of them from `start`.
    fn every(x: &Tensor, dim: usize, start: usize, n: usize, s: usize) -> candle_core::Result<Tensor> {
        let len = x.dim(dim)?;
        let take = (n * s).min(len - start);
        let mut y = x.narrow(dim, start, take)?;
        if take < n * s {
            y = y.pad_with_zeros(dim, 0, n * s - take)?;
        }
        let mut shape = y.dims().to_vec();
        shape[dim] = n;
        shape.insert(dim + 1, s);
        y.reshape(shape)?.narrow(dim + 1, 0, 1)?.squeeze(dim + 1)
    }

    /// Max pooling with kernel ≠ stride as the maximum of k² strided views: candle 0.11
    /// has no backward for `max_pool2d` unless kernel == stride.
    fn strided_max(x: &Tensor, k: usize, s: usize) -> candle_core::Result<Tensor> {
        let (_, _, h, w) = x.dims4()?;
        let (ho, wo) = (1 + (h - k) / s, 1 + (w - k) / s);
        let mut out: Option<Tensor> = None;
        for dy in 0..k {
            let rows = every(x, 2, dy, ho, s)?;
            for dx in 0..k {
                let v = every(&rows, 3, dx, wo, s)?;
                out = Some(match out {
                    None => v,
                    Some(o) => o.maximum(&v)?,
                });
            }
        }
        out.ok_or_else(|| candle_core::Error::Msg("empty window".into()))
    }

    impl CandleNet {
        pub fn new(net: &Network<f32>) -> candle_core::Result<Self> {
            let dev = Device::Cpu;
            let mut layers = Vec::new();
            for l in &net.layers {
                layers.push(match l {
                    Layer::Conv(c) => {
                        assert_eq!(c.win.sy, c.win.sx);
                        assert_eq!(c.win.py, c.win.px);
                        L::Conv {
                            w: t(&c.filters, &[c.cout, c.cin, c.win.kh, c.win.kw], &dev)?,
                            b: t(&c.bias, &[1, c.cout, 1, 1], &dev)?,
                            stride: c.win.sy,
                            pad: c.win.py,
                        }
                    }
                    Layer::Affine { gamma, beta } => L::Affine {
                        g: t(gamma, &[1, gamma.len(), 1, 1], &dev)?,
                        b: t(beta, &[1, beta.len(), 1, 1], &dev)?,
                    },
                    Layer::Relu => L::Relu,
                    Layer::MaxPool(w) => L::MaxPool { k: w.kh, s: w.sy },
                    Layer::AvgPool(w) if w.kh == 0 => L::AvgAll,
                    Layer::AvgPool(w) => L::AvgPool { k: w.kh, s: w.sy },
                    Layer::Tag(i) => L::Tag(*i),
                    Layer::Skip(i) => L::Skip(*i),
                    Layer::AddPrev(i) => L::AddPrev(*i),
                    Layer::FcNoBias { n_out, w } => L::Fc { w: t(w, &[w.len() / n_out, *n_out], &dev)? },
                });
            }
            let m = net.input.mean_rgb;
            let mean = t(&[m[0] as f32, m[1] as f32, m[2] as f32], &[1, 3, 1, 1], &dev)?;
            Ok(CandleNet { layers, mean, dev })
        }

        /// `x`: 1×3×150×150 in pixel units.
        pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
            let mut cur = (x.broadcast_sub(&self.mean)? / 256.0)?;
            let mut tags: Vec<(u32, Tensor)> = Vec::new();
            let find = |tags: &Vec<(u32, Tensor)>, id: u32| tags.iter().rev().find(|t| t.0 == id).map(|t| t.1.clone());
            for l in &self.layers {
                cur = match l {
                    L::Conv { w, b, stride, pad } => cur.conv2d(w, *pad, *stride, 1, 1)?.broadcast_add(b)?,
                    L::Affine { g, b } => cur.broadcast_mul(g)?.broadcast_add(b)?,
                    L::Relu => cur.relu()?,
                    L::MaxPool { k, s } if k == s => cur.max_pool2d_with_stride((*k, *k), (*s, *s))?,
                    L::MaxPool { k, s } => strided_max(&cur, *k, *s)?,
                    L::AvgPool { k, s } => cur.avg_pool2d_with_stride((*k, *k), (*s, *s))?,
                    L::AvgAll => cur.mean_keepdim(3)?.mean_keepdim(2)?,
                    L::Tag(id) => {
                        tags.push((*id, cur.clone()));
                        cur
                    }
                    L::Skip(id) => find(&tags, *id).ok_or_else(|| candle_core::Error::Msg("skip".into()))?,
                    L::AddPrev(id) => {
                        let o = find(&tags, *id).ok_or_else(|| candle_core::Error::Msg("add_prev".into()))?;
                        let (_, c1, h1, w1) = cur.dims4()?;
                        let (_, c2, h2, w2) = o.dims4()?;
                        let (c, h, w) = (c1.max(c2), h1.max(h2), w1.max(w2));
                        (pad_to(&cur, c, h, w)? + pad_to(&o, c, h, w)?)?
                    }
                    L::Fc { w } => cur.flatten_all()?.unsqueeze(0)?.matmul(w)?,
                };
            }
            cur.flatten_all()
        }

        pub fn input(&self, chip: &[f32]) -> candle_core::Result<Tensor> {
            // interleaved HWC → NCHW
            t(chip, &[150, 150, 3], &self.dev)?.permute((2, 0, 1))?.contiguous()?.unsqueeze(0)
        }

        pub fn descriptor(&self, chip: &[f32]) -> candle_core::Result<Vec<f32>> {
            self.forward(&self.input(chip)?)?.to_vec1()
        }

        /// `‖f(x) − target‖` and its gradient on the chip (NCHW flattened).
        pub fn distance_gradient(&self, chip: &[f32], target: &[f32]) -> candle_core::Result<(f32, Vec<f32>)> {
            let x = Var::from_tensor(&self.input(chip)?)?;
            let y = self.forward(x.as_tensor())?;
            let tt = Tensor::from_slice(target, target.len(), &self.dev)?;
            let d = (y - tt)?.sqr()?.sum_all()?.sqrt()?;
            let grads = d.backward()?;
            let g = grads.get(x.as_tensor()).ok_or_else(|| candle_core::Error::Msg("no grad".into()))?;
            Ok((d.to_dtype(DType::F32)?.to_scalar()?, g.flatten_all()?.to_vec1()?))
        }
    }
}

pub mod burn_net {
    use super::*;
    use burn_autodiff::Autodiff;
    use burn_ndarray::NdArray;
    use burn_tensor::backend::Backend;
    use burn_tensor::module::{avg_pool2d, conv2d, max_pool2d};
    use burn_tensor::ops::ConvOptions;
    use burn_tensor::{activation::relu, Tensor, TensorData};

    pub type B = Autodiff<NdArray<f32>>;

    enum L<Bk: Backend> {
        Conv { w: Tensor<Bk, 4>, b: Tensor<Bk, 1>, stride: usize, pad: usize },
        Affine { g: Tensor<Bk, 4>, b: Tensor<Bk, 4> },
        Relu,
        MaxPool { k: usize, s: usize },
        AvgPool { k: usize, s: usize },
        AvgAll,
        Tag(u32),
        Skip(u32),
        AddPrev(u32),
        Fc { w: Tensor<Bk, 2> },
    }

    pub struct BurnNet<Bk: Backend> {
        layers: Vec<L<Bk>>,
        mean: Tensor<Bk, 4>,
        dev: Bk::Device,
    }

    fn t<Bk: Backend, const D: usize>(v: &[f32], shape: [usize; D], dev: &Bk::Device) -> Tensor<Bk, D> {
        Tensor::from_data(TensorData::new(v.to_vec(), shape), dev)
    }

    fn pad_to<Bk: Backend>(x: Tensor<Bk, 4>, c: usize, h: usize, w: usize, dev: &Bk::Device) -> Tensor<Bk, 4> {
        let [n, xc, xh, xw] = x.dims();
        if (xc, xh, xw) == (c, h, w) {
            return x;
        }
        Tensor::zeros([n, c, h, w], dev).slice_assign([0..n, 0..xc, 0..xh, 0..xw], x)
    }

    impl<Bk: Backend> BurnNet<Bk> {
        pub fn new(net: &Network<f32>) -> Self {
            let dev = Bk::Device::default();
            let mut layers = Vec::new();
            for l in &net.layers {
                layers.push(match l {
                    Layer::Conv(c) => L::Conv {
                        w: t(&c.filters, [c.cout, c.cin, c.win.kh, c.win.kw], &dev),
                        b: t(&c.bias, [c.cout], &dev),
                        stride: c.win.sy,
                        pad: c.win.py,
                    },
                    Layer::Affine { gamma, beta } => L::Affine {
                        g: t(gamma, [1, gamma.len(), 1, 1], &dev),
                        b: t(beta, [1, beta.len(), 1, 1], &dev),
                    },
                    Layer::Relu => L::Relu,
                    Layer::MaxPool(w) => L::MaxPool { k: w.kh, s: w.sy },
                    Layer::AvgPool(w) if w.kh == 0 => L::AvgAll,
                    Layer::AvgPool(w) => L::AvgPool { k: w.kh, s: w.sy },
                    Layer::Tag(i) => L::Tag(*i),
                    Layer::Skip(i) => L::Skip(*i),
                    Layer::AddPrev(i) => L::AddPrev(*i),
                    Layer::FcNoBias { n_out, w } => L::Fc { w: t(w, [w.len() / n_out, *n_out], &dev) },
                });
            }
            let m = net.input.mean_rgb;
            let mean = t(&[m[0] as f32, m[1] as f32, m[2] as f32], [1, 3, 1, 1], &dev);
            BurnNet { layers, mean, dev }
        }

        pub fn input(&self, chip: &[f32]) -> Tensor<Bk, 4> {
            t::<Bk, 3>(chip, [150, 150, 3], &self.dev).permute([2, 0, 1]).unsqueeze::<4>()
        }

        pub fn forward(&self, x: Tensor<Bk, 4>) -> Tensor<Bk, 1> {
            let mut cur = (x - self.mean.clone()) / 256.0;
            let mut tags: Vec<(u32, Tensor<Bk, 4>)> = Vec::new();
            let mut fc_out = None;
            for l in &self.layers {
                let find = |id: u32| tags.iter().rev().find(|t| t.0 == id).map(|t| t.1.clone());
                cur = match l {
                    L::Conv { w, b, stride, pad } => conv2d(
                        cur,
                        w.clone(),
                        Some(b.clone()),
                        ConvOptions::new([*stride, *stride], [*pad, *pad], [1, 1], 1),
                    ),
                    L::Affine { g, b } => cur * g.clone() + b.clone(),
                    L::Relu => relu(cur),
                    L::MaxPool { k, s } => max_pool2d(cur, [*k, *k], [*s, *s], [0, 0], [1, 1], false),
                    L::AvgPool { k, s } => avg_pool2d(cur, [*k, *k], [*s, *s], [0, 0], true, false),
                    L::AvgAll => cur.mean_dim(3).mean_dim(2),
                    L::Tag(id) => {
                        let c = cur.clone();
                        tags.push((*id, c));
                        cur
                    }
                    L::Skip(id) => find(*id).expect("tag"),
                    L::AddPrev(id) => {
                        let o = find(*id).expect("tag");
                        let [_, c1, h1, w1] = cur.dims();
                        let [_, c2, h2, w2] = o.dims();
                        let (c, h, w) = (c1.max(c2), h1.max(h2), w1.max(w2));
                        pad_to(cur, c, h, w, &self.dev) + pad_to(o, c, h, w, &self.dev)
                    }
                    L::Fc { w } => {
                        let n = cur.dims().iter().product::<usize>();
                        let flat: Tensor<Bk, 2> = cur.clone().reshape([1, n]);
                        fc_out = Some(flat.matmul(w.clone()).reshape([w.dims()[1]]));
                        cur
                    }
                };
            }
            fc_out.expect("fc layer")
        }

        pub fn descriptor(&self, chip: &[f32]) -> Vec<f32> {
            self.forward(self.input(chip)).into_data().to_vec().expect("f32")
        }
    }

    impl BurnNet<B> {
        pub fn distance_gradient(&self, chip: &[f32], target: &[f32]) -> (f32, Vec<f32>) {
            let x = self.input(chip).require_grad();
            let y = self.forward(x.clone());
            let tt = t::<B, 1>(target, [target.len()], &self.dev);
            let d = (y - tt).powf_scalar(2.0).sum().sqrt();
            let grads = d.backward();
            let g = x.grad(&grads).expect("grad");
            let dv: Vec<f32> = d.into_data().to_vec().expect("f32");
            (dv[0], g.into_data().to_vec().expect("f32"))
        }
    }
}
