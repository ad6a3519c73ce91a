//! The two networks of paper §6.3 in the pix2pix shape (Isola et al. 2017), sized for
//! a 2048² map on two CPU cores: a small U-Net generator and a PatchGAN discriminator,
//! both on `hifihead_face::nn`'s convolution (im2col + GEMM, with its input and weight
//! gradients) and the ops of [`super::ops`]. No normalisation layers: the generator
//! runs on tiles, and per-tile statistics would show the tile grid.
//!
//! **Generator** (`widths = [w0, w1, w2, w3]`, `[4, 16, 24, 64]` by default
//! (`TrainOptions::widths`); every
//! activation a leaky ReLU of slope 0.2; `↓` space-to-depth + a 1×1 convolution (a 2×2
//! stride-2 convolution without im2col), `↑` a 1×1 convolution to 4× the channels +
//! depth-to-space (a transposed 2×2 stride-2 convolution); skips are added, not
//! concatenated, which keeps the decoder cheap; the one wide 3×3 layer, `d2`, works at
//! a quarter of the resolution):
//!
//! ```text
//! x (cin, H) ─e0 3×3→ a0 (w0, H) ─e1 ↓→ a1 (w1, H/2) ─e2 ↓→ a2 (w2, H/4) ─e3 ↓→ a3 (w3, H/8)
//! a3 ─up2 ↑→ + a2 ─d2 3×3→ ─up1 ↑→ + a1 ─up0 ↑→ + a0 ─out 1×1→ o (3, H)
//! y = x[r..r+3] + o      (a residual on the channels the network refines)
//! ```
//!
//! ≈ 0.96 k multiply-adds per texel at the default widths (3 input channels; 1.06 k
//! for 6; `w0 = 8` costs ≈ 30 % more time, most of it memory traffic at full
//! resolution, `w2 = 32` ≈ 10 % more) — sized for ≤ 2 s per 2048² map pair on two cores. The receptive field
//! stays within a 24-texel halo (tiled inference equals the whole-map result, tested).
//! `H` and `W` must be multiples of 8.
//!
//! **Discriminator** (conditional PatchGAN): `concat(condition, image)` → three 4×4
//! stride-2 convolutions (`w`, `2w`, `4w` channels) → a 3×3 convolution to one logit
//! per 8×8 patch.

use hifihead_core::SplitMix64;
use hifihead_face::nn::{Activation, Conv, Real, Tensor, Threads, Window};
use serde::{Deserialize, Serialize};

use super::ops::{add_assign, lrelu, lrelu_backward, pixel_shuffle, pixel_unshuffle};

/// The layer names of the generator, in parameter order.
pub const GENERATOR_LAYERS: [&str; 9] = ["e0", "e1", "e2", "e3", "up2", "d2", "up1", "up0", "out"];
/// The layer names of the discriminator, in parameter order.
pub const DISCRIMINATOR_LAYERS: [&str; 4] = ["d0", "d1", "d2", "d3"];

/// The shape of a generator.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct GeneratorConfig {
    /// Input channels (3: the albedo network; 6: the normal network's albedo + normal).
    pub in_channels: usize,
    /// The output is `x[residual_from..residual_from + 3]` plus the network's output.
    pub residual_from: usize,
    pub widths: [usize; 4],
}

/// The shape of a discriminator.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DiscriminatorConfig {
    /// Condition + image channels.
    pub in_channels: usize,
    pub width: usize,
}

/// Gradients of one layer: `(dW, db)` in the layer's filter layout.
pub type LayerGrad<T> = (Vec<T>, Vec<T>);

fn win(k: usize, s: usize, p: usize) -> Window {
    Window { kh: k, kw: k, sy: s, sx: s, py: p, px: p }
}

/// He-uniform initial weights for a leaky ReLU (`gain` scales them), zero bias; seeded.
fn conv_init<T: Real>(cin: usize, cout: usize, w: Window, gain: f64, rng: &mut SplitMix64) -> Conv<T> {
    let fan_in = (cin * w.kh * w.kw) as f64;
    let std = (2.0 / ((1.0 + super::ops::LEAK * super::ops::LEAK) * fan_in)).sqrt() * gain;
    let a = std * 3f64.sqrt();
    let filters = (0..cout * cin * w.kh * w.kw)
        .map(|_| T::c(((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * a))
        .collect();
    Conv { cout, cin, win: w, filters, bias: vec![T::zero(); cout] }
}

fn fwd<T: Real>(c: &Conv<T>, x: &Tensor<T>, threads: Threads) -> Result<Tensor<T>, String> {
    c.forward(x, Activation::Identity, &mut Vec::new(), threads)
        .ok_or_else(|| format!("a {}→{} convolution does not fit its input {}×{}×{}", c.cin, c.cout, x.c, x.h, x.w))
}

/// `(dW, db)` of `c` at input `x` and its input gradient (when `need_dx`).
fn bwd<T: Real>(
    c: &Conv<T>,
    x: &Tensor<T>,
    dy: &Tensor<T>,
    need_dx: bool,
    threads: Threads,
) -> (LayerGrad<T>, Option<Tensor<T>>) {
    let g = c
        .filter_gradient(x, dy, threads)
        .unwrap_or_else(|| (vec![T::zero(); c.filters.len()], vec![T::zero(); c.cout]));
    let dx = need_dx.then(|| c.backward(dy, x.h, x.w, &mut Vec::new(), threads));
    (g, dx)
}

/// The U-Net generator (module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct Generator<T> {
    pub config: GeneratorConfig,
    /// In [`GENERATOR_LAYERS`] order.
    pub layers: Vec<Conv<T>>,
}

/// What [`Generator::forward`] keeps for the backward pass.
#[derive(Clone, Debug)]
pub struct GeneratorCache<T> {
    x: Tensor<T>,
    a0: Tensor<T>,
    a1: Tensor<T>,
    a2: Tensor<T>,
    a3: Tensor<T>,
    p2: Tensor<T>,
    s2: Tensor<T>,
    b2: Tensor<T>,
    p1: Tensor<T>,
    s1: Tensor<T>,
    p0: Tensor<T>,
    s0: Tensor<T>,
}

impl<T: Real> Generator<T> {
    /// A freshly initialised (untrained) generator; the last layer starts at a tenth
    /// of the usual scale, so the network starts near the identity.
    pub fn new(config: GeneratorConfig, seed: u64) -> Self {
        let [w0, w1, w2, w3] = config.widths;
        let mut rng = SplitMix64::new(seed);
        let cin = config.in_channels;
        let layers = vec![
            conv_init(cin, w0, win(3, 1, 1), 1.0, &mut rng),
            conv_init(4 * w0, w1, win(1, 1, 0), 1.0, &mut rng),
            conv_init(4 * w1, w2, win(1, 1, 0), 1.0, &mut rng),
            conv_init(4 * w2, w3, win(1, 1, 0), 1.0, &mut rng),
            conv_init(w3, 4 * w2, win(1, 1, 0), 1.0, &mut rng),
            conv_init(w2, w2, win(3, 1, 1), 1.0, &mut rng),
            conv_init(w2, 4 * w1, win(1, 1, 0), 1.0, &mut rng),
            conv_init(w1, 4 * w0, win(1, 1, 0), 1.0, &mut rng),
            conv_init(w0, 3, win(1, 1, 0), 0.1, &mut rng),
        ];
        Generator { config, layers }
    }

    /// Checks an input's shape: `in_channels × H × W`, `H, W` positive multiples of 8.
    pub fn check_input(&self, c: usize, h: usize, w: usize) -> Result<(), String> {
        if c != self.config.in_channels {
            return Err(format!("the generator takes {} channels, got {c}", self.config.in_channels));
        }
        if h == 0 || w == 0 || !h.is_multiple_of(8) || !w.is_multiple_of(8) {
            return Err(format!("the generator's input must be a positive multiple of 8 on each side, got {w}×{h}"));
        }
        if self.config.residual_from + 3 > c {
            return Err(format!(
                "residual channels {}..{} outside {c}",
                self.config.residual_from,
                self.config.residual_from + 3
            ));
        }
        Ok(())
    }

    /// `y` (3 × H × W) and the cache of the backward pass.
    pub fn forward(&self, x: &Tensor<T>, threads: Threads) -> Result<(Tensor<T>, GeneratorCache<T>), String> {
        self.check_input(x.c, x.h, x.w)?;
        let l = &self.layers;
        let act = |mut t: Tensor<T>| {
            lrelu(&mut t);
            t
        };
        let a0 = act(fwd(&l[0], x, threads)?);
        let a1 = act(fwd(&l[1], &pixel_unshuffle(&a0), threads)?);
        let a2 = act(fwd(&l[2], &pixel_unshuffle(&a1), threads)?);
        let a3 = act(fwd(&l[3], &pixel_unshuffle(&a2), threads)?);
        let p2 = act(pixel_shuffle(&fwd(&l[4], &a3, threads)?));
        let mut s2 = p2.clone();
        add_assign(&mut s2, &a2);
        let b2 = act(fwd(&l[5], &s2, threads)?);
        let p1 = act(pixel_shuffle(&fwd(&l[6], &b2, threads)?));
        let mut s1 = p1.clone();
        add_assign(&mut s1, &a1);
        let p0 = act(pixel_shuffle(&fwd(&l[7], &s1, threads)?));
        let mut s0 = p0.clone();
        add_assign(&mut s0, &a0);
        let mut y = fwd(&l[8], &s0, threads)?;
        let r = self.config.residual_from;
        let plane = x.h * x.w;
        add_assign(&mut y, &Tensor { c: 3, h: x.h, w: x.w, data: x.data[r * plane..(r + 3) * plane].to_vec() });
        let cache = GeneratorCache { x: x.clone(), a0, a1, a2, a3, p2, s2, b2, p1, s1, p0, s0 };
        Ok((y, cache))
    }

    /// The output alone (inference): the same arithmetic as [`Generator::forward`]
    /// without keeping (or cloning) the activations for a backward pass.
    pub fn run(&self, x: &Tensor<T>, threads: Threads) -> Result<Tensor<T>, String> {
        self.check_input(x.c, x.h, x.w)?;
        let l = &self.layers;
        let act = |mut t: Tensor<T>| {
            lrelu(&mut t);
            t
        };
        let mut a0 = act(fwd(&l[0], x, threads)?);
        let mut a1 = act(fwd(&l[1], &pixel_unshuffle(&a0), threads)?);
        let mut a2 = act(fwd(&l[2], &pixel_unshuffle(&a1), threads)?);
        let a3 = act(fwd(&l[3], &pixel_unshuffle(&a2), threads)?);
        // Each skip sum in one pass: a += lrelu(shuffle(up(·))).
        shuffle_lrelu_add(&mut a2, &fwd(&l[4], &a3, threads)?);
        drop(a3);
        let b2 = act(fwd(&l[5], &a2, threads)?);
        drop(a2);
        shuffle_lrelu_add(&mut a1, &fwd(&l[6], &b2, threads)?);
        drop(b2);
        shuffle_lrelu_add(&mut a0, &fwd(&l[7], &a1, threads)?);
        drop(a1);
        let mut y = fwd(&l[8], &a0, threads)?;
        let r = self.config.residual_from;
        let plane = x.h * x.w;
        for (o, &v) in y.data.iter_mut().zip(&x.data[r * plane..(r + 3) * plane]) {
            *o += v;
        }
        Ok(y)
    }

    /// The gradients of every layer ([`GENERATOR_LAYERS`] order) for the output gradient
    /// `dy`, and the input gradient when `need_dx`.
    pub fn backward(
        &self,
        cache: &GeneratorCache<T>,
        dy: &Tensor<T>,
        need_dx: bool,
        threads: Threads,
    ) -> (Vec<LayerGrad<T>>, Option<Tensor<T>>) {
        let l = &self.layers;
        let c = cache;
        let mut grads: Vec<Option<LayerGrad<T>>> = vec![None; l.len()];
        // out: y = conv(s0) + x[r..r+3].
        let (g, ds0) = bwd(&l[8], &c.s0, dy, true, threads);
        grads[8] = Some(g);
        let ds0 = ds0.unwrap_or_else(|| Tensor::zeros(c.s0.c, c.s0.h, c.s0.w));
        // s0 = p0 + a0.
        let mut da0 = ds0.clone();
        let mut dp0 = ds0;
        lrelu_backward(&mut dp0, &c.p0);
        let (g, ds1) = bwd(&l[7], &c.s1, &pixel_unshuffle(&dp0), true, threads);
        grads[7] = Some(g);
        let ds1 = ds1.unwrap_or_else(|| Tensor::zeros(c.s1.c, c.s1.h, c.s1.w));
        // s1 = p1 + a1.
        let mut da1 = ds1.clone();
        let mut dp1 = ds1;
        lrelu_backward(&mut dp1, &c.p1);
        let (g, db2) = bwd(&l[6], &c.b2, &pixel_unshuffle(&dp1), true, threads);
        grads[6] = Some(g);
        let mut db2 = db2.unwrap_or_else(|| Tensor::zeros(c.b2.c, c.b2.h, c.b2.w));
        lrelu_backward(&mut db2, &c.b2);
        let (g, ds2) = bwd(&l[5], &c.s2, &db2, true, threads);
        grads[5] = Some(g);
        let ds2 = ds2.unwrap_or_else(|| Tensor::zeros(c.s2.c, c.s2.h, c.s2.w));
        // s2 = p2 + a2.
        let mut da2 = ds2.clone();
        let mut dp2 = ds2;
        lrelu_backward(&mut dp2, &c.p2);
        let (g, da3) = bwd(&l[4], &c.a3, &pixel_unshuffle(&dp2), true, threads);
        grads[4] = Some(g);
        let mut da3 = da3.unwrap_or_else(|| Tensor::zeros(c.a3.c, c.a3.h, c.a3.w));
        lrelu_backward(&mut da3, &c.a3);
        // e_k = conv1×1(unshuffle(a_{k−1})): the input gradient goes back through shuffle.
        let (g, d) = bwd(&l[3], &pixel_unshuffle(&c.a2), &da3, true, threads);
        grads[3] = Some(g);
        if let Some(d) = d {
            add_assign(&mut da2, &pixel_shuffle(&d));
        }
        lrelu_backward(&mut da2, &c.a2);
        let (g, d) = bwd(&l[2], &pixel_unshuffle(&c.a1), &da2, true, threads);
        grads[2] = Some(g);
        if let Some(d) = d {
            add_assign(&mut da1, &pixel_shuffle(&d));
        }
        lrelu_backward(&mut da1, &c.a1);
        let (g, d) = bwd(&l[1], &pixel_unshuffle(&c.a0), &da1, true, threads);
        grads[1] = Some(g);
        if let Some(d) = d {
            add_assign(&mut da0, &pixel_shuffle(&d));
        }
        lrelu_backward(&mut da0, &c.a0);
        let (g, dx) = bwd(&l[0], &c.x, &da0, need_dx, threads);
        grads[0] = Some(g);
        let dx = dx.map(|mut dx| {
            let r = self.config.residual_from;
            let plane = dx.h * dx.w;
            for (d, &g) in dx.data[r * plane..(r + 3) * plane].iter_mut().zip(&dy.data) {
                *d += g;
            }
            dx
        });
        (grads.into_iter().map(|g| g.unwrap_or_default()).collect(), dx)
    }
}

/// The conditional PatchGAN discriminator (module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct Discriminator<T> {
    pub config: DiscriminatorConfig,
    /// In [`DISCRIMINATOR_LAYERS`] order.
    pub layers: Vec<Conv<T>>,
}

/// What [`Discriminator::forward`] keeps for the backward pass.
#[derive(Clone, Debug)]
pub struct DiscriminatorCache<T> {
    x: Tensor<T>,
    a: [Tensor<T>; 3],
}

impl<T: Real> Discriminator<T> {
    pub fn new(config: DiscriminatorConfig, seed: u64) -> Self {
        let w = config.width;
        let mut rng = SplitMix64::new(seed);
        let layers = vec![
            conv_init(config.in_channels, w, win(4, 2, 1), 1.0, &mut rng),
            conv_init(w, 2 * w, win(4, 2, 1), 1.0, &mut rng),
            conv_init(2 * w, 4 * w, win(4, 2, 1), 1.0, &mut rng),
            conv_init(4 * w, 1, win(3, 1, 1), 1.0, &mut rng),
        ];
        Discriminator { config, layers }
    }

    /// One logit per 8×8 patch (`1 × H/8 × W/8`) for `x = concat(condition, image)`.
    pub fn forward(&self, x: &Tensor<T>, threads: Threads) -> Result<(Tensor<T>, DiscriminatorCache<T>), String> {
        if x.c != self.config.in_channels || !x.h.is_multiple_of(8) || !x.w.is_multiple_of(8) || x.h == 0 || x.w == 0 {
            return Err(format!(
                "the discriminator takes {} channels, sides multiples of 8; got {}×{}×{}",
                self.config.in_channels, x.c, x.h, x.w
            ));
        }
        let l = &self.layers;
        let mut a0 = fwd(&l[0], x, threads)?;
        lrelu(&mut a0);
        let mut a1 = fwd(&l[1], &a0, threads)?;
        lrelu(&mut a1);
        let mut a2 = fwd(&l[2], &a1, threads)?;
        lrelu(&mut a2);
        let z = fwd(&l[3], &a2, threads)?;
        Ok((z, DiscriminatorCache { x: x.clone(), a: [a0, a1, a2] }))
    }

    /// Layer gradients for the logit gradient `dz`, and the input gradient when `need_dx`.
    pub fn backward(
        &self,
        cache: &DiscriminatorCache<T>,
        dz: &Tensor<T>,
        need_dx: bool,
        threads: Threads,
    ) -> (Vec<LayerGrad<T>>, Option<Tensor<T>>) {
        let l = &self.layers;
        let [a0, a1, a2] = &cache.a;
        let (g3, d) = bwd(&l[3], a2, dz, true, threads);
        let mut d = d.unwrap_or_else(|| Tensor::zeros(a2.c, a2.h, a2.w));
        lrelu_backward(&mut d, a2);
        let (g2, d) = bwd(&l[2], a1, &d, true, threads);
        let mut d = d.unwrap_or_else(|| Tensor::zeros(a1.c, a1.h, a1.w));
        lrelu_backward(&mut d, a1);
        let (g1, d) = bwd(&l[1], a0, &d, true, threads);
        let mut d = d.unwrap_or_else(|| Tensor::zeros(a0.c, a0.h, a0.w));
        lrelu_backward(&mut d, a0);
        let (g0, dx) = bwd(&l[0], &cache.x, &d, need_dx, threads);
        (vec![g0, g1, g2, g3], dx)
    }
}

/// Multiply-adds per output texel of a generator (its cost; the module doc's figure).
pub fn generator_macs_per_texel(config: &GeneratorConfig) -> f64 {
    let [w0, w1, w2, w3] = config.widths.map(|w| w as f64);
    let cin = config.in_channels as f64;
    9.0 * cin * w0
        + 4.0 * w0 * w1 / 4.0
        + 4.0 * w1 * w2 / 16.0
        + 4.0 * w2 * w3 / 64.0
        + w3 * 4.0 * w2 / 64.0
        + 9.0 * w2 * w2 / 16.0
        + w2 * 4.0 * w1 / 16.0
        + w1 * 4.0 * w0 / 4.0
        + w0 * 3.0
}

/// `a += lrelu(shuffle(c))` in one pass (inference; `c` has 4× `a`'s channels at half
/// its size).
fn shuffle_lrelu_add<T: Real>(a: &mut Tensor<T>, c: &Tensor<T>) {
    let (h, w) = (c.h, c.w);
    let leak = T::c(super::ops::LEAK);
    for ci in 0..a.c {
        for dy in 0..2 {
            for dx in 0..2 {
                let src = &c.data[(4 * ci + 2 * dy + dx) * h * w..][..h * w];
                for i in 0..h {
                    let row = &mut a.data[(ci * 2 * h + 2 * i + dy) * 2 * w..][..2 * w];
                    for (j, &v) in src[i * w..(i + 1) * w].iter().enumerate() {
                        row[2 * j + dx] += if v < T::zero() { v * leak } else { v };
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tensor(c: usize, h: usize, w: usize, seed: u64) -> Tensor<f64> {
        let mut rng = SplitMix64::new(seed);
        Tensor {
            c,
            h,
            w,
            data: (0..c * h * w).map(|_| (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 0.5).collect(),
        }
    }

    fn dot(a: &Tensor<f64>, b: &Tensor<f64>) -> f64 {
        a.data.iter().zip(&b.data).map(|(x, y)| x * y).sum()
    }

    /// Checks the backward of `L(θ, x) = <r, f(θ, x)>` against central differences on
    /// every `stride`-th weight, every bias and a few inputs. The networks are piecewise
    /// linear in x (leaky ReLUs) and polynomial in θ between kinks; ε = 1e-6 on random
    /// data stays away from the kinks, so the difference quotient matches to ~1e-7.
    fn check(
        layers: &mut Vec<Conv<f64>>,
        x: &Tensor<f64>,
        r: &Tensor<f64>,
        f: &dyn Fn(&Vec<Conv<f64>>, &Tensor<f64>) -> Tensor<f64>,
        grads: &[LayerGrad<f64>],
        dx: &Tensor<f64>,
    ) {
        let eps = 1e-6;
        let tol = |fd: f64| 1e-6 * (1.0 + fd.abs());
        for li in 0..layers.len() {
            let n = layers[li].filters.len();
            for i in (0..n).step_by((n / 7).max(1)) {
                let w0 = layers[li].filters[i];
                layers[li].filters[i] = w0 + eps;
                let lp = dot(r, &f(layers, x));
                layers[li].filters[i] = w0 - eps;
                let lm = dot(r, &f(layers, x));
                layers[li].filters[i] = w0;
                let fd = (lp - lm) / (2.0 * eps);
                assert!((fd - grads[li].0[i]).abs() < tol(fd), "layer {li} w{i}: {} vs fd {fd}", grads[li].0[i]);
            }
            for i in 0..layers[li].bias.len() {
                let b0 = layers[li].bias[i];
                layers[li].bias[i] = b0 + eps;
                let lp = dot(r, &f(layers, x));
                layers[li].bias[i] = b0 - eps;
                let lm = dot(r, &f(layers, x));
                layers[li].bias[i] = b0;
                let fd = (lp - lm) / (2.0 * eps);
                assert!((fd - grads[li].1[i]).abs() < tol(fd), "layer {li} b{i}: {} vs fd {fd}", grads[li].1[i]);
            }
        }
        for i in (0..x.len()).step_by(37) {
            let mut xp = x.clone();
            xp.data[i] += eps;
            let mut xm = x.clone();
            xm.data[i] -= eps;
            let fd = (dot(r, &f(layers, &xp)) - dot(r, &f(layers, &xm))) / (2.0 * eps);
            assert!((fd - dx.data[i]).abs() < tol(fd), "x{i}: {} vs fd {fd}", dx.data[i]);
        }
    }

    #[test]
    fn generator_gradients_match_finite_differences() {
        let config = GeneratorConfig { in_channels: 6, residual_from: 3, widths: [3, 4, 4, 5] };
        let mut g = Generator::<f64>::new(config, 3);
        // Non-zero biases, so that every bias gradient is exercised off zero.
        for (k, l) in g.layers.iter_mut().enumerate() {
            l.bias.iter_mut().enumerate().for_each(|(i, b)| *b = 0.01 * ((i + k) % 5) as f64 - 0.02);
        }
        let x = tensor(6, 16, 24, 1);
        let r = tensor(3, 16, 24, 2);
        let (_, cache) = g.forward(&x, Threads::One).unwrap();
        let (grads, dx) = g.backward(&cache, &r, true, Threads::One);
        let f = |layers: &Vec<Conv<f64>>, x: &Tensor<f64>| {
            Generator { config, layers: layers.clone() }.run(x, Threads::One).unwrap()
        };
        check(&mut g.layers, &x, &r, &f, &grads, &dx.unwrap());
    }

    #[test]
    fn discriminator_gradients_match_finite_differences() {
        let config = DiscriminatorConfig { in_channels: 4, width: 3 };
        let mut d = Discriminator::<f64>::new(config, 5);
        let x = tensor(4, 16, 16, 7);
        let r = tensor(1, 2, 2, 8);
        let (z, cache) = d.forward(&x, Threads::One).unwrap();
        assert_eq!(z.dims(), (1, 2, 2));
        let (grads, dx) = d.backward(&cache, &r, true, Threads::One);
        let f = |layers: &Vec<Conv<f64>>, x: &Tensor<f64>| {
            Discriminator { config, layers: layers.clone() }.forward(x, Threads::One).unwrap().0
        };
        check(&mut d.layers, &x, &r, &f, &grads, &dx.unwrap());
    }

    #[test]
    fn shapes_are_checked_and_the_cost_is_as_documented() {
        let g = Generator::<f32>::new(GeneratorConfig { in_channels: 3, residual_from: 0, widths: [8, 16, 32, 64] }, 1);
        assert!(g.run(&Tensor::zeros(3, 12, 16), Threads::One).is_err());
        assert!(g.run(&Tensor::zeros(4, 16, 16), Threads::One).is_err());
        assert_eq!(g.run(&Tensor::zeros(3, 16, 24), Threads::One).unwrap().dims(), (3, 16, 24));
        // The inference path is the training forward's arithmetic.
        let x =
            Tensor { c: 3, h: 24, w: 16, data: (0..3 * 24 * 16).map(|i| ((i * 31) % 17) as f32 * 0.1 - 0.8).collect() };
        assert_eq!(g.run(&x, Threads::One).unwrap(), g.forward(&x, Threads::One).unwrap().0);
        let macs = generator_macs_per_texel(&g.config);
        assert!((1500.0..1700.0).contains(&macs), "{macs}");
        // The default widths (the module doc's ≈ 0.96 k).
        let default = GeneratorConfig { widths: crate::detail_net::TrainOptions::default().widths, ..g.config };
        assert!((900.0..1000.0).contains(&generator_macs_per_texel(&default)));
    }
}
