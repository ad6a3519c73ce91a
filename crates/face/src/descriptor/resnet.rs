//! The architecture of `dlib_face_recognition_resnet_model_v1` (dlib's
//! `dnn_face_recognition_ex.cpp`, `anet_type`), written out as a layer list in
//! input → output order:
//!
//! ```text
//! input_rgb_image_sized<150>
//! con<32,7,7,2,2> affine relu max_pool<3,3,2,2>
//! alevel4: 3 × ares<32>
//! alevel3: ares_down<64>  + 3 × ares<64>
//! alevel2: ares_down<128> + 2 × ares<128>
//! alevel1: ares_down<256> + 2 × ares<256>
//! alevel0: ares_down<256>
//! avg_pool_everything fc_no_bias<128>        (loss_metric: the fc output is the descriptor)
//!
//! ares<N>      = relu(add_prev1(block<N,1>(tag1(x))))
//! ares_down<N> = relu(add_prev2(avg_pool<2,2,2,2>(skip1(tag2(block<N,2>(tag1(x)))))))
//! block<N,s>   = affine(con<N,3,3,1,1>(relu(affine(con<N,3,3,s,s>(x)))))
//! ```
//!
//! dlib pads a convolution or pooling by `k/2` when its stride is 1 and by 0 otherwise.
//! Spatial sizes: 150 → 72 → 35 → 17 → 8 → 3 (conv) / 4 (pool; add_prev zero-pads to 4)
//! → 1 / 2 → 2 → global average.

use super::net::{Layer, Network};
use crate::nn::{Conv, Real, Window};

/// Input chip size of the network.
pub const CHIP_SIZE: usize = 150;
/// Length of the descriptor.
pub const DESCRIPTOR_LEN: usize = 128;

fn window(k: usize, s: usize) -> Window {
    let p = if s == 1 { k / 2 } else { 0 };
    Window { kh: k, kw: k, sy: s, sx: s, py: p, px: p }
}

/// Where every learned tensor's numbers come from, in layer order.
pub trait ParamSource<T> {
    /// Filters (`cout·cin·k·k`) and bias (`cout`).
    fn conv(&mut self, cout: usize, cin: usize, k: usize) -> (Vec<T>, Vec<T>);
    /// γ and β, `c` each.
    fn affine(&mut self, c: usize) -> (Vec<T>, Vec<T>);
    /// `n_in × n_out`.
    fn fc(&mut self, n_in: usize, n_out: usize) -> Vec<T>;
}

fn push_conv<T: Real, S: ParamSource<T>>(
    l: &mut Vec<Layer<T>>,
    src: &mut S,
    cout: usize,
    cin: usize,
    k: usize,
    s: usize,
) {
    let (filters, bias) = src.conv(cout, cin, k);
    l.push(Layer::Conv(Conv { cout, cin, win: window(k, s), filters, bias }));
    let (gamma, beta) = src.affine(cout);
    l.push(Layer::Affine { gamma, beta });
}

fn push_block<T: Real, S: ParamSource<T>>(l: &mut Vec<Layer<T>>, src: &mut S, cin: usize, n: usize, s: usize) {
    push_conv(l, src, n, cin, 3, s);
    l.push(Layer::Relu);
    push_conv(l, src, n, n, 3, 1);
}

/// Builds the layer list with parameters from `src` (asked for in layer order).
pub fn build<T: Real, S: ParamSource<T>>(src: &mut S) -> Network<T> {
    let mut l: Vec<Layer<T>> = Vec::new();
    push_conv(&mut l, src, 32, 3, 7, 2);
    l.push(Layer::Relu);
    l.push(Layer::MaxPool(window(3, 2)));
    let mut c = 32;
    // (filters, repeats of ares after the optional ares_down, has ares_down)
    let levels: [(usize, usize, bool); 5] =
        [(32, 3, false), (64, 3, true), (128, 2, true), (256, 2, true), (256, 0, true)];
    for (n, reps, down) in levels {
        if down {
            l.push(Layer::Tag(1));
            push_block(&mut l, src, c, n, 2);
            l.push(Layer::Tag(2));
            l.push(Layer::Skip(1));
            l.push(Layer::AvgPool(Window { kh: 2, kw: 2, sy: 2, sx: 2, py: 0, px: 0 }));
            l.push(Layer::AddPrev(2));
            l.push(Layer::Relu);
            c = n;
        }
        for _ in 0..reps {
            l.push(Layer::Tag(1));
            push_block(&mut l, src, c, n, 1);
            l.push(Layer::AddPrev(1));
            l.push(Layer::Relu);
        }
    }
    l.push(Layer::AvgPool(Window { kh: 0, kw: 0, sy: 1, sx: 1, py: 0, px: 0 }));
    l.push(Layer::FcNoBias { n_out: DESCRIPTOR_LEN, w: src.fc(c, DESCRIPTOR_LEN) });
    Network::new(l)
}

/// Deterministic pseudo-random parameters (a SplitMix64 stream): He-scaled filters,
/// γ ≈ 0.5–1, small β — a network of the right shape whose activations stay finite,
/// for benchmarks and gradient tests before (or without) the released weights.
#[derive(Clone, Debug)]
pub struct RandomParams {
    rng: hifihead_core::SplitMix64,
}

impl RandomParams {
    pub fn new(seed: u64) -> Self {
        RandomParams { rng: hifihead_core::SplitMix64::new(seed ^ 0x9E37_79B9_7F4A_7C15) }
    }
    /// Uniform in [−1, 1).
    pub fn uniform(&mut self) -> f64 {
        let z = self.rng.next_u64();
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
    fn vec<T: Real>(&mut self, n: usize, scale: f64, offset: f64) -> Vec<T> {
        (0..n).map(|_| T::from(offset + scale * self.uniform()).unwrap_or_else(T::zero)).collect()
    }
}

impl<T: Real> ParamSource<T> for RandomParams {
    fn conv(&mut self, cout: usize, cin: usize, k: usize) -> (Vec<T>, Vec<T>) {
        let fan_in = (cin * k * k) as f64;
        // Uniform[−a, a] has variance a²/3; He: variance 2/fan_in.
        let a = (6.0 / fan_in).sqrt();
        (self.vec(cout * cin * k * k, a, 0.0), self.vec(cout, 0.01, 0.0))
    }
    fn affine(&mut self, c: usize) -> (Vec<T>, Vec<T>) {
        (self.vec(c, 0.25, 0.75), self.vec(c, 0.05, 0.0))
    }
    fn fc(&mut self, n_in: usize, n_out: usize) -> Vec<T> {
        self.vec(n_in * n_out, (3.0 / n_in as f64).sqrt(), 0.0)
    }
}

/// The architecture with random parameters (see [`RandomParams`]).
pub fn random_network<T: Real>(seed: u64) -> Network<T> {
    build(&mut RandomParams::new(seed))
}
