//! The selected views as the optimisation sees them: a square crop around the face,
//! resampled to the render size (paper §5.2: 300×300), with its own camera.

use hifihead_capture::select::{Group, SelectedView};
use hifihead_core::{Camera, Image, Pose};

use crate::{FitError, Result};

/// One view, cropped and resampled.
#[derive(Clone, Debug)]
pub struct FitView {
    pub frame: usize,
    pub group: Group,
    /// The camera of the crop (`size × size`).
    pub camera: Camera,
    /// The camera of the whole frame.
    pub full_camera: Camera,
    /// Crop geometry: source pixel of crop pixel (i, j) is
    /// `(x0 + (i + ½)·scale − ½, y0 + (j + ½)·scale − ½)`.
    pub x0: f64,
    pub y0: f64,
    pub scale: f64,
    /// Linear RGB of the crop (3 channels).
    pub colour: Image<f32>,
    /// 1 where the crop pixel lies on the frame (colour is real), else 0.
    pub on_frame: Image<u8>,
    /// Filtered depth of the crop, metres, NaN invalid (nearest source pixel).
    pub depth: Image<f32>,
    /// The selection's landmark mask (convex hull of the 68 points where depth is valid).
    pub face_mask: Image<u8>,
    /// The 68 landmarks in crop pixels.
    pub landmarks_2d: Vec<[f64; 2]>,
    /// The depth-lifted landmarks in this view's camera frame (NaN where unknown).
    pub landmarks_3d: Vec<[f64; 3]>,
    /// The selection's head pose of the view.
    pub initial_pose: Pose,
}

impl FitView {
    /// Crops `view` (whose frame has camera `camera`) to a square of `size` pixels
    /// around its landmarks: the landmarks' bounding box, grown to 1.7× its larger side
    /// and moved up by a tenth of it so that the forehead is in.
    pub fn new(view: &SelectedView, camera: &Camera, size: usize) -> Result<Self> {
        if view.landmarks_2d.len() != 68 || view.landmarks_2d.iter().any(|p| !p[0].is_finite() || !p[1].is_finite()) {
            return Err(FitError::Input(format!("frame {}: no 68 finite landmarks", view.frame)));
        }
        if size < 32 {
            return Err(FitError::Input(format!("render size {size} is too small (need ≥ 32)")));
        }
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in &view.landmarks_2d {
            for a in 0..2 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        let side = 1.7 * (hi[0] - lo[0]).max(hi[1] - lo[1]).max(8.0);
        let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0 - 0.1 * side / 1.7];
        let x0 = centre[0] - side / 2.0;
        let y0 = centre[1] - side / 2.0;
        let scale = side / size as f64;
        let crop_camera = Camera::new(
            camera.fx / scale,
            camera.fy / scale,
            (camera.cx - x0 + 0.5) / scale - 0.5,
            (camera.cy - y0 + 0.5) / scale - 0.5,
            size,
            size,
        );
        let (w, h) = (view.colour.width(), view.colour.height());
        let mut colour = Image::new(size, size, 3, 0.0f32);
        let mut on_frame = Image::new(size, size, 1, 0u8);
        let mut depth = Image::new(size, size, 1, f32::NAN);
        let mut face_mask = Image::new(size, size, 1, 0u8);
        for j in 0..size {
            let sy = y0 + (j as f64 + 0.5) * scale - 0.5;
            for i in 0..size {
                let sx = x0 + (i as f64 + 0.5) * scale - 0.5;
                if sx < -0.5 || sy < -0.5 || sx >= w as f64 - 0.5 || sy >= h as f64 - 0.5 {
                    continue;
                }
                on_frame.set(i, j, 0, 1);
                for c in 0..3 {
                    colour.set(i, j, c, view.colour.sample_bilinear(sx as f32, sy as f32, c));
                }
                let (ni, nj) = ((sx.round() as usize).min(w - 1), (sy.round() as usize).min(h - 1));
                if view.depth.width() == w && view.depth.height() == h {
                    depth.set(i, j, 0, view.depth.get(ni, nj, 0));
                }
                if view.face_mask.width() == w && view.face_mask.height() == h {
                    face_mask.set(i, j, 0, view.face_mask.get(ni, nj, 0));
                }
            }
        }
        let landmarks_2d = view
            .landmarks_2d
            .iter()
            .map(|p| [(p[0] - x0 + 0.5) / scale - 0.5, (p[1] - y0 + 0.5) / scale - 0.5])
            .collect();
        Ok(FitView {
            frame: view.frame,
            group: view.group,
            camera: crop_camera,
            full_camera: *camera,
            x0,
            y0,
            scale,
            colour,
            on_frame,
            depth,
            face_mask,
            landmarks_2d,
            landmarks_3d: view.landmarks_3d.clone(),
            initial_pose: view.head_pose.camera_from_head,
        })
    }

    /// The same view at half the resolution (coarse-to-fine optimisation): colour
    /// box-averaged over 2×2, depth the mean of the valid pixels of each 2×2 block when
    /// they lie within 5 mm of each other (else invalid, so silhouettes stay sharp),
    /// masks by majority, landmarks and camera mapped with the pixel-centre convention.
    pub fn half(&self) -> FitView {
        let s = self.camera.width / 2;
        let mut colour = Image::new(s, s, 3, 0.0f32);
        let mut on_frame = Image::new(s, s, 1, 0u8);
        let mut depth = Image::new(s, s, 1, f32::NAN);
        let mut face_mask = Image::new(s, s, 1, 0u8);
        for j in 0..s {
            for i in 0..s {
                let px = [(2 * i, 2 * j), (2 * i + 1, 2 * j), (2 * i, 2 * j + 1), (2 * i + 1, 2 * j + 1)];
                for c in 0..3 {
                    colour.set(i, j, c, px.iter().map(|&(x, y)| self.colour.get(x, y, c)).sum::<f32>() / 4.0);
                }
                let on = px.iter().filter(|&&(x, y)| self.on_frame.get(x, y, 0) != 0).count();
                on_frame.set(i, j, 0, u8::from(on >= 2));
                let fm = px.iter().filter(|&&(x, y)| self.face_mask.get(x, y, 0) != 0).count();
                face_mask.set(i, j, 0, if fm >= 2 { 255 } else { 0 });
                let z: Vec<f32> =
                    px.iter().map(|&(x, y)| self.depth.get(x, y, 0)).filter(|z| z.is_finite() && *z > 0.0).collect();
                if z.len() >= 2 {
                    let lo = z.iter().fold(f32::INFINITY, |m, &v| m.min(v));
                    let hi = z.iter().fold(0.0f32, |m, &v| m.max(v));
                    if hi - lo < 5e-3 {
                        depth.set(i, j, 0, z.iter().sum::<f32>() / z.len() as f32);
                    }
                }
            }
        }
        FitView {
            camera: self.camera.resized(s, s),
            colour,
            on_frame,
            depth,
            face_mask,
            landmarks_2d: self
                .landmarks_2d
                .iter()
                .map(|p| [(p[0] + 0.5) / 2.0 - 0.5, (p[1] + 0.5) / 2.0 - 0.5])
                .collect(),
            scale: self.scale * 2.0,
            ..self.clone()
        }
    }

    /// Number of crop pixels with valid depth.
    pub fn valid_depth(&self) -> usize {
        self.depth.data().iter().filter(|z| z.is_finite() && **z > 0.0).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_camera_maps_points_like_the_crop() {
        let cam = Camera::new(436.8, 436.8, 319.5, 239.5, 640, 480);
        let lm: Vec<[f64; 2]> =
            (0..68).map(|i| [250.0 + (i % 10) as f64 * 12.0, 180.0 + (i / 10) as f64 * 20.0]).collect();
        let view = SelectedView {
            frame: 3,
            group: Group::Front,
            colour: Image::new(640, 480, 3, 0.5),
            depth: Image::new(640, 480, 1, 0.4),
            face_mask: Image::new(640, 480, 1, 255),
            landmarks_2d: lm.clone(),
            landmarks_3d: vec![[f64::NAN; 3]; 68],
            head_pose: hifihead_face::pose::HeadPose {
                camera_from_head: Pose::from_translation([0.0, 0.0, 0.4]),
                yaw_deg: 0.0,
                pitch_deg: 0.0,
                roll_deg: 0.0,
                rms_px: 0.0,
            },
            camera_from_front: Pose::IDENTITY,
            blur: 1.0,
            inliers: 10,
            correspondences: 10,
            rigid_rms_m: 0.0,
        };
        let v = FitView::new(&view, &cam, 300).unwrap();
        // A camera-frame point projects onto the crop where its full-frame pixel lands.
        let p = [0.01, -0.02, 0.45];
        let full = cam.project(p).unwrap();
        let crop = v.camera.project(p).unwrap();
        let back = [v.x0 + (crop[0] + 0.5) * v.scale - 0.5, v.y0 + (crop[1] + 0.5) * v.scale - 0.5];
        assert!((back[0] - full[0]).abs() < 1e-9 && (back[1] - full[1]).abs() < 1e-9);
        assert_eq!(v.landmarks_2d.len(), 68);
        assert!(v.valid_depth() > 80_000);
        // The half-resolution copy maps the same point to the same place.
        let h = v.half();
        let c2 = h.camera.project(p).unwrap();
        let back2 = [h.x0 + (c2[0] + 0.5) * h.scale - 0.5, h.y0 + (c2[1] + 0.5) * h.scale - 0.5];
        assert!((back2[0] - full[0]).abs() < 1e-9 && (back2[1] - full[1]).abs() < 1e-9);
        assert_eq!((h.camera.width, h.depth.width(), h.landmarks_2d.len()), (150, 150, 68));
        let l = h.landmarks_2d[7];
        assert!((l[0] - ((v.landmarks_2d[7][0] + 0.5) / 2.0 - 0.5)).abs() < 1e-12);
        let mut bad = view.clone();
        bad.landmarks_2d[5][0] = f64::NAN;
        assert!(FitView::new(&bad, &cam, 300).is_err());
    }
}
