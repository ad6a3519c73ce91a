//! The landmark term of paper §5.2: the model's 68 landmarks (the jaw contour sliding
//! to the silhouette for the view's pose) projected through a view's camera, against
//! the detected 2D landmarks, weighted 50 / 1 (DESIGN §3).

use hifihead_core::pose::rotation_vjp;
use hifihead_core::{Camera, Pose};
use hifihead_morph::MorphableModel;

use crate::landmark_weight;

/// The landmark loss of one view and its gradients.
#[derive(Clone, Debug, Default)]
pub struct LandmarkTerm {
    /// `Σ w_l ρ(‖π(X_l) − x_l‖²) / Σ w_l` (pixels² of the view's camera; ρ the identity,
    /// or the Cauchy kernel of [`landmark_term`]'s `scale_px`).
    pub loss: f64,
    /// `(vertex, dL/dX)` pairs in the head frame (several per landmark).
    pub vertex_grads: Vec<(u32, [f64; 3])>,
    /// dL/d[ω, t] of `camera_from_head`.
    pub pose_grad: [f64; 6],
    /// Per-landmark residual length (pixels; NaN where the target is missing).
    pub residual_px: Vec<f64>,
}

/// Evaluates the term for `shape` (head frame) seen through `camera` at `pose`;
/// targets that are not finite are skipped.
///
/// With `scale_px = c > 0` each landmark's squared residual `e` goes through the
/// Cauchy kernel `ρ(e) = c² ln(1 + e/c²)`: quadratic (`≈ e`) within a few `c`, growing
/// only logarithmically past it. A detector that puts a whole feature in the wrong
/// place (dlib's mouth on a long upper lip, 10–20 px off in the crop) then pulls with
/// a force that falls as 1/residual, and the depth and photo terms place the feature;
/// agreeing landmarks (dlib's noise is ≈ 2–3 px) pull as before. `c ≤ 0` is the plain
/// squared distance.
pub fn landmark_term(
    model: &MorphableModel,
    shape: &[[f32; 3]],
    pose: &Pose,
    camera: &Camera,
    target: &[[f64; 2]],
    scale_px: f64,
) -> LandmarkTerm {
    let c2 = if scale_px > 0.0 { scale_px * scale_px } else { f64::INFINITY };
    let pts = model.landmark_points(shape, Some(pose));
    let r = pose.rotation_matrix();
    let t = pose.translation;
    let mut out = LandmarkTerm { residual_px: vec![f64::NAN; pts.len()], ..Default::default() };
    let wsum: f64 = (0..pts.len().min(target.len()))
        .filter(|&l| target[l][0].is_finite() && target[l][1].is_finite())
        .map(landmark_weight)
        .sum();
    if wsum <= 0.0 {
        return out;
    }
    let mut g_r = [[0.0f64; 3]; 3];
    for (l, sp) in pts.iter().enumerate().take(target.len()) {
        let x = target[l];
        if !(x[0].is_finite() && x[1].is_finite()) {
            continue;
        }
        let h = sp.eval(shape);
        let h = [h[0] as f64, h[1] as f64, h[2] as f64];
        let p = [
            r[(0, 0)] * h[0] + r[(0, 1)] * h[1] + r[(0, 2)] * h[2] + t[0],
            r[(1, 0)] * h[0] + r[(1, 1)] * h[1] + r[(1, 2)] * h[2] + t[1],
            r[(2, 0)] * h[0] + r[(2, 1)] * h[1] + r[(2, 2)] * h[2] + t[2],
        ];
        if p[2] <= 1e-3 {
            continue;
        }
        let u = camera.fx * p[0] / p[2] + camera.cx;
        let v = camera.fy * p[1] / p[2] + camera.cy;
        let (du, dv) = (u - x[0], v - x[1]);
        let e = du * du + dv * dv;
        out.residual_px[l] = e.sqrt();
        // ρ(e) and ρ'(e) (both the identity's when c = ∞).
        let (rho, drho) = if c2.is_finite() { (c2 * (e / c2).ln_1p(), 1.0 / (1.0 + e / c2)) } else { (e, 1.0) };
        let w0 = landmark_weight(l) / wsum;
        out.loss += w0 * rho;
        let w = w0 * drho;
        // dL/dP = 2w Jπᵀ r.
        let iz = 1.0 / p[2];
        let gp = [
            2.0 * w * du * camera.fx * iz,
            2.0 * w * dv * camera.fy * iz,
            -2.0 * w * (du * camera.fx * p[0] + dv * camera.fy * p[1]) * iz * iz,
        ];
        // P = R X + t.
        let gx = [
            r[(0, 0)] * gp[0] + r[(1, 0)] * gp[1] + r[(2, 0)] * gp[2],
            r[(0, 1)] * gp[0] + r[(1, 1)] * gp[1] + r[(2, 1)] * gp[2],
            r[(0, 2)] * gp[0] + r[(1, 2)] * gp[1] + r[(2, 2)] * gp[2],
        ];
        for j in 0..3 {
            let wj = sp.weights[j] as f64;
            if wj != 0.0 {
                out.vertex_grads.push((sp.vertices[j], [gx[0] * wj, gx[1] * wj, gx[2] * wj]));
            }
        }
        for a in 0..3 {
            out.pose_grad[3 + a] += gp[a];
            for b in 0..3 {
                g_r[a][b] += gp[a] * h[b];
            }
        }
    }
    let go = rotation_vjp(pose.rotation, &g_r);
    out.pose_grad[..3].copy_from_slice(&go);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences() {
        let model = MorphableModel::toy();
        let shape = model.shape(&[]);
        let camera = Camera::new(500.0, 500.0, 150.0, 150.0, 300, 300);
        let pose = Pose::new([0.05, 0.2, -0.03], [0.01, -0.005, 0.5]);
        assert_eq!(landmark_term(&model, &shape, &pose, &camera, &[], 0.0).loss, 0.0, "no targets, no loss");
        // Targets: the projection at a nearby pose.
        let near = Pose::new([0.04, 0.22, -0.02], [0.012, -0.004, 0.49]);
        let target: Vec<[f64; 2]> = model
            .landmarks_3d(&shape, Some(&near))
            .iter()
            .map(|p| {
                let q = near.transform_point([p[0] as f64, p[1] as f64, p[2] as f64]);
                camera.project(q).unwrap()
            })
            .collect();
        // Plain squared distances, and the Cauchy kernel at a scale the residuals pass.
        let plain = landmark_term(&model, &shape, &pose, &camera, &target, 0.0);
        let robust = landmark_term(&model, &shape, &pose, &camera, &target, 2.0);
        let worst = plain.residual_px.iter().copied().fold(0.0f64, f64::max);
        assert!(worst > 4.0, "some residual ({worst:.1} px) is past the kernel's scale");
        assert!(robust.loss < plain.loss, "the kernel lowers the loss: {} vs {}", robust.loss, plain.loss);
        for c in [0.0, 2.0] {
            let term = landmark_term(&model, &shape, &pose, &camera, &target, c);
            assert!(term.loss > 0.0);
            for i in 0..6 {
                let h = 1e-6;
                let mut a = pose.params();
                let mut b = pose.params();
                a[i] += h;
                b[i] -= h;
                let fa = landmark_term(&model, &shape, &Pose::from_params(a), &camera, &target, c).loss;
                let fb = landmark_term(&model, &shape, &Pose::from_params(b), &camera, &target, c).loss;
                let fd = (fa - fb) / (2.0 * h);
                assert!(
                    (fd - term.pose_grad[i]).abs() < 1e-3 * fd.abs().max(1.0),
                    "pose {i}: fd {fd} vs {}",
                    term.pose_grad[i]
                );
            }
            // One vertex coordinate.
            let v = term.vertex_grads[0].0;
            let total: f64 = term.vertex_grads.iter().filter(|(u, _)| *u == v).map(|(_, g)| g[1]).sum();
            let h = 1e-4f32;
            let mut sa = shape.clone();
            let mut sb = shape.clone();
            sa[v as usize][1] += h;
            sb[v as usize][1] -= h;
            let fd = (landmark_term(&model, &sa, &pose, &camera, &target, c).loss
                - landmark_term(&model, &sb, &pose, &camera, &target, c).loss)
                / (2.0 * h as f64);
            assert!((fd - total).abs() < 2e-2 * fd.abs().max(1.0), "vertex: fd {fd} vs {total}");
        }
    }
}
