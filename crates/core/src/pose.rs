//! Rigid transforms as axis-angle + translation (the paper's x_pose ∈ R⁶).
//!
//! A `Pose` named `a_from_b` maps points of frame b into frame a:
//! `p_a = R(ω) p_b + t`, with R(ω) the rotation by |ω| radians about ω/|ω|
//! (Rodrigues). The 6 numbers are `[ωx, ωy, ωz, tx, ty, tz]`.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// A rigid transform `target_from_source`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Axis-angle rotation ω in radians.
    pub rotation: [f64; 3],
    /// Translation t in metres.
    pub translation: [f64; 3],
}

impl Default for Pose {
    fn default() -> Self {
        Pose::IDENTITY
    }
}

impl Pose {
    pub const IDENTITY: Pose = Pose { rotation: [0.0; 3], translation: [0.0; 3] };

    pub fn new(rotation: [f64; 3], translation: [f64; 3]) -> Self {
        Pose { rotation, translation }
    }

    pub fn from_translation(t: [f64; 3]) -> Self {
        Pose { rotation: [0.0; 3], translation: t }
    }

    /// From the 6 numbers `[ω, t]`.
    pub fn from_params(x: [f64; 6]) -> Self {
        Pose { rotation: [x[0], x[1], x[2]], translation: [x[3], x[4], x[5]] }
    }

    /// The 6 numbers `[ω, t]`.
    pub fn params(&self) -> [f64; 6] {
        let (r, t) = (self.rotation, self.translation);
        [r[0], r[1], r[2], t[0], t[1], t[2]]
    }

    /// The rotation matrix R(ω).
    pub fn rotation_matrix(&self) -> Matrix3<f64> {
        Rotation3::new(Vector3::from(self.rotation)).into_inner()
    }

    /// From a rotation matrix and translation. `r` should be orthonormal; small drift
    /// is removed by re-normalising the quaternion (Shepperd's method, stable near π).
    pub fn from_rt(r: &Matrix3<f64>, t: [f64; 3]) -> Self {
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
        Pose { rotation: q.scaled_axis().into(), translation: t }
    }

    pub fn to_isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(Vector3::from(self.translation)),
            UnitQuaternion::from_scaled_axis(Vector3::from(self.rotation)),
        )
    }

    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        Pose { rotation: iso.rotation.scaled_axis().into(), translation: iso.translation.vector.into() }
    }

    /// Row-major 4×4 homogeneous matrix.
    pub fn to_matrix4(&self) -> [[f64; 4]; 4] {
        let r = self.rotation_matrix();
        let t = self.translation;
        [
            [r[(0, 0)], r[(0, 1)], r[(0, 2)], t[0]],
            [r[(1, 0)], r[(1, 1)], r[(1, 2)], t[1]],
            [r[(2, 0)], r[(2, 1)], r[(2, 2)], t[2]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    /// `R p + t`.
    #[inline]
    pub fn transform_point(&self, p: [f64; 3]) -> [f64; 3] {
        let q = self.rotation_matrix() * Vector3::from(p) + Vector3::from(self.translation);
        q.into()
    }

    /// `R v` (directions, normals).
    #[inline]
    pub fn transform_vector(&self, v: [f64; 3]) -> [f64; 3] {
        (self.rotation_matrix() * Vector3::from(v)).into()
    }

    /// The inverse transform (`b_from_a` of an `a_from_b`).
    pub fn inverse(&self) -> Self {
        Pose::from_isometry(&self.to_isometry().inverse())
    }

    /// `self ∘ other`: with `self = a_from_b` and `other = b_from_c`, the result is `a_from_c`.
    pub fn compose(&self, other: &Pose) -> Self {
        Pose::from_isometry(&(self.to_isometry() * other.to_isometry()))
    }

    /// Yaw, pitch, roll in degrees of a `camera_from_head` pose, relative to a frontal
    /// view (head frame +Z towards the camera, +Y up, i.e. camera −y).
    ///
    /// The frontal rotation is `R0 = diag(1, −1, −1)` (head → OpenCV camera). With
    /// `R = R0 · Ry(yaw) · Rx(pitch) · Rz(roll)` in the head frame, yaw > 0 turns the
    /// nose towards the subject's left (+X), pitch > 0 lifts the chin (nose up).
    pub fn head_yaw_pitch_roll_deg(&self) -> [f64; 3] {
        let r0 = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let m = r0.transpose() * self.rotation_matrix();
        // m = Ry(yaw) Rx(pitch) Rz(roll); m[(1,2)] = -sin(pitch).
        let pitch = (-m[(1, 2)]).clamp(-1.0, 1.0).asin();
        let yaw = m[(0, 2)].atan2(m[(2, 2)]);
        let roll = m[(1, 0)].atan2(m[(1, 1)]);
        [yaw.to_degrees(), (-pitch).to_degrees(), roll.to_degrees()]
    }

    /// The `camera_from_head` pose for a head at `translation` (camera frame) turned by
    /// yaw/pitch/roll degrees as defined in [`Pose::head_yaw_pitch_roll_deg`].
    pub fn head_from_yaw_pitch_roll_deg(yaw: f64, pitch: f64, roll: f64, translation: [f64; 3]) -> Self {
        let r0 = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), yaw.to_radians());
        let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), -pitch.to_radians());
        let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), roll.to_radians());
        let r = r0 * (ry * rx * rz).into_inner();
        Pose::from_rt(&r, translation)
    }
}

/// `dL/dω` from `G = dL/dR` for R = Rodrigues(ω) (Gallego & Yezzi 2015):
/// ∂R/∂ω_i = (ω_i [ω]× + [ω × (I − R) e_i]×) R / |ω|², and [e_i]× at ω = 0.
pub fn rotation_vjp(omega: [f64; 3], g: &[[f64; 3]; 3]) -> [f64; 3] {
    let r = Pose::new(omega, [0.0; 3]).rotation_matrix();
    let th2 = omega[0] * omega[0] + omega[1] * omega[1] + omega[2] * omega[2];
    let skew = |v: [f64; 3]| [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]];
    let mut out = [0.0; 3];
    for i in 0..3 {
        let mut e = [0.0; 3];
        e[i] = 1.0;
        let dr: [[f64; 3]; 3] = if th2 < 1e-24 {
            skew(e)
        } else {
            // (I − R) e_i
            let ime = [e[0] - r[(0, i)], e[1] - r[(1, i)], e[2] - r[(2, i)]];
            let c = [
                omega[1] * ime[2] - omega[2] * ime[1],
                omega[2] * ime[0] - omega[0] * ime[2],
                omega[0] * ime[1] - omega[1] * ime[0],
            ];
            let s1 = skew(omega);
            let s2 = skew(c);
            let mut m = [[0.0; 3]; 3];
            for a in 0..3 {
                for b in 0..3 {
                    m[a][b] = (omega[i] * s1[a][b] + s2[a][b]) / th2;
                }
            }
            // m · R
            let mut out = [[0.0; 3]; 3];
            for a in 0..3 {
                for b in 0..3 {
                    out[a][b] = (0..3).map(|k| m[a][k] * r[(k, b)]).sum();
                }
            }
            out
        };
        out[i] = (0..3).flat_map(|a| (0..3).map(move |b| (a, b))).map(|(a, b)| g[a][b] * dr[a][b]).sum();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        (0..3).all(|i| (a[i] - b[i]).abs() < tol)
    }

    #[test]
    fn known_rotation() {
        // 90° about z maps x to y.
        let p = Pose::new([0.0, 0.0, std::f64::consts::FRAC_PI_2], [1.0, 2.0, 3.0]);
        assert!(close(p.transform_point([1.0, 0.0, 0.0]), [1.0, 3.0, 3.0], 1e-12));
        assert!(close(p.transform_vector([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], 1e-12));
    }

    #[test]
    fn round_trips() {
        let p = Pose::from_params([0.3, -0.2, 0.1, 0.01, -0.02, 0.5]);
        let x = [0.1, 0.2, -0.3];
        let q = p.inverse().transform_point(p.transform_point(x));
        assert!(close(q, x, 1e-12));
        let back = Pose::from_isometry(&p.to_isometry());
        assert!(close(back.rotation, p.rotation, 1e-12));
        let r = Pose::from_rt(&p.rotation_matrix(), p.translation);
        assert!(close(r.rotation, p.rotation, 1e-12));
        let c = p.compose(&p.inverse());
        assert!(close(c.rotation, [0.0; 3], 1e-12) && close(c.translation, [0.0; 3], 1e-12));
        let m = p.to_matrix4();
        let y = p.transform_point(x);
        for i in 0..3 {
            let v = m[i][0] * x[0] + m[i][1] * x[1] + m[i][2] * x[2] + m[i][3];
            assert!((v - y[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn yaw_pitch_roll() {
        for &(y, p, r) in &[(0.0, 0.0, 0.0), (40.0, 0.0, 0.0), (-35.0, 10.0, 5.0), (0.0, 25.0, -3.0)] {
            let pose = Pose::head_from_yaw_pitch_roll_deg(y, p, r, [0.0, 0.0, 0.5]);
            let got = pose.head_yaw_pitch_roll_deg();
            assert!(close(got, [y, p, r], 1e-9), "{got:?} vs {y} {p} {r}");
        }
        // Frontal: the nose (+Z in the head) points at the camera (−z in the camera).
        let f = Pose::head_from_yaw_pitch_roll_deg(0.0, 0.0, 0.0, [0.0, 0.0, 0.5]);
        assert!(close(f.transform_vector([0.0, 0.0, 1.0]), [0.0, 0.0, -1.0], 1e-12));
        assert!(close(f.transform_vector([0.0, 1.0, 0.0]), [0.0, -1.0, 0.0], 1e-12));
        // Positive yaw turns the nose to the subject's left (+X head), which is the image's right (+x camera).
        let l = Pose::head_from_yaw_pitch_roll_deg(30.0, 0.0, 0.0, [0.0, 0.0, 0.5]);
        assert!(l.transform_vector([0.0, 0.0, 1.0])[0] > 0.4);
        // Positive pitch lifts the nose: up in the head is −y in the camera.
        let u = Pose::head_from_yaw_pitch_roll_deg(0.0, 20.0, 0.0, [0.0, 0.0, 0.5]);
        assert!(u.transform_vector([0.0, 0.0, 1.0])[1] < -0.3);
    }
}
