//! # hifihead-core
//!
//! Geometry and image primitives shared by every hifihead crate.
//!
//! * [`Image`] — row-major interleaved image with a known channel count; [`DepthMap`]
//!   is a one-channel `Image<f32>` in metres with NaN marking invalid pixels.
//! * [`Camera`] — pinhole intrinsics in the OpenCV frame (x right, y down, z forward)
//!   with the pixel-centre convention of DESIGN §3: the centre of pixel (i, j) is at
//!   continuous coordinate (i, j).
//! * [`Pose`] — a rigid transform stored as axis-angle ω and translation t (the
//!   paper's 6-number x_pose), named by what it maps: `camera_from_head`.
//! * [`TriMesh`] — triangle mesh with per-vertex positions/normals and wedge UVs.
//! * [`Real`] — the scalar trait (`f32`, `f64`) of the generic numeric code: the
//!   renderer, the face networks' kernels and [`sh`] are written once over it.
//! * [`sh`] — second-order real spherical harmonics (9 per channel) with the
//!   Lambertian convolution constants, generic over [`Real`] (basis, Jacobian,
//!   vector-Jacobian product); the normalisation is documented there.
//! * [`colour`] — sRGB ↔ linear conversion.
//! * [`io`] — image, depth and EXR reading/writing with typed errors.
//!
//! ```
//! use hifihead_core::{Camera, Pose};
//! let cam = Camera::new(500.0, 500.0, 319.5, 239.5, 640, 480);
//! let camera_from_head = Pose::from_translation([0.0, 0.0, 0.5]);
//! let p = camera_from_head.transform_point([0.0, 0.0, 0.0]);
//! let uv = cam.project(p).unwrap();
//! assert!((uv[0] - 319.5).abs() < 1e-12);
//! ```

pub mod camera;
pub mod colour;
pub mod dot;
pub mod error;
pub mod image;
pub mod io;
pub mod mesh;
pub mod pose;
pub mod real;
pub mod rng;
pub mod sh;

pub use camera::Camera;
pub use error::{CoreError, Result};
pub use image::{DepthMap, Image};
pub use mesh::TriMesh;
pub use pose::Pose;
pub use real::Real;
pub use rng::SplitMix64;
