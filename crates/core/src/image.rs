//! Row-major interleaved images with a known channel count.

use crate::error::{CoreError, Result};

/// Largest accepted image side (DESIGN §10).
pub const MAX_IMAGE_SIDE: usize = 8192;

/// A row-major image: pixel (x, y) channel c is at `data[(y * width + x) * channels + c]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Image<T> {
    width: usize,
    height: usize,
    channels: usize,
    data: Vec<T>,
}

/// A depth map: one channel, z-depth in metres along the optical axis, NaN = invalid.
pub type DepthMap = Image<f32>;

impl<T: Copy> Image<T> {
    /// An image filled with `value`.
    pub fn new(width: usize, height: usize, channels: usize, value: T) -> Self {
        Image { width, height, channels, data: vec![value; width * height * channels] }
    }

    /// Wraps `data`; fails when its length is not `width * height * channels`.
    pub fn from_vec(width: usize, height: usize, channels: usize, data: Vec<T>) -> Result<Self> {
        if channels == 0 || data.len() != width * height * channels {
            return Err(CoreError::Param(format!(
                "image data has {} values, expected {width}×{height}×{channels}",
                data.len()
            )));
        }
        Ok(Image { width, height, channels, data })
    }

    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }
    pub fn channels(&self) -> usize {
        self.channels
    }
    /// (width, height).
    pub fn dims(&self) -> (usize, usize) {
        (self.width, self.height)
    }
    pub fn data(&self) -> &[T] {
        &self.data
    }
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }
    pub fn into_vec(self) -> Vec<T> {
        self.data
    }

    /// Index of channel 0 of pixel (x, y).
    #[inline]
    pub fn index(&self, x: usize, y: usize) -> usize {
        (y * self.width + x) * self.channels
    }

    /// The channels of pixel (x, y). Panics when out of bounds (a programming error).
    #[inline]
    pub fn pixel(&self, x: usize, y: usize) -> &[T] {
        let i = self.index(x, y);
        &self.data[i..i + self.channels]
    }

    #[inline]
    pub fn pixel_mut(&mut self, x: usize, y: usize) -> &mut [T] {
        let i = self.index(x, y);
        let c = self.channels;
        &mut self.data[i..i + c]
    }

    /// Channel `c` of pixel (x, y).
    #[inline]
    pub fn get(&self, x: usize, y: usize, c: usize) -> T {
        self.data[self.index(x, y) + c]
    }

    #[inline]
    pub fn set(&mut self, x: usize, y: usize, c: usize, v: T) {
        let i = self.index(x, y) + c;
        self.data[i] = v;
    }

    /// Applies `f` to every value.
    pub fn map<U: Copy>(&self, f: impl Fn(T) -> U) -> Image<U> {
        Image {
            width: self.width,
            height: self.height,
            channels: self.channels,
            data: self.data.iter().map(|&v| f(v)).collect(),
        }
    }

    /// Rows `y` as slices of `width * channels` values.
    pub fn rows(&self) -> std::slice::Chunks<'_, T> {
        self.data.chunks(self.width * self.channels)
    }

    /// A copy of the rectangle starting at (x0, y0) of size w×h; fails when it leaves the image.
    pub fn crop(&self, x0: usize, y0: usize, w: usize, h: usize) -> Result<Self> {
        if x0 + w > self.width || y0 + h > self.height {
            return Err(CoreError::Param(format!(
                "crop {w}×{h}+{x0}+{y0} leaves the {}×{} image",
                self.width, self.height
            )));
        }
        let mut data = Vec::with_capacity(w * h * self.channels);
        for y in y0..y0 + h {
            let i = self.index(x0, y);
            data.extend_from_slice(&self.data[i..i + w * self.channels]);
        }
        Ok(Image { width: w, height: h, channels: self.channels, data })
    }
}

impl Image<f32> {
    /// Bilinear sample of channel `c` at continuous coordinate (x, y) with the pixel-centre
    /// convention (pixel (i, j) is at (i, j)); coordinates are clamped to the border.
    pub fn sample_bilinear(&self, x: f32, y: f32, c: usize) -> f32 {
        let xf = x.clamp(0.0, (self.width - 1) as f32);
        let yf = y.clamp(0.0, (self.height - 1) as f32);
        let x0 = xf.floor() as usize;
        let y0 = yf.floor() as usize;
        let x1 = (x0 + 1).min(self.width - 1);
        let y1 = (y0 + 1).min(self.height - 1);
        let ax = xf - x0 as f32;
        let ay = yf - y0 as f32;
        let v00 = self.get(x0, y0, c);
        let v10 = self.get(x1, y0, c);
        let v01 = self.get(x0, y1, c);
        let v11 = self.get(x1, y1, c);
        (v00 * (1.0 - ax) + v10 * ax) * (1.0 - ay) + (v01 * (1.0 - ax) + v11 * ax) * ay
    }

    /// Area-average downsampling by an integer `factor`: each output pixel is the mean
    /// of its `factor × factor` block (the box-filtered mip level); a partial block at
    /// the right or bottom edge is dropped. An image smaller than one block gives the
    /// 1 × 1 mean of the whole image.
    pub fn downsample_area(&self, factor: usize) -> Self {
        use rayon::prelude::*;
        let f = factor.max(1);
        let (w, h, c) = ((self.width / f).max(1), (self.height / f).max(1), self.channels);
        let mut out = Image::new(w, h, c, 0.0f32);
        let (sw, sh) = (self.width, self.height);
        // Blocks of f × f (of the whole image when it is smaller than one block).
        let (fx, fy) = (f.min(sw), f.min(sh));
        let inv = 1.0 / (fx * fy) as f32;
        out.data.par_chunks_mut(w * c).enumerate().for_each(|(y, row)| {
            for dy in 0..fy {
                let src = &self.data[((y * f + dy).min(sh - 1) * sw) * c..];
                for x in 0..w {
                    for dx in 0..fx {
                        let px = &src[(x * f + dx).min(sw - 1) * c..];
                        for ch in 0..c {
                            row[x * c + ch] += px[ch] * inv;
                        }
                    }
                }
            }
        });
        out
    }

    /// Resizes with bilinear filtering (area-correct pixel-centre mapping:
    /// `x_src = (x_dst + 0.5) * w_src / w_dst - 0.5`).
    pub fn resize_bilinear(&self, width: usize, height: usize) -> Self {
        let sx = self.width as f32 / width as f32;
        let sy = self.height as f32 / height as f32;
        let mut out = Image::new(width, height, self.channels, 0.0f32);
        for y in 0..height {
            let ys = (y as f32 + 0.5) * sy - 0.5;
            for x in 0..width {
                let xs = (x as f32 + 0.5) * sx - 0.5;
                for c in 0..self.channels {
                    out.set(x, y, c, self.sample_bilinear(xs, ys, c));
                }
            }
        }
        out
    }
}

/// Checks the image size limit of DESIGN §10.
pub fn check_image_size(path: &std::path::Path, width: usize, height: usize) -> Result<()> {
    let side = width.max(height) as u64;
    if side > MAX_IMAGE_SIDE as u64 {
        return Err(CoreError::Limit {
            path: path.to_path_buf(),
            what: "image side",
            value: side,
            limit: MAX_IMAGE_SIDE as u64,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_row_major_interleaved() {
        let img = Image::from_vec(3, 2, 2, (0..12).collect::<Vec<i32>>()).unwrap();
        assert_eq!(img.pixel(2, 1), &[10, 11]);
        assert_eq!(img.get(1, 0, 1), 3);
        assert!(Image::from_vec(3, 2, 2, vec![0; 11]).is_err());
    }

    #[test]
    fn area_downsampling_takes_block_means() {
        // 5 × 4, two channels: 2 × 2 blocks, the fifth column dropped.
        let img = Image::from_vec(5, 4, 2, (0..40).map(|v| v as f32).collect()).unwrap();
        let d = img.downsample_area(2);
        assert_eq!(d.dims(), (2, 2));
        // Block (0, 0): pixels (0,0) (1,0) (0,1) (1,1), channel 0 = 0, 2, 10, 12.
        assert_eq!(d.get(0, 0, 0), 6.0);
        assert_eq!(d.get(1, 1, 1), (25.0 + 27.0 + 35.0 + 37.0) / 4.0);
        assert_eq!(img.downsample_area(1).data(), img.data());
        let all = img.downsample_area(8);
        assert_eq!(all.dims(), (1, 1));
        assert_eq!(all.get(0, 0, 0), (0..20).map(|k| 2.0 * k as f32).sum::<f32>() / 20.0);
    }

    #[test]
    fn crop_and_bilinear() {
        let img = Image::from_vec(2, 2, 1, vec![0.0f32, 1.0, 2.0, 3.0]).unwrap();
        assert_eq!(img.sample_bilinear(0.5, 0.5, 0), 1.5);
        assert_eq!(img.sample_bilinear(1.0, 0.0, 0), 1.0);
        assert_eq!(img.sample_bilinear(-3.0, 9.0, 0), 2.0);
        let c = img.crop(1, 0, 1, 2).unwrap();
        assert_eq!(c.data(), &[1.0, 3.0]);
        assert!(img.crop(1, 1, 2, 1).is_err());
        let r = img.resize_bilinear(4, 4);
        assert_eq!(r.get(0, 0, 0), 0.0);
        assert_eq!(r.get(3, 3, 0), 3.0);
    }
}
