//! The losses of paper §6.3, each returning its value and its gradient with respect to
//! the prediction. Every loss is a mean over the texels of a mask (1 × H × W, weights
//! in [0, 1]; "we only use the facial regions ... for computing training losses").
//!
//! * [`l1`]: `Σ m |p − t| / (C Σ m)`;
//! * [`total_variation`] (albedo): `Σ m (|∂x p| + |∂y p|) / (C Σ m)`, forward differences;
//! * [`cosine`] (normal): `Σ m (1 − p·t / (|p| |t|)) / Σ m`, per texel over the 3 channels;
//! * [`bce_with_logits`] (GAN, both players): `Σ w (softplus(z) − y z) / Σ w` for label
//!   `y ∈ {0, 1}`; the generator minimises it with `y = 1` (the non-saturating loss).

use hifihead_face::nn::{Real, Tensor};

fn mask_sum<T: Real>(m: &Tensor<T>) -> T {
    m.data.iter().fold(T::zero(), |a, &v| a + v).max(T::c(1e-12))
}

fn sign<T: Real>(v: T) -> T {
    if v > T::zero() {
        T::one()
    } else if v < T::zero() {
        -T::one()
    } else {
        T::zero()
    }
}

/// Masked mean absolute error and its gradient.
pub fn l1<T: Real>(p: &Tensor<T>, t: &Tensor<T>, m: &Tensor<T>) -> (T, Tensor<T>) {
    let plane = p.h * p.w;
    let norm = T::one() / (mask_sum(m) * T::c(p.c as f64));
    let mut g = Tensor::zeros(p.c, p.h, p.w);
    let mut v = T::zero();
    for c in 0..p.c {
        for k in 0..plane {
            let i = c * plane + k;
            let d = p.data[i] - t.data[i];
            v += m.data[k] * d.abs();
            g.data[i] = m.data[k] * sign(d) * norm;
        }
    }
    (v * norm, g)
}

/// Masked anisotropic total variation and its gradient.
pub fn total_variation<T: Real>(p: &Tensor<T>, m: &Tensor<T>) -> (T, Tensor<T>) {
    let (h, w) = (p.h, p.w);
    let norm = T::one() / (mask_sum(m) * T::c(p.c as f64));
    let mut g = Tensor::zeros(p.c, h, w);
    let mut v = T::zero();
    for c in 0..p.c {
        let o = c * h * w;
        for y in 0..h {
            for x in 0..w {
                let k = y * w + x;
                let mk = m.data[k];
                if mk == T::zero() {
                    continue;
                }
                let here = p.data[o + k];
                if x + 1 < w {
                    let d = p.data[o + k + 1] - here;
                    v += mk * d.abs();
                    let s = mk * sign(d) * norm;
                    g.data[o + k + 1] += s;
                    g.data[o + k] -= s;
                }
                if y + 1 < h {
                    let d = p.data[o + k + w] - here;
                    v += mk * d.abs();
                    let s = mk * sign(d) * norm;
                    g.data[o + k + w] += s;
                    g.data[o + k] -= s;
                }
            }
        }
    }
    (v * norm, g)
}

/// Masked mean cosine distance between 3-vectors per texel, and its gradient:
/// `∂cos/∂p = t / (|p||t|) − (p·t) p / (|p|³ |t|)`.
pub fn cosine<T: Real>(p: &Tensor<T>, t: &Tensor<T>, m: &Tensor<T>) -> (T, Tensor<T>) {
    let plane = p.h * p.w;
    let norm = T::one() / mask_sum(m);
    let tiny = T::c(1e-8);
    let mut g = Tensor::zeros(p.c, p.h, p.w);
    let mut v = T::zero();
    for k in 0..plane {
        let mk = m.data[k];
        if mk == T::zero() {
            continue;
        }
        let pv = [p.data[k], p.data[plane + k], p.data[2 * plane + k]];
        let tv = [t.data[k], t.data[plane + k], t.data[2 * plane + k]];
        let pn = (pv[0] * pv[0] + pv[1] * pv[1] + pv[2] * pv[2]).sqrt().max(tiny);
        let tn = (tv[0] * tv[0] + tv[1] * tv[1] + tv[2] * tv[2]).sqrt().max(tiny);
        let pt = pv[0] * tv[0] + pv[1] * tv[1] + pv[2] * tv[2];
        let cos = pt / (pn * tn);
        v += mk * (T::one() - cos);
        for c in 0..3 {
            let dcos = tv[c] / (pn * tn) - pt * pv[c] / (pn * pn * pn * tn);
            g.data[c * plane + k] = -mk * dcos * norm;
        }
    }
    (v * norm, g)
}

/// Weighted binary cross-entropy on logits `z` against the label `y`, and its gradient
/// `w (σ(z) − y) / Σ w`. `w` has `z`'s size (the mask at the patch resolution).
pub fn bce_with_logits<T: Real>(z: &Tensor<T>, label: f64, w: &Tensor<T>) -> (T, Tensor<T>) {
    let y = T::c(label);
    let norm = T::one() / mask_sum(w);
    let mut g = Tensor::zeros(z.c, z.h, z.w);
    let mut v = T::zero();
    for (i, &zi) in z.data.iter().enumerate() {
        let wi = w.data[i % w.data.len().max(1)];
        let softplus = zi.max(T::zero()) + (T::one() + (-zi.abs()).exp()).ln();
        v += wi * (softplus - y * zi);
        let sig = T::one() / (T::one() + (-zi).exp());
        g.data[i] = wi * (sig - y) * norm;
    }
    (v * norm, g)
}

#[cfg(test)]
mod tests {
    use super::*;
    use hifihead_core::SplitMix64;

    fn tensor(c: usize, h: usize, w: usize, seed: u64, scale: f64) -> Tensor<f64> {
        let mut rng = SplitMix64::new(seed);
        Tensor {
            c,
            h,
            w,
            data: (0..c * h * w).map(|_| ((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * scale).collect(),
        }
    }

    /// Central differences of `f` at every element of `p` against the analytic `g`.
    /// L1 and TV are piecewise linear: random data has no ties, and ε = 1e-7 stays
    /// inside one linear piece; cosine and the BCE are smooth.
    fn check(p: &Tensor<f64>, g: &Tensor<f64>, f: &dyn Fn(&Tensor<f64>) -> f64) {
        let eps = 1e-7;
        for i in 0..p.len() {
            let mut a = p.clone();
            a.data[i] += eps;
            let mut b = p.clone();
            b.data[i] -= eps;
            let fd = (f(&a) - f(&b)) / (2.0 * eps);
            assert!((fd - g.data[i]).abs() < 1e-6, "{i}: fd {fd} vs {}", g.data[i]);
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        let p = tensor(3, 5, 6, 1, 2.0);
        let t = tensor(3, 5, 6, 2, 2.0);
        let mut m = tensor(1, 5, 6, 3, 1.0);
        m.data.iter_mut().for_each(|v| *v = (*v + 0.5).clamp(0.0, 1.0));
        m.data[4] = 0.0;
        let (_, g) = l1(&p, &t, &m);
        check(&p, &g, &|p| l1(p, &t, &m).0);
        let (_, g) = total_variation(&p, &m);
        check(&p, &g, &|p| total_variation(p, &m).0);
        let (_, g) = cosine(&p, &t, &m);
        check(&p, &g, &|p| cosine(p, &t, &m).0);
        let z = tensor(1, 2, 3, 4, 6.0);
        let w = Tensor { c: 1, h: 2, w: 3, data: vec![1.0, 0.5, 0.0, 1.0, 1.0, 0.25] };
        for label in [0.0, 1.0] {
            let (_, g) = bce_with_logits(&z, label, &w);
            check(&z, &g, &|z| bce_with_logits(z, label, &w).0);
        }
    }

    #[test]
    fn values_are_the_documented_means() {
        // |p − t| = 1 on one channel of two texels, mask weights 1 and 0: mean over the
        // masked texel's 3 channels = 1/3.
        let p = Tensor { c: 3, h: 1, w: 2, data: vec![1.0f64, 1.0, 0.0, 0.0, 0.0, 0.0] };
        let t = Tensor::zeros(3, 1, 2);
        let m = Tensor { c: 1, h: 1, w: 2, data: vec![1.0, 0.0] };
        assert!((l1(&p, &t, &m).0 - 1.0 / 3.0).abs() < 1e-12);
        // Opposite vectors: cosine distance 2; equal ones: 0.
        let a = Tensor { c: 3, h: 1, w: 1, data: vec![0.0f64, 0.0, 1.0] };
        let b = Tensor { c: 3, h: 1, w: 1, data: vec![0.0, 0.0, -2.0] };
        let one = Tensor { c: 1, h: 1, w: 1, data: vec![1.0] };
        assert!((cosine(&a, &b, &one).0 - 2.0).abs() < 1e-12);
        assert!(cosine(&a, &a, &one).0.abs() < 1e-12);
        // BCE at z = 0 is ln 2 for either label.
        let z = Tensor { c: 1, h: 1, w: 1, data: vec![0.0] };
        assert!((bce_with_logits(&z, 1.0, &one).0 - 2f64.ln()).abs() < 1e-12);
        // A constant image has no variation.
        assert_eq!(
            total_variation(
                &Tensor { c: 1, h: 3, w: 3, data: vec![0.5; 9] },
                &Tensor { c: 1, h: 3, w: 3, data: vec![1.0; 9] }
            )
            .0,
            0.0
        );
    }
}
