//! dlib's ERT landmark predictor (`shape_predictor`), e.g. the 68-point iBUG model.
//!
//! Same algorithm as `dlib::shape_predictor::operator()`: start from the mean shape in
//! the box, and at each cascade level (a) fit the similarity transform from the mean
//! shape to the current shape, (b) read the level's feature pixels (anchor landmark +
//! transformed offset, mapped into the box, rounded to the nearest pixel; intensity
//! `(r+g+b)/3` integer, 0 outside the image), (c) add every tree's leaf. dlib returns
//! integer points (its `point` type); [`ShapePredictor::predict`] returns the
//! unrounded ones and [`round_points`] gives dlib's.

use std::path::Path;

use hifihead_core::Image;

use crate::dlib::shape_predictor::{read_shape_predictor, ShapePredictorModel};
use crate::error::FaceError;

/// A loaded landmark predictor.
#[derive(Debug, Clone)]
pub struct ShapePredictor {
    model: ShapePredictorModel,
}

/// A face box `[left, top, right, bottom]` (inclusive pixel coordinates, dlib's
/// `rectangle`).
pub type FaceBox = [i64; 4];

impl ShapePredictor {
    /// Load a `shape_predictor_*.dat` file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, FaceError> {
        Ok(ShapePredictor { model: read_shape_predictor(path)? })
    }

    /// Wrap a parsed model.
    pub fn from_model(model: ShapePredictorModel) -> Self {
        ShapePredictor { model }
    }

    /// Number of landmarks (68 or 5 for dlib's models).
    pub fn num_parts(&self) -> usize {
        self.model.num_parts
    }

    /// The model as read.
    pub fn model(&self) -> &ShapePredictorModel {
        &self.model
    }

    /// Landmarks `(x, y)` in image pixels for the face in `rect` of an 8-bit image with
    /// 1 (grey) or 3 (RGB) channels.
    pub fn predict(&self, img: &Image<u8>, rect: FaceBox) -> Result<Vec<[f32; 2]>, FaceError> {
        let ch = img.channels();
        if ch != 1 && ch != 3 {
            return Err(FaceError::InvalidInput {
                what: "landmark image",
                detail: format!("{ch} channels, need 1 or 3"),
            });
        }
        if rect.iter().any(|v| v.unsigned_abs() > 1 << 30) || rect[2] < rect[0] || rect[3] < rect[1] {
            return Err(FaceError::InvalidInput { what: "face box", detail: format!("{rect:?} is empty") });
        }
        let m = &self.model;
        let n = m.num_parts;
        let mut shape = m.initial_shape.clone();
        // unnormalizing_tform: unit square -> box corners.
        let (l, t) = (rect[0] as f64, rect[1] as f64);
        let (sx, sy) = ((rect[2] - rect[0]) as f64, (rect[3] - rect[1]) as f64);
        let (w, h) = (img.width() as i64, img.height() as i64);
        let data = img.data();
        let mut feats: Vec<f32> = Vec::new();
        let mut leaves: Vec<&[f32]> = Vec::new();
        for level in &m.cascades {
            let a = similarity_2x2(&m.initial_shape, &shape);
            feats.clear();
            for (&anchor, d) in level.anchor_idx.iter().zip(&level.deltas) {
                let ai = anchor as usize;
                let px = a[0] * d[0] + a[1] * d[1] + shape[2 * ai];
                let py = a[2] * d[0] + a[3] * d[1] + shape[2 * ai + 1];
                let x = round(l + px as f64 * sx);
                let y = round(t + py as f64 * sy);
                let v = if x >= 0 && y >= 0 && x < w && y < h {
                    let i = (y as usize * w as usize + x as usize) * ch;
                    if ch == 3 {
                        ((data[i] as u32 + data[i + 1] as u32 + data[i + 2] as u32) / 3) as f32
                    } else {
                        data[i] as f32
                    }
                } else {
                    0.0
                };
                feats.push(v);
            }
            // All trees of a level read the same features: find every leaf first, then
            // add them (independent loads overlap better than a traversal + add chain).
            leaves.clear();
            for tree in &level.trees {
                let ns = tree.splits.len();
                let mut i = 0usize;
                while i < ns {
                    let s = tree.splits[i];
                    i = if feats[s.idx1 as usize] - feats[s.idx2 as usize] > s.thresh { 2 * i + 1 } else { 2 * i + 2 };
                }
                leaves.push(&tree.leaves[(i - ns) * 2 * n..(i - ns + 1) * 2 * n]);
            }
            for leaf in &leaves {
                for (s, v) in shape.iter_mut().zip(leaf.iter()) {
                    *s += *v;
                }
            }
        }
        Ok((0..n).map(|i| [(l + shape[2 * i] as f64 * sx) as f32, (t + shape[2 * i + 1] as f64 * sy) as f32]).collect())
    }
}

/// dlib's integer landmarks (nearest pixel) from [`ShapePredictor::predict`]'s.
pub fn round_points(points: &[[f32; 2]]) -> Vec<[i64; 2]> {
    points.iter().map(|p| [round(p[0] as f64), round(p[1] as f64)]).collect()
}

fn round(v: f64) -> i64 {
    (v + 0.5).floor() as i64
}

/// The 2×2 part `[a, b; c, d]` of the least-squares similarity transform taking the
/// `from` points to the `to` points (dlib's `find_similarity_transform`, Umeyama; for
/// a rotation + uniform scale it has this closed form).
fn similarity_2x2(from: &[f32], to: &[f32]) -> [f32; 4] {
    let n = from.len() / 2;
    if n < 2 {
        return [1.0, 0.0, 0.0, 1.0];
    }
    let (mut fx, mut fy, mut tx, mut ty) = (0f64, 0f64, 0f64, 0f64);
    for i in 0..n {
        fx += from[2 * i] as f64;
        fy += from[2 * i + 1] as f64;
        tx += to[2 * i] as f64;
        ty += to[2 * i + 1] as f64;
    }
    let nf = n as f64;
    let (fx, fy, tx, ty) = (fx / nf, fy / nf, tx / nf, ty / nf);
    let (mut ss, mut dot, mut cross) = (0f64, 0f64, 0f64);
    for i in 0..n {
        let (ax, ay) = (from[2 * i] as f64 - fx, from[2 * i + 1] as f64 - fy);
        let (bx, by) = (to[2 * i] as f64 - tx, to[2 * i + 1] as f64 - ty);
        ss += ax * ax + ay * ay;
        dot += ax * bx + ay * by;
        cross += ax * by - ay * bx;
    }
    if ss == 0.0 {
        return [1.0, 0.0, 0.0, 1.0];
    }
    let (p, q) = (dot / ss, cross / ss);
    [p as f32, -q as f32, q as f32, p as f32]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn similarity_recovers_rotation_scale() {
        let from = [0.0f32, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 1.0];
        let (c, s) = (2.0f32 * 0.3f32.cos(), 2.0f32 * 0.3f32.sin());
        let to: Vec<f32> =
            from.chunks(2).flat_map(|p| [c * p[0] - s * p[1] + 5.0, s * p[0] + c * p[1] - 1.0]).collect();
        let a = similarity_2x2(&from, &to);
        for (x, y) in a.iter().zip([c, -s, s, c]) {
            assert!((x - y).abs() < 1e-5);
        }
    }
}
