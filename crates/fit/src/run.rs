//! [`fit`]: the geometry stage from a selection to a fitted, refined head.

use std::time::Instant;

use hifihead_capture::select::{Group, SelectedView};
use hifihead_core::{Camera, Pose};
use hifihead_face::descriptor::FaceDescriptor;
use hifihead_morph::MorphableModel;
use serde::Serialize;

use crate::initial::initial_fit;
use crate::optimize::{
    estimate_light, face_triangles, initial_albedo, optimize, FitState, IterationCost, LossRecord, VertexAlbedo,
};
use crate::refine::{refine_depth, RefineOptions, RefineReport};
use crate::views::FitView;
use crate::{FitError, FitOptions, Refine, Result};

/// One view's fitted parameters.
#[derive(Clone, Debug, Serialize)]
pub struct ViewFit {
    pub frame: usize,
    pub group: Group,
    /// `camera_from_head` of the colour camera of the whole frame (after refinement).
    pub camera_from_head: Pose,
    /// 27 SH coefficients, camera frame, channel-major.
    pub sh: Vec<f64>,
}

/// Seconds per step.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct FitTimings {
    pub views: f64,
    pub initial_fit: f64,
    pub optimize: f64,
    pub refine: f64,
    pub total: f64,
}

/// The outcome of [`fit`].
#[derive(Clone, Debug, Serialize)]
pub struct FitResult {
    /// The final head (model topology, head frame, metres).
    #[serde(skip)]
    pub vertices: Vec<[f32; 3]>,
    /// The model-only head (before refinement).
    #[serde(skip)]
    pub model_vertices: Vec<[f32; 3]>,
    /// Linear per-vertex albedo of the fitted coefficients.
    #[serde(skip)]
    pub vertex_albedo: Vec<[f32; 3]>,
    /// The result's 68 landmarks in the head frame (frontal jaw points).
    pub landmarks_3d: Vec<[f64; 3]>,
    pub shape_coefficients: Vec<f64>,
    pub albedo_coefficients: Vec<f64>,
    pub views: Vec<ViewFit>,
    pub options: FitOptions,
    /// The initial fit's landmark RMS (mm) and pairs, when it ran.
    pub initial_landmark_rms_mm: Option<f64>,
    pub initial_landmark_pairs: Option<usize>,
    pub curve: Vec<LossRecord>,
    pub cost_per_iteration: IterationCost,
    pub identity_evaluations: usize,
    pub refine: Option<RefineReport>,
    /// Per view (front first): what the landmark screening kept.
    pub landmark_screens: Vec<crate::views::LandmarkScreen>,
    pub warnings: Vec<String>,
    pub timings: FitTimings,
    /// The cropped views (for the debug pictures).
    #[serde(skip)]
    pub fit_views: Vec<FitView>,
}

impl FitResult {
    pub fn loss_initial(&self) -> f64 {
        self.curve.first().map_or(f64::NAN, |r| r.total)
    }
    pub fn loss_final(&self) -> f64 {
        self.curve.last().map_or(f64::NAN, |r| r.total)
    }
}

/// Fits `model` to the selected views (front first), with the colour `camera` of the
/// capture. `descriptor` is needed for the identity term (without it the term is off
/// and a warning says so). `progress(iteration, record)` is called every iteration.
pub fn fit(
    model: &MorphableModel,
    selected: &[SelectedView],
    camera: &Camera,
    descriptor: Option<&FaceDescriptor>,
    opts: &FitOptions,
    progress: impl FnMut(usize, &LossRecord),
) -> Result<FitResult> {
    let t_all = Instant::now();
    let mut timings = FitTimings::default();
    let mut warnings = Vec::new();
    if selected.is_empty() {
        return Err(FitError::Input("no view was selected".into()));
    }
    if model.landmarks.points.len() != 68 {
        return Err(FitError::Model { model: model.name.clone(), detail: "has no 68-point landmark embedding".into() });
    }
    if model.regions.get("face").is_none() {
        warnings.push(format!("the model {} has no face region: every triangle takes part in the losses", model.name));
    }
    let t = Instant::now();
    let mut views = Vec::new();
    for v in selected {
        let fv = FitView::new(v, camera, opts.render_size)?;
        let valid = fv.valid_depth();
        if valid < 500 {
            warnings.push(format!(
                "{} view (frame {}): only {valid} crop pixels with depth: its depth term is weak",
                v.group.name(),
                v.frame
            ));
        }
        views.push(fv);
    }
    timings.views = t.elapsed().as_secs_f64();
    let k = opts.shape_components.unwrap_or(usize::MAX).min(model.shape_components());
    let valb = VertexAlbedo::from_model(model);
    if valb.is_none() && opts.losses.rgb {
        warnings.push("the model has no albedo basis with UVs: the RGB term fits light only on a grey albedo".into());
    }
    let mut opts = opts.clone();
    if opts.losses.id && descriptor.is_none() {
        warnings.push("no face descriptor: the identity loss is off".into());
        opts.losses.id = false;
    }
    let total_depth: usize = views.iter().map(|v| v.valid_depth()).sum();
    // Landmark screening: each view's detected points against the mean head at the
    // selection's pose refined by depth ICP (which does not need the landmarks).
    let face_tri = face_triangles(model);
    let mean_shape = model.mean.to_vec();
    let mut screens = Vec::with_capacity(views.len());
    for v in views.iter_mut() {
        let mut pose = v.initial_pose;
        if v.valid_depth() >= 500 {
            pose = crate::refine::icp_view(model, &mean_shape, v, pose, &face_tri, 6)?;
        }
        let s = v.screen_landmarks(model, &mean_shape, &pose);
        if s.dropped_view {
            warnings.push(format!(
                "{} view (frame {}): the detected landmarks disagree with the head's pose from depth (median {:.0} mm off): the view is fitted without landmarks",
                v.group.name(),
                v.frame,
                s.median_inner_error_mm
            ));
        }
        screens.push(s);
    }
    if total_depth < 500 && opts.refine == Refine::Depth {
        warnings.push("no usable depth in the selected views: the depth refinement is skipped".into());
        opts.refine = Refine::None;
    }

    // Initial fit.
    let t = Instant::now();
    let (mut shape, mut poses, mut init_rms, mut init_pairs) =
        (vec![0.0f64; k], views.iter().map(|v| v.initial_pose).collect::<Vec<_>>(), None, None);
    if opts.initial_fit {
        match initial_fit(model, &views, k, opts.initial_landmark_noise_mm, 4) {
            Ok(init) => {
                shape = init.shape;
                poses = init.poses;
                init_rms = Some(init.rms_mm);
                init_pairs = Some(init.pairs);
            }
            Err(FitError::Input(msg)) => warnings.push(format!("{msg}: starting from the mean shape")),
            Err(e) => return Err(e),
        }
    }
    let coeffs: Vec<f32> = shape.iter().map(|&a| a as f32).collect();
    let shape0 = model.shape(&coeffs);
    if opts.initial_depth_icp && total_depth >= 500 {
        for (vi, v) in views.iter().enumerate() {
            if v.valid_depth() >= 500 {
                poses[vi] = crate::refine::icp_view(model, &shape0, v, poses[vi], &face_tri, 6)?;
            }
        }
    }
    let ka = valb.as_ref().map_or(0, |a| a.k);
    let (albedo0, _) = match &valb {
        Some(a) => a.eval(&vec![0.0; ka]),
        None => (vec![[0.7, 0.55, 0.5]; model.vertex_count()], Vec::new()),
    };
    let mut sh: Vec<Vec<f64>> = Vec::new();
    for (vi, v) in views.iter().enumerate() {
        sh.push(estimate_light(model, &shape0, &albedo0, &face_tri, v, &poses[vi], opts.grey_light)?);
    }
    let mut albedo = vec![0.0f64; ka];
    if let (Some(a), true) = (&valb, opts.initial_fit && (opts.losses.rgb || opts.losses.id)) {
        albedo = initial_albedo(model, a, &shape0, &views, &poses, &sh)?;
        let (alb1, _) = a.eval(&albedo);
        for (vi, v) in views.iter().enumerate() {
            sh[vi] = estimate_light(model, &shape0, &alb1, &face_tri, v, &poses[vi], opts.grey_light)?;
        }
    }
    timings.initial_fit = t.elapsed().as_secs_f64();

    // Optimisation.
    let t = Instant::now();
    let init = FitState { shape, albedo, sh, poses };
    let out = optimize(model, &views, valb.as_ref(), descriptor, init, &opts, progress)?;
    timings.optimize = t.elapsed().as_secs_f64();
    let state = out.state;
    let model_vertices = model.shape(&state.shape_f32());
    let vertex_albedo = match &valb {
        Some(a) => a.eval(&state.albedo).0,
        None => vec![[0.7, 0.55, 0.5]; model.vertex_count()],
    };

    // Refinement.
    let t = Instant::now();
    let (vertices, final_poses, refine_report) = match opts.refine {
        Refine::None => (model_vertices.clone(), state.poses.clone(), None),
        Refine::Depth => {
            let r = refine_depth(
                model,
                &model_vertices,
                &views,
                &state.poses,
                &face_tri,
                &RefineOptions {
                    rounds: opts.refine_rounds,
                    smoothness: opts.refine_smoothness,
                    max_residual_mm: opts.refine_max_residual_mm,
                    icp_iterations: 4,
                    whole_front: opts.refine_whole_front,
                    eye_data: opts.refine_eye_data,
                },
            )?;
            (r.vertices, r.poses, Some(r.report))
        }
    };
    timings.refine = t.elapsed().as_secs_f64();
    if vertices.iter().flatten().any(|v| !v.is_finite()) {
        return Err(FitError::Diverged { step: "refinement", detail: "non-finite vertex".into() });
    }
    let landmarks_3d =
        model.landmarks_3d(&vertices, None).iter().map(|p| [p[0] as f64, p[1] as f64, p[2] as f64]).collect();
    let view_fits = views
        .iter()
        .zip(&final_poses)
        .zip(&state.sh)
        .map(|((v, p), s)| ViewFit { frame: v.frame, group: v.group, camera_from_head: *p, sh: s.clone() })
        .collect();
    timings.total = t_all.elapsed().as_secs_f64();
    Ok(FitResult {
        vertices,
        model_vertices,
        vertex_albedo,
        landmarks_3d,
        shape_coefficients: state.shape,
        albedo_coefficients: state.albedo,
        views: view_fits,
        options: opts,
        initial_landmark_rms_mm: init_rms,
        initial_landmark_pairs: init_pairs,
        curve: out.curve,
        cost_per_iteration: out.cost,
        identity_evaluations: out.identity_evaluations,
        refine: refine_report,
        landmark_screens: screens,
        warnings,
        timings,
        fit_views: views,
    })
}
