//! # hifihead-builder
//!
//! The default-model builder (DESIGN §5), above `render` and `face`: it makes a
//! [`hifihead_morph::MorphableModel`] on the user's machine from the CC0 MakeHuman
//! data, and from a folder of registered meshes (`model build --meshes`).
//!
//! * [`makehuman`]: the MakeHuman readers (base mesh, targets, mirror map,
//!   segmentation) and head extraction; [`subdivide`]: Catmull–Clark as a sparse
//!   operator; [`population`]: the seeded source identities.
//! * [`template`]: [`HeadTemplate`], everything derived from the assets that does
//!   not depend on the seed, and the constants that fix it (imported by the stages
//!   below, importing none of them).
//! * [`augment`] (the §5.3 recipes), [`bases`] (Algorithm 1 and the plain PCA on a
//!   population, one code path for both builds), [`albedo`] (procedural albedo
//!   population), [`embedding`] (hand-picked landmarks), [`embedding_auto`] (the
//!   68-landmark embedding found by rendering, detecting and voting).
//! * [`default_model`]: [`build_default_model`] and [`BUILDER_VERSION`];
//!   [`meshes`]: [`build_from_meshes`]; [`capacity`]: `model eval-capacity`.
//! * [`reflectance`]: the default regional pyramid bases (§6.1) from a seeded
//!   procedural population with pores and wrinkles, beside the model file.
//! * [`cache`]: the model cache keyed by what built it ([`default_model_key`],
//!   [`ensure_default_model`], [`remove_stale_models`]).
//!
//! Errors are [`BuildError`]s; model-data errors stay [`hifihead_morph::MorphError`]s
//! inside [`BuildError::Model`].
//!
//! ```no_run
//! let store = hifihead_assets::AssetStore::open(None)?;
//! let path = hifihead_builder::ensure_default_model(&store)?; // built once, then cached
//! let model = hifihead_morph::MorphableModel::load(&path)?;
//! assert_eq!(model.metadata["cache_key"], hifihead_builder::current_default_key().hex());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod albedo;
pub mod augment;
pub mod bases;
pub mod cache;
pub mod capacity;
pub mod default_model;
pub mod embedding;
pub mod embedding_auto;
mod error;
pub mod makehuman;
pub mod meshes;
pub mod options;
pub mod population;
pub mod reflectance;
pub mod register;
pub mod subdivide;
pub mod template;
pub mod uv_layout;

pub use cache::{
    build_default_cached, cached_model_path, current_default_key, default_model_key, default_model_path,
    ensure_default_model, remove_stale_models, ModelKey,
};
pub use default_model::{build_default_model, BUILDER_VERSION};
pub use error::{BuildError, Result};
pub use meshes::{build_from_meshes, build_from_meshes_with};
pub use options::BuildOptions;
pub use reflectance::{build_default_reflectance, ensure_default_reflectance, REFLECTANCE_VERSION};
pub use template::HeadTemplate;
