//! # hifihead-pipeline
//!
//! The stages of DESIGN §1 joined into jobs. Today it holds the [`demo`]: it
//! synthesises an RGB-D selfie capture with ground truth, runs the face analysis over
//! every frame (tracked detection, 68 landmarks, head pose) and measures it against
//! the ground truth, exports the morphable model's mean head as the baseline avatar
//! (GLB + OBJ + albedo + preview), and evaluates that baseline with the one
//! evaluation routine of `hifihead eval` (`hifihead_eval::evaluate`: NoW-style
//! geometry, albedo PSNR, heat-map). The fitting, reflectance and rig stages are not
//! built yet; the demo's report lists them, so its numbers are the baseline that those
//! stages must beat.
//!
//! [`output`] holds the one rule for output paths (existing OUT needs `--force`) and
//! the temporary-folder-then-rename writer every job uses.
//!
//! ```no_run
//! use hifihead_pipeline::demo::{run_demo, DemoInputs};
//! let store = hifihead_assets::AssetStore::open(None)?;
//! let model = hifihead_builder::ensure_default_model(&store)?;
//! let report = run_demo(&DemoInputs::new(&store, &model, "demo".as_ref()))?;
//! println!("{}", report.text);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod animate;
pub mod avatar;
pub mod bench;
pub mod build;
pub mod demo;
pub mod output;
pub mod report_html;

use std::path::PathBuf;

/// An error of a pipeline job, by cause; the message names the stage (DESIGN §7) and
/// the lower crate's error is kept as the source.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The output path exists (and is not an empty folder) and `--force` was not given.
    #[error("output {} exists and is not an empty folder: pass --force to replace it", path.display())]
    OutputExists { path: PathBuf },
    /// A file or folder of the output could not be created, removed or renamed.
    #[error("{stage}: {}: {source}", path.display())]
    Io {
        stage: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The morphable model could not be loaded.
    #[error("load model: {0}")]
    Model(#[from] hifihead_morph::MorphError),
    /// The synthetic capture could not be made (its message starts with `synth:`).
    #[error("{0}")]
    Synth(#[from] hifihead_synth::SynthError),
    /// The dlib models could not be located.
    #[error("landmarks: {0}")]
    Assets(#[from] hifihead_assets::AssetError),
    /// Face detection, landmarks or pose failed.
    #[error("landmarks: {0}")]
    Face(#[from] hifihead_face::FaceError),
    /// The capture or its ground truth could not be read back.
    #[error("landmarks: {0}")]
    Capture(#[from] hifihead_capture::CaptureError),
    /// Writing the avatar failed.
    #[error("export: {0}")]
    Export(#[from] hifihead_export::ExportError),
    /// Rendering the preview failed.
    #[error("preview: {0}")]
    Render(#[from] hifihead_render::RenderError),
    /// The evaluation failed (its message starts with `eval:`).
    #[error("{0}")]
    Eval(#[from] hifihead_eval::EvalError),
    /// Writing an image or the report failed.
    #[error("{stage}: {source}")]
    Write {
        stage: &'static str,
        #[source]
        source: hifihead_core::CoreError,
    },
    /// The capture given to `build` cannot be read (exit 2 in the CLI).
    #[error("cannot read capture {}: {source}", path.display())]
    CaptureInput {
        path: PathBuf,
        #[source]
        source: hifihead_capture::CaptureError,
    },
    /// Frame selection failed (no face, no front view, unreadable frames).
    #[error("{0}")]
    Select(Box<hifihead_capture::select::SelectError>),
    /// The geometry stage failed (its message starts with `fit:`).
    #[error("{0}")]
    Fit(#[from] hifihead_fit::FitError),
    /// The rig stage failed (its message starts with `rig:`), or a recording is malformed.
    #[error("{0}")]
    Rig(#[from] hifihead_rig::RigError),
    /// The texture stage failed (its message starts with `texture:`).
    #[error("{0}")]
    Texture(#[from] hifihead_texture::TextureError),
    /// The trained detail networks (`--detail-model`) could not be loaded or run.
    #[error("detail model: {0}")]
    DetailModel(#[from] hifihead_texture::detail_net::DetailNetError),
    /// Options that cannot be used together or are out of range.
    #[error("{0}")]
    Options(String),
    /// The report could not be serialised.
    #[error("report: {0}")]
    Report(#[from] serde_json::Error),
}

impl From<hifihead_capture::select::SelectError> for PipelineError {
    fn from(e: hifihead_capture::select::SelectError) -> Self {
        PipelineError::Select(Box::new(e))
    }
}

impl PipelineError {
    /// Whether the caller's usage is at fault (exit code 2 in the CLI: an existing
    /// output without `--force`) rather than the processing (exit 1).
    pub fn is_usage(&self) -> bool {
        matches!(
            self,
            PipelineError::OutputExists { .. }
                | PipelineError::CaptureInput { .. }
                | PipelineError::Options(_)
                | PipelineError::DetailModel(
                    hifihead_texture::detail_net::DetailNetError::Checkpoint { .. }
                        | hifihead_texture::detail_net::DetailNetError::Io { .. }
                )
                | PipelineError::Rig(hifihead_rig::RigError::Recording { .. } | hifihead_rig::RigError::Io { .. })
                | PipelineError::Texture(hifihead_texture::TextureError::NoModelAlbedo(_))
        ) || matches!(self, PipelineError::Select(e) if matches!(**e, hifihead_capture::select::SelectError::Capture(_)))
    }

    pub(crate) fn io(stage: &'static str, path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        PipelineError::Io { stage, path: path.into(), source }
    }

    pub(crate) fn write(stage: &'static str) -> impl FnOnce(hifihead_core::CoreError) -> Self {
        move |source| PipelineError::Write { stage, source }
    }
}

pub type Result<T, E = PipelineError> = std::result::Result<T, E>;
