//! hifihead-face: face analysis on dlib's CC0 models, in pure Rust (no dlib at run time).
//!
//! * [`dlib`]: readers of dlib's serialisation (DNN nets: [`dlib::dnn::read_net`];
//!   ERT shape predictors: [`dlib::shape_predictor::read_shape_predictor`]).
//! * [`detect::FaceDetector`]: dlib's CNN (MMOD) face detector, same boxes as
//!   `dlib.cnn_face_detection_model_v1(img, upsample)`.
//! * [`shape::ShapePredictor`]: 68/5-point landmarks for a box, same points as dlib.
//! * [`nn`]: the network kernels both CNNs run on (im2col + GEMM convolution, ReLU,
//!   pooling), generic over `hifihead_core::Real`.
//! * `descriptor`, `chip`, `pose`, `track`, `openness`: face descriptor (+ input
//!   gradient), aligned chips, head pose, video tracking, eye/mouth state.
//! * [`FaceError`]: the error type.
//!
//! ```no_run
//! use hifihead_face::{detect::FaceDetector, shape::ShapePredictor};
//! let img = hifihead_core::io::read_rgb8("face.jpg").expect("image");
//! let det = FaceDetector::open("mmod_human_face_detector.dat")?;
//! let sp = ShapePredictor::open("shape_predictor_68_face_landmarks.dat")?;
//! for face in det.detect(&img, 0)? {
//!     let landmarks = sp.predict(&img, face.rect)?; // 68 × [x, y] pixels
//!     println!("{:?} {} {:?}", face.rect, face.score, landmarks[30]);
//! }
//! # Ok::<(), hifihead_face::FaceError>(())
//! ```

pub mod chip;
pub mod descriptor;
pub mod detect;
pub mod dlib;
pub mod error;
pub mod nn;
pub mod openness;
pub mod pose;
pub mod shape;
pub mod track;

pub use error::{FaceError, FormatProblem};
