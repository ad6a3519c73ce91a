//! Frame selection (paper §4) on synthetic captures with ground truth, the project's
//! real one-frame iPhone capture, and a capture without a face; the bilateral filter on
//! a depth step. Tests needing the assets or shared data skip (fail under CI=true)
//! when they are absent.
#![allow(clippy::unwrap_used)]

mod support;

use std::path::PathBuf;

use hifihead_capture::depth_filter::{bilateral_grid, BilateralOptions};
use hifihead_capture::select::{select_frames, Group, SelectError, SelectOptions, Selection};
use hifihead_capture::{open_capture, CaptureWriter};
use hifihead_core::{Camera, DepthMap, Image, Pose};

/// Frames of the shortened synthetic captures (the trajectory is time-based: every
/// group is still visited).
const FRAMES: usize = 150;

fn rotation_angle_deg(p: &Pose) -> f64 {
    let r = p.rotation;
    (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt().to_degrees()
}

/// Checks one selection against the ground truth; returns the mean PnP errors.
fn check_against_truth(sel: &Selection, truth: &[hifihead_capture::gt::FrameTruth], seed: u64) -> (f64, f64) {
    let gates = SelectOptions::default().groups;
    let front = sel.view(Group::Front).unwrap();
    let tf = &truth[front.frame];
    for v in &sel.views {
        let t = &truth[v.frame];
        // Never a frame the truth flags.
        assert!(
            t.blink == 0.0 && t.mouth_open < 0.05 && t.blur == 0.0,
            "seed {seed}: {} pick {} is flagged: blink {} mouth {} blur {}",
            v.group,
            v.frame,
            t.blink,
            t.mouth_open,
            t.blur
        );
        // The true pose lies in the group.
        assert_eq!(
            gates.group_of(t.yaw_deg, t.pitch_deg),
            Some(v.group),
            "seed {seed}: {} pick {} gt {t:?}",
            v.group,
            v.frame
        );
        // Blur score in the top 10 % of the group's kept frames.
        let group: Vec<f64> = sel.kept(v.group).map(|r| r.blur).collect();
        let above = group.iter().filter(|&&b| b > v.blur).count();
        let top = (group.len() as f64 * 0.1).ceil().max(1.0) as usize;
        assert!(above < top, "seed {seed}: {} pick {} has {above} sharper of {}", v.group, v.frame, group.len());
        // The relative pose agrees with the truth: camera_from_front = T_v · T_f⁻¹ (measured
        // 0.3–3.4°: the depth refinement fits the mean face, not the subject).
        let want = t.camera_from_head.compose(&tf.camera_from_head.inverse());
        let diff = v.camera_from_front.compose(&want.inverse());
        assert!(
            rotation_angle_deg(&diff) < 5.0,
            "seed {seed}: {} rotation off by {:.2}°",
            v.group,
            rotation_angle_deg(&diff)
        );
        // Where the front view's face lands (its lifted inner landmarks): within 1 cm.
        let pts: Vec<[f64; 3]> = front.landmarks_3d[17..].iter().copied().filter(|p| p[2].is_finite()).collect();
        let off = pts
            .iter()
            .map(|p| {
                let (a, b) = (v.camera_from_front.transform_point(*p), want.transform_point(*p));
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
            })
            .sum::<f64>()
            / pts.len() as f64;
        assert!(off < 0.01, "seed {seed}: {} face moved {:.1} mm off the truth", v.group, off * 1000.0);
        eprintln!(
            "seed {seed}: {} pick {}: relative pose off by {:.2}°, face {:.1} mm",
            v.group,
            v.frame,
            rotation_angle_deg(&diff),
            off * 1000.0
        );
        // 3-D landmarks: the lifted points lie within 2 cm of the truth's landmark depth.
        assert_eq!(v.landmarks_3d.len(), 68);
        let lifted = v.landmarks_3d[17..].iter().filter(|p| p[2].is_finite()).count();
        assert!(lifted >= 20, "seed {seed}: {} only {lifted} inner landmarks lifted", v.group);
        assert_eq!(v.depth.dims(), v.colour.dims());
        assert!(v.face_mask.data().contains(&255));
    }
    // PnP error over every frame with landmarks.
    let (mut ey, mut ep, mut n) = (0.0, 0.0, 0.0);
    for r in &sel.frames {
        if let (Some(p), Some(t)) = (r.pose, truth.get(r.frame)) {
            ey += (p.yaw_deg - t.yaw_deg).abs();
            ep += (p.pitch_deg - t.pitch_deg).abs();
            n += 1.0;
        }
    }
    (ey / n, ep / n)
}

#[test]
fn synthetic_captures_give_four_clean_rigid_views() {
    let Some(a) = support::assets() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let mut report = Vec::new();
    // Seed 1 only, to keep the test short (other seeds, on small captures:
    // `picks_on_several_seeds_are_clean_and_in_their_groups`). With the coarse pass
    // (`select_eval`, 250 frames) seeds 1–8 give four views but for seed 5, which gives
    // three: with the subject's face fitted its right group keeps the frames truly
    // nearest −35° (true yaw −34° to −37°, where the mean face's pitch bias had kept
    // frames at −30°), and all of them fail the landmark rigidity test (dlib's
    // landmarks are off on turned synthetic faces); its left pick is the 9th sharpest
    // of 13, which the blur-rank check below would refuse.
    #[allow(clippy::single_element_loop)]
    for seed in [1u64] {
        let dir = tmp.path().join(format!("s{seed}"));
        support::synth(&a, seed, FRAMES, &dir);
        let truth = support::ground_truth(&dir);
        let cap = open_capture(&dir, &Default::default()).unwrap();
        let sel = select_frames(&cap, &cap.intrinsics, &a.faces(), &a.model, &SelectOptions::default()).unwrap();
        let groups: Vec<Group> = sel.views.iter().map(|v| v.group).collect();
        assert_eq!(groups, Group::ALL.to_vec(), "seed {seed}: {:?}", sel.warnings);
        assert!(sel.warnings.is_empty(), "seed {seed}: {:?}", sel.warnings);
        let (ey, ep) = check_against_truth(&sel, &truth, seed);
        report.push((seed, ey, ep));
        eprintln!("seed {seed}: PnP mean |yaw err| {ey:.2}°, |pitch err| {ep:.2}°; {:?}", sel.report().selected);
    }
    let (my, mp) = report.iter().fold((0.0, 0.0), |s, r| (s.0 + r.1, s.1 + r.2));
    let k = report.len() as f64;
    // Goal ≤ 3° (issue 9), over the frames with a pose (coarse samples and refined
    // frames). Measured here: yaw 0.61°, pitch 0.95° (on the mean face, before the
    // identity fit: pitch ≈ 5°). Measured (250 frames, `select_eval`, with the subject's
    // face fitted): seed 1 yaw 0.46° pitch 0.96°, seed 2 0.54° / 2.97°, seed 3 0.45° /
    // 1.66°, seed 4 2.80° / 1.06°, seed 5 0.74° / 4.10°, seed 6 0.77° / 2.48°, seed 7
    // 1.01° / 0.42°, seed 8 0.60° / 1.20° (means 0.92° / 1.86°; on the mean face 1.77° /
    // 3.87°).
    assert!(my / k <= 3.0 && mp / k <= 3.0, "PnP error yaw {:.2}° pitch {:.2}° (goal ≤ 3°)", my / k, mp / k);
}

/// Frames of the small captures of [`picks_on_several_seeds_are_clean_and_in_their_groups`].
const SMALL_FRAMES: usize = 90;

/// Issue 9's measurements on several seeds, on small captures (90 frames, one colour
/// sample per pixel) to keep the test short: seeds 2 and 7 (they lost a view while the
/// tracker re-detected on every head turn) and 5 (an opening mouth whose landmarks stay
/// closed on one frame). Every seed gives the four views; no pick is a frame the truth
/// flags (blink, mouth open, blurred); each pick's true pose lies in its group and its
/// blur score is in the top 10 % of its group's kept frames (measured: every pick is
/// the sharpest of its pool); the mean PnP + depth error over every frame with a pose
/// is held to the goal, ≤ 3° (measured: yaw 1.29°, pitch 2.21°; on the mean face,
/// before the identity fit, 1.41° / 5.18°).
#[test]
fn picks_on_several_seeds_are_clean_and_in_their_groups() {
    let Some(a) = support::assets() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let gates = SelectOptions::default().groups;
    let flagged = |t: &hifihead_capture::gt::FrameTruth| t.blink > 0.0 || t.mouth_open >= 0.05 || t.blur > 0.0;
    let (mut ey, mut ep, mut n) = (0.0, 0.0, 0usize);
    for seed in [2u64, 5, 7] {
        let dir = tmp.path().join(format!("s{seed}"));
        support::synth_with(&a, seed, SMALL_FRAMES, 1, &dir);
        let truth = support::ground_truth(&dir);
        let cap = open_capture(&dir, &Default::default()).unwrap();
        let sel = select_frames(&cap, &cap.intrinsics, &a.faces(), &a.model, &SelectOptions::default()).unwrap();
        let groups: Vec<Group> = sel.views.iter().map(|v| v.group).collect();
        assert_eq!(groups, Group::ALL.to_vec(), "seed {seed}: {:?}", sel.warnings);
        for v in &sel.views {
            let t = &truth[v.frame];
            assert!(!flagged(t), "seed {seed}: {} pick {} is flagged: {t:?}", v.group, v.frame);
            assert_eq!(
                gates.group_of(t.yaw_deg, t.pitch_deg),
                Some(v.group),
                "seed {seed}: {} pick {}",
                v.group,
                v.frame
            );
            // Blur score in the top 10 % of the group's kept frames (the pool the pick
            // comes from).
            let group: Vec<f64> = sel.kept(v.group).map(|r| r.blur).collect();
            let above = group.iter().filter(|&&b| b > v.blur).count();
            let top = (group.len() as f64 * 0.1).ceil().max(1.0) as usize;
            eprintln!("seed {seed}: {} pick {} is the sharpest but {above} of {}", v.group, v.frame, group.len());
            assert!(above < top, "seed {seed}: {} pick {} has {above} sharper of {}", v.group, v.frame, group.len());
        }
        // What the screening let through (reported): flagged frames among the pools the
        // picks come from.
        let passed: Vec<usize> = Group::ALL
            .iter()
            .flat_map(|&g| sel.kept(g))
            .filter(|r| r.status != hifihead_capture::select::FrameStatus::Blurred && flagged(&truth[r.frame]))
            .map(|r| r.frame)
            .collect();
        let (mut sy, mut sp, mut k) = (0.0, 0.0, 0usize);
        for r in &sel.frames {
            if let Some(p) = r.pose {
                sy += (p.yaw_deg - truth[r.frame].yaw_deg).abs();
                sp += (p.pitch_deg - truth[r.frame].pitch_deg).abs();
                k += 1;
            }
        }
        eprintln!(
            "seed {seed}: picks {:?}; flagged frames that passed the screening {passed:?}; PnP mean |yaw err| {:.2}°, |pitch err| {:.2}° over {k} frames",
            sel.views.iter().map(|v| (v.group.name(), v.frame)).collect::<Vec<_>>(),
            sy / k.max(1) as f64,
            sp / k.max(1) as f64
        );
        (ey, ep, n) = (ey + sy, ep + sp, n + k);
    }
    let (my, mp) = (ey / n.max(1) as f64, ep / n.max(1) as f64);
    eprintln!("seeds 2, 5, 7: PnP mean |yaw err| {my:.2}°, |pitch err| {mp:.2}° (goal ≤ 3°)");
    assert!(n > 0);
    assert!(my <= 3.0, "PnP yaw error {my:.2}° (goal ≤ 3°)");
    assert!(mp <= 3.0, "PnP pitch error {mp:.2}° (goal ≤ 3°)");
}

#[test]
fn a_capture_without_an_upward_turn_gives_three_views_and_a_warning() {
    let Some(a) = support::assets() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("noup");
    // Seed 1: on seed 5 the CNN detector finds no face between 20° and 40° of left turn
    // even at full resolution on every frame (today's eyeless renders), and the tracked
    // landmarks drift 40–60 px, so its left group hangs on one frame at 20.3° yaw.
    support::synth(&a, 1, FRAMES, &dir);
    // Take the upward turn out (every frame whose true pitch is above 6°; the up group
    // starts at 12°), keeping the front frames after it.
    let truth = support::ground_truth(&dir);
    support::keep_frames(&dir, |i| truth[i].pitch_deg <= 6.0);
    let kept = truth.iter().filter(|t| t.pitch_deg <= 6.0).count();
    let cap = open_capture(&dir, &Default::default()).unwrap();
    assert_eq!(cap.len(), kept);
    assert!(kept < FRAMES * 9 / 10, "{kept} frames kept: the trajectory should turn up");
    let sel = select_frames(&cap, &cap.intrinsics, &a.faces(), &a.model, &SelectOptions::default()).unwrap();
    let groups: Vec<Group> = sel.views.iter().map(|v| v.group).collect();
    assert_eq!(groups, vec![Group::Front, Group::Left, Group::Right]);
    assert!(
        sel.warnings.iter().any(|w| w.contains("no usable up view") && w.contains("3 views")),
        "{:?}",
        sel.warnings
    );
}

/// Writes `count` frames of "the back of the head" (no face: a hair-brown texture over a
/// rounded depth blob at 0.45 m) into the capture folder `dir` as `color/back_K.jpg` /
/// `depth/back_K.png`, and returns their manifest entries.
fn back_of_head_frames(dir: &std::path::Path, count: usize) -> Vec<serde_json::Value> {
    let (w, h) = (640usize, 480usize);
    let mut out = Vec::new();
    for k in 0..count {
        let mut rgb = Image::new(w, h, 3, 40u8);
        let mut depth = DepthMap::new(w, h, 1, 0.9);
        for y in 0..h {
            for x in 0..w {
                let (dx, dy) = ((x as f64 - 320.0) / 150.0, (y as f64 - 250.0) / 180.0);
                let r2 = dx * dx + dy * dy;
                if r2 < 1.0 {
                    let strand = (((x * 7 + y * 3 + k * 5) % 23) as f64 / 23.0 * 40.0) as u8;
                    rgb.pixel_mut(x, y).copy_from_slice(&[70 + strand, 45 + strand / 2, 25]);
                    depth.set(x, y, 0, (0.45 + 0.08 * r2) as f32);
                }
            }
        }
        let (c, d) = (format!("color/back_{k:03}.jpg"), format!("depth/back_{k:03}.png"));
        let bytes = hifihead_capture::folder::encode_color(&rgb, Some(90), &dir.join(&c)).unwrap();
        std::fs::write(dir.join(&c), bytes).unwrap();
        hifihead_core::io::write_depth_png(dir.join(&d), &depth, 0.001).unwrap();
        out.push(serde_json::json!({"color": c, "depth": d, "t_s": 0.0}));
    }
    out
}

#[test]
fn a_head_that_turns_away_and_repeated_frames_still_give_front_left_right() {
    // The head turns to the left and on round (the back of the head: no face for 24
    // frames), comes back from the right; a few frames repeat.
    let Some(a) = support::assets() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("away");
    support::synth(&a, 1, FRAMES, &dir);
    let p = dir.join("capture.json");
    let mut m: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
    let frames = m["frames"].as_array().unwrap().clone();
    let back = back_of_head_frames(&dir, 24);
    let turn = FRAMES / 5; // the left turn peaks at 20 % of the trajectory
    let mut all: Vec<serde_json::Value> = frames[..turn].to_vec();
    all.extend(back);
    all.extend(frames[turn..turn + 6].iter().cloned());
    all.extend(frames[turn..].iter().cloned()); // six frames seen twice
    for (i, f) in all.iter_mut().enumerate() {
        f["t_s"] = serde_json::json!(i as f64 / 30.0);
    }
    let n = all.len();
    m["frames"] = serde_json::Value::Array(all);
    std::fs::write(&p, serde_json::to_vec_pretty(&m).unwrap()).unwrap();
    let cap = open_capture(&dir, &Default::default()).unwrap();
    assert_eq!(cap.len(), n);
    let sel = select_frames(&cap, &cap.intrinsics, &a.faces(), &a.model, &SelectOptions::default()).unwrap();
    let groups: Vec<Group> = sel.views.iter().map(|v| v.group).collect();
    for g in [Group::Front, Group::Left, Group::Right] {
        assert!(groups.contains(&g), "no {g} view: {groups:?}, {:?}", sel.warnings);
    }
    // No pick is one of the faceless frames.
    for v in &sel.views {
        assert!(!(turn..turn + 24).contains(&v.frame), "{} pick {} is a back-of-head frame", v.group, v.frame);
    }
    assert!(sel.screened.no_face > 0, "{:?}", sel.screened);
    eprintln!("turned away: {:?} screened {:?} timings {:?}", groups, sel.screened, sel.timings);
}

#[test]
fn the_iphone_frame_gives_one_front_view_with_a_warning() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/iphone-truedepth-frame");
    if !dir.exists() {
        hifihead_assets::skip_or_fail(format_args!("{} absent", dir.display()));
        return;
    }
    let Some(a) = support::assets() else { return };
    let cap = open_capture(&dir, &Default::default()).unwrap();
    let sel = select_frames(&cap, &cap.intrinsics, &a.faces(), &a.model, &SelectOptions::default()).unwrap();
    assert_eq!(sel.views.len(), 1, "{:?}", sel.frames[0]);
    let v = &sel.views[0];
    assert_eq!((v.group, v.frame), (Group::Front, 0));
    assert!(!sel.warnings.is_empty());
    // The face is at 0.31–0.38 m: the lifted inner landmarks are there.
    let z: Vec<f64> = v.landmarks_3d[17..].iter().map(|p| p[2]).filter(|z| z.is_finite()).collect();
    assert!(z.len() >= 30, "{} lifted", z.len());
    assert!(z.iter().all(|&z| (0.25..0.45).contains(&z)), "{z:?}");
}

#[test]
fn a_capture_without_a_face_is_a_typed_error() {
    let Some(a) = support::assets() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("blank");
    let cam = Camera::new(300.0, 300.0, 159.5, 119.5, 320, 240);
    let w = CaptureWriter::create(&dir, cam, 0.001, Some(90)).unwrap();
    let mut entries = Vec::new();
    for i in 0..3 {
        let mut rgb = Image::new(320, 240, 3, 90u8);
        for y in 0..240 {
            for x in 0..320 {
                rgb.set(x, y, 0, ((x * 7 + y * 3 + i * 11) % 200) as u8);
            }
        }
        entries.push(w.write_frame(i, &rgb, &DepthMap::new(320, 240, 1, 0.5), i as f64 / 30.0).unwrap());
    }
    w.finish(entries).unwrap();
    let cap = open_capture(&dir, &Default::default()).unwrap();
    match select_frames(&cap, &cap.intrinsics, &a.faces(), &a.model, &SelectOptions::default()) {
        Err(e @ SelectError::NoFace { frames: 3, .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("detector") && msg.contains("3 decoded frames"), "{msg}");
        }
        other => panic!("expected NoFace, got {:?}", other.map(|s| s.views.len())),
    }
}

#[test]
fn the_bilateral_grid_does_not_blur_across_a_depth_step() {
    // A face-like plane at 0.45 m in front of a shoulder at 0.55 m, split at x = 40,
    // with ±1.5 mm noise; holes stay holes.
    let (w, h) = (80, 60);
    let mut d = DepthMap::new(w, h, 1, 0.0);
    let mut state = 12345u32;
    let truth = |x: usize| if x < 40 { 0.45f32 } else { 0.55 };
    for y in 0..h {
        for x in 0..w {
            state = state.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            let n = ((state >> 16) % 1000) as f32 / 1000.0 - 0.5;
            d.set(x, y, 0, truth(x) + 0.003 * n);
        }
    }
    d.set(10, 10, 0, f32::NAN);
    let f = bilateral_grid(&d, &BilateralOptions::default());
    assert!(f.get(10, 10, 0).is_nan());
    let (mut err_in, mut err_out) = (0f64, 0f64);
    for y in 5..h - 5 {
        for x in 0..w {
            if x == 10 && y == 10 {
                continue;
            }
            let z = f.get(x, y, 0);
            // Right at the step, each side keeps its own depth (no mixing).
            assert!((z - truth(x)).abs() < 0.002, "({x}, {y}): {z} vs {}", truth(x));
            err_in += ((d.get(x, y, 0) - truth(x)) as f64).powi(2);
            err_out += ((z - truth(x)) as f64).powi(2);
        }
    }
    // And the noise is reduced.
    assert!(err_out < 0.3 * err_in, "noise energy {err_out} vs {err_in}");
}
