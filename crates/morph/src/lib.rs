//! # hifihead-morph
//!
//! Morphable head models (DESIGN §5): the [`MorphableModel`] type that the fitting
//! stage uses directly, its one-file format (safetensors tensors + JSON metadata,
//! memory-mapped on load), a MAT-file v5 reader/writer ([`mat5`]), importers for
//! the paper's HiFi3D MAT files and the Basel Face Model 2009 ([`import`]), and PCA
//! with the paper's Algorithm 1 as a library ([`pca`]). This crate is the model as
//! data: it depends on `hifihead-core` only. The default-model builder (MakeHuman
//! data, population, augmentation, landmark embedding, `model build --meshes`, the
//! model cache) is the crate `hifihead-builder`, above `render` and `face`.
//!
//! Main types: [`MorphableModel`] (topology, mean, [`ShapeBasis`] with per-component
//! σ, [`AlbedoModel`], [`LandmarkEmbedding`], [`RegionMasks`], [`Expression`]s,
//! [`Accessories`]), [`ModelSource`] (says when a model is synthetic), [`MorphError`].
//!
//! ```
//! use hifihead_morph::{MorphableModel, ModelSource, ShapeBasis};
//! let src = ModelSource::Imported { format: "example".into(), files: vec![] };
//! let mut m = MorphableModel::new("demo", src, vec![[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0]], vec![[0, 1, 2]]);
//! let c0 = [0.0, 0.0, 0.002, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
//! m.shape = ShapeBasis::from_scaled_components(9, &[&c0]).unwrap();
//! m.validate().unwrap();
//! let face = m.shape(&[1.0]); // coefficients in units of σ
//! assert!((face[0][2] - 0.002).abs() < 1e-7);
//! ```

pub mod error;
pub mod file;
pub mod import;
pub mod mat5;
pub mod model;
pub mod pca;
pub mod rpb;

pub use error::{Mat5Error, MorphError, Result};
pub use file::LoadOptions;
pub use model::{
    Accessories, AccessoryMesh, AlbedoModel, Buffer, ColourEncoding, Expression, Eyeball, LandmarkEmbedding,
    LandmarkProvenance, ModelSource, MorphableModel, RegionMasks, SampleOptions, ShapeBasis, SurfacePoint, Topology,
    UvLabelMap, VertexMask, ARKIT_BLENDSHAPES, LANDMARK_COUNT,
};
pub use rpb::{Part, RegionalBases};
