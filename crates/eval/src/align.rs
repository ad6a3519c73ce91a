//! Rigid (optionally similarity) alignment: Umeyama's closed form from
//! correspondences (landmarks), then ICP against the closest surface points.

use nalgebra::{Matrix3, Vector3};

use crate::bvh::MeshBvh;

/// `y ≈ s R x + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Similarity {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
    pub scale: f64,
}

impl Similarity {
    pub const IDENTITY: Similarity = Similarity {
        rotation: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        translation: Vector3::new(0.0, 0.0, 0.0),
        scale: 1.0,
    };

    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let q = self.rotation * Vector3::from(p) * self.scale + self.translation;
        [q[0], q[1], q[2]]
    }

    /// `self ∘ other` (apply `other` first).
    pub fn compose(&self, other: &Similarity) -> Similarity {
        Similarity {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation * self.scale + self.translation,
            scale: self.scale * other.scale,
        }
    }
}

/// Umeyama (1991): the similarity (or rigid when `with_scale` is false) minimising
/// Σ w_i |y_i − (s R x_i + t)|². Returns identity for fewer than 3 points.
pub fn umeyama(x: &[[f64; 3]], y: &[[f64; 3]], weights: Option<&[f64]>, with_scale: bool) -> Similarity {
    let n = x.len().min(y.len());
    if n < 3 {
        return Similarity::IDENTITY;
    }
    let w = |i: usize| weights.map(|w| w[i]).unwrap_or(1.0);
    let wsum: f64 = (0..n).map(w).sum();
    if wsum <= 0.0 {
        return Similarity::IDENTITY;
    }
    let mut mx = Vector3::zeros();
    let mut my = Vector3::zeros();
    for i in 0..n {
        mx += Vector3::from(x[i]) * w(i);
        my += Vector3::from(y[i]) * w(i);
    }
    mx /= wsum;
    my /= wsum;
    let mut cov = Matrix3::zeros();
    let mut var_x = 0.0;
    for i in 0..n {
        let dx = Vector3::from(x[i]) - mx;
        let dy = Vector3::from(y[i]) - my;
        cov += dy * dx.transpose() * w(i);
        var_x += dx.norm_squared() * w(i);
    }
    cov /= wsum;
    var_x /= wsum;
    let svd = cov.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else { return Similarity::IDENTITY };
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * vt;
    let s = if with_scale && var_x > 0.0 {
        let sv = svd.singular_values;
        (sv[0] * d[(0, 0)] + sv[1] * d[(1, 1)] + sv[2] * d[(2, 2)]) / var_x
    } else {
        1.0
    };
    let t = my - r * mx * s;
    Similarity { rotation: r, translation: t, scale: s }
}

/// Options of [`icp`].
#[derive(Clone, Copy, Debug)]
pub struct IcpOptions {
    pub iterations: usize,
    /// Pairs farther than `reject_factor` × the median distance are left out of the
    /// update (trimmed ICP: robust to regions the prediction does not cover).
    pub reject_factor: f64,
    pub with_scale: bool,
    /// Stop when the RMS change of the points is below this (metres).
    pub tolerance_m: f64,
    /// Point-to-plane updates (Chen & Medioni; linearised rotation) for rigid
    /// alignment: converges far faster on smooth surfaces. Ignored with scale.
    pub point_to_plane: bool,
}

impl Default for IcpOptions {
    fn default() -> Self {
        IcpOptions { iterations: 40, reject_factor: 3.0, with_scale: false, tolerance_m: 1e-8, point_to_plane: true }
    }
}

/// ICP moving `points` onto the surface in `target`, starting from `init`: each
/// iteration pairs every point with its closest surface point, leaves out pairs
/// farther than `reject_factor` × the median distance (at least 0.1 mm), and takes a
/// point-to-plane step ([`IcpOptions::point_to_plane`], rigid only) or a
/// point-to-point Umeyama step (with scale, or when point-to-plane is off). Stops
/// after `iterations` or when the points move less than `tolerance_m` (RMS).
/// Returns the transform applied to the points.
pub fn icp(points: &[[f64; 3]], target: &MeshBvh, init: Similarity, opts: &IcpOptions) -> Similarity {
    use rayon::prelude::*;
    let mut cur = init;
    for _ in 0..opts.iterations {
        let moved: Vec<[f64; 3]> = points.iter().map(|&p| cur.apply(p)).collect();
        let pairs: Vec<([f64; 3], f64, u32)> = moved
            .par_iter()
            .map(|&p| target.closest(p).map(|c| (c.point, c.distance, c.triangle)).unwrap_or((p, f64::INFINITY, 0)))
            .collect();
        let mut d: Vec<f64> = pairs.iter().map(|p| p.1).filter(|d| d.is_finite()).collect();
        if d.len() < 3 {
            break;
        }
        let mid = d.len() / 2;
        d.select_nth_unstable_by(mid, f64::total_cmp);
        let thresh = (d[mid] * opts.reject_factor).max(1e-4);
        let weights: Vec<f64> = pairs.iter().map(|p| if p.1 <= thresh { 1.0 } else { 0.0 }).collect();
        let targets: Vec<[f64; 3]> = pairs.iter().map(|p| p.0).collect();
        let step = if opts.point_to_plane && !opts.with_scale {
            let normals: Vec<[f64; 3]> = pairs.iter().map(|p| target.triangle_normal(p.2)).collect();
            point_to_plane_step(&moved, &targets, &normals, &weights)
        } else {
            umeyama(&moved, &targets, Some(&weights), opts.with_scale)
        };
        cur = step.compose(&cur);
        // Convergence: how far did the points move?
        let rms = (moved
            .iter()
            .map(|&p| {
                let q = step.apply(p);
                (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2)
            })
            .sum::<f64>()
            / moved.len() as f64)
            .sqrt();
        if rms < opts.tolerance_m {
            break;
        }
    }
    cur
}

/// One linearised point-to-plane step: minimise Σ w ((R p + t − q)·n)² with
/// R ≈ I + [ω]×, i.e. rows a = [p × n, n], b = (q − p)·n; then R = exp([ω]×).
fn point_to_plane_step(p: &[[f64; 3]], q: &[[f64; 3]], n: &[[f64; 3]], w: &[f64]) -> Similarity {
    let mut ata = nalgebra::Matrix6::<f64>::zeros();
    let mut atb = nalgebra::Vector6::<f64>::zeros();
    for i in 0..p.len() {
        if w[i] <= 0.0 {
            continue;
        }
        let (pv, nv) = (Vector3::from(p[i]), Vector3::from(n[i]));
        let c = pv.cross(&nv);
        let a = nalgebra::Vector6::new(c[0], c[1], c[2], nv[0], nv[1], nv[2]);
        let b = (Vector3::from(q[i]) - pv).dot(&nv);
        ata += a * a.transpose() * w[i];
        atb += a * b * w[i];
    }
    // A little damping keeps degenerate directions (a sphere's rotations) still.
    for k in 0..6 {
        ata[(k, k)] += 1e-9;
    }
    let Some(x) = ata.cholesky().map(|c| c.solve(&atb)) else { return Similarity::IDENTITY };
    let rot = nalgebra::Rotation3::new(Vector3::new(x[0], x[1], x[2])).into_inner();
    Similarity { rotation: rot, translation: Vector3::new(x[3], x[4], x[5]), scale: 1.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn umeyama_recovers_a_similarity() {
        let x: Vec<[f64; 3]> = (0..10).map(|i| [i as f64 * 0.1, (i * i) as f64 * 0.01, (i as f64).sin()]).collect();
        let r = nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 0.5).into_inner();
        let truth = Similarity { rotation: r, translation: Vector3::new(0.1, -0.2, 0.3), scale: 1.3 };
        let y: Vec<[f64; 3]> = x.iter().map(|&p| truth.apply(p)).collect();
        let est = umeyama(&x, &y, None, true);
        assert!((est.scale - 1.3).abs() < 1e-9);
        assert!((est.rotation - r).norm() < 1e-9);
        let rigid = umeyama(
            &x,
            &x.iter().map(|&p| Similarity { scale: 1.0, ..truth }.apply(p)).collect::<Vec<_>>(),
            None,
            false,
        );
        assert!((rigid.rotation - r).norm() < 1e-9 && rigid.scale == 1.0);
    }
}
