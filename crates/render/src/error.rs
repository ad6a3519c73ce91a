//! The error type of `hifihead-render`: every error is an input that does not fit
//! (the renderer reads no files), one variant per cause.

use hifihead_core::CoreError;

/// Errors of the renderer.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// A mesh failed [`hifihead_core::TriMesh::validate`] (an index out of range,
    /// inconsistent counts, a non-finite position); `mesh` is its index in the call's
    /// list (0 when the call takes one mesh).
    #[error("render: mesh {mesh}: {source}")]
    InvalidMesh {
        mesh: usize,
        #[source]
        source: CoreError,
    },
    /// A triangle names a vertex that does not exist.
    #[error("render: triangle index {index} ≥ vertex count {vertices}")]
    TriangleIndex { index: u32, vertices: usize },
    /// A UV triangle names a UV that does not exist.
    #[error("render: UV index {index} ≥ UV count {uvs}")]
    UvIndex { index: u32, uvs: usize },
    /// An attribute list whose length does not match what it annotates (per-vertex
    /// albedo, UV triangles).
    #[error("render: {got} {what} for {expected} {per}")]
    Count { what: &'static str, got: usize, expected: usize, per: &'static str },
    /// The mesh has no UVs where the call needs them.
    #[error("render: {what} needs a mesh with UVs")]
    NoUvs { what: &'static str },
    /// An output size that is zero or above the limit of 16384 pixels a side.
    #[error("render: {what} size {width}×{height} (each side must be 1..={limit})")]
    ImageSize { what: &'static str, width: usize, height: usize, limit: usize },
    /// A camera that cannot project: focal length zero or not finite.
    #[error("render: camera focal length ({fx}, {fy}) must be finite and non-zero")]
    Focal { fx: f64, fy: f64 },
    /// An input image (texture, upstream gradient, triangle ids) whose size or channel
    /// count is not the one the call needs; a width or height of 0 in `expected`
    /// means any non-empty size.
    #[error("render: {what} is {got:?} (width, height, channels), expected {expected:?}")]
    ImageShape { what: &'static str, got: (usize, usize, usize), expected: (usize, usize, usize) },
    /// A material texture of mesh `mesh` with no pixels.
    #[error("render: mesh {mesh}: empty texture")]
    EmptyTexture { mesh: usize },
    /// A [`crate::Frame`] passed to the backward pass that another scene or view made.
    #[error("render: the frame does not belong to this scene and view")]
    FrameMismatch,
}
