//! Per-step timing of frame selection on a 250-frame 640×480 synthetic capture
//! (synthesised once into `target/select_eval/7-250/`): `cargo bench -p
//! hifihead-capture --bench select`. Prints the `timings_s` breakdown of each run.
#![allow(clippy::unwrap_used)]

#[path = "../tests/support/mod.rs"]
mod support;

use hifihead_capture::select::{select_frames, SelectOptions};

fn main() {
    let Some(a) = support::assets() else { return };
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../target/select_eval/7-250");
    if !dir.join("capture.json").is_file() {
        let _ = std::fs::remove_dir_all(&dir);
        support::synth(&a, 7, 250, &dir);
    }
    let cap = hifihead_capture::open_capture(&dir, &Default::default()).unwrap();
    for run in 0..3 {
        let sel = select_frames(&cap, &cap.intrinsics, &a.faces(), &a.model, &SelectOptions::default()).unwrap();
        let t = sel.timings;
        println!(
            "run {run}: total {:.3} s = decode {:.3} + landmarks {:.3} ({} detector runs) + analysis (PnP, ICP, openness, blur) {:.3} + screening {:.4} + depth filter {:.3} ({} frames) + rigid {:.4} + views {:.3}; picks {:?}",
            t.total, t.decode, t.landmarks, t.detector_runs, t.analysis, t.screening, t.depth, t.depth_filtered, t.rigid, t.views,
            sel.views.iter().map(|v| (v.group.name(), v.frame)).collect::<Vec<_>>()
        );
    }
}
