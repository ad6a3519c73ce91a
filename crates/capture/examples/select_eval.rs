//! Frame selection on a synthetic capture, measured against its ground truth:
//! PnP yaw/pitch error (model template with and without the jaw, and the old
//! `MEAN_FACE_68`), the picks against the truth's flags, the per-step timings.
//!
//! `cargo run --release -p hifihead-capture --example select_eval -- SEED [FRAMES] [SHEET.png]`
//! (the capture is synthesised into `target/select_eval/SEED-FRAMES/` once).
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
    let cap = hifihead_capture::open_capture(&dir, &Default::default()).unwrap();
    let opts = SelectOptions { thumbnail_width: Some(96), ..Default::default() };
    let sel = select_frames(&cap, &cap.intrinsics, &a.faces(), &a.model, &opts).unwrap();

    // PnP error over every frame with landmarks.
    let mut pnp = ModelPnp::new(&a.model).unwrap();
    let mut errs = [[0.0f64; 2]; 3];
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
        for (k, p) in [p_jaw, p_inner, p_old].iter().enumerate() {
            errs[k][0] += (p.yaw_deg - t.yaw_deg).abs();
            errs[k][1] += (p.pitch_deg - t.pitch_deg).abs();
        }
    }
    let c = cnt.max(1) as f64;
    println!("seed {seed}, {frames} frames: landmarks on {cnt} frames");
    for (k, name) in ["model + sliding jaw", "model, inner 17-67", "MEAN_FACE_68"].iter().enumerate() {
        println!("  PnP {name:<20} mean |yaw err| {:.2}°  mean |pitch err| {:.2}°", errs[k][0] / c, errs[k][1] / c);
    }
    // Picks against the truth.
    for v in &sel.views {
        let t = &truth[v.frame];
        let group: Vec<&hifihead_capture::select::FrameRecord> = sel
            .frames
            .iter()
            .filter(|r| r.group == Some(v.group) && r.status != FrameStatus::FarFromCentre)
            .collect();
        let rank = group.iter().filter(|r| r.blur > v.blur).count() + 1;
        println!(
            "  pick {:<5} frame {:>3}: est yaw {:+6.1} pitch {:+6.1} | gt yaw {:+6.1} pitch {:+6.1} | gt blink {:.2} mouth {:.2} blur {:.1} | blur rank {rank}/{} | inliers {}/{} rms {:.1} mm",
            v.group.name(), v.frame, v.head_pose.yaw_deg, v.head_pose.pitch_deg, t.yaw_deg, t.pitch_deg,
            t.blink, t.mouth_open, t.blur, group.len(), v.inliers, v.correspondences, v.rigid_rms_m * 1000.0
        );
    }
    // Expression screening against the truth.
    let flagged = |f: &dyn Fn(&hifihead_capture::select::FrameRecord) -> bool| sel.frames.iter().filter(|r| f(r)).count();
    println!(
        "  gt blink≥0.5 frames {} (screened eyes_closed: {}), gt mouth≥0.2 {} (screened mouth_open: {}), gt blurred {} (screened blurred: {})",
        flagged(&|r| truth[r.frame].blink >= 0.5),
        flagged(&|r| truth[r.frame].blink >= 0.5 && r.status == FrameStatus::EyesClosed),
        flagged(&|r| truth[r.frame].mouth_open >= 0.2),
        flagged(&|r| truth[r.frame].mouth_open >= 0.2 && r.status == FrameStatus::MouthOpen),
        flagged(&|r| truth[r.frame].blur > 0.0),
        flagged(&|r| truth[r.frame].blur > 0.0 && r.status == FrameStatus::Blurred),
    );
    println!("  report: {}", serde_json::to_string(&sel.report()).unwrap());
    if let Some(p) = args.get(3) {
        let img = sheet::contact_sheet(&sel).unwrap();
        hifihead_core::io::write_u8(p, &img).unwrap();
        println!("  sheet: {p}");
    }
}
