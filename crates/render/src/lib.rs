//! # hifihead-render
//!
//! The CPU rasteriser of hifihead: a differentiable renderer for fitting (forward
//! and backward, tf_mesh_renderer-style hard visibility), UV-space rasterisation
//! for unwrapping and baking, and a preview renderer for pictures people look at.
//!
//! * [`rasterize`] — watertight fixed-point z-buffer rasteriser (row bands, rayon):
//!   the triangle id seen at each pixel centre (pixel (i, j) is at (i, j), DESIGN §3).
//! * [`render`] / [`backward`] — SH-Lambert shading of per-vertex, uniform or
//!   textured albedo with normals from the current geometry, and the gradients of a
//!   per-pixel loss on colour and depth w.r.t. vertex positions, albedo, the 27 SH
//!   coefficients and the 6-number pose. See [`render`](mod@render) for the model.
//! * [`Real`] — the scalar (`hifihead_core::Real`): `f32` for speed, `f64` for the
//!   finite-difference tests (one generic implementation, so both are the same code).
//!   Shading uses `hifihead_core::sh` (generic over the same trait); the crate keeps
//!   only its small private `[T; 3]` vector helpers.
//! * [`RenderError`] — the error type, one variant per cause.
//! * [`uv`] — UV-space rasterisation (triangle, barycentrics, position, normal per texel).
//! * [`preview`] — Lambert + GGX + normal maps, supersampled.
//! * [`shapes`] — procedural test meshes (a head-like closed ellipsoid with UVs).
//!
//! ## Fitting with it
//!
//! Per view: `let f = render(&scene, &view, &opts)?`, compute dL/d rgb and dL/d depth
//! images from `f.rgb` / `f.depth` (background pixels are ignored), then
//! `let g = backward(&scene, &view, &f, &ImageGrads { rgb, depth })?`. Sum
//! `g.positions` and the albedo gradients over views (they are shared); `g.sh` and
//! `g.pose` belong to the view. Hard visibility: the triangle ids are constants of the
//! backward pass ([`reshade`] evaluates exactly the function that is differentiated).
//! Use `f32` for speed; `f64` gives the same code at full precision (the gradient
//! tests use it).
//!
//! Benchmarks: `cargo bench -p hifihead-render --bench raster -- --warm-up-time 1
//! --measurement-time 3` (35,100-triangle head, 300×300 and 640×480, all threads and one).
//!
//! ```
//! use hifihead_core::{sh, Camera, Pose};
//! use hifihead_render::{render, shapes, Albedo, RenderOptions, Scene, View};
//! let mesh = shapes::head_like(20, 24);
//! let scene = Scene { positions: &mesh.positions, triangles: &mesh.triangles, albedo: Albedo::Uniform([0.8f32, 0.6, 0.5]) };
//! let sh = sh::ambient(1.0).map(|v| v as f32);
//! let view = View { camera: Camera::new(300.0, 300.0, 63.5, 63.5, 128, 128),
//!                   camera_from_head: Pose::head_from_yaw_pitch_roll_deg(20.0, 0.0, 0.0, [0.0, 0.0, 0.5]), sh };
//! let frame = render(&scene, &view, &RenderOptions::default()).unwrap();
//! assert!(frame.covered() > 1000);
//! assert!((frame.rgb.get(64, 64, 0) - 0.8).abs() < 1e-4); // ambient light shades to the albedo
//! ```

#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod error;
pub mod preview;
pub mod raster;
mod real;
pub mod render;
pub mod shapes;
pub mod uv;

pub use error::RenderError;
pub use raster::{rasterize, rasterize_with, Cull, FragmentTest, NO_TRIANGLE, SUBPIXEL_BITS};

/// The largest image side the renderer accepts (pixels), for every output it makes.
pub const MAX_SIDE: usize = 16384;
/// The scalar of the generic code paths (`f32`, `f64`), defined once in core.
pub use hifihead_core::Real;
pub use render::{
    backward, render, reshade, Albedo, Frame, Gradients, ImageGrads, Outputs, RenderOptions, Scene, View,
};
