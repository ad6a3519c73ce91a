//! The subject's face for the depth refinement: the first few identity components of
//! the morphable model fitted jointly with the head poses of a pooled set of frames,
//! by point-to-plane ICP on their depth.
//!
//! Why: the depth refinement ([`super::icp`]) registers the frame's depth against a
//! face. Against the model's *mean* face, a subject whose face differs from the mean is
//! rotated until the mean face fits best. On the synthetic subjects of seeds 1–8 that
//! is a constant pitch offset per subject of 1–8° (the same in every pose group), and
//! the same refinement on the subject's true face (`gt/mesh.obj`) is off by < 0.15°:
//! the subject's face, as a rigid surface, is tilted against the mean face in the
//! model's head frame (the frame of a whole-head rigid alignment; the skull that
//! defines it is not seen). From the face alone that tilt is known only through what
//! the population correlates with it, so:
//! * the components are those of the model's **population** basis
//!   (`MorphableModel::shape_plain`) when it has one: the fitting basis is augmented
//!   by exchanging face regions between identities (paper §5.3), which breaks exactly
//!   the correlations between the regions that the tilt is inferred from. Measured
//!   (seeds 1/2, 40 components, frames of all groups): population basis 1.0° / 3.1°
//!   pitch error, augmented basis 2.2° / 10.4°;
//! * the frames are **pooled over the four groups** (side and upward views see the
//!   cheeks, temples and jaw that the front view sees edge-on). Front frames only
//!   (augmented basis, 20–60 components): seed 2 stays at 6.6–9.5°;
//! * [`IdentityOptions::components`] 40 of the population basis' 199: 10 leave seed 1
//!   at 5.2° (no better than the mean face), 20 give 1.1° / 5.3°, 40 1.0° / 3.1°, 60
//!   1.1° / 5.0° (seeds 1–8 at 60: mean 1.95° against 1.90° at 40, and the fit's cost
//!   grows as the square).
//!
//! The components are fitted once per capture on a few frames (a pooled fit: the
//! identity is shared, each frame has its own pose), then kept fixed for every frame's
//! refinement, so the per-frame cost does not change.
//!
//! The fit is maximum a posteriori in the model's σ units: the data term is the
//! point-to-plane residual over the frame's depth samples, each frame counting as
//! [`EFFECTIVE_SAMPLES`] independent observations of noise [`RESIDUAL_NOISE_M`] (the
//! samples are a dense grid, but the model's error against a subject is correlated over
//! about a centimetre: counting every sample would let the residual of out-of-model
//! detail drive the coefficients far out of the population); the prior is the model's
//! own, coefficients ~ N(0, 1). The fit is fragile where the face says little about the
//! tilt: on seeds 5 and 6 it adds 0.9° and 1.4° of pitch error (module `select`
//! documentation for all seeds).
//!
//! Each Gauss–Newton iteration pairs every sample (in the head frame of its pose) with
//! the nearest point of the *fitted* face: the mean face's nearest point `j` of `p` is
//! looked up again at `p − d_j` (`d_j` the fitted displacement at `j`), which finds the
//! fitted surface for displacements up to about the lookup's reach, then solves the
//! linearised problem for all poses and coefficients at once (the poses eliminated by
//! their Schur complement).

use hifihead_core::Pose;
use hifihead_morph::MorphableModel;
use nalgebra::{DMatrix, DVector, Matrix6, Rotation3, Vector3, Vector6};
use rayon::prelude::*;

use super::icp::FaceIcp;

/// Independent observations one frame's depth counts as: about one per cm² of the
/// 100–150 cm² of face a frame sees (module documentation).
pub const EFFECTIVE_SAMPLES: f64 = 100.0;
/// Noise of a point-to-plane residual against the subject's fitted face, metres: sensor
/// noise (≈ 1 mm at 0.4 m) and the subject's detail outside the first components.
pub const RESIDUAL_NOISE_M: f64 = 0.002;

/// Options of [`fit_identity`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdentityOptions {
    /// Identity components fitted (the first ones, largest σ first); 0 turns the fit
    /// off (the mean face).
    pub components: usize,
    /// Most frames pooled.
    pub frames: usize,
    /// Gauss–Newton iterations.
    pub iterations: usize,
    /// Pairs farther apart than this are not used (metres).
    pub pair_m: f64,
    /// Fit in the model's plain (population) basis when it has one (module
    /// documentation), else in its fitting basis.
    pub population_basis: bool,
}

impl Default for IdentityOptions {
    fn default() -> Self {
        IdentityOptions { components: 40, frames: 12, iterations: 8, pair_m: 0.01, population_basis: true }
    }
}

/// The outcome of [`fit_identity`].
#[derive(Clone, Debug, PartialEq)]
pub struct IdentityFit {
    /// The first identity coefficients, σ units.
    pub coeffs: Vec<f32>,
    /// Each pooled frame's fitted `camera_from_head`.
    pub poses: Vec<Pose>,
    /// RMS point-to-plane residual of the last iteration (metres), and at the start
    /// (the mean face at the given poses).
    pub rms_m: f64,
    pub rms_start_m: f64,
}

/// Most depth samples per frame in the fit (a regular subset of the frame's ICP samples,
/// at most [`super::icp::MAX_SAMPLES`]; each frame's weight does not depend on the
/// count, [`EFFECTIVE_SAMPLES`]): all of them. A third (300) saves ≈ 20 ms but moves
/// the estimate: seed 2's pitch error 2.97° with all, 4.17° with a third — the tilt is
/// weakly determined, and every sample counts.
pub const FIT_SAMPLES: usize = super::icp::MAX_SAMPLES;

/// Most components [`fit_identity`] fits.
pub const K_MAX: usize = 60;

/// A frame's normal-equation blocks: pose × pose, pose × coefficients, pose gradient.
type Block = (Matrix6<f64>, DMatrix<f64>, Vector6<f64>);

/// The basis the identity is fitted in: the model's plain (population) basis when it
/// has one, else its fitting basis.
pub fn identity_basis(model: &MorphableModel, population: bool) -> &hifihead_morph::model::ShapeBasis {
    match model.shape_plain.as_ref().filter(|p| population && p.rows() == 3 * model.vertex_count()) {
        Some(p) => p,
        None => &model.shape,
    }
}

/// The shape of `coeffs` (σ units) in [`identity_basis`]: one position per vertex.
pub fn identity_shape(model: &MorphableModel, population: bool, coeffs: &[f32]) -> Vec<[f32; 3]> {
    let b = identity_basis(model, population);
    let kk = b.components();
    let m = coeffs.len().min(kk);
    let mut out = model.mean.to_vec();
    for (v, p) in out.iter_mut().enumerate() {
        let rows = b.vertex_rows(v);
        for (axis, x) in p.iter_mut().enumerate() {
            let mut s = 0.0f32;
            for c in 0..m {
                s += rows[axis * kk + c] * b.sigma[c] * coeffs[c];
            }
            *x += s;
        }
    }
    out
}

/// Fits the first `opts.components` identity components of `model` and the poses of
/// `frames` (each the frame's depth samples in camera coordinates, as taken by
/// [`super::icp::depth_samples`], and its mean-face `camera_from_head`) by the pooled
/// MAP ICP of the module documentation. `None` when the model has no shape basis, no
/// frame pairs up, or the solve fails.
pub fn fit_identity(
    icp: &FaceIcp,
    model: &MorphableModel,
    frames: &[(&[Vector3<f64>], Pose)],
    opts: &IdentityOptions,
) -> Option<IdentityFit> {
    let shape_basis = identity_basis(model, opts.population_basis);
    let k = opts.components.min(shape_basis.components()).min(K_MAX);
    if k == 0 || frames.is_empty() || shape_basis.rows() != 3 * model.vertex_count() {
        return None;
    }
    // σ-scaled basis rows of the face points: b[j][axis][c].
    let kk = shape_basis.components();
    let basis: Vec<[[f64; K_MAX]; 3]> = icp
        .vertices()
        .iter()
        .map(|&v| {
            let rows = shape_basis.vertex_rows(v as usize);
            let mut b = [[0.0; K_MAX]; 3];
            for (axis, row) in b.iter_mut().enumerate() {
                for (c, x) in row.iter_mut().enumerate().take(k) {
                    *x = rows[axis * kk + c] as f64 * shape_basis.sigma[c] as f64;
                }
            }
            b
        })
        .collect();
    let (points, normals) = (icp.points(), icp.normals());
    let mut alpha = DVector::<f64>::zeros(k);
    // head_from_camera of each frame.
    let mut rt: Vec<(nalgebra::Matrix3<f64>, Vector3<f64>)> = frames
        .iter()
        .map(|(_, p)| {
            let hc = p.inverse();
            (hc.rotation_matrix(), Vector3::from(hc.translation))
        })
        .collect();
    let (mut rms, mut rms_start) = (f64::NAN, f64::NAN);
    for it in 0..opts.iterations.max(1) {
        let disp: Vec<Vector3<f64>> = basis
            .iter()
            .map(|b| {
                Vector3::new(
                    (0..k).map(|c| b[0][c] * alpha[c]).sum(),
                    (0..k).map(|c| b[1][c] * alpha[c]).sum(),
                    (0..k).map(|c| b[2][c] * alpha[c]).sum(),
                )
            })
            .collect();
        let mut s = DMatrix::<f64>::identity(k, k);
        let mut rhs = -alpha.clone();
        // Each frame's Jacobian rows (6 pose columns, then k coefficient columns) and
        // residuals, in parallel.
        let frame_systems: Vec<Option<(DMatrix<f64>, DVector<f64>, f64, usize)>> = frames
            .par_iter()
            .zip(&rt)
            .map(|((samples, _), (r, t))| {
                let stride = samples.len().div_ceil(FIT_SAMPLES).max(1);
                let mut rows: Vec<f64> = Vec::with_capacity((6 + k) * samples.len().div_ceil(stride));
                let mut res_v: Vec<f64> = Vec::new();
                for smp in samples.iter().step_by(stride) {
                    let p = r * smp + t;
                    let Some((j0, _)) = icp.nearest(&p) else { continue };
                    let j = icp.nearest(&(p - disp[j0])).map_or(j0, |(j, _)| j);
                    let q = points[j] + disp[j];
                    if (p - q).norm() > opts.pair_m {
                        continue;
                    }
                    let nn = normals[j];
                    let jr = p.cross(&nn);
                    rows.extend_from_slice(&[jr[0], jr[1], jr[2], nn[0], nn[1], nn[2]]);
                    rows.extend(
                        (0..k).map(|c| -(nn[0] * basis[j][0][c] + nn[1] * basis[j][1][c] + nn[2] * basis[j][2][c])),
                    );
                    res_v.push((p - q).dot(&nn));
                }
                let n = res_v.len();
                if n < 30 {
                    return None;
                }
                // Row-major n × (6 + k) is column-major (6 + k) × n: Jᵀ.
                let jt = DMatrix::from_vec(6 + k, n, rows);
                let res = DVector::from_vec(res_v);
                let sse = res.norm_squared();
                // Each frame counts as EFFECTIVE_SAMPLES observations of RESIDUAL_NOISE_M.
                let w = EFFECTIVE_SAMPLES / (n as f64 * RESIDUAL_NOISE_M * RESIDUAL_NOISE_M);
                let h = (&jt * jt.transpose()) * w;
                let g = (&jt * res) * w;
                Some((h, g, sse, n))
            })
            .collect();
        let mut blocks: Vec<Option<Block>> = Vec::with_capacity(frames.len());
        let (mut sse, mut n_all) = (0.0, 0usize);
        for sys in frame_systems {
            let Some((h, g, fsse, n)) = sys else {
                blocks.push(None);
                continue;
            };
            sse += fsse;
            n_all += n;
            let mut aff: Matrix6<f64> = h.fixed_view::<6, 6>(0, 0).into_owned();
            for d in 0..6 {
                aff[(d, d)] += 1e-9 * h[(d, d)].max(1e-12);
            }
            let afa = h.view((0, 6), (6, k)).into_owned();
            s += h.view((6, 6), (k, k));
            rhs -= g.rows(6, k);
            let bf: Vector6<f64> = g.fixed_rows::<6>(0).into_owned();
            blocks.push(Some((aff, afa, bf)));
        }
        if n_all == 0 {
            return None;
        }
        rms = (sse / n_all as f64).sqrt();
        if it == 0 {
            rms_start = rms;
        }
        // Schur complement: eliminate each frame's pose.
        let mut chols = Vec::with_capacity(blocks.len());
        for block in &blocks {
            let Some((aff, afa, bf)) = block else {
                chols.push(None);
                continue;
            };
            let chol = aff.cholesky()?;
            let afa_k = afa;
            let x = chol.solve(afa_k); // A_ff⁻¹ A_fα (6 × k)
            let y = chol.solve(bf); // A_ff⁻¹ b_f
            s -= afa_k.transpose() * &x;
            rhs += afa_k.transpose() * y;
            chols.push(Some(chol));
        }
        let delta_a = s.cholesky()?.solve(&rhs);
        alpha += &delta_a;
        for ((block, chol), (r, t)) in blocks.iter().zip(&chols).zip(rt.iter_mut()) {
            let (Some((_, afa, bf)), Some(chol)) = (block, chol) else { continue };
            let delta = chol.solve(&(-(bf + afa * &delta_a)));
            let dr = Rotation3::new(Vector3::new(delta[0], delta[1], delta[2])).into_inner();
            *r = dr * *r;
            *t = dr * *t + Vector3::new(delta[3], delta[4], delta[5]);
        }
        if delta_a.amax() < 0.01 && it >= 2 {
            break;
        }
    }
    let poses: Vec<Pose> = rt.iter().map(|(r, t)| Pose::from_rt(r, [t[0], t[1], t[2]]).inverse()).collect();
    let coeffs: Vec<f32> = alpha.iter().map(|&a| a as f32).collect();
    coeffs.iter().all(|c| c.is_finite()).then_some(IdentityFit { coeffs, poses, rms_m: rms, rms_start_m: rms_start })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::Matrix3;

    /// `camera_from_head` of a head 0.45 m in front of the camera facing it, turned by
    /// `yaw` and `pitch` (degrees).
    fn pose(yaw: f64, pitch: f64) -> Pose {
        let r0 = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let r = r0
            * Rotation3::from_axis_angle(&Vector3::y_axis(), yaw.to_radians()).into_inner()
            * Rotation3::from_axis_angle(&Vector3::x_axis(), pitch.to_radians()).into_inner();
        Pose::from_rt(&r, [0.01, -0.02, 0.45])
    }

    #[test]
    fn the_pooled_fit_recovers_a_subjects_shape_and_poses() {
        let model = MorphableModel::toy();
        // A box around the whole toy head: every vertex is a face point.
        let corners = [[-0.08, -0.12, -0.1], [0.08, 0.12, 0.1]];
        let icp = FaceIcp::new(&model, &corners).unwrap();
        // The subject: 2, −1.5, 1 σ of the population basis (the toy's 3 plain components).
        let truth = [2.0f32, -1.5, 1.0];
        let shape = identity_shape(&model, true, &truth);
        let opts = IdentityOptions { components: 3, ..Default::default() };
        // Three views; each frame's depth samples: the subject's vertices the camera sees.
        let views = [pose(-30.0, 0.0), pose(0.0, 5.0), pose(30.0, 0.0)];
        let samples: Vec<Vec<Vector3<f64>>> = views
            .iter()
            .map(|p| {
                shape
                    .iter()
                    .filter(|v| v[2] > 0.0)
                    .map(|v| Vector3::from(p.transform_point([v[0] as f64, v[1] as f64, v[2] as f64])))
                    .collect()
            })
            .collect();
        // Starts 2° (about the head's origin) and 3 mm off.
        let start = |p: &Pose| {
            let d = Pose::from_rt(
                &Rotation3::from_axis_angle(&Vector3::x_axis(), 2f64.to_radians()).into_inner(),
                [0.003, 0.0, 0.0],
            );
            p.compose(&d)
        };
        let frames: Vec<(&[Vector3<f64>], Pose)> =
            samples.iter().zip(&views).map(|(s, p)| (s.as_slice(), start(p))).collect();
        let fit = fit_identity(&icp, &model, &frames, &opts).unwrap();
        assert_eq!(fit.coeffs.len(), 3);
        assert!(fit.rms_m < 0.5 * fit.rms_start_m, "rms {} → {}", fit.rms_start_m, fit.rms_m);
        // The coefficients move towards the subject's: the two larger components within
        // half of it; the third (a z scale of 5 mm over the head, 0.1–0.3 mm at a vertex,
        // partly a translation along the view) is shrunk by the prior, but still nearer
        // the subject than the mean is.
        for (c, (&got, &want)) in fit.coeffs.iter().zip(&truth).enumerate() {
            let bound = if c < 2 { 0.5 } else { 1.0 } * want.abs();
            assert!((got - want).abs() < bound, "component {c}: {got} against {want}");
        }
        // And every pose comes back to within 1° and 2 mm (the shrunk third component is
        // what is left).
        for (got, want) in fit.poses.iter().zip(&views) {
            let d = got.compose(&want.inverse());
            let angle = Vector3::from(d.rotation).norm().to_degrees();
            assert!(angle < 1.0, "pose off by {angle:.2}°");
            assert!(Vector3::from(got.translation).metric_distance(&Vector3::from(want.translation)) < 0.002);
        }
    }
}
