//! A dlib-style layer list (input → output order) with a forward pass that keeps what
//! the backward pass needs, and the backward pass for the gradient with respect to the
//! network input (weights are constants: no weight gradients are formed).
//!
//! Tags, skips and `add_prev` follow dlib: `Tag(id)` names the current tensor, `Skip(id)`
//! continues from the most recent tensor tagged `id`, `AddPrev(id)` adds it (zero-padded
//! to the larger size, dlib's `tt::add`).

use super::ops;
use crate::nn::{self, Activation, Conv, Real, Tensor, Threads, Window};

/// One layer, as dlib defines it.
#[derive(Clone, Debug, PartialEq)]
pub enum Layer<T> {
    Conv(Conv<T>),
    /// `y = γ x + β`, per channel (or per element when γ has the tensor's length).
    Affine {
        gamma: Vec<T>,
        beta: Vec<T>,
    },
    Relu,
    /// Window size 0 = the whole input (`max_pool_everything`).
    MaxPool(Window),
    /// Window size 0 = the whole input (`avg_pool_everything`).
    AvgPool(Window),
    Tag(u32),
    Skip(u32),
    AddPrev(u32),
    /// `y = xᵀ W`, `W` is `n_in × n_out` row-major.
    FcNoBias {
        n_out: usize,
        w: Vec<T>,
    },
}

/// dlib's `input_rgb_image`: `x = (pixel − mean) / 256` per channel, pixels in 0..=255.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InputNorm {
    pub mean_rgb: [f64; 3],
    pub scale: f64,
}

impl Default for InputNorm {
    fn default() -> Self {
        // dlib/dnn/input.h: avg_red 122.782, avg_green 117.001, avg_blue 104.298; divided by 256.
        InputNorm { mean_rgb: [122.782, 117.001, 104.298], scale: 1.0 / 256.0 }
    }
}

/// Why a forward pass could not run (the tensor shapes do not fit the layers).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ShapeMismatch {
    pub layer: usize,
    pub what: String,
    pub input: (usize, usize, usize),
}

/// A network: its layers and its input normalisation.
#[derive(Clone, Debug)]
pub struct Network<T> {
    pub layers: Vec<Layer<T>>,
    pub input: InputNorm,
    pub threads: Threads,
}

/// What the forward pass keeps: every layer's output (index 0 is the network input)
/// and the max-pool arg-maxima.
#[derive(Clone, Debug)]
pub struct Trace<T> {
    /// `acts[0]` = normalised input, `acts[i + 1]` = output of layer `i`.
    pub acts: Vec<Tensor<T>>,
    /// For each layer, the index into `acts` its input came from.
    pub inputs: Vec<usize>,
    /// For `AddPrev`/`Skip`: the index into `acts` of the tagged tensor.
    pub tagged: Vec<Option<usize>>,
    argmax: Vec<Option<Vec<usize>>>,
}

impl<T: Real> Trace<T> {
    pub fn output(&self) -> &Tensor<T> {
        // acts always holds the input.
        &self.acts[self.acts.len() - 1]
    }
}

impl<T: Real> Network<T> {
    pub fn new(layers: Vec<Layer<T>>) -> Self {
        Network { layers, input: InputNorm::default(), threads: Threads::One }
    }

    /// Converts an interleaved RGB image (`h × w × 3`, values 0..=255) to the input tensor.
    pub fn input_tensor(&self, rgb: &[T], w: usize, h: usize) -> Tensor<T> {
        let mut x = Tensor::zeros(3, h, w);
        let s = T::from(self.input.scale).unwrap_or_else(T::one);
        for c in 0..3 {
            let m = T::from(self.input.mean_rgb[c]).unwrap_or_else(T::zero);
            let plane = &mut x.data[c * h * w..(c + 1) * h * w];
            for (i, v) in plane.iter_mut().enumerate() {
                *v = (rgb[i * 3 + c] - m) * s;
            }
        }
        x
    }

    /// The adjoint of [`Network::input_tensor`]: gradient on the interleaved RGB pixels.
    pub fn input_gradient(&self, dx: &Tensor<T>) -> Vec<T> {
        let (h, w) = (dx.h, dx.w);
        let s = T::from(self.input.scale).unwrap_or_else(T::one);
        let mut g = vec![T::zero(); h * w * 3];
        for c in 0..3.min(dx.c) {
            for i in 0..h * w {
                g[i * 3 + c] = dx.data[c * h * w + i] * s;
            }
        }
        g
    }

    /// Forward pass from a network-input tensor.
    pub fn forward(&self, x: Tensor<T>) -> Result<Trace<T>, ShapeMismatch> {
        let n = self.layers.len();
        let mut acts = Vec::with_capacity(n + 1);
        acts.push(x);
        let mut inputs = Vec::with_capacity(n);
        let mut tagged = Vec::with_capacity(n);
        let mut argmax = Vec::with_capacity(n);
        let mut tags: Vec<(u32, usize)> = Vec::new();
        let mut scratch = Vec::new();
        let mut cur = 0usize;
        for (li, layer) in self.layers.iter().enumerate() {
            let x = &acts[cur];
            let bad = |what: &str| ShapeMismatch { layer: li, what: what.to_string(), input: x.dims() };
            let find_tag = |id: u32| tags.iter().rev().find(|t| t.0 == id).map(|t| t.1);
            let mut tag_ix = None;
            let mut am = None;
            let y = match layer {
                Layer::Conv(conv) => {
                    conv.forward(x, Activation::Identity, &mut scratch, self.threads).ok_or_else(|| bad("conv"))?
                }
                Layer::Affine { gamma, beta } => ops::affine_forward(x, gamma, beta).ok_or_else(|| bad("affine"))?,
                Layer::Relu => nn::relu_forward(x),
                Layer::MaxPool(win) => {
                    let (y, a) = nn::max_pool_forward(x, win).ok_or_else(|| bad("max_pool"))?;
                    am = Some(a);
                    y
                }
                Layer::AvgPool(win) => nn::avg_pool_forward(x, win).ok_or_else(|| bad("avg_pool"))?,
                Layer::Tag(id) => {
                    tags.push((*id, acts.len()));
                    x.clone()
                }
                Layer::Skip(id) => {
                    let t = find_tag(*id).ok_or_else(|| bad("skip without tag"))?;
                    tag_ix = Some(t);
                    acts[t].clone()
                }
                Layer::AddPrev(id) => {
                    let t = find_tag(*id).ok_or_else(|| bad("add_prev without tag"))?;
                    tag_ix = Some(t);
                    ops::add_padded(x, &acts[t])
                }
                Layer::FcNoBias { n_out, w } => ops::fc_forward(x, w, *n_out, self.threads).ok_or_else(|| bad("fc"))?,
            };
            inputs.push(cur);
            tagged.push(tag_ix);
            argmax.push(am);
            acts.push(y);
            cur = acts.len() - 1;
        }
        Ok(Trace { acts, inputs, tagged, argmax })
    }

    /// Gradient with respect to the network input tensor, given `d(out)`.
    pub fn backward(&self, trace: &Trace<T>, d_out: &Tensor<T>) -> Tensor<T> {
        let n = self.layers.len();
        let mut grads: Vec<Option<Tensor<T>>> = vec![None; n + 1];
        grads[n] = Some(d_out.clone());
        let mut scratch = Vec::new();
        let accumulate = |grads: &mut Vec<Option<Tensor<T>>>, i: usize, g: Tensor<T>| match &mut grads[i] {
            Some(acc) => acc.data.iter_mut().zip(&g.data).for_each(|(a, &b)| *a += b),
            slot @ None => *slot = Some(g),
        };
        for li in (0..n).rev() {
            let Some(dy) = grads[li + 1].take() else { continue };
            let src = trace.inputs[li];
            let x_dims = trace.acts[src].dims();
            match &self.layers[li] {
                Layer::Conv(conv) => {
                    let dx = conv.backward(&dy, x_dims.1, x_dims.2, &mut scratch, self.threads);
                    accumulate(&mut grads, src, dx);
                }
                Layer::Affine { gamma, .. } => accumulate(&mut grads, src, ops::affine_backward(&dy, gamma)),
                Layer::Relu => accumulate(&mut grads, src, ops::relu_backward(&dy, &trace.acts[li + 1])),
                Layer::MaxPool(_) => {
                    if let Some(arg) = &trace.argmax[li] {
                        accumulate(&mut grads, src, ops::max_pool_backward(&dy, arg, x_dims));
                    }
                }
                Layer::AvgPool(win) => accumulate(&mut grads, src, ops::avg_pool_backward(&dy, win, x_dims)),
                Layer::Tag(_) => accumulate(&mut grads, src, dy),
                Layer::Skip(_) => {
                    if let Some(t) = trace.tagged[li] {
                        accumulate(&mut grads, t, dy);
                    }
                }
                Layer::AddPrev(_) => {
                    if let Some(t) = trace.tagged[li] {
                        let t_dims = trace.acts[t].dims();
                        accumulate(&mut grads, t, ops::crop_to(&dy, t_dims));
                    }
                    accumulate(&mut grads, src, ops::crop_to(&dy, x_dims));
                }
                Layer::FcNoBias { w, .. } => {
                    accumulate(&mut grads, src, ops::fc_backward(&dy, w, x_dims, self.threads));
                }
            }
        }
        let d = trace.acts[0].dims();
        grads[0].take().unwrap_or_else(|| Tensor::zeros(d.0, d.1, d.2))
    }

    /// Number of learned numbers.
    pub fn num_params(&self) -> usize {
        self.layers
            .iter()
            .map(|l| match l {
                Layer::Conv(c) => c.filters.len() + c.bias.len(),
                Layer::Affine { gamma, beta } => gamma.len() + beta.len(),
                Layer::FcNoBias { w, .. } => w.len(),
                _ => 0,
            })
            .sum()
    }

    /// The same network in another precision.
    pub fn cast<U: Real>(&self) -> Network<U> {
        let cv = |v: &[T]| v.iter().map(|&x| U::from(x).unwrap_or_else(U::zero)).collect::<Vec<U>>();
        let layers = self
            .layers
            .iter()
            .map(|l| match l {
                Layer::Conv(c) => Layer::Conv(Conv {
                    cout: c.cout,
                    cin: c.cin,
                    win: c.win,
                    filters: cv(&c.filters),
                    bias: cv(&c.bias),
                }),
                Layer::Affine { gamma, beta } => Layer::Affine { gamma: cv(gamma), beta: cv(beta) },
                Layer::Relu => Layer::Relu,
                Layer::MaxPool(w) => Layer::MaxPool(*w),
                Layer::AvgPool(w) => Layer::AvgPool(*w),
                Layer::Tag(i) => Layer::Tag(*i),
                Layer::Skip(i) => Layer::Skip(*i),
                Layer::AddPrev(i) => Layer::AddPrev(*i),
                Layer::FcNoBias { n_out, w } => Layer::FcNoBias { n_out: *n_out, w: cv(w) },
            })
            .collect();
        Network { layers, input: self.input, threads: self.threads }
    }
}
