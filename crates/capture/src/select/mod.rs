//! Frame selection (paper §4): four clean views — front, left, right, up — out of a
//! selfie video, with everything the fitting stage needs about them ([`Selection`]).
//!
//! ## Stage 1: coarse screening, then full resolution near the group centres
//! 1. **Landmarks, coarse pass**: every [`SelectOptions::coarse_step`]-th frame (3)
//!    decoded at 1/[`SelectOptions::coarse_denom`] (1/2) of its resolution — a JPEG by
//!    the scaled inverse DCT ([`crate::Capture::load_rgb8_reduced`]) — in parallel
//!    batches, and the face tracker (`hifihead_face::track`: CNN detection on the first
//!    frame and only when the fit degrades, the 68-point ERT seeded from the previous
//!    sample's landmarks; the ERT reads the box it is given, so a half-size frame costs
//!    it nothing more) on those. The tracker runs on one batch while the previous
//!    batch's analysis (steps 2–3; its depth is decoded there, for the frames with a
//!    face only) and the next batch's decoding run beside it. The first detection
//!    searches around the nearest surface of the first frame's depth first (a selfie's
//!    head; a box 13 cm wide at that depth), the whole frame only when no face is there;
//!    its shape test compares each sample with the previous one
//!    (`TrackerOptions::shape_from_previous`: a steady head turn changes the 2-D shape
//!    past the threshold within a few samples and re-detected on every turn), and the
//!    predictor's second run in the re-placed box is skipped when the box moved by less
//!    than 0.1 IoU (`TrackerOptions::refit_below_iou` 0.9). A re-detection searches
//!    around the track's last box first, and while the face is lost (turned away, out
//!    of frame) the whole frame is searched on every 3rd sample only
//!    (`TrackerOptions::lost_full_every`), the others around where it was last seen.
//!    Frames without a face: `no_face`. When no sampled frame has a face, every other
//!    frame is analysed the same way before the capture is declared faceless. Frames the
//!    pass did not sample and the refinement (step 4) does not reach are `skipped`.
//! 2. **Head pose** by PnP against the morphable model's own 3-D landmarks on its mean
//!    shape ([`ModelPnp`]): EPnP + robust Gauss–Newton on the inner points 17–67, then
//!    the jaw contour 0–16 slid to the silhouette of that pose
//!    (`MorphableModel::landmark_points`) and a second solve on all 68 points; then
//!    refined on the frame's depth by point-to-plane ICP against the model's mean face
//!    ([`icp`]; from the PnP pose and, unless that fit is already within 2.6 mm RMS,
//!    from it turned by ±20° and ±40° of yaw about the depth's face centre — those four
//!    ranked by quick fits (300 samples, 4 iterations) and the best one fitted in full —
//!    keeping the lowest-RMS fit among those pairing ≥ 70 % of the most samples; the
//!    mean face is binned in a dense grid of 1-cm cells). On the synthetic
//!    captures dlib's landmarks collapse towards frontal at 40° yaw and PnP alone is
//!    off by ≈ 10° yaw on average; with the depth refinement on the mean face 0.7–4.4°
//!    yaw and 1–8° pitch (seeds 1–8, 250 frames): the mean face tilts against the
//!    subject's, a constant offset per subject (on the subject's true face the same
//!    refinement is off by < 0.15°). So, after the coarse pass, **the subject's face**
//!    ([`identity`]): the first [`identity::IdentityOptions::components`] (40)
//!    components of the model's population basis fitted jointly with the poses of up to
//!    12 coarse frames pooled over the four groups (3 per group, spread over the
//!    capture, mouth not open; the side and upward views constrain the shape the front
//!    view sees edge-on), then every coarse frame's pose refitted on that face from its
//!    mean-face pose (`FaceIcp::refine_near`), and the rest of the selection refines on
//!    it. Measured (`select_eval`, seeds 1–8, 250 frames, mean face → subject's face):
//!    pitch 5.10 → 0.96, 8.28 → 2.97, 3.05 → 1.66, 3.37 → 1.06, 3.22 → 4.10,
//!    1.05 → 2.48, 4.67 → 0.42, 2.23 → 1.20° (mean 3.87 → 1.86°); yaw mean 1.77 →
//!    0.92°. The fit and refits cost 50–100 ms on a loaded machine, and the refinement
//!    of stage 1b gains part of it back (its depth fits start nearer: fewer turned
//!    starts), `cargo bench -p hifihead-capture --bench select`.
//! 3. **Screening** ([`ScreeningThresholds`]; defaults):
//!    * `extreme_pose`: |yaw| > 65°, pitch > 45° up or > 30° down, |roll| > 35°, the
//!      head nearer than 0.15 m or farther than 1.5 m, or a PnP RMS reprojection error
//!      above 5 % of the inner-face box width (the landmarks are not a face seen from
//!      that pose);
//!    * `eyes_closed`: mean eye aspect ratio (EAR, `hifihead_face::openness`) below
//!      0.75 × the median EAR, or an eye contrast ([`eye_contrast`]) below 0.6 × the
//!      median;
//!    * `mouth_open`: inner-lip aspect ratio (MAR) above the median MAR + 0.1;
//!    * the thresholds follow the subject's own distribution, as blinks and mouth
//!      openings are short events and most frames show the subject at rest: a subject's
//!      open-eye EAR varies 0.22–0.35 and dlib's MAR of a closed mouth 0.0–0.4 (seed 6's
//!      synthetic subject reads 0.3–0.4 at rest), so the fixed thresholds of
//!      `hifihead_face::openness` (EAR 0.2, MAR 0.3) both miss half-closed lids and
//!      flag whole subjects; they apply only when a group has no median;
//!    * the medians are over the valid-pose frames of the frame's pose group
//!      (all of them for frames between groups), as the ratios change with the pose;
//!    * both expression screens also take the 2 frames on either side of a flagged
//!      frame, and the frames between two frames flagged for the same reason at most
//!      6 frames apart; a frame refused as `extreme_pose` whose angles lie in a group
//!      counts as flagged for this (an open mouth is one reason the landmarks fit no
//!      rigid face) but keeps its status, and so does a flag of the coarse screening on
//!      a sample that was not refined (blinks and mouth openings ramp in and out over several frames,
//!      and the landmarks miss some of them: the predictor keeps the lips closed on
//!      some frames of an opening).
//! 4. **Grouping** ([`GroupThresholds`]): `front` |yaw| ≤ 10° and |pitch| ≤ 10°;
//!    `left` (the subject turned to their left, yaw > 0) 20° ≤ yaw ≤ 60° and
//!    |pitch| ≤ 15°; `right` the mirror; `up` 12° ≤ pitch ≤ 40° and |yaw| ≤ 12°; other
//!    poses `between_groups`. Steps 2–4 run on the coarse pass first; then, per group,
//!    the ⌈[`SelectOptions::keep_per_group`] / step⌉ + 1 sampled frames nearest its
//!    centre that passed are **refined**: they and the frames of their sampling cell
//!    (the `step − 1` skipped frames around each) are decoded at full resolution, their
//!    landmarks refitted in the sample's box (the predictor once), the sample's own
//!    depth ICP started from its coarse depth-refined pose (the PnP starts only when
//!    that fit is not within 2.6 mm RMS), and steps 2–3 rerun on the refined
//!    measurements; the frames around a sample carry the sample's depth-refined pose
//!    ([`FrameRecord::pose_seed`]; a frame of motion is a degree or two) and get their
//!    own when selection tries them (steps 7–8: a frame whose own pose leaves the group
//!    is `far_from_centre` or `between_groups` then). Sampled frames that were not
//!    refined are `far_from_centre` (or `between_groups`). Each group keeps the
//!    `keep_per_group` (15) refined frames nearest its centre — (0°, 0°), (±35°, 0°),
//!    (0°, +22°) in (yaw, pitch) — the rest are `far_from_centre`.
//!
//! ## Stage 2: selection (frames still in play only)
//! 5. **Blur score** ([`blur`]): variance of the scale-normalised Laplacian-of-Gaussian
//!    over the inner face (larger = sharper), on the full-resolution frames only. Frames scoring below 0.6 × their group's
//!    median are `blurred`.
//! 6. **Depth**: only for the frames tried below — clipped to
//!    [`crate::depth_filter::DepthClip`] (0.2–1.0 m), the frame's own depth-refined pose
//!    (step 4) and its group checked again, and bilateral-grid filtered
//!    ([`crate::depth_filter::bilateral_grid`], edge-preserving) over the landmark box;
//!    the picks' whole maps in 96-px tiles on their own grids
//!    ([`crate::depth_filter::bilateral_grid_tiled`]).
//! 7. **Front**: the sharpest front frame whose inner landmarks have depth (≥ 8 lifted
//!    points, else `no_depth`). Landmarks are lifted to 3-D with the median of the
//!    valid filtered depth in a 5 × 5 window; a lifted point more than 8 cm off the
//!    median depth of the inner points (a silhouette landmark that hit the background)
//!    is dropped.
//! 8. **Rigidity**, for the other groups in order of decreasing blur score: the inner
//!    landmarks 17–67 visible in both frames (for `left` the landmarks on the subject's
//!    left half — model x > +1 cm — are dropped, for `right` the mirror; the jaw
//!    contour slides with the pose and is never a rigid correspondence), RANSAC with
//!    Arun/Kabsch ([`rigid`]; inlier < 1 cm, 200 draws, deterministic) for
//!    `camera_from_front`; fewer than 60 % inliers (or fewer than 8 correspondences)
//!    is `non_rigid` (resp. `no_depth`); the first (sharpest) survivor is the group's
//!    pick. Its `camera_from_front` is the composition of the two depth-refined head
//!    poses when both exist (the landmarks of turned faces are a few millimetres off
//!    in 3-D, which tilts the RANSAC transform by degrees), else RANSAC's. As the sharpest survivor is wanted, frames after it are not tested:
//!    `non_rigid` counts the frames tested.
//!
//! A group without a usable frame is left out with a warning (fewer views); a capture
//! without any face is [`SelectError::NoFace`]; without a usable front frame
//! [`SelectError::NoFrontView`].

pub mod blur;
pub mod icp;
pub mod identity;
pub mod rigid;
pub mod sheet;

use std::time::Instant;

use hifihead_core::{Camera, DepthMap, Image, Pose};
use hifihead_face::detect::{Detection, FaceDetector};
use hifihead_face::openness::{openness, OpennessThresholds};
use hifihead_face::pose::{estimate_pose, HeadPose, PoseOptions};
use hifihead_face::shape::{FaceBox, ShapePredictor};
use hifihead_face::track::{Detect, Landmarks, Tracker, TrackerOptions};
use hifihead_face::FaceError;
use hifihead_morph::MorphableModel;
use rayon::prelude::*;
use serde::Serialize;

use crate::depth_filter::{
    bilateral_grid, bilateral_grid_region, bilateral_grid_tiled, clip_depth, BilateralOptions, DepthClip,
};
use crate::{Capture, CaptureError};
pub use rigid::{kabsch, ransac_rigid, RansacOptions, RigidFit};

/// Errors of [`select_frames`].
#[derive(Debug, thiserror::Error)]
pub enum SelectError {
    /// The capture could not be read (every frame failed, or a selected frame's depth).
    #[error(transparent)]
    Capture(#[from] CaptureError),
    /// The face detector or landmark predictor failed on a frame.
    #[error("selection: face analysis of frame {frame}: {source}")]
    Face {
        frame: usize,
        #[source]
        source: FaceError,
    },
    /// No frame has a face.
    #[error("selection: no face in any of the {frames} frames ({tried})")]
    NoFace { frames: usize, tried: String },
    /// Faces were found, but no frontal frame is usable.
    #[error("selection: no usable front view: {reason}")]
    NoFrontView { reason: String },
    /// The model or the camera cannot be used.
    #[error("selection: {0}")]
    Invalid(String),
}

/// A pose group.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Group {
    Front,
    /// The subject turned to their left (yaw > 0).
    Left,
    Right,
    Up,
}

impl Group {
    pub const ALL: [Group; 4] = [Group::Front, Group::Left, Group::Right, Group::Up];

    pub fn name(self) -> &'static str {
        match self {
            Group::Front => "front",
            Group::Left => "left",
            Group::Right => "right",
            Group::Up => "up",
        }
    }
}

impl std::fmt::Display for Group {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What became of a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameStatus {
    /// Its colour could not be decoded.
    Unreadable,
    NoFace,
    ExtremePose,
    EyesClosed,
    MouthOpen,
    BetweenGroups,
    FarFromCentre,
    Blurred,
    NoDepth,
    NonRigid,
    /// In a group, not needed (a sharper frame was picked) or not reached.
    Candidate,
    /// Not analysed: between the coarse pass's samples and not near a group centre.
    Skipped,
    Selected,
}

impl FrameStatus {
    pub fn name(self) -> &'static str {
        match self {
            FrameStatus::Unreadable => "unreadable",
            FrameStatus::NoFace => "no_face",
            FrameStatus::ExtremePose => "extreme_pose",
            FrameStatus::EyesClosed => "eyes_closed",
            FrameStatus::MouthOpen => "mouth_open",
            FrameStatus::BetweenGroups => "between_groups",
            FrameStatus::FarFromCentre => "far_from_centre",
            FrameStatus::Blurred => "blurred",
            FrameStatus::NoDepth => "no_depth",
            FrameStatus::NonRigid => "non_rigid",
            FrameStatus::Candidate => "candidate",
            FrameStatus::Skipped => "skipped",
            FrameStatus::Selected => "selected",
        }
    }
}

/// Coarse-screening thresholds (module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ScreeningThresholds {
    pub max_abs_yaw_deg: f64,
    pub max_pitch_up_deg: f64,
    pub max_pitch_down_deg: f64,
    pub max_abs_roll_deg: f64,
    /// Head distance range (PnP translation z), metres.
    pub distance_m: [f64; 2],
    /// PnP RMS reprojection error above this fraction of the inner-face box width = invalid.
    pub max_rms_per_face_width: f64,
    /// Eyes closed below this EAR when the frame's pose group has no median EAR.
    pub eyes_closed_below: f64,
    /// Eyes closed below this fraction of the median EAR of the frame's pose group.
    pub eyes_closed_below_median: f64,
    /// Eyes closed also when the eye contrast ([`eye_contrast`]) is below this fraction
    /// of the median of the frame's pose group.
    pub eye_contrast_below_median: f64,
    /// Mouth open above this MAR when the frame's pose group has no median MAR.
    pub mouth_open_above: f64,
    /// Mouth open above the median MAR of the frame's pose group plus this.
    pub mouth_open_above_median: f64,
    /// Frames on either side of an eyes-closed / mouth-open frame screened with it.
    pub expression_margin_frames: usize,
}

impl Default for ScreeningThresholds {
    fn default() -> Self {
        let o = OpennessThresholds::default();
        ScreeningThresholds {
            max_abs_yaw_deg: 65.0,
            max_pitch_up_deg: 45.0,
            max_pitch_down_deg: 30.0,
            max_abs_roll_deg: 35.0,
            distance_m: [0.15, 1.5],
            max_rms_per_face_width: 0.05,
            eyes_closed_below: o.eyes_closed_below,
            eyes_closed_below_median: 0.75,
            eye_contrast_below_median: 0.6,
            mouth_open_above: o.mouth_open_above,
            mouth_open_above_median: 0.1,
            expression_margin_frames: 2,
        }
    }
}

/// Pose-group boundaries and centres, degrees (module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct GroupThresholds {
    pub front_max_abs_yaw: f64,
    pub front_max_abs_pitch: f64,
    /// `left`: yaw in this range; `right`: its mirror.
    pub side_yaw: [f64; 2],
    pub side_max_abs_pitch: f64,
    pub side_centre_yaw: f64,
    pub up_pitch: [f64; 2],
    pub up_max_abs_yaw: f64,
    pub up_centre_pitch: f64,
}

impl Default for GroupThresholds {
    fn default() -> Self {
        GroupThresholds {
            front_max_abs_yaw: 10.0,
            front_max_abs_pitch: 10.0,
            side_yaw: [20.0, 60.0],
            side_max_abs_pitch: 15.0,
            side_centre_yaw: 35.0,
            up_pitch: [12.0, 40.0],
            up_max_abs_yaw: 12.0,
            up_centre_pitch: 22.0,
        }
    }
}

impl GroupThresholds {
    /// The group of a head pose, if any.
    pub fn group_of(&self, yaw_deg: f64, pitch_deg: f64) -> Option<Group> {
        let (y, p) = (yaw_deg, pitch_deg);
        if y.abs() <= self.front_max_abs_yaw && p.abs() <= self.front_max_abs_pitch {
            Some(Group::Front)
        } else if (self.side_yaw[0]..=self.side_yaw[1]).contains(&y) && p.abs() <= self.side_max_abs_pitch {
            Some(Group::Left)
        } else if (self.side_yaw[0]..=self.side_yaw[1]).contains(&-y) && p.abs() <= self.side_max_abs_pitch {
            Some(Group::Right)
        } else if (self.up_pitch[0]..=self.up_pitch[1]).contains(&p) && y.abs() <= self.up_max_abs_yaw {
            Some(Group::Up)
        } else {
            None
        }
    }

    /// A group's centre (yaw, pitch).
    pub fn centre(&self, g: Group) -> (f64, f64) {
        match g {
            Group::Front => (0.0, 0.0),
            Group::Left => (self.side_centre_yaw, 0.0),
            Group::Right => (-self.side_centre_yaw, 0.0),
            Group::Up => (0.0, self.up_centre_pitch),
        }
    }
}

/// Options of [`select_frames`].
#[derive(Clone, Debug, PartialEq)]
pub struct SelectOptions {
    pub screening: ScreeningThresholds,
    pub groups: GroupThresholds,
    /// Frames kept nearest each group's centre (the paper keeps 10–30).
    pub keep_per_group: usize,
    /// A frame scoring below this fraction of its group's median blur score is blurred.
    pub blurred_below_median: f64,
    /// Depth clip (None: keep all depth).
    pub clip: Option<DepthClip>,
    /// Bilateral grid (None: unfiltered depth).
    pub bilateral: Option<BilateralOptions>,
    pub ransac: RansacOptions,
    /// A frame with fewer inliers than this fraction of its correspondences is non-rigid.
    pub min_inlier_fraction: f64,
    /// Fewest lifted correspondences for the front frame and the rigidity test.
    pub min_correspondences: usize,
    /// Detector upsampling (dlib's meaning); `None`: 1 for frames whose smaller side is
    /// under 400 px, else 0.
    pub detector_upsample: Option<u32>,
    pub tracker: TrackerOptions,
    /// Refine each frame's PnP pose by ICP of its depth against the model's mean face
    /// ([`icp`]); the PnP pose is kept in [`FrameRecord::pnp_pose`].
    pub refine_pose_on_depth: bool,
    /// The subject's face for that refinement ([`identity`]; `components: 0`: the mean
    /// face throughout).
    pub identity: identity::IdentityOptions,
    /// Frames decoded in parallel per batch.
    pub batch: usize,
    /// Keep a thumbnail of every frame at most this wide (for [`sheet::contact_sheet`]).
    pub thumbnail_width: Option<usize>,
    /// The coarse pass analyses every `coarse_step`-th frame (1: all of them).
    pub coarse_step: usize,
    /// ... decoded at 1/`coarse_denom` of the capture's resolution (1, 2, 4 or 8).
    pub coarse_denom: usize,
}

impl Default for SelectOptions {
    fn default() -> Self {
        SelectOptions {
            screening: ScreeningThresholds::default(),
            groups: GroupThresholds::default(),
            keep_per_group: 15,
            blurred_below_median: 0.6,
            clip: Some(DepthClip::default()),
            bilateral: Some(BilateralOptions::default()),
            ransac: RansacOptions::default(),
            min_inlier_fraction: 0.6,
            min_correspondences: 8,
            detector_upsample: None,
            tracker: TrackerOptions {
                lost_full_every: 3,
                shape_from_previous: true,
                refit_below_iou: 0.9,
                ..TrackerOptions::default()
            },
            refine_pose_on_depth: true,
            identity: identity::IdentityOptions::default(),
            batch: 8,
            thumbnail_width: None,
            coarse_step: 3,
            coarse_denom: 2,
        }
    }
}

/// The face detector and the 68-point predictor, loaded by the caller.
#[derive(Clone, Copy, Debug)]
pub struct FaceModels<'a> {
    pub detector: &'a FaceDetector,
    pub predictor: &'a ShapePredictor,
}

struct DetRef<'a>(&'a FaceDetector, u32);
impl Detect for DetRef<'_> {
    fn detect_faces(&self, frame: &Image<u8>) -> hifihead_face::error::Result<Vec<Detection>> {
        self.0.detect(frame, self.1)
    }

    fn detect_near(&self, frame: &Image<u8>, hint: FaceBox) -> hifihead_face::error::Result<Vec<Detection>> {
        self.0.detect_near(frame, hint)
    }
}
struct LmRef<'a>(&'a ShapePredictor);
impl Landmarks for LmRef<'_> {
    fn landmarks(&self, frame: &Image<u8>, rect: FaceBox) -> hifihead_face::error::Result<Vec<[f32; 2]>> {
        self.0.predict(frame, rect)
    }
}

/// Head pose by PnP against a morphable model's 68 landmarks on its mean shape (module
/// documentation, step 2).
#[derive(Debug)]
pub struct ModelPnp<'a> {
    model: &'a MorphableModel,
    mean: Vec<[f32; 3]>,
    /// The frontal 68 landmarks (head frame, metres).
    pub frontal: Vec<[f64; 3]>,
    /// Their centroid.
    pub centre: nalgebra::Vector3<f64>,
    pub options: PoseOptions,
    /// Second solve with the jaw contour slid to the pose's silhouette (else inner points only).
    pub use_jaw: bool,
}

impl<'a> ModelPnp<'a> {
    pub fn new(model: &'a MorphableModel) -> Result<Self, SelectError> {
        let mean: Vec<[f32; 3]> = model.mean.to_vec();
        let lm = model.landmarks_3d(&mean, None);
        if lm.len() != 68 || lm.iter().flatten().any(|v| !v.is_finite()) {
            return Err(SelectError::Invalid(format!(
                "the morphable model has {} usable landmarks; PnP needs its 68-point embedding",
                lm.len()
            )));
        }
        let frontal: Vec<[f64; 3]> = lm.iter().map(|p| [p[0] as f64, p[1] as f64, p[2] as f64]).collect();
        let centre = frontal.iter().fold(nalgebra::Vector3::zeros(), |s, p| s + nalgebra::Vector3::from(*p)) / 68.0;
        Ok(ModelPnp { model, mean, frontal, centre, options: PoseOptions::default(), use_jaw: true })
    }

    /// `camera_from_head` of 68 image landmarks.
    pub fn estimate(&self, landmarks: &[[f64; 2]], camera: &Camera) -> hifihead_face::error::Result<HeadPose> {
        if landmarks.len() != 68 {
            return Err(FaceError::InvalidInput {
                what: "model PnP",
                detail: format!("{} landmarks; need 68", landmarks.len()),
            });
        }
        let inner = estimate_pose(&landmarks[17..], &self.frontal[17..], camera, &self.options)?;
        if !self.use_jaw {
            return Ok(inner);
        }
        let slid = self.model.landmarks_3d(&self.mean, Some(&inner.camera_from_head));
        let template: Vec<[f64; 3]> = slid.iter().map(|p| [p[0] as f64, p[1] as f64, p[2] as f64]).collect();
        match estimate_pose(landmarks, &template, camera, &self.options) {
            Ok(p) => Ok(p),
            Err(_) => Ok(inner),
        }
    }
}

/// Which pass measured a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Pass {
    /// Not decoded for analysis.
    NotAnalysed,
    /// The coarse pass, at reduced resolution (no blur score).
    Coarse,
    /// At full resolution (the refinement near the group centres, or a coarse pass at
    /// full resolution).
    Full,
}

/// The screening record of one frame.
#[derive(Clone, Debug)]
pub struct FrameRecord {
    pub frame: usize,
    pub status: FrameStatus,
    /// Which pass measured the values below.
    pub pass: Pass,
    pub group: Option<Group>,
    /// The tracker's box the landmarks were fitted in.
    pub rect: Option<FaceBox>,
    pub landmarks: Option<Vec<[f64; 2]>>,
    /// Whether this frame ran the detector.
    pub detected: bool,
    /// The head pose used: PnP refined on depth (or PnP alone, see `pnp_pose`).
    pub pose: Option<HeadPose>,
    /// The PnP pose against the model's landmarks.
    pub pnp_pose: Option<HeadPose>,
    /// `Some(sample)`: `pose` is that coarse sample's depth-refined pose (a frame refined
    /// around it whose own depth has not been read; selection refines it when the frame
    /// is tried).
    pub pose_seed: Option<usize>,
    /// RMS point-to-plane distance of the depth refinement (NaN when not refined).
    pub icp_rms_m: f64,
    /// Mean eye aspect ratio and inner-lip aspect ratio (NaN without a face).
    pub eye_ratio: f64,
    /// [`eye_contrast`] (NaN without a face).
    pub eye_contrast: f64,
    pub mouth_ratio: f64,
    /// LoG-variance blur score (NaN without a face).
    pub blur: f64,
    /// A small copy of the frame ([`SelectOptions::thumbnail_width`]) and its scale
    /// (thumbnail pixels per frame pixel).
    pub thumbnail: Option<(Image<u8>, f64)>,
}

impl FrameRecord {
    fn new(frame: usize) -> Self {
        FrameRecord {
            frame,
            status: FrameStatus::Skipped,
            pass: Pass::NotAnalysed,
            group: None,
            rect: None,
            landmarks: None,
            detected: false,
            pose: None,
            pnp_pose: None,
            pose_seed: None,
            icp_rms_m: f64::NAN,
            eye_ratio: f64::NAN,
            eye_contrast: f64::NAN,
            mouth_ratio: f64::NAN,
            blur: f64::NAN,
            thumbnail: None,
        }
    }

    fn set_analysis(&mut self, a: Analysis, pass: Pass) {
        self.pass = pass;
        self.landmarks = Some(a.landmarks);
        self.pose = a.pose;
        self.pnp_pose = a.pnp_pose;
        self.pose_seed = a.pose_seed;
        self.icp_rms_m = a.icp_rms_m;
        self.eye_ratio = a.eye_ratio;
        self.mouth_ratio = a.mouth_ratio;
        self.eye_contrast = a.eye_contrast;
        self.blur = a.blur;
        if a.thumbnail.is_some() {
            self.thumbnail = a.thumbnail;
        }
    }
}

/// One selected view: what the fitting stage consumes.
#[derive(Clone, Debug)]
pub struct SelectedView {
    pub frame: usize,
    pub group: Group,
    /// Linear RGB.
    pub colour: Image<f32>,
    /// Metres, clipped and bilateral-filtered, NaN invalid.
    pub depth: DepthMap,
    /// 255 inside the convex hull of the 68 landmarks where the depth is valid, else 0.
    pub face_mask: Image<u8>,
    pub landmarks_2d: Vec<[f64; 2]>,
    /// Camera frame of this view, metres; NaN where there is no depth, where the lifted
    /// depth is off the face, and on the occluded half of a side view.
    pub landmarks_3d: Vec<[f64; 3]>,
    /// The rough PnP pose against the model template.
    pub head_pose: HeadPose,
    /// Rigid transform from the front view's camera frame to this view's (identity for
    /// the front view): `x_this = camera_from_front · x_front`.
    pub camera_from_front: Pose,
    pub blur: f64,
    /// RANSAC inliers and correspondences (for the front view: its lifted inner points).
    pub inliers: usize,
    pub correspondences: usize,
    /// RMS of the inliers after the refit, metres (0 for the front view).
    pub rigid_rms_m: f64,
}

/// How many frames each screening step removed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct ScreenedCounts {
    pub unreadable: usize,
    pub no_face: usize,
    pub extreme_pose: usize,
    pub eyes_closed: usize,
    pub mouth_open: usize,
    pub between_groups: usize,
    pub far_from_centre: usize,
    pub blurred: usize,
    pub no_depth: usize,
    pub non_rigid: usize,
    /// Not analysed (between the coarse samples, not near a group centre).
    pub skipped: usize,
}

/// Wall-clock seconds per step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct SelectTimings {
    /// Coarse pass: colour decoding (reduced), parallel batches.
    pub decode: f64,
    /// Tracker: detection + landmarks.
    pub landmarks: f64,
    /// Coarse pass: depth decoding (frames with a face only), PnP, depth ICP, openness,
    /// thumbnails.
    pub analysis: f64,
    /// Stage 1b: full-resolution decode, landmarks, PnP, ICP, openness and blur score of
    /// the frames near the group centres.
    pub refine: f64,
    /// Screening and grouping.
    pub screening: f64,
    /// The identity fit on pooled frontal frames ([`identity`]) and the coarse frames'
    /// poses refitted on the subject's face.
    pub identity: f64,
    /// Depth decoding, clipping and filtering of the frames tried.
    pub depth: f64,
    /// The candidates' own depth-refined poses (frames refined around a sample carry
    /// its pose until tried), lifting and RANSAC.
    pub rigid: f64,
    /// Loading the picks' colour, masks.
    pub views: f64,
    pub total: f64,
    /// Wall time of the coarse pass (decode, landmarks and analysis overlap in it: the
    /// tracker runs on one batch beside the previous batch's analysis and the next
    /// batch's decoding).
    pub coarse: f64,
    /// How many frames ran the CNN detector.
    pub detector_runs: usize,
    /// How many frames' depth was filtered.
    pub depth_filtered: usize,
    /// Frames of the coarse pass and of the refinement.
    pub coarse_frames: usize,
    pub refined_frames: usize,
}

/// The result of [`select_frames`].
#[derive(Clone, Debug)]
pub struct Selection {
    /// In group order (front first).
    pub views: Vec<SelectedView>,
    /// One record per frame of the capture.
    pub frames: Vec<FrameRecord>,
    pub screened: ScreenedCounts,
    pub warnings: Vec<String>,
    pub timings: SelectTimings,
    pub camera: Camera,
}

impl Selection {
    /// The frames of group `g` that were kept near its centre and survived screening
    /// (the pool the pick is taken from, whatever happened to each in selection).
    pub fn kept(&self, g: Group) -> impl Iterator<Item = &FrameRecord> {
        self.frames.iter().filter(move |r| {
            r.group == Some(g)
                && matches!(
                    r.status,
                    FrameStatus::Candidate
                        | FrameStatus::Selected
                        | FrameStatus::Blurred
                        | FrameStatus::NonRigid
                        | FrameStatus::NoDepth
                )
        })
    }

    /// The view of a group, if selected.
    pub fn view(&self, g: Group) -> Option<&SelectedView> {
        self.views.iter().find(|v| v.group == g)
    }

    /// The JSON summary (`hifihead select --json`, DESIGN §7).
    pub fn report(&self) -> SelectionReport {
        let selected = self
            .views
            .iter()
            .map(|v| SelectedReport {
                frame: v.frame,
                group: v.group,
                yaw_deg: v.head_pose.yaw_deg,
                pitch_deg: v.head_pose.pitch_deg,
                roll_deg: v.head_pose.roll_deg,
                blur: v.blur,
                inliers: v.inliers,
                correspondences: v.correspondences,
                rigid_rms_mm: v.rigid_rms_m * 1000.0,
            })
            .collect();
        let groups = Group::ALL
            .iter()
            .map(|&g| {
                let in_group = self.frames.iter().filter(|f| f.group == Some(g)).count();
                let kept =
                    self.frames.iter().filter(|f| f.group == Some(g) && f.status != FrameStatus::FarFromCentre).count();
                (g.name().to_string(), GroupReport { frames: in_group, kept })
            })
            .collect();
        SelectionReport {
            frames: self.frames.len(),
            selected,
            screened: self.screened,
            groups,
            warnings: self.warnings.clone(),
            timings_s: self.timings,
        }
    }
}

/// One entry of [`SelectionReport::selected`].
#[derive(Clone, Debug, Serialize)]
pub struct SelectedReport {
    pub frame: usize,
    pub group: Group,
    pub yaw_deg: f64,
    pub pitch_deg: f64,
    pub roll_deg: f64,
    pub blur: f64,
    pub inliers: usize,
    pub correspondences: usize,
    pub rigid_rms_mm: f64,
}

/// Frames per group before and after keeping those nearest the centre.
#[derive(Clone, Debug, Serialize)]
pub struct GroupReport {
    pub frames: usize,
    pub kept: usize,
}

/// The JSON document of `hifihead select --json`.
#[derive(Clone, Debug, Serialize)]
pub struct SelectionReport {
    pub frames: usize,
    pub selected: Vec<SelectedReport>,
    pub screened: ScreenedCounts,
    pub groups: std::collections::BTreeMap<String, GroupReport>,
    pub warnings: Vec<String>,
    pub timings_s: SelectTimings,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// Box-averaged thumbnail of a frame decoded at 1/`denom` of `full` (width, height):
/// `full / f` pixels with `f = ⌈full width / max_w⌉`, whatever the decoded size, so
/// that every frame's thumbnail has the same size; and its scale (thumbnail pixels per
/// full-resolution pixel).
fn thumbnail(img: &Image<u8>, denom: usize, full: (usize, usize), max_w: usize) -> (Image<u8>, f64) {
    let (w, h) = img.dims();
    let f = full.0.div_ceil(max_w.max(1)).max(1);
    let (tw, th) = ((full.0 / f).max(1), (full.1 / f).max(1));
    let c = img.channels();
    let d = denom.max(1);
    let mut t = Image::new(tw, th, c, 0u8);
    // Source pixels of output pixel x: [x·f/d, (x+1)·f/d), at least one.
    let span = |x: usize, n: usize| {
        let a = (x * f / d).min(n - 1);
        let b = ((x + 1) * f / d).clamp(a + 1, n);
        a..b
    };
    for y in 0..th {
        let ys = span(y, h);
        for x in 0..tw {
            let xs = span(x, w);
            let cnt = (ys.len() * xs.len()) as u32;
            for k in 0..c {
                let mut s = 0u32;
                for yy in ys.clone() {
                    for xx in xs.clone() {
                        s += img.get(xx, yy, k) as u32;
                    }
                }
                t.set(x, y, k, ((s + cnt / 2) / cnt) as u8);
            }
        }
    }
    (t, 1.0 / f as f64)
}

/// Lifts 2-D landmarks to the camera frame with the median valid depth in a 5 × 5
/// window; NaN without depth and for points more than `max_off_m` off the median depth
/// of the lifted inner points (17–67).
pub fn lift_landmarks(depth: &DepthMap, camera: &Camera, landmarks: &[[f64; 2]], max_off_m: f64) -> Vec<[f64; 3]> {
    let (w, h) = depth.dims();
    let nan = [f64::NAN; 3];
    let mut out: Vec<[f64; 3]> = landmarks
        .iter()
        .map(|p| {
            if !(p[0].is_finite() && p[1].is_finite()) {
                return nan;
            }
            let (u, v) = (p[0].round() as i64, p[1].round() as i64);
            let mut zs = Vec::with_capacity(25);
            for dy in -2..=2i64 {
                for dx in -2..=2i64 {
                    let (x, y) = (u + dx, v + dy);
                    if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
                        let z = depth.get(x as usize, y as usize, 0);
                        if z.is_finite() && z > 0.0 {
                            zs.push(z as f64);
                        }
                    }
                }
            }
            if zs.len() < 3 {
                return nan;
            }
            let z = median(zs);
            camera.unproject(p[0], p[1], z)
        })
        .collect();
    let zmed = median(out.iter().skip(17).map(|p| p[2]).collect());
    if zmed.is_finite() {
        for p in &mut out {
            if (p[2] - zmed).abs() > max_off_m {
                *p = nan;
            }
        }
    }
    out
}

/// Whether landmark `l` (with frontal model position `frontal`) is on the visible side
/// for a view of group `g`.
fn visible_in(g: Group, frontal: &[f64; 3]) -> bool {
    const SIDE_M: f64 = 0.01;
    match g {
        Group::Left => frontal[0] <= SIDE_M,
        Group::Right => frontal[0] >= -SIDE_M,
        Group::Front | Group::Up => true,
    }
}

/// Convex hull of points (Andrew's monotone chain), counter-clockwise in image axes.
fn convex_hull(pts: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = pts.iter().copied().filter(|q| q[0].is_finite() && q[1].is_finite()).collect();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> =
            if pass == 0 { Box::new(p.iter()) } else { Box::new(p.iter().rev()) };
        for &q in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// 255 inside the landmarks' convex hull where `depth` is valid.
fn face_mask(landmarks: &[[f64; 2]], depth: &DepthMap) -> Image<u8> {
    let (w, h) = depth.dims();
    let mut m = Image::new(w, h, 1, 0u8);
    let hull = convex_hull(landmarks);
    if hull.len() < 3 {
        return m;
    }
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for q in &hull {
        x0 = x0.min(q[0]);
        y0 = y0.min(q[1]);
        x1 = x1.max(q[0]);
        y1 = y1.max(q[1]);
    }
    let c = |v: f64, hi: usize| v.clamp(0.0, hi.saturating_sub(1) as f64) as usize;
    let n = hull.len();
    for y in c(y0.floor(), h)..=c(y1.ceil(), h) {
        for x in c(x0.floor(), w)..=c(x1.ceil(), w) {
            let (px, py) = (x as f64, y as f64);
            let inside = (0..n).all(|i| {
                let (a, b) = (hull[i], hull[(i + 1) % n]);
                (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0]) >= 0.0
            });
            if inside && depth.get(x, y, 0).is_finite() {
                m.set(x, y, 0, 255);
            }
        }
    }
    m
}

/// Picks the views of a capture (module documentation). `camera` must be at the
/// capture's colour resolution (usually `capture.intrinsics`); `faces` are the
/// detector and predictor; `model` gives the PnP template.
pub fn select_frames(
    capture: &Capture,
    camera: &Camera,
    faces: &FaceModels,
    model: &MorphableModel,
    opts: &SelectOptions,
) -> Result<Selection, SelectError> {
    let t_total = Instant::now();
    let mut timings = SelectTimings::default();
    let mut warnings: Vec<String> = Vec::new();
    if (camera.width, camera.height) != (capture.intrinsics.width, capture.intrinsics.height) {
        return Err(SelectError::Invalid(format!(
            "the camera is for {}×{}, the capture's frames are {}×{}",
            camera.width, camera.height, capture.intrinsics.width, capture.intrinsics.height
        )));
    }
    let pnp = ModelPnp::new(model)?;
    let n = capture.len();
    // The detector sees the coarse pass's reduced frames.
    let coarse_side = camera.width.min(camera.height).div_ceil(opts.coarse_denom.max(1));
    let upsample = opts.detector_upsample.unwrap_or(if coarse_side < 400 { 1 } else { 0 });
    let mut tracker = Tracker::new(DetRef(faces.detector, upsample), LmRef(faces.predictor), opts.tracker);
    let mut records: Vec<FrameRecord> = (0..n).map(FrameRecord::new).collect();
    let mut first_error: Option<CaptureError> = None;

    let icp = if opts.refine_pose_on_depth { icp::FaceIcp::new(model, &pnp.frontal) } else { None };
    if opts.refine_pose_on_depth && icp.is_none() {
        warnings.push("the model has no usable face region: head poses are PnP only".into());
    }
    let mut depth_failures = 0usize;
    // The coarse frames' ICP depth samples, for the identity fit and the refits after it.
    let mut coarse_samples: Vec<Vec<nalgebra::Vector3<f64>>> = vec![Vec::new(); n];

    // Stage 1a: the coarse pass — every `coarse_step`-th frame at 1/`coarse_denom`.
    let step = opts.coarse_step.max(1);
    let denom = opts.coarse_denom.max(1);
    let mut coarse: Vec<usize> = (0..n).step_by(step).collect();
    let mut todo = coarse.clone();
    // A capture whose sampled frames show no face gets every other frame analysed too
    // before it is declared faceless.
    //
    // The tracker is sequential; it runs on one batch while the previous batch's
    // analysis (depth decoding, PnP, ICP, openness) and the next batch's colour decoding
    // run beside it (`rayon::join`).
    let t_coarse = Instant::now();
    let decode = |chunk: &[usize]| -> (Vec<(usize, crate::Result<Image<u8>>)>, f64) {
        let t = Instant::now();
        let v = chunk.par_iter().map(|&i| (i, capture.load_rgb8_reduced(i, denom))).collect();
        (v, t.elapsed().as_secs_f64())
    };
    let analyse_batch = |work: Vec<CoarseWork>| -> (Vec<(usize, Analysis, bool)>, f64) {
        let t = Instant::now();
        let v = work
            .into_par_iter()
            .map(|(i, img, lm)| {
                let (depth, failed) = match icp.as_ref().map(|_| capture.load_depth(i)) {
                    Some(Ok(mut d)) => {
                        if let Some(c) = &opts.clip {
                            clip_depth(&mut d, c);
                        }
                        (Some(d), false)
                    }
                    Some(Err(e)) => {
                        tracing::warn!("selection: frame {i} depth: {e}");
                        (None, true)
                    }
                    None => (None, false),
                };
                let input = FrameInput { image: &img, denom, depth: depth.as_ref(), landmarks_image: &lm, hint: None };
                (i, analyse(&input, camera, &pnp, icp.as_ref(), opts), failed)
            })
            .collect();
        (v, t.elapsed().as_secs_f64())
    };
    let pass = if denom == 1 { Pass::Full } else { Pass::Coarse };
    // The first detection searches around the nearest surface first (a selfie's head).
    if let Some(hint) = todo.first().and_then(|&i| capture.load_depth(i).ok()).and_then(|d| face_hint(&d, camera)) {
        let reduced = |v: i64| ((v as f64 - 0.5 * (denom as f64 - 1.0)) / denom as f64).round() as i64;
        tracker.hint(hint.map(reduced));
    }
    while !todo.is_empty() {
        let chunks: Vec<&[usize]> = todo.chunks(opts.batch.max(1)).collect();
        let mut next = chunks.first().map(|c| decode(c));
        let mut pending: Vec<CoarseWork> = Vec::new();
        for k in 0..=chunks.len() {
            let (decoded, dt) = next.take().unwrap_or_default();
            timings.decode += dt;
            let following = chunks.get(k + 1).copied();
            let prev = std::mem::take(&mut pending);
            let mut track_state = TrackState {
                tracker: &mut tracker,
                records: &mut records,
                first_error: &mut first_error,
                seconds: 0.0,
            };
            let (tracked, ((results, ta), dec)) = rayon::join(
                || track_batch(decoded, &mut track_state, denom, camera, opts),
                || (analyse_batch(prev), following.map(&decode)),
            );
            timings.landmarks += track_state.seconds;
            pending = tracked?;
            next = dec;
            for (i, mut a, failed) in results {
                coarse_samples[i] = std::mem::take(&mut a.samples);
                records[i].set_analysis(a, pass);
                depth_failures += usize::from(failed);
            }
            timings.analysis += ta;
        }
        if records.iter().any(|r| r.landmarks.is_some()) {
            break;
        }
        todo = records.iter().filter(|r| r.pass == Pass::NotAnalysed).map(|r| r.frame).collect();
        coarse.extend_from_slice(&todo);
    }
    timings.coarse = t_coarse.elapsed().as_secs_f64();
    timings.coarse_frames = coarse.len();
    if depth_failures > 0 {
        warnings.push(format!("{depth_failures} frames' depth could not be decoded: their poses are PnP only"));
    }
    timings.detector_runs = tracker.detections();
    let unreadable = records.iter().filter(|r| r.status == FrameStatus::Unreadable).count();
    if unreadable == coarse.len() {
        if let Some(e) = first_error {
            return Err(SelectError::Capture(e));
        }
    }
    if unreadable > 0 {
        warnings.push(format!(
            "{unreadable} of {} analysed frames could not be decoded and were skipped (first: {})",
            coarse.len(),
            first_error.as_ref().map(|e| e.to_string()).unwrap_or_default()
        ));
    }
    if records.iter().all(|r| r.landmarks.is_none()) {
        return Err(SelectError::NoFace {
            frames: n,
            tried: format!(
                "CNN face detector (upsample {upsample}) on {} decoded frames (at 1/{denom} scale), {} detector runs",
                coarse.len() - unreadable,
                timings.detector_runs
            ),
        });
    }

    // The subject's face for the depth refinement, fitted on pooled frontal frames; the
    // coarse frames' poses refitted on it.
    let t = Instant::now();
    let icp = match icp {
        Some(mean_icp) if opts.identity.components > 0 => {
            match subject_face(&mut records, &coarse_samples, &mean_icp, model, opts) {
                Ok(subject) => Some(subject),
                Err(failed) => {
                    if failed {
                        warnings.push(
                            "the subject's face could not be fitted on depth: head poses use the mean face".into(),
                        );
                    }
                    Some(mean_icp)
                }
            }
        }
        other => other,
    };
    drop(coarse_samples);
    timings.identity = t.elapsed().as_secs_f64();

    // Screening of the coarse pass, and the frames to refine near each group's centre.
    let t = Instant::now();
    screen_poses(&mut records, opts);
    screen_expressions(&mut records, opts);
    let refine = refine_set(&records, opts, step);
    timings.screening = t.elapsed().as_secs_f64();

    // Stage 1b: full resolution on the frames near the group centres.
    let t = Instant::now();
    let refined: Vec<(usize, Result<Option<(Vec<[f64; 2]>, Analysis)>, SelectError>)> = refine
        .par_iter()
        .map(|&(i, seed)| {
            (i, refine_frame(capture, i, &records[seed], faces.predictor, camera, &pnp, icp.as_ref(), opts))
        })
        .collect();
    for (i, r) in refined {
        let rec = &mut records[i];
        match r {
            Ok(Some((lm, a))) => {
                rec.set_analysis(a, Pass::Full);
                rec.landmarks = Some(lm);
                rec.status = FrameStatus::Candidate;
            }
            Ok(None) => {
                rec.pass = Pass::Full;
                rec.status = FrameStatus::NoFace;
            }
            Err(e) => {
                tracing::warn!("selection: refining frame {i}: {e}");
                rec.pass = Pass::Full;
                rec.status = FrameStatus::Unreadable;
            }
        }
    }
    timings.refined_frames = refine.len();
    timings.refine = t.elapsed().as_secs_f64();

    // Screening of the refined frames; the coarse frames that were not refined are
    // farther from their group's centre (or between groups).
    let t = Instant::now();
    for r in records.iter_mut() {
        if r.status == FrameStatus::Candidate && r.pass != Pass::Full {
            r.status = if r.group.is_some() { FrameStatus::FarFromCentre } else { FrameStatus::BetweenGroups };
        }
    }
    screen(&mut records, opts);
    if opts.thumbnail_width.is_some() {
        sheet_thumbnails(capture, &mut records, opts);
    }
    timings.screening += t.elapsed().as_secs_f64();

    // Stage 2: front, then the other groups.
    let members = |records: &[FrameRecord], g: Group| -> Vec<usize> {
        let mut v: Vec<usize> = records
            .iter()
            .filter(|r| r.group == Some(g) && r.status == FrameStatus::Candidate)
            .map(|r| r.frame)
            .collect();
        // Sharpest first (NaN last), then by frame.
        v.sort_by(|&a, &b| records[b].blur.total_cmp(&records[a].blur).then(a.cmp(&b)));
        v
    };
    // A candidate's depth: clipped (kept for its view, filtered in full at the end) and
    // filtered over its landmarks' box only (what lifting the landmarks reads).
    let load_depth = |i: usize,
                      lm: Option<&Vec<[f64; 2]>>,
                      timings: &mut SelectTimings|
     -> Result<(DepthMap, DepthMap), SelectError> {
        let t = Instant::now();
        let mut d = capture.load_depth(i)?;
        if let Some(c) = &opts.clip {
            clip_depth(&mut d, c);
        }
        let (w, h) = d.dims();
        let region = lm.and_then(|lm| blur::landmark_box(lm, 0..68, 0.1, w, h));
        let f = match (&opts.bilateral, region) {
            (Some(b), Some(r)) => bilateral_grid_region(&d, b, r),
            (Some(b), None) => bilateral_grid(&d, b),
            (None, _) => d.clone(),
        };
        timings.depth += t.elapsed().as_secs_f64();
        timings.depth_filtered += 1;
        Ok((d, f))
    };
    let mut views: Vec<SelectedView> = Vec::new();
    let mut front: Option<(usize, DepthMap, Vec<[f64; 3]>)> = None;
    for i in members(&records, Group::Front) {
        let (raw, d) = match load_depth(i, records[i].landmarks.as_ref(), &mut timings) {
            Ok(d) => d,
            Err(e) => {
                warnings.push(format!("front candidate frame {i}: {e}"));
                records[i].status = FrameStatus::NoDepth;
                continue;
            }
        };
        let t = Instant::now();
        if !own_pose(&mut records[i], &raw, camera, &pnp, icp.as_ref(), &opts.groups, Group::Front) {
            timings.rigid += t.elapsed().as_secs_f64();
            continue;
        }
        let lm = records[i].landmarks.clone().unwrap_or_default();
        let l3 = lift_landmarks(&d, camera, &lm, MAX_OFF_FACE_M);
        timings.rigid += t.elapsed().as_secs_f64();
        let lifted = l3[17..].iter().filter(|p| p[2].is_finite()).count();
        if lifted < opts.min_correspondences {
            records[i].status = FrameStatus::NoDepth;
            continue;
        }
        records[i].status = FrameStatus::Selected;
        front = Some((i, raw, l3));
        break;
    }
    let Some((fi, fdepth, f3d)) = front else {
        let counts = group_counts(&records, Group::Front);
        return Err(SelectError::NoFrontView { reason: counts });
    };
    let front_pose = records[fi].pose.ok_or_else(|| SelectError::Invalid("front frame without a pose".into()))?;
    views.push(make_view(
        &records[fi],
        Group::Front,
        fdepth,
        f3d.clone(),
        front_pose,
        Pose::default(),
        (f3d[17..].iter().filter(|p| p[2].is_finite()).count(), 0.0),
    ));
    if let Some(v) = views.last_mut() {
        v.inliers = v.correspondences;
    }

    let mut missing: Vec<(Group, String)> = Vec::new();
    for g in [Group::Left, Group::Right, Group::Up] {
        let cands = members(&records, g);
        let mut picked = false;
        for i in cands {
            let (raw, d) = match load_depth(i, records[i].landmarks.as_ref(), &mut timings) {
                Ok(d) => d,
                Err(e) => {
                    warnings.push(format!("{g} candidate frame {i}: {e}"));
                    records[i].status = FrameStatus::NoDepth;
                    continue;
                }
            };
            let t = Instant::now();
            if !own_pose(&mut records[i], &raw, camera, &pnp, icp.as_ref(), &opts.groups, g) {
                timings.rigid += t.elapsed().as_secs_f64();
                continue;
            }
            let lm = records[i].landmarks.clone().unwrap_or_default();
            let mut l3 = lift_landmarks(&d, camera, &lm, MAX_OFF_FACE_M);
            for (l, p) in l3.iter_mut().enumerate() {
                if !visible_in(g, &pnp.frontal[l]) {
                    *p = [f64::NAN; 3];
                }
            }
            let pairs: Vec<usize> = (17..68).filter(|&l| f3d[l][2].is_finite() && l3[l][2].is_finite()).collect();
            let a: Vec<[f64; 3]> = pairs.iter().map(|&l| f3d[l]).collect();
            let b: Vec<[f64; 3]> = pairs.iter().map(|&l| l3[l]).collect();
            let fit =
                if pairs.len() >= opts.min_correspondences.max(3) { ransac_rigid(&a, &b, &opts.ransac) } else { None };
            timings.rigid += t.elapsed().as_secs_f64();
            let Some(fit) = fit else {
                records[i].status = FrameStatus::NoDepth;
                continue;
            };
            if (fit.inliers.len() as f64) < opts.min_inlier_fraction * pairs.len() as f64 {
                records[i].status = FrameStatus::NonRigid;
                continue;
            }
            let Some(pose) = records[i].pose else { continue };
            records[i].status = FrameStatus::Selected;
            // The landmarks pass the rigidity test, but on turned faces they are a few
            // millimetres off in 3-D, which tilts the RANSAC transform by degrees; the
            // two depth-refined head poses give the relative pose far better.
            let camera_from_front = if records[i].icp_rms_m.is_finite() && records[fi].icp_rms_m.is_finite() {
                pose.camera_from_head.compose(&front_pose.camera_from_head.inverse())
            } else {
                fit.b_from_a
            };
            let mut v = make_view(&records[i], g, raw, l3, pose, camera_from_front, (pairs.len(), fit.rms_m));
            v.inliers = fit.inliers.len();
            views.push(v);
            picked = true;
            break;
        }
        if !picked {
            missing.push((g, group_counts(&records, g)));
        }
    }
    for (g, why) in missing {
        warnings.push(format!("no usable {g} view ({why}); {} views instead of 4", views.len()));
    }
    // The picks in full: colour, the whole depth map filtered (in tiles), landmarks lifted on it.
    let t = Instant::now();
    views.par_iter_mut().try_for_each(|v| finish_view(capture, v, camera, &pnp, opts))?;
    timings.views += t.elapsed().as_secs_f64();
    if n == 1 {
        warnings.push("a one-frame capture: only a front view is possible".into());
    }

    let mut screened = ScreenedCounts { unreadable, ..Default::default() };
    for r in &records {
        match r.status {
            FrameStatus::NoFace => screened.no_face += 1,
            FrameStatus::ExtremePose => screened.extreme_pose += 1,
            FrameStatus::EyesClosed => screened.eyes_closed += 1,
            FrameStatus::MouthOpen => screened.mouth_open += 1,
            FrameStatus::BetweenGroups => screened.between_groups += 1,
            FrameStatus::FarFromCentre => screened.far_from_centre += 1,
            FrameStatus::Blurred => screened.blurred += 1,
            FrameStatus::NoDepth => screened.no_depth += 1,
            FrameStatus::NonRigid => screened.non_rigid += 1,
            FrameStatus::Skipped => screened.skipped += 1,
            _ => {}
        }
    }
    timings.total = t_total.elapsed().as_secs_f64();
    Ok(Selection { views, frames: records, screened, warnings, timings, camera: *camera })
}

/// Width of a face detector's box at the depth of the face's front (metres; dlib's
/// box spans brows to chin, ≈ 0.13 m on the synthetic subjects at 0.4 m).
const FACE_BOX_M: f64 = 0.13;

/// Where a selfie's face probably is, from depth alone: the head is the nearest surface.
/// A box [`FACE_BOX_M`] wide at the nearest depth (1st percentile of the valid depth, so
/// that flying pixels do not count), centred on the pixels within 3 cm behind it (nose,
/// cheeks, brows); full-resolution pixels. Only a hint: the detector searches around it
/// ([`Tracker::hint`]) and the whole frame when the face is not there.
fn face_hint(depth: &DepthMap, camera: &Camera) -> Option<FaceBox> {
    let (w, h) = depth.dims();
    let mut zs: Vec<(f32, usize, usize)> = Vec::new();
    for y in (0..h).step_by(4) {
        for x in (0..w).step_by(4) {
            let z = depth.get(x, y, 0);
            if z.is_finite() && z > 0.1 && z < 1.5 {
                zs.push((z, x, y));
            }
        }
    }
    if zs.len() < 50 {
        return None;
    }
    zs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let z0 = zs[zs.len() / 100].0 as f64;
    let front: Vec<&(f32, usize, usize)> = zs.iter().take_while(|p| (p.0 as f64) < z0 + 0.03).collect();
    let n = front.len() as f64;
    let cx = front.iter().map(|p| p.1 as f64).sum::<f64>() / n;
    let cy = front.iter().map(|p| p.2 as f64).sum::<f64>() / n;
    let half = 0.5 * camera.fx * FACE_BOX_M / z0;
    let b = [cx - half, cy - half, cx + half, cy + half].map(|v| v.round() as i64);
    (b[2] > b[0] && b[3] > b[1]).then_some(b)
}

/// A coarse-pass frame with a face, for [`analyse`]: index, colour as decoded, the
/// tracker's landmarks in its pixels.
type CoarseWork = (usize, Image<u8>, Vec<[f64; 2]>);

/// What [`track_batch`] updates.
struct TrackState<'t, 'm> {
    tracker: &'t mut Tracker<DetRef<'m>, LmRef<'m>>,
    records: &'t mut [FrameRecord],
    first_error: &'t mut Option<CaptureError>,
    /// Time spent in the tracker.
    seconds: f64,
}

/// The tracker over one decoded batch of the coarse pass (in frame order): records each
/// frame's outcome and returns the frames with a face for [`analyse`].
fn track_batch(
    decoded: Vec<(usize, crate::Result<Image<u8>>)>,
    st: &mut TrackState,
    denom: usize,
    camera: &Camera,
    opts: &SelectOptions,
) -> Result<Vec<CoarseWork>, SelectError> {
    let mut work: Vec<CoarseWork> = Vec::new();
    for (i, img) in decoded {
        let rec = &mut st.records[i];
        rec.pass = Pass::Coarse;
        rec.status = FrameStatus::NoFace;
        let img = match img {
            Ok(img) => img,
            Err(e) => {
                rec.status = FrameStatus::Unreadable;
                tracing::warn!("selection: frame {i}: {e}");
                st.first_error.get_or_insert(e);
                st.tracker.reset();
                continue;
            }
        };
        let t = Instant::now();
        let face = st.tracker.track(&img).map_err(|source| SelectError::Face { frame: i, source })?;
        st.seconds += t.elapsed().as_secs_f64();
        if let Some(face) = face {
            rec.detected = face.detected.is_some();
            if let Some(reason) = face.detected {
                tracing::debug!(
                    "selection: frame {i}: detector ({reason:?}), {:.3} s, box {:?}",
                    t.elapsed().as_secs_f64(),
                    face.rect
                );
            }
            let full = |v: i64| crate::reduced_to_full(v as f64, denom).round() as i64;
            rec.rect = Some(face.rect.map(full));
            rec.status = FrameStatus::Candidate;
            let lm: Vec<[f64; 2]> = face.landmarks.iter().map(|p| [p[0] as f64, p[1] as f64]).collect();
            work.push((i, img, lm));
        } else if let Some(w) = opts.thumbnail_width {
            rec.thumbnail = Some(thumbnail(&img, denom, (camera.width, camera.height), w));
        }
    }
    Ok(work)
}

/// Lifted landmarks farther than this from the median depth of the inner ones are off
/// the face (module documentation, step 7).
const MAX_OFF_FACE_M: f64 = 0.08;

/// An ICP fit from the PnP start with an RMS below this is accepted without trying the
/// turned starts (right fits leave ≈ 2 mm against the mean face, wrong ones ≈ 4 mm).
const ICP_GOOD_RMS_M: f64 = 0.0026;

/// Per-frame measurements of stage 1 (run in parallel).
struct Analysis {
    /// The 68 landmarks at full resolution.
    landmarks: Vec<[f64; 2]>,
    pose: Option<HeadPose>,
    pnp_pose: Option<HeadPose>,
    icp_rms_m: f64,
    eye_ratio: f64,
    mouth_ratio: f64,
    eye_contrast: f64,
    blur: f64,
    thumbnail: Option<(Image<u8>, f64)>,
    /// The pose is this frame's sample's (stage 1b).
    pose_seed: Option<usize>,
    /// The depth samples of the ICP fit (camera frame; empty without one).
    samples: Vec<nalgebra::Vector3<f64>>,
}

/// What [`analyse`] reads of one frame.
struct FrameInput<'a> {
    /// The colour as decoded, at 1/`denom` of the capture's resolution.
    image: &'a Image<u8>,
    denom: usize,
    depth: Option<&'a DepthMap>,
    /// The 68 landmarks in `image`'s pixels.
    landmarks_image: &'a [[f64; 2]],
    /// A depth-refined pose of a nearby frame: the first ICP start.
    hint: Option<Pose>,
}

/// The ICP fit among `fits` (module documentation, step 2): among those pairing at
/// least 70 % of the most samples, the lowest RMS.
fn best_fit(fits: Vec<icp::IcpFit>) -> Option<icp::IcpFit> {
    let most = fits.iter().map(|f| f.pairs).max().unwrap_or(0);
    let mut best: Option<icp::IcpFit> = None;
    for fit in fits.into_iter().filter(|f| f.pairs * 10 >= most * 7) {
        if best.is_none_or(|bf| fit.rms_m < bf.rms_m) {
            best = Some(fit);
        }
    }
    best
}

/// The head pose refined on the frame's depth (module documentation, step 2): ICP of
/// the depth inside the landmark box against the mean face, from `hint` (a nearby
/// frame's depth-refined pose) and the PnP pose and its turns. Returns the pose and the
/// fit's RMS, or the PnP pose and NaN when no fit pairs up.
fn pose_on_depth(
    depth: &DepthMap,
    camera: &Camera,
    lm: &[[f64; 2]],
    pnp_pose: &HeadPose,
    hint: Option<Pose>,
    pnp: &ModelPnp,
    icp: &icp::FaceIcp,
) -> (Option<HeadPose>, f64, Vec<nalgebra::Vector3<f64>>) {
    let (w, h) = (camera.width, camera.height);
    if let Some(b) = blur::landmark_box(lm, 0..68, 0.1, w, h) {
        let samples = icp::depth_samples(depth, camera, b, icp::MAX_SAMPLES);
        let mut fits: Vec<icp::IcpFit> = Vec::new();
        // A nearby frame's depth-refined pose is the best start (a few degrees off).
        let mut done = false;
        if let Some(hint) = hint {
            if let Some(fit) = icp.refine_on(&samples, &hint) {
                done = fit.rms_m < ICP_GOOD_RMS_M;
                fits.push(fit);
            }
        }
        // PnP is biased towards frontal on turned faces: unless the fit from the PnP
        // pose is already right, also start from the PnP pose turned by ±20° and ±40°
        // of yaw about the face centre. The turned starts are ranked by quick fits
        // (fewer samples and iterations); the best of them is then fitted in full.
        let c = pnp.centre;
        let r0 = pnp_pose.camera_from_head.rotation_matrix();
        let t0 = nalgebra::Vector3::from(pnp_pose.camera_from_head.translation);
        // The face centre: where PnP puts it, or better on the depth (PnP's distance
        // follows the landmarks' spread, which shrinks when they collapse).
        let anchor = icp::depth_anchor(depth, camera, b).unwrap_or(r0 * c + t0);
        let start = |dyaw: f64| {
            let ry = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::y_axis(), dyaw.to_radians());
            let r = r0 * ry.into_inner();
            let t = anchor - r * c;
            Pose::from_rt(&r, [t[0], t[1], t[2]])
        };
        if !done {
            if let Some(fit) = icp.refine_on(&samples, &start(0.0)) {
                // A fit this close is right (wrong rotations leave ≈ 4 mm): stop.
                done = fit.rms_m < ICP_GOOD_RMS_M;
                fits.push(fit);
            }
        }
        if !done {
            let quick: Vec<icp::IcpFit> = [20.0f64, -20.0, 40.0, -40.0]
                .iter()
                .filter_map(|&dyaw| icp.refine_quick(depth, camera, b, &start(dyaw)))
                .collect();
            if let Some(q) = best_fit(quick) {
                if let Some(fit) = icp.refine_on(&samples, &q.camera_from_head) {
                    fits.push(fit);
                }
            }
        }
        if let Some(fit) = best_fit(fits) {
            let [yaw_deg, pitch_deg, roll_deg] = fit.camera_from_head.head_yaw_pitch_roll_deg();
            let pose = HeadPose {
                camera_from_head: fit.camera_from_head,
                yaw_deg,
                pitch_deg,
                roll_deg,
                rms_px: pnp_pose.rms_px,
            };
            return (Some(pose), fit.rms_m, samples);
        }
        return (Some(*pnp_pose), f64::NAN, samples);
    }
    (Some(*pnp_pose), f64::NAN, Vec::new())
}

/// `pose` with its rotation and translation replaced by `camera_from_head` (angles
/// recomputed).
fn with_camera_from_head(pose: &HeadPose, camera_from_head: Pose) -> HeadPose {
    let [yaw_deg, pitch_deg, roll_deg] = camera_from_head.head_yaw_pitch_roll_deg();
    HeadPose { camera_from_head, yaw_deg, pitch_deg, roll_deg, rms_px: pose.rms_px }
}

fn analyse(
    input: &FrameInput,
    camera: &Camera,
    pnp: &ModelPnp,
    icp: Option<&icp::FaceIcp>,
    opts: &SelectOptions,
) -> Analysis {
    let img = input.image;
    let d = input.denom.max(1);
    let lm_img = input.landmarks_image;
    let lm: Vec<[f64; 2]> =
        lm_img.iter().map(|p| [crate::reduced_to_full(p[0], d), crate::reduced_to_full(p[1], d)]).collect();
    let (w, h) = (camera.width, camera.height);
    let pnp_pose = pnp.estimate(&lm, camera).ok();
    let (pose, icp_rms_m, samples) = match (pnp_pose, icp, input.depth) {
        (Some(p), Some(icp), Some(depth)) => pose_on_depth(depth, camera, &lm, &p, input.hint, pnp, icp),
        _ => (pnp_pose, f64::NAN, Vec::new()),
    };
    let (mut eye_ratio, mut mouth_ratio) = (f64::NAN, f64::NAN);
    if let Ok(o) = openness(&lm, &OpennessThresholds::default()) {
        eye_ratio = 0.5 * (o.left_eye + o.right_eye);
        mouth_ratio = o.mouth;
    }
    // The blur score is read at full resolution only (a reduced decode is a low-pass).
    let blur = if d == 1 {
        blur::inner_face_box(&lm, w, h).map(|b| blur::log_variance(img, b)).unwrap_or(f64::NAN)
    } else {
        f64::NAN
    };
    Analysis {
        landmarks: lm,
        pose,
        pnp_pose,
        icp_rms_m,
        eye_ratio,
        mouth_ratio,
        eye_contrast: eye_contrast(img, lm_img),
        blur,
        thumbnail: opts.thumbnail_width.map(|tw| thumbnail(img, d, (w, h), tw)),
        pose_seed: None,
        samples,
    }
}

/// Fits the 68 landmarks of frame `i` at full resolution from the coarse pass's fit of
/// frame `seed` (the same frame or one at most `step / 2` frames away): the predictor
/// once, in the seed's box (the ERT is trained to converge from a detector's box, which
/// is as far from the face as one frame of motion).
fn refit_landmarks(
    predictor: &ShapePredictor,
    img: &Image<u8>,
    rect: FaceBox,
) -> hifihead_face::error::Result<Vec<[f64; 2]>> {
    Ok(predictor.predict(img, rect)?.into_iter().map(|p| [p[0] as f64, p[1] as f64]).collect())
}

/// Stage 1b for one frame: full-resolution colour and landmarks (seeded from `seed`,
/// its coarse-pass neighbour), depth, and every measurement of [`analyse`] with the
/// seed's depth-refined pose as the first ICP start. `Ok(None)` when the seed has no
/// face.
#[allow(clippy::too_many_arguments)]
fn refine_frame(
    capture: &Capture,
    i: usize,
    seed: &FrameRecord,
    predictor: &ShapePredictor,
    camera: &Camera,
    pnp: &ModelPnp,
    icp: Option<&icp::FaceIcp>,
    opts: &SelectOptions,
) -> Result<Option<(Vec<[f64; 2]>, Analysis)>, SelectError> {
    let Some(rect) = seed.rect else { return Ok(None) };
    let img = capture.load_rgb8(i)?;
    // The frames around a sample carry its depth-refined pose until they are tried in
    // selection (their own depth is read there): a frame of motion apart, the poses
    // differ by a degree or two, which only the group boundaries care about.
    let inherit = i != seed.frame && seed.icp_rms_m.is_finite() && seed.pose.is_some();
    let depth = match icp.filter(|_| !inherit) {
        Some(_) => match capture.load_depth(i) {
            Ok(mut d) => {
                if let Some(c) = &opts.clip {
                    clip_depth(&mut d, c);
                }
                Some(d)
            }
            Err(e) => {
                tracing::warn!("selection: frame {i} depth: {e}");
                None
            }
        },
        None => None,
    };
    let lm = refit_landmarks(predictor, &img, rect).map_err(|source| SelectError::Face { frame: i, source })?;
    let hint = seed.icp_rms_m.is_finite().then(|| seed.pose.map(|p| p.camera_from_head)).flatten();
    let input = FrameInput { image: &img, denom: 1, depth: depth.as_ref(), landmarks_image: &lm, hint };
    let mut a = analyse(&input, camera, pnp, icp, opts);
    if inherit {
        if let (Some(sp), Some(own)) = (seed.pose, a.pnp_pose) {
            a.pose = Some(HeadPose { rms_px: own.rms_px, ..sp });
            a.pose_seed = Some(seed.frame);
        }
    }
    Ok(Some((lm, a)))
}

/// A candidate whose pose is its sample's ([`FrameRecord::pose_seed`]) gets its own
/// depth-refined pose from `depth` (clipped); `false` (and the record's group and
/// status updated) when that pose is not in group `g`.
fn own_pose(
    rec: &mut FrameRecord,
    depth: &DepthMap,
    camera: &Camera,
    pnp: &ModelPnp,
    icp: Option<&icp::FaceIcp>,
    groups: &GroupThresholds,
    g: Group,
) -> bool {
    let (Some(_), Some(icp), Some(pp), Some(lm)) = (rec.pose_seed, icp, rec.pnp_pose, rec.landmarks.as_ref()) else {
        return true;
    };
    let hint = rec.pose.map(|p| p.camera_from_head);
    let (pose, rms, _) = pose_on_depth(depth, camera, lm, &pp, hint, pnp, icp);
    rec.pose = pose;
    rec.icp_rms_m = rms;
    rec.pose_seed = None;
    let group = pose.and_then(|p| groups.group_of(p.yaw_deg, p.pitch_deg));
    if group == Some(g) {
        return true;
    }
    rec.group = group;
    rec.status = if group.is_some() { FrameStatus::FarFromCentre } else { FrameStatus::BetweenGroups };
    false
}

/// The subject's face (module documentation, step 2; [`identity`]): the identity fitted
/// on up to `opts.identity.frames` coarse frames, a quarter of them from each pose
/// group (by their mean-face depth-refined pose), spread over the capture and with the
/// mouth not open (MAR at most the group's median + `mouth_open_above_median`: an open
/// mouth is not in the identity); then every coarse frame's pose refitted on that face
/// from its mean-face pose. `Err(false)` when fewer than 2 frames qualify (a capture
/// too short to say more than the mean face), `Err(true)` when the fit fails.
fn subject_face(
    records: &mut [FrameRecord],
    samples: &[Vec<nalgebra::Vector3<f64>>],
    mean_icp: &icp::FaceIcp,
    model: &MorphableModel,
    opts: &SelectOptions,
) -> Result<icp::FaceIcp, bool> {
    let gt = &opts.groups;
    let groups = Group::ALL;
    let mut pooled: Vec<usize> = Vec::new();
    for g in groups {
        let in_group: Vec<usize> = records
            .iter()
            .filter(|r| r.icp_rms_m.is_finite() && !samples[r.frame].is_empty())
            .filter(|r| r.pose.is_some_and(|p| gt.group_of(p.yaw_deg, p.pitch_deg) == Some(g)))
            .map(|r| r.frame)
            .collect();
        let mar = median(in_group.iter().map(|&i| records[i].mouth_ratio).filter(|m| m.is_finite()).collect());
        let closed: Vec<usize> = in_group
            .into_iter()
            .filter(|&i| mar.is_nan() || records[i].mouth_ratio <= mar + opts.screening.mouth_open_above_median)
            .collect();
        if closed.len() < 2 {
            continue;
        }
        let m = (opts.identity.frames / groups.len()).max(2).min(closed.len());
        pooled.extend((0..m).map(|k| closed[k * (closed.len() - 1) / (m - 1).max(1)]));
    }
    if pooled.len() < 2 {
        return Err(false);
    }
    let frames: Vec<(&[nalgebra::Vector3<f64>], Pose)> =
        pooled.iter().filter_map(|&i| records[i].pose.map(|p| (samples[i].as_slice(), p.camera_from_head))).collect();
    let fit = identity::fit_identity(mean_icp, model, &frames, &opts.identity).ok_or(true)?;
    let shape = identity::identity_shape(model, opts.identity.population_basis, &fit.coeffs);
    let subject = mean_icp.with_shape(model, &shape).ok_or(true)?;
    tracing::debug!(
        "selection: identity {:?} on frames {pooled:?}, rms {:.2} → {:.2} mm",
        fit.coeffs,
        fit.rms_start_m * 1000.0,
        fit.rms_m * 1000.0
    );
    records.par_iter_mut().for_each(|r| {
        let (Some(p), true) = (r.pose, r.icp_rms_m.is_finite()) else { return };
        if let Some(f) = subject.refine_near(&samples[r.frame], &p.camera_from_head) {
            r.pose = Some(with_camera_from_head(&p, f.camera_from_head));
            r.icp_rms_m = f.rms_m;
        }
    });
    Ok(subject)
}

/// The frames of stage 1b (module documentation, step 4): per group, the
/// `ceil(keep_per_group / step) + 1` coarse-pass frames nearest its centre that passed
/// the coarse screening, each with the frames of its sampling cell (the `step − 1`
/// frames around it that the coarse pass skipped); frames already analysed at full
/// resolution are not repeated. Returns `(frame, seed)` pairs in frame order, `seed`
/// the coarse frame whose fit starts the frame's.
fn refine_set(records: &[FrameRecord], opts: &SelectOptions, step: usize) -> Vec<(usize, usize)> {
    let n = records.len();
    let per_group = opts.keep_per_group.max(1).div_ceil(step) + 1;
    let mut chosen: Vec<(usize, usize)> = Vec::new();
    for g in Group::ALL {
        let (cy, cp) = opts.groups.centre(g);
        let d = |r: &FrameRecord| r.pose.map(|p| (p.yaw_deg - cy).hypot(p.pitch_deg - cp)).unwrap_or(f64::MAX);
        let mut idx: Vec<usize> = records
            .iter()
            .filter(|r| r.group == Some(g) && r.status == FrameStatus::Candidate)
            .map(|r| r.frame)
            .collect();
        idx.sort_by(|&a, &b| d(&records[a]).total_cmp(&d(&records[b])).then(a.cmp(&b)));
        for &c in idx.iter().take(per_group) {
            let lo = c.saturating_sub((step - 1) / 2);
            let hi = (c + step / 2).min(n - 1);
            for f in lo..=hi {
                if records[f].pass != Pass::Full {
                    chosen.push((f, c));
                }
            }
        }
    }
    chosen.sort_unstable();
    chosen.dedup_by_key(|p| p.0);
    chosen
}

/// Thumbnails for the contact sheet of the frames no pass decoded (1/8-scale decode).
fn sheet_thumbnails(capture: &Capture, records: &mut [FrameRecord], opts: &SelectOptions) {
    let Some(tw) = opts.thumbnail_width else { return };
    let w = capture.intrinsics.width;
    let denom = [8usize, 4, 2, 1].into_iter().find(|&d| w.div_ceil(d) >= tw).unwrap_or(1);
    let missing: Vec<usize> = records.iter().filter(|r| r.thumbnail.is_none()).map(|r| r.frame).collect();
    let thumbs: Vec<(usize, Option<(Image<u8>, f64)>)> = missing
        .par_iter()
        .map(|&i| {
            let full = (capture.intrinsics.width, capture.intrinsics.height);
            let t = capture.load_rgb8_reduced(i, denom).ok().map(|img| thumbnail(&img, denom, full, tw));
            (i, t)
        })
        .collect();
    for (i, t) in thumbs {
        records[i].thumbnail = t;
    }
}

/// How dark the eyes are against the face: 1 − (10th percentile of luma over an eye's
/// box, grown to cover the lids) / (median luma of the inner face), the larger of the
/// two eyes. Open eyes show dark iris, pupil and lashes (≈ 0.4–0.7); closed lids are
/// skin (≈ 0.1–0.3). A blink the landmarks miss (the predictor tends to keep the eye
/// outline) still shows here.
pub fn eye_contrast(img: &Image<u8>, lm: &[[f64; 2]]) -> f64 {
    let (w, h) = img.dims();
    let luma = |x: usize, y: usize| {
        let p = img.pixel(x, y);
        if p.len() >= 3 {
            0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64
        } else {
            p[0] as f64
        }
    };
    let Some(face) = blur::landmark_box(lm, 17..68, 0.0, w, h) else { return f64::NAN };
    let mut skin: Vec<f64> = Vec::new();
    for y in (face[1]..face[3]).step_by(2) {
        for x in (face[0]..face[2]).step_by(2) {
            skin.push(luma(x, y));
        }
    }
    let reference = median(skin);
    if reference.is_nan() || reference <= 1.0 {
        return f64::NAN;
    }
    let mut best = f64::NAN;
    for eye in [36..42, 42..48] {
        let Some(b) = blur::landmark_box(lm, eye, 0.0, w, h) else { continue };
        let ew = (b[2] - b[0]) as f64;
        let cy = 0.5 * (b[1] + b[3]) as f64;
        let (y0, y1) = ((cy - 0.3 * ew).max(0.0) as usize, ((cy + 0.3 * ew) as usize + 1).min(h));
        let mut v: Vec<f64> = Vec::new();
        for y in y0..y1 {
            for x in b[0]..b[2] {
                v.push(luma(x, y));
            }
        }
        if v.len() < 6 {
            continue;
        }
        v.sort_by(f64::total_cmp);
        let p10 = v[v.len() / 10];
        let c = 1.0 - p10 / reference;
        if best.is_nan() || best < c {
            best = c;
        }
    }
    best
}

/// "N frames in the group: k eyes_closed, …" for messages.
fn group_counts(records: &[FrameRecord], g: Group) -> String {
    let in_group: Vec<&FrameRecord> = records.iter().filter(|r| r.group == Some(g)).collect();
    if in_group.is_empty() {
        return format!("no frame with a {g} pose passed the screening");
    }
    let mut counts: Vec<(&str, usize)> = Vec::new();
    for r in &in_group {
        let name = r.status.name();
        match counts.iter_mut().find(|c| c.0 == name) {
            Some(c) => c.1 += 1,
            None => counts.push((name, 1)),
        }
    }
    let parts: Vec<String> = counts.iter().map(|(k, v)| format!("{v} {k}")).collect();
    format!("{} frames in the group: {}", in_group.len(), parts.join(", "))
}

/// A pick's view before [`finish_view`]: `depth` is the clipped, unfiltered map and
/// `landmarks_3d` were lifted on the region-filtered one; no colour yet.
#[allow(clippy::too_many_arguments)]
fn make_view(
    rec: &FrameRecord,
    group: Group,
    depth: DepthMap,
    landmarks_3d: Vec<[f64; 3]>,
    head_pose: HeadPose,
    camera_from_front: Pose,
    (correspondences, rms): (usize, f64),
) -> SelectedView {
    SelectedView {
        frame: rec.frame,
        group,
        colour: Image::new(0, 0, 3, 0.0),
        depth,
        face_mask: Image::new(0, 0, 1, 0),
        landmarks_2d: rec.landmarks.clone().unwrap_or_default(),
        landmarks_3d,
        head_pose,
        camera_from_front,
        blur: rec.blur,
        inliers: 0,
        correspondences,
        rigid_rms_m: rms,
    }
}

/// Completes a pick (run in parallel over the picks): its linear colour, the whole
/// depth map bilateral-filtered, the landmarks lifted on that map (the occluded side of
/// a side view dropped), the face mask.
fn finish_view(
    capture: &Capture,
    v: &mut SelectedView,
    camera: &Camera,
    pnp: &ModelPnp,
    opts: &SelectOptions,
) -> Result<(), SelectError> {
    v.colour = capture.load_color(v.frame)?;
    if let Some(b) = &opts.bilateral {
        v.depth = bilateral_grid_tiled(&v.depth, b);
    }
    let mut l3 = lift_landmarks(&v.depth, camera, &v.landmarks_2d, MAX_OFF_FACE_M);
    for (l, p) in l3.iter_mut().enumerate() {
        if !visible_in(v.group, &pnp.frontal[l]) {
            *p = [f64::NAN; 3];
        }
    }
    v.landmarks_3d = l3;
    v.face_mask = face_mask(&v.landmarks_2d, &v.depth);
    Ok(())
}

/// Screening and grouping of the records with a face (module documentation, steps 3–5).
fn screen(records: &mut [FrameRecord], opts: &SelectOptions) {
    screen_poses(records, opts);
    screen_expressions(records, opts);
    let gt = &opts.groups;
    for r in records.iter_mut() {
        if r.status == FrameStatus::Candidate && r.group.is_none() {
            r.status = FrameStatus::BetweenGroups;
        }
    }
    // Keep the frames nearest each group's centre, then screen the blurred.
    for g in Group::ALL {
        let (cy, cp) = gt.centre(g);
        let mut idx: Vec<usize> = records
            .iter()
            .filter(|r| r.group == Some(g) && r.status == FrameStatus::Candidate)
            .map(|r| r.frame)
            .collect();
        let d = |r: &FrameRecord| r.pose.map(|p| (p.yaw_deg - cy).hypot(p.pitch_deg - cp)).unwrap_or(f64::MAX);
        idx.sort_by(|&a, &b| d(&records[a]).total_cmp(&d(&records[b])).then(a.cmp(&b)));
        for &i in idx.iter().skip(opts.keep_per_group.max(1)) {
            records[i].status = FrameStatus::FarFromCentre;
        }
        idx.truncate(opts.keep_per_group.max(1));
        let med = median(idx.iter().map(|&i| records[i].blur).collect());
        for &i in &idx {
            if records[i].blur.is_nan() || records[i].blur < opts.blurred_below_median * med {
                records[i].status = FrameStatus::Blurred;
            }
        }
    }
}

/// Pose validity and the pose group of every record with a pose (step 3, 4).
fn screen_poses(records: &mut [FrameRecord], opts: &SelectOptions) {
    let s = &opts.screening;
    // Pose validity.
    for r in records.iter_mut() {
        if r.status != FrameStatus::Candidate {
            continue;
        }
        let Some(p) = r.pose else {
            r.status = FrameStatus::ExtremePose;
            continue;
        };
        let width = r
            .landmarks
            .as_ref()
            .and_then(|lm| blur::inner_face_box(lm, usize::MAX / 4, usize::MAX / 4))
            .map(|b| (b[2] - b[0]) as f64)
            .unwrap_or(f64::NAN);
        let z = p.camera_from_head.translation[2];
        let ok = p.yaw_deg.abs() <= s.max_abs_yaw_deg
            && p.pitch_deg <= s.max_pitch_up_deg
            && -p.pitch_deg <= s.max_pitch_down_deg
            && p.roll_deg.abs() <= s.max_abs_roll_deg
            && z >= s.distance_m[0]
            && z <= s.distance_m[1]
            && p.rms_px <= s.max_rms_per_face_width * width;
        if !ok {
            r.status = FrameStatus::ExtremePose;
        }
    }
    // Groups of every frame with a pose (the expression medians are per group: eye
    // contrast and aspect ratios change with the pose).
    let gt = &opts.groups;
    for r in records.iter_mut() {
        if let Some(p) = r.pose {
            if r.status != FrameStatus::NoFace {
                r.group = gt.group_of(p.yaw_deg, p.pitch_deg);
            }
        }
    }
}

/// Eyes closed and mouth open (step 3), relative to the medians of the frames still
/// candidates.
fn screen_expressions(records: &mut [FrameRecord], opts: &SelectOptions) {
    let s = &opts.screening;
    // Expressions, relative to the medians over the valid-pose frames of the same group
    // (of all valid-pose frames for those between groups).
    let valid = |r: &FrameRecord| r.status == FrameStatus::Candidate;
    let medians = |g: Option<Group>, f: &dyn Fn(&FrameRecord) -> f64| -> f64 {
        let v: Vec<f64> = records.iter().filter(|r| valid(r) && (g.is_none() || r.group == g)).map(f).collect();
        median(v)
    };
    let mut thresholds: Vec<(Option<Group>, f64, f64, f64)> = Vec::new();
    for g in [None, Some(Group::Front), Some(Group::Left), Some(Group::Right), Some(Group::Up)] {
        let ear_med = medians(g, &|r| r.eye_ratio);
        let mar_med = medians(g, &|r| r.mouth_ratio);
        let contrast_med = medians(g, &|r| r.eye_contrast);
        let eye_thr = if ear_med.is_finite() { s.eyes_closed_below_median * ear_med } else { s.eyes_closed_below };
        let mouth_thr = if mar_med.is_finite() { mar_med + s.mouth_open_above_median } else { s.mouth_open_above };
        thresholds.push((g, eye_thr, mouth_thr, s.eye_contrast_below_median * contrast_med));
    }
    let mut flagged: Vec<(usize, FrameStatus)> = Vec::new();
    for r in records.iter_mut() {
        // A frame refused for its pose fit whose angles lie in a group still shows its
        // expression (an open mouth is one reason the landmarks fit no rigid face): its
        // flag counts for its neighbours, its own status stays.
        // A flag of an earlier pass (the coarse screening of a sample not refined) counts
        // the same.
        if matches!(r.status, FrameStatus::EyesClosed | FrameStatus::MouthOpen) {
            flagged.push((r.frame, r.status));
            continue;
        }
        let evidence_only = r.status == FrameStatus::ExtremePose && r.group.is_some() && r.landmarks.is_some();
        if r.status != FrameStatus::Candidate && !evidence_only {
            continue;
        }
        let th = thresholds.iter().find(|t| t.0 == r.group).unwrap_or(&thresholds[0]);
        let (eye_thr, mouth_thr, contrast_thr) = (th.1, th.2, th.3);
        // Both screens count for the neighbours (a frame can blink with its mouth open);
        // the frame's status is the first.
        let eyes = r.eye_ratio.is_nan() || r.eye_ratio < eye_thr || r.eye_contrast < contrast_thr;
        let mouth = r.mouth_ratio.is_nan() || r.mouth_ratio > mouth_thr;
        for (hit, flag) in [(eyes, FrameStatus::EyesClosed), (mouth, FrameStatus::MouthOpen)] {
            if hit {
                if !evidence_only && r.status == FrameStatus::Candidate {
                    r.status = flag;
                }
                flagged.push((r.frame, flag));
            }
        }
    }
    // An expression is an event over consecutive frames: the frames within the margin
    // of a flagged frame, and those between two frames flagged for the same reason at
    // most 2·margin + 2 apart (a frame of the event the measurement missed, as when the
    // predictor keeps the lips closed on one frame of an opening), go with it.
    let m = s.expression_margin_frames;
    let last = records.len().saturating_sub(1);
    let mut spans: Vec<(usize, usize, FrameStatus)> =
        flagged.iter().map(|&(f, st)| (f.saturating_sub(m), (f + m).min(last), st)).collect();
    for reason in [FrameStatus::EyesClosed, FrameStatus::MouthOpen] {
        let frames: Vec<usize> = flagged.iter().filter(|f| f.1 == reason).map(|f| f.0).collect();
        for pair in frames.windows(2) {
            if pair[1] > pair[0] && pair[1] - pair[0] <= 2 * m + 2 {
                spans.push((pair[0], pair[1], reason));
            }
        }
    }
    for (lo, hi, status) in spans {
        for r in &mut records[lo..=hi] {
            if r.status == FrameStatus::Candidate {
                r.status = status;
            }
        }
    }
}
