//! Eye and mouth openness from the 68 iBUG landmarks, for screening closed-eye and
//! open-mouth frames (the fit assumes open eyes and a closed, neutral mouth).
//!
//! * Eye aspect ratio (Soukupová & Čech, "Real-Time Eye Blink Detection using Facial
//!   Landmarks", 2016): `EAR = (‖p₁−p₅‖ + ‖p₂−p₄‖) / (2‖p₀−p₃‖)` over an eye's six points
//!   (36–41 the subject's right eye, 42–47 the left). Open eyes give ≈ 0.25–0.35 on
//!   dlib's landmarks, closed ones ≈ 0.05–0.15; the usual threshold 0.2 is our default
//!   and is applied to the mean of both eyes (a wink is not "closed").
//! * Mouth aspect ratio on the inner lips: `MAR = (‖61−67‖ + ‖62−66‖ + ‖63−65‖) / (3‖60−64‖)`.
//!   A closed mouth gives ≈ 0–0.15 (dlib puts the inner-lip points together; dlib's mean face: 0.11), speech
//!   ≈ 0.1–0.3, a clearly open mouth > 0.35; default threshold 0.3, so talking-level
//!   openings pass and clearly open mouths are screened out.
//!
//! Both ratios are invariant to the face's scale, position and in-plane rotation; strong
//! yaw or pitch foreshortens them (a head pitched 30° down lowers the EAR by ≈ 15 %), so
//! screen frames of extreme pose by pose, not by these.

use crate::error::{FaceError, Result};

/// Thresholds of [`openness`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OpennessThresholds {
    /// Mean EAR below this = eyes closed (default 0.2).
    pub eyes_closed_below: f64,
    /// MAR above this = mouth open (default 0.3).
    pub mouth_open_above: f64,
}

impl Default for OpennessThresholds {
    fn default() -> Self {
        OpennessThresholds { eyes_closed_below: 0.2, mouth_open_above: 0.3 }
    }
}

/// Openness measures of one face.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Openness {
    /// EAR of the subject's right eye (36–41).
    pub right_eye: f64,
    /// EAR of the subject's left eye (42–47).
    pub left_eye: f64,
    /// Inner-lip MAR.
    pub mouth: f64,
    pub eyes_closed: bool,
    pub mouth_open: bool,
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// EAR of six eye points in dlib order (outer corner, two upper, inner corner, two lower).
pub fn eye_aspect_ratio(eye: &[[f64; 2]]) -> f64 {
    if eye.len() != 6 {
        return f64::NAN;
    }
    let w = dist(eye[0], eye[3]);
    if w <= 0.0 {
        return 0.0;
    }
    (dist(eye[1], eye[5]) + dist(eye[2], eye[4])) / (2.0 * w)
}

/// Inner-lip MAR of 68 landmarks.
pub fn mouth_aspect_ratio(lm: &[[f64; 2]]) -> f64 {
    if lm.len() != 68 {
        return f64::NAN;
    }
    let w = dist(lm[60], lm[64]);
    if w <= 0.0 {
        return 0.0;
    }
    (dist(lm[61], lm[67]) + dist(lm[62], lm[66]) + dist(lm[63], lm[65])) / (3.0 * w)
}

/// Eye and mouth state of a face with 68 landmarks.
pub fn openness(landmarks: &[[f64; 2]], t: &OpennessThresholds) -> Result<Openness> {
    if landmarks.len() != 68 {
        return Err(FaceError::InvalidInput {
            what: "openness",
            detail: format!("{} landmarks; need the 68 iBUG points", landmarks.len()),
        });
    }
    if landmarks.iter().flatten().any(|v| !v.is_finite()) {
        return Err(FaceError::InvalidInput { what: "openness", detail: "non-finite landmark".into() });
    }
    let right_eye = eye_aspect_ratio(&landmarks[36..42]);
    let left_eye = eye_aspect_ratio(&landmarks[42..48]);
    let mouth = mouth_aspect_ratio(landmarks);
    Ok(Openness {
        right_eye,
        left_eye,
        mouth,
        eyes_closed: 0.5 * (right_eye + left_eye) < t.eyes_closed_below,
        mouth_open: mouth > t.mouth_open_above,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::pose::MEAN_FACE_68;

    /// The stand-in mean face seen frontally (x right, y down), 1000 px per metre.
    fn frontal() -> Vec<[f64; 2]> {
        MEAN_FACE_68.iter().map(|p| [p[0] * 1000.0 + 300.0, -p[1] * 1000.0 + 200.0]).collect()
    }

    #[test]
    fn open_face_passes_closed_eyes_and_open_mouth_are_flagged() {
        let mut lm = frontal();
        let o = openness(&lm, &OpennessThresholds::default()).unwrap();
        assert!(o.right_eye > 0.2 && o.left_eye > 0.2, "{o:?}");
        assert!(!o.eyes_closed && !o.mouth_open);
        // Close the eyes: the lids' points move to the corner line.
        for (up, down) in [(37, 41), (38, 40), (43, 47), (44, 46)] {
            let m = 0.5 * (lm[up][1] + lm[down][1]);
            lm[up][1] = m - 0.5;
            lm[down][1] = m + 0.5;
        }
        // Open the mouth: the lower inner lip drops by 40 % of the mouth width.
        let w = lm[64][0] - lm[60][0];
        for k in 65..68 {
            lm[k][1] += 0.4 * w;
        }
        let o = openness(&lm, &OpennessThresholds::default()).unwrap();
        assert!(o.eyes_closed && o.mouth_open, "{o:?}");
        // Scale and rotation invariance.
        let (s, c) = (0.3f64.sin(), 0.3f64.cos());
        let moved: Vec<[f64; 2]> =
            lm.iter().map(|p| [2.0 * (c * p[0] - s * p[1]) + 7.0, 2.0 * (s * p[0] + c * p[1]) - 3.0]).collect();
        let o2 = openness(&moved, &OpennessThresholds::default()).unwrap();
        assert!((o2.mouth - o.mouth).abs() < 1e-9 && (o2.left_eye - o.left_eye).abs() < 1e-9);
        assert!(openness(&lm[..5], &OpennessThresholds::default()).is_err());
    }
}
