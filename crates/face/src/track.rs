//! A face tracker for video: detect on the first frame, then seed each frame's
//! landmark fit from the previous frame's landmarks, and re-detect only when the fit
//! degrades.
//!
//! **Seeding.** At a detection the tracker records where the detector's box sits
//! relative to the landmarks (box centre offset and size in units of the landmarks'
//! RMS radius about their centroid). On the next frame it places a box the same way
//! around the previous landmarks, runs the predictor in it, places a box around the new
//! landmarks and runs the predictor once more (the box catches up with the motion) —
//! unless the two boxes overlap by at least [`TrackerOptions::refit_below_iou`] (1.0:
//! always, as the second fit in the same box is the first).
//!
//! **Degradation** (any one triggers a re-detection on the same frame):
//! * *box drift*: IoU of the box placed around the new landmarks with the seed box below
//!   [`TrackerOptions::min_seed_iou`] (0.6) — the predictor's answer disagrees with its
//!   input box, as when the face left the box;
//! * *shape*: RMS residual of the new landmarks after a similarity alignment to the
//!   shape at the last detection, in units of the RMS radius, above
//!   [`TrackerOptions::max_shape_residual`] (0.12) — the points no longer form the face
//!   they formed (expressions move the mouth points, a 40 %-wide mouth opening costs ≈ 0.07);
//!   with [`TrackerOptions::shape_from_previous`] the reference is the previous frame's
//!   shape instead, so that a steady head turn (which changes the 2-D shape by more than
//!   that over a few frames) does not re-detect, while a sudden deformation still does;
//! * *jump*: median landmark displacement since the previous frame above
//!   [`TrackerOptions::max_jump`] (0.5 RMS radii);
//! * *age*: more than [`TrackerOptions::redetect_every`] frames since the last detection
//!   (0 = never).
//!
//! A re-detection first searches around the degraded track's box
//! ([`Detect::detect_near`]: for the CNN detector a region of twice the box, at the one
//! scale where the face is 120 px wide), and the whole frame only when that finds
//! nothing; the first detection does the same around a box given by
//! [`Tracker::hint`] (the caller's guess, e.g. from depth), if any.
//!
//! The detector and predictor come in through the small traits [`Detect`] and
//! [`Landmarks`], implemented for [`FaceDetector`] (with its upsampling) and
//! [`ShapePredictor`].

use crate::detect::{Detection, FaceDetector};
use crate::error::Result;
use crate::shape::{FaceBox, ShapePredictor};
use hifihead_core::Image;

/// Finds faces in a frame.
pub trait Detect {
    fn detect_faces(&self, frame: &Image<u8>) -> Result<Vec<Detection>>;

    /// Faces near `hint`, the box of the track being re-detected (boxes in `frame`'s
    /// pixels). The default searches the whole frame; an implementation may search
    /// around `hint` only ([`FaceDetector::detect_near`]) — the tracker searches the
    /// whole frame when this finds nothing.
    fn detect_near(&self, frame: &Image<u8>, hint: FaceBox) -> Result<Vec<Detection>> {
        let _ = hint;
        self.detect_faces(frame)
    }
}

/// Fits landmarks in a box.
pub trait Landmarks {
    fn landmarks(&self, frame: &Image<u8>, rect: FaceBox) -> Result<Vec<[f32; 2]>>;
}

/// A [`FaceDetector`] with its upsampling count (dlib's meaning).
#[derive(Debug, Clone)]
pub struct DetectorWithUpsample {
    pub detector: FaceDetector,
    pub upsample: u32,
}

impl Detect for DetectorWithUpsample {
    fn detect_faces(&self, frame: &Image<u8>) -> Result<Vec<Detection>> {
        self.detector.detect(frame, self.upsample)
    }

    fn detect_near(&self, frame: &Image<u8>, hint: FaceBox) -> Result<Vec<Detection>> {
        self.detector.detect_near(frame, hint)
    }
}

impl Landmarks for ShapePredictor {
    fn landmarks(&self, frame: &Image<u8>, rect: FaceBox) -> Result<Vec<[f32; 2]>> {
        self.predict(frame, rect)
    }
}

/// Tuning of the [`Tracker`] (see the module documentation for what each measures).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackerOptions {
    pub min_seed_iou: f64,
    pub max_shape_residual: f64,
    pub max_jump: f64,
    pub redetect_every: usize,
    /// While the face is lost, the whole frame is searched on every `lost_full_every`-th
    /// frame only (1: every frame); the frames between search around where the face
    /// was last seen ([`Detect::detect_near`]) and report no face when it is not there.
    pub lost_full_every: usize,
    /// The shape test compares with the previous frame's landmarks (true) or with those
    /// at the last detection (false).
    pub shape_from_previous: bool,
    /// The second predictor run (in the box placed around the first run's landmarks)
    /// only when that box overlaps the seed box by less than this IoU (1.0: always; an
    /// identical box gives the same fit).
    pub refit_below_iou: f64,
}

impl Default for TrackerOptions {
    fn default() -> Self {
        TrackerOptions {
            min_seed_iou: 0.6,
            max_shape_residual: 0.12,
            max_jump: 0.5,
            redetect_every: 0,
            lost_full_every: 1,
            shape_from_previous: false,
            refit_below_iou: 1.0,
        }
    }
}

/// Why the tracker ran the detector on a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DetectReason {
    FirstFrame,
    /// No face in the previous frame.
    Lost,
    BoxDrift,
    Shape,
    Jump,
    Age,
}

/// The face in one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackedFace {
    /// The box the landmarks were fitted in, `[l, t, r, b]` inclusive.
    pub rect: FaceBox,
    pub landmarks: Vec<[f32; 2]>,
    /// `Some` when this frame ran the detector (and why).
    pub detected: Option<DetectReason>,
    /// Detector confidence of the last detection.
    pub score: f32,
}

#[derive(Clone, Debug)]
struct State {
    landmarks: Vec<[f32; 2]>,
    /// Box relative to the landmarks: centre offset and half sizes in RMS radii.
    box_rel: [f64; 4],
    /// Normalised landmarks at the last detection.
    reference: Vec<[f64; 2]>,
    since_detection: usize,
    score: f32,
}

/// The tracker. One face (the most confident, then the one nearest the track).
#[derive(Debug)]
pub struct Tracker<D, L> {
    pub detector: D,
    pub predictor: L,
    pub options: TrackerOptions,
    state: Option<State>,
    detections: usize,
    /// Where the face was last seen (kept while it is lost).
    last_box: Option<FaceBox>,
    /// Frames since the face was lost.
    lost_frames: usize,
}

/// Centroid and RMS radius of a point set.
fn frame_of(pts: &[[f32; 2]]) -> ([f64; 2], f64) {
    let n = pts.len().max(1) as f64;
    let c = pts.iter().fold([0.0, 0.0], |a, p| [a[0] + p[0] as f64, a[1] + p[1] as f64]);
    let c = [c[0] / n, c[1] / n];
    let r = (pts.iter().map(|p| (p[0] as f64 - c[0]).powi(2) + (p[1] as f64 - c[1]).powi(2)).sum::<f64>() / n).sqrt();
    (c, r.max(1e-9))
}

fn normalised(pts: &[[f32; 2]]) -> Vec<[f64; 2]> {
    let (c, r) = frame_of(pts);
    pts.iter().map(|p| [(p[0] as f64 - c[0]) / r, (p[1] as f64 - c[1]) / r]).collect()
}

fn box_around(pts: &[[f32; 2]], rel: &[f64; 4]) -> FaceBox {
    let (c, r) = frame_of(pts);
    let (cx, cy) = (c[0] + rel[0] * r, c[1] + rel[1] * r);
    let (hw, hh) = (rel[2] * r, rel[3] * r);
    [(cx - hw).round() as i64, (cy - hh).round() as i64, (cx + hw).round() as i64, (cy + hh).round() as i64]
}

fn iou(a: &FaceBox, b: &FaceBox) -> f64 {
    let area = |r: &FaceBox| ((r[2] - r[0] + 1).max(0) * (r[3] - r[1] + 1).max(0)) as f64;
    let i = [a[0].max(b[0]), a[1].max(b[1]), a[2].min(b[2]), a[3].min(b[3])];
    let inter = area(&i);
    if i[2] < i[0] || i[3] < i[1] || inter == 0.0 {
        return 0.0;
    }
    inter / (area(a) + area(b) - inter)
}

/// RMS residual of `b` after the best similarity alignment onto `a` (both normalised:
/// centred, unit RMS radius), closed form in 2-D.
fn shape_residual(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    if a.len() != b.len() || a.is_empty() {
        return f64::INFINITY;
    }
    let (mut s1, mut s2, mut nb) = (0.0, 0.0, 0.0);
    for (p, q) in a.iter().zip(b) {
        s1 += q[0] * p[0] + q[1] * p[1];
        s2 += q[0] * p[1] - q[1] * p[0];
        nb += q[0] * q[0] + q[1] * q[1];
    }
    let (sa, sb) = (s1 / nb, s2 / nb);
    let e: f64 = a
        .iter()
        .zip(b)
        .map(|(p, q)| (sa * q[0] - sb * q[1] - p[0]).powi(2) + (sb * q[0] + sa * q[1] - p[1]).powi(2))
        .sum();
    (e / a.len() as f64).sqrt()
}

fn median_jump(a: &[[f32; 2]], b: &[[f32; 2]]) -> f64 {
    let mut d: Vec<f64> = a
        .iter()
        .zip(b)
        .map(|(p, q)| (((p[0] - q[0]) as f64).powi(2) + ((p[1] - q[1]) as f64).powi(2)).sqrt())
        .collect();
    d.sort_by(f64::total_cmp);
    d.get(d.len() / 2).copied().unwrap_or(0.0)
}

impl<D: Detect, L: Landmarks> Tracker<D, L> {
    pub fn new(detector: D, predictor: L, options: TrackerOptions) -> Self {
        Tracker { detector, predictor, options, state: None, detections: 0, last_box: None, lost_frames: 0 }
    }

    /// How many frames ran the detector so far.
    pub fn detections(&self) -> usize {
        self.detections
    }

    /// Where the face probably is (a box in the next frame's pixels, e.g. from depth):
    /// a first or lost-face detection searches around it first
    /// ([`Detect::detect_near`]), and the whole frame when nothing is there.
    pub fn hint(&mut self, rect: FaceBox) {
        self.last_box = Some(rect);
    }

    /// Forget the track (the next frame detects).
    pub fn reset(&mut self) {
        self.state = None;
        self.last_box = None;
        self.lost_frames = 0;
    }

    /// Processes the next frame; `None` when no face was found.
    pub fn track(&mut self, frame: &Image<u8>) -> Result<Option<TrackedFace>> {
        let reason = match self.state.clone() {
            None if self.detections == 0 => DetectReason::FirstFrame,
            None => DetectReason::Lost,
            Some(st) => match self.follow(frame, &st)? {
                Ok(face) => return Ok(Some(face)),
                Err(reason) => reason,
            },
        };
        self.detect(frame, reason)
    }

    /// Seeded fit; `Err(reason)` when it degraded.
    fn follow(&mut self, frame: &Image<u8>, st: &State) -> Result<std::result::Result<TrackedFace, DetectReason>> {
        let o = self.options;
        if o.redetect_every > 0 && st.since_detection >= o.redetect_every {
            return Ok(Err(DetectReason::Age));
        }
        let seed = box_around(&st.landmarks, &st.box_rel);
        let first = self.predictor.landmarks(frame, seed)?;
        let seed2 = box_around(&first, &st.box_rel);
        let (seed2, lm) = if iou(&seed, &seed2) < o.refit_below_iou {
            (seed2, self.predictor.landmarks(frame, seed2)?)
        } else {
            (seed, first)
        };
        let after = box_around(&lm, &st.box_rel);
        let (_, r) = frame_of(&st.landmarks);
        if iou(&seed2, &after) < o.min_seed_iou {
            return Ok(Err(DetectReason::BoxDrift));
        }
        if shape_residual(&st.reference, &normalised(&lm)) > o.max_shape_residual {
            return Ok(Err(DetectReason::Shape));
        }
        if median_jump(&st.landmarks, &lm) > o.max_jump * r {
            return Ok(Err(DetectReason::Jump));
        }
        let face = TrackedFace { rect: seed2, landmarks: lm.clone(), detected: None, score: st.score };
        self.last_box = Some(seed2);
        if let Some(s) = &mut self.state {
            if o.shape_from_previous {
                s.reference = normalised(&lm);
            }
            s.landmarks = lm;
            s.since_detection += 1;
        }
        Ok(Ok(face))
    }

    fn detect(&mut self, frame: &Image<u8>, reason: DetectReason) -> Result<Option<TrackedFace>> {
        self.detections += 1;
        // Prefer the face nearest the lost track, else the most confident.
        let prev = self.state.as_ref().map(|s| box_around(&s.landmarks, &s.box_rel));
        // A degraded or lost track is looked for around where it was first (cheaper);
        // a lost one in the whole frame only every `lost_full_every` frames.
        let near =
            prev.or(if matches!(reason, DetectReason::Lost | DetectReason::FirstFrame) { self.last_box } else { None });
        let mut dets = match near {
            Some(p) => self.detector.detect_near(frame, p)?,
            None => Vec::new(),
        };
        let full = reason != DetectReason::Lost || self.lost_frames.is_multiple_of(self.options.lost_full_every.max(1));
        if dets.is_empty() && full {
            dets = self.detector.detect_faces(frame)?;
        }
        let best = dets.iter().max_by(|a, b| {
            let key = |d: &Detection| (prev.map(|p| iou(&p, &d.rect)).unwrap_or(0.0), d.score);
            let (ka, kb) = (key(a), key(b));
            ka.0.total_cmp(&kb.0).then(ka.1.total_cmp(&kb.1))
        });
        let Some(det) = best else {
            self.state = None;
            self.lost_frames += 1;
            return Ok(None);
        };
        self.lost_frames = 0;
        self.last_box = Some(det.rect);
        let lm = self.predictor.landmarks(frame, det.rect)?;
        let (c, r) = frame_of(&lm);
        let b = det.rect;
        let box_rel = [
            ((b[0] + b[2]) as f64 / 2.0 - c[0]) / r,
            ((b[1] + b[3]) as f64 / 2.0 - c[1]) / r,
            (b[2] - b[0]) as f64 / 2.0 / r,
            (b[3] - b[1]) as f64 / 2.0 / r,
        ];
        self.state = Some(State {
            reference: normalised(&lm),
            landmarks: lm.clone(),
            box_rel,
            since_detection: 0,
            score: det.score,
        });
        Ok(Some(TrackedFace { rect: det.rect, landmarks: lm, detected: Some(reason), score: det.score }))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::pose::MEAN_FACE_68;
    use std::cell::Cell;

    /// A fake world: the frame's first pixel row encodes the true face centre (x, y)
    /// so detector and predictor can see it.
    fn frame(cx: i64, cy: i64) -> Image<u8> {
        let mut img = Image::new(64, 4, 1, 0u8);
        img.set(0, 0, 0, (cx / 256) as u8);
        img.set(1, 0, 0, (cx % 256) as u8);
        img.set(2, 0, 0, (cy / 256) as u8);
        img.set(3, 0, 0, (cy % 256) as u8);
        img
    }
    fn centre(img: &Image<u8>) -> (f64, f64) {
        let g = |i| img.get(i, 0, 0) as f64;
        (g(0) * 256.0 + g(1), g(2) * 256.0 + g(3))
    }
    /// The face: the mean face at 1000 px/m (≈ 95 px between outer eye corners).
    fn truth(c: (f64, f64)) -> Vec<[f32; 2]> {
        MEAN_FACE_68.iter().map(|p| [(p[0] * 1000.0 + c.0) as f32, (-p[1] * 1000.0 + c.1) as f32]).collect()
    }

    struct FakeDetector {
        calls: Cell<usize>,
    }
    impl Detect for FakeDetector {
        fn detect_faces(&self, f: &Image<u8>) -> Result<Vec<Detection>> {
            self.calls.set(self.calls.get() + 1);
            let (x, y) = centre(f);
            Ok(vec![Detection { rect: [x as i64 - 60, y as i64 - 50, x as i64 + 60, y as i64 + 70], score: 1.0 }])
        }
    }
    /// Finds the face exactly when the box covers its centre; garbage (a squashed face
    /// centred in the box) when the face is outside.
    struct FakePredictor;
    impl Landmarks for FakePredictor {
        fn landmarks(&self, f: &Image<u8>, r: FaceBox) -> Result<Vec<[f32; 2]>> {
            let (x, y) = centre(f);
            let inside = (r[0] as f64) < x && x < r[2] as f64 && (r[1] as f64) < y && y < r[3] as f64;
            if !inside {
                let bc = ((r[0] + r[2]) as f64 / 2.0, (r[1] + r[3]) as f64 / 2.0);
                return Ok(truth(bc).iter().map(|p| [p[0], bc.1 as f32 + (p[1] - bc.1 as f32) * 0.3]).collect());
            }
            Ok(truth((x, y)))
        }
    }

    #[test]
    fn tracks_smooth_motion_with_one_detection_and_redetects_after_a_jump() {
        let det = FakeDetector { calls: Cell::new(0) };
        let mut t = Tracker::new(det, FakePredictor, TrackerOptions::default());
        for i in 0..30 {
            let c = (300 + 3 * i, 200 + i);
            let f = t.track(&frame(c.0, c.1)).unwrap().unwrap();
            let want = truth((c.0 as f64, c.1 as f64));
            assert!((f.landmarks[30][0] - want[30][0]).abs() < 1e-3, "frame {i}");
            assert_eq!(f.detected.is_some(), i == 0);
        }
        assert_eq!(t.detector.calls.get(), 1);
        // The face teleports 200 px: the seeded fit degrades, the tracker re-detects.
        let f = t.track(&frame(600, 300)).unwrap().unwrap();
        assert!(f.detected.is_some(), "{:?}", f.detected);
        assert!((f.landmarks[30][0] - truth((600.0, 300.0))[30][0]).abs() < 1e-3);
        assert_eq!(t.detector.calls.get(), 2);
        // And goes on tracking from there.
        let f = t.track(&frame(604, 301)).unwrap().unwrap();
        assert!(f.detected.is_none());
    }

    /// The fake face, squashed vertically by `s` about its centre (a stand-in for the
    /// 2-D shape change of a head turn).
    struct SquashingPredictor {
        squash: Cell<f32>,
        calls: Cell<usize>,
    }
    impl Landmarks for SquashingPredictor {
        fn landmarks(&self, f: &Image<u8>, _r: FaceBox) -> Result<Vec<[f32; 2]>> {
            self.calls.set(self.calls.get() + 1);
            let (x, y) = centre(f);
            let s = self.squash.get();
            Ok(truth((x, y)).iter().map(|p| [p[0], y as f32 + (p[1] - y as f32) * s]).collect())
        }
    }

    #[test]
    fn a_steady_shape_change_redetects_only_against_the_detection_shape() {
        for from_previous in [false, true] {
            let det = FakeDetector { calls: Cell::new(0) };
            let lm = SquashingPredictor { squash: Cell::new(1.0), calls: Cell::new(0) };
            let opts = TrackerOptions { shape_from_previous: from_previous, ..TrackerOptions::default() };
            let mut t = Tracker::new(det, lm, opts);
            // 3 % flatter per frame: 40 % after 17 frames, far past the 0.12 residual.
            for i in 0..18 {
                t.predictor.squash.set(1.0 - 0.03 * i as f32);
                assert!(t.track(&frame(300, 200)).unwrap().is_some());
            }
            let calls = t.detector.calls.get();
            if from_previous {
                assert_eq!(calls, 1, "a steady change is followed");
            } else {
                assert!(calls > 1, "against the detection's shape it re-detects");
            }
        }
    }

    #[test]
    fn the_second_fit_is_skipped_when_the_box_did_not_move() {
        let det = FakeDetector { calls: Cell::new(0) };
        let lm = SquashingPredictor { squash: Cell::new(1.0), calls: Cell::new(0) };
        let opts = TrackerOptions { refit_below_iou: 0.9, ..TrackerOptions::default() };
        let mut t = Tracker::new(det, lm, opts);
        for _ in 0..5 {
            assert!(t.track(&frame(300, 200)).unwrap().is_some());
        }
        // The detection's fit, then one fit per followed frame.
        assert_eq!(t.predictor.calls.get(), 1 + 4);
    }

    /// Counts whole-frame and near searches apart.
    struct NearDetector {
        full: Cell<usize>,
        near: Cell<usize>,
    }
    impl Detect for NearDetector {
        fn detect_faces(&self, f: &Image<u8>) -> Result<Vec<Detection>> {
            self.full.set(self.full.get() + 1);
            FakeDetector { calls: Cell::new(0) }.detect_faces(f)
        }
        fn detect_near(&self, f: &Image<u8>, hint: FaceBox) -> Result<Vec<Detection>> {
            self.near.set(self.near.get() + 1);
            let (x, y) = centre(f);
            let inside = (hint[0] as f64) < x && x < hint[2] as f64 && (hint[1] as f64) < y && y < hint[3] as f64;
            if inside {
                FakeDetector { calls: Cell::new(0) }.detect_faces(f)
            } else {
                Ok(Vec::new())
            }
        }
    }

    #[test]
    fn a_hint_makes_the_first_detection_a_near_search() {
        for (hint, full) in [([250, 150, 350, 250], 0), ([0, 0, 40, 40], 1)] {
            let det = NearDetector { full: Cell::new(0), near: Cell::new(0) };
            let mut t = Tracker::new(det, FakePredictor, TrackerOptions::default());
            t.hint(hint);
            let f = t.track(&frame(300, 200)).unwrap().unwrap();
            assert!((f.landmarks[30][0] - truth((300.0, 200.0))[30][0]).abs() < 1e-3);
            assert_eq!((t.detector.near.get(), t.detector.full.get()), (1, full), "hint {hint:?}");
        }
    }

    #[test]
    fn degradation_measures() {
        let a = normalised(&truth((0.0, 0.0)));
        // A rotated, scaled, shifted copy has no shape residual.
        let moved: Vec<[f32; 2]> = truth((5.0, 5.0)).iter().map(|p| [p[1] * 1.3, -p[0] * 1.3]).collect();
        assert!(shape_residual(&a, &normalised(&moved)) < 1e-5);
        let squashed: Vec<[f32; 2]> = truth((0.0, 0.0)).iter().map(|p| [p[0], p[1] * 0.3]).collect();
        assert!(shape_residual(&a, &normalised(&squashed)) > 0.2);
        assert_eq!(iou(&[0, 0, 9, 9], &[0, 0, 9, 9]), 1.0);
        assert_eq!(iou(&[0, 0, 9, 9], &[20, 20, 29, 29]), 0.0);
    }
}
