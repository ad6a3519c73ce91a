//! Per-step timing of frame selection on a 250-frame 640×480 synthetic capture
//! (synthesised once into `target/select_eval/7-250/`): `cargo bench -p
//! hifihead-capture --bench select [-- RUNS] [CONFIG...]`.
//!
//! The configurations run alternately in the same process, so that they share the
//! machine's load: `exhaustive` (every frame decoded and analysed at full resolution:
//! the path before the coarse pass, `coarse_step 1, coarse_denom 1`), `mean_face`
//! (the defaults but the depth refinement on the model's mean face throughout:
//! `identity.components 0`, the path before the identity fit) and `fast` (the
//! defaults: every 3rd frame at 1/2 scale, then full resolution near the group
//! centres, the subject's face fitted on pooled frames). `CONFIG` names which (default
//! `mean_face fast`); `fast` always runs, last. Prints each run's `timings_s`
//! breakdown and each configuration's medians against `fast`'s. The
//! coarse pass overlaps its decoding, tracking and analysis (`coarse` is its wall time;
//! the three parts are each one's own time).
#![allow(clippy::unwrap_used)]

#[path = "../tests/support/mod.rs"]
mod support;

use hifihead_capture::select::{select_frames, SelectOptions, SelectTimings};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let Some(a) = support::assets() else { return };
    // `cargo bench` passes `--bench`; a bare number is the run count.
    let runs: usize = std::env::args().skip(1).find_map(|s| s.parse().ok()).unwrap_or(3);
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../target/select_eval/7-250");
    if !dir.join("capture.json").is_file() {
        let _ = std::fs::remove_dir_all(&dir);
        support::synth(&a, 7, 250, &dir);
    }
    let cap = hifihead_capture::open_capture(&dir, &Default::default()).unwrap();
    let all = [
        ("exhaustive", SelectOptions { coarse_step: 1, coarse_denom: 1, ..Default::default() }),
        (
            "mean_face",
            SelectOptions {
                identity: hifihead_capture::select::identity::IdentityOptions { components: 0, ..Default::default() },
                ..Default::default()
            },
        ),
        ("fast", SelectOptions::default()),
    ];
    let named: Vec<String> = std::env::args().skip(1).filter(|a| all.iter().any(|c| c.0 == a.as_str())).collect();
    let named: Vec<&str> =
        if named.is_empty() { vec!["mean_face"] } else { named.iter().map(|s| s.as_str()).collect() };
    let configs: Vec<(&str, SelectOptions)> =
        all.into_iter().filter(|c| c.0 == "fast" || named.contains(&c.0)).collect();
    let mut totals: Vec<Vec<SelectTimings>> = vec![Vec::new(); configs.len()];
    for run in 0..runs {
        for (k, (name, opts)) in configs.iter().enumerate() {
            let sel = select_frames(&cap, &cap.intrinsics, &a.faces(), &a.model, opts).unwrap();
            let t = sel.timings;
            println!(
                "{name:<10} run {run}: total {:.3} s = coarse pass {:.3} (overlapping: decode {:.3}, landmarks {:.3} ({} detector runs), analysis (depth, PnP, ICP, openness) {:.3} ({} frames)) + identity {:.3} + refine {:.3} ({} frames) + screening {:.4} + depth filter {:.3} ({} frames) + rigid {:.4} + views {:.3}; picks {:?}",
                t.total,
                t.coarse,
                t.decode,
                t.landmarks,
                t.detector_runs,
                t.analysis,
                t.coarse_frames,
                t.identity,
                t.refine,
                t.refined_frames,
                t.screening,
                t.depth,
                t.depth_filtered,
                t.rigid,
                t.views,
                sel.views.iter().map(|v| (v.group.name(), v.frame)).collect::<Vec<_>>()
            );
            totals[k].push(t);
        }
    }
    let m = |k: usize, f: &dyn Fn(&SelectTimings) -> f64| median(totals[k].iter().map(f).collect());
    let last = configs.len() - 1;
    let steps: [(&str, &dyn Fn(&SelectTimings) -> f64); 10] = [
        ("total", &|t| t.total),
        ("coarse pass (wall)", &|t| t.coarse),
        ("decode", &|t| t.decode),
        ("landmarks", &|t| t.landmarks),
        ("analysis", &|t| t.analysis),
        ("identity", &|t| t.identity),
        ("refine", &|t| t.refine),
        ("depth filter", &|t| t.depth),
        ("views", &|t| t.views),
        ("coarse pass + refine", &|t| t.coarse + t.refine),
    ];
    for k in 0..last {
        println!("\nmedian of {runs} runs, seconds ({} / fast = ratio):", configs[k].0);
        for (name, f) in &steps {
            let (e, q) = (m(k, f), m(last, f));
            println!("  {name:<34} {e:>7.3} / {q:>7.3} = {:>5.2}×", if q > 0.0 { e / q } else { f64::NAN });
        }
    }
}
