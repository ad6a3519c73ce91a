//! The initial fit of paper §5.1, geometry part: per-view rigid poses and the shape
//! coefficients from the depth-lifted 3D landmarks of the selected views.
//!
//! Alternates, `rounds` times:
//! 1. for each view, the rigid `camera_from_head` by Kabsch between the model's inner
//!    landmarks (17–67) on the current shape and the view's lifted landmarks (camera
//!    frame), refitted without the pairs beyond 2.5× the median distance;
//! 2. one ridge regression of the shape coefficients (units of σ) over all views:
//!    `min Σ_v Σ_l w_l ‖R_v (μ_l + U_l diag(σ) α) + t_v − y_vl‖² / s² + ‖α‖²`, with
//!    `s` the landmark noise (`FitOptions::initial_landmark_noise_mm`), w = 1 on the
//!    inner points and 0.1 on the jaw contour (whose points slide to the silhouette of
//!    each view's pose: the model's `landmark_points`), pairs farther than 12 mm
//!    after the first round dropped.

use hifihead_capture::select::kabsch;
use hifihead_core::Pose;
use hifihead_morph::MorphableModel;
use nalgebra::{DMatrix, DVector};

use crate::views::FitView;
use crate::{FitError, Result};

/// The outcome of [`initial_fit`].
#[derive(Clone, Debug)]
pub struct InitialFit {
    /// Shape coefficients in units of σ (length = the components used).
    pub shape: Vec<f64>,
    /// `camera_from_head` per view.
    pub poses: Vec<Pose>,
    /// RMS 3D distance of the landmark pairs used in the last round (mm).
    pub rms_mm: f64,
    /// Landmark pairs used in the last round.
    pub pairs: usize,
}

fn is_finite3(p: &[f64; 3]) -> bool {
    p.iter().all(|v| v.is_finite())
}

/// Runs the initial fit with `k` shape components.
pub fn initial_fit(
    model: &MorphableModel,
    views: &[FitView],
    k: usize,
    noise_mm: f64,
    rounds: usize,
) -> Result<InitialFit> {
    let k = k.min(model.shape_components());
    let mut alpha = vec![0.0f64; k];
    let mut poses: Vec<Pose> = views.iter().map(|v| v.initial_pose).collect();
    let s2 = (noise_mm * 1e-3).powi(2);
    let mut rms_mm = f64::NAN;
    let mut pairs = 0;
    for round in 0..rounds.max(1) {
        let coeffs: Vec<f32> = alpha.iter().map(|&a| a as f32).collect();
        let shape = model.shape(&coeffs);
        // 1. Rigid pose per view.
        for (vi, view) in views.iter().enumerate() {
            let lm = model.landmarks_3d(&shape, Some(&poses[vi]));
            let (mut a, mut b) = (Vec::new(), Vec::new());
            for l in 17..68.min(lm.len()).min(view.landmarks_3d.len()) {
                let y = view.landmarks_3d[l];
                if is_finite3(&y) {
                    a.push([lm[l][0] as f64, lm[l][1] as f64, lm[l][2] as f64]);
                    b.push(y);
                }
            }
            if a.len() < 6 {
                continue;
            }
            let Some(first) = kabsch(&a, &b) else { continue };
            let d: Vec<f64> = a.iter().zip(&b).map(|(p, q)| dist(&first.transform_point(*p), q)).collect();
            let mut sorted = d.clone();
            sorted.sort_by(f64::total_cmp);
            let cut = 2.5 * sorted[sorted.len() / 2].max(1e-3);
            let (a2, b2): (Vec<[f64; 3]>, Vec<[f64; 3]>) =
                a.iter().zip(&b).zip(&d).filter(|(_, &di)| di <= cut).map(|((p, q), _)| (*p, *q)).unzip();
            poses[vi] = if a2.len() >= 6 { kabsch(&a2, &b2).unwrap_or(first) } else { first };
        }
        // 2. Ridge regression of the shape over all views.
        if k == 0 {
            break;
        }
        let mut ata = DMatrix::<f64>::zeros(k, k);
        let mut atb = DVector::<f64>::zeros(k);
        let (mut sse, mut n) = (0.0f64, 0usize);
        for (vi, view) in views.iter().enumerate() {
            let pose = &poses[vi];
            let r = pose.rotation_matrix();
            let pts = model.landmark_points(&shape, Some(pose));
            for (l, sp) in pts.iter().enumerate().take(68.min(view.landmarks_3d.len())) {
                let y = view.landmarks_3d[l];
                if !is_finite3(&y) {
                    continue;
                }
                let cur = pose.transform_point(f3(sp.eval(&shape)));
                let e = dist(&cur, &y);
                if round > 0 && e > 0.012 {
                    continue;
                }
                let w = if l < 17 { 0.1 } else { 1.0 } / s2;
                // Rows of B_l (3 × k): Σ_j w_j U_{v_j} diag(σ).
                let mut bl = vec![0.0f64; 3 * k];
                for j in 0..3 {
                    let wj = sp.weights[j] as f64;
                    if wj == 0.0 {
                        continue;
                    }
                    let rows = model.shape.vertex_rows(sp.vertices[j] as usize);
                    for a in 0..3 {
                        for c in 0..k {
                            bl[a * k + c] +=
                                wj * rows[a * model.shape_components() + c] as f64 * model.shape.sigma[c] as f64;
                        }
                    }
                }
                let mean = f3(sp.eval(&model.mean));
                let rm = r * nalgebra::Vector3::from(mean);
                let mut jrow = vec![0.0f64; 3 * k];
                let mut rhs = [0.0f64; 3];
                for a in 0..3 {
                    for c in 0..k {
                        jrow[a * k + c] = (0..3).map(|b| r[(a, b)] * bl[b * k + c]).sum();
                    }
                    rhs[a] = y[a] - pose.translation[a] - rm[a];
                }
                for a in 0..3 {
                    let row = &jrow[a * k..(a + 1) * k];
                    for c in 0..k {
                        atb[c] += w * row[c] * rhs[a];
                        for d in c..k {
                            ata[(c, d)] += w * row[c] * row[d];
                        }
                    }
                }
                sse += e * e;
                n += 1;
            }
        }
        if n < 6 {
            return Err(FitError::Input(format!(
                "initial fit: only {n} depth-lifted landmarks in {} view(s): the face has no valid depth",
                views.len()
            )));
        }
        for c in 0..k {
            for d in 0..c {
                ata[(c, d)] = ata[(d, c)];
            }
            ata[(c, c)] += 1.0;
        }
        let Some(chol) = ata.cholesky() else {
            return Err(FitError::Diverged {
                step: "initial fit",
                detail: "the ridge system is not positive definite".into(),
            });
        };
        let sol = chol.solve(&atb);
        if sol.iter().any(|v| !v.is_finite()) {
            return Err(FitError::Diverged { step: "initial fit", detail: "non-finite shape coefficients".into() });
        }
        alpha = sol.iter().copied().collect();
        rms_mm = (sse / n as f64).sqrt() * 1e3;
        pairs = n;
    }
    Ok(InitialFit { shape: alpha, poses, rms_mm, pairs })
}

fn f3(p: [f32; 3]) -> [f64; 3] {
    [p[0] as f64, p[1] as f64, p[2] as f64]
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}
