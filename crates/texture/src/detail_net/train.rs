//! Training of the two detail networks (paper §6.3): one step draws a pair, crops it,
//! augments it ([`super::augment`]) and updates, for each network, the discriminator
//! then the generator with Adam (pix2pix: lr 2e-4, β₁ 0.5, β₂ 0.999).
//!
//! * albedo network: `G_a(fitted albedo)`, loss `100 · L1 + 1 · GAN + 0.001 · TV`;
//! * normal network: `G_n(albedo ‖ fitted normal)`, loss `100 · L1 + 1 · GAN + 0.001 ·
//!   cosine`. During training its albedo input is the *target* albedo (the refined
//!   albedo it will see at inference, without the albedo network's current errors).
//!
//! Losses count inside the pair's mask (the discriminator's patches weighted by the
//! mask's mean over each 8×8 patch). A [`Trainer`] saves to one safetensors file (both
//! networks, both discriminators, the Adam moments, the step; the options in the
//! header) and resumes from it exactly: the step's random draws depend on the seed and
//! the step number only.

use std::collections::HashMap;
use std::path::Path;

use hifihead_core::SplitMix64;
use hifihead_face::nn::{Conv, Tensor, Threads};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};

use super::augment::{colour_stats, colour_transfer, labels_present, replace_region, AugmentOptions};
use super::dataset::{Dataset, Sample};
use super::loss::{bce_with_logits, cosine, l1, total_variation};
use super::net::{
    Discriminator, DiscriminatorConfig, Generator, GeneratorConfig, LayerGrad, DISCRIMINATOR_LAYERS, GENERATOR_LAYERS,
};
use super::ops::{channels, concat, downsample_mean};
use super::{DetailNetError, Result};

/// The metadata key of a checkpoint's header.
pub const META_KEY: &str = "hifihead_detail";
/// What a checkpoint's header says it is.
pub const FORMAT: &str = "hifihead-detail-networks";
pub const FORMAT_VERSION: u32 = 1;

/// The weights of one network's loss.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossWeights {
    pub l1: f64,
    pub gan: f64,
    /// TV (albedo) or cosine distance (normal).
    pub extra: f64,
}

/// The paper's weights: L1 100, GAN 1, TV / cosine 0.001.
pub const PAPER_WEIGHTS: LossWeights = LossWeights { l1: 100.0, gan: 1.0, extra: 0.001 };

/// Options of training (stored in the checkpoint).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainOptions {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    /// Side of the random square crop of each step (a multiple of 8; cut to the map size).
    pub crop: usize,
    pub seed: u64,
    pub augment: AugmentOptions,
    pub albedo_weights: LossWeights,
    pub normal_weights: LossWeights,
    /// Generator widths (both networks).
    pub widths: [usize; 4],
    /// Discriminator base width.
    pub disc_width: usize,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            lr: 2e-4,
            beta1: 0.5,
            beta2: 0.999,
            crop: 256,
            seed: 0x00de_7a11,
            augment: AugmentOptions::default(),
            albedo_weights: PAPER_WEIGHTS,
            normal_weights: PAPER_WEIGHTS,
            widths: [4, 16, 24, 64],
            disc_width: 16,
        }
    }
}

/// One network's losses at a step (before its update).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NetLosses {
    pub l1: f64,
    /// The generator's adversarial loss.
    pub gan: f64,
    /// TV (albedo) or cosine distance (normal).
    pub extra: f64,
    /// `w_l1 · l1 + w_gan · gan + w_extra · extra`.
    pub total: f64,
    /// The discriminator's loss.
    pub discriminator: f64,
}

/// Both networks' losses at a step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepLosses {
    /// The step number (1 = the first update).
    pub step: u64,
    pub albedo: NetLosses,
    pub normal: NetLosses,
}

/// Adam's moments for a list of layers (filters then bias per layer).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AdamState {
    pub t: u64,
    pub m: Vec<Vec<f32>>,
    pub v: Vec<Vec<f32>>,
}

impl AdamState {
    fn for_layers(layers: &[Conv<f32>]) -> Self {
        let shapes: Vec<usize> = layers.iter().flat_map(|l| [l.filters.len(), l.bias.len()]).collect();
        AdamState {
            t: 0,
            m: shapes.iter().map(|&n| vec![0.0; n]).collect(),
            v: shapes.iter().map(|&n| vec![0.0; n]).collect(),
        }
    }

    /// One bias-corrected Adam update of `layers` by `grads`.
    fn update(&mut self, layers: &mut [Conv<f32>], grads: &[LayerGrad<f32>], o: &TrainOptions) {
        self.t += 1;
        let (b1, b2) = (o.beta1, o.beta2);
        let lr_t = o.lr * (1.0 - b2.powi(self.t as i32)).sqrt() / (1.0 - b1.powi(self.t as i32));
        let (b1, b2, lr_t) = (b1 as f32, b2 as f32, lr_t as f32);
        for (li, (layer, (gw, gb))) in layers.iter_mut().zip(grads).enumerate() {
            for (slot, (p, g)) in [(2 * li, (&mut layer.filters, gw)), (2 * li + 1, (&mut layer.bias, gb))] {
                let (m, v) = (&mut self.m[slot], &mut self.v[slot]);
                for k in 0..p.len().min(g.len()) {
                    m[k] = b1 * m[k] + (1.0 - b1) * g[k];
                    v[k] = b2 * v[k] + (1.0 - b2) * g[k] * g[k];
                    p[k] -= lr_t * m[k] / (v[k].sqrt() + 1e-8);
                }
            }
        }
    }
}

/// A generator, its discriminator and their Adam states.
#[derive(Clone, Debug, PartialEq)]
pub struct NetPair {
    pub generator: Generator<f32>,
    pub discriminator: Discriminator<f32>,
    pub g_adam: AdamState,
    pub d_adam: AdamState,
}

impl NetPair {
    fn new(g: GeneratorConfig, d: DiscriminatorConfig, seed: u64) -> Self {
        let generator = Generator::new(g, seed);
        let discriminator = Discriminator::new(d, seed ^ 0xd15c);
        let g_adam = AdamState::for_layers(&generator.layers);
        let d_adam = AdamState::for_layers(&discriminator.layers);
        NetPair { generator, discriminator, g_adam, d_adam }
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Extra {
    Tv,
    Cosine,
}

/// Both networks in training.
#[derive(Clone, Debug, PartialEq)]
pub struct Trainer {
    pub options: TrainOptions,
    pub albedo: NetPair,
    pub normal: NetPair,
    /// Updates done.
    pub step: u64,
    /// Free text saved with the checkpoint (the dataset's folder).
    pub dataset: String,
}

/// The header of a checkpoint.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Header {
    format: String,
    version: u32,
    step: u64,
    dataset: String,
    options: TrainOptions,
    albedo_generator: GeneratorConfig,
    normal_generator: GeneratorConfig,
    albedo_discriminator: DiscriminatorConfig,
    normal_discriminator: DiscriminatorConfig,
    adam_steps: [u64; 4],
}

fn tensor_names(prefix: &str, layers: &[&str]) -> Vec<(String, String)> {
    layers.iter().map(|l| (format!("{prefix}.{l}.weight"), format!("{prefix}.{l}.bias"))).collect()
}

/// The networks' parts in checkpoint order: (prefix, layer names).
const PARTS: [(&str, bool); 4] = [
    ("albedo.generator", true),
    ("albedo.discriminator", false),
    ("normal.generator", true),
    ("normal.discriminator", false),
];

impl Trainer {
    /// Fresh, untrained networks.
    pub fn new(options: TrainOptions) -> Self {
        let w = options.widths;
        let albedo = NetPair::new(
            GeneratorConfig { in_channels: 3, residual_from: 0, widths: w },
            DiscriminatorConfig { in_channels: 6, width: options.disc_width },
            options.seed,
        );
        let normal = NetPair::new(
            GeneratorConfig { in_channels: 6, residual_from: 3, widths: w },
            DiscriminatorConfig { in_channels: 9, width: options.disc_width },
            options.seed.wrapping_add(17),
        );
        Trainer { options, albedo, normal, step: 0, dataset: String::new() }
    }

    /// The random draws of step `step` (1-based).
    fn rng(&self, step: u64) -> SplitMix64 {
        SplitMix64::new(self.options.seed ^ step.wrapping_mul(0x9e37_79b9_7f4a_7c15))
    }

    /// The augmented training crop of step `step`.
    pub fn draw(&self, data: &Dataset, step: u64) -> Result<Sample> {
        let mut rng = self.rng(step);
        let (w, h) = data.size;
        let side = (self.options.crop.min(w).min(h) / 8 * 8).max(8);
        let i = rng.below(data.len());
        let x0 = rng.below((w - side) / 8 + 1) * 8;
        let y0 = rng.below((h - side) / 8 + 1) * 8;
        let mut s = data.sample(i, x0, y0, side)?;
        let uniform = |rng: &mut SplitMix64| (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        let aug = self.options.augment;
        if data.len() > 1 && uniform(&mut rng) < aug.region_replacement {
            let j = (i + 1 + rng.below(data.len() - 1)) % data.len();
            let labels = s.regions.as_ref().map(labels_present).unwrap_or_default();
            if !labels.is_empty() {
                let donor = data.sample(j, x0, y0, side)?;
                replace_region(&mut s, &donor, labels[rng.below(labels.len())]);
            }
        }
        if data.len() > 1 && uniform(&mut rng) < aug.colour_transfer {
            let j = (i + 1 + rng.below(data.len() - 1)) % data.len();
            let other = data.sample(j, x0, y0, side)?;
            if let Some(to) = colour_stats(&other.albedo, &other.mask) {
                colour_transfer(&mut s, &to);
            }
        }
        Ok(s)
    }

    /// One update of both networks on `sample`; the losses before the update.
    pub fn step_on(&mut self, s: &Sample, threads: Threads) -> Result<StepLosses> {
        let o = self.options;
        let albedo = pair_step(
            &mut self.albedo,
            &s.fitted_albedo,
            &s.albedo,
            &s.mask,
            o.albedo_weights,
            Extra::Tv,
            &o,
            threads,
        )?;
        let cond = concat(&s.albedo, &s.fitted_normal);
        let normal =
            pair_step(&mut self.normal, &cond, &s.normal, &s.mask, o.normal_weights, Extra::Cosine, &o, threads)?;
        self.step += 1;
        Ok(StepLosses { step: self.step, albedo, normal })
    }

    /// Both networks' losses on `sample` without updating anything (validation).
    pub fn evaluate(&self, s: &Sample, threads: Threads) -> Result<StepLosses> {
        let o = &self.options;
        let albedo =
            pair_losses(&self.albedo, &s.fitted_albedo, &s.albedo, &s.mask, o.albedo_weights, Extra::Tv, threads)?;
        let cond = concat(&s.albedo, &s.fitted_normal);
        let normal = pair_losses(&self.normal, &cond, &s.normal, &s.mask, o.normal_weights, Extra::Cosine, threads)?;
        Ok(StepLosses { step: self.step, albedo, normal })
    }

    /// Draws step `self.step + 1`'s sample from `data` and trains on it.
    pub fn step(&mut self, data: &Dataset, threads: Threads) -> Result<StepLosses> {
        let s = self.draw(data, self.step + 1)?;
        self.step_on(&s, threads)
    }

    /// Writes the checkpoint (atomically: a temporary file beside `path`, renamed).
    pub fn save(&self, path: &Path) -> Result<()> {
        let header = Header {
            format: FORMAT.into(),
            version: FORMAT_VERSION,
            step: self.step,
            dataset: self.dataset.clone(),
            options: self.options,
            albedo_generator: self.albedo.generator.config,
            normal_generator: self.normal.generator.config,
            albedo_discriminator: self.albedo.discriminator.config,
            normal_discriminator: self.normal.discriminator.config,
            adam_steps: [self.albedo.g_adam.t, self.albedo.d_adam.t, self.normal.g_adam.t, self.normal.d_adam.t],
        };
        let json = serde_json::to_string(&header).map_err(|e| DetailNetError::checkpoint(path, e.to_string()))?;
        let mut owned: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
        let bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        for ((prefix, _), (layers, adam)) in PARTS.iter().zip(self.parts()) {
            let names = if prefix.ends_with("generator") { &GENERATOR_LAYERS[..] } else { &DISCRIMINATOR_LAYERS[..] };
            for (li, ((wn, bn), l)) in tensor_names(prefix, names).into_iter().zip(layers).enumerate() {
                let wshape = vec![l.cout, l.cin, l.win.kh, l.win.kw];
                owned.push((format!("adam.{wn}.m"), wshape.clone(), bytes(&adam.m[2 * li])));
                owned.push((format!("adam.{wn}.v"), wshape.clone(), bytes(&adam.v[2 * li])));
                owned.push((format!("adam.{bn}.m"), vec![l.cout], bytes(&adam.m[2 * li + 1])));
                owned.push((format!("adam.{bn}.v"), vec![l.cout], bytes(&adam.v[2 * li + 1])));
                owned.push((wn, wshape, bytes(&l.filters)));
                owned.push((bn, vec![l.cout], bytes(&l.bias)));
            }
        }
        let mut views = Vec::with_capacity(owned.len());
        for (name, shape, data) in &owned {
            let v = TensorView::new(Dtype::F32, shape.clone(), data)
                .map_err(|e| DetailNetError::checkpoint(path, format!("tensor {name}: {e:?}")))?;
            views.push((name.clone(), v));
        }
        let meta = Some(HashMap::from([(META_KEY.to_string(), json)]));
        let buf =
            safetensors::serialize(views, &meta).map_err(|e| DetailNetError::checkpoint(path, format!("{e:?}")))?;
        let tmp = hifihead_core::io::temp_sibling(path);
        std::fs::write(&tmp, &buf).and_then(|()| std::fs::rename(&tmp, path)).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            DetailNetError::Io { path: path.to_path_buf(), source: e }
        })
    }

    fn parts(&self) -> [(&[Conv<f32>], &AdamState); 4] {
        [
            (&self.albedo.generator.layers, &self.albedo.g_adam),
            (&self.albedo.discriminator.layers, &self.albedo.d_adam),
            (&self.normal.generator.layers, &self.normal.g_adam),
            (&self.normal.discriminator.layers, &self.normal.d_adam),
        ]
    }

    /// Resumes from a checkpoint written by [`Trainer::save`] (options from its header).
    pub fn load(path: &Path) -> Result<Self> {
        let buf = std::fs::read(path).map_err(|e| DetailNetError::Io { path: path.to_path_buf(), source: e })?;
        let (header, st) = read_checkpoint(path, &buf)?;
        let mut t = Trainer::new(header.options);
        t.step = header.step;
        t.dataset = header.dataset.clone();
        if t.albedo.generator.config != header.albedo_generator
            || t.normal.generator.config != header.normal_generator
            || t.albedo.discriminator.config != header.albedo_discriminator
            || t.normal.discriminator.config != header.normal_discriminator
        {
            return Err(DetailNetError::checkpoint(path, "the network shapes do not follow from the stored options"));
        }
        let adam_steps = header.adam_steps;
        let mut parts: [(&mut Vec<Conv<f32>>, &mut AdamState); 4] = [
            (&mut t.albedo.generator.layers, &mut t.albedo.g_adam),
            (&mut t.albedo.discriminator.layers, &mut t.albedo.d_adam),
            (&mut t.normal.generator.layers, &mut t.normal.g_adam),
            (&mut t.normal.discriminator.layers, &mut t.normal.d_adam),
        ];
        for (pi, ((prefix, _), (layers, adam))) in PARTS.iter().zip(parts.iter_mut()).enumerate() {
            read_layers(path, &st, prefix, layers)?;
            adam.t = adam_steps[pi];
            let names = if prefix.ends_with("generator") { &GENERATOR_LAYERS[..] } else { &DISCRIMINATOR_LAYERS[..] };
            for (li, (wn, bn)) in tensor_names(prefix, names).into_iter().enumerate() {
                for (slot, name) in [(2 * li, wn), (2 * li + 1, bn)] {
                    let n = adam.m[slot].len();
                    adam.m[slot] = read_f32(path, &st, &format!("adam.{name}.m"), n)?;
                    adam.v[slot] = read_f32(path, &st, &format!("adam.{name}.v"), n)?;
                }
            }
        }
        Ok(t)
    }
}

/// The header and tensors of a checkpoint, checked to be ours.
fn read_checkpoint<'a>(path: &Path, buf: &'a [u8]) -> Result<(Header, SafeTensors<'a>)> {
    let (_, meta) = SafeTensors::read_metadata(buf)
        .map_err(|e| DetailNetError::checkpoint(path, format!("not a safetensors file: {e:?}")))?;
    let json = meta.metadata().as_ref().and_then(|m| m.get(META_KEY)).ok_or_else(|| {
        DetailNetError::checkpoint(path, format!("no {META_KEY:?} header: not a hifihead detail checkpoint"))
    })?;
    let header: Header =
        serde_json::from_str(json).map_err(|e| DetailNetError::checkpoint(path, format!("header: {e}")))?;
    if header.format != FORMAT || header.version != FORMAT_VERSION {
        return Err(DetailNetError::checkpoint(
            path,
            format!("format {} v{}, expected {FORMAT} v{FORMAT_VERSION}", header.format, header.version),
        ));
    }
    let w = header.options.widths;
    if w.iter().any(|&v| v == 0 || v > 512) || header.options.disc_width == 0 || header.options.disc_width > 512 {
        return Err(DetailNetError::checkpoint(path, format!("implausible widths {w:?}")));
    }
    let st = SafeTensors::deserialize(buf).map_err(|e| DetailNetError::checkpoint(path, format!("{e:?}")))?;
    Ok((header, st))
}

fn read_f32(path: &Path, st: &SafeTensors, name: &str, n: usize) -> Result<Vec<f32>> {
    let v = st.tensor(name).map_err(|_| DetailNetError::checkpoint(path, format!("missing tensor {name}")))?;
    if v.dtype() != Dtype::F32 || v.data().len() != 4 * n {
        return Err(DetailNetError::checkpoint(
            path,
            format!("tensor {name}: {:?} of {} bytes, expected F32 × {n}", v.dtype(), v.data().len()),
        ));
    }
    let out: Vec<f32> = v.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    if out.iter().any(|x| !x.is_finite()) {
        return Err(DetailNetError::checkpoint(path, format!("tensor {name}: non-finite values")));
    }
    Ok(out)
}

/// Fills `layers` (already shaped by the header) from the tensors under `prefix`.
fn read_layers(path: &Path, st: &SafeTensors, prefix: &str, layers: &mut [Conv<f32>]) -> Result<()> {
    let names = if prefix.ends_with("generator") { &GENERATOR_LAYERS[..] } else { &DISCRIMINATOR_LAYERS[..] };
    for ((wn, bn), l) in tensor_names(prefix, names).into_iter().zip(layers.iter_mut()) {
        l.filters = read_f32(path, st, &wn, l.filters.len())?;
        l.bias = read_f32(path, st, &bn, l.cout)?;
    }
    Ok(())
}

/// The two generators of a checkpoint (inference), with its step count and dataset.
pub(crate) fn load_generators(path: &Path) -> Result<(Generator<f32>, Generator<f32>, u64, String)> {
    let buf = std::fs::read(path).map_err(|e| DetailNetError::Io { path: path.to_path_buf(), source: e })?;
    let (h, st) = read_checkpoint(path, &buf)?;
    let mut a = Generator::new(h.albedo_generator, 0);
    let mut n = Generator::new(h.normal_generator, 0);
    if a.config.in_channels != 3
        || n.config.in_channels != 6
        || a.config.residual_from != 0
        || n.config.residual_from != 3
    {
        return Err(DetailNetError::checkpoint(
            path,
            "the generators' channels are not albedo (3) and albedo + normal (6)",
        ));
    }
    read_layers(path, &st, "albedo.generator", &mut a.layers)?;
    read_layers(path, &st, "normal.generator", &mut n.layers)?;
    Ok((a, n, h.step, h.dataset))
}

/// The losses of `pair` on one example, nothing updated.
fn pair_losses(
    pair: &NetPair,
    cond: &Tensor<f32>,
    target: &Tensor<f32>,
    mask: &Tensor<f32>,
    w: LossWeights,
    extra: Extra,
    threads: Threads,
) -> Result<NetLosses> {
    let shape = DetailNetError::Shape;
    let y = pair.generator.run(cond, threads).map_err(shape)?;
    let patch_w = downsample_mean(mask, 8);
    let d = &pair.discriminator;
    let zr = d.forward(&concat(cond, target), threads).map_err(shape)?.0;
    let zf = d.forward(&concat(cond, &y), threads).map_err(shape)?.0;
    let ld = 0.5 * (bce_with_logits(&zr, 1.0, &patch_w).0 as f64 + bce_with_logits(&zf, 0.0, &patch_w).0 as f64);
    let lg = bce_with_logits(&zf, 1.0, &patch_w).0 as f64;
    let l1v = l1(&y, target, mask).0 as f64;
    let ev = match extra {
        Extra::Tv => total_variation(&y, mask).0,
        Extra::Cosine => cosine(&y, target, mask).0,
    } as f64;
    Ok(NetLosses { l1: l1v, gan: lg, extra: ev, total: w.l1 * l1v + w.gan * lg + w.extra * ev, discriminator: ld })
}

/// One discriminator update then one generator update of `pair` (module doc).
fn pair_step(
    pair: &mut NetPair,
    cond: &Tensor<f32>,
    target: &Tensor<f32>,
    mask: &Tensor<f32>,
    w: LossWeights,
    extra: Extra,
    o: &TrainOptions,
    threads: Threads,
) -> Result<NetLosses> {
    let shape = DetailNetError::Shape;
    let (y, gcache) = pair.generator.forward(cond, threads).map_err(shape)?;
    let patch_w = downsample_mean(mask, 8);
    // Discriminator: real pairs → 1, generated → 0, half each.
    let d = &pair.discriminator;
    let (zr, cr) = d.forward(&concat(cond, target), threads).map_err(shape)?;
    let (zf, cf) = d.forward(&concat(cond, &y), threads).map_err(shape)?;
    let (lr, mut gr) = bce_with_logits(&zr, 1.0, &patch_w);
    let (lf, mut gf) = bce_with_logits(&zf, 0.0, &patch_w);
    gr.data.iter_mut().chain(gf.data.iter_mut()).for_each(|g| *g *= 0.5);
    let (mut dg, _) = d.backward(&cr, &gr, false, threads);
    let (dgf, _) = d.backward(&cf, &gf, false, threads);
    for ((a, b), (c, e)) in dg.iter_mut().zip(&dgf) {
        a.iter_mut().zip(c).for_each(|(x, y)| *x += y);
        b.iter_mut().zip(e).for_each(|(x, y)| *x += y);
    }
    pair.d_adam.update(&mut pair.discriminator.layers, &dg, o);
    // Generator: L1 + GAN (through the updated discriminator) + TV or cosine.
    let d = &pair.discriminator;
    let (zg, cg) = d.forward(&concat(cond, &y), threads).map_err(shape)?;
    let (lg, mut gz) = bce_with_logits(&zg, 1.0, &patch_w);
    gz.data.iter_mut().for_each(|g| *g *= w.gan as f32);
    let (_, dx) = d.backward(&cg, &gz, true, threads);
    let dx = dx.ok_or_else(|| DetailNetError::Shape("no discriminator input gradient".into()))?;
    let mut dy = channels(&dx, cond.c, 3);
    let (l1v, gl1) = l1(&y, target, mask);
    let (ev, ge) = match extra {
        Extra::Tv => total_variation(&y, mask),
        Extra::Cosine => cosine(&y, target, mask),
    };
    let (wl, we) = (w.l1 as f32, w.extra as f32);
    for ((d, &a), &b) in dy.data.iter_mut().zip(&gl1.data).zip(&ge.data) {
        *d += wl * a + we * b;
    }
    let (gg, _) = pair.generator.backward(&gcache, &dy, false, threads);
    pair.g_adam.update(&mut pair.generator.layers, &gg, o);
    let (l1v, lg, ev) = (l1v as f64, lg as f64, ev as f64);
    Ok(NetLosses {
        l1: l1v,
        gan: lg,
        extra: ev,
        total: w.l1 * l1v + w.gan * lg + w.extra * ev,
        discriminator: 0.5 * (lr as f64 + lf as f64),
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::detail_net::dataset::write_synthetic;
    use hifihead_core::Image;
    use std::path::PathBuf;

    pub(crate) fn small_options() -> TrainOptions {
        TrainOptions { lr: 5e-3, crop: 64, widths: [8, 8, 16, 16], disc_width: 8, ..Default::default() }
    }

    fn mean(v: &[f64]) -> f64 {
        v.iter().sum::<f64>() / v.len() as f64
    }

    #[test]
    fn training_lowers_the_losses_on_a_small_synthetic_dataset() {
        let dir = tempfile::tempdir().unwrap();
        write_synthetic(dir.path(), 4, 64).unwrap();
        let data = Dataset::open(dir.path()).unwrap();
        assert_eq!((data.len(), data.size), (4, (64, 64)));
        let mut t = Trainer::new(small_options());
        // Validation: the losses on every pair, whole and not augmented.
        let held: Vec<Sample> = (0..4).map(|i| data.sample(i, 0, 0, 64).unwrap()).collect();
        let validate = |t: &Trainer| {
            let v: Vec<StepLosses> = held.iter().map(|s| t.evaluate(s, Threads::One).unwrap()).collect();
            (
                mean(&v.iter().map(|s| s.albedo.l1).collect::<Vec<_>>()),
                mean(&v.iter().map(|s| s.normal.l1).collect::<Vec<_>>()),
            )
        };
        let before = validate(&t);
        let steps: Vec<StepLosses> = (0..80).map(|_| t.step(&data, Threads::One).unwrap()).collect();
        let after = validate(&t);
        eprintln!("validation L1 (albedo, normal): {before:?} → {after:?}");
        assert!(after.0 < 0.6 * before.0 && after.1 < 0.6 * before.1, "{before:?} → {after:?}");
        let curve = |f: &dyn Fn(&StepLosses) -> f64| steps.iter().map(f).collect::<Vec<f64>>();
        let a = curve(&|s| s.albedo.l1);
        let n = curve(&|s| s.normal.l1);
        let at = curve(&|s| s.albedo.total);
        let nt = curve(&|s| s.normal.total);
        eprintln!("albedo L1 per step {a:.4?}\nnormal L1 per step {n:.4?}");
        // Means of the first and last 8 steps (the GAN terms make single steps noisy).
        let (a0, a1, n0, n1) = (mean(&a[..8]), mean(&a[72..]), mean(&n[..8]), mean(&n[72..]));
        assert!(a1 < 0.8 * a0, "albedo L1 {a0:.4} → {a1:.4}");
        assert!(n1 < 0.8 * n0, "normal L1 {n0:.4} → {n1:.4}");
        assert!(mean(&at[72..]) < mean(&at[..8]) && mean(&nt[72..]) < mean(&nt[..8]));
        assert!(steps.iter().all(|s| s.albedo.total.is_finite() && s.normal.total.is_finite()));
    }

    #[test]
    fn a_checkpoint_resumes_exactly_and_loads_for_inference() {
        let dir = tempfile::tempdir().unwrap();
        write_synthetic(dir.path(), 3, 32).unwrap();
        let data = Dataset::open(dir.path()).unwrap();
        let opts = TrainOptions { crop: 32, ..small_options() };
        let mut straight = Trainer::new(opts);
        for _ in 0..4 {
            straight.step(&data, Threads::One).unwrap();
        }
        let mut first = Trainer::new(opts);
        for _ in 0..2 {
            first.step(&data, Threads::One).unwrap();
        }
        let ck = dir.path().join("detail.safetensors");
        first.save(&ck).unwrap();
        let mut resumed = Trainer::load(&ck).unwrap();
        assert_eq!(resumed, first);
        for _ in 0..2 {
            resumed.step(&data, Threads::One).unwrap();
        }
        assert_eq!(resumed, straight);
        let nets = crate::detail_net::DetailNetworks::load(&ck).unwrap();
        assert_eq!(nets.steps, 2);
        assert_eq!(nets.albedo, first.albedo.generator);
        // An untrained checkpoint is refused for inference; garbage is a typed error naming the file.
        let fresh = dir.path().join("fresh.safetensors");
        Trainer::new(opts).save(&fresh).unwrap();
        let e = crate::detail_net::DetailNetworks::load(&fresh).unwrap_err().to_string();
        assert!(e.contains("never trained") && e.contains("fresh.safetensors"), "{e}");
        let junk = dir.path().join("junk.safetensors");
        std::fs::write(&junk, b"not a checkpoint").unwrap();
        let e = Trainer::load(&junk).unwrap_err().to_string();
        assert!(e.contains("junk.safetensors"), "{e}");
    }

    #[test]
    fn bad_datasets_are_typed_errors_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let root: PathBuf = dir.path().to_path_buf();
        let e = Dataset::open(&root.join("nowhere")).unwrap_err().to_string();
        assert!(e.contains("nowhere"), "{e}");
        write_synthetic(&root, 2, 32).unwrap();
        // A missing partner.
        std::fs::remove_file(root.join("fitted_normal/pair01.png")).unwrap();
        let e = Dataset::open(&root).unwrap_err();
        assert!(
            matches!(e, DetailNetError::Dataset { .. }) && e.to_string().contains("fitted_normal/pair01.png"),
            "{e}"
        );
        // A map of another size.
        hifihead_core::io::write_u8(root.join("fitted_normal/pair01.png"), &Image::new(40, 32, 3, 128u8)).unwrap();
        let e = Dataset::open(&root).unwrap_err().to_string();
        assert!(e.contains("fitted_normal/pair01.png") && e.contains("40×32"), "{e}");
        // Not a PNG.
        std::fs::write(root.join("fitted_normal/pair01.png"), b"garbage").unwrap();
        let e = Dataset::open(&root).unwrap_err().to_string();
        assert!(e.contains("fitted_normal/pair01.png"), "{e}");
        // Sides not multiples of 8.
        let odd = root.join("odd");
        write_synthetic(&odd, 1, 20).unwrap();
        let e = Dataset::open(&odd).unwrap_err().to_string();
        assert!(e.contains("multiple of 8"), "{e}");
        // An empty folder.
        let empty = root.join("empty");
        std::fs::create_dir_all(empty.join("albedo")).unwrap();
        assert!(Dataset::open(&empty).unwrap_err().to_string().contains("no PNG maps"));
    }
}
