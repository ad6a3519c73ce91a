//! Realism measured (issue 15, point 6), shared by `tests/realism.rs` and the
//! `realism` example: dlib's 68 landmarks against the ground truth on the frontal
//! frames of a synthetic capture, the detector's score, and a contact sheet of
//! synthetic frames beside a real photo with both landmark sets drawn.
#![allow(dead_code, clippy::unwrap_used)]

use std::path::Path;

use hifihead_capture::gt::FrameTruth;
use hifihead_core::Image;
use hifihead_face::detect::FaceDetector;
use hifihead_face::shape::ShapePredictor;

/// A frontal frame: |yaw| and |pitch| under 10°, no blink, mouth-open or blur.
pub fn is_frontal(t: &FrameTruth) -> bool {
    t.yaw_deg.abs() < 10.0
        && t.pitch_deg.abs() < 10.0
        && t.blink == 0.0
        && t.mouth_open == 0.0
        && t.blur == 0.0
        && t.landmarks.is_some()
}

/// dlib's result on one image: the best-scoring face's box, score and 68 points.
#[derive(Clone, Debug)]
pub struct Found {
    pub rect: [i64; 4],
    pub score: f32,
    pub points: Vec<[f32; 2]>,
}

/// Detects (no upsampling) and predicts the best face of `img`.
pub fn detect(det: &FaceDetector, sp: &ShapePredictor, img: &Image<u8>) -> Option<Found> {
    let faces = det.detect(img, 0).unwrap();
    let best = faces.into_iter().max_by(|a, b| a.score.total_cmp(&b.score))?;
    let points = sp.predict(img, best.rect).unwrap();
    Some(Found { rect: best.rect, score: best.score, points })
}

/// Mean landmark errors over a capture's frontal frames.
#[derive(Clone, Debug, Default)]
pub struct Errors {
    pub frames: usize,
    pub missed: usize,
    /// Mean over frames of the mean of the 68 point errors (px).
    pub mean_px: f64,
    /// The same over the eyes (points 36–47).
    pub eyes_px: f64,
    pub score_mean: f64,
    pub score_min: f64,
    /// (frame, found) of the frontal frames, for pictures.
    pub found: Vec<(usize, Found)>,
}

/// dlib against the ground truth on the frontal frames of the capture in `dir`.
pub fn frontal_errors(dir: &Path, det: &FaceDetector, sp: &ShapePredictor) -> Errors {
    let gt = hifihead_capture::gt::read_ground_truth(dir).unwrap();
    let mut e = Errors { score_min: f64::INFINITY, ..Default::default() };
    for t in gt.frames.iter().filter(|t| is_frontal(t)) {
        let img = colour(dir, t.frame);
        let truth = t.landmarks.as_ref().unwrap();
        let Some(f) = detect(det, sp, &img) else {
            e.missed += 1;
            continue;
        };
        let d: Vec<f64> = f
            .points
            .iter()
            .zip(truth)
            .map(|(p, q)| ((p[0] as f64 - q[0]).powi(2) + (p[1] as f64 - q[1]).powi(2)).sqrt())
            .collect();
        e.mean_px += d.iter().sum::<f64>() / 68.0;
        e.eyes_px += d[36..48].iter().sum::<f64>() / 12.0;
        e.score_mean += f.score as f64;
        e.score_min = e.score_min.min(f.score as f64);
        e.frames += 1;
        e.found.push((t.frame, f));
    }
    let n = e.frames.max(1) as f64;
    e.mean_px /= n;
    e.eyes_px /= n;
    e.score_mean /= n;
    e
}

/// The 8-bit colour of frame `i` of a synthetic capture (`color/NNNNNN.jpg`).
pub fn colour(dir: &Path, i: usize) -> Image<u8> {
    hifihead_core::io::read_rgb8(dir.join(format!("color/{i:06}.jpg"))).unwrap()
}

fn dot(img: &mut Image<u8>, x: f64, y: f64, r: i64, c: [u8; 3]) {
    let (w, h) = img.dims();
    for dy in -r..=r {
        for dx in -r..=r {
            let (px, py) = (x.round() as i64 + dx, y.round() as i64 + dy);
            if px >= 0 && py >= 0 && (px as usize) < w && (py as usize) < h && dx * dx + dy * dy <= r * r {
                img.pixel_mut(px as usize, py as usize).copy_from_slice(&c);
            }
        }
    }
}

/// A square crop of `img` around `rect` (1.8 × its size), scaled to `side`, with the
/// points drawn (each set in its colour) — nearest-neighbour scaling.
pub fn crop(img: &Image<u8>, rect: [i64; 4], sets: &[(&[[f64; 2]], [u8; 3])], side: usize) -> Image<u8> {
    let (cx, cy) = ((rect[0] + rect[2]) as f64 / 2.0, (rect[1] + rect[3]) as f64 / 2.0);
    let half = 0.9 * ((rect[2] - rect[0]).max(rect[3] - rect[1])) as f64;
    let s = 2.0 * half / side as f64;
    let (w, h) = img.dims();
    let mut out = Image::new(side, side, 3, 0u8);
    for y in 0..side {
        for x in 0..side {
            let (sx, sy) = (cx - half + (x as f64 + 0.5) * s, cy - half + (y as f64 + 0.5) * s);
            if sx >= 0.0 && sy >= 0.0 && (sx as usize) < w && (sy as usize) < h {
                out.pixel_mut(x, y).copy_from_slice(img.pixel(sx as usize, sy as usize));
            }
        }
    }
    for (pts, c) in sets {
        for p in pts.iter() {
            dot(&mut out, (p[0] - (cx - half)) / s - 0.5, (p[1] - (cy - half)) / s - 0.5, 2, *c);
        }
    }
    out
}

/// Tiles equal-size images in rows of `cols` (white gaps).
pub fn tile(views: &[Image<u8>], cols: usize) -> Image<u8> {
    let (w, h) = views[0].dims();
    let cols = cols.clamp(1, views.len());
    let rows = views.len().div_ceil(cols);
    let mut out = Image::new(cols * (w + 4) + 4, rows * (h + 4) + 4, 3, 255u8);
    for (k, v) in views.iter().enumerate() {
        let (ox, oy) = (4 + (k % cols) * (w + 4), 4 + (k / cols) * (h + 4));
        for y in 0..h {
            for x in 0..w {
                out.pixel_mut(ox + x, oy + y).copy_from_slice(v.pixel(x, y));
            }
        }
    }
    out
}
