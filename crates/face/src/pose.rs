//! Head pose from 2-D landmarks: EPnP (Lepetit, Moreno-Noguer & Fua 2009) for the
//! initial `camera_from_head`, refined by Gauss–Newton (Levenberg-damped, with Huber
//! weights so that a few bad landmarks do not drag the pose) on the reprojection error.
//!
//! Works with any 3-D template (points in the head frame of DESIGN §3: +Y up, +Z out of
//! the face, +X to the subject's left, metres); [`MEAN_FACE_68`] is a hand-made generic
//! stand-in until the default model's landmark embedding exists. Yaw/pitch/roll follow
//! [`Pose::head_yaw_pitch_roll_deg`].

use crate::error::{FaceError, Result};
use hifihead_core::{Camera, Pose};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// A head pose estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadPose {
    pub camera_from_head: Pose,
    pub yaw_deg: f64,
    pub pitch_deg: f64,
    pub roll_deg: f64,
    /// Root-mean-square reprojection error of the landmarks, pixels.
    pub rms_px: f64,
}

/// Options of [`estimate_pose`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseOptions {
    /// Gauss–Newton iterations after EPnP.
    pub iterations: usize,
    /// Huber threshold on a landmark's reprojection error, pixels (∞ = plain least squares).
    pub huber_px: f64,
}

impl Default for PoseOptions {
    fn default() -> Self {
        PoseOptions { iterations: 20, huber_px: 3.0 }
    }
}

fn invalid(detail: String) -> FaceError {
    FaceError::InvalidInput { what: "head pose", detail }
}

/// `camera_from_head` that projects `template` (head frame) onto `image_points` through `camera`.
pub fn estimate_pose(
    image_points: &[[f64; 2]],
    template: &[[f64; 3]],
    camera: &Camera,
    options: &PoseOptions,
) -> Result<HeadPose> {
    let n = image_points.len();
    if n != template.len() || n < 6 {
        return Err(invalid(format!("{n} image points for {} template points; need ≥ 6 pairs", template.len())));
    }
    if image_points.iter().flatten().chain(template.iter().flatten()).any(|v| !v.is_finite()) {
        return Err(invalid("non-finite point".into()));
    }
    let init =
        epnp(image_points, template, camera).ok_or_else(|| invalid("degenerate configuration (EPnP failed)".into()))?;
    let pose = refine(init, image_points, template, camera, options);
    let rms = (residuals(&pose, image_points, template, camera).iter().map(|r| r[0] * r[0] + r[1] * r[1]).sum::<f64>()
        / n as f64)
        .sqrt();
    let [yaw_deg, pitch_deg, roll_deg] = pose.head_yaw_pitch_roll_deg();
    Ok(HeadPose { camera_from_head: pose, yaw_deg, pitch_deg, roll_deg, rms_px: rms })
}

/// Head pose of 68 dlib landmarks against [`MEAN_FACE_68`].
pub fn estimate_pose_68(landmarks: &[[f64; 2]], camera: &Camera) -> Result<HeadPose> {
    estimate_pose(landmarks, &MEAN_FACE_68, camera, &PoseOptions::default())
}

fn residuals(pose: &Pose, img: &[[f64; 2]], obj: &[[f64; 3]], cam: &Camera) -> Vec<[f64; 2]> {
    obj.iter()
        .zip(img)
        .map(|(p, u)| {
            let q = pose.transform_point(*p);
            let z = if q[2].abs() < 1e-12 { 1e-12 } else { q[2] };
            [cam.fx * q[0] / z + cam.cx - u[0], cam.fy * q[1] / z + cam.cy - u[1]]
        })
        .collect()
}

fn reprojection_sq(pose: &Pose, img: &[[f64; 2]], obj: &[[f64; 3]], cam: &Camera) -> f64 {
    residuals(pose, img, obj, cam).iter().map(|r| r[0] * r[0] + r[1] * r[1]).sum()
}

/// EPnP with N = 1 and N = 2 null-space vectors; returns the one with the smaller
/// reprojection error.
fn epnp(img: &[[f64; 2]], obj: &[[f64; 3]], cam: &Camera) -> Option<Pose> {
    let n = obj.len();
    let pts: Vec<Vector3<f64>> = obj.iter().map(|p| Vector3::from(*p)).collect();
    // Control points: centroid + principal axes scaled by the spread.
    let c0 = pts.iter().fold(Vector3::zeros(), |a, p| a + p) / n as f64;
    let mut cov = Matrix3::zeros();
    for p in &pts {
        let d = p - c0;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let mut ctrl = [c0; 4];
    for k in 0..3 {
        let s = (eig.eigenvalues[k] / n as f64).max(0.0).sqrt();
        if s < 1e-9 {
            return None;
        }
        ctrl[k + 1] = c0 + eig.eigenvectors.column(k) * s;
    }
    // Barycentric coordinates.
    let basis = Matrix3::from_columns(&[ctrl[1] - c0, ctrl[2] - c0, ctrl[3] - c0]);
    let binv = basis.try_inverse()?;
    let alphas: Vec<[f64; 4]> = pts
        .iter()
        .map(|p| {
            let a = binv * (p - c0);
            [1.0 - a.sum(), a[0], a[1], a[2]]
        })
        .collect();
    // MᵀM (12×12).
    let mut mtm = SMatrix::<f64, 12, 12>::zeros();
    for (a, u) in alphas.iter().zip(img) {
        let mut r1 = SVector::<f64, 12>::zeros();
        let mut r2 = SVector::<f64, 12>::zeros();
        for j in 0..4 {
            r1[3 * j] = a[j] * cam.fx;
            r1[3 * j + 2] = a[j] * (cam.cx - u[0]);
            r2[3 * j + 1] = a[j] * cam.fy;
            r2[3 * j + 2] = a[j] * (cam.cy - u[1]);
        }
        mtm += r1 * r1.transpose() + r2 * r2.transpose();
    }
    let e = mtm.symmetric_eigen();
    let mut order: Vec<usize> = (0..12).collect();
    order.sort_by(|&i, &j| e.eigenvalues[i].total_cmp(&e.eigenvalues[j]));
    let v1: SVector<f64, 12> = e.eigenvectors.column(order[0]).into();
    let v2: SVector<f64, 12> = e.eigenvectors.column(order[1]).into();
    let pairs: Vec<(usize, usize)> = (0..4).flat_map(|i| (i + 1..4).map(move |j| (i, j))).collect();
    let cpt = |v: &SVector<f64, 12>, i: usize| Vector3::new(v[3 * i], v[3 * i + 1], v[3 * i + 2]);
    let mut candidates = Vec::new();
    // N = 1: β from matching control-point distances.
    {
        let (mut num, mut den) = (0.0, 0.0);
        for &(i, j) in &pairs {
            let dv = (cpt(&v1, i) - cpt(&v1, j)).norm();
            num += dv * (ctrl[i] - ctrl[j]).norm();
            den += dv * dv;
        }
        if den > 0.0 {
            candidates.push(v1 * (num / den));
        }
    }
    // N = 2: ‖β1 Δv1 + β2 Δv2‖² = ‖Δc‖² for the 6 pairs, linear in (β1², β1β2, β2²).
    {
        let mut l = SMatrix::<f64, 6, 3>::zeros();
        let mut rho = SVector::<f64, 6>::zeros();
        for (k, &(i, j)) in pairs.iter().enumerate() {
            let d1 = cpt(&v1, i) - cpt(&v1, j);
            let d2 = cpt(&v2, i) - cpt(&v2, j);
            l[(k, 0)] = d1.dot(&d1);
            l[(k, 1)] = 2.0 * d1.dot(&d2);
            l[(k, 2)] = d2.dot(&d2);
            rho[k] = (ctrl[i] - ctrl[j]).norm_squared();
        }
        if let Ok(b) = l.svd(true, true).solve(&rho, 1e-12) {
            if b[0] > 0.0 {
                let b1 = b[0].sqrt();
                let b2 = if b1 > 0.0 { b[1] / b1 } else { 0.0 };
                candidates.push(v1 * b1 + v2 * b2);
            }
        }
    }
    let mut best: Option<(f64, Pose)> = None;
    for x in candidates {
        let ctrl_cam: Vec<Vector3<f64>> = (0..4).map(|i| cpt(&x, i)).collect();
        let mut cam_pts: Vec<Vector3<f64>> =
            alphas.iter().map(|a| (0..4).fold(Vector3::zeros(), |s, j| s + ctrl_cam[j] * a[j])).collect();
        // The null vector's sign is arbitrary: points must be in front of the camera.
        if cam_pts.iter().filter(|p| p[2] < 0.0).count() * 2 > n {
            cam_pts.iter_mut().for_each(|p| *p = -*p);
        }
        let Some(pose) = absolute_orientation(&pts, &cam_pts) else { continue };
        let err = reprojection_sq(&pose, img, obj, cam);
        if best.as_ref().is_none_or(|b| err < b.0) {
            best = Some((err, pose));
        }
    }
    best.map(|b| b.1)
}

/// Rigid `b_from_a` minimising Σ‖R a + t − b‖² (Arun / Kabsch, reflection-safe).
fn absolute_orientation(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Option<Pose> {
    let n = a.len() as f64;
    let ca = a.iter().fold(Vector3::zeros(), |s, p| s + p) / n;
    let cb = b.iter().fold(Vector3::zeros(), |s, p| s + p) / n;
    let mut h = Matrix3::zeros();
    for (p, q) in a.iter().zip(b) {
        h += (q - cb) * (p - ca).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let d = (u * vt).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt;
    let t = cb - r * ca;
    Some(Pose::from_rt(&r, [t[0], t[1], t[2]]))
}

/// Levenberg-damped Gauss–Newton on (δω, δt) with `R ← exp(δω) R`, Huber-weighted.
fn refine(mut pose: Pose, img: &[[f64; 2]], obj: &[[f64; 3]], cam: &Camera, opt: &PoseOptions) -> Pose {
    let mut lambda = 1e-6;
    let cost = |p: &Pose| -> f64 {
        residuals(p, img, obj, cam)
            .iter()
            .map(|r| {
                let e = (r[0] * r[0] + r[1] * r[1]).sqrt();
                if e <= opt.huber_px {
                    0.5 * e * e
                } else {
                    opt.huber_px * (e - 0.5 * opt.huber_px)
                }
            })
            .sum()
    };
    let mut c = cost(&pose);
    for _ in 0..opt.iterations {
        let r = pose.rotation_matrix();
        let t = Vector3::from(pose.translation);
        let mut jtj = SMatrix::<f64, 6, 6>::zeros();
        let mut jtr = SVector::<f64, 6>::zeros();
        for (p, u) in obj.iter().zip(img) {
            let q = r * Vector3::from(*p) + t;
            if q[2] <= 1e-9 {
                continue;
            }
            let (x, y, z) = (q[0], q[1], q[2]);
            let res = [cam.fx * x / z + cam.cx - u[0], cam.fy * y / z + cam.cy - u[1]];
            let e = (res[0] * res[0] + res[1] * res[1]).sqrt();
            let w = if e <= opt.huber_px { 1.0 } else { opt.huber_px / e };
            // d(proj)/dq
            let dp = SMatrix::<f64, 2, 3>::new(
                cam.fx / z,
                0.0,
                -cam.fx * x / (z * z),
                0.0,
                cam.fy / z,
                -cam.fy * y / (z * z),
            );
            // dq/dδω = −[q − t]×, dq/dδt = I
            let rp = q - t;
            let skew = Matrix3::new(0.0, -rp[2], rp[1], rp[2], 0.0, -rp[0], -rp[1], rp[0], 0.0);
            let mut jq = SMatrix::<f64, 3, 6>::zeros();
            jq.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-skew));
            jq.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
            let j = dp * jq;
            let rv = SVector::<f64, 2>::new(res[0], res[1]);
            jtj += j.transpose() * j * w;
            jtr += j.transpose() * rv * w;
        }
        let mut improved = false;
        for _ in 0..8 {
            let mut a = jtj;
            for k in 0..6 {
                a[(k, k)] += lambda * (1.0 + jtj[(k, k)]);
            }
            let Some(delta) = a.cholesky().map(|ch| ch.solve(&(-jtr))) else {
                lambda *= 10.0;
                continue;
            };
            let dr = nalgebra::Rotation3::new(Vector3::new(delta[0], delta[1], delta[2])).into_inner();
            let nt = t + Vector3::new(delta[3], delta[4], delta[5]);
            let cand = Pose::from_rt(&(dr * r), [nt[0], nt[1], nt[2]]);
            let nc = cost(&cand);
            if nc <= c {
                let done = (c - nc) <= 1e-15 * c.max(1e-300) || delta.norm() < 1e-13;
                pose = cand;
                c = nc;
                lambda = (lambda * 0.3).max(1e-12);
                improved = !done;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    pose
}

/// A generic mean face: the 68 iBUG landmarks in the head frame of DESIGN §3 (metres;
/// +Y up, +Z out of the face, +X to the subject's left; origin about between the eyes
/// at the depth of the nose tip).
///
/// **Stand-in**: hand-made from dlib's 2-D mean face (`get_face_chip_details`, points
/// 17–67) scaled to a 95 mm outer-eye-corner distance, a jaw line averaged from dlib's
/// landmarks of the two reference faces (made symmetric), and hand-set depths (nose tip
/// 0, eye corners −35…−45 mm, jaw ends −90 mm). Replace by
/// the default morphable model's landmark embedding once it exists; every function
/// here accepts any template.
pub const MEAN_FACE_68: [[f64; 3]; 68] = mean_face_68();

const fn mean_face_68() -> [[f64; 3]; 68] {
    // Unit-square coordinates (x right in the image, y down) and depth in metres.
    const U: [[f64; 3]; 68] = [
        // jaw 0–16: dlib's landmarks of two faces (tests/reference) in these unit
        // coordinates, averaged and made symmetric about x = 0.490127
        [-0.12850, 0.26950, -0.090],
        [-0.11375, 0.43080, -0.088],
        [-0.10000, 0.58125, -0.083],
        [-0.07125, 0.73925, -0.075],
        [-0.02425, 0.88625, -0.063],
        [0.07100, 1.01325, -0.050],
        [0.18775, 1.12050, -0.037],
        [0.32775, 1.20025, -0.028],
        [0.490127, 1.22700, -0.022],
        [0.65250, 1.20025, -0.028],
        [0.79250, 1.12050, -0.037],
        [0.90925, 1.01325, -0.050],
        [1.00450, 0.88625, -0.063],
        [1.05150, 0.73925, -0.075],
        [1.08025, 0.58125, -0.083],
        [1.09400, 0.43080, -0.088],
        [1.10875, 0.26950, -0.090],
        // brows 17–26
        [0.000213256, 0.106454, -0.050],
        [0.0752622, 0.038915, -0.040],
        [0.18113, 0.0187482, -0.032],
        [0.29077, 0.0344891, -0.027],
        [0.393397, 0.0773906, -0.025],
        [0.586856, 0.0773906, -0.025],
        [0.689483, 0.0344891, -0.027],
        [0.799124, 0.0187482, -0.032],
        [0.904991, 0.038915, -0.040],
        [0.98004, 0.106454, -0.050],
        // nose bridge 27–30, nostrils 31–35
        [0.490127, 0.203352, -0.030],
        [0.490127, 0.307009, -0.020],
        [0.490127, 0.409805, -0.010],
        [0.490127, 0.515625, 0.000],
        [0.36688, 0.587326, -0.018],
        [0.426036, 0.609345, -0.012],
        [0.490127, 0.628106, -0.009],
        [0.554217, 0.609345, -0.012],
        [0.613373, 0.587326, -0.018],
        // right eye 36–41 (subject's right: image left)
        [0.121737, 0.216423, -0.045],
        [0.187122, 0.178758, -0.038],
        [0.265825, 0.179852, -0.037],
        [0.334606, 0.231733, -0.035],
        [0.260918, 0.245099, -0.036],
        [0.182743, 0.244077, -0.038],
        // left eye 42–47
        [0.645647, 0.231733, -0.035],
        [0.714428, 0.179852, -0.037],
        [0.793132, 0.178758, -0.038],
        [0.858516, 0.216423, -0.045],
        [0.79751, 0.244077, -0.038],
        [0.719335, 0.245099, -0.036],
        // outer lips 48–59
        [0.254149, 0.780233, -0.030],
        [0.340985, 0.745405, -0.020],
        [0.428858, 0.727388, -0.014],
        [0.490127, 0.742578, -0.012],
        [0.551395, 0.727388, -0.014],
        [0.639268, 0.745405, -0.020],
        [0.726104, 0.780233, -0.030],
        [0.642159, 0.864805, -0.022],
        [0.556721, 0.902192, -0.017],
        [0.490127, 0.909281, -0.016],
        [0.423532, 0.902192, -0.017],
        [0.338094, 0.864805, -0.022],
        // inner lips 60–67
        [0.290379, 0.784792, -0.028],
        [0.428096, 0.778746, -0.020],
        [0.490127, 0.785343, -0.019],
        [0.552157, 0.778746, -0.020],
        [0.689874, 0.784792, -0.028],
        [0.553364, 0.824182, -0.021],
        [0.490127, 0.831803, -0.020],
        [0.42689, 0.824182, -0.021],
    ];
    // 95 mm between the outer eye corners (36, 45): 0.858516 − 0.121737 units.
    let s = 0.095 / (0.858516 - 0.121737);
    let (x0, y0) = (0.490127, 0.23);
    let mut out = [[0.0; 3]; 68];
    let mut i = 0;
    while i < 68 {
        out[i] = [(U[i][0] - x0) * s, -(U[i][1] - y0) * s, U[i][2]];
        i += 1;
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn project(pose: &Pose, cam: &Camera) -> Vec<[f64; 2]> {
        MEAN_FACE_68.iter().map(|p| cam.project(pose.transform_point(*p)).unwrap()).collect()
    }

    #[test]
    fn template_is_in_the_head_frame() {
        // Subject's left eye (42–47) at +X, brows above the mouth (+Y up), nose tip in front.
        assert!(MEAN_FACE_68[45][0] > 0.0 && MEAN_FACE_68[36][0] < 0.0);
        assert!(MEAN_FACE_68[19][1] > MEAN_FACE_68[57][1]);
        assert!(MEAN_FACE_68[30][2] > MEAN_FACE_68[36][2]);
        let d = MEAN_FACE_68[45][0] - MEAN_FACE_68[36][0];
        assert!((d - 0.095).abs() < 1e-12);
    }

    #[test]
    fn noise_free_poses_are_recovered_exactly() {
        let cam = Camera::new(600.0, 600.0, 319.5, 239.5, 640, 480);
        for &(y, p, r) in
            &[(0.0, 0.0, 0.0), (40.0, 0.0, 0.0), (-35.0, 10.0, 5.0), (10.0, 25.0, -8.0), (-60.0, -20.0, 15.0)]
        {
            let truth = Pose::head_from_yaw_pitch_roll_deg(y, p, r, [0.03, -0.02, 0.5]);
            let est = estimate_pose(&project(&truth, &cam), &MEAN_FACE_68, &cam, &PoseOptions::default()).unwrap();
            // Noise-free: EPnP is exact up to rounding and GN polishes it; 1e-6° / 1e-9 m.
            assert!(
                (est.yaw_deg - y).abs() < 1e-6 && (est.pitch_deg - p).abs() < 1e-6 && (est.roll_deg - r).abs() < 1e-6,
                "{est:?} vs {y} {p} {r}"
            );
            for k in 0..3 {
                assert!((est.camera_from_head.translation[k] - truth.translation[k]).abs() < 1e-9);
            }
            assert!(est.rms_px < 1e-6);
        }
    }

    #[test]
    fn noisy_landmarks_and_outliers_stay_close() {
        let cam = Camera::new(600.0, 600.0, 319.5, 239.5, 640, 480);
        let mut seed = 5u64;
        let mut gauss = || {
            // Box–Muller from an LCG: fine for a test.
            let mut u = || {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((seed >> 11) as f64 + 0.5) / (1u64 << 53) as f64
            };
            let (a, b) = (u(), u());
            (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
        };
        for &(y, p, r) in &[(20.0, 5.0, 0.0), (-30.0, -10.0, 4.0)] {
            let truth = Pose::head_from_yaw_pitch_roll_deg(y, p, r, [0.0, 0.0, 0.5]);
            let mut pts = project(&truth, &cam);
            // σ = 1 px on every landmark (the face is ≈ 110 px wide), and 4 gross outliers.
            pts.iter_mut().for_each(|q| {
                q[0] += gauss();
                q[1] += gauss();
            });
            for k in [2, 8, 48, 60] {
                pts[k][0] += 25.0;
                pts[k][1] -= 15.0;
            }
            let est = estimate_pose(&pts, &MEAN_FACE_68, &cam, &PoseOptions::default()).unwrap();
            // With 1 px noise on a 110 px face, pose is good to a few degrees; Huber
            // keeps the outliers from pulling it further.
            assert!(
                (est.yaw_deg - y).abs() < 4.0 && (est.pitch_deg - p).abs() < 4.0 && (est.roll_deg - r).abs() < 2.0,
                "{est:?} vs {y} {p} {r}"
            );
            assert!((est.camera_from_head.translation[2] - 0.5).abs() < 0.03);
        }
    }

    #[test]
    fn bad_input_is_an_error() {
        let cam = Camera::default_for_size(640, 480);
        assert!(estimate_pose(&[[0.0, 0.0]; 5], &MEAN_FACE_68[..5], &cam, &PoseOptions::default()).is_err());
        assert!(estimate_pose(&[[f64::NAN, 0.0]; 68], &MEAN_FACE_68, &cam, &PoseOptions::default()).is_err());
        // All landmarks at one pixel: no panic (an error or some pose, either is fine).
        let _ = estimate_pose(&[[1.0, 1.0]; 68], &MEAN_FACE_68, &cam, &PoseOptions::default());
    }
}
