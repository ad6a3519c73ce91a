//! `hifihead bench`: a fixed, seeded suite of synthetic captures, each built with the
//! variants of paper Table 1 / §8.2 and issue 10 (full method, no refinement, no
//! identity loss, GANFIT-like RGB only, Face2Face-like RGB + landmarks, Thies-2015-like
//! RGB-D, single view, no initial fit, landmarks only), each evaluated with
//! `hifihead_eval::evaluate` against its ground truth. Selection runs once per capture
//! and is shared by the variants (`--views 1` keeps the front view). Prints a markdown
//! table of the mean face error (mm) and writes `OUT/bench.json` + `OUT/bench.md`.
//! Before the variants, each capture is built once in full by the job of `hifihead
//! build` itself (`crate::build::build_into`, `--no-debug`): its per-stage times,
//! total, peak memory (VmHWM, reset before each build) and geometry error are the
//! first table, the budget of DESIGN §9.
//!
//! Suites: `quick` — two model subjects (seed 1 at 250 frames, the budget's 640×480
//! capture; seed 2 at 120), variants `full` and `refine_none`; `full` — three model
//! subjects (seeds 1–3), 250, 150 and 150 frames, every variant.
//! Extra external meshes (`--mesh`, e.g. the ICT heads of `shared/data`) join either
//! suite as subjects. The captures are synthetic (DESIGN §8): their shading is still
//! the fitter's own model, so the numbers flatter RGB-based variants.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use hifihead_assets::AssetStore;
use hifihead_capture::select::{select_frames, SelectOptions};
use hifihead_fit::{FitOptions, Losses, Refine};
use hifihead_morph::MorphableModel;
use serde::Serialize;
use serde_json::json;

use crate::build::FaceNetworks;
use crate::output::OutputDir;
use crate::{PipelineError, Result};

/// A build configuration of the suite.
#[derive(Clone, Debug, Serialize)]
pub struct Variant {
    pub name: &'static str,
    /// What it stands for (paper Table 1 / §8.2 or our ablation).
    pub what: &'static str,
    pub losses: Losses,
    pub refine: Refine,
    pub views: Option<usize>,
    pub initial_fit: bool,
}

const fn losses(rgb: bool, dep: bool, id: bool, lan: bool) -> Losses {
    Losses { rgb, dep, id, lan, reg: true }
}

/// Every variant, in table order.
pub const VARIANTS: [Variant; 9] = [
    Variant {
        name: "full",
        what: "the full method: rgb,dep,id,lan,reg + depth refinement",
        losses: losses(true, true, true, true),
        refine: Refine::Depth,
        views: None,
        initial_fit: true,
    },
    Variant {
        name: "refine_none",
        what: "the model fit only (--refine none)",
        losses: losses(true, true, true, true),
        refine: Refine::None,
        views: None,
        initial_fit: true,
    },
    Variant {
        name: "no_id",
        what: "§8.2: without the identity loss",
        losses: losses(true, true, false, true),
        refine: Refine::Depth,
        views: None,
        initial_fit: true,
    },
    Variant {
        name: "rgb_only",
        what: "Table 1, GANFIT-like: rgb,id,lan,reg, no depth",
        losses: losses(true, false, true, true),
        refine: Refine::None,
        views: None,
        initial_fit: true,
    },
    Variant {
        name: "face2face",
        what: "Table 1, Face2Face-like: rgb,lan,reg",
        losses: losses(true, false, false, true),
        refine: Refine::None,
        views: None,
        initial_fit: true,
    },
    Variant {
        name: "thies2015",
        what: "Table 1, Thies-2015-like RGB-D: rgb,dep,lan,reg",
        losses: losses(true, true, false, true),
        refine: Refine::None,
        views: None,
        initial_fit: true,
    },
    Variant {
        name: "single_view",
        what: "§8.2: the front view only (--views 1)",
        losses: losses(true, true, true, true),
        refine: Refine::Depth,
        views: Some(1),
        initial_fit: true,
    },
    Variant {
        name: "no_initial_fit",
        what: "§8.2: without the initial fit",
        losses: losses(true, true, true, true),
        refine: Refine::Depth,
        views: None,
        initial_fit: false,
    },
    Variant {
        name: "lan_only",
        what: "landmarks and prior only",
        losses: losses(false, false, false, true),
        refine: Refine::None,
        views: None,
        initial_fit: true,
    },
];

/// Which suite.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Suite {
    Quick,
    Full,
}

/// What the bench needs.
#[derive(Clone, Debug)]
pub struct BenchInputs<'a> {
    pub store: &'a AssetStore,
    pub model_path: &'a Path,
    pub out: &'a Path,
    pub force: bool,
    pub suite: Suite,
    /// External meshes to add as subjects.
    pub meshes: Vec<PathBuf>,
    /// Run only these variants (names of [`VARIANTS`]); empty: the suite's own.
    pub variants: Vec<String>,
}

/// One subject × variant.
#[derive(Clone, Debug, Serialize)]
pub struct BenchRow {
    pub subject: String,
    pub variant: &'static str,
    pub mean_mm: f64,
    pub median_mm: f64,
    pub reverse_mean_mm: Option<f64>,
    pub fit_s: f64,
    pub optimize_s: f64,
    pub views: usize,
}

/// One capture built in full (`hifihead build`'s job): what the budget is about.
#[derive(Clone, Debug, Serialize)]
pub struct BuildRow {
    pub subject: String,
    pub frames: usize,
    pub width: usize,
    pub height: usize,
    /// `report.json`'s `timings_s` (seconds per stage and `total`).
    pub timings_s: serde_json::Value,
    /// Peak resident memory during the build (MiB; the process's since the reset).
    pub peak_memory_mib: Option<f64>,
    pub mean_mm: f64,
}

/// The stage columns of the build table: `report.json` keys and their headers.
const STAGE_COLUMNS: [(&str, &str); 11] = [
    ("load", "load"),
    ("landmarks", "landmarks"),
    ("select", "select"),
    ("initial_fit", "initial fit"),
    ("optimize", "optimise"),
    ("refine", "refine"),
    ("texture", "texture"),
    ("rig", "rig"),
    ("export", "export"),
    ("debug", "debug"),
    ("total", "**total**"),
];

/// The markdown table of the full builds (seconds per stage, total, peak memory, error).
pub fn build_table(rows: &[BuildRow]) -> String {
    let mut md = String::from("| subject | frames | ");
    md.push_str(&STAGE_COLUMNS.iter().map(|c| c.1).collect::<Vec<_>>().join(" | "));
    md.push_str(" | peak memory | face error |\n|---|---|");
    md.push_str(&"---:|".repeat(STAGE_COLUMNS.len() + 2));
    md.push('\n');
    for r in rows {
        let cells: Vec<String> = STAGE_COLUMNS
            .iter()
            .map(|(k, _)| r.timings_s[*k].as_f64().map_or_else(|| "—".into(), |v| format!("{v:.2} s")))
            .collect();
        let peak = r.peak_memory_mib.map_or_else(|| "—".into(), |m| format!("{:.0} MiB", m));
        md.push_str(&format!(
            "| {} | {} ({}×{}) | {} | {peak} | {:.3} mm |\n",
            r.subject,
            r.frames,
            r.width,
            r.height,
            cells.join(" | "),
            r.mean_mm
        ));
    }
    md
}

/// The outcome: JSON, the markdown table and a line per subject for people.
#[derive(Debug)]
pub struct BenchReport {
    pub json: serde_json::Value,
    pub markdown: String,
}

/// The variants to run: the named ones (checked), or the suite's own when none.
pub fn suite_variants(suite: Suite, names: &[String]) -> Result<Vec<&'static Variant>> {
    if names.is_empty() {
        return Ok(match suite {
            Suite::Quick => VARIANTS.iter().filter(|v| v.name == "full" || v.name == "refine_none").collect(),
            Suite::Full => VARIANTS.iter().collect(),
        });
    }
    names
        .iter()
        .map(|name| {
            VARIANTS.iter().find(|x| x.name == name).ok_or_else(|| {
                let all: Vec<&str> = VARIANTS.iter().map(|x| x.name).collect();
                PipelineError::Options(format!("bench: unknown variant {name:?} (use {})", all.join(", ")))
            })
        })
        .collect()
}

/// Runs the suite into `inputs.out` (the output rule of [`crate::output`]).
pub fn run_bench(inputs: &BenchInputs, mut progress: impl FnMut(&str)) -> Result<BenchReport> {
    let variants = suite_variants(inputs.suite, &inputs.variants)?;
    for m in &inputs.meshes {
        if !m.is_file() {
            return Err(PipelineError::Options(format!("bench: --mesh {}: no such file", m.display())));
        }
    }
    let t_all = Instant::now();
    let out = OutputDir::begin(inputs.out, inputs.force)?;
    let dir = out.path().to_path_buf();
    let model = Arc::new(MorphableModel::load(inputs.model_path)?);
    let nets = FaceNetworks::open(inputs.store, variants.iter().any(|v| v.losses.id))?;
    // Seed and frames of each model subject; the first is the budget's 250-frame capture.
    let (seeds, frames_of): (&[u64], &[usize]) = match inputs.suite {
        Suite::Quick => (&[1, 2], &[250, 120]),
        Suite::Full => (&[1, 2, 3], &[250, 150, 150]),
    };
    let frames = |si: usize| frames_of.get(si).copied().unwrap_or(150);
    let anny = inputs.store.anny_data_path();
    let mut subjects: Vec<(String, hifihead_synth::Subject)> = Vec::new();
    for &s in seeds {
        subjects
            .push((format!("model seed {s}"), hifihead_synth::Subject::default_random(model.clone(), Some(&anny), s)?));
    }
    for m in &inputs.meshes {
        let name = m.file_stem().map_or_else(|| m.display().to_string(), |s| s.to_string_lossy().into_owned());
        let (mesh, texture) = hifihead_synth::read_subject(m)?;
        subjects.push((name, hifihead_synth::Subject::from_mesh(mesh, texture, 100 + subjects.len() as u64)?));
    }
    let mut rows: Vec<BenchRow> = Vec::new();
    let mut builds: Vec<BuildRow> = Vec::new();
    for (si, (name, subject)) in subjects.iter().enumerate() {
        let cap = dir.join(format!("captures/{si:02}"));
        let frames = frames(si);
        progress(&format!("{name}: synthesising {frames} frames"));
        let seed = 100 + si as u64;
        hifihead_synth::synthesize(
            subject,
            &hifihead_synth::SynthOptions { seed, frames, ..Default::default() },
            &cap,
        )?;
        let capture = hifihead_capture::open_capture(&cap, &Default::default())?;
        // The whole job, as `hifihead build CAPTURE -o OUT --no-debug` runs it.
        progress(&format!("{name}: build"));
        let built_dir = dir.join(format!("builds/{si:02}"));
        std::fs::create_dir_all(&built_dir).map_err(|e| PipelineError::io("bench", &built_dir, e))?;
        let mut build_inputs = crate::build::BuildInputs::new(inputs.store, inputs.model_path, &cap, &built_dir);
        build_inputs.debug = false;
        crate::report_html::reset_peak_memory();
        let built = crate::build::build_into(&build_inputs, &built_dir, Instant::now(), &mut |_| {})?;
        let e = hifihead_eval::evaluate(&hifihead_eval::EvalRequest::new(&built_dir, &cap))?;
        builds.push(BuildRow {
            subject: name.clone(),
            frames,
            width: capture.intrinsics.width,
            height: capture.intrinsics.height,
            timings_s: built.json["timings_s"].clone(),
            peak_memory_mib: built.json["peak_memory_mib"].as_f64(),
            mean_mm: e.geometry.report.mean_mm,
        });
        let sel = select_frames(&capture, &capture.intrinsics, &nets.face_models(), &model, &SelectOptions::default())?;
        for v in &variants {
            progress(&format!("{name}: {}", v.name));
            let opts =
                FitOptions { losses: v.losses, refine: v.refine, initial_fit: v.initial_fit, ..Default::default() };
            let views = &sel.views[..v.views.unwrap_or(usize::MAX).min(sel.views.len())];
            let t = Instant::now();
            let fit =
                hifihead_fit::fit(&model, views, &capture.intrinsics, nets.descriptor.as_ref(), &opts, |_, _| {})?;
            let fit_s = t.elapsed().as_secs_f64();
            let res = dir.join(format!("results/{si:02}_{}", v.name));
            std::fs::create_dir_all(&res).map_err(|e| PipelineError::io("bench", &res, e))?;
            hifihead_export::write_mesh(res.join("avatar.obj"), &model.to_trimesh(&fit.vertices))?;
            crate::avatar::write_json(&res.join("landmarks3d.json"), &json!(fit.landmarks_3d), "bench")?;
            let e = hifihead_eval::evaluate(&hifihead_eval::EvalRequest::new(&res, &cap))?;
            let g = &e.geometry.report;
            rows.push(BenchRow {
                subject: name.clone(),
                variant: v.name,
                mean_mm: g.mean_mm,
                median_mm: g.median_mm,
                reverse_mean_mm: e.json["geometry"]["reverse"]["mean_mm"].as_f64(),
                fit_s,
                optimize_s: fit.timings.optimize,
                views: fit.views.len(),
            });
        }
    }
    let mut md = format!(
        "`hifihead build` of each capture (seconds per stage of report.json's timings_s; peak resident memory; mean face error)\n\n{}\n\
         mean face error (mm) of `hifihead build` variants on the same captures ({:?} suite; fit seconds in brackets)\n\n| subject | {} |\n|---|{}\n",
        build_table(&builds),
        inputs.suite,
        variants.iter().map(|v| v.name).collect::<Vec<_>>().join(" | "),
        "---|".repeat(variants.len())
    );
    for (name, _) in &subjects {
        let cells: Vec<String> = variants
            .iter()
            .map(|v| {
                rows.iter()
                    .find(|r| &r.subject == name && r.variant == v.name)
                    .map_or_else(String::new, |r| format!("{:.3} ({:.1} s)", r.mean_mm, r.fit_s))
            })
            .collect();
        md.push_str(&format!("| {name} | {} |\n", cells.join(" | ")));
    }
    let means: Vec<String> = variants
        .iter()
        .map(|v| {
            let r: Vec<f64> = rows.iter().filter(|r| r.variant == v.name).map(|r| r.mean_mm).collect();
            format!("{:.3}", r.iter().sum::<f64>() / r.len().max(1) as f64)
        })
        .collect();
    md.push_str(&format!("| **mean** | {} |\n", means.join(" | ")));
    let doc = json!({
        "suite": inputs.suite,
        "frames": (0..subjects.len()).map(frames).collect::<Vec<_>>(),
        "builds": builds,
        "variants": variants,
        "rows": rows,
        "total_s": t_all.elapsed().as_secs_f64(),
        "note": "synthetic captures (DESIGN §8): shading is the fitter's own image model, so RGB-based variants are flattered",
    });
    crate::avatar::write_json(&dir.join("bench.json"), &doc, "bench")?;
    std::fs::write(dir.join("bench.md"), md.as_bytes())
        .map_err(|e| PipelineError::io("bench", dir.join("bench.md"), e))?;
    out.commit()?;
    Ok(BenchReport { json: doc, markdown: md })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suites_and_named_variants() {
        let quick: Vec<&str> = suite_variants(Suite::Quick, &[]).unwrap().iter().map(|v| v.name).collect();
        assert_eq!(quick, ["full", "refine_none"]);
        assert_eq!(suite_variants(Suite::Full, &[]).unwrap().len(), VARIANTS.len());
        let named = suite_variants(Suite::Quick, &["thies2015".into(), "single_view".into()]).unwrap();
        assert_eq!(named[0].name, "thies2015");
        assert!(!named[0].losses.id && named[0].losses.dep && named[0].refine == Refine::None);
        assert_eq!(named[1].views, Some(1));
        let e = suite_variants(Suite::Full, &["bogus".into()]).unwrap_err();
        assert!(e.is_usage() && e.to_string().contains("lan_only"), "{e}");
        // Every variant has a data term (fit refuses none).
        assert!(VARIANTS.iter().all(|v| Losses::parse(&v.losses.names()).is_ok()));
    }
}
