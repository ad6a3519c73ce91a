//! `hifihead build`: the main job, from an RGB-D capture to an avatar folder.
//!
//! 1. **load** — the capture (any layout of DESIGN §6), the morphable model, the dlib
//!    detector, landmark predictor and (for the identity loss) face descriptor.
//! 2. **select** — frame selection (`hifihead_capture::select`): four views (front,
//!    left, right, up), depth clipped and bilateral-filtered.
//! 3. **fit** — `hifihead_fit::fit`: initial fit, multi-view optimisation through the
//!    differentiable renderer, refinement past the model on the depth.
//! 4. **texture** — `hifihead_texture::build_maps` (paper §6, [`TextureMethod`]): the
//!    selected photographs unwrapped onto the fitted head, delit by the fitted SH light,
//!    blended into `I_init` + confidence, the regional pyramid bases beside the model
//!    fitted to it (§6.2), and the 2048² albedo (photo where observed, the regional
//!    fit tone-matched elsewhere, the model albedo outside the face) and tangent-space
//!    normal map (the regional fit's, with procedural detail);
//!    `--texture unwrap-only|fit-only|regional` are the baselines.
//! 5. **export** — `avatar.obj` + `albedo.png` + `normal.png`, `avatar.glb`, `preview.png`,
//!    `landmarks3d.json` (68 points in the mesh's frame, for `hifihead eval`),
//!    `params.json` (coefficients, per-view pose and light), `report.json` (DESIGN §7)
//!    and, unless turned off, `debug/` (selection contact sheet, per-view overlay
//!    and depth residual, loss curves, `texture_unwrap.png`, `texture_confidence.png`,
//!    `texture_brows.png`: the brows close up in the albedo and the normal map).
//!
//! OUT follows the output rule of [`crate::output`].

use std::path::Path;
use std::time::Instant;

use hifihead_assets::{AssetStore, DlibModel};
use hifihead_capture::select::{select_frames, sheet, FaceModels, SelectOptions};
use hifihead_capture::{open_capture, OpenOptions};
use hifihead_core::Image;
use hifihead_face::descriptor::FaceDescriptor;
use hifihead_face::detect::FaceDetector;
use hifihead_face::shape::ShapePredictor;
use hifihead_fit::{FitOptions, FitResult};
use hifihead_morph::MorphableModel;
use hifihead_texture::detail_net::{DetailNetworks, RefineOptions};
use hifihead_texture::{brows, DetailOptions, TextureMaps, TextureMethod, TextureOptions, ViewInput};
use serde_json::json;

use crate::avatar::{head_node, write_avatar, write_json};
use crate::output::OutputDir;
use crate::{PipelineError, Result};

/// What `build` needs.
#[derive(Clone, Debug)]
pub struct BuildInputs<'a> {
    pub store: &'a AssetStore,
    pub model_path: &'a Path,
    pub capture: &'a Path,
    pub out: &'a Path,
    pub force: bool,
    /// Colour intrinsics fx, fy, cx, cy for layouts without them.
    pub intrinsics: Option<[f64; 4]>,
    pub fit: FitOptions,
    /// Use at most this many of the selected views (front first; paper §8.2 "single view").
    pub views: Option<usize>,
    /// Write `OUT/debug/`.
    pub debug: bool,
    /// Build the head rig (completion, blendshapes, eyes, teeth, hair); off: the fitted head alone.
    pub rig: bool,
    pub hair: hifihead_rig::HairChoice,
    /// How the albedo is made (`--texture`).
    pub texture: TextureMethod,
    /// A `hifihead train-detail` checkpoint: its networks refine the `full` maps instead
    /// of the procedural detail layer (`--detail-model`).
    pub detail_model: Option<std::path::PathBuf>,
    /// Set the albedo's lightness from its chromaticity (`texture::tone`; off:
    /// `--no-skin-tone-prior`, the fit's own scale).
    pub skin_tone_prior: bool,
}

impl<'a> BuildInputs<'a> {
    pub fn new(store: &'a AssetStore, model_path: &'a Path, capture: &'a Path, out: &'a Path) -> Self {
        BuildInputs {
            store,
            model_path,
            capture,
            out,
            force: false,
            intrinsics: None,
            fit: FitOptions::default(),
            views: None,
            debug: true,
            rig: true,
            hair: hifihead_rig::HairChoice::Auto,
            texture: TextureMethod::Full,
            detail_model: None,
            skin_tone_prior: true,
        }
    }
}

/// The outcome: the JSON of `report.json`, a summary for people, and the fit.
#[derive(Debug)]
pub struct BuildReport {
    pub json: serde_json::Value,
    pub text: String,
    pub fit: FitResult,
}

/// The dlib networks of face analysis, loaded once.
pub struct FaceNetworks {
    pub detector: FaceDetector,
    pub predictor: ShapePredictor,
    pub descriptor: Option<FaceDescriptor>,
}

impl std::fmt::Debug for FaceNetworks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FaceNetworks").field("descriptor", &self.descriptor.is_some()).finish()
    }
}

impl FaceNetworks {
    /// Loads the detector and the 68-point predictor, and the descriptor when asked.
    pub fn open(store: &AssetStore, descriptor: bool) -> Result<Self> {
        let detector = FaceDetector::open(store.dlib_model(DlibModel::FaceDetector)?)?;
        let predictor = ShapePredictor::open(store.dlib_model(DlibModel::Landmarks68)?)?;
        let descriptor =
            if descriptor { Some(FaceDescriptor::load(store.dlib_model(DlibModel::FaceRecognition)?)?) } else { None };
        Ok(FaceNetworks { detector, predictor, descriptor })
    }

    pub fn face_models(&self) -> FaceModels<'_> {
        FaceModels { detector: &self.detector, predictor: &self.predictor }
    }
}

/// The stages of `build` in the order they run, as [`Progress::Stage`] names them (the
/// keys of `report.json`'s `timings_s` that each stage's time is split into).
pub const STAGES: [&str; 7] = ["load", "select", "fit", "texture", "rig", "export", "debug"];

/// What `build` tells its caller while it runs (the CLI draws a bar per stage).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Progress<'a> {
    /// Stage `index` of [`STAGES`] begins; `message` says what it does.
    Stage { index: usize, message: &'a str },
    /// `done` of `total` steps of the current stage (the optimisation's iterations).
    Step { done: usize, total: usize },
}

impl Progress<'_> {
    /// The stage's name ([`STAGES`]).
    pub fn stage_name(index: usize) -> &'static str {
        STAGES.get(index).copied().unwrap_or("build")
    }
}

/// Runs `build` into `inputs.out`; `progress` is told when each stage begins and how
/// far the optimisation is.
pub fn run_build(inputs: &BuildInputs, mut progress: impl FnMut(Progress<'_>)) -> Result<BuildReport> {
    let t_all = Instant::now();
    let out = OutputDir::begin(inputs.out, inputs.force)?;
    let dir = out.path().to_path_buf();
    let mut report = build_into(inputs, &dir, t_all, &mut progress)?;
    report.text = report.text.replace(&dir.display().to_string(), &inputs.out.display().to_string());
    out.commit()?;
    Ok(report)
}

fn secs(t: Instant) -> f64 {
    (t.elapsed().as_secs_f64() * 1000.0).round() / 1000.0
}

/// The job into an existing folder `dir` (no output rule: [`run_build`] and the demo
/// call it on their temporary folder); `t_all` is when the job started.
pub fn build_into(
    inputs: &BuildInputs,
    dir: &Path,
    t_all: Instant,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<BuildReport> {
    fn stage(index: usize, message: &str, progress: &mut dyn FnMut(Progress<'_>)) {
        progress(Progress::Stage { index, message })
    }
    let mut warnings: Vec<String> = Vec::new();
    let mut rig_report: Option<hifihead_rig::RigReport> = None;
    // 1. load
    let t = Instant::now();
    stage(0, "loading the capture, the model and the face networks", progress);
    let capture = open_capture(inputs.capture, &OpenOptions { intrinsics: inputs.intrinsics, ..Default::default() })
        .map_err(|source| PipelineError::CaptureInput { path: inputs.capture.to_path_buf(), source })?;
    capture
        .check_first_frame()
        .map_err(|source| PipelineError::CaptureInput { path: inputs.capture.to_path_buf(), source })?;
    let model = MorphableModel::load(inputs.model_path)?;
    // The model's regional pyramid bases (§6.1), beside it when it has them.
    let rpb_path = hifihead_morph::rpb::beside_model(inputs.model_path);
    let regional = if rpb_path.is_file() { Some(hifihead_morph::RegionalBases::load(&rpb_path)?) } else { None };
    let nets = FaceNetworks::open(inputs.store, inputs.fit.losses.id)?;
    let detail_nets = inputs.detail_model.as_deref().map(DetailNetworks::load).transpose()?;
    if detail_nets.is_some() && inputs.texture != TextureMethod::Full {
        warnings.push(format!(
            "--detail-model: unused with --texture {} (it refines the full maps)",
            inputs.texture.name()
        ));
    }
    let t_load = secs(t);

    // 2. select
    let t = Instant::now();
    stage(1, &format!("selecting views from {} frames", capture.len()), progress);
    let sel_opts = SelectOptions { thumbnail_width: inputs.debug.then_some(96), ..Default::default() };
    let selection = select_frames(&capture, &capture.intrinsics, &nets.face_models(), &model, &sel_opts)?;
    let t_select = secs(t);
    warnings.extend(selection.warnings.iter().cloned());
    let mut views = selection.views.clone();
    if let Some(n) = inputs.views {
        if n == 0 {
            return Err(PipelineError::Options("--views must be at least 1".into()));
        }
        views.truncate(n);
    }

    // 3. fit
    let t = Instant::now();
    stage(2, &format!("fitting {} view(s): {} iterations", views.len(), inputs.fit.iterations), progress);
    let total = inputs.fit.iterations;
    let fit =
        hifihead_fit::fit(&model, &views, &capture.intrinsics, nets.descriptor.as_ref(), &inputs.fit, |it, rec| {
            progress(Progress::Step { done: (it + 1).min(total), total });
            if it % 25 == 0 {
                tracing::info!(
                    "optimise: iteration {it}: loss {:.4} (depth MAE {:.2} mm)",
                    rec.total,
                    rec.depth_mae_mm
                );
            }
        })?;
    let t_fit = secs(t);
    warnings.extend(fit.warnings.iter().cloned());

    // 4. texture
    let t = Instant::now();
    let message = match inputs.texture {
        TextureMethod::FitOnly => "texture (fit-only): the model albedo at the fitted coefficients".to_string(),
        m => format!("texture ({}): unwrapping {} view(s)", m.name(), views.len()),
    };
    stage(3, &message, progress);
    let mesh = model.to_trimesh(&fit.vertices);
    let (mut maps, detail_report, guide) = build_texture(
        &model,
        regional.as_ref(),
        &mesh,
        &views,
        &capture.intrinsics,
        &fit,
        inputs.texture,
        detail_nets.as_ref(),
        inputs.skin_tone_prior,
    )?;
    if let (true, Some(g)) = (inputs.debug, guide.as_ref()) {
        // The brows close up (albedo above, normal map below); the maps move into the
        // rig before the other debug pictures are written.
        if let Some(img) = brows::closeup(&maps.albedo, &maps.normal, g, 2) {
            let dbg = dir.join("debug");
            std::fs::create_dir_all(&dbg).map_err(|e| PipelineError::io("debug", &dbg, e))?;
            hifihead_core::io::write_srgb(dbg.join("texture_brows.png"), &img)
                .map_err(PipelineError::write("debug"))?;
        }
    }
    warnings.extend(maps.report.warnings.iter().cloned());
    let t_texture = secs(t);

    // 5. rig
    let t = Instant::now();
    let rig_built = if inputs.rig {
        stage(4, "rigging: head completion, 52 blendshapes, eyes, teeth", progress);
        let photo = views.first().zip(fit.views.first()).map(|(v, vf)| hifihead_rig::Photo {
            image: &v.colour,
            depth: Some(&v.depth),
            camera: &capture.intrinsics,
            camera_from_head: &vf.camera_from_head,
        });
        let rig_opts = hifihead_rig::RigOptions { hair: inputs.hair, ..Default::default() };
        let mut rig = hifihead_rig::build_rig(&model, &fit.vertices, photo, &rig_opts)?;
        // The maps move into the head (nothing after export reads them).
        rig.head.material.base_color_texture =
            Some(std::mem::replace(&mut maps.albedo, hifihead_core::Image::new(0, 0, 3, 0.0)));
        rig.head.material.normal_texture =
            Some(std::mem::replace(&mut maps.normal, hifihead_core::Image::new(0, 0, 3, 0.0)));
        if inputs.hair == hifihead_rig::HairChoice::Auto && rig.report.hair.is_none() {
            warnings.push(
                "hair: the front photo shows no hair on the scalp, so none was grown (--hair STYLE grows one)".into(),
            );
        }
        rig_report = Some(rig.report.clone());
        Some(rig)
    } else {
        None
    };
    let t_rig = secs(t);
    // The debug pictures are timed on their own, not as part of the rig or export.
    let t = Instant::now();
    if let (true, Some(rig)) = (inputs.debug, rig_built.as_ref()) {
        write_rig_debug(dir, rig)?;
    }
    let mut t_debug = secs(t);
    let nodes = match rig_built {
        Some(rig) => rig.into_nodes(),
        None => vec![head_node(&mesh, Some(&maps.albedo), Some(&maps.normal))],
    };

    // 5. export
    let t = Instant::now();
    stage(5, "writing the avatar", progress);
    write_avatar(dir, nodes)?;
    write_json(&dir.join("landmarks3d.json"), &json!(fit.landmarks_3d), "export")?;
    let params = json!({
        "model": model.name,
        "model_cache_key": model.metadata.get("cache_key"),
        "shape_coefficients": fit.shape_coefficients,
        "albedo_coefficients": fit.albedo_coefficients,
        "views": fit.views,
        "frame": "head frame of DESIGN §3 (metres, +Y up, +Z out of the face); camera_from_head maps it to each view's colour camera (OpenCV)",
    });
    write_json(&dir.join("params.json"), &params, "export")?;
    let t_export = secs(t);
    let t = Instant::now();
    if inputs.debug {
        stage(6, "writing the debug pictures", progress);
        write_debug(dir, &model, &selection, &fit, &maps)?;
    }
    t_debug += secs(t);

    let selected: Vec<serde_json::Value> = views
        .iter()
        .map(|v| {
            json!({"frame": v.frame, "group": v.group.name(), "yaw_deg": v.head_pose.yaw_deg,
                   "pitch_deg": v.head_pose.pitch_deg, "blur": v.blur, "inliers": v.inliers})
        })
        .collect();
    let st = &selection.timings;
    let report = json!({
        "capture": inputs.capture,
        "model": {"name": model.name, "path": inputs.model_path, "cache_key": model.metadata.get("cache_key")},
        "timings_s": {
            "load": t_load,
            "landmarks": st.landmarks + st.decode,
            "select": (t_select - st.landmarks - st.decode).max(0.0),
            "initial_fit": fit.timings.initial_fit + fit.timings.views,
            "optimize": fit.timings.optimize,
            "refine": fit.timings.refine,
            "texture": t_texture,
            "rig": t_rig,
            "export": t_export,
            "debug": t_debug,
            "total": secs(t_all),
        },
        "selected_frames": selected,
        "selection": selection.report(),
        "fit": {
            "options": fit.options,
            "views": fit.views.len(),
            "initial_landmark_rms_mm": fit.initial_landmark_rms_mm,
            "initial_landmark_pairs": fit.initial_landmark_pairs,
            "landmark_screens": fit.landmark_screens,
            "refine": fit.refine,
            "identity_evaluations": fit.identity_evaluations,
            "cost_per_iteration_ms": fit.cost_per_iteration,
            "timings_s": fit.timings,
        },
        "optimize": {
            "iterations": fit.curve.len().saturating_sub(1),
            "loss_initial": fit.loss_initial(),
            "loss_final": fit.loss_final(),
            "terms_initial": fit.curve.first(),
            "terms_final": fit.curve.last(),
        },
        "texture": maps.report,
        "detail": detail_report,
        "outputs": ["avatar.obj", "avatar.mtl", "avatar.glb", "albedo.png", "normal.png", "preview.png", "landmarks3d.json", "params.json", "report.html"],
        "rig": rig_report,
        "not_implemented": NOT_IMPLEMENTED,
        "warnings": warnings,
    });
    let mut report = report;
    report["peak_memory_mib"] = json!(crate::report_html::peak_memory_mib());
    write_json(&dir.join("report.json"), &report, "report")?;
    crate::report_html::write_report_html(dir, &report)?;
    let last = fit.curve.last().copied().unwrap_or_default();
    let first = fit.curve.first().copied().unwrap_or_default();
    let refine_text = match &fit.refine {
        Some(r) => format!(
            "refine:  {} face vertices moved (rms {:.2} mm, max {:.2} mm); depth residual (median) {} -> {} mm\n",
            r.free_vertices,
            r.displacement_rms_mm,
            r.displacement_max_mm,
            fmt_list(&r.residual_before_mm),
            fmt_list(&r.residual_after_mm)
        ),
        None => "refine:  off\n".into(),
    };
    let mut text = format!(
        "build written to {dir}\n\
         select:  {} of {} frames: {}\n\
         fit:     losses {}, {} iterations, loss {:.4} -> {:.4}, depth MAE {:.2} -> {:.2} mm ({:.1} ms/iteration)\n\
         {refine_text}\
         texture: {}\n\
         export:  avatar.glb, avatar.obj, albedo.png, normal.png, preview.png, landmarks3d.json, params.json, report.html{}\n\
         total {:.1} s (load {:.1}, select {:.1}, fit {:.1}); details in report.json",
        views.len(),
        capture.len(),
        views.iter().map(|v| format!("{} {}", v.group.name(), v.frame)).collect::<Vec<_>>().join(", "),
        fit.options.losses.names(),
        fit.curve.len().saturating_sub(1),
        first.total,
        last.total,
        first.depth_mae_mm,
        last.depth_mae_mm,
        fit.cost_per_iteration.total_ms,
        texture_summary(&maps, t_texture),
        if inputs.debug { ", debug/" } else { "" },
        t_all.elapsed().as_secs_f64(),
        t_load,
        t_select,
        t_fit,
        dir = dir.display(),
    );
    for w in &warnings {
        text.push_str(&format!("\nwarning: {w}"));
    }
    Ok(BuildReport { json: report, text, fit })
}

/// `debug/rig_expressions.png`: the rigged head, front and three-quarter, in the
/// neutral pose and at weight 1 of jawOpen, both eyeBlinks, both mouthSmiles and
/// browInnerUp (one row each); `debug/rig_seam.png`: the bare completed head from the
/// side and back, where the completion seam runs.
fn write_rig_debug(dir: &Path, rig: &hifihead_rig::Rig) -> Result<()> {
    let dbg = dir.join("debug");
    std::fs::create_dir_all(&dbg).map_err(|e| PipelineError::io("debug", &dbg, e))?;
    let poses: [&[&str]; 5] = [
        &[],
        &["jawOpen"],
        &["eyeBlinkLeft", "eyeBlinkRight"],
        &["mouthSmileLeft", "mouthSmileRight"],
        &["browInnerUp"],
    ];
    let mut tiles = Vec::new();
    for names in poses {
        let nodes: Vec<hifihead_export::Node> = rig
            .node_refs()
            .map(|n| {
                let w: Vec<f32> =
                    n.morph_targets.iter().map(|t| if names.contains(&t.name.as_str()) { 1.0 } else { 0.0 }).collect();
                crate::animate::posed(n, &w)
            })
            .collect();
        tiles.push(crate::avatar::preview_sheet(&nodes, &[0.0, 35.0], 256)?);
    }
    let sheet = hifihead_render::preview::contact_sheet(&tiles, tiles.len(), [0.18, 0.19, 0.21]);
    hifihead_core::io::write_srgb(dbg.join("rig_expressions.png"), &sheet).map_err(PipelineError::write("debug"))?;
    // The completion seam (face A meets the completed head around the temples, in front
    // of the ears and under the jaw): the bare head, untextured, from the side and back.
    let mut bare = rig.head.clone();
    bare.material =
        hifihead_export::Material { base_color_factor: [0.7, 0.7, 0.7, 1.0], roughness: 0.4, ..Default::default() };
    bare.morph_targets.clear();
    let seam = crate::avatar::preview_sheet(&[bare], &[50.0, 90.0, 140.0], 320)?;
    hifihead_core::io::write_srgb(dbg.join("rig_seam.png"), &seam).map_err(PipelineError::write("debug"))
}

/// Where the fitted brows lie in the UV layout: the front photo's detected brow
/// landmarks cast onto the fitted mesh, unless they stray more than 12 mm from the
/// model's embedding (a bad detection); else the embedding.
fn brow_guide(
    model: &MorphableModel,
    mesh: &hifihead_core::TriMesh,
    views: &[hifihead_capture::select::SelectedView],
    camera: &hifihead_core::Camera,
    fit: &FitResult,
) -> Option<brows::BrowGuide> {
    let points: Vec<([u32; 3], [f32; 3])> = model.landmarks.points.iter().map(|p| (p.vertices, p.weights)).collect();
    let from_model = brows::guide_from_surface_points(mesh, &points);
    let from_photo = views
        .iter()
        .zip(&fit.views)
        .find(|(sv, _)| sv.group == hifihead_capture::select::Group::Front)
        .and_then(|(sv, vf)| brows::guide_from_view(mesh, camera, &vf.camera_from_head, &sv.landmarks_2d));
    match (from_photo, from_model) {
        (Some(p), Some(m)) => {
            let mut worst_mm = 0.0f32;
            for (bp, bm) in p.brows.iter().zip(&m.brows) {
                for (a, b) in bp.points.iter().zip(&bm.points) {
                    let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() / bm.uv_per_mm.max(1e-9);
                    worst_mm = worst_mm.max(d);
                }
            }
            Some(if worst_mm <= 12.0 { p } else { m })
        }
        (p, m) => p.or(m),
    }
}

/// What the paper describes and `build` (and the demo) do not do yet: `report.json`'s
/// `not_implemented`.
pub const NOT_IMPLEMENTED: &[&str] = &[
    "texture: no trained detail network ships (§6.3: the detail is procedural unless --detail-model gives a `hifihead train-detail` checkpoint)",
];

/// Step 4: the albedo and normal maps of `mesh` (the fitted head) from the selected
/// views and the fit's per-view pose and light; with trained detail networks, those
/// refine the `full` maps in place of the procedural layer. Also the `detail` section
/// of the report.
fn build_texture(
    model: &MorphableModel,
    regional: Option<&hifihead_morph::RegionalBases>,
    mesh: &hifihead_core::TriMesh,
    views: &[hifihead_capture::select::SelectedView],
    camera: &hifihead_core::Camera,
    fit: &FitResult,
    method: TextureMethod,
    detail_nets: Option<&DetailNetworks>,
    tone_prior: bool,
) -> Result<(TextureMaps, serde_json::Value, Option<brows::BrowGuide>)> {
    let albedo_coeffs: Vec<f32> = fit.albedo_coefficients.iter().map(|&a| a as f32).collect();
    let mut model_albedo = model.albedo.as_ref().map(|a| a.linear_image(&albedo_coeffs));
    let n = model.vertex_count();
    let region = |name: &str| model.regions.get(name).map(|m| m.weights.clone()).filter(|w| w.len() == n);
    let face = region(hifihead_morph::model::region::FACE).unwrap_or_else(|| vec![1.0; n]);
    // The light–albedo scale the photos cannot fix, from the skin's chromaticity
    // (`texture::tone`): the albedo goes up by it, the light down.
    let tone = match (&model.albedo, tone_prior) {
        (Some(a), true) => {
            let size = a.size as usize;
            let uv =
                hifihead_render::uv::rasterize_uv(mesh, size, size, &hifihead_render::uv::UvOptions { dilate_px: 0 })?;
            let fw = hifihead_texture::unwrap::texel_weights(mesh, &uv, &face);
            // About 1000 face texels, evenly spread: the face's mean colour, not its map.
            let face_texels: Vec<(u32, f32)> =
                fw.data().iter().enumerate().filter(|(_, &w)| w > 0.5).map(|(k, &w)| (k as u32, w)).collect();
            let step = (face_texels.len() / 1000).max(1);
            let texels: Vec<(u32, f32)> = face_texels.into_iter().step_by(step).collect();
            hifihead_texture::tone::skin_tone_scale(a, &texels, &albedo_coeffs, 256, 0x70E5)
        }
        _ => None,
    };
    let tone_scale = tone.map_or(1.0, |t| t.scale);
    if let (Some(img), true) = (model_albedo.as_mut(), tone_scale != 1.0) {
        img.data_mut().iter_mut().for_each(|v| *v = (*v * tone_scale).min(1.0));
    }
    // Which photo pixels are the face's skin: inside the landmark hull (brows, lids,
    // lips) or skin-coloured outside it, less the eye openings; hair over the forehead
    // is neither. The fit's own data mask, at the frame's size.
    let masks: Vec<Option<Image<u8>>> = views
        .iter()
        .map(|sv| {
            (sv.face_mask.dims() == sv.colour.dims()).then(|| {
                let on = Image::new(sv.colour.width(), sv.colour.height(), 1, 1u8);
                let mut m = hifihead_fit::views::data_mask(&sv.colour, &on, &sv.face_mask, &sv.landmarks_2d);
                // The eye openings show the eyeball, not skin (1.5 px: the lash line).
                hifihead_texture::unwrap::clear_eye_openings(&mut m, &sv.landmarks_2d, 1.5);
                m
            })
        })
        .collect();
    let mut inputs_views = Vec::new();
    for ((sv, vf), mask) in views.iter().zip(&fit.views).zip(&masks) {
        if sv.frame != vf.frame || vf.sh.len() != 27 {
            return Err(PipelineError::Options(format!(
                "texture: the fit's view of frame {} does not match the selected frame {}",
                vf.frame, sv.frame
            )));
        }
        let mut sh = [0.0f64; 27];
        sh.copy_from_slice(&vf.sh);
        sh.iter_mut().for_each(|v| *v /= tone_scale as f64);
        inputs_views.push(ViewInput {
            name: sv.group.name(),
            colour: &sv.colour,
            camera: *camera,
            camera_from_head: vf.camera_from_head,
            sh,
            mask: mask.as_ref(),
        });
    }
    let eyes = region(hifihead_morph::model::region::EYES);
    let mouth = region(hifihead_morph::model::region::MOUTH);
    let inputs = hifihead_texture::TextureInputs {
        mesh,
        views: &inputs_views,
        face: &face,
        eyes: eyes.as_deref(),
        mouth: mouth.as_deref(),
        model_albedo: model_albedo.as_ref(),
        regional,
    };
    let networks = detail_nets.filter(|_| method == TextureMethod::Full);
    let guide = brow_guide(model, mesh, views, camera, fit);
    let detail = DetailOptions { procedural: networks.is_none(), brows: guide, ..Default::default() };
    let mut maps = hifihead_texture::build_maps(&inputs, &TextureOptions { method, detail, ..Default::default() })?;
    if model.regions.get(hifihead_morph::model::region::FACE).is_none() {
        maps.report.warnings.push("the model has no face region: every texel may take photo colour".into());
    }
    maps.report.skin_tone = tone;
    if let Some(t) =
        tone.filter(|t| t.scale <= hifihead_texture::tone::MIN_SCALE || t.scale >= hifihead_texture::tone::MAX_SCALE)
    {
        maps.report.warnings.push(format!(
            "skin tone prior: the albedo's chromaticity asks for ×{:.2} lightness, at the limit (a tinted light or white balance?); --no-skin-tone-prior keeps the fit's",
            t.scale
        ));
    }
    let detail_report = match networks {
        Some(nets) => {
            let t = Instant::now();
            // Only the tiles where the layout has texels run (a 256² coverage map is
            // enough to find them; dilated so no island's edge is cut).
            let used =
                hifihead_render::uv::rasterize_uv(mesh, 256, 256, &hifihead_render::uv::UvOptions { dilate_px: 3 })?
                    .mask();
            let refined = nets.refine(&maps.albedo, &maps.normal, Some(&used), &RefineOptions::default())?;
            maps.albedo = refined.albedo;
            maps.normal = refined.normal;
            maps.report.normal_map = "refined by the trained detail networks (--detail-model; paper §6.3)";
            let ms = (t.elapsed().as_secs_f64() * 1e4).round() / 10.0;
            maps.report.timings.detail_ms += ms;
            maps.report.timings.total_ms += ms;
            json!({
                "layer": "networks",
                "checkpoint": nets.path.as_ref().map(|p| p.display().to_string()),
                "trained_steps": nets.steps,
                "dataset": nets.dataset,
                "tiles_run": refined.tiles_run,
                "tiles": refined.tiles,
                "ms": ms,
            })
        }
        None if method == TextureMethod::Full => json!({
            "layer": "procedural",
            "brows": guide.map(|g| json!({"source": g.source, "texels_per_mm": g.brows.map(|b| b.uv_per_mm * maps.albedo.width() as f32)})),
        }),
        None => json!({ "layer": "none" }),
    };
    Ok((maps, detail_report, guide))
}

fn texture_summary(maps: &TextureMaps, seconds: f64) -> String {
    let r = &maps.report;
    let cov = r.views.iter().map(|v| format!("{} {:.0}%", v.name, 100.0 * v.coverage)).collect::<Vec<_>>().join(", ");
    match r.mean_confidence {
        Some(c) => format!(
            "{}, {}² maps from a {}² unwrap (face coverage {cov}; observed {:.0}%, mean confidence {c:.2}), {seconds:.2} s",
            r.method.name(),
            r.output_size,
            r.unwrap_size.unwrap_or(0),
            100.0 * r.observed_fraction.unwrap_or(0.0)
        ),
        None => format!("{}, {}² maps, {seconds:.2} s", r.method.name(), r.output_size),
    }
}

fn fmt_list(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:.2}")).collect::<Vec<_>>().join("/")
}

fn write_debug(
    dir: &Path,
    model: &MorphableModel,
    selection: &hifihead_capture::select::Selection,
    fit: &FitResult,
    maps: &TextureMaps,
) -> Result<()> {
    let dbg = dir.join("debug");
    std::fs::create_dir_all(&dbg).map_err(|e| PipelineError::io("debug", &dbg, e))?;
    if let Some(img) = sheet::contact_sheet(selection) {
        hifihead_core::io::write_u8(dbg.join("select_sheet.png"), &img).map_err(PipelineError::write("debug"))?;
    }
    for (v, vf) in fit.fit_views.iter().zip(&fit.views) {
        let panel =
            hifihead_fit::debug::view_panel(model, &fit.vertices, &fit.vertex_albedo, v, &vf.camera_from_head, &vf.sh)?;
        hifihead_core::io::write_u8(dbg.join(format!("view_{}.png", v.group.name())), &panel)
            .map_err(PipelineError::write("debug"))?;
    }
    if let Some(u) = &maps.unwrap {
        hifihead_core::io::write_srgb(dbg.join("texture_unwrap.png"), u).map_err(PipelineError::write("debug"))?;
    }
    if let Some(c) = &maps.confidence {
        let grey = c.map(|v| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8);
        hifihead_core::io::write_u8(dbg.join("texture_confidence.png"), &grey)
            .map_err(PipelineError::write("debug"))?;
    }
    let plot = hifihead_fit::debug::loss_plot(&fit.curve);
    hifihead_core::io::write_u8(dbg.join("loss_curves.png"), &plot).map_err(PipelineError::write("debug"))?;
    write_json(&dbg.join("loss_curves.json"), &serde_json::to_value(&fit.curve)?, "debug")?;
    Ok(())
}
