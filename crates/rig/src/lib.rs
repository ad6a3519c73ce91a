//! # hifihead-rig
//!
//! The head rig of paper §7: the fitted head becomes an avatar that real engines
//! animate.
//!
//! 1. [`complete`] — head completion: the back of the head (regions B ∪ C of the
//!    model's completion masks) from a ridge regression of the model's head basis on
//!    the fitted shape's B ∪ D, joined to the fitted face A across the overlap D with a
//!    smooth weight; [`complete::seam_report`] measures the normal discontinuity
//!    along the seam.
//! 2. [`transfer`] — the model's 52 ARKit blendshapes moved from the template identity
//!    to the fitted one by deformation transfer (Sumner & Popović 2004): one sparse
//!    Cholesky of the fitted head's cotangent Laplacian, two triangular solves per
//!    blendshape and coordinate.
//! 3. [`eyes`] — procedural eyeballs (sclera + iris texture, a separate cornea) placed
//!    and scaled from the fitted eye sockets and pushed back until the lids clear them
//!    in the blink shapes; iris colour estimated from the front photo.
//! 4. [`mouth`] — the model's teeth and tongue moved with the fitted mouth; the lower
//!    teeth and the tongue follow the jaw (a rigid motion per jaw blendshape, from the
//!    transferred chin).
//! 5. [`hair`] — six procedural hairstyles (buzz, short, medium, bob, long, tied) as
//!    alpha-masked cards on the fitted scalp; style and colour from the front photo.
//! 6. [`arkit`] — ARKit blendshape recordings (the CSV of Live Link Face and similar
//!    apps) read with line-numbered errors.
//!
//! [`build_rig`] runs 1–5 and returns the avatar's parts as export nodes.

#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod arkit;
pub mod complete;
pub mod eyes;
pub mod hair;
pub mod mouth;
pub mod transfer;

mod run;

pub use run::{build_rig, HairChoice, Photo, Rig, RigOptions, RigReport, RigTimings};

/// An error of the rig stage.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// Inputs that do not belong together (vertex counts, indices).
    #[error("rig: {0}")]
    Mismatch(String),
    /// The model lacks something the rig needs.
    #[error("rig: the model {model}: {detail}")]
    Model { model: String, detail: String },
    /// A linear solve failed.
    #[error("rig: {0}")]
    Solver(String),
    /// A recording could not be read: the file, the line (1-based) and why.
    #[error("{path}: line {line}: {reason}")]
    Recording { path: std::path::PathBuf, line: usize, reason: String },
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io { path: std::path::PathBuf, source: std::io::Error },
}

pub type Result<T> = std::result::Result<T, RigError>;

pub(crate) fn sub3(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn add3(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub(crate) fn norm3(a: [f32; 3]) -> f32 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// Dense per-vertex offsets of a sparse blendshape.
pub fn dense_deltas(e: &hifihead_morph::Expression, n: usize) -> Vec<[f32; 3]> {
    let mut out = vec![[0.0; 3]; n];
    for (&i, d) in e.indices.iter().zip(&e.deltas) {
        if let Some(o) = out.get_mut(i as usize) {
            *o = *d;
        }
    }
    out
}
