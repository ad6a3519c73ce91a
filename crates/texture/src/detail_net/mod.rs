//! The learned detail layer of paper §6.3: two pix2pix-style refinement networks,
//! **albedo → refined albedo** and **refined albedo + normal → refined normal**, their
//! training (`hifihead train-detail`) and their tiled inference on the 2048² maps
//! (`hifihead build --detail-model FILE`). No trained network ships with hifihead: until
//! one is supplied, the procedural layer ([`crate::detail`], [`crate::brows`]) is the
//! default.
//!
//! * [`net`]: the U-Net generator and the conditional PatchGAN discriminator, forward
//!   and backward on `hifihead_face::nn`'s convolution (weight gradients included);
//! * [`ops`]: leaky ReLU, depth-to-space and friends, with their backward;
//! * [`loss`]: L1, total variation, cosine distance, GAN (BCE on logits) with gradients;
//! * [`dataset`]: the training folder ([`dataset`]'s doc is the layout) with typed
//!   errors naming the file;
//! * [`augment`]: facial region replacement and Reinhard colour transfer;
//! * [`train`]: Adam, one training step of both networks with the paper's loss weights
//!   (albedo: L1 100, GAN 1, TV 0.001; normal: L1 100, GAN 1, cosine 0.001), safetensors
//!   checkpoints that resume exactly;
//! * [`infer`]: [`DetailNetworks`] (a checkpoint's two generators) run on tiles of a map,
//!   only where the model's UV layout has texels.
//!
//! Every value the networks see is a PNG value `v ∈ [0, 1]` mapped to `2v − 1`: the
//! albedo's sRGB code (the maps are linear in the pipeline; [`infer`] converts), the
//! normal map's stored `(n + 1) / 2` (so the network sees `n` itself).

pub mod augment;
pub mod dataset;
pub mod infer;
pub mod loss;
pub mod net;
pub mod ops;
pub mod train;

use std::path::PathBuf;

pub use dataset::Dataset;
pub use infer::{DetailNetworks, RefineOptions};
pub use train::{StepLosses, TrainOptions, Trainer};

/// An error of the detail networks, by cause; each names the file it is about.
#[derive(Debug, thiserror::Error)]
pub enum DetailNetError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// An image of the dataset could not be decoded.
    #[error("{0}")]
    Image(#[from] hifihead_core::CoreError),
    /// The dataset folder does not have the documented layout, or its maps disagree.
    #[error("dataset {path}: {reason}")]
    Dataset { path: PathBuf, reason: String },
    /// A checkpoint is not one of ours, or its tensors do not fit its header.
    #[error("checkpoint {path}: {reason}")]
    Checkpoint { path: PathBuf, reason: String },
    /// Inputs of the wrong size or channel count.
    #[error("detail networks: {0}")]
    Shape(String),
}

impl DetailNetError {
    pub(crate) fn dataset(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        DetailNetError::Dataset { path: path.into(), reason: reason.into() }
    }
    pub(crate) fn checkpoint(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        DetailNetError::Checkpoint { path: path.into(), reason: reason.into() }
    }
}

pub type Result<T, E = DetailNetError> = std::result::Result<T, E>;
