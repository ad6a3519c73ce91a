//! Frame selection on a synthetic capture, measured against its ground truth:
//! PnP yaw/pitch error (model template with and without the jaw, and the old
//! `MEAN_FACE_68`), the picks against the truth's flags, the per-step timings.
//!
//! `cargo run --release -p hifihead-capture --example select_eval -- SEED [FRAMES] [SHEET.png]`
//! (the capture is synthesised into `target/select_eval/SEED-FRAMES/` once).
//! `SELECT_IDK=K` fits K identity components (0: the mean face throughout, the path
//! before the identity fit), `SELECT_IDF=F` pools F frames; `SELECT_TRUE_FACE=1` also
//! refines every analysed frame's pose on the subject's true face (`gt/mesh.obj`) and
//! prints the signed errors (what the refinement gives with the right face).
#![allow(clippy::unwrap_used)]

#[path = "../tests/support/mod.rs"]
mod support;

use hifihead_capture::select::{select_frames, sheet, FrameStatus, ModelPnp, SelectOptions};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(7);
    let frames: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(250);
    let Some(a) = support::assets() else { return };
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../target/select_eval")
        .join(format!("{seed}-{frames}"));
    if !dir.join("capture.json").is_file() {
        let _ = std::fs::remove_dir_all(&dir);
        support::synth(&a, seed, frames, &dir);
    }
    let truth = support::ground_truth(&dir);
    let mut cap = hifihead_capture::open_capture(&dir, &Default::default()).unwrap();
    if let Some(k) = std::env::var("SELECT_CUT").ok().and_then(|s| s.parse::<usize>().ok()) {
        cap.frames.truncate(k);
    }
    let mut opts = SelectOptions { thumbnail_width: Some(96), ..Default::default() };
    if let Some(k) = std::env::var("SELECT_REDETECT").ok().and_then(|s| s.parse().ok()) {
        opts.tracker.redetect_every = k;
    }
    if let Some(k) = std::env::var("SELECT_SHAPE").ok().and_then(|s| s.parse().ok()) {
        opts.tracker.max_shape_residual = k;
    }
    if let Some(k) = std::env::var("SELECT_JUMP").ok().and_then(|s| s.parse().ok()) {
        opts.tracker.max_jump = k;
    }
    if let Some(k) = std::env::var("SELECT_STEPK").ok().and_then(|s| s.parse().ok()) {
        opts.coarse_step = k;
    }
    if let Some(k) = std::env::var("SELECT_DENOM").ok().and_then(|s| s.parse().ok()) {
        opts.coarse_denom = k;
    }
    if let Some(k) = std::env::var("SELECT_LOSTK").ok().and_then(|s| s.parse().ok()) {
        opts.tracker.lost_full_every = k;
    }
    if let Some(k) = std::env::var("SELECT_SHAPEPREV").ok().and_then(|s| s.parse().ok()) {
        opts.tracker.shape_from_previous = k;
    }
    if let Some(k) = std::env::var("SELECT_REFIT").ok().and_then(|s| s.parse().ok()) {
        opts.tracker.refit_below_iou = k;
    }
    if let Some(k) = std::env::var("SELECT_KEEP").ok().and_then(|s| s.parse().ok()) {
        opts.keep_per_group = k;
    }
    if let Some(k) = std::env::var("SELECT_IDK").ok().and_then(|s| s.parse().ok()) {
        opts.identity.components = k;
    }
    if let Some(k) = std::env::var("SELECT_IDF").ok().and_then(|s| s.parse().ok()) {
        opts.identity.frames = k;
    }
    let sel = select_frames(&cap, &cap.intrinsics, &a.faces(), &a.model, &opts).unwrap();

    // PnP error over every frame with landmarks.
    let mut pnp = ModelPnp::new(&a.model).unwrap();
    let mut errs = [[0.0f64; 2]; 4];
    let mut cnt = 0usize;
    for r in &sel.frames {
        let Some(lm) = &r.landmarks else { continue };
        let t = &truth[r.frame];
        cnt += 1;
        pnp.use_jaw = true;
        let p_jaw = pnp.estimate(lm, &cap.intrinsics).unwrap();
        pnp.use_jaw = false;
        let p_inner = pnp.estimate(lm, &cap.intrinsics).unwrap();
        let p_old = hifihead_face::pose::estimate_pose_68(lm, &cap.intrinsics).unwrap();
        let p_used = r.pose.unwrap_or(p_jaw);
        for (k, p) in [p_jaw, p_inner, p_old, p_used].iter().enumerate() {
            errs[k][0] += (p.yaw_deg - t.yaw_deg).abs();
            errs[k][1] += (p.pitch_deg - t.pitch_deg).abs();
        }
    }
    let c = cnt.max(1) as f64;
    if let Ok(list) = std::env::var("SELECT_DRAW") {
        for f in list.split(',').filter_map(|s| s.parse::<usize>().ok()) {
            let mut img = cap.load_rgb8(f).unwrap();
            let mut dot = |p: [f64; 2], c: [u8; 3]| {
                for d in [[0i64, 0], [1, 0], [0, 1], [-1, 0], [0, -1]] {
                    let (x, y) = (p[0].round() as i64 + d[0], p[1].round() as i64 + d[1]);
                    if x >= 0 && y >= 0 && (x as usize) < img.width() && (y as usize) < img.height() {
                        img.pixel_mut(x as usize, y as usize).copy_from_slice(&c);
                    }
                }
            };
            if let Some(gl) = &truth[f].landmarks {
                gl.iter().for_each(|p| dot(*p, [255, 0, 0]));
            }
            if let Some(lm) = &sel.frames[f].landmarks {
                lm.iter().for_each(|p| dot(*p, [255, 255, 0]));
            }
            hifihead_core::io::write_u8(format!("/tmp/frame{f}.png"), &img).unwrap();
        }
    }
    if std::env::var("SELECT_DEBUG").is_ok() {
        for r in sel.frames.iter().step_by(std::env::var("SELECT_STEP").ok().and_then(|s| s.parse().ok()).unwrap_or(10))
        {
            let t = &truth[r.frame];
            let Some(lm) = &r.landmarks else { continue };
            let gl = t.landmarks.clone().unwrap();
            pnp.use_jaw = true;
            let pg = pnp.estimate(&gl, &cap.intrinsics).unwrap();
            let pd = pnp.estimate(lm, &cap.intrinsics).unwrap();
            let d: f64 =
                (17..68).map(|k| ((lm[k][0] - gl[k][0]).powi(2) + (lm[k][1] - gl[k][1]).powi(2)).sqrt()).sum::<f64>()
                    / 51.0;
            println!(
                "  frame {:>3} {:?} {:?} {:?} gt y{:+6.1} p{:+6.1} | pnp(gt lm) y{:+6.1} p{:+6.1} rms {:.1} | pnp(dlib) y{:+6.1} p{:+6.1} rms {:.1} | lm err {d:.1}px | used y{:+6.1} p{:+6.1} icp {:.1}mm | ear {:.3} eyec {:.3} mar {:.3} blink {:.1} blur {:.5} gtblur {:.0}",
                r.frame, r.pass, r.group, r.status, t.yaw_deg, t.pitch_deg, pg.yaw_deg, pg.pitch_deg, pg.rms_px, pd.yaw_deg, pd.pitch_deg, pd.rms_px, r.pose.map_or(f64::NAN, |p| p.yaw_deg), r.pose.map_or(f64::NAN, |p| p.pitch_deg), r.icp_rms_m * 1000.0, r.eye_ratio, r.eye_contrast, r.mouth_ratio, t.blink, r.blur, t.blur
            );
        }
    }
    println!("seed {seed}, {frames} frames: landmarks on {cnt} frames");
    let det: Vec<(usize, Option<[i64; 4]>)> =
        sel.frames.iter().filter(|r| r.detected).map(|r| (r.frame, r.rect)).collect();
    println!("  detector ran on {det:?}");
    for (k, name) in
        ["model + sliding jaw", "model, inner 17-67", "MEAN_FACE_68", "used (PnP + depth ICP)"].iter().enumerate()
    {
        println!("  PnP {name:<20} mean |yaw err| {:.2}°  mean |pitch err| {:.2}°", errs[k][0] / c, errs[k][1] / c);
    }
    // Signed error of the used pose by the truth's group (a bias shows as a signed mean).
    {
        let gates = SelectOptions::default().groups;
        let mut by: std::collections::BTreeMap<String, (f64, f64, f64, f64, usize)> = Default::default();
        for r in &sel.frames {
            let (Some(p), Some(t)) = (r.pose, truth.get(r.frame)) else { continue };
            let g = gates.group_of(t.yaw_deg, t.pitch_deg).map_or("none", |g| g.name()).to_string();
            let e = by.entry(g).or_default();
            e.0 += p.yaw_deg - t.yaw_deg;
            e.1 += p.pitch_deg - t.pitch_deg;
            e.2 += (p.yaw_deg - t.yaw_deg).abs();
            e.3 += (p.pitch_deg - t.pitch_deg).abs();
            e.4 += 1;
        }
        for (g, e) in by {
            let c = e.4.max(1) as f64;
            println!(
                "  used pose by true group {g:<5} ({:>3} frames): yaw {:+.2}° (|{:.2}|) pitch {:+.2}° (|{:.2}|)",
                e.4,
                e.0 / c,
                e.2 / c,
                e.1 / c,
                e.3 / c
            );
        }
    }
    // Diagnostic: the depth refinement against the subject's true face (gt/mesh.obj),
    // from the selection's pose, on every analysed frame.
    if std::env::var("SELECT_TRUE_FACE").is_ok() {
        use hifihead_capture::select::{blur, icp};
        let gt = hifihead_export::obj::read_obj(dir.join("gt/mesh.obj")).unwrap();
        let mean_icp = icp::FaceIcp::new(&a.model, &pnp.frontal).unwrap();
        let truth_icp = mean_icp.with_shape(&a.model, &gt.mesh.positions).unwrap();
        // The rigid rotation between the mean face and the subject's, over the face points.
        let (pm, ps): (Vec<[f64; 3]>, Vec<[f64; 3]>) = mean_icp
            .points()
            .iter()
            .zip(truth_icp.points())
            .map(|(m, s)| ([m[0], m[1], m[2]], [s[0], s[1], s[2]]))
            .unzip();
        if let Some(k) = hifihead_capture::select::kabsch(&pm, &ps) {
            println!(
                "  subject face vs mean face (Kabsch): yaw/pitch/roll {:.2?}",
                hifihead_core::Pose::default().compose(&k).head_yaw_pitch_roll_deg()
            );
        }
        let (mut e0, mut e1, mut c) = ([0.0f64; 2], [0.0f64; 2], 0usize);
        for r in sel.frames.iter().filter(|r| r.icp_rms_m.is_finite()) {
            let (Some(lm), Some(p)) = (&r.landmarks, r.pose) else { continue };
            let d = cap.load_depth(r.frame).unwrap();
            let Some(b) = blur::landmark_box(lm, 0..68, 0.1, cap.intrinsics.width, cap.intrinsics.height) else {
                continue;
            };
            let smp = icp::depth_samples(&d, &cap.intrinsics, b, icp::MAX_SAMPLES);
            let Some(f) = truth_icp.refine_on(&smp, &p.camera_from_head) else { continue };
            let [y, pi, _] = f.camera_from_head.head_yaw_pitch_roll_deg();
            let t = &truth[r.frame];
            e0[0] += p.yaw_deg - t.yaw_deg;
            e0[1] += p.pitch_deg - t.pitch_deg;
            e1[0] += y - t.yaw_deg;
            e1[1] += pi - t.pitch_deg;
            c += 1;
        }
        let c = c.max(1) as f64;
        println!(
            "  on the true face: signed yaw {:+.2}° pitch {:+.2}° (used: {:+.2}° / {:+.2}°)",
            e1[0] / c,
            e1[1] / c,
            e0[0] / c,
            e0[1] / c
        );
    }
    // Picks against the truth.
    for v in &sel.views {
        let t = &truth[v.frame];
        let group: Vec<&hifihead_capture::select::FrameRecord> = sel.kept(v.group).collect();
        let rank = group.iter().filter(|r| r.blur > v.blur).count() + 1;
        println!(
            "  pick {:<5} frame {:>3}: est yaw {:+6.1} pitch {:+6.1} | gt yaw {:+6.1} pitch {:+6.1} | gt blink {:.2} mouth {:.2} blur {:.1} | blur rank {rank}/{} | inliers {}/{} rms {:.1} mm",
            v.group.name(), v.frame, v.head_pose.yaw_deg, v.head_pose.pitch_deg, t.yaw_deg, t.pitch_deg,
            t.blink, t.mouth_open, t.blur, group.len(), v.inliers, v.correspondences, v.rigid_rms_m * 1000.0
        );
    }
    // Expression screening against the truth.
    let flagged =
        |f: &dyn Fn(&hifihead_capture::select::FrameRecord) -> bool| sel.frames.iter().filter(|r| f(r)).count();
    println!(
        "  gt blink≥0.5 frames {} (screened eyes_closed: {}), gt mouth≥0.2 {} (screened mouth_open: {}), gt blurred {} (screened blurred: {})",
        flagged(&|r| truth[r.frame].blink >= 0.5),
        flagged(&|r| truth[r.frame].blink >= 0.5 && r.status == FrameStatus::EyesClosed),
        flagged(&|r| truth[r.frame].mouth_open >= 0.2),
        flagged(&|r| truth[r.frame].mouth_open >= 0.2 && r.status == FrameStatus::MouthOpen),
        flagged(&|r| truth[r.frame].blur > 0.0),
        flagged(&|r| truth[r.frame].blur > 0.0 && r.status == FrameStatus::Blurred),
    );
    // Frames the truth flags (blink, mouth open, blurred) that passed the screening:
    // in a group's kept pool (the frames the picks are taken from).
    let flagged_gt = |t: &hifihead_capture::gt::FrameTruth| t.blink > 0.0 || t.mouth_open >= 0.05 || t.blur > 0.0;
    let analysed = sel
        .frames
        .iter()
        .filter(|r| r.pass == hifihead_capture::select::Pass::Full && flagged_gt(&truth[r.frame]))
        .count();
    let passed: Vec<String> = hifihead_capture::select::Group::ALL
        .iter()
        .flat_map(|&g| {
            sel.kept(g).filter(|r| r.status != FrameStatus::Blurred && flagged_gt(&truth[r.frame])).map(move |r| (g, r))
        })
        .map(|(g, r)| {
            let t = &truth[r.frame];
            format!(
                "{}:{} {:?} (blink {:.1} mouth {:.2} blur {:.0}; ear {:.3} eyec {:.2} mar {:.3})",
                g.name(),
                r.frame,
                r.status,
                t.blink,
                t.mouth_open,
                t.blur,
                r.eye_ratio,
                r.eye_contrast,
                r.mouth_ratio
            )
        })
        .collect();
    println!("  flagged frames analysed at full resolution {analysed}, passed screening {}: {passed:?}", passed.len());
    println!("  screened: {}", serde_json::to_string(&sel.report().screened).unwrap());
    println!("  timings: {}", serde_json::to_string(&sel.report().timings_s).unwrap());
    if let Some(p) = args.get(3) {
        let img = sheet::contact_sheet(&sel).unwrap();
        hifihead_core::io::write_u8(p, &img).unwrap();
        println!("  sheet: {p}");
    }
}
