//! hifihead-face: face analysis on dlib's CC0 models, in pure Rust.
//!
//! * [`dlib`]: readers of dlib's serialisation (DNN nets, shape predictors).
//! * [`FaceError`]: the error type.
//!
//! ```no_run
//! let net = hifihead_face::dlib::dnn::read_net("mmod_human_face_detector.dat")?;
//! println!("{}", net.summary());
//! # Ok::<(), hifihead_face::FaceError>(())
//! ```

pub mod chip;
pub mod descriptor;
pub mod detect;
pub mod dlib;
pub mod error;
pub mod openness;
pub mod pose;
pub mod shape;
pub mod track;

pub use error::{FaceError, FormatProblem};
