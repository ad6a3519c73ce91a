//! # hifihead-fit
//!
//! The geometry stage of DESIGN §1: the selected RGB-D views of a capture become one
//! person's head in the model's topology.
//!
//! 1. [`views`] — each selected view cropped around the face and resampled to the
//!    optimisation's render size (the paper renders 300×300): colour, filtered depth,
//!    the landmark mask, the 2D landmarks, the camera of the crop.
//! 2. [`initial`] — the initial fit of paper §5.1: per-view rigid pose (weighted Kabsch
//!    on the depth-lifted 3D landmarks, the jaw contour sliding with the pose)
//!    alternating with a ridge regression of the shape coefficients on the same
//!    landmarks; SH light by linear least squares on the shading of the mean albedo
//!    (grey by default: one set of 9 coefficients for the three channels);
//!    albedo coefficients by a ridge regression on the delit per-vertex colours.
//! 3. [`optimize`] — paper §5.2: Adam over shared shape and albedo coefficients and
//!    per-view SH light and pose, through the differentiable renderer, with the RGB
//!    (ℓ2,1), truncated depth, identity (dlib ResNet descriptor), weighted landmark and
//!    coefficient-prior losses ([`LossWeights`] says what each weight means in our units).
//! 4. [`refine`] — past the model: per-view rigid ICP of the filtered depth on the
//!    fitted mesh, then a per-vertex displacement along the normal on the face region,
//!    fitted to the depth of all views with a membrane (graph-Laplacian) prior, so noise
//!    and holes do not become bumps.
//! 5. [`debug`] — overlays (render over photo), depth-residual heat-maps, loss curves.
//!
//! [`fit`] runs them in order ([`FitOptions`] switches each one for the ablations of
//! issue 10 and paper §8.2).

#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod adam;
pub mod basis;
pub mod debug;
pub mod initial;
pub mod landmarks;
pub mod optimize;
pub mod refine;
pub mod views;

mod run;

pub use run::{fit, FitResult, FitTimings, ViewFit};

use serde::{Deserialize, Serialize};

/// An error of the geometry stage; the message starts with the step.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// The selection handed over nothing that can be fitted (no view, no landmarks).
    #[error("fit: {0}")]
    Input(String),
    /// The model lacks what the fit needs (landmarks, a face region, components).
    #[error("fit: the model {model}: {detail}")]
    Model { model: String, detail: String },
    /// The renderer refused a view.
    #[error("fit: rendering: {0}")]
    Render(#[from] hifihead_render::RenderError),
    /// The face descriptor (identity loss) failed.
    #[error("fit: identity loss: {0}")]
    Face(#[from] hifihead_face::FaceError),
    /// The optimisation produced a non-finite value (the last finite state is not kept).
    #[error("fit: {step} diverged: {detail}")]
    Diverged { step: &'static str, detail: String },
}

pub type Result<T> = std::result::Result<T, FitError>;

/// Which loss terms of paper §5.2 take part (`hifihead build --losses rgb,dep,id,lan,reg`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Losses {
    pub rgb: bool,
    pub dep: bool,
    pub id: bool,
    pub lan: bool,
    pub reg: bool,
}

impl Default for Losses {
    fn default() -> Self {
        Losses { rgb: true, dep: true, id: true, lan: true, reg: true }
    }
}

impl Losses {
    /// Parses a comma-separated subset of `rgb, dep, id, lan, reg` (`all` for every one).
    pub fn parse(s: &str) -> std::result::Result<Self, String> {
        let mut l = Losses { rgb: false, dep: false, id: false, lan: false, reg: false };
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            match part {
                "rgb" => l.rgb = true,
                "dep" | "depth" => l.dep = true,
                "id" => l.id = true,
                "lan" | "landmarks" => l.lan = true,
                "reg" => l.reg = true,
                "all" => l = Losses::default(),
                other => return Err(format!("unknown loss {other:?} (use rgb, dep, id, lan, reg)")),
            }
        }
        if !(l.rgb || l.dep || l.id || l.lan) {
            return Err(format!("--losses {s:?} has no data term (rgb, dep, id or lan)"));
        }
        Ok(l)
    }

    /// The comma-separated names of the terms that are on.
    pub fn names(&self) -> String {
        let mut v = Vec::new();
        for (on, name) in [(self.rgb, "rgb"), (self.dep, "dep"), (self.id, "id"), (self.lan, "lan"), (self.reg, "reg")]
        {
            if on {
                v.push(name);
            }
        }
        v.join(",")
    }
}

/// The weights of the loss terms, in our units (the paper's are for its own units;
/// DESIGN §12 lists them). Each term is a mean, so a weight is what one unit of that
/// mean is worth against the others:
///
/// * `rgb` — mean over face pixels of ‖Î − I‖₂ (linear RGB in [0, 1], the paper's ℓ2,1);
/// * `dep` — mean over face pixels with valid depth of min((ẑ − z)², τ²) in **mm²**;
/// * `id` — ‖ψ(I) − ψ(Î)‖² of the 128-D descriptors (dlib: same person below 0.36);
/// * `lan` — Σ w_l ‖π(X_l) − x_l‖² / Σ w_l in **pixels² of the 300×300 crop**, w = 50 on
///   nose, eyes and mouth, 1 on jaw and brows (the paper's weights, DESIGN §3);
/// * `shape`, `albedo` — Σ α_k² and Σ β_k² with coefficients in units of σ (the
///   prior), times `reg` when the regulariser is on.
///
/// The paper's ratio ω_dep : ω_lan = 100 : 1 is for depth in its own units; ours
/// keeps depth the dominant geometric term: one mm² of mean depth residual is worth
/// 10 px² of mean landmark residual (landmarks fix pose and the jaw, not the surface).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossWeights {
    pub rgb: f64,
    pub dep: f64,
    pub id: f64,
    pub lan: f64,
    pub reg: f64,
    pub shape: f64,
    pub albedo: f64,
    /// Depth truncation τ (mm).
    pub depth_truncation_mm: f64,
    /// The scale `c` (pixels of the 300×300 crop) of the Cauchy kernel on each
    /// landmark's squared residual ([`landmarks::landmark_term`]); 0 is the paper's
    /// plain squared distance. 5 px is about twice dlib's noise: a landmark that
    /// agrees pulls as with the plain loss, a misplaced feature 10–20 px off far less.
    #[serde(default)]
    pub lan_cauchy_px: f64,
}

impl Default for LossWeights {
    fn default() -> Self {
        LossWeights {
            rgb: 10.0,
            dep: 1.0,
            id: 1.0,
            lan: 0.1,
            reg: 1.0,
            shape: 2e-3,
            albedo: 1e-3,
            depth_truncation_mm: 10.0,
            lan_cauchy_px: 5.0,
        }
    }
}

/// The refinement past the model (`--refine none|depth`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Refine {
    None,
    Depth,
}

impl Refine {
    pub fn parse(s: &str) -> std::result::Result<Self, String> {
        match s {
            "none" => Ok(Refine::None),
            "depth" => Ok(Refine::Depth),
            other => Err(format!("--refine {other:?}: use none or depth")),
        }
    }
}

/// Options of [`fit`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitOptions {
    pub losses: Losses,
    pub weights: LossWeights,
    /// Run the initial fit of §5.1 (off: start from the mean face and the selection's poses).
    pub initial_fit: bool,
    pub refine: Refine,
    /// Adam iterations (the paper: 150).
    pub iterations: usize,
    /// Adam learning rate (the paper: 0.05), decayed by `lr_decay` every `lr_decay_every`.
    pub learning_rate: f64,
    pub lr_decay: f64,
    pub lr_decay_every: usize,
    /// Side of the square render during optimisation (the paper: 300).
    pub render_size: usize,
    /// Iterations rendered at half resolution before the full `render_size`
    /// (coarse to fine; 0 = always full).
    pub coarse_iterations: usize,
    /// Evaluate the identity loss every this many iterations (its gradient is reused
    /// in between): the descriptor is the expensive term.
    pub id_every: usize,
    /// Shape components used (None: all of the model's).
    pub shape_components: Option<usize>,
    /// Ridge weight of the initial fit's shape regression: landmark noise (mm) whose
    /// square divides the data term, against the unit-σ prior.
    pub initial_landmark_noise_mm: f64,
    /// Refinement: membrane weight against one view's data term per vertex.
    pub refine_smoothness: f64,
    /// Refinement: rounds of (correspondences, solve).
    pub refine_rounds: usize,
    /// Refinement: residuals beyond this are outliers (mm).
    pub refine_max_residual_mm: f64,
    /// Refinement: move every vertex outside the model's `back_head` region (ears,
    /// sides, neck), not only the `face` region.
    pub refine_whole_front: bool,
    /// Refinement: treat the model's `eyes` region like the rest of the face (off: only
    /// residuals within 2.5 mm count there, as a real sensor sees the eyeball and
    /// lashes, not the lid rolling into the socket).
    pub refine_eye_data: bool,
    /// After the initial fit, re-register each view rigidly on its depth (point-to-plane
    /// ICP on the initial shape): the landmark Kabsch carries the detector's bias.
    pub initial_depth_icp: bool,
    /// Grey light: the three colour channels share each view's 9 SH coefficients
    /// (the camera white-balances, so the skin's colour is the albedo's). Coloured
    /// SH light (27 free coefficients) can explain a skin tone the albedo prior
    /// resists by a tinted light instead; measured on synthetic captures whose light
    /// has a ±8 % tint, grey light raises the fitted albedo's PSNR by 0.1–2.9 dB and
    /// leaves the geometry unchanged.
    pub grey_light: bool,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            losses: Losses::default(),
            weights: LossWeights::default(),
            initial_fit: true,
            refine: Refine::Depth,
            iterations: 150,
            learning_rate: 0.05,
            lr_decay: 0.9,
            lr_decay_every: 10,
            render_size: 300,
            coarse_iterations: 100,
            id_every: 25,
            shape_components: None,
            initial_landmark_noise_mm: 3.0,
            refine_smoothness: 0.5,
            refine_rounds: 4,
            refine_max_residual_mm: 10.0,
            refine_whole_front: false,
            refine_eye_data: false,
            initial_depth_icp: true,
            grey_light: true,
        }
    }
}

/// The landmark weight of paper §5.2: 50 on nose, eyes and mouth (27–67), 1 on the
/// jaw contour and the brows (0–26).
pub fn landmark_weight(l: usize) -> f64 {
    if l >= 27 {
        50.0
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn losses_parse() {
        let l = Losses::parse("dep,lan").unwrap();
        assert!(l.dep && l.lan && !l.rgb && !l.id && !l.reg);
        assert_eq!(l.names(), "dep,lan");
        assert_eq!(Losses::parse("all").unwrap(), Losses::default());
        assert!(Losses::parse("reg").is_err());
        assert!(Losses::parse("rgb,foo").is_err());
        assert_eq!(Refine::parse("none").unwrap(), Refine::None);
        assert!(Refine::parse("x").is_err());
    }
}
