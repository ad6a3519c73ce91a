//! Pinhole camera in the OpenCV frame: x right, y down, z forward.
//!
//! Pixel-centre convention (DESIGN §3): the centre of pixel (i, j) is at continuous
//! coordinate (i, j), so a pixel covers [i − ½, i + ½]. Resizing by a factor s maps
//! u ↦ (u + ½)·s − ½, hence `cx' = (cx + ½)·s − ½`, `fx' = fx·s`.

use serde::{Deserialize, Serialize};

/// Pinhole intrinsics (no distortion) and the image size they belong to.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: usize,
    pub height: usize,
}

impl Camera {
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, width: usize, height: usize) -> Self {
        Camera { fx, fy, cx, cy, width, height }
    }

    /// The camera assumed for an image whose intrinsics are unknown, and the colour
    /// camera of synthetic captures: the one default camera of hifihead.
    ///
    /// `fx = fy = `[`Self::DEFAULT_FOCAL_PER_WIDTH`]` · width` with the principal point
    /// at the image centre (`(width − 1)/2, (height − 1)/2`, DESIGN §3 pixel centres).
    ///
    /// Why this focal length: the input of hifihead is an RGB-D selfie from a phone's
    /// front depth camera, and the one such sensor measured here (an iPhone TrueDepth
    /// frame, `shared/data/truedepth-depth-sample`) has fx = fy = 436.8 at 640 px wide,
    /// i.e. 0.6825 · width, a ≈ 72° horizontal field of view. Photos from other
    /// cameras have other intrinsics; pass them explicitly when known (a capture's
    /// metadata, [`Camera::from_k`]). The focal length scales with the width only, so
    /// pixels stay square for any aspect ratio.
    pub fn default_for_size(width: usize, height: usize) -> Self {
        let f = Self::DEFAULT_FOCAL_PER_WIDTH * width as f64;
        Camera::new(f, f, (width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0, width, height)
    }

    /// Focal length of [`Camera::default_for_size`] in units of the image width:
    /// 436.8 / 640, the iPhone TrueDepth colour camera.
    pub const DEFAULT_FOCAL_PER_WIDTH: f64 = 0.6825;

    /// From a row-major 3×3 intrinsic matrix K.
    pub fn from_k(k: [[f64; 3]; 3], width: usize, height: usize) -> Self {
        Camera::new(k[0][0], k[1][1], k[0][2], k[1][2], width, height)
    }

    /// The 3×3 intrinsic matrix.
    pub fn k(&self) -> [[f64; 3]; 3] {
        [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]]
    }

    /// Pixel coordinate of a camera-frame point; `None` when it is not in front (z ≤ 0).
    #[inline]
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        if p[2] <= 0.0 {
            return None;
        }
        Some([self.fx * p[0] / p[2] + self.cx, self.fy * p[1] / p[2] + self.cy])
    }

    /// The camera-frame point at pixel (u, v) with z-depth `z`.
    #[inline]
    pub fn unproject(&self, u: f64, v: f64, z: f64) -> [f64; 3] {
        [(u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z]
    }

    /// Whether a continuous pixel coordinate lies on the image (pixel areas included).
    pub fn contains(&self, uv: [f64; 2]) -> bool {
        uv[0] >= -0.5 && uv[1] >= -0.5 && uv[0] < self.width as f64 - 0.5 && uv[1] < self.height as f64 - 0.5
    }

    /// The camera of the image resized to `width`×`height`.
    pub fn resized(&self, width: usize, height: usize) -> Self {
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        Camera {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
            width,
            height,
        }
    }

    /// The camera of the crop whose top-left pixel is (x0, y0) and size `width`×`height`.
    pub fn cropped(&self, x0: f64, y0: f64, width: usize, height: usize) -> Self {
        Camera { cx: self.cx - x0, cy: self.cy - y0, width, height, ..*self }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_unproject_round_trip() {
        let cam = Camera::new(436.8, 437.1, 321.6, 239.5, 640, 480);
        for &(u, v, z) in &[(0.0, 0.0, 0.4), (639.0, 479.0, 1.0), (100.3, 200.7, 0.55)] {
            let p = cam.unproject(u, v, z);
            let q = cam.project(p).unwrap();
            assert!((q[0] - u).abs() < 1e-9 && (q[1] - v).abs() < 1e-9);
        }
        assert!(cam.project([0.0, 0.0, -1.0]).is_none());
        assert_eq!(cam.project([0.0, 0.0, 2.0]).unwrap(), [321.6, 239.5]);
    }

    #[test]
    fn default_camera_is_the_truedepth_one() {
        let cam = Camera::default_for_size(640, 480);
        assert!((cam.fx - 436.8).abs() < 1e-9 && cam.fy == cam.fx);
        assert_eq!((cam.cx, cam.cy, cam.width, cam.height), (319.5, 239.5, 640, 480));
        // ≈ 72° horizontal field of view.
        let fov = 2.0 * (320.0 / cam.fx).atan().to_degrees();
        assert!((fov - 72.5).abs() < 0.5, "{fov}");
        // Scales with the image: the half-size image has the resized camera.
        let half = Camera::default_for_size(320, 240);
        let resized = cam.resized(320, 240);
        assert!((half.fx - resized.fx).abs() < 1e-9 && (half.cx - resized.cx).abs() < 1e-9);
    }

    #[test]
    fn resize_keeps_pixel_centres() {
        let cam = Camera::new(500.0, 500.0, 319.5, 239.5, 640, 480);
        let half = cam.resized(320, 240);
        // The optical centre at the middle of the image stays in the middle.
        assert!((half.cx - 159.5).abs() < 1e-12 && (half.cy - 119.5).abs() < 1e-12);
        assert_eq!(half.fx, 250.0);
        // The same 3D point lands on the corresponding continuous coordinate.
        let p = [0.05, -0.03, 0.5];
        let a = cam.project(p).unwrap();
        let b = half.project(p).unwrap();
        assert!(((a[0] + 0.5) * 0.5 - 0.5 - b[0]).abs() < 1e-9);
        let crop = cam.cropped(100.0, 50.0, 300, 300);
        let c = crop.project(p).unwrap();
        assert!((a[0] - 100.0 - c[0]).abs() < 1e-9 && (a[1] - 50.0 - c[1]).abs() < 1e-9);
        let k = cam.k();
        assert_eq!(Camera::from_k(k, 640, 480), cam);
    }
}
