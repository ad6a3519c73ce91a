//! Readers of dlib's serialisation formats (our own code, no dlib at run time).
//!
//! * [`ser`]: primitive coding (integers, floats, strings, tensors).
//! * [`dnn`]: DNN networks (`mmod_human_face_detector.dat`,
//!   `dlib_face_recognition_resnet_model_v1.dat`).
//! * [`shape_predictor`]: ERT landmark models (`shape_predictor_68_face_landmarks.dat`,
//!   `shape_predictor_5_face_landmarks.dat`).

pub mod dnn;
pub mod ser;
pub mod shape_predictor;
