//! # hifihead-pipeline
//!
//! The stages of DESIGN §1 joined into jobs. Today it holds the [`demo`]: it
//! synthesises an RGB-D selfie capture with ground truth, runs the face analysis over
//! every frame (tracked detection, 68 landmarks, head pose) and measures it against
//! the ground truth, exports the morphable model's mean head as the baseline avatar
//! (GLB + OBJ + preview), and evaluates that baseline NoW-style. The fitting,
//! reflectance and rig stages are not built yet; the demo's report lists them, so
//! its numbers are the baseline that those stages must beat.
//!
//! ```no_run
//! use hifihead_pipeline::demo::{run_demo, DemoInputs};
//! let store = hifihead_assets::AssetStore::open(None)?;
//! let model = hifihead_builder::ensure_default_model(&store)?;
//! let report = run_demo(&DemoInputs::new(&store, &model, "demo".as_ref()))?;
//! println!("{}", report.text);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod demo;

/// An error of a pipeline job: the stage that failed and why.
#[derive(Debug, thiserror::Error)]
#[error("{stage}: {message}")]
pub struct PipelineError {
    pub stage: &'static str,
    pub message: String,
}

impl PipelineError {
    pub fn new(stage: &'static str, e: impl std::fmt::Display) -> Self {
        PipelineError { stage, message: e.to_string() }
    }
}

pub type Result<T, E = PipelineError> = std::result::Result<T, E>;
