//! Mesh geometry shared by registration (`builder::register`), the fit's refinement
//! (`fit::refine`), evaluation (`eval`) and the synthetic captures (`synth`).
//!
//! * [`bvh`]: exact closest point on a triangle mesh (BVH, branch and bound);
//! * [`orient`]: the unit and the axes of an external head mesh (issue 15 point 3);
//! * [`solver`]: **the one non-rigid solver** — per-vertex unknown blocks (1 for a
//!   displacement along the normal, 4 for a 3×4 affine transform) under a stiffness
//!   (membrane) term on the mesh edges plus data and landmark rows, its normal
//!   equations factored by faer's sparse Cholesky with the symbolic factor reused;
//! * [`nicp`]: optimal-step non-rigid ICP (Amberg et al. 2007) on that solver, with
//!   correspondences rejected by distance, normal angle and at the target's boundary;
//! * [`uv_layout`]: a UV layout's coverage of the square, texel density and area and
//!   angle distortion over a part of the mesh (issue 11 point 0).
//!
//! Depends on nothing of ours: it sits right below `core`'s users in the crate order
//! (ARCHITECTURE.md), so `builder`, `fit`, `eval` and `synth` can all use it.

pub mod bvh;
pub mod nicp;
pub mod orient;
pub mod solver;
pub mod uv_layout;

pub use nicp::{nicp, NicpOptions, NicpReport, NicpStage};
pub use solver::{Row, SolverError, StiffSolver};
