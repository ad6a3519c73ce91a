//! Face chips: dlib's `get_face_chip_details` (the similarity transform that puts 5 or
//! 68 landmarks on a mean face) and `extract_image_chip` (bilinear sampling), as a
//! differentiable op: the chip is linear in the image pixels, so the gradient of any
//! loss on the chip maps back to the full image with [`ChipMap::backward`].
//!
//! Conventions follow dlib: pixel centres at integer coordinates, chip pixel `(c, r)`
//! maps to image point `A·(c, r) + b`, a sample whose 2×2 neighbourhood leaves the
//! image is black (0).
//!
//! This module knows nothing of the networks that read chips (it sits below them):
//! the descriptor's chip (size and padding) is `descriptor::face_chip_map`.
//!
//! When the chip is much smaller than its source rectangle (rectangle area / 4 > chip
//! area, i.e. a chip rectangle above ≈ 300 px for a 150 px chip) dlib first takes a
//! crop of the image down a `pyramid_down<2>` pyramid and samples that; so does
//! [`ChipMap`] (in float: dlib truncates each level to 8 bits), and the pyramid's
//! adjoint is part of the backward pass.

use crate::error::{FaceError, Result};
use hifihead_core::{Image, Real};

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

    /// Whether dlib extracts this chip from a down-sampled pyramid level
    /// (`pyramid_down<2>::rect_down(rect).area() > rows·cols`).
    pub fn needs_pyramid(&self) -> bool {
        rect_area(rect_down(self.rect)) > (self.rows * self.cols) as f64
    }
}

/// The sampling of one chip: optionally a crop of the image taken down a dlib
/// `pyramid_down<2>` image pyramid, then for each chip pixel the four pixels and
/// weights of its bilinear sample (none when dlib would write black). Linear in the
/// image, so forward and backward share it.
#[derive(Clone, Debug)]
pub struct ChipMap {
    pub details: ChipDetails,
    pub image_width: usize,
    pub image_height: usize,
    /// Pyramid levels between the image crop and the sampled image (0 = sample the image).
    pub levels: usize,
    /// The crop `(x0, y0, w, h)` the pyramid is built on (the whole image without pyramid).
    crop: (usize, usize, usize, usize),
    /// Width of the sampled (crop-pyramid) image.
    sample_width: usize,
    /// Per chip pixel (row-major): `Some((index of the top-left pixel, fx, fy))`.
    taps: Vec<Option<(usize, f64, f64)>>,
}

/// `pyramid_down<2>`'s point map.
fn point_down(p: [f64; 2]) -> [f64; 2] {
    [p[0] / 2.0 - 1.25, p[1] / 2.0 - 0.75]
}

fn rect_down(r: Rect) -> Rect {
    let a = point_down([r[0], r[1]]);
    let b = point_down([r[2], r[3]]);
    [a[0], a[1], b[0], b[1]]
}

/// dlib's drectangle area: `(right − left + 1)·(bottom − top + 1)`, 0 when empty.
fn rect_area(r: Rect) -> f64 {
    if r[2] < r[0] || r[3] < r[1] {
        0.0
    } else {
        (r[2] - r[0] + 1.0) * (r[3] - r[1] + 1.0)
    }
}

/// One `pyramid_down<2>` level on interleaved pixels: a separable [1 4 6 4 1]/16 filter
/// and every other row/column; output `((h−3)/2) × ((w−3)/2)`, empty when `h` or `w` ≤ 8.
/// (dlib truncates each level to 8 bits; this float version does not.)
pub fn pyramid_down2<T: Real>(src: &[T], w: usize, h: usize, ch: usize) -> (Vec<T>, usize, usize) {
    if w <= 8 || h <= 8 {
        return (Vec::new(), 0, 0);
    }
    let (ow, oh) = ((w - 3) / 2, (h - 3) / 2);
    let k = [1.0, 4.0, 6.0, 4.0, 1.0].map(|v| T::from(v).unwrap_or_else(T::zero));
    let norm = T::from(1.0 / 256.0).unwrap_or_else(T::zero);
    let mut tmp = vec![T::zero(); h * ow * ch];
    for r in 0..h {
        for c in 0..ow {
            for q in 0..ch {
                let mut acc = T::zero();
                for (j, &kj) in k.iter().enumerate() {
                    acc += kj * src[(r * w + 2 * c + j) * ch + q];
                }
                tmp[(r * ow + c) * ch + q] = acc;
            }
        }
    }
    let mut out = vec![T::zero(); oh * ow * ch];
    for r in 0..oh {
        for c in 0..ow {
            for q in 0..ch {
                let mut acc = T::zero();
                for (i, &ki) in k.iter().enumerate() {
                    acc += ki * tmp[((2 * r + i) * ow + c) * ch + q];
                }
                out[(r * ow + c) * ch + q] = acc * norm;
            }
        }
    }
    (out, ow, oh)
}

/// The adjoint of [`pyramid_down2`]: `d_src += Pᵀ d_out`.
pub fn pyramid_down2_backward<T: Real>(d_out: &[T], w: usize, h: usize, ch: usize, d_src: &mut [T]) {
    if w <= 8 || h <= 8 {
        return;
    }
    let (ow, oh) = ((w - 3) / 2, (h - 3) / 2);
    let k = [1.0, 4.0, 6.0, 4.0, 1.0].map(|v| T::from(v).unwrap_or_else(T::zero));
    let norm = T::from(1.0 / 256.0).unwrap_or_else(T::zero);
    let mut tmp = vec![T::zero(); h * ow * ch];
    for r in 0..oh {
        for c in 0..ow {
            for q in 0..ch {
                let g = d_out[(r * ow + c) * ch + q] * norm;
                for (i, &ki) in k.iter().enumerate() {
                    let t = &mut tmp[((2 * r + i) * ow + c) * ch + q];
                    *t += ki * g;
                }
            }
        }
    }
    for r in 0..h {
        for c in 0..ow {
            for q in 0..ch {
                let g = tmp[(r * ow + c) * ch + q];
                for (j, &kj) in k.iter().enumerate() {
                    let d = &mut d_src[(r * w + 2 * c + j) * ch + q];
                    *d += kj * g;
                }
            }
        }
    }
}

impl ChipMap {
    /// dlib's `extract_image_chips` geometry for one chip: the pyramid depth, the crop it
    /// builds the pyramid on, and the bilinear taps.
    pub fn new(details: ChipDetails, image_width: usize, image_height: usize) -> Result<Self> {
        let bad = || FaceError::InvalidInput { what: "face chip", detail: format!("degenerate chip {details:?}") };
        let size = (details.rows * details.cols) as f64;
        let mut depth = 0usize;
        let mut grow = 2.0;
        let mut r = rect_down(details.rect);
        while rect_area(r) > size && depth < 30 {
            r = rect_down(r);
            depth += 1;
            grow = grow * 2.0 + 2.0;
        }
        let (rect, crop) = if depth == 0 {
            (details.rect, (0, 0, image_width, image_height))
        } else {
            // Bounding box of the rotated chip rectangle, grown, clipped, rounded (dlib).
            let [l, t, rr, b] = details.rect;
            let centre = [(l + rr) / 2.0, (t + b) / 2.0];
            let (sn, cs) = details.angle.sin_cos();
            let rot = |p: [f64; 2]| {
                let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
                [cs * dx - sn * dy + centre[0], sn * dx + cs * dy + centre[1]]
            };
            let pts = [rot([l, t]), rot([rr, t]), rot([l, b]), rot([rr, b])];
            let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
            for p in pts {
                x0 = x0.min(p[0]);
                y0 = y0.min(p[1]);
                x1 = x1.max(p[0]);
                y1 = y1.max(p[1]);
            }
            let (x0, y0) = ((x0 - grow).max(0.0), (y0 - grow).max(0.0));
            let (x1, y1) = ((x1 + grow).min(image_width as f64 - 1.0), (y1 + grow).min(image_height as f64 - 1.0));
            let round = |v: f64| (v + 0.5).floor();
            let (bx0, by0, bx1, by1) = (round(x0), round(y0), round(x1), round(y1));
            if bx1 < bx0 || by1 < by0 {
                return Err(bad());
            }
            let crop = (bx0 as usize, by0 as usize, (bx1 - bx0) as usize + 1, (by1 - by0) as usize + 1);
            let mut rect = [l - bx0, t - by0, rr - bx0, b - by0];
            for _ in 0..depth {
                rect = rect_down(rect);
            }
            (rect, crop)
        };
        let (mut sw, mut sh) = (crop.2, crop.3);
        for _ in 0..depth {
            if sw <= 8 || sh <= 8 {
                sw = 0;
                sh = 0;
                break;
            }
            sw = (sw - 3) / 2;
            sh = (sh - 3) / 2;
        }
        // Sample the level with dlib's corner mapping of the down-scaled rectangle.
        let sampled = ChipDetails { rect, ..details };
        let tform = sampled.chip_to_image().ok_or_else(bad)?;
        let mut taps = Vec::with_capacity(details.rows * details.cols);
        for r in 0..details.rows {
            for c in 0..details.cols {
                let p = tform.apply([c as f64, r as f64]);
                let (fl, ft) = (p[0].floor(), p[1].floor());
                let inside = fl >= 0.0 && ft >= 0.0 && fl + 1.0 < sw as f64 && ft + 1.0 < sh as f64;
                taps.push(if inside { Some((ft as usize * sw + fl as usize, p[0] - fl, p[1] - ft)) } else { None });
            }
        }
        Ok(ChipMap { details, image_width, image_height, levels: depth, crop, sample_width: sw, taps })
    }

    /// The image the taps read: the crop taken down the pyramid.
    fn pyramid<T: Real>(&self, image: &[T], ch: usize) -> Vec<T> {
        let (x0, y0, w, h) = self.crop;
        let mut cur = Vec::with_capacity(w * h * ch);
        for y in y0..y0 + h {
            cur.extend_from_slice(&image[(y * self.image_width + x0) * ch..(y * self.image_width + x0 + w) * ch]);
        }
        let (mut cw, mut chh) = (w, h);
        for _ in 0..self.levels {
            let (next, nw, nh) = pyramid_down2(&cur, cw, chh, ch);
            cur = next;
            cw = nw;
            chh = nh;
        }
        cur
    }

    /// `chip = S · image` on interleaved pixels with `ch` channels, any float type.
    pub fn forward_slice<T: Real>(&self, image: &[T], ch: usize) -> Vec<T> {
        let owned;
        let src: &[T] = if self.levels == 0 {
            image
        } else {
            owned = self.pyramid(image, ch);
            &owned
        };
        let w = self.sample_width;
        let mut out = vec![T::zero(); self.taps.len() * ch];
        for (o, tap) in self.taps.iter().enumerate() {
            let Some((i, fx, fy)) = *tap else { continue };
            let (fx, fy) = (T::from(fx).unwrap_or_else(T::zero), T::from(fy).unwrap_or_else(T::zero));
            let one = T::one();
            for k in 0..ch {
                let (tl, tr) = (src[i * ch + k], src[(i + 1) * ch + k]);
                let (bl, br) = (src[(i + w) * ch + k], src[(i + w + 1) * ch + k]);
                out[o * ch + k] = (one - fy) * ((one - fx) * tl + fx * tr) + fy * ((one - fx) * bl + fx * br);
            }
        }
        out
    }

    /// `d_image += Sᵀ · d_chip` (the adjoint of [`ChipMap::forward_slice`]).
    pub fn backward_slice<T: Real>(&self, d_chip: &[T], ch: usize, d_image: &mut [T]) {
        let (x0, y0, cw, chh) = self.crop;
        // Sizes of every pyramid level.
        let mut dims = vec![(cw, chh)];
        for _ in 0..self.levels {
            let (w, h) = dims[dims.len() - 1];
            dims.push(if w <= 8 || h <= 8 { (0, 0) } else { ((w - 3) / 2, (h - 3) / 2) });
        }
        let (sw, sh) = dims[dims.len() - 1];
        let mut d = vec![T::zero(); sw * sh * ch];
        let w = self.sample_width;
        for (o, tap) in self.taps.iter().enumerate() {
            let Some((i, fx, fy)) = *tap else { continue };
            let (fx, fy) = (T::from(fx).unwrap_or_else(T::zero), T::from(fy).unwrap_or_else(T::zero));
            let one = T::one();
            for k in 0..ch {
                let g = d_chip[o * ch + k];
                let add = |d: &mut T, v: T| *d += v;
                add(&mut d[i * ch + k], (one - fy) * (one - fx) * g);
                add(&mut d[(i + 1) * ch + k], (one - fy) * fx * g);
                add(&mut d[(i + w) * ch + k], fy * (one - fx) * g);
                add(&mut d[(i + w + 1) * ch + k], fy * fx * g);
            }
        }
        if self.levels == 0 {
            d_image.iter_mut().zip(&d).for_each(|(a, &b)| *a += b);
            return;
        }
        for lv in (0..self.levels).rev() {
            let (w, h) = dims[lv];
            let mut up = vec![T::zero(); w * h * ch];
            pyramid_down2_backward(&d, w, h, ch, &mut up);
            d = up;
        }
        for y in 0..chh {
            for x in 0..cw * ch {
                let di = &mut d_image[((y0 + y) * self.image_width + x0) * ch + x];
                *di += d[y * cw * ch + x];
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
        // Through two pyramid levels (a 700 px rectangle for a 21×23 chip) the backward
        // pass is still the exact adjoint.
        let (bw, bh) = (260usize, 240usize);
        let det = ChipDetails { rect: [20.3, 15.2, 230.8, 225.1], angle: -0.2, rows: 23, cols: 21 };
        let map = ChipMap::new(det, bw, bh).unwrap();
        assert!(map.levels >= 2, "levels {}", map.levels);
        let x: Vec<f64> = (0..bw * bh * 3).map(|_| rnd()).collect();
        let sx = map.forward_slice(&x, 3);
        let mut sty = vec![0.0; x.len()];
        map.backward_slice(&y, 3, &mut sty);
        let a: f64 = sx.iter().zip(&y).map(|(p, q)| p * q).sum();
        let b: f64 = x.iter().zip(&sty).map(|(p, q)| p * q).sum();
        assert!((a - b).abs() < 1e-9 * a.abs().max(1.0), "pyramid: {a} vs {b}");
        // Rotated corners fall outside the image partly: black there, no gradient.
        let det = ChipDetails { rect: [-20.0, -20.0, 30.0, 30.0], angle: 0.0, rows: 10, cols: 10 };
        let map = ChipMap::new(det, w, h).unwrap();
        let c = map.forward_slice(&vec![1.0f64; w * h * 3], 3);
        assert_eq!(c[0], 0.0);
        assert!((c[c.len() - 1] - 1.0).abs() < 1e-12);
    }
}
