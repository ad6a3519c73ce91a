//! dlib's CNN face detector (`mmod_human_face_detector.dat`) on the CPU.
//!
//! Reproduces `dlib.cnn_face_detection_model_v1(img, upsample)` (dlib 20):
//!
//! 1. `upsample` times `pyramid_up` with `pyramid_down<2>` (bilinear resize to
//!    `(2H+1) × (2W+2)`, dlib's size rule).
//! 2. `input_rgb_image_pyramid<pyramid_down<6>>`: every level `floor(5/6·size)` of the
//!    previous until it is < 5 rows, tiled into one tensor with dlib's layout
//!    (`compute_tiled_image_pyramid_details`: padding 10, outer padding 11), each level
//!    a bilinear resize of the previous level, values `(pixel - mean)/256`.
//! 3. The conv stack (affine layers folded into the convolutions at load time, ReLUs
//!    fused) on the crate's kernels ([`crate::nn`]: im2col + GEMM, tiles of output rows
//!    in parallel with rayon).
//! 4. MMOD decoding: every output position scoring above `adjust_threshold` (0) gives
//!    an 80×80 window centred at the mapped input point; the window is mapped from
//!    tensor space to image space through the nearest pyramid tile; non-max
//!    suppression in score order with the file's `overlaps_nms`; boxes rounded to
//!    integers and mapped back through the upsampling with `pyramid_down<2>::rect_down`.

use std::path::Path;

use hifihead_core::Image;

use crate::dlib::dnn::{read_net, BoxOverlap, DnnNet, InputLayer, Layer, LossLayer};
use crate::error::FaceError;
use crate::nn::{Activation, Conv, Tensor, Threads};

/// The face width [`FaceDetector::detect_near`] resizes a region to: the detector's
/// window is 80 px, so a face turned away or a little smaller than its hint still fits.
pub const NEAR_FACE_PX: f64 = 120.0;

/// Bilinear resize of an 8-bit image (pixel-centre mapping, as
/// `Image::<f32>::resize_bilinear`).
fn resize_u8_bilinear(img: &Image<u8>, width: usize, height: usize) -> Image<u8> {
    let (w, h, c) = (img.width(), img.height(), img.channels());
    let (sx, sy) = (w as f32 / width as f32, h as f32 / height as f32);
    let mut out = Image::new(width, height, c, 0u8);
    let src = img.data();
    for y in 0..height {
        let ys = ((y as f32 + 0.5) * sy - 0.5).clamp(0.0, (h - 1) as f32);
        let (y0, ay) = (ys.floor() as usize, ys - ys.floor());
        let y1 = (y0 + 1).min(h - 1);
        for x in 0..width {
            let xs = ((x as f32 + 0.5) * sx - 0.5).clamp(0.0, (w - 1) as f32);
            let (x0, ax) = (xs.floor() as usize, xs - xs.floor());
            let x1 = (x0 + 1).min(w - 1);
            for k in 0..c {
                let p = |xx: usize, yy: usize| src[(yy * w + xx) * c + k] as f32;
                let v = (p(x0, y0) * (1.0 - ax) + p(x1, y0) * ax) * (1.0 - ay)
                    + (p(x0, y1) * (1.0 - ax) + p(x1, y1) * ax) * ay;
                out.set(x, y, k, v.round().clamp(0.0, 255.0) as u8);
            }
        }
    }
    out
}

/// A rectangle with dlib's inclusive conventions: width = `right - left + 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DRect {
    pub left: f64,
    pub top: f64,
    pub right: f64,
    pub bottom: f64,
}

impl DRect {
    pub fn width(&self) -> f64 {
        if self.right < self.left {
            0.0
        } else {
            self.right - self.left + 1.0
        }
    }
    pub fn height(&self) -> f64 {
        if self.bottom < self.top {
            0.0
        } else {
            self.bottom - self.top + 1.0
        }
    }
    pub fn area(&self) -> f64 {
        self.width() * self.height()
    }
    pub fn intersect(&self, o: &DRect) -> DRect {
        DRect {
            left: self.left.max(o.left),
            top: self.top.max(o.top),
            right: self.right.min(o.right),
            bottom: self.bottom.min(o.bottom),
        }
    }
    /// Intersection over union (dlib's `box_intersection_over_union`).
    pub fn iou(&self, o: &DRect) -> f64 {
        let inner = self.intersect(o).area();
        if inner == 0.0 {
            return 0.0;
        }
        inner / (self.area() + o.area() - inner)
    }
    /// Round every side to the nearest integer (dlib's drectangle → rectangle).
    pub fn rounded(&self) -> [i64; 4] {
        [round(self.left), round(self.top), round(self.right), round(self.bottom)]
    }
}

fn round(v: f64) -> i64 {
    (v + 0.5).floor() as i64
}

fn overlaps(o: &BoxOverlap, a: &DRect, b: &DRect) -> bool {
    let inner = a.intersect(b).area();
    if inner == 0.0 {
        return false;
    }
    let outer = a.area() + b.area() - inner;
    inner / outer > o.iou_thresh
        || inner / a.area() > o.percent_covered_thresh
        || inner / b.area() > o.percent_covered_thresh
}

/// One detected face: integer box `[left, top, right, bottom]` (inclusive, dlib's
/// `rectangle`) in the input image and the detector's confidence.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    pub rect: [i64; 4],
    pub score: f32,
}

/// A convolution with its following affine folded in, and optionally a ReLU.
#[derive(Debug, Clone)]
struct FusedConv {
    conv: Conv<f32>,
    act: Activation,
}

/// The loaded CNN face detector.
#[derive(Debug, Clone)]
pub struct FaceDetector {
    convs: Vec<FusedConv>,
    avg_rgb: [f32; 3],
    padding: usize,
    outer_padding: usize,
    window: (f64, f64),
    nms: BoxOverlap,
}

impl FaceDetector {
    /// Load `mmod_human_face_detector.dat`.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, FaceError> {
        let path = path.as_ref();
        let net = read_net(path)?;
        Self::from_net(&net).map_err(|detail| FaceError::Unsupported {
            path: path.to_path_buf(),
            kind: "face detector network",
            detail,
        })
    }

    /// Build from a parsed network (conv/affine/relu stack under `loss_mmod`).
    pub fn from_net(net: &DnnNet) -> Result<Self, String> {
        let LossLayer::Mmod(opts) = &net.loss else {
            return Err("loss layer is not loss_mmod".into());
        };
        if opts.detector_windows.len() != 1 || opts.use_bounding_box_regression {
            return Err("only one detector window without box regression is supported".into());
        }
        let InputLayer::RgbImagePyramid { avg_rgb, pyramid_padding, pyramid_outer_padding } = net.input else {
            return Err("input layer is not input_rgb_image_pyramid".into());
        };
        let mut convs: Vec<FusedConv> = Vec::new();
        for (i, l) in net.layers.iter().enumerate() {
            match l {
                Layer::Conv(c) => convs.push(FusedConv { conv: Conv::from(c), act: Activation::Identity }),
                Layer::Affine(a) => {
                    let Some(FusedConv { conv: c, .. }) = convs.last_mut().filter(|c| c.act == Activation::Identity)
                    else {
                        return Err(format!("layer {i}: affine not directly after a conv"));
                    };
                    if !a.conv_mode || a.gamma.len() != c.cout || a.beta.len() != c.cout {
                        return Err(format!("layer {i}: affine does not match the conv"));
                    }
                    let kk = c.k();
                    for m in 0..c.cout {
                        for v in &mut c.filters[m * kk..(m + 1) * kk] {
                            *v *= a.gamma[m];
                        }
                        c.bias[m] = c.bias[m] * a.gamma[m] + a.beta[m];
                    }
                }
                Layer::Relu => {
                    let Some(c) = convs.last_mut().filter(|c| c.act == Activation::Identity) else {
                        return Err(format!("layer {i}: relu not after a conv"));
                    };
                    c.act = Activation::Relu;
                }
                other => return Err(format!("layer {i}: unsupported layer {other:?}")),
            }
        }
        if convs.is_empty() || convs.last().map(|c| c.conv.cout) != Some(1) {
            return Err("the last conv must have one output channel".into());
        }
        let w = &opts.detector_windows[0];
        Ok(FaceDetector {
            convs,
            avg_rgb,
            padding: pyramid_padding as usize,
            outer_padding: pyramid_outer_padding as usize,
            window: (w.width as f64, w.height as f64),
            nms: opts.overlaps_nms,
        })
    }

    /// Detect faces in an 8-bit RGB image (3 interleaved channels), like
    /// `dlib.cnn_face_detection_model_v1(img, upsample)`.
    pub fn detect(&self, img: &Image<u8>, upsample: u32) -> Result<Vec<Detection>, FaceError> {
        self.detect_with_threshold(img, upsample, 0.0)
    }

    /// Faces near a known face box `hint` (a tracker re-detecting its face): the region
    /// of twice the box's size around it is cropped and resized so that the box is
    /// [`NEAR_FACE_PX`] wide (at most ×2), and detected at that one scale without
    /// upsampling. The CNN's cost follows the pixel count, so this costs a fraction of
    /// a whole-frame detection (a 150-px face in a 640×480 frame: 240×240 pixels
    /// against 640×480 at upsample 0, 1280×960 at 1). Boxes are in `img`'s pixels.
    pub fn detect_near(&self, img: &Image<u8>, hint: [i64; 4]) -> Result<Vec<Detection>, FaceError> {
        let (w, h) = (img.width() as i64, img.height() as i64);
        let (bw, bh) = ((hint[2] - hint[0] + 1).max(1), (hint[3] - hint[1] + 1).max(1));
        let (x0, y0) = ((hint[0] - bw / 2).clamp(0, w - 1), (hint[1] - bh / 2).clamp(0, h - 1));
        let (x1, y1) = ((hint[2] + bw / 2).clamp(0, w - 1), (hint[3] + bh / 2).clamp(0, h - 1));
        if x1 <= x0 || y1 <= y0 {
            return Ok(Vec::new());
        }
        let (cw, ch) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
        let crop = img
            .crop(x0 as usize, y0 as usize, cw, ch)
            .map_err(|e| FaceError::InvalidInput { what: "detector region", detail: e.to_string() })?;
        let s = (NEAR_FACE_PX / bw.max(bh) as f64).min(2.0);
        let (rw, rh) = (((cw as f64 * s).round() as usize).max(1), ((ch as f64 * s).round() as usize).max(1));
        let region = resize_u8_bilinear(&crop, rw, rh);
        let (sx, sy) = (cw as f64 / rw as f64, ch as f64 / rh as f64);
        Ok(self
            .detect(&region, 0)?
            .into_iter()
            .map(|d| {
                let r = d.rect;
                let map = |v: i64, sc: f64, o: i64| ((v as f64 + 0.5) * sc - 0.5).round() as i64 + o;
                Detection {
                    rect: [map(r[0], sx, x0), map(r[1], sy, y0), map(r[2], sx, x0), map(r[3], sy, y0)],
                    score: d.score,
                }
            })
            .collect())
    }

    /// [`detect`](Self::detect) with dlib's `adjust_threshold`.
    pub fn detect_with_threshold(
        &self,
        img: &Image<u8>,
        upsample: u32,
        adjust_threshold: f64,
    ) -> Result<Vec<Detection>, FaceError> {
        if img.channels() != 3 {
            return Err(FaceError::InvalidInput {
                what: "detector image",
                detail: format!("{} channels, need 3 (RGB)", img.channels()),
            });
        }
        if upsample > 4 {
            return Err(FaceError::InvalidInput { what: "upsample", detail: format!("{upsample} > 4") });
        }
        let scale = 4f64.powi(upsample as i32);
        if img.width() as f64 * img.height() as f64 * scale > 64e6 {
            return Err(FaceError::InvalidInput {
                what: "detector image",
                detail: format!("{}x{} upsampled {upsample} times exceeds 64 Mpixel", img.width(), img.height()),
            });
        }
        let mut owned;
        let mut cur = img;
        for _ in 0..upsample {
            owned = pyramid_up2(cur);
            cur = &owned;
        }
        let (tensor, rects) = self.to_tensor(cur);
        if rects.is_empty() {
            return Ok(Vec::new());
        }
        let mut t = tensor;
        let mut scratch = Vec::new();
        for c in &self.convs {
            // An image too small for the network's receptive field has no detections.
            let Some(next) = c.conv.forward(&t, c.act, &mut scratch, Threads::Rayon(0)) else {
                return Ok(Vec::new());
            };
            t = next;
        }
        let dets = self.decode(&t, &rects, adjust_threshold);
        Ok(dets
            .into_iter()
            .map(|(r, s)| {
                let mut rect = r.rounded();
                for _ in 0..upsample {
                    rect = rect_down2(rect);
                }
                Detection { rect, score: s }
            })
            .collect())
    }

    /// The input tensor (3 × NR × NC) and the pyramid tiles.
    fn to_tensor(&self, img: &Image<u8>) -> (Tensor<f32>, Vec<Tile>) {
        let (nc, nr) = (img.width() as i64, img.height() as i64);
        let (rects, tnr, tnc) = tiled_pyramid_layout(nr, nc, self.padding as i64, self.outer_padding as i64);
        let (th, tw) = (tnr.max(0) as usize, tnc.max(0) as usize);
        let mut data = vec![0f32; 3 * th * tw];
        if rects.is_empty() {
            return (Tensor { c: 3, h: th, w: tw, data }, rects);
        }
        let r0 = rects[0];
        let plane = th * tw;
        let src = img.data();
        for ch in 0..3 {
            let avg = self.avg_rgb[ch];
            for y in 0..nr as usize {
                let row = (r0.top as usize + y) * tw + r0.left as usize;
                for x in 0..nc as usize {
                    let v = src[(y * nc as usize + x) * 3 + ch] as f32;
                    data[ch * plane + row + x] = (v - avg) / 256.0;
                }
            }
        }
        for i in 1..rects.len() {
            let (s, d) = (rects[i - 1], rects[i]);
            for ch in 0..3 {
                let p = &mut data[ch * plane..(ch + 1) * plane];
                resize_bilinear_in_place(p, tw, s, d);
            }
        }
        (Tensor { c: 3, h: th, w: tw, data }, rects)
    }

    /// Output tensor → detections in the (possibly upsampled) image, after NMS.
    fn decode(&self, out: &Tensor<f32>, rects: &[Tile], thresh: f64) -> Vec<(DRect, f32)> {
        let mut cands: Vec<(DRect, f32)> = Vec::new();
        for r in 0..out.h {
            for c in 0..out.w {
                let score = out.data[r * out.w + c];
                if (score as f64) > thresh {
                    let (px, py) = self.output_to_input(c as i64, r as i64);
                    let (w, h) = (self.window.0 - 1.0, self.window.1 - 1.0);
                    let rect = DRect {
                        left: px as f64 - w / 2.0,
                        top: py as f64 - h / 2.0,
                        right: px as f64 + w / 2.0,
                        bottom: py as f64 + h / 2.0,
                    };
                    cands.push((tiled_pyramid_to_image(rects, rect), score));
                }
            }
        }
        // dlib: std::sort(rbegin, rend) by confidence → descending.
        cands.sort_by(|a, b| b.1.total_cmp(&a.1));
        let mut kept: Vec<(DRect, f32)> = Vec::new();
        for (r, s) in cands {
            if kept.iter().any(|(k, _)| overlaps(&self.nms, k, &r)) {
                continue;
            }
            kept.push((r, s));
        }
        kept
    }

    /// Map an output-tensor point to the input tensor (dlib's
    /// `output_tensor_to_input_tensor`: `p·stride - padding + size/2` per conv).
    fn output_to_input(&self, mut x: i64, mut y: i64) -> (i64, i64) {
        for c in self.convs.iter().rev() {
            let w = &c.conv.win;
            x = x * w.sx as i64 - w.px as i64 + (w.kw / 2) as i64;
            y = y * w.sy as i64 - w.py as i64 + (w.kh / 2) as i64;
        }
        (x, y)
    }
}

/// An integer inclusive rectangle of the tiled pyramid.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tile {
    left: i64,
    top: i64,
    right: i64,
    bottom: i64,
}

impl Tile {
    fn sized(w: i64, h: i64) -> Tile {
        Tile { left: 0, top: 0, right: w - 1, bottom: h - 1 }
    }
    fn width(&self) -> i64 {
        self.right - self.left + 1
    }
    fn height(&self) -> i64 {
        self.bottom - self.top + 1
    }
    fn translate(&self, x: i64, y: i64) -> Tile {
        Tile { left: self.left + x, top: self.top + y, right: self.right + x, bottom: self.bottom + y }
    }
    fn intersects(&self, o: &Tile) -> bool {
        self.left.max(o.left) <= self.right.min(o.right) && self.top.max(o.top) <= self.bottom.min(o.bottom)
    }
    fn contains(&self, x: i64, y: i64) -> bool {
        x >= self.left && x <= self.right && y >= self.top && y <= self.bottom
    }
}

/// dlib's `impl::compute_tiled_image_pyramid_details` for `pyramid_down<6>`.
fn tiled_pyramid_layout(mut nr: i64, mut nc: i64, padding: i64, outer_padding: i64) -> (Vec<Tile>, i64, i64) {
    if nr * nc == 0 {
        return (Vec::new(), 0, 0);
    }
    let mut rects = vec![Tile::sized(nc, nr)];
    let rate = 5.0f64 / 6.0;
    loop {
        nr = (rate * nr as f64).floor() as i64;
        nc = (rate * nc as f64).floor() as i64;
        if nr * nc == 0 || nr < 5 {
            break;
        }
        rects.push(Tile::sized(nc, nr));
    }
    let mut total_height: i64 = rects.iter().map(|r| r.height() + padding).sum();
    total_height -= padding * 2;
    let mut height = 0i64;
    let mut prev_width = 0i64;
    let r0 = rects[0];
    for r in &rects {
        if r.width() <= r0.width() - prev_width - padding && (height - r0.height()) * 2 >= (total_height - r0.height())
        {
            break;
        }
        height += r.height() + padding;
        prev_width = r.width();
    }
    height -= padding;
    let width = r0.width();
    let out_nr = height + outer_padding * 2;
    let out_nc = width + outer_padding * 2;
    let mut y = outer_padding;
    let mut i = 0usize;
    while y < height + outer_padding && i < rects.len() {
        rects[i] = rects[i].translate(outer_padding, y);
        y += rects[i].height() + padding;
        i += 1;
    }
    y -= padding;
    while i < rects.len() {
        let (p1x, p1y) = (outer_padding + width - 1, y - 1);
        let (p2x, p2y) = (p1x - rects[i].right, p1y - rects[i].bottom);
        let rect = Tile { left: p1x.min(p2x), top: p1y.min(p2y), right: p1x.max(p2x), bottom: p1y.max(p2y) };
        if rects[0].intersects(&rect) {
            break;
        }
        rects[i] = rect;
        y -= rects[i].height() + padding;
        i += 1;
    }
    rects.truncate(i);
    (rects, out_nr, out_nc)
}

/// dlib's `tiled_pyramid_to_image<pyramid_down<6>>` for a rectangle.
fn tiled_pyramid_to_image(rects: &[Tile], r: DRect) -> DRect {
    let cx = (r.left + r.right) / 2.0;
    let cy = (r.top + r.bottom) / 2.0;
    let idx = nearest_rect(rects, cx, cy);
    let o = rects[idx];
    let mut p = [(r.left - o.left as f64, r.top - o.top as f64), (r.right - o.left as f64, r.bottom - o.top as f64)];
    for q in &mut p {
        for _ in 0..idx {
            q.0 = q.0 * 6.0 / 5.0 + 0.3;
            q.1 = q.1 * 6.0 / 5.0 + 0.3;
        }
    }
    DRect { left: p[0].0, top: p[0].1, right: p[1].0, bottom: p[1].1 }
}

fn nearest_rect(rects: &[Tile], x: f64, y: f64) -> usize {
    let (xi, yi) = (round(x), round(y));
    let mut best = 0usize;
    let mut best_d = f64::INFINITY;
    for (i, r) in rects.iter().enumerate() {
        if r.contains(xi, yi) {
            return i;
        }
        let nx = x.clamp(r.left as f64, r.right as f64);
        let ny = y.clamp(r.top as f64, r.bottom as f64);
        let d = ((nx - x).powi(2) + (ny - y).powi(2)).sqrt();
        if d < best_d {
            best_d = d;
            best = i;
        }
    }
    best
}

/// dlib's `resize_image` (bilinear, corners aligned) from tile `s` to tile `d` of the
/// same plane (row stride `stride`). The tiles do not overlap.
fn resize_bilinear_in_place(p: &mut [f32], stride: usize, s: Tile, d: Tile) {
    let (snr, snc) = (s.height(), s.width());
    let (dnr, dnc) = (d.height(), d.width());
    let x_scale = (snc - 1) as f64 / (dnc - 1).max(1) as f64;
    let y_scale = (snr - 1) as f64 / (dnr - 1).max(1) as f64;
    let at = |r: i64, c: i64| ((s.top + r) as usize) * stride + (s.left + c) as usize;
    let mut out = vec![0f32; (dnr * dnc) as usize];
    for r in 0..dnr {
        let y = r as f64 * y_scale;
        let top = y.floor() as i64;
        let bottom = (top + 1).min(snr - 1);
        let tb = (y - top as f64) as f32;
        for c in 0..dnc {
            let x = c as f64 * x_scale;
            let left = x.floor() as i64;
            let right = (left + 1).min(snc - 1);
            let lr = (x - left as f64) as f32;
            let tl = p[at(top, left)];
            let tr = p[at(top, right)];
            let bl = p[at(bottom, left)];
            let br = p[at(bottom, right)];
            out[(r * dnc + c) as usize] = (1.0 - tb) * ((1.0 - lr) * tl + lr * tr) + tb * ((1.0 - lr) * bl + lr * br);
        }
    }
    for r in 0..dnr {
        let row = ((d.top + r) as usize) * stride + d.left as usize;
        p[row..row + dnc as usize].copy_from_slice(&out[(r * dnc) as usize..((r + 1) * dnc) as usize]);
    }
}

/// `pyramid_up(img, pyramid_down<2>)`: bilinear resize to `(2H+1) × (2W+2)`.
fn pyramid_up2(img: &Image<u8>) -> Image<u8> {
    if img.width() == 0 || img.height() == 0 {
        // dlib: an empty image stays empty.
        return Image::new(0, 0, 3, 0);
    }
    let (w, h) = (img.width() as i64, img.height() as i64);
    // rect_up of (0,0,w-1,h-1): point_up(p) = (p + (1.25, 0.75))·2, rounded.
    let right = round((w as f64 - 1.0 + 1.25) * 2.0);
    let bottom = round((h as f64 - 1.0 + 0.75) * 2.0);
    let (ow, oh) = ((right + 1) as usize, (bottom + 1) as usize);
    let (sw, sh) = (img.width(), img.height());
    let x_scale = (sw as f64 - 1.0) / ((ow as f64 - 1.0).max(1.0));
    let y_scale = (sh as f64 - 1.0) / ((oh as f64 - 1.0).max(1.0));
    let src = img.data();
    let mut out = vec![0u8; ow * oh * 3];
    for r in 0..oh {
        let y = r as f64 * y_scale;
        let top = y.floor() as usize;
        let bottom = (top + 1).min(sh - 1);
        let tb = y - top as f64;
        for c in 0..ow {
            let x = c as f64 * x_scale;
            let left = x.floor() as usize;
            let right = (left + 1).min(sw - 1);
            let lr = x - left as f64;
            for ch in 0..3 {
                let g = |yy: usize, xx: usize| src[(yy * sw + xx) * 3 + ch] as f64;
                let v = (1.0 - tb) * ((1.0 - lr) * g(top, left) + lr * g(top, right))
                    + tb * ((1.0 - lr) * g(bottom, left) + lr * g(bottom, right));
                out[(r * ow + c) * 3 + ch] = (v + 0.5).floor().clamp(0.0, 255.0) as u8;
            }
        }
    }
    Image::from_vec(ow, oh, 3, out).unwrap_or_else(|_| Image::new(0, 0, 3, 0))
}

/// `pyramid_down<2>::rect_down`: `p/2 - (1.25, 0.75)`, rounded.
fn rect_down2(r: [i64; 4]) -> [i64; 4] {
    let fx = |v: i64| round(v as f64 / 2.0 - 1.25);
    let fy = |v: i64| round(v as f64 / 2.0 - 0.75);
    [fx(r[0]), fy(r[1]), fx(r[2]), fy(r[3])]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pyramid_layout_is_inside_and_disjoint() {
        let (rects, nr, nc) = tiled_pyramid_layout(480, 640, 10, 11);
        assert!(rects.len() > 5);
        assert_eq!(nc, 662);
        let all = Tile::sized(nc, nr);
        for (i, a) in rects.iter().enumerate() {
            assert!(all.contains(a.left, a.top) && all.contains(a.right, a.bottom));
            for b in &rects[i + 1..] {
                assert!(!a.intersects(b));
            }
        }
    }
}
