//! Face chips: dlib's `get_face_chip_details` (the similarity transform that puts 5 or
//! 68 landmarks on a mean face) and `extract_image_chip` (bilinear sampling), as a
//! differentiable op: the chip is linear in the image pixels, so the gradient of any
//! loss on the chip maps back to the full image with [`ChipMap::backward`].
//!
//! Conventions follow dlib: pixel centres at integer coordinates, chip pixel `(c, r)`
//! maps to image point `A·(c, r) + b`, a sample whose 2×2 neighbourhood leaves the
//! image is black (0).
//!
//! dlib builds an image pyramid first when the chip is much smaller than its source
//! rectangle (rectangle area / 4 > chip area, i.e. a face rectangle above ≈ 300 px for
//! a 150 px chip); that path is not reproduced: [`ChipDetails::needs_pyramid`] says when
//! dlib would take it, and the chip is then sampled directly (aliased where dlib blurs).

use crate::error::{FaceError, Result};
use hifihead_core::Image;

/// A drectangle as dlib stores it: `left, top, right, bottom`; dlib counts its width
/// as `right − left + 1` (pixel centres at the corners).
pub type Rect = [f64; 4];

/// Where a chip comes from: dlib's `chip_details` (rectangle, rotation, size).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChipDetails {
    pub rect: Rect,
    /// Radians.
    pub angle: f64,
    pub rows: usize,
    pub cols: usize,
}

/// A 2-D affine map `p ↦ m·p + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Affine2 {
    pub m: [[f64; 2]; 2],
    pub t: [f64; 2],
}

impl Affine2 {
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        [self.m[0][0] * p[0] + self.m[0][1] * p[1] + self.t[0], self.m[1][0] * p[0] + self.m[1][1] * p[1] + self.t[1]]
    }

    /// The affine map taking `from[i]` to `to[i]` exactly (3 points; dlib's
    /// `find_affine_transform` with 3 pairs).
    pub fn from_3_points(from: [[f64; 2]; 3], to: [[f64; 2]; 3]) -> Option<Self> {
        let (a, b, c) = (from[0], from[1], from[2]);
        let (u, v) = ([b[0] - a[0], b[1] - a[1]], [c[0] - a[0], c[1] - a[1]]);
        let det = u[0] * v[1] - u[1] * v[0];
        if det.abs() < 1e-300 {
            return None;
        }
        // Inverse of [u v].
        let inv = [[v[1] / det, -v[0] / det], [-u[1] / det, u[0] / det]];
        let (tu, tv) = ([to[1][0] - to[0][0], to[1][1] - to[0][1]], [to[2][0] - to[0][0], to[2][1] - to[0][1]]);
        let mut m = [[0.0; 2]; 2];
        for r in 0..2 {
            // row r of [tu tv] · inv
            let (p, q) = (tu[r], tv[r]);
            m[r][0] = p * inv[0][0] + q * inv[1][0];
            m[r][1] = p * inv[0][1] + q * inv[1][1];
        }
        let t = [to[0][0] - (m[0][0] * a[0] + m[0][1] * a[1]), to[0][1] - (m[1][0] * a[0] + m[1][1] * a[1])];
        Some(Affine2 { m, t })
    }

    /// Least-squares similarity transform (scale, rotation, translation) taking
    /// `from` to `to` (dlib's `find_similarity_transform`; Umeyama's solution, which in
    /// 2-D without reflection is the closed form below).
    pub fn similarity(from: &[[f64; 2]], to: &[[f64; 2]]) -> Option<Self> {
        let n = from.len();
        if n < 2 || to.len() != n {
            return None;
        }
        let mean = |p: &[[f64; 2]]| {
            let s = p.iter().fold([0.0, 0.0], |a, q| [a[0] + q[0], a[1] + q[1]]);
            [s[0] / n as f64, s[1] / n as f64]
        };
        let (mf, mt) = (mean(from), mean(to));
        let (mut a, mut b, mut var) = (0.0, 0.0, 0.0);
        for (p, q) in from.iter().zip(to) {
            let (px, py) = (p[0] - mf[0], p[1] - mf[1]);
            let (qx, qy) = (q[0] - mt[0], q[1] - mt[1]);
            a += px * qx + py * qy;
            b += px * qy - py * qx;
            var += px * px + py * py;
        }
        if var <= 0.0 {
            return None;
        }
        let (a, b) = (a / var, b / var);
        let m = [[a, -b], [b, a]];
        let t = [mt[0] - (a * mf[0] - b * mf[1]), mt[1] - (b * mf[0] + a * mf[1])];
        Some(Affine2 { m, t })
    }
}

/// dlib's mean face (landmarks 17–67 on a unit square), `get_face_chip_details`.
const MEAN_FACE_X: [f64; 51] = [
    0.000213256,
    0.0752622,
    0.18113,
    0.29077,
    0.393397,
    0.586856,
    0.689483,
    0.799124,
    0.904991,
    0.98004,
    0.490127,
    0.490127,
    0.490127,
    0.490127,
    0.36688,
    0.426036,
    0.490127,
    0.554217,
    0.613373,
    0.121737,
    0.187122,
    0.265825,
    0.334606,
    0.260918,
    0.182743,
    0.645647,
    0.714428,
    0.793132,
    0.858516,
    0.79751,
    0.719335,
    0.254149,
    0.340985,
    0.428858,
    0.490127,
    0.551395,
    0.639268,
    0.726104,
    0.642159,
    0.556721,
    0.490127,
    0.423532,
    0.338094,
    0.290379,
    0.428096,
    0.490127,
    0.552157,
    0.689874,
    0.553364,
    0.490127,
    0.42689,
];
const MEAN_FACE_Y: [f64; 51] = [
    0.106454, 0.038915, 0.0187482, 0.0344891, 0.0773906, 0.0773906, 0.0344891, 0.0187482, 0.038915, 0.106454, 0.203352,
    0.307009, 0.409805, 0.515625, 0.587326, 0.609345, 0.628106, 0.609345, 0.587326, 0.216423, 0.178758, 0.179852,
    0.231733, 0.245099, 0.244077, 0.231733, 0.179852, 0.178758, 0.216423, 0.244077, 0.245099, 0.780233, 0.745405,
    0.727388, 0.742578, 0.727388, 0.745405, 0.780233, 0.864805, 0.902192, 0.909281, 0.902192, 0.864805, 0.784792,
    0.778746, 0.785343, 0.778746, 0.784792, 0.824182, 0.831803, 0.824182,
];
/// dlib's 5-point template (`shape_predictor_5_face_landmarks` order).
const MEAN_FACE_5: [[f64; 2]; 5] = [
    [0.8595674595992, 0.2134981538014],
    [0.6460604764104, 0.2289674387677],
    [0.1205750620789, 0.2137274526848],
    [0.3340850613712, 0.2290642403242],
    [0.4901123135679, 0.6277975316475],
];

impl ChipDetails {
    /// dlib's `get_face_chip_details(det, size, padding)` for 68 or 5 landmarks
    /// (dlib's face recognition uses size 150, padding 0.25).
    pub fn from_landmarks(landmarks: &[[f64; 2]], size: usize, padding: f64) -> Result<Self> {
        if padding.is_nan() || padding < 0.0 || size == 0 {
            return Err(FaceError::InvalidInput {
                what: "face chip",
                detail: format!("size {size}, padding {padding}: need size > 0, padding ≥ 0"),
            });
        }
        let norm = |p: [f64; 2]| {
            [
                (padding + p[0]) / (2.0 * padding + 1.0) * size as f64,
                (padding + p[1]) / (2.0 * padding + 1.0) * size as f64,
            ]
        };
        let (from, to): (Vec<[f64; 2]>, Vec<[f64; 2]>) = match landmarks.len() {
            5 => MEAN_FACE_5.iter().zip(landmarks).map(|(&m, &p)| (norm(m), p)).unzip(),
            68 => (17..68)
                // Ignore the lower lip and the eyebrows, as dlib does.
                .filter(|i| !((55..=59).contains(i) || (65..=67).contains(i) || (17..=26).contains(i)))
                .map(|i| (norm([MEAN_FACE_X[i - 17], MEAN_FACE_Y[i - 17]]), landmarks[i]))
                .unzip(),
            n => {
                return Err(FaceError::InvalidInput {
                    what: "face chip",
                    detail: format!("{n} landmarks; need 68 or 5"),
                })
            }
        };
        if to.iter().any(|p| !p[0].is_finite() || !p[1].is_finite()) {
            return Err(FaceError::InvalidInput { what: "face chip", detail: "non-finite landmark".into() });
        }
        let tform = Affine2::similarity(&from, &to).ok_or_else(|| FaceError::InvalidInput {
            what: "face chip",
            detail: "landmarks are degenerate (all at one point)".into(),
        })?;
        let p = [tform.m[0][0], tform.m[1][0]];
        let angle = p[1].atan2(p[0]);
        let scale = (p[0] * p[0] + p[1] * p[1]).sqrt();
        let c = tform.apply([size as f64 / 2.0, size as f64 / 2.0]);
        // dlib's centered_drect(p, w, h): a rectangle of dlib-width w, i.e. right − left = w − 1.
        let (w, h) = (size as f64 * scale - 1.0, size as f64 * scale - 1.0);
        Ok(ChipDetails {
            rect: [c[0] - w / 2.0, c[1] - h / 2.0, c[0] + w / 2.0, c[1] + h / 2.0],
            angle,
            rows: size,
            cols: size,
        })
    }

    /// The map from chip pixel `(c, r)` to image coordinates (dlib's extraction
    /// transform: chip corners (0,0), (cols−1,0), (0,rows−1) go to the rotated
    /// rectangle's top-left, top-right and bottom-left corners).
    pub fn chip_to_image(&self) -> Option<Affine2> {
        let [l, t, r, b] = self.rect;
        let centre = [(l + r) / 2.0, (t + b) / 2.0];
        let (s, c) = self.angle.sin_cos();
        let rot = |p: [f64; 2]| {
            let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
            [c * dx - s * dy + centre[0], s * dx + c * dy + centre[1]]
        };
        let (cols, rows) = (self.cols as f64, self.rows as f64);
        Affine2::from_3_points(
            [[0.0, 0.0], [cols - 1.0, 0.0], [0.0, rows - 1.0]],
            [rot([l, t]), rot([r, t]), rot([l, b])],
        )
    }

    /// Whether dlib would extract this chip from a down-sampled pyramid level
    /// (`pyramid_down<2>::rect_down(rect).area() > rows·cols`).
    pub fn needs_pyramid(&self) -> bool {
        let [l, t, r, b] = self.rect;
        // rect_down halves the rectangle (dlib width r − l + 1) per axis.
        ((r - l + 1.0) / 2.0) * ((b - t + 1.0) / 2.0) > (self.rows * self.cols) as f64
    }
}

/// The sampling of one chip: for each chip pixel, the four image pixels and weights
/// of its bilinear sample (empty when dlib would write black). Linear in the image, so
/// forward and backward share it.
#[derive(Clone, Debug)]
pub struct ChipMap {
    pub details: ChipDetails,
    pub image_width: usize,
    pub image_height: usize,
    /// Per chip pixel (row-major): `Some((index of the top-left pixel, fx, fy))`.
    taps: Vec<Option<(usize, f64, f64)>>,
}

impl ChipMap {
    pub fn new(details: ChipDetails, image_width: usize, image_height: usize) -> Result<Self> {
        let tform = details.chip_to_image().ok_or_else(|| FaceError::InvalidInput {
            what: "face chip",
            detail: format!("degenerate chip {details:?}"),
        })?;
        let mut taps = Vec::with_capacity(details.rows * details.cols);
        for r in 0..details.rows {
            for c in 0..details.cols {
                let p = tform.apply([c as f64, r as f64]);
                let (fl, ft) = (p[0].floor(), p[1].floor());
                let inside = fl >= 0.0 && ft >= 0.0 && fl + 1.0 < image_width as f64 && ft + 1.0 < image_height as f64;
                taps.push(if inside {
                    Some((ft as usize * image_width + fl as usize, p[0] - fl, p[1] - ft))
                } else {
                    None
                });
            }
        }
        Ok(ChipMap { details, image_width, image_height, taps })
    }

    /// `chip = S · image` on interleaved pixels with `ch` channels, any float type.
    pub fn forward_slice<T: num_traits::Float>(&self, image: &[T], ch: usize) -> Vec<T> {
        let w = self.image_width;
        let mut out = vec![T::zero(); self.taps.len() * ch];
        for (o, tap) in self.taps.iter().enumerate() {
            let Some((i, fx, fy)) = *tap else { continue };
            let (fx, fy) = (T::from(fx).unwrap_or_else(T::zero), T::from(fy).unwrap_or_else(T::zero));
            let one = T::one();
            for k in 0..ch {
                let (tl, tr) = (image[i * ch + k], image[(i + 1) * ch + k]);
                let (bl, br) = (image[(i + w) * ch + k], image[(i + w + 1) * ch + k]);
                out[o * ch + k] = (one - fy) * ((one - fx) * tl + fx * tr) + fy * ((one - fx) * bl + fx * br);
            }
        }
        out
    }

    /// `d_image += Sᵀ · d_chip` (the adjoint of [`ChipMap::forward_slice`]).
    pub fn backward_slice<T: num_traits::Float>(&self, d_chip: &[T], ch: usize, d_image: &mut [T]) {
        let w = self.image_width;
        for (o, tap) in self.taps.iter().enumerate() {
            let Some((i, fx, fy)) = *tap else { continue };
            let (fx, fy) = (T::from(fx).unwrap_or_else(T::zero), T::from(fy).unwrap_or_else(T::zero));
            let one = T::one();
            for k in 0..ch {
                let g = d_chip[o * ch + k];
                let add = |d: &mut T, v: T| *d = *d + v;
                add(&mut d_image[i * ch + k], (one - fy) * (one - fx) * g);
                add(&mut d_image[(i + 1) * ch + k], (one - fy) * fx * g);
                add(&mut d_image[(i + w) * ch + k], fy * (one - fx) * g);
                add(&mut d_image[(i + w + 1) * ch + k], fy * fx * g);
            }
        }
    }

    fn check(&self, image: &Image<f32>) -> Result<()> {
        if image.width() != self.image_width || image.height() != self.image_height {
            return Err(FaceError::InvalidInput {
                what: "face chip",
                detail: format!(
                    "image is {}×{}, the chip map was made for {}×{}",
                    image.width(),
                    image.height(),
                    self.image_width,
                    self.image_height
                ),
            });
        }
        Ok(())
    }

    /// The chip of `image` (any channel count; values as they are — dlib units 0..255
    /// for the descriptor).
    pub fn extract(&self, image: &Image<f32>) -> Result<Image<f32>> {
        self.check(image)?;
        let ch = image.channels();
        let data = self.forward_slice(image.data(), ch);
        Image::from_vec(self.details.cols, self.details.rows, ch, data)
            .map_err(|e| FaceError::InvalidInput { what: "face chip", detail: e.to_string() })
    }

    /// The gradient on the full image of a loss whose gradient on the chip is `d_chip`.
    pub fn backward(&self, d_chip: &Image<f32>) -> Result<Image<f32>> {
        let ch = d_chip.channels();
        if d_chip.width() != self.details.cols || d_chip.height() != self.details.rows {
            return Err(FaceError::InvalidInput {
                what: "chip gradient",
                detail: format!(
                    "{}×{}, expected {}×{}",
                    d_chip.width(),
                    d_chip.height(),
                    self.details.cols,
                    self.details.rows
                ),
            });
        }
        let mut d = Image::new(self.image_width, self.image_height, ch, 0.0f32);
        self.backward_slice(d_chip.data(), ch, d.data_mut());
        Ok(d)
    }
}

/// The descriptor-ready chip of a face: dlib's `get_face_chip(img, shape, 150, 0.25)`.
pub fn face_chip_map(landmarks: &[[f64; 2]], image_width: usize, image_height: usize) -> Result<ChipMap> {
    let details = ChipDetails::from_landmarks(landmarks, crate::descriptor::CHIP_SIZE, 0.25)?;
    ChipMap::new(details, image_width, image_height)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn similarity_recovers_a_known_transform() {
        let (s, a, t) = (1.7f64, 0.3f64, [5.0, -2.0]);
        let from = [[0.0, 0.0], [1.0, 0.0], [0.3, 2.0], [4.0, 1.0]];
        let to: Vec<[f64; 2]> = from
            .iter()
            .map(|p| [s * (a.cos() * p[0] - a.sin() * p[1]) + t[0], s * (a.sin() * p[0] + a.cos() * p[1]) + t[1]])
            .collect();
        let m = Affine2::similarity(&from, &to).unwrap();
        for (p, q) in from.iter().zip(&to) {
            let r = m.apply(*p);
            assert!((r[0] - q[0]).abs() < 1e-12 && (r[1] - q[1]).abs() < 1e-12);
        }
        let three = Affine2::from_3_points([from[0], from[1], from[2]], [to[0], to[1], to[2]]).unwrap();
        let r = three.apply(from[3]);
        assert!((r[0] - to[3][0]).abs() < 1e-12 && (r[1] - to[3][1]).abs() < 1e-12);
    }

    /// The chip is linear in the image, so backward must be the exact adjoint:
    /// ⟨S x, y⟩ = ⟨x, Sᵀ y⟩ for random x, y (f64, rounding only: 1e-9 relative).
    #[test]
    fn backward_is_the_adjoint_of_forward() {
        let (w, h) = (61usize, 47usize);
        let det = ChipDetails { rect: [10.3, 5.7, 50.1, 45.5], angle: 0.4, rows: 23, cols: 21 };
        let map = ChipMap::new(det, w, h).unwrap();
        let mut seed = 1u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let x: Vec<f64> = (0..w * h * 3).map(|_| rnd()).collect();
        let y: Vec<f64> = (0..21 * 23 * 3).map(|_| rnd()).collect();
        let sx = map.forward_slice(&x, 3);
        let mut sty = vec![0.0; x.len()];
        map.backward_slice(&y, 3, &mut sty);
        let a: f64 = sx.iter().zip(&y).map(|(p, q)| p * q).sum();
        let b: f64 = x.iter().zip(&sty).map(|(p, q)| p * q).sum();
        assert!((a - b).abs() < 1e-9 * a.abs().max(1.0), "{a} vs {b}");
        // Rotated corners fall outside the image partly: black there, no gradient.
        let det = ChipDetails { rect: [-20.0, -20.0, 30.0, 30.0], angle: 0.0, rows: 10, cols: 10 };
        let map = ChipMap::new(det, w, h).unwrap();
        let c = map.forward_slice(&vec![1.0f64; w * h * 3], 3);
        assert_eq!(c[0], 0.0);
        assert!((c[c.len() - 1] - 1.0).abs() < 1e-12);
    }
}
