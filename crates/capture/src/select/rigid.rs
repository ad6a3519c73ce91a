//! Rigid 3-D–3-D alignment: Arun / Kabsch (Arun, Huang & Blostein, "Least-squares
//! fitting of two 3-D point sets", PAMI 1987) inside a deterministic RANSAC.

use hifihead_core::Pose;
use nalgebra::{Matrix3, Vector3};

/// Rigid `b_from_a` minimising Σ‖R a + t − b‖² (reflection-safe); `None` for fewer
/// than 3 pairs or a degenerate (collinear) set.
pub fn kabsch(a: &[[f64; 3]], b: &[[f64; 3]]) -> Option<Pose> {
    let n = a.len();
    if n < 3 || b.len() != n {
        return None;
    }
    let va: Vec<Vector3<f64>> = a.iter().map(|p| Vector3::from(*p)).collect();
    let vb: Vec<Vector3<f64>> = b.iter().map(|p| Vector3::from(*p)).collect();
    let ca = va.iter().fold(Vector3::zeros(), |s, p| s + p) / n as f64;
    let cb = vb.iter().fold(Vector3::zeros(), |s, p| s + p) / n as f64;
    let mut h = Matrix3::zeros();
    for (p, q) in va.iter().zip(&vb) {
        h += (q - cb) * (p - ca).transpose();
    }
    let svd = h.svd(true, true);
    // A rank < 2 cross-covariance (collinear points) has no unique rotation.
    let mut sv: Vec<f64> = svd.singular_values.iter().copied().collect();
    sv.sort_by(|x, y| y.total_cmp(x));
    if sv[0].is_nan() || sv[0] <= 0.0 || sv[1] < 1e-9 * sv[0] {
        return None;
    }
    let (u, vt) = (svd.u?, svd.v_t?);
    let d = (u * vt).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt;
    let t = cb - r * ca;
    let pose = Pose::from_rt(&r, [t[0], t[1], t[2]]);
    pose.translation.iter().chain(pose.rotation.iter()).all(|v| v.is_finite()).then_some(pose)
}

/// Options of [`ransac_rigid`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct RansacOptions {
    /// A correspondence is an inlier when ‖T a − b‖ is below this (metres).
    pub inlier_m: f64,
    /// Minimal-sample draws.
    pub iterations: usize,
    /// Seed of the sample generator (the result is deterministic).
    pub seed: u64,
}

impl Default for RansacOptions {
    fn default() -> Self {
        RansacOptions { inlier_m: 0.01, iterations: 200, seed: 0x005E_1EC7 }
    }
}

/// The outcome of [`ransac_rigid`].
#[derive(Clone, Debug, PartialEq)]
pub struct RigidFit {
    /// `b_from_a`, refitted on the inliers.
    pub b_from_a: Pose,
    /// Indices (into the input) of the inliers.
    pub inliers: Vec<usize>,
    /// RMS distance of the inliers after the refit (metres).
    pub rms_m: f64,
}

fn dist(p: &Pose, a: [f64; 3], b: [f64; 3]) -> f64 {
    let q = p.transform_point(a);
    ((q[0] - b[0]).powi(2) + (q[1] - b[1]).powi(2) + (q[2] - b[2]).powi(2)).sqrt()
}

/// RANSAC over 3-point samples, scoring by inlier count (ties: smaller inlier error),
/// then Kabsch on the best sample's inliers and one re-classification. `None` when
/// there are fewer than 3 pairs or no sample is non-degenerate.
pub fn ransac_rigid(a: &[[f64; 3]], b: &[[f64; 3]], opts: &RansacOptions) -> Option<RigidFit> {
    let n = a.len();
    if n < 3 || b.len() != n {
        return None;
    }
    let mut rng = hifihead_core::SplitMix64::new(opts.seed ^ (n as u64).wrapping_mul(0xA24B_AED4_963E_E407));
    let mut best: Option<(usize, f64, Pose)> = None;
    let classify = |p: &Pose| -> (usize, f64) {
        let mut k = 0;
        let mut e = 0.0;
        for i in 0..n {
            let d = dist(p, a[i], b[i]);
            if d < opts.inlier_m {
                k += 1;
                e += d;
            }
        }
        (k, e)
    };
    for _ in 0..opts.iterations.max(1) {
        // Three distinct indices, uniformly.
        let i = rng.below(n);
        let mut j = rng.below(n - 1);
        if j >= i {
            j += 1;
        }
        let (lo, hi) = (i.min(j), i.max(j));
        let mut k = rng.below(n - 2);
        if k >= lo {
            k += 1;
        }
        if k >= hi {
            k += 1;
        }
        let Some(p) = kabsch(&[a[i], a[j], a[k]], &[b[i], b[j], b[k]]) else { continue };
        let (cnt, err) = classify(&p);
        if best.as_ref().is_none_or(|(bc, be, _)| cnt > *bc || (cnt == *bc && err < *be)) {
            best = Some((cnt, err, p));
        }
    }
    let (_, _, mut pose) = best?;
    let mut inliers: Vec<usize> = (0..n).filter(|&i| dist(&pose, a[i], b[i]) < opts.inlier_m).collect();
    for _ in 0..2 {
        if inliers.len() < 3 {
            break;
        }
        let sa: Vec<[f64; 3]> = inliers.iter().map(|&i| a[i]).collect();
        let sb: Vec<[f64; 3]> = inliers.iter().map(|&i| b[i]).collect();
        let Some(p) = kabsch(&sa, &sb) else { break };
        let next: Vec<usize> = (0..n).filter(|&i| dist(&p, a[i], b[i]) < opts.inlier_m).collect();
        if next.len() < inliers.len() {
            break;
        }
        pose = p;
        inliers = next;
    }
    let rms = if inliers.is_empty() {
        f64::NAN
    } else {
        (inliers.iter().map(|&i| dist(&pose, a[i], b[i]).powi(2)).sum::<f64>() / inliers.len() as f64).sqrt()
    };
    Some(RigidFit { b_from_a: pose, inliers, rms_m: rms })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn points() -> Vec<[f64; 3]> {
        (0..40)
            .map(|i| {
                let f = i as f64;
                [0.05 * (f * 0.7).sin(), 0.06 * (f * 1.3).cos(), 0.45 + 0.02 * (f * 0.37).sin()]
            })
            .collect()
    }

    #[test]
    fn kabsch_recovers_a_rigid_motion_and_ransac_ignores_outliers() {
        let a = points();
        let truth = Pose::new([0.1, -0.5, 0.05], [0.02, -0.01, 0.03]);
        let mut b: Vec<[f64; 3]> = a.iter().map(|p| truth.transform_point(*p)).collect();
        let p = kabsch(&a, &b).unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert!(dist(&p, *x, *y) < 1e-9);
        }
        // 12 of 40 points moved by 5 cm: RANSAC finds the 28 others.
        for (i, q) in b.iter_mut().enumerate() {
            if i % 10 < 3 {
                q[2] += 0.05;
            }
        }
        let fit = ransac_rigid(&a, &b, &RansacOptions::default()).unwrap();
        assert_eq!(fit.inliers.len(), 28);
        assert!(fit.rms_m < 1e-9, "{}", fit.rms_m);
        assert!(fit.inliers.iter().all(|i| i % 10 >= 3));
        // Collinear points are degenerate.
        let line: Vec<[f64; 3]> = (0..5).map(|i| [i as f64, 0.0, 1.0]).collect();
        assert!(kabsch(&line, &line).is_none());
    }
}
