//! The selected views as the optimisation sees them: a square crop around the face,
//! resampled to the render size (paper §5.2: 300×300), with its own camera.

use hifihead_capture::select::{Group, SelectedView};
use hifihead_core::{Camera, Image, Pose};
use hifihead_morph::MorphableModel;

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
    /// Filtered depth of the crop, metres, NaN invalid (nearest source pixel) and NaN
    /// outside [`Self::data`]: the losses and the refinement see only trusted depth.
    pub depth: Image<f32>,
    /// The selection's landmark mask (convex hull of the 68 points where depth is valid).
    pub face_mask: Image<u8>,
    /// 1 where the losses may use the pixel: on the frame, and inside the landmark hull
    /// or skin-coloured ([`data_mask`]), so hair over the forehead and temples, which
    /// the depth sensor sees within millimetres of the skin, is not taken for skin.
    pub data: Image<u8>,
    /// The 68 landmarks in crop pixels, as detected (the identity term's chip).
    pub landmarks_2d: Vec<[f64; 2]>,
    /// The landmarks the landmark term and the initial fit use: `landmarks_2d` with the
    /// points [`Self::screen_landmarks`] rejected set to NaN.
    pub landmark_targets: Vec<[f64; 2]>,
    /// The depth-lifted landmarks in this view's camera frame (NaN where unknown or
    /// rejected).
    pub landmarks_3d: Vec<[f64; 3]>,
    /// The selection's head pose of the view (after [`Self::screen_landmarks`], the
    /// pose it was screened against).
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
        let landmarks_2d: Vec<[f64; 2]> = view
            .landmarks_2d
            .iter()
            .map(|p| [(p[0] - x0 + 0.5) / scale - 0.5, (p[1] - y0 + 0.5) / scale - 0.5])
            .collect();
        let data = data_mask(&colour, &on_frame, &face_mask, &landmarks_2d);
        for (z, &d) in depth.data_mut().iter_mut().zip(data.data()) {
            if d == 0 {
                *z = f32::NAN;
            }
        }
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
            data,
            landmark_targets: landmarks_2d.clone(),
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
        let mut data = Image::new(s, s, 1, 0u8);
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
                let dm = px.iter().filter(|&&(x, y)| self.data.get(x, y, 0) != 0).count();
                data.set(i, j, 0, u8::from(dm >= 2));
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
            data,
            landmarks_2d: self
                .landmarks_2d
                .iter()
                .map(|p| [(p[0] + 0.5) / 2.0 - 0.5, (p[1] + 0.5) / 2.0 - 0.5])
                .collect(),
            landmark_targets: self
                .landmark_targets
                .iter()
                .map(|p| [(p[0] + 0.5) / 2.0 - 0.5, (p[1] + 0.5) / 2.0 - 0.5])
                .collect(),
            scale: self.scale * 2.0,
            ..self.clone()
        }
    }

    /// Rejects the detected landmarks that disagree with the head at `pose`: each of
    /// the model's landmarks on `shape` (the jaw contour sliding to the silhouette) is
    /// projected and its distance to the detected point measured in millimetres at the
    /// landmark's depth. Points beyond [`LANDMARK_GATE_MM`] (twice that on the jaw
    /// contour, which slides) are dropped from `landmark_targets` and `landmarks_3d`;
    /// when fewer than half of the inner points (17–67) survive, the detector failed on
    /// the view (typically a turned head, whose points dlib places by its frontal
    /// prior) and all its landmarks are dropped. `pose` becomes `initial_pose`.
    pub fn screen_landmarks(&mut self, model: &MorphableModel, shape: &[[f32; 3]], pose: &Pose) -> LandmarkScreen {
        self.initial_pose = *pose;
        let lm = model.landmarks_3d(shape, Some(pose));
        let n = lm.len().min(self.landmarks_2d.len());
        let mut keep = vec![false; self.landmarks_2d.len()];
        let mut errors = vec![f64::NAN; self.landmarks_2d.len()];
        for l in 0..n {
            let p = pose.transform_point([lm[l][0] as f64, lm[l][1] as f64, lm[l][2] as f64]);
            let Some(uv) = self.camera.project(p) else { continue };
            let d = self.landmarks_2d[l];
            let err_mm = ((uv[0] - d[0]).powi(2) + (uv[1] - d[1]).powi(2)).sqrt() * p[2] / self.camera.fx * 1e3;
            errors[l] = err_mm;
            keep[l] = err_mm <= if l < 17 { 2.0 * LANDMARK_GATE_MM } else { LANDMARK_GATE_MM };
        }
        let inner = (17..n).filter(|&l| keep[l]).count();
        let dropped_view = 2 * inner < n.saturating_sub(17);
        if dropped_view {
            keep.iter_mut().for_each(|k| *k = false);
        }
        for (l, &k) in keep.iter().enumerate() {
            if !k {
                self.landmark_targets[l] = [f64::NAN; 2];
                if let Some(p) = self.landmarks_3d.get_mut(l) {
                    *p = [f64::NAN; 3];
                }
            }
        }
        let mut inner_err: Vec<f64> = errors.iter().skip(17).copied().filter(|e| e.is_finite()).collect();
        inner_err.sort_by(f64::total_cmp);
        LandmarkScreen {
            kept: keep.iter().filter(|&&k| k).count(),
            dropped_view,
            median_inner_error_mm: inner_err.get(inner_err.len() / 2).copied().unwrap_or(f64::NAN),
        }
    }

    /// Number of crop pixels with valid depth.
    pub fn valid_depth(&self) -> usize {
        self.depth.data().iter().filter(|z| z.is_finite() && **z > 0.0).count()
    }
}

/// How far (mm, at the landmark's depth) a detected inner landmark may lie from the
/// head's at the screening pose: the spread of faces about the mean shape at these
/// points is a few millimetres, a detector that lost the face is off by centimetres.
pub const LANDMARK_GATE_MM: f64 = 12.0;

/// What [`FitView::screen_landmarks`] kept.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct LandmarkScreen {
    /// Landmarks kept (of 68).
    pub kept: usize,
    /// Whether every landmark of the view was dropped.
    pub dropped_view: bool,
    /// Median distance of the inner points before screening (mm).
    pub median_inner_error_mm: f64,
}

/// Landmark polygons whose pixels are skin on any face the detector finds: the two
/// cheeks (jaw contour, mouth corner, nose wing, lower lid) and the nose (bridge top,
/// wings, tip), each shrunk to 70 % about its centroid to keep off their edges.
const SKIN_POLYGONS: [&[usize]; 3] = [&[1, 41, 40, 31, 48, 3, 2], &[15, 46, 47, 35, 54, 13, 14], &[27, 35, 33, 31]];

/// Which crop pixels the losses may use ([`FitView::data`]): on the frame and either
/// inside the landmark hull `hull` (where the 68 points say the face is: brows, eyes,
/// lips and beard included) or, outside it, skin-coloured by the one skin test
/// ([`hifihead_core::colour::SkinColour`]) against the colour of the cheeks and nose
/// ([`SKIN_POLYGONS`]), with the skin eroded by 2 px so that the mixed depth
/// at hair edges stays out. Without enough reference pixels (< 20) every on-frame
/// pixel is used, as before.
pub fn data_mask(colour: &Image<f32>, on_frame: &Image<u8>, hull: &Image<u8>, landmarks: &[[f64; 2]]) -> Image<u8> {
    let (w, h) = on_frame.dims();
    let px = |x: usize, y: usize| [colour.get(x, y, 0), colour.get(x, y, 1), colour.get(x, y, 2)];
    let mut reference = Vec::new();
    for poly in SKIN_POLYGONS {
        let pts: Vec<[f64; 2]> = poly.iter().filter_map(|&i| landmarks.get(i).copied()).collect();
        if pts.len() < 3 {
            continue;
        }
        let c = pts.iter().fold([0.0; 2], |a, p| [a[0] + p[0], a[1] + p[1]]).map(|v| v / pts.len() as f64);
        let pts: Vec<[f64; 2]> = pts.iter().map(|p| [c[0] + 0.7 * (p[0] - c[0]), c[1] + 0.7 * (p[1] - c[1])]).collect();
        let (x0, x1) = pts.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p[0]), b.max(p[0])));
        let (y0, y1) = pts.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p[1]), b.max(p[1])));
        let clamp = |v: f64, hi: usize| (v.max(0.0) as usize).min(hi.saturating_sub(1));
        for y in clamp(y0.floor(), h)..=clamp(y1.ceil(), h) {
            for x in clamp(x0.floor(), w)..=clamp(x1.ceil(), w) {
                if on_frame.get(x, y, 0) != 0 && in_star_polygon(&pts, c, [x as f64, y as f64]) {
                    reference.push(px(x, y));
                }
            }
        }
    }
    let mut data = on_frame.map(|v| u8::from(v != 0));
    let Some(skin) = hifihead_core::colour::SkinColour::from_samples(&reference).filter(|_| reference.len() >= 20)
    else {
        return data;
    };
    let like: Vec<bool> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            on_frame.get(x, y, 0) != 0 && !skin.unlike(px(x, y))
        })
        .collect();
    let r = 2i64;
    for y in 0..h {
        for x in 0..w {
            if data.get(x, y, 0) == 0 || hull.get(x, y, 0) != 0 {
                continue;
            }
            let eroded = (-r..=r).all(|dy| {
                (-r..=r).all(|dx| {
                    let (xx, yy) = (x as i64 + dx, y as i64 + dy);
                    xx < 0 || yy < 0 || xx >= w as i64 || yy >= h as i64 || like[yy as usize * w + xx as usize]
                })
            });
            if !eroded {
                data.set(x, y, 0, 0);
            }
        }
    }
    data
}

/// Whether `p` lies in the polygon `pts`, star-shaped about `c`: in one of the fan
/// triangles (c, pᵢ, pᵢ₊₁), either orientation.
fn in_star_polygon(pts: &[[f64; 2]], c: [f64; 2], p: [f64; 2]) -> bool {
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    (0..pts.len()).any(|i| {
        let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
        let (d0, d1, d2) = (cross(c, a, p), cross(a, b, p), cross(b, c, p));
        (d0 >= 0.0 && d1 >= 0.0 && d2 >= 0.0) || (d0 <= 0.0 && d1 <= 0.0 && d2 <= 0.0)
    })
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

    /// Landmarks of a face centred in a 300² crop: the toy model's at a frontal pose.
    fn toy_view() -> (MorphableModel, Vec<[f32; 3]>, Pose, FitView) {
        let model = MorphableModel::toy();
        let shape = model.shape(&[]);
        let cam = Camera::new(500.0, 500.0, 150.0, 150.0, 300, 300);
        let pose = Pose::new([std::f64::consts::PI, 0.0, 0.0], [0.0, 0.0, 0.5]);
        let lm: Vec<[f64; 2]> = model
            .landmarks_3d(&shape, Some(&pose))
            .iter()
            .map(|p| cam.project(pose.transform_point([p[0] as f64, p[1] as f64, p[2] as f64])).unwrap())
            .collect();
        let view = FitView {
            frame: 0,
            group: Group::Front,
            camera: cam,
            full_camera: cam,
            x0: 0.0,
            y0: 0.0,
            scale: 1.0,
            colour: Image::new(300, 300, 3, 0.5),
            on_frame: Image::new(300, 300, 1, 1),
            depth: Image::new(300, 300, 1, 0.5),
            face_mask: Image::new(300, 300, 1, 0),
            data: Image::new(300, 300, 1, 1),
            landmark_targets: lm.clone(),
            landmarks_2d: lm,
            landmarks_3d: vec![[0.0, 0.0, 0.5]; 68],
            initial_pose: pose,
        };
        (model, shape, pose, view)
    }

    #[test]
    fn screening_keeps_agreeing_landmarks_and_drops_a_lost_face() {
        let (model, shape, pose, view) = toy_view();
        let mut good = view.clone();
        let s = good.screen_landmarks(&model, &shape, &pose);
        assert!(!s.dropped_view && s.kept == 68, "{s:?}");
        assert!(s.median_inner_error_mm < 1e-6);
        // One point 40 px (40 mm at 0.5 m / f 500) off: that point alone goes.
        let mut one = view.clone();
        one.landmarks_2d[30][0] += 40.0;
        let s = one.screen_landmarks(&model, &shape, &pose);
        assert_eq!(s.kept, 67);
        assert!(one.landmark_targets[30][0].is_nan() && one.landmarks_3d[30][0].is_nan());
        assert!(one.landmark_targets[29][0].is_finite() && !one.landmarks_2d[30][0].is_nan());
        // All points shifted by 30 mm: the detector lost the face, the view loses them all.
        let mut lost = view.clone();
        lost.landmarks_2d.iter_mut().for_each(|p| p[0] += 30.0);
        let s = lost.screen_landmarks(&model, &shape, &pose);
        assert!(s.dropped_view && s.kept == 0);
        assert!(lost.landmark_targets.iter().all(|p| p[0].is_nan()));
    }

    #[test]
    fn data_mask_drops_hair_outside_the_landmark_hull_only() {
        let (_, _, _, view) = toy_view();
        // Skin everywhere, with noise in the chromaticity; dark hair over the top rows
        // and inside the hull's top rows too.
        let mut colour = Image::new(300, 300, 3, 0.0f32);
        let mut rng = hifihead_core::SplitMix64::new(7);
        for y in 0..300 {
            for x in 0..300 {
                let n = (rng.below(1000) as f32 / 1000.0 - 0.5) * 0.02;
                let c = if y < 60 { [0.03, 0.025, 0.02] } else { [0.45 + n, 0.25 - n, 0.18] };
                for k in 0..3 {
                    colour.set(x, y, k, c[k]);
                }
            }
        }
        let mut hull = Image::new(300, 300, 1, 0u8);
        for y in 40..260 {
            for x in 60..240 {
                hull.set(x, y, 0, 255);
            }
        }
        let lm = view.landmarks_2d.clone();
        let on = Image::new(300, 300, 1, 1u8);
        let m = data_mask(&colour, &on, &hull, &lm);
        assert_eq!(m.get(20, 20, 0), 0, "hair outside the hull");
        assert_eq!(m.get(100, 50, 0), 1, "inside the hull everything is data");
        assert_eq!(m.get(20, 150, 0), 1, "skin outside the hull");
        assert_eq!(m.get(20, 61, 0), 0, "skin next to hair is eroded away");
        // No skin reference (landmarks off the frame): every on-frame pixel counts.
        let far: Vec<[f64; 2]> = lm.iter().map(|p| [p[0] + 1000.0, p[1]]).collect();
        let all = data_mask(&colour, &on, &hull, &far);
        assert!(all.data().iter().all(|&v| v == 1));
    }
}
