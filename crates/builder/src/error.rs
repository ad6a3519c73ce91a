//! Errors of the default-model builder, split by cause. Model-data errors (the
//! MakeHuman readers, PCA, the model file) stay [`MorphError`]s and are wrapped
//! whole; the causes only the builder meets (assets, the detector, the renderer,
//! user meshes, the cache folder) keep their source error.

use std::path::PathBuf;

use hifihead_morph::MorphError;

/// Result alias for builder operations.
pub type Result<T, E = BuildError> = std::result::Result<T, E>;

/// An error of the default-model builder.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    /// Reading the MakeHuman data, building the bases, or loading/saving a model.
    #[error(transparent)]
    Model(#[from] MorphError),
    /// A pinned asset package is not installed and setup could not install it.
    #[error("{what}: assets unavailable")]
    Assets {
        what: &'static str,
        #[source]
        source: Box<hifihead_assets::AssetError>,
    },
    /// A registered mesh of `model build --meshes` could not be read.
    #[error("{path}: cannot read the mesh")]
    Mesh {
        path: PathBuf,
        #[source]
        source: Box<hifihead_export::ExportError>,
    },
    /// The meshes of `model build --meshes` do not make a model (count, topology, size).
    #[error("{path}: {reason}")]
    Meshes { path: PathBuf, reason: String },
    /// The dlib detector or landmark predictor failed to load or run.
    #[error("landmark embedding: {what}")]
    Face {
        what: &'static str,
        #[source]
        source: Box<hifihead_face::FaceError>,
    },
    /// The renderer failed on a view of the automatic landmark embedding.
    #[error("landmark embedding: rendering a view")]
    Render(#[from] hifihead_render::RenderError),
    /// The automatic landmark embedding found no usable answer (too few detections...).
    #[error("landmark embedding: {0}")]
    Embedding(String),
    /// An image of the MakeHuman data (texture mask) could not be read, or a plot written.
    #[error("{path}: image")]
    Image {
        path: PathBuf,
        #[source]
        source: hifihead_core::CoreError,
    },
    /// Builder inputs that do not fit together (a model of another topology, no
    /// texel covered, fewer than two identities).
    #[error("{0}")]
    Invalid(String),
    /// A scan that cannot be registered (no face found, too few points, a scan the
    /// model does not meet): a processing failure, exit 1.
    #[error("scan registration: {0}")]
    Register(String),
    /// The model cache folder could not be created, listed or cleaned.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl BuildError {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        BuildError::Io { path: path.into(), source }
    }
}
