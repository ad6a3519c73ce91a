//! The face descriptor: dlib's `dlib_face_recognition_resnet_model_v1` (a 29-conv
//! ResNet, 150×150 RGB chip → 128-D vector, trained with `loss_metric`, so two faces are
//! the same person when the Euclidean distance of their descriptors is below ≈ 0.6),
//! with its forward pass and the gradient of a descriptor distance with respect to the
//! chip pixels — and, through [`crate::chip`], to the full image.
//!
//! Runs on the crate's hand-written im2col + GEMM kernels ([`crate::nn`], shared with
//! the detector) plus the backward ops of [`ops`], generic over `f32` (used) and `f64`
//! (finite-difference tests); the tensor-library comparison that chose it is in
//! `ARCHITECTURE.md` ("Decisions").
//!
//! Chips hold dlib's pixel units: interleaved RGB, 0..=255 (sRGB-encoded, as dlib reads
//! an 8-bit image).

pub mod net;
pub mod ops;
pub mod resnet;

use crate::chip::{ChipDetails, ChipMap};
use crate::dlib::dnn::{self, DnnNet, InputLayer, LossLayer};
use crate::error::{FaceError, Result};
use crate::nn::{Conv, Window};
pub use crate::nn::{Real, Tensor, Threads};
use hifihead_core::Image;
pub use net::{InputNorm, Layer, Network, ShapeMismatch, Trace};
pub use resnet::{random_network, CHIP_SIZE, DESCRIPTOR_LEN};
use std::path::Path;

/// The descriptor-ready chip of a face: dlib's `get_face_chip(img, shape, 150, 0.25)`
/// ([`CHIP_SIZE`] pixels, padding 0.25) for 68 or 5 landmarks.
pub fn face_chip_map(landmarks: &[[f64; 2]], image_width: usize, image_height: usize) -> Result<ChipMap> {
    let details = ChipDetails::from_landmarks(landmarks, CHIP_SIZE, 0.25)?;
    ChipMap::new(details, image_width, image_height)
}

/// A 128-D face descriptor.
pub type Descriptor = Vec<f32>;

/// The descriptor network, ready to run.
#[derive(Clone, Debug)]
pub struct FaceDescriptor {
    net: Network<f32>,
}

/// A forward pass kept for the backward pass.
#[derive(Clone, Debug)]
pub struct DescriptorPass {
    pub descriptor: Descriptor,
    trace: Trace<f32>,
}

impl FaceDescriptor {
    /// Wraps a network (its output must be [`DESCRIPTOR_LEN`] numbers).
    pub fn from_network(net: Network<f32>) -> Self {
        FaceDescriptor { net }
    }

    /// The architecture with deterministic random weights (benchmarks, tests).
    pub fn random(seed: u64) -> Self {
        FaceDescriptor { net: random_network(seed) }
    }

    /// Reads `dlib_face_recognition_resnet_model_v1.dat`.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let dnn = dnn::read_net(path)?;
        Self::from_dnn(&dnn).map_err(|detail| FaceError::Unsupported {
            path: path.to_path_buf(),
            kind: "face descriptor network",
            detail,
        })
    }

    /// Converts a parsed dlib network (must be a `loss_metric` net on a 150×150 RGB input).
    pub fn from_dnn(dnn: &DnnNet) -> std::result::Result<Self, String> {
        if !matches!(dnn.loss, LossLayer::Metric { .. }) {
            return Err("not a loss_metric network (a detector file?)".into());
        }
        let avg = match dnn.input {
            InputLayer::RgbImageSized { avg_rgb, nr, nc } => {
                if nr as usize != CHIP_SIZE || nc as usize != CHIP_SIZE {
                    return Err(format!("input is {nr}×{nc}, expected {CHIP_SIZE}×{CHIP_SIZE}"));
                }
                avg_rgb
            }
            InputLayer::RgbImage { avg_rgb } => avg_rgb,
            InputLayer::RgbImagePyramid { .. } => return Err("input is an image pyramid".into()),
        };
        let mut layers = Vec::with_capacity(dnn.layers.len());
        for (i, l) in dnn.layers.iter().enumerate() {
            layers.push(match l {
                dnn::Layer::Conv(c) => Layer::Conv(Conv::from(c)),
                dnn::Layer::Fc(f) => {
                    if f.bias.is_some() {
                        return Err(format!("layer {i}: fc with bias (the descriptor uses fc_no_bias)"));
                    }
                    Layer::FcNoBias { n_out: f.num_outputs, w: f.weights.clone() }
                }
                dnn::Layer::Affine(a) => Layer::Affine { gamma: a.gamma.clone(), beta: a.beta.clone() },
                dnn::Layer::Relu => Layer::Relu,
                dnn::Layer::MaxPool(p) => Layer::MaxPool(Window::from(p)),
                dnn::Layer::AvgPool(p) => {
                    if p.padding_y != 0 || p.padding_x != 0 {
                        return Err(format!("layer {i}: padded avg_pool is not supported"));
                    }
                    Layer::AvgPool(Window::from(p))
                }
                dnn::Layer::Tag { id } => Layer::Tag(*id),
                dnn::Layer::Skip { id } => Layer::Skip(*id),
                dnn::Layer::AddPrev { tag } => Layer::AddPrev(*tag),
            });
        }
        let mut net = Network::new(layers);
        net.input.mean_rgb = [avg[0] as f64, avg[1] as f64, avg[2] as f64];
        // Check the shapes once on a blank chip.
        let x = Tensor::zeros(3, CHIP_SIZE, CHIP_SIZE);
        let trace = net.forward(x).map_err(|e| format!("layer {} ({}) does not fit {:?}", e.layer, e.what, e.input))?;
        if trace.output().len() != DESCRIPTOR_LEN {
            return Err(format!("output has {} numbers, expected {DESCRIPTOR_LEN}", trace.output().len()));
        }
        Ok(FaceDescriptor { net })
    }

    pub fn network(&self) -> &Network<f32> {
        &self.net
    }

    /// Threads for the GEMMs (default one).
    pub fn set_threads(&mut self, threads: Threads) {
        self.net.threads = threads;
    }

    fn check_chip(chip: &Image<f32>) -> Result<()> {
        if chip.width() != CHIP_SIZE || chip.height() != CHIP_SIZE || chip.channels() != 3 {
            return Err(FaceError::InvalidInput {
                what: "face chip",
                detail: format!(
                    "{}×{}×{}, the descriptor needs {CHIP_SIZE}×{CHIP_SIZE}×3",
                    chip.width(),
                    chip.height(),
                    chip.channels()
                ),
            });
        }
        Ok(())
    }

    /// Forward pass, keeping what the backward pass needs.
    pub fn forward(&self, chip: &Image<f32>) -> Result<DescriptorPass> {
        Self::check_chip(chip)?;
        let x = self.net.input_tensor(chip.data(), chip.width(), chip.height());
        let trace = self.net.forward(x).map_err(|e| shape_error(&e))?;
        let out = trace.output();
        if out.len() != DESCRIPTOR_LEN {
            return Err(FaceError::Unsupported {
                path: "<descriptor network>".into(),
                kind: "descriptor network",
                detail: format!("output has {} numbers, expected {DESCRIPTOR_LEN}", out.len()),
            });
        }
        Ok(DescriptorPass { descriptor: out.data.clone(), trace })
    }

    /// The descriptor of a 150×150 chip.
    pub fn compute(&self, chip: &Image<f32>) -> Result<Descriptor> {
        Ok(self.forward(chip)?.descriptor)
    }

    /// Gradient on the chip pixels (150×150×3, interleaved) of `Σ d_descriptor · descriptor`.
    pub fn backward(&self, pass: &DescriptorPass, d_descriptor: &[f32]) -> Result<Image<f32>> {
        if d_descriptor.len() != DESCRIPTOR_LEN {
            return Err(target_len(d_descriptor.len()));
        }
        let dy = Tensor { c: DESCRIPTOR_LEN, h: 1, w: 1, data: d_descriptor.to_vec() };
        let dx = self.net.backward(&pass.trace, &dy);
        let g = self.net.input_gradient(&dx);
        Image::from_vec(CHIP_SIZE, CHIP_SIZE, 3, g)
            .map_err(|e| FaceError::InvalidInput { what: "descriptor gradient", detail: e.to_string() })
    }

    /// The Euclidean distance `‖f(chip) − target‖` and its gradient on the chip pixels.
    /// At distance 0 the gradient is 0 (the distance is not differentiable there).
    pub fn distance_gradient(&self, chip: &Image<f32>, target: &[f32]) -> Result<(f32, Image<f32>)> {
        if target.len() != DESCRIPTOR_LEN {
            return Err(target_len(target.len()));
        }
        let pass = self.forward(chip)?;
        let diff: Vec<f32> = pass.descriptor.iter().zip(target).map(|(a, b)| a - b).collect();
        let dist = diff.iter().map(|d| d * d).sum::<f32>().sqrt();
        let d_desc: Vec<f32> =
            if dist > 0.0 { diff.iter().map(|d| d / dist).collect() } else { vec![0.0; DESCRIPTOR_LEN] };
        Ok((dist, self.backward(&pass, &d_desc)?))
    }
}

impl FaceDescriptor {
    /// End to end: the chip of `image` (interleaved RGB, dlib units 0..255) for the
    /// 68 or 5 `landmarks`, its descriptor distance to `target`, and the gradient of that
    /// distance on the full image (through the bilinear chip sampling).
    pub fn image_distance_gradient(
        &self,
        image: &Image<f32>,
        landmarks: &[[f64; 2]],
        target: &[f32],
    ) -> Result<(f32, Image<f32>)> {
        let map = face_chip_map(landmarks, image.width(), image.height())?;
        let chip = map.extract(image)?;
        let (d, g_chip) = self.distance_gradient(&chip, target)?;
        Ok((d, map.backward(&g_chip)?))
    }

    /// The descriptor of the face with these 68 or 5 landmarks in `image` (dlib's
    /// `compute_face_descriptor(img, shape, 0, 0.25)`).
    pub fn compute_from_image(&self, image: &Image<f32>, landmarks: &[[f64; 2]]) -> Result<Descriptor> {
        let map = face_chip_map(landmarks, image.width(), image.height())?;
        self.compute(&map.extract(image)?)
    }
}

/// dlib's pixel unit (sRGB-encoded, 0..255) of a linear value in [0, 1], and its
/// derivative (0 outside [0, 1], where the encoding clamps).
pub fn dlib_unit_from_linear(v: f32) -> (f32, f32) {
    if !(0.0..=1.0).contains(&v) {
        return (255.0 * hifihead_core::colour::srgb_from_linear(v), 0.0);
    }
    if v <= 0.003_130_8 {
        (255.0 * 12.92 * v, 255.0 * 12.92)
    } else {
        let p = v.powf(1.0 / 2.4);
        (255.0 * (1.055 * p - 0.055), 255.0 * 1.055 / 2.4 * p / v)
    }
}

impl FaceDescriptor {
    /// [`FaceDescriptor::image_distance_gradient`] for a linear-RGB image in [0, 1] (the
    /// renderer's and the losses' space, DESIGN §3): the image is sRGB-encoded to dlib's
    /// units first, as dlib sees a photo, and the gradient is returned on the linear image.
    pub fn linear_image_distance_gradient(
        &self,
        linear: &Image<f32>,
        landmarks: &[[f64; 2]],
        target: &[f32],
    ) -> Result<(f32, Image<f32>)> {
        let (enc, slope): (Vec<f32>, Vec<f32>) = linear.data().iter().map(|&v| dlib_unit_from_linear(v)).unzip();
        let img = Image::from_vec(linear.width(), linear.height(), linear.channels(), enc)
            .map_err(|e| FaceError::InvalidInput { what: "image", detail: e.to_string() })?;
        let (d, mut g) = self.image_distance_gradient(&img, landmarks, target)?;
        g.data_mut().iter_mut().zip(&slope).for_each(|(a, &s)| *a *= s);
        Ok((d, g))
    }
}

/// Euclidean distance of two descriptors (dlib: same person below ≈ 0.6).
pub fn distance(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>().sqrt()
}

/// Cosine similarity of two vectors.
pub fn cosine(a: &[f32], b: &[f32]) -> f64 {
    let dot: f64 = a.iter().zip(b).map(|(&x, &y)| x as f64 * y as f64).sum();
    let na: f64 = a.iter().map(|&x| (x as f64).powi(2)).sum::<f64>().sqrt();
    let nb: f64 = b.iter().map(|&x| (x as f64).powi(2)).sum::<f64>().sqrt();
    if na == 0.0 || nb == 0.0 {
        0.0
    } else {
        dot / (na * nb)
    }
}

fn target_len(got: usize) -> FaceError {
    FaceError::InvalidInput { what: "descriptor", detail: format!("{got} numbers, expected {DESCRIPTOR_LEN}") }
}

fn shape_error(e: &ShapeMismatch) -> FaceError {
    FaceError::Unsupported {
        path: "<descriptor network>".into(),
        kind: "descriptor network",
        detail: format!("layer {} ({}) does not fit its input {:?}", e.layer, e.what, e.input),
    }
}
